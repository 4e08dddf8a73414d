//! Speed and accuracy of the one-process simulation on the paper's ETM1 case, beside the same
//! case written as formulas (`examples/paper-formula.toml`, its tapes evaluated in place of the
//! built-in plant's matrices) and a SciPy reference (`reference/etm1_scipy.py`) run in the same
//! session when python3 has SciPy.

use anyhow::{bail, Context, Result};
use etic::closed_loop::simulate::run_loop;
use etic::closed_loop::simulate::{LoopOutcome, StopReason};
use etic::report::loop_config;
use etic_model::plants::{FormulaPlant, FormulaSpec, PlantSpec};
use etic_model::{PaperExample, Plant};
use etic_spec::scenario::{Scenario, ScenarioArgs, TriggerArg, PLANT_DIM};
use serde::Serialize;
use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

/// Flags of `etic-bench sim-speed`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model seconds per timed run.
    #[arg(long, allow_hyphen_values = true, default_value_t = 100.0)]
    horizon: f64,
    /// Relative tolerance of etic's integrator.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-10)]
    rtol: f64,
    /// Timed runs of etic (the median is reported).
    #[arg(long, allow_hyphen_values = true, default_value_t = 31)]
    repeat: usize,
    /// Skip the SciPy reference even when it is available.
    #[arg(long)]
    no_scipy: bool,
    /// Relative tolerance given to SciPy's DOP853 for its timing (its error per step is smaller
    /// than etic's Dormand-Prince 5(4) at the same number, so it is run one decade tighter).
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-11)]
    scipy_rtol: f64,
    /// Model seconds per SciPy timed run (SciPy is slow: its figure is scaled per 10 model s).
    #[arg(long, allow_hyphen_values = true, default_value_t = 10.0)]
    scipy_horizon: f64,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct EticTiming {
    horizon: f64,
    rtol: f64,
    runs: usize,
    median_ms: f64,
    min_ms: f64,
    max_ms: f64,
    ms_per_10_model_s: f64,
    impulses: u64,
    steps: u64,
    f_evals: u64,
    ns_per_step: f64,
}

#[derive(Debug, Serialize, serde::Deserialize)]
struct ScipyTiming {
    solver: String,
    horizon: f64,
    rtol: f64,
    median_ms: f64,
    min_ms: f64,
    ms_per_10_model_s: f64,
    impulses: u64,
}

#[derive(Debug, Serialize)]
struct CrossCheck {
    events_compared: usize,
    max_abs_diff_first_10: f64,
    max_abs_diff_compared: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    /// CPUs this process may run on.
    machine_cores: usize,
    /// CPUs etic's timed runs were seen on (start and end).
    ran_on: etic_common::ipc::clock::CpusSeen,
    etic: EticTiming,
    /// The same loop with the paper's plant written as formulas.
    formula: EticTiming,
    /// Its time per model second over the built-in plant's (medians).
    formula_over_built_in: f64,
    scipy: Option<ScipyTiming>,
    speedup_vs_scipy: Option<f64>,
    cross_check: Option<CrossCheck>,
}

/// The paper's ETM1 case over `horizon` at tolerances `rtol` and `atol`, checked as `etic
/// simulate` checks its flags (a horizon past which `V` underflows, an rtol out of its range):
/// bad input, named by its flag.
fn scenario(horizon: f64, rtol: f64, atol: f64) -> Result<Scenario, crate::BadInput> {
    let flags = ScenarioArgs {
        trigger: Some(TriggerArg::Etm1),
        horizon: Some(horizon),
        rtol: Some(rtol),
        atol: Some(atol),
        ..ScenarioArgs::default()
    };
    flags.validate().map_err(|e| crate::BadInput(e.to_string()))
}

/// Refuses to time a run that stopped before its horizon (at the event cap, diverged, Zeno):
/// its wall time measures a shorter run than the one named, so it is no speed.
fn reached_horizon(out: &LoopOutcome, horizon: f64) -> Result<()> {
    if out.stop != StopReason::Horizon {
        bail!(
            "the timed run stopped before its horizon {horizon}: {}; its wall time is not a \
             speed of {horizon} model s (a shorter --horizon)",
            out.stop
        );
    }
    Ok(())
}

fn event_times(s: &Scenario) -> Vec<f64> {
    let plant = PaperExample::new();
    let cfg = loop_config(s, &s.analysis(), false);
    run_loop::<_, PLANT_DIM>(plant, s.x0_state::<PLANT_DIM>(), &cfg)
        .events
        .iter()
        .map(|e| e.t_event)
        .collect()
}

/// The paper's Section V example as formulas, as `examples/paper-formula.toml` writes it.
const PAPER_F: [&str; 3] = [
    "-x1 + 1.25*sat(x1) - 3.2*sat(x2) - 3.2*sat(x3)",
    "-x2 - 3.2*sat(x1) + 1.1*sat(x2) - 4.4*sat(x3)",
    "-x3 - 3.2*sat(x1) + 4.4*sat(x2) + 1.0*sat(x3)",
];
/// Its impulse `C(t) x`.
const PAPER_G: [&str; 3] = [
    "-x1 - 0.4*cos(pi*t)*x3",
    "-(1 + 0.4*sin(pi*t))*x2",
    "-0.4*sin(2*t)*x1 - x3",
];

/// The scenario `s` with the paper's plant written as formulas, and that plant.
fn as_formulas(s: &Scenario) -> Result<(Scenario, FormulaPlant<PLANT_DIM>)> {
    let spec = FormulaSpec::new(&PAPER_F, &PAPER_G, f64::INFINITY, s.horizon)
        .context("the paper's example as formulas")?;
    let plant = FormulaPlant::new(&spec);
    let scenario = Scenario {
        plant: PlantSpec::Formula(spec),
        ..s.clone()
    };
    Ok((scenario, plant))
}

fn time_etic<P: Plant<PLANT_DIM> + Clone>(
    args: &Args,
    s: &Scenario,
    plant: P,
) -> Result<EticTiming> {
    let cfg = loop_config(s, &s.analysis(), false);
    let x0 = s.x0_state::<PLANT_DIM>();
    // One untimed run warms caches and gives the work counters.
    let warm = run_loop::<_, PLANT_DIM>(plant.clone(), x0, &cfg);
    reached_horizon(&warm, s.horizon)?;
    let mut ms: Vec<f64> = (0..args.repeat)
        .map(|_| {
            if etic_common::ipc::signals::stop_requested() {
                return Err(crate::stop::Stopped);
            }
            let start = Instant::now();
            let out = run_loop::<_, PLANT_DIM>(plant.clone(), x0, &cfg);
            let elapsed = start.elapsed().as_secs_f64() * 1e3;
            std::hint::black_box(out.final_norm);
            Ok(elapsed)
        })
        .collect::<Result<_, _>>()?;
    ms.sort_by(f64::total_cmp);
    let med = crate::median(&ms);
    Ok(EticTiming {
        horizon: args.horizon,
        rtol: args.rtol,
        runs: ms.len(),
        median_ms: med,
        min_ms: ms[0],
        max_ms: ms[ms.len() - 1],
        ms_per_10_model_s: med * 10.0 / args.horizon,
        impulses: warm.impulses,
        steps: warm.integrator.steps,
        f_evals: warm.integrator.f_evals,
        ns_per_step: med * 1e6 / warm.integrator.steps as f64,
    })
}

fn reference_script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference/etm1_scipy.py")
}

fn scipy_available() -> bool {
    Command::new("python3")
        .args(["-c", "import scipy"])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn run_reference(args: &[&str]) -> Result<serde_json::Value> {
    let script = reference_script();
    let out = Command::new("python3")
        .arg(&script)
        .args(args)
        .output()
        .with_context(|| format!("running {}", script.display()))?;
    if !out.status.success() {
        bail!(
            "{} {:?} failed: {}",
            script.display(),
            args,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    serde_json::from_slice(&out.stdout).context("parsing the reference's JSON")
}

fn time_scipy(args: &Args) -> Result<ScipyTiming> {
    let v = run_reference(&[
        "time",
        "--horizon",
        &args.scipy_horizon.to_string(),
        "--rtol",
        &args.scipy_rtol.to_string(),
        "--atol",
        "1e-12",
        "--repeat",
        "7",
    ])?;
    serde_json::from_value(v).context("reading the reference's timing")
}

fn cross_check() -> Result<CrossCheck> {
    let v = run_reference(&[
        "events",
        "--horizon",
        "10",
        "--rtol",
        "1e-12",
        "--atol",
        "1e-14",
    ])?;
    let theirs: Vec<f64> = v["events"]
        .as_array()
        .context("reference events")?
        .iter()
        .filter_map(|e| e["t_event"].as_f64())
        .collect();
    let ours = event_times(&scenario(10.0, 1e-12, 1e-14)?);
    let n = ours.len().min(theirs.len());
    let diffs: Vec<f64> = ours
        .iter()
        .zip(&theirs)
        .map(|(a, b)| (a - b).abs())
        .collect();
    Ok(CrossCheck {
        events_compared: n,
        max_abs_diff_first_10: diffs.iter().take(10).copied().fold(0.0, f64::max),
        max_abs_diff_compared: diffs.iter().copied().fold(0.0, f64::max),
    })
}

/// Runs the benchmark and prints its figures.
pub fn run(args: &Args) -> Result<()> {
    let timed = scenario(args.horizon, args.rtol, 1e-12)?;
    // SciPy's run is the same loop: its flags are held to the same checks.
    scenario(args.scipy_horizon, args.scipy_rtol, 1e-12).map_err(|e| {
        crate::BadInput(format!(
            "for SciPy (--scipy-horizon, --scipy-rtol): {}",
            e.0
        ))
    })?;
    if args.repeat == 0 {
        return Err(crate::BadInput(
            "--repeat 0: at least 1 timed run is needed for a median".into(),
        )
        .into());
    }
    let use_scipy = !args.no_scipy && scipy_available();
    if !args.json {
        etic_common::eprintln_whole!(
            "timing etic: {} runs of {} model s of ETM1 at rtol {:e}...",
            args.repeat,
            args.horizon,
            args.rtol
        );
    }
    let mut ran_on = etic_common::ipc::clock::CpusSeen::default();
    ran_on.sample();
    let etic = time_etic(args, &timed, PaperExample::new())?;
    let (formula_scenario, formula_plant) = as_formulas(&timed)?;
    let formula = time_etic(args, &formula_scenario, formula_plant)?;
    ran_on.sample();
    let (scipy, cross) = if use_scipy {
        if !args.json {
            etic_common::eprintln_whole!(
                "timing SciPy's DOP853 on the same loop, and cross-checking event times..."
            );
        }
        (Some(time_scipy(args)?), Some(cross_check()?))
    } else {
        (None, None)
    };
    let report = Report {
        machine_cores: etic_common::ipc::clock::allowed_cpus().len(),
        ran_on,
        speedup_vs_scipy: scipy
            .as_ref()
            .map(|s| s.ms_per_10_model_s / etic.ms_per_10_model_s),
        formula_over_built_in: formula.ms_per_10_model_s / etic.ms_per_10_model_s,
        etic,
        formula,
        scipy,
        cross_check: cross,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    let e = &report.etic;
    outln!(
        "etic   ETM1, {} model s, rtol {:e}: median {:.3} ms (min {:.3}, max {:.3}, {} runs) = {:.4} ms per 10 model s",
        e.horizon, e.rtol, e.median_ms, e.min_ms, e.max_ms, e.runs, e.ms_per_10_model_s
    );
    outln!(
        "       {} impulses, {} steps, {} f evaluations, {:.0} ns per step; ran on CPU {}",
        e.impulses,
        e.steps,
        e.f_evals,
        e.ns_per_step,
        report.ran_on
    );
    let p = &report.formula;
    outln!(
        "as formulas (examples/paper-formula.toml): median {:.3} ms = {:.4} ms per 10 model s, \
         {:.2}x the built-in plant's (target <= 2x); {} impulses, {:.0} ns per step",
        p.median_ms,
        p.ms_per_10_model_s,
        report.formula_over_built_in,
        p.impulses,
        p.ns_per_step
    );
    match (&report.scipy, report.speedup_vs_scipy) {
        (Some(s), Some(x)) => {
            outln!(
                "{}, {} model s, rtol {:e}: median {:.1} ms = {:.2} ms per 10 model s",
                s.solver, s.horizon, s.rtol, s.median_ms, s.ms_per_10_model_s
            );
            outln!("speed-up of etic over SciPy (per 10 model s, medians): {x:.0}x (target >= 20x)");
        }
        _ => outln!(
            "SciPy not available (pip install scipy) or --no-scipy: the brief's reference figure is \
             about 17 ms per 10 model s, giving {:.0}x",
            17.0 / e.ms_per_10_model_s
        ),
    }
    if let Some(c) = &report.cross_check {
        outln!(
            "event times against SciPy at rtol 1e-12: first 10 agree to {:.1e}, all {} to {:.1e} \
             (ETM1 amplifies differences about tenfold per few events)",
            c.max_abs_diff_first_10,
            c.events_compared,
            c.max_abs_diff_compared
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    // A run cut short at the event cap measured a shorter run than the one named: it is refused,
    // naming the stop; a run to its horizon is timed.
    #[test]
    fn a_run_stopped_at_the_event_cap_is_no_speed() {
        let s = scenario(20.0, 1e-10, 1e-12).unwrap();
        let mut cfg = loop_config(&s, &s.analysis(), false);
        let whole = run_loop::<_, PLANT_DIM>(PaperExample::new(), s.x0_state(), &cfg);
        assert!(reached_horizon(&whole, s.horizon).is_ok());
        cfg.max_events = 5;
        let capped = run_loop::<_, PLANT_DIM>(PaperExample::new(), s.x0_state(), &cfg);
        let refused = reached_horizon(&capped, s.horizon).unwrap_err().to_string();
        assert!(refused.contains("before its horizon 20"), "{refused}");
        assert!(refused.contains(&capped.stop.to_string()), "{refused}");
    }
}

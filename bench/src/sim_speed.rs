//! Speed and accuracy of the one-process simulation on the paper's ETM1 case, with DOPRI5 and with
//! DOP853 at the same tolerances, beside the same case written as formulas
//! (`examples/paper-formula.toml`, its tapes evaluated in place of the built-in plant's matrices)
//! and a SciPy reference (`reference/etm1_scipy.py`) at the same tolerances, run in the same
//! session when the bench's Python has SciPy (see [`bench_python`]).

use anyhow::{bail, Context, Result};
use etic::closed_loop::simulate::run_loop;
use etic::closed_loop::simulate::{LoopOutcome, StopReason};
use etic::report::loop_config;
use etic_model::plants::{FormulaPlant, FormulaSpec, PlantSpec};
use etic_model::{Method, PaperExample, Plant, Tolerances};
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
    /// Relative tolerance of the timed runs (etic's and, unless --scipy-rtol is given, SciPy's).
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-10)]
    rtol: f64,
    /// Absolute tolerance at t = 0 of the timed runs (etic's decays with the threshold line,
    /// SciPy's is fixed).
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-12)]
    atol: f64,
    /// Relative tolerance of the second comparison, the tight one, where DOPRI5, DOP853 and SciPy
    /// are timed again side by side (and event times are held to 1e-9 of SciPy's).
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-12)]
    tight_rtol: f64,
    /// Absolute tolerance at t = 0 of the tight comparison.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1e-14)]
    tight_atol: f64,
    /// Timed runs of etic (the median is reported).
    #[arg(long, allow_hyphen_values = true, default_value_t = 31)]
    repeat: usize,
    /// Skip the SciPy reference even when it is available.
    #[arg(long)]
    no_scipy: bool,
    /// Relative tolerance given to SciPy's DOP853 for its timing at --rtol [default: --rtol, so
    /// the rows compare at equal tolerances].
    #[arg(long, allow_hyphen_values = true)]
    scipy_rtol: Option<f64>,
    /// Model seconds per SciPy timed run (SciPy is slow: its figure is scaled per 10 model s).
    #[arg(long, allow_hyphen_values = true, default_value_t = 10.0)]
    scipy_horizon: f64,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Clone, Default, Serialize)]
struct EticTiming {
    method: Method,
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
    /// The trigger's evaluations of the interpolant (its probes and its root finder).
    trigger_evals: u64,
    /// Events found.
    events: usize,
    /// The root finder's evaluations per event (the rest are the probes, about 5 per step).
    root_evals_per_event: f64,
}

#[derive(Debug, Clone, Default, Serialize, serde::Deserialize)]
struct ScipyTiming {
    solver: String,
    horizon: f64,
    rtol: f64,
    median_ms: f64,
    min_ms: f64,
    ms_per_10_model_s: f64,
    impulses: u64,
}

#[derive(Debug, Clone, Serialize)]
struct CrossCheck {
    /// The integrator checked, at the timed runs' tolerances.
    method: Method,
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
    /// DOPRI5 at --rtol, the default method.
    etic: EticTiming,
    /// The same loop with the paper's plant written as formulas.
    formula: EticTiming,
    /// Its time per model second over the built-in plant's (medians).
    formula_over_built_in: f64,
    /// SciPy at --rtol.
    scipy: Option<ScipyTiming>,
    /// SciPy's time per model second over DOPRI5's at --rtol (medians).
    speedup_vs_scipy: Option<f64>,
    /// DOPRI5's first events at --rtol against SciPy's at rtol [`REFERENCE_RTOL`].
    cross_check: Option<CrossCheck>,
    /// DOPRI5, DOP853 and SciPy side by side at --rtol, then at --tight-rtol.
    comparisons: Vec<Comparison>,
}

/// The three integrators timed side by side at one pair of tolerances.
#[derive(Debug, Serialize)]
struct Comparison {
    rtol: f64,
    atol: f64,
    dopri5: EticTiming,
    dop853: EticTiming,
    scipy: Option<ScipyTiming>,
    /// DOPRI5's time per model second over DOP853's (medians).
    dopri5_over_dop853: f64,
    /// SciPy's time per model second over DOPRI5's.
    dopri5_speedup_vs_scipy: Option<f64>,
    /// SciPy's over DOP853's.
    dop853_speedup_vs_scipy: Option<f64>,
    /// DOPRI5's and DOP853's first events against SciPy's at rtol [`REFERENCE_RTOL`].
    cross_check: Vec<CrossCheck>,
}

/// The SciPy reference's tolerances for event times: tight enough that its own first ten events
/// move by about 1e-12 from rtol 1e-12 to 1e-13.
const REFERENCE_RTOL: f64 = 1e-13;
/// See [`REFERENCE_RTOL`].
const REFERENCE_ATOL: f64 = 1e-15;
/// Model seconds of the cross-check: past ten events (there are 13 by t = 10).
const CROSS_CHECK_HORIZON: f64 = 10.0;
/// Issue 27's targets: etic at least this many times SciPy's speed at equal rtol...
const TARGET_SPEEDUP: f64 = 200.0;
/// ...with its first ten event times within this of SciPy's reference [model s].
const TARGET_EVENT_DIFF: f64 = 1e-9;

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

/// The event times of the paper's ETM1 loop under scenario `s` (its method and tolerances).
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
    let events = warm.events.len();
    Ok(EticTiming {
        method: s.method,
        horizon: args.horizon,
        rtol: s.tolerances.rtol,
        runs: ms.len(),
        median_ms: med,
        min_ms: ms[0],
        max_ms: ms[ms.len() - 1],
        ms_per_10_model_s: med * 10.0 / args.horizon,
        impulses: warm.impulses,
        steps: warm.integrator.steps,
        f_evals: warm.integrator.f_evals,
        ns_per_step: med * 1e6 / warm.integrator.steps as f64,
        trigger_evals: warm.trigger_samples,
        events,
        root_evals_per_event: warm.trigger_root_samples as f64 / events.max(1) as f64,
    })
}

fn reference_script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("reference/etm1_scipy.py")
}

/// The interpreter the SciPy rows run with: `ETIC_BENCH_PYTHON` if set, else the bench's own
/// environment `TARGET/py-bench` beside the binary (made by `bench/reference/venv.sh`, so
/// `etic bench results` finds it too), else `python3` on PATH.
fn bench_python() -> PathBuf {
    if let Some(p) = std::env::var_os("ETIC_BENCH_PYTHON") {
        return PathBuf::from(p);
    }
    // target/release/etic-bench -> target/py-bench/bin/python3
    let own = std::env::current_exe().ok().and_then(|exe| {
        let target = exe.parent()?.parent()?;
        Some(target.join("py-bench/bin/python3"))
    });
    match own {
        Some(p) if p.is_file() => p,
        _ => PathBuf::from("python3"),
    }
}

fn scipy_available() -> bool {
    Command::new(bench_python())
        .args(["-c", "import scipy"])
        .output()
        .is_ok_and(|o| o.status.success())
}

fn run_reference(args: &[&str]) -> Result<serde_json::Value> {
    let script = reference_script();
    let out = Command::new(bench_python())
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

fn time_scipy(args: &Args, rtol: f64, atol: f64) -> Result<ScipyTiming> {
    let v = run_reference(&[
        "time",
        "--horizon",
        &args.scipy_horizon.to_string(),
        "--rtol",
        &rtol.to_string(),
        "--atol",
        &atol.to_string(),
        "--repeat",
        "7",
    ])?;
    serde_json::from_value(v).context("reading the reference's timing")
}

/// The event times of a reference document of `etm1_scipy.py events`.
fn reference_events(v: &serde_json::Value) -> Result<Vec<f64>> {
    Ok(v["events"]
        .as_array()
        .context("reference events")?
        .iter()
        .filter_map(|e| e["t_event"].as_f64())
        .collect())
}

/// DOPRI5's and DOP853's first events at `rtol`, `atol` against SciPy's at [`REFERENCE_RTOL`].
fn cross_check(rtol: f64, atol: f64) -> Result<Vec<CrossCheck>> {
    let v = run_reference(&[
        "events",
        "--horizon",
        &CROSS_CHECK_HORIZON.to_string(),
        "--rtol",
        &REFERENCE_RTOL.to_string(),
        "--atol",
        &REFERENCE_ATOL.to_string(),
    ])?;
    let theirs = reference_events(&v)?;
    [Method::Dopri5, Method::Dop853]
        .into_iter()
        .map(|method| {
            let s = Scenario {
                method,
                ..scenario(CROSS_CHECK_HORIZON, rtol, atol)?
            };
            Ok(compare_events(method, &event_times(&s), &theirs))
        })
        .collect()
}

/// How far `ours` are from `theirs`, event by event.
fn compare_events(method: Method, ours: &[f64], theirs: &[f64]) -> CrossCheck {
    let n = ours.len().min(theirs.len());
    let diffs: Vec<f64> = ours
        .iter()
        .zip(theirs)
        .map(|(a, b)| (a - b).abs())
        .collect();
    CrossCheck {
        method,
        events_compared: n,
        max_abs_diff_first_10: diffs.iter().take(10).copied().fold(0.0, f64::max),
        max_abs_diff_compared: diffs.iter().copied().fold(0.0, f64::max),
    }
}

/// Runs the benchmark and prints its figures.
pub fn run(args: &Args) -> Result<()> {
    let timed = scenario(args.horizon, args.rtol, args.atol)?;
    let tight = scenario(args.horizon, args.tight_rtol, args.tight_atol)
        .map_err(|e| crate::BadInput(format!("for --tight-rtol, --tight-atol: {}", e.0)))?;
    let scipy_rtol = args.scipy_rtol.unwrap_or(args.rtol);
    // SciPy's run is the same loop: its flags are held to the same checks.
    scenario(args.scipy_horizon, scipy_rtol, args.atol).map_err(|e| {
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
    if use_scipy && !args.json {
        etic_common::eprintln_whole!(
            "timing DOPRI5, DOP853 and SciPy's DOP853 on the same loop at rtol {:e} and {:e}, and \
             cross-checking event times...",
            args.rtol,
            args.tight_rtol
        );
    }
    let comparisons = vec![
        compare(args, &timed, etic.clone(), use_scipy.then_some(scipy_rtol))?,
        compare(
            args,
            &tight,
            time_etic(args, &tight, PaperExample::new())?,
            use_scipy.then_some(args.tight_rtol),
        )?,
    ];
    ran_on.sample();
    let first = &comparisons[0];
    let report = Report {
        machine_cores: etic_common::ipc::clock::allowed_cpus().len(),
        ran_on,
        speedup_vs_scipy: first.dopri5_speedup_vs_scipy,
        formula_over_built_in: formula.ms_per_10_model_s / etic.ms_per_10_model_s,
        scipy: first.scipy.clone(),
        cross_check: first.cross_check.first().cloned(),
        etic,
        formula,
        comparisons,
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print_text(&report);
    Ok(())
}

/// DOPRI5 (timed already) beside DOP853 under `s`'s tolerances, and SciPy at `scipy_rtol` with
/// the same atol when it is given.
fn compare(
    args: &Args,
    s: &Scenario,
    dopri5: EticTiming,
    scipy_rtol: Option<f64>,
) -> Result<Comparison> {
    let Tolerances { rtol, atol } = s.tolerances;
    let dop853_scenario = Scenario {
        method: Method::Dop853,
        ..s.clone()
    };
    let dop853 = time_etic(args, &dop853_scenario, PaperExample::new())?;
    let (scipy, cross_check) = match scipy_rtol {
        Some(r) => (Some(time_scipy(args, r, atol)?), cross_check(rtol, atol)?),
        None => (None, Vec::new()),
    };
    let over = |e: &EticTiming| {
        scipy
            .as_ref()
            .map(|s| s.ms_per_10_model_s / e.ms_per_10_model_s)
    };
    Ok(Comparison {
        rtol,
        atol,
        dopri5_over_dop853: dopri5.ms_per_10_model_s / dop853.ms_per_10_model_s,
        dopri5_speedup_vs_scipy: over(&dopri5),
        dop853_speedup_vs_scipy: over(&dop853),
        dopri5,
        dop853,
        scipy,
        cross_check,
    })
}

/// The lines of one of etic's timed rows.
fn print_timing(label: &str, e: &EticTiming, ran_on: &etic_common::ipc::clock::CpusSeen) {
    outln!(
        "{label} ETM1, {} model s, rtol {:e}: median {:.3} ms (min {:.3}, max {:.3}, {} runs) = {:.4} ms per 10 model s",
        e.horizon, e.rtol, e.median_ms, e.min_ms, e.max_ms, e.runs, e.ms_per_10_model_s
    );
    outln!(
        "       {}: {} impulses, {} steps, {} f evaluations, {:.0} ns per step; ran on CPU {}",
        e.method,
        e.impulses,
        e.steps,
        e.f_evals,
        e.ns_per_step,
        ran_on
    );
    // The root finder starts from the probes' values at the bracket's ends: two evaluations an
    // event that a finder given only the bracket would make (etic_model::roots, tested there).
    outln!(
        "       trigger: {} interpolant evaluations ({:.2} per step), {:.1} per event by the root \
         finder over {} events ({:.1} without the probes' values reused)",
        e.trigger_evals,
        e.trigger_evals as f64 / e.steps as f64,
        e.root_evals_per_event,
        e.events,
        e.root_evals_per_event + 2.0
    );
}

fn print_text(report: &Report) {
    let e = &report.etic;
    print_timing("etic  ", e, &report.ran_on);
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
    for c in &report.comparisons {
        print_comparison(c, &report.ran_on);
    }
    if report.scipy.is_some() {
        print_verdict(&report.comparisons);
    }
    if report.scipy.is_none() {
        outln!(
            "SciPy not available to {} (make the bench's environment with \
             bench/reference/venv.sh) or --no-scipy: no reference figure",
            bench_python().display()
        );
    }
}

/// One comparison's rows: DOP853's lines, SciPy's, the speed-ups and the event times.
fn print_comparison(c: &Comparison, ran_on: &etic_common::ipc::clock::CpusSeen) {
    outln!("at rtol {:e}, atol {:e}:", c.rtol, c.atol);
    print_timing("dopri5", &c.dopri5, ran_on);
    print_timing("dop853", &c.dop853, ran_on);
    outln!(
        "       DOP853 runs {:.2}x DOPRI5's speed (medians per 10 model s)",
        c.dopri5_over_dop853
    );
    if let (Some(s), Some(x), Some(y)) = (
        &c.scipy,
        c.dopri5_speedup_vs_scipy,
        c.dop853_speedup_vs_scipy,
    ) {
        outln!(
            "{}, {} model s, rtol {:e}, atol {:e}: median {:.1} ms = {:.2} ms per 10 model s",
            s.solver,
            s.horizon,
            s.rtol,
            c.atol,
            s.median_ms,
            s.ms_per_10_model_s
        );
        outln!(
            "speed-up of etic over SciPy at rtol {:e} (per 10 model s, medians): dopri5 {x:.0}x, \
             dop853 {y:.0}x (target >= 200x)",
            s.rtol
        );
    }
    for x in &c.cross_check {
        outln!(
            "event times of {} against SciPy's at rtol {REFERENCE_RTOL:e}: first 10 agree to \
             {:.1e} (target {TARGET_EVENT_DIFF:e}: {}), all {} to {:.1e} (ETM1 amplifies \
             differences about tenfold per few events)",
            x.method,
            x.max_abs_diff_first_10,
            if x.max_abs_diff_first_10 <= TARGET_EVENT_DIFF {
                "met"
            } else {
                "missed"
            },
            x.events_compared,
            x.max_abs_diff_compared
        );
    }
}

/// The rows that meet both of issue 27's targets at once: the speed-up over SciPy run at the
/// same rtol, and the first ten event times.
fn targets_met(comparisons: &[Comparison]) -> Vec<String> {
    let mut met = Vec::new();
    for c in comparisons {
        if !c.scipy.as_ref().is_some_and(|s| s.rtol == c.rtol) {
            continue;
        }
        let speedups = [c.dopri5_speedup_vs_scipy, c.dop853_speedup_vs_scipy];
        for (x, speedup) in c.cross_check.iter().zip(speedups) {
            let Some(speedup) = speedup else { continue };
            if speedup >= TARGET_SPEEDUP && x.max_abs_diff_first_10 <= TARGET_EVENT_DIFF {
                met.push(format!(
                    "{} at rtol {:e} ({speedup:.0}x, {:.1e})",
                    x.method, c.rtol, x.max_abs_diff_first_10
                ));
            }
        }
    }
    met
}

fn print_verdict(comparisons: &[Comparison]) {
    let met = targets_met(comparisons);
    if met.is_empty() {
        outln!(
            "targets (>= {TARGET_SPEEDUP:.0}x SciPy at equal rtol, first 10 events within \
             {TARGET_EVENT_DIFF:e}): met by no row"
        );
    } else {
        outln!(
            "targets (>= {TARGET_SPEEDUP:.0}x SciPy at equal rtol, first 10 events within \
             {TARGET_EVENT_DIFF:e}) both met by: {}",
            met.join(", ")
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SciPy's first events at rtol 1e-13, computed once (the command is in the file, and in
    /// `reference/etm1_scipy.py`): the tests need no SciPy.
    fn scipy_reference() -> Vec<f64> {
        let path = reference_script().with_file_name("etm1_scipy_events.json");
        let text = std::fs::read_to_string(&path).unwrap();
        let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(
            doc["rtol"].as_f64(),
            Some(REFERENCE_RTOL),
            "{}",
            path.display()
        );
        reference_events(&doc).unwrap()
    }

    fn first_events(method: Method, rtol: f64, atol: f64) -> Vec<f64> {
        let s = Scenario {
            method,
            ..scenario(CROSS_CHECK_HORIZON, rtol, atol).unwrap()
        };
        event_times(&s)
    }

    // Issue 27: the event times stay within 1e-9 of SciPy's for the first ten events, at the
    // bench's tight tolerances (at rtol 1e-10 DOP853's are 3e-8 off: a looser tolerance meets
    // its error per step, which is what the tolerance asks, with larger steps than DOPRI5).
    #[test]
    fn dop853_at_the_bench_tight_tolerances_meets_scipys_first_ten_events_within_1e_9() {
        let theirs = scipy_reference();
        let ours = first_events(Method::Dop853, 1e-12, 1e-14);
        assert!(
            ours.len() >= 10 && theirs.len() >= 10,
            "{ours:?} {theirs:?}"
        );
        let c = compare_events(Method::Dop853, &ours, &theirs);
        assert!(
            c.max_abs_diff_first_10 < 1e-9,
            "{:e}",
            c.max_abs_diff_first_10
        );
    }

    // Two integrators of different order, both tight: the same first ten events.
    #[test]
    fn dop853_and_dopri5_at_rtol_1e_13_agree_on_the_first_ten_events() {
        let dop853 = first_events(Method::Dop853, 1e-13, 1e-15);
        let dopri5 = first_events(Method::Dopri5, 1e-13, 1e-15);
        let c = compare_events(Method::Dop853, &dop853, &dopri5);
        assert!(c.events_compared >= 10, "{c:?}");
        assert!(
            c.max_abs_diff_first_10 < 1e-10,
            "{:e}",
            c.max_abs_diff_first_10
        );
    }

    // A row meets the targets when its speed-up is over SciPy at the same rtol and its events
    // are within 1e-9; DOP853 at rtol 1e-10 (fast, events 3e-8 off) does not, nor a SciPy row at
    // another rtol.
    #[test]
    fn only_a_row_fast_enough_at_equal_rtol_with_close_events_meets_the_targets() {
        let check = |method, d| CrossCheck {
            method,
            events_compared: 13,
            max_abs_diff_first_10: d,
            max_abs_diff_compared: d,
        };
        let row = |rtol, scipy_rtol, dopri5: f64, dop853: f64, d5, d8| Comparison {
            rtol,
            atol: 1e-12,
            dopri5: EticTiming::default(),
            dop853: EticTiming::default(),
            scipy: Some(ScipyTiming {
                rtol: scipy_rtol,
                ..ScipyTiming::default()
            }),
            dopri5_over_dop853: dop853 / dopri5,
            dopri5_speedup_vs_scipy: Some(dopri5),
            dop853_speedup_vs_scipy: Some(dop853),
            cross_check: vec![check(Method::Dopri5, d5), check(Method::Dop853, d8)],
        };
        let rows = [
            row(1e-10, 1e-10, 99.0, 346.0, 5.1e-10, 3.3e-8),
            row(1e-12, 1e-12, 56.0, 326.0, 3.3e-12, 2.0e-11),
            row(1e-11, 1e-12, 80.0, 900.0, 1e-11, 1e-11),
        ];
        assert_eq!(targets_met(&rows), ["dop853 at rtol 1e-12 (326x, 2.0e-11)"]);
    }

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

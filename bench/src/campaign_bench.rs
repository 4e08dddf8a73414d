//! Throughput of `etic campaign` on the paper-sized case: 3-D systems, a horizon of 100 model s,
//! constants certified, every trigger, one campaign per family (the formula family's certifier is
//! the costly part, so the two are timed apart). Per family: systems per second over the jobs,
//! the wall time, the projected time of 10 000 systems, and where the time went (the workers'
//! seconds per part, beside the process's CPU time); then the projection for the campaign's own
//! mix, half of each family, against the target of 10 000 systems in under 10 minutes.

use anyhow::{bail, Result};
use etic::campaign::draw::{Dims, Family, DEFAULT_CERTIFY_BOXES};
use etic::campaign::report::{CampaignReport, Definition};
use etic::campaign::worktime::WorkerSeconds;
use etic::campaign::{CampaignSpec, MAX_SYSTEMS, TRIGGERS};
use etic_model::theory::TriggerKind;
use serde::Serialize;
use std::time::Duration;

/// Systems the projection is made for.
const PROJECTED_SYSTEMS: f64 = 10_000.0;

/// The target: [`PROJECTED_SYSTEMS`] of the campaign's mix within this many seconds.
const TARGET_SECONDS: f64 = 600.0;

/// Flags of `etic-bench campaign`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Systems per family.
    #[arg(long, default_value_t = 100)]
    systems: u64,
    /// The campaign's seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The dimensions drawn (as `etic campaign --dims`).
    #[arg(long, value_name = "D|LO-HI", default_value = "3")]
    dims: String,
    /// The base horizon [model s].
    #[arg(long, allow_hyphen_values = true, default_value_t = 100.0)]
    horizon: f64,
    /// Families, each timed as a campaign of its own.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "linear,formula"
    )]
    family: Vec<Family>,
    /// Triggers every system is checked under: etm1, etm2, etm3, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "etm1,etm2,etm3")]
    trigger: Vec<String>,
    /// Boxes per constant for the formula certifier (as `etic campaign --certify-budget`).
    #[arg(long, value_name = "BOXES", default_value_t = DEFAULT_CERTIFY_BOXES)]
    certify_budget: usize,
    /// Worker threads (default: one per CPU).
    #[arg(long)]
    jobs: Option<usize>,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
}

/// One family's campaign, timed.
#[derive(Debug, Serialize)]
struct FamilyTiming {
    family: Family,
    systems: u64,
    wall_seconds: f64,
    systems_per_second: f64,
    /// The wall time [`PROJECTED_SYSTEMS`] of this family would take at this rate.
    projected_seconds: f64,
    /// The process's CPU time (user + system) over the campaign.
    process_cpu_seconds: f64,
    /// The workers' seconds per part.
    worker_seconds: WorkerSeconds,
    /// Rows checked, without a guarantee, undecided, counterexamples (the case ran as a
    /// campaign does).
    checked: u64,
    no_guarantee: u64,
    undecided: u64,
    counterexamples: u64,
}

#[derive(Debug, Serialize)]
struct Report {
    seed: u64,
    dims: Dims,
    horizon: f64,
    triggers: Vec<TriggerKind>,
    certify_boxes: usize,
    jobs: usize,
    machine_cores: usize,
    families: Vec<FamilyTiming>,
    /// Wall time of [`PROJECTED_SYSTEMS`] drawn as `etic campaign` draws them (each family with
    /// the same chance), at the rates measured; `null` unless both families ran.
    projected_mix_seconds: Option<f64>,
    /// Systems per second of that mix.
    mix_systems_per_second: Option<f64>,
    target_seconds: f64,
    /// Whether the mix meets the target.
    target_met: Option<bool>,
}

fn triggers(names: &[String]) -> Result<Vec<TriggerKind>> {
    if let Some(name) = (names.iter()).find(|n| !TRIGGERS.iter().any(|t| t.as_str() == n.trim())) {
        return Err(crate::BadInput(format!(
            "--trigger {name:?}: expected etm1, etm2 or etm3 (comma-separated)"
        ))
        .into());
    }
    Ok((TRIGGERS.iter().copied())
        .filter(|t| names.iter().any(|n| n.trim() == t.as_str()))
        .collect())
}

/// The campaign of `family` alone the flags describe, its counterexample files into `out`.
fn spec_of(args: &Args, family: Family, out: &std::path::Path) -> Result<CampaignSpec> {
    let bad = |m: String| anyhow::Error::from(crate::BadInput(m));
    if !(1..=MAX_SYSTEMS).contains(&args.systems) {
        bail!(bad(format!(
            "--systems must be between 1 and {MAX_SYSTEMS} (systems per family), got {}",
            args.systems
        )));
    }
    etic::campaign::check_horizon(args.horizon).map_err(bad)?;
    etic::campaign::check_certify_boxes(args.certify_budget).map_err(bad)?;
    let jobs = match args.jobs {
        Some(0) => bail!(bad("--jobs must be at least 1, got 0".into())),
        Some(j) => j,
        None => etic::sweep::default_workers(),
    };
    let families = {
        let mut f = args.family.clone();
        f.sort();
        f.dedup();
        f
    };
    let dims = Dims::parse(&args.dims, &families).map_err(bad)?;
    Ok(CampaignSpec {
        definition: Definition {
            seed: args.seed,
            systems: args.systems,
            families: vec![family],
            triggers: triggers(&args.trigger)?,
            horizon: args.horizon,
            dims: Some(dims),
            certify_boxes: args.certify_budget,
            planted_bug_l1_factor: None,
            boundary: false,
        },
        shard: None,
        jobs,
        out: out.to_path_buf(),
    })
}

/// The process's CPU time so far (user + system) [s].
fn process_cpu_seconds() -> f64 {
    // SAFETY: getrusage writes into the zeroed struct we own.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    if unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) } != 0 {
        return 0.0;
    }
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    seconds(u.ru_utime) + seconds(u.ru_stime)
}

/// Runs `spec` on threads of its own, looking at the stop flag meanwhile: a stop ends the
/// benchmark at once (the campaign holds nothing but its private output directory, which the
/// caller removes).
fn run_stoppable(spec: CampaignSpec) -> Result<CampaignReport> {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(etic::campaign::run(&spec, &mut |_| {}));
    });
    loop {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(report) => return Ok(report?),
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                if etic_common::ipc::signals::stop_requested() {
                    return Err(crate::stop::Stopped.into());
                }
            }
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                bail!("the campaign's thread failed")
            }
        }
    }
}

fn time_family(args: &Args, family: Family, out: &std::path::Path) -> Result<FamilyTiming> {
    let spec = spec_of(args, family, out)?;
    etic_common::eprintln_whole!(
        "campaign: {} systems of the {} family, dims {}, horizon {} model s, on {} jobs...",
        args.systems,
        family.as_str(),
        args.dims,
        args.horizon,
        spec.jobs
    );
    let cpu = process_cpu_seconds();
    let report = run_stoppable(spec)?;
    let t = &report.timing;
    let c = &report.total;
    Ok(FamilyTiming {
        family,
        systems: args.systems,
        wall_seconds: t.wall_seconds,
        systems_per_second: t.systems_per_second,
        projected_seconds: PROJECTED_SYSTEMS / t.systems_per_second.max(1e-12),
        process_cpu_seconds: process_cpu_seconds() - cpu,
        worker_seconds: t.worker_seconds,
        checked: c.checked,
        no_guarantee: c.no_guarantee,
        undecided: c.undecided,
        counterexamples: c.counterexamples.certificate
            + c.counterexamples.tolerance
            + c.counterexamples.theorem,
    })
}

/// Runs `etic-bench campaign`.
pub fn run(args: &Args) -> Result<()> {
    let families = {
        let mut f = args.family.clone();
        f.sort();
        f.dedup();
        f
    };
    // Every flag checked before any work, the directory made after.
    let first = spec_of(args, families[0], std::path::Path::new("."))?;
    let out = tempfile::Builder::new()
        .prefix("etic-bench-campaign-")
        .tempdir()?;
    let mut timings = Vec::new();
    for &family in &families {
        timings.push(time_family(args, family, out.path())?);
    }
    let mix = (timings.len() == 2).then(|| {
        timings
            .iter()
            .map(|t| t.projected_seconds / 2.0)
            .sum::<f64>()
    });
    let report = Report {
        seed: args.seed,
        dims: first
            .definition
            .dims
            .expect("the bench restricts the dimensions"),
        horizon: args.horizon,
        triggers: first.definition.triggers.clone(),
        certify_boxes: args.certify_budget,
        jobs: first.jobs,
        machine_cores: etic_common::ipc::clock::allowed_cpus().len(),
        families: timings,
        projected_mix_seconds: mix,
        mix_systems_per_second: mix.map(|s| PROJECTED_SYSTEMS / s),
        target_seconds: TARGET_SECONDS,
        target_met: mix.map(|s| s < TARGET_SECONDS),
    };
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report);
    }
    Ok(())
}

fn print_text(r: &Report) {
    let triggers: Vec<&str> = r.triggers.iter().map(|t| t.as_str()).collect();
    outln!(
        "campaign throughput: seed {}, dims {}, horizon {} model s, triggers {}, certify budget {} boxes, {} jobs on {} CPUs",
        r.seed,
        r.dims.label(),
        r.horizon,
        triggers.join(","),
        r.certify_boxes,
        r.jobs,
        r.machine_cores
    );
    outln!(
        "  {:<8} {:>7} {:>8} {:>9} {:>12}  {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}  {:>7} {:>9} {:>7}",
        "family",
        "systems",
        "wall s",
        "systems/s",
        "10000 in",
        "certify",
        "params",
        "sim",
        "longer",
        "classify",
        "files",
        "cpu s",
        "checked",
        "undecided",
        "counter"
    );
    for t in &r.families {
        let w = &t.worker_seconds;
        outln!(
            "  {:<8} {:>7} {:>8.2} {:>9.2} {:>10.1} s  {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2}  {:>7} {:>9} {:>7}",
            t.family.as_str(),
            t.systems,
            t.wall_seconds,
            t.systems_per_second,
            t.projected_seconds,
            w.certification,
            w.parameters,
            w.simulation,
            w.longer_horizons,
            w.classification,
            w.files,
            t.process_cpu_seconds,
            t.checked,
            t.undecided,
            t.counterexamples
        );
    }
    outln!("  (worker seconds per part, summed over the jobs: certify = drawing and certifying, params = picking them, sim = the first runs, longer = the runs at doubled horizons, classify = classifying and shrinking counterexamples; cpu s = the process's CPU time)");
    if let (Some(mix), Some(met)) = (r.projected_mix_seconds, r.target_met) {
        outln!(
            "  10000 systems of both families (half each, as etic campaign draws them): {:.1} s ({:.1} min, {:.2} systems/s); target under {:.0} min: {}",
            mix,
            mix / 60.0,
            PROJECTED_SYSTEMS / mix,
            r.target_seconds / 60.0,
            if met { "met" } else { "MISSED" }
        );
    }
}

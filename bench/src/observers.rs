//! `etic-bench observers`: the real loop without an observer, with the recorder (`--record`) and
//! with a watcher (`etic watch` in a process of its own), alternated round by round so the three
//! meet the same machine: violations, the fire error's tail, the loop's CPU and the launcher's,
//! what the observer missed. Whether observing changes the loop's timing is what it answers.

use anyhow::{Context, Result};
use etic::launch::launch_recorded;
use etic::report::run::{merge, RunReport};
use etic_common::ipc::run::{RunArgs, RunContext};
use etic_common::ipc::signals::stop_requested;
use etic_spec::scenario::ScenarioArgs;
use serde::Serialize;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Model seconds of each run without `--horizon`: about 450 events of the paper's example.
const DEFAULT_HORIZON: f64 = 300.0;

/// Flags of `etic-bench observers`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Speeds to run at, comma separated.
    #[arg(long, allow_hyphen_values = true, default_value = "10,100")]
    speeds: String,
    /// Rounds of the three runs per speed.
    #[arg(long, allow_hyphen_values = true, default_value_t = 3)]
    rounds: u32,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
}

/// Who watched a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Observer {
    /// Nobody.
    None,
    /// The launcher's recorder.
    Record,
    /// `etic watch` in its own process.
    Watch,
}

impl Observer {
    const ALL: [Observer; 3] = [Observer::None, Observer::Record, Observer::Watch];

    /// Its name in tables and run ids.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Record => "record",
            Self::Watch => "watch",
        }
    }
}

/// One run.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// Model seconds per wall second.
    pub speed: f64,
    /// Who watched it.
    pub observer: Observer,
    /// Its round, from 1.
    pub round: u32,
    /// Events.
    pub events: u64,
    /// Late or lost impulses.
    pub violations: u64,
    /// The plant's fire error (applied against aimed at), p99 and max [us].
    pub fire_error_p99_us: f64,
    /// See `fire_error_p99_us`.
    pub fire_error_max_us: f64,
    /// The three roles' CPU over the wall time.
    pub cores: f64,
    /// The launcher's own CPU seconds (the recorder's threads with `record`).
    pub launcher_cpu_seconds: f64,
    /// The CPU seconds of whoever observed: the launcher (its supervision, and the recorder),
    /// or with `watch` the watcher's process.
    pub observer_cpu_seconds: f64,
    /// Wall seconds.
    pub wall_seconds: f64,
    /// Messages the observer missed: the recorder's drops, or the watcher's missed samples.
    pub missed: u64,
    /// The recording's size [bytes] (`record` only).
    pub file_bytes: Option<u64>,
}

/// Per speed and observer, over the rounds.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// Model seconds per wall second.
    pub speed: f64,
    /// Who watched.
    pub observer: Observer,
    /// Violations over all rounds.
    pub violations: u64,
    /// Events over all rounds.
    pub events: u64,
    /// Median over the rounds of the fire error's p99 [us].
    pub median_fire_error_p99_us: f64,
    /// Median over the rounds of the roles' cores.
    pub median_cores: f64,
    /// Median over the rounds of the launcher's CPU share of a core.
    pub median_launcher_cores: f64,
    /// Median over the rounds of the watcher's CPU share of a core (`watch` only).
    pub median_watcher_cores: Option<f64>,
    /// Messages the observer missed over all rounds.
    pub missed: u64,
}

/// The benchmark's result.
#[derive(Debug, Serialize)]
pub struct Report {
    /// Every run, in the order run.
    pub rows: Vec<Row>,
    /// Per speed and observer.
    pub summary: Vec<Summary>,
}

/// Runs `etic-bench observers`.
pub fn run(args: &Args) -> Result<()> {
    let report = measure(args)?;
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", table(&report));
    }
    Ok(())
}

/// Every round of every speed, alternated.
pub fn measure(args: &Args) -> Result<Report> {
    let speeds = crate::parse_speeds(&args.speeds)?;
    // The launched roles certify a formula plant by boxes only: so does this launcher.
    etic_model::formula_plant::certify_by_boxes_only();
    let mut scenario = args
        .scenario
        .validate()
        .map_err(|e| crate::BadInput(e.to_string()))?;
    if args.rounds == 0 {
        return Err(crate::BadInput("--rounds must be at least 1".into()).into());
    }
    // Long enough for a few hundred events at the paper's rate, unless --horizon says otherwise.
    if args.scenario.horizon.is_none() {
        scenario.horizon = DEFAULT_HORIZON;
    }
    etic_common::ipc::run::quiet_transport_logs();
    let prefix = crate::stop::run_id_prefix(None)?;
    let dir = tempfile::Builder::new()
        .prefix("etic-bench-observers-")
        .tempdir()
        .context("a private directory for the recordings")?;
    let mut rows = Vec::new();
    for round in 1..=args.rounds {
        for (s, &speed) in speeds.iter().enumerate() {
            for observer in Observer::ALL {
                if stop_requested() {
                    return Err(crate::stop::Stopped.into());
                }
                let id = format!("{prefix}o{s}{}{round}", observer.name());
                if !args.json {
                    etic_common::eprintln_whole!(
                        "round {round}, speed {speed}, observer {}: {} model s...",
                        observer.name(),
                        scenario.horizon
                    );
                }
                rows.push(run_one(&scenario, &id, speed, observer, round, dir.path())?);
            }
        }
    }
    let summary = speeds
        .iter()
        .flat_map(|&speed| Observer::ALL.map(|o| summarise(&rows, speed, o)))
        .collect();
    Ok(Report { rows, summary })
}

fn summarise(rows: &[Row], speed: f64, observer: Observer) -> Summary {
    let of: Vec<&Row> = rows
        .iter()
        .filter(|r| r.speed == speed && r.observer == observer)
        .collect();
    let median =
        |f: &dyn Fn(&Row) -> f64| crate::median(&of.iter().map(|r| f(r)).collect::<Vec<_>>());
    Summary {
        speed,
        observer,
        violations: of.iter().map(|r| r.violations).sum(),
        events: of.iter().map(|r| r.events).sum(),
        median_fire_error_p99_us: median(&|r| r.fire_error_p99_us),
        median_cores: median(&|r| r.cores),
        median_launcher_cores: median(&|r| r.launcher_cpu_seconds / r.wall_seconds.max(1e-9)),
        median_watcher_cores: (observer == Observer::Watch)
            .then(|| median(&|r| r.observer_cpu_seconds / r.wall_seconds.max(1e-9))),
        missed: of.iter().map(|r| r.missed).sum(),
    }
}

fn run_one(
    scenario: &etic_spec::scenario::Scenario,
    id: &str,
    speed: f64,
    observer: Observer,
    round: u32,
    dir: &std::path::Path,
) -> Result<Row> {
    let settings = RunArgs {
        run_id: Some(id.to_string()),
        speed: Some(speed),
        stall_timeout: Some(3.0),
        ..RunArgs::default()
    }
    .validate(scenario)
    .map_err(|e| crate::BadInput(e.to_string()))?;
    let ctx = RunContext::new(scenario.clone(), settings)?;
    let file = dir.join(format!("{id}.mcap"));
    let watcher = (observer == Observer::Watch).then(|| spawn_watcher(&ctx));
    let record = (observer == Observer::Record).then_some(file.as_path());
    let (launched, recording) =
        launch_recorded(&ctx, None, record, None, Default::default(), &mut |_| {})
            .context("launching the loop")?;
    let mut report = merge(&ctx, &launched);
    let mut missed = 0;
    let mut file_bytes = None;
    if let Some(recording) = recording {
        let mut counts = recording.counts();
        counts.tap_drops = etic::report::run::observer_drops(&launched);
        missed = counts.tap_drops + counts.queue_drops;
        report.recording = Some(counts);
        let path = recording
            .finish(b"{}")
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        file_bytes = std::fs::metadata(&path).ok().map(|m| m.len());
        let _ = std::fs::remove_file(&path);
    }
    let mut observer_cpu_seconds = launched.launcher_cpu_seconds;
    if let Some(watcher) = watcher {
        let watched = watcher
            .join()
            .map_err(|_| anyhow::anyhow!("the watcher's thread panicked"))??;
        (missed, observer_cpu_seconds) = finish_watcher(watched)?;
    }
    let observed = Observed {
        missed,
        cpu_seconds: observer_cpu_seconds,
        file_bytes,
    };
    Ok(row(&report, speed, observer, round, &launched, &observed))
}

/// What the observer of a run did.
struct Observed {
    missed: u64,
    cpu_seconds: f64,
    file_bytes: Option<u64>,
}

fn row(
    report: &RunReport,
    speed: f64,
    observer: Observer,
    round: u32,
    launched: &etic::launch::LaunchOutcome,
    observed: &Observed,
) -> Row {
    let fire = report.histograms.get("plant.fire_error");
    Row {
        speed,
        observer,
        round,
        events: report.accounting.events,
        violations: report.accounting.late + report.accounting.lost,
        fire_error_p99_us: fire.map_or(0.0, |h| h.p99 as f64 / 1e3),
        fire_error_max_us: fire.map_or(0.0, |h| h.max as f64 / 1e3),
        cores: report.resources.cores_used,
        launcher_cpu_seconds: launched.launcher_cpu_seconds,
        observer_cpu_seconds: observed.cpu_seconds,
        wall_seconds: launched.wall_seconds,
        missed: observed.missed,
        file_bytes: observed.file_bytes,
    }
}

/// `etic watch RUN-ID --json` in a process of its own, started by a thread once the run's
/// state channel exists (the loop is launched from this thread meanwhile).
fn spawn_watcher(ctx: &RunContext) -> std::thread::JoinHandle<Result<Watched>> {
    let id = ctx.settings.run_id.to_string();
    let ctx = ctx.clone();
    let etic = std::env::current_exe()
        .ok()
        .and_then(|p| Some(p.parent()?.join("etic")))
        .unwrap_or_else(|| "etic".into());
    std::thread::spawn(move || {
        let start = Instant::now();
        use etic_common::ipc::run::{IMPULSE_CHANNEL, SNAPSHOT_CHANNEL, STATE_CHANNEL};
        let exists =
            |c| etic_common::ipc::tap::channel_exists::<iceoryx2::prelude::ipc::Service>(&ctx, c);
        while ![STATE_CHANNEL, SNAPSHOT_CHANNEL, IMPULSE_CHANNEL]
            .iter()
            .all(|c| exists(c))
        {
            if start.elapsed() > Duration::from_secs(20) {
                anyhow::bail!("run {id} had no state channel after 20 s");
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        let mut child = Command::new(&etic)
            .args(["watch", &id, "--json"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("starting {}", etic.display()))?;
        // Read as it comes: a watcher whose pipe filled would stop draining its taps. Its
        // stderr holds at most its one-line error, read once its stdout has ended.
        let (mut text, mut error) = (String::new(), String::new());
        use std::io::Read;
        if let Some(mut out) = child.stdout.take() {
            out.read_to_string(&mut text)?;
        }
        if let Some(mut err) = child.stderr.take() {
            err.read_to_string(&mut error)?;
        }
        Ok(Watched { child, text, error })
    })
}

/// The watcher's process, what it printed on stdout and on stderr.
struct Watched {
    child: std::process::Child,
    text: String,
    error: String,
}

/// Reaps the watcher (only now, after the launcher has counted its children's CPU, so the roles'
/// cores hold none of it) with its output: the samples it missed, from its last line, and its
/// CPU seconds; an error if it did not follow the run to its end.
fn finish_watcher(Watched { child, text, error }: Watched) -> Result<(u64, f64)> {
    let mut status = 0;
    // SAFETY: wait4 on our own child, into a zeroed rusage we own; the Child is not waited on
    // after this.
    let usage = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        libc::wait4(child.id() as libc::pid_t, &mut status, 0, &mut usage);
        usage
    };
    if !(libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0) {
        anyhow::bail!(
            "etic watch did not watch the run to its end (wait status {status}): {}",
            error.trim()
        );
    }
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    let last: serde_json::Value = text
        .lines()
        .last()
        .and_then(|l| serde_json::from_str(l).ok())
        .ok_or_else(|| anyhow::anyhow!("etic watch printed no line"))?;
    Ok((
        last["missed_samples"].as_u64().unwrap_or(0),
        tv(usage.ru_utime) + tv(usage.ru_stime),
    ))
}

/// The summary table, in text.
pub fn table(report: &Report) -> String {
    let mut text = String::from(
        "| speed | observer | violations / events | fire error p99 (median) | roles' cores (median) | launcher's cores (median) | watcher's cores (median) | missed |\n|---|---|---|---|---|---|---|---|\n",
    );
    for s in &report.summary {
        text.push_str(&format!(
            "| {} | {} | {} / {} | {:.1} us | {:.3} | {:.4} | {} | {} |\n",
            s.speed,
            s.observer.name(),
            s.violations,
            s.events,
            s.median_fire_error_p99_us,
            s.median_cores,
            s.median_launcher_cores,
            s.median_watcher_cores
                .map_or("-".to_string(), |c| format!("{c:.4}")),
            s.missed
        ));
    }
    text
}

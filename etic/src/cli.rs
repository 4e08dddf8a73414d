//! The `etic` command line: subcommands, their flags, and what each prints; exit codes follow the
//! project's conventions (0 guarantee held, 1 bound violated or unstable, 2 bad input, 3 failure).

use crate::figures::plot::TrajectoryFigure;
pub use crate::figures::{FigureWriter, FIGURE_EXTENSIONS};
use crate::report::{bounds_report, bounds_text, simulation_text};
use clap::{Args, Parser, Subcommand};
use etic_common::faults::FaultPlan;
use etic_common::ipc::run::{RunArgs, RunArgsError, RunContext, RunId, RunSettings};
use etic_common::scenario::{ResolvedScenario, ScenarioArgs, ScenarioError};
use std::io::Write;
use std::path::{Path, PathBuf};

const EXIT_CODES: &str = "Exit codes: 0 the run completed and the guarantee held; 1 it completed \
but a bound was violated or the loop went unstable; 2 bad input; 3 a process or the machine failed.";

/// Event-triggered impulsive control with actuation delays: the theorems' bounds and the closed
/// loop, checked against each other.
#[derive(Debug, Parser)]
#[command(name = "etic", version, after_help = EXIT_CODES)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print the theorems' constants (rho, eps1, eps2, Gamma, tau_max, sigma, T*) and each
    /// condition's verdict for a scenario.
    #[command(after_help = EXIT_CODES)]
    Bounds(BoundsArgs),
    /// Run plant, trigger and actuator in one process in virtual time with the exact delay tau,
    /// and check the run against the theorem.
    #[command(after_help = EXIT_CODES)]
    Simulate(SimulateArgs),
    /// Run the real loop: plant, trigger and actuator as three processes over iceoryx2 shared
    /// memory, in wall-clock or accelerated time, with every hop and every impulse's real delay
    /// measured against the admissible bound.
    #[command(after_help = RUN_EXIT_CODES)]
    Run(RunCommandArgs),
    /// Scenario files: `etic scenario show` prints the effective scenario (file, then flags).
    #[command(subcommand)]
    Scenario(ScenarioCommand),
    /// Step one parameter (tau, delta, a or b) over an even grid and simulate every point in one
    /// process, in parallel over the cores: where the loop stays stable, beside where the
    /// theorem's conditions hold and, for tau, the theorem's tau_max.
    #[command(after_help = SWEEP_EXIT_CODES)]
    Sweep(SweepArgs),
    /// Benchmarks that print figures (`etic bench latency`, `etic bench sim-speed`); runs the
    /// `etic-bench` binary next to `etic` with the rest of the command line.
    Bench {
        /// The benchmark and its flags (see `etic bench --help`).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

const RUN_EXIT_CODES: &str = "Exit codes: 0 the run completed and the guarantee held (every real \
delay below tau_max, stable); 1 it completed but a bound was violated or the loop went unstable; \
2 bad input; 3 a process or the machine failed; 130 interrupted by Ctrl-C (the report covers what ran).";

const SWEEP_EXIT_CODES: &str = "Exit codes: 0 every point ran (a sweep is an exploration: a point \
where the loop is not stable or the theorem's conditions fail is a finding, shown in the table, not \
a failure); 2 bad input (a value of the grid that the scenario refuses, e.g. a negative tau or \
--param delta with etm1, included); 3 a point could not be run or an output could not be written.";

/// Flags of `etic sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The parameter to step; it replaces the scenario flag of the same name.
    #[arg(long, value_enum)]
    param: crate::sweep::SweepParam,
    /// First value of the grid.
    #[arg(long, allow_hyphen_values = true)]
    from: f64,
    /// Last value of the grid (included).
    #[arg(long, allow_hyphen_values = true)]
    to: f64,
    /// Number of evenly spaced values, both ends included (2 to 10000).
    #[arg(long, allow_hyphen_values = true)]
    steps: usize,
    /// Print one JSON document on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Write the stability map (impulses against the parameter, stable or not, inside the
    /// theorem's conditions or not) to this file: SVG or PNG, by its extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    plot: Option<PathBuf>,
    /// Write the stability map into DIR (created if missing) as stability.svg and stability.png.
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<PathBuf>,
    /// Message faults injected at every point, repeatable: CHANNEL:SPEC as for `etic simulate`
    /// (a scenario file's [faults] tables apply too, under these).
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
    /// No progress line on stderr (it is shown only when stderr is a terminal).
    #[arg(long, short)]
    quiet: bool,
}

/// Wall seconds a killed process is given to start again and rejoin before the run ends.
const KILL_REJOIN_WALL_S: f64 = 0.2;

/// Flags of `etic run`.
#[derive(Debug, Args)]
pub struct RunCommandArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    run: RunArgs,
    /// Print the merged JSON report on stdout instead of the summary.
    #[arg(long)]
    json: bool,
    /// Also write the merged JSON report to this file.
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// Write every histogram as HdrHistogram percentile-distribution text (.hgrm) into DIR.
    #[arg(long, value_name = "DIR")]
    histograms: Option<PathBuf>,
    /// Write the run's figures into DIR (created if missing), each as SVG and PNG:
    /// real-delay (histogram of every impulse's real delay against tau and tau_max) and latency
    /// (per-hop latency percentiles from the report's summaries).
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<PathBuf>,
    /// Message faults, repeatable: CHANNEL:SPEC as for `etic simulate`; each process injects
    /// those of the channel it sends on, delays measured on the model clock.
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
    /// Kill a process at model time T [model s] with SIGKILL, repeatable; the launcher restarts
    /// it at once and it resumes from its journal: the plant integrates on from the state after
    /// its last impulse, the trigger keeps its event numbers and awaits the impulse in flight,
    /// the actuator loses the snapshots it held. ROLE is plant, trigger or actuator.
    #[arg(long, value_name = "ROLE@T")]
    kill: Vec<String>,
    /// Stop a process at model time T with SIGSTOP for D of model time, then SIGCONT [model s],
    /// repeatable; e.g. --pause actuator@2.5:0.1.
    #[arg(long, value_name = "ROLE@T:D")]
    pause: Vec<String>,
    /// No live status line on stderr (it is shown only when stderr is a terminal).
    #[arg(long, short)]
    quiet: bool,
}

/// Flags of `etic bounds`.
#[derive(Debug, Args)]
pub struct BoundsArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Print one JSON document on stdout instead of text.
    #[arg(long)]
    json: bool,
}

/// `etic scenario ...`.
#[derive(Debug, Subcommand)]
pub enum ScenarioCommand {
    /// Print the effective scenario, run settings and faults as a scenario file: the file given
    /// with --scenario, overridden by the flags, with every default filled in. What it prints
    /// loads back to the same run.
    Show(ShowArgs),
}

/// Flags of `etic scenario show`.
#[derive(Debug, Args)]
pub struct ShowArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    run: RunArgs,
    /// Message faults, repeatable: CHANNEL:SPEC as for `etic simulate`.
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
    /// Print one JSON document on stdout instead of TOML.
    #[arg(long)]
    json: bool,
}

/// Flags of `etic simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Print the JSON report on stdout instead of the summary.
    #[arg(long)]
    json: bool,
    /// Write the paper's figure (||x(t)|| against the threshold line) to this file: SVG or PNG,
    /// by its extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    plot: Option<PathBuf>,
    /// Write the figures into DIR (created if missing), each as SVG and PNG: trajectory (the
    /// paper's figure) and components (every state component x_i(t), impulses marked).
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<PathBuf>,
    /// Write the recorded trajectory to this CSV file: header t,x1,..,xN,V,threshold, one row per
    /// recorded point (two at each impulse time, before and after the jump).
    #[arg(long, value_name = "FILE.csv")]
    csv: Option<PathBuf>,
    /// No progress bar on stderr (it is drawn only when stderr is a terminal).
    #[arg(long, short)]
    quiet: bool,
    /// Inject message faults in virtual time, repeatable: CHANNEL:SPEC with CHANNEL state,
    /// snapshot or impulse and SPEC a comma list of delay=D, jitter=D [model s], drop=P, dup=P,
    /// reorder=P (not on state) and seed=N; e.g. --fault impulse:delay=0.005,jitter=0.002,seed=7.
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
}

/// Why a command could not do its work.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// An output path cannot be written.
    #[error("--{flag} {path}: {reason}")]
    BadOutputPath {
        /// The flag.
        flag: &'static str,
        /// The path given.
        path: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A fault specification is invalid.
    #[error(transparent)]
    Fault(#[from] etic_common::faults::FaultParseError),
    /// A process fault is invalid.
    #[error(transparent)]
    ProcessFault(#[from] etic_common::process_faults::ProcessFaultError),
    /// A process fault the run cannot carry out: a pause the peers would not wait out, or a
    /// kill too close to the horizon for the process to rejoin.
    #[error("{0}")]
    BadProcessFault(String),
    /// The sweep flags, or a value of the grid, are invalid.
    #[error(transparent)]
    Sweep(#[from] crate::sweep::SweepError),
    /// A point of a sweep did not finish.
    #[error(transparent)]
    SweepRun(#[from] crate::sweep::SweepRunError),
    /// The run flags are invalid.
    #[error(transparent)]
    Run(#[from] RunArgsError),
    /// The loop could not be launched.
    #[error(transparent)]
    Launch(#[from] crate::launch::LaunchError),
    /// Writing an output failed.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The report could not be written to stdout (other than to a closed pipe).
    #[error("writing the report to stdout: {0}")]
    Stdout(std::io::Error),
    /// A figure could not be written.
    #[error(transparent)]
    Figure(#[from] crate::figures::FigureError),
}

impl CliError {
    /// The exit code this error maps to.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Scenario(_)
            | Self::Run(_)
            | Self::Fault(_)
            | Self::ProcessFault(_)
            | Self::BadProcessFault(_)
            | Self::Sweep(_)
            | Self::BadOutputPath { .. } => 2,
            Self::Launch(e) => e.exit_code(),
            Self::Write { .. } | Self::Stdout(_) | Self::Figure(_) | Self::SweepRun(_) => 3,
        }
    }
}

/// Checks before any work that an output file can be created, so bad input fails fast and leaves
/// nothing behind. `extensions` are the accepted ones, without the dot.
fn check_output_path(flag: &'static str, path: &Path, extensions: &[&str]) -> Result<(), CliError> {
    let bad = |reason: String| CliError::BadOutputPath {
        flag,
        path: path.display().to_string(),
        reason,
    };
    let extension = path.extension().and_then(|e| e.to_str());
    if !extensions.iter().any(|e| Some(*e) == extension) {
        let names: Vec<String> = extensions.iter().map(|e| format!(".{e}")).collect();
        return Err(bad(format!(
            "expected a file name ending in {}",
            names.join(" or ")
        )));
    }
    if path.is_dir() {
        return Err(bad("is a directory, expected a file".into()));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(bad(format!(
            "directory {} does not exist",
            parent.display()
        )));
    }
    writable_dir(parent).map_err(bad)
}

/// Whether files can be created in `dir` (an existing directory). `access(W_OK)` is not
/// enough: root passes it everywhere, even in `/proc`. So a probe file of unguessable name is
/// created exclusively (`O_EXCL`, never following a planted link) and removed at once: a
/// read-only file system, a directory without write permission for this user, or one that
/// takes no files is refused before the run, not after it.
fn writable_dir(dir: &Path) -> Result<(), String> {
    // A probe of random name created exclusively (tempfile's O_EXCL, mode 0600) and removed at
    // once: `access(W_OK)` says yes to root even where a write fails, and a guessable probe name
    // could be planted.
    tempfile::Builder::new()
        .prefix(".etic-probe-")
        .tempfile_in(dir)
        .map(drop)
        .map_err(|e| format!("directory {} is not writable: {e}", dir.display()))
}

/// Checks before the run that the directory a flag names can be written by the processes: it is
/// a writable directory, or it does not exist yet and its nearest existing ancestor is one (the
/// processes create it). Nothing is created here.
fn check_output_dir(flag: &'static str, dir: &Path) -> Result<(), CliError> {
    let bad = |reason: String| CliError::BadOutputPath {
        flag,
        path: dir.display().to_string(),
        reason,
    };
    if dir.exists() {
        if !dir.is_dir() {
            return Err(bad("exists and is not a directory".into()));
        }
        return writable_dir(dir).map_err(bad);
    }
    let ancestor = dir
        .ancestors()
        .skip(1)
        .map(|a| {
            if a.as_os_str().is_empty() {
                Path::new(".")
            } else {
                a
            }
        })
        .find(|a| a.exists())
        .unwrap_or(Path::new("."));
    if !ancestor.is_dir() {
        return Err(bad(format!(
            "{} exists and is not a directory",
            ancestor.display()
        )));
    }
    writable_dir(ancestor).map_err(bad)
}

/// Checks before any work that `--plot-dir` can hold the figures: a path that exists and is not a
/// directory is bad input, and so is one whose nearest existing ancestor is not a directory. A
/// missing directory is made only when the figures are written, so a run that is refused or fails
/// before leaves nothing behind.
pub fn check_plot_dir(dir: &Path) -> Result<(), CliError> {
    check_output_dir("plot-dir", dir)
}

/// Writes `contents` to a temporary file beside `path`, then renames it into place: a reader never
/// sees a half-written file.
/// The temporary file has a random name and is created exclusively, so a symlink another user
/// planted in a shared directory is never followed (see [`etic_common::output_file`]).
pub fn write_atomically(path: &Path, contents: &[u8]) -> Result<(), CliError> {
    etic_common::output_file::write_atomically(path, contents).map_err(|source| CliError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Writes `text` to stdout, where every report goes: `print!` panics when stdout fails. A reader
/// that stopped reading (`etic simulate --json | head -c 10`: a closed pipe) is not an error of
/// the run: the rest is dropped quietly and the command still exits with its verdict, as if the
/// reader had read it all (so `PIPESTATUS` keeps the verdict). Any other write error (stdout on
/// a full disk, `/dev/full`) means the report is lost: one line and exit 3.
fn emit(text: &str) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(CliError::Stdout(e)),
        _ => Ok(()),
    }
}

fn print_json<T: serde::Serialize>(value: &T) -> Result<(), CliError> {
    // Serialising our own report types cannot fail: they hold no maps with non-string keys.
    let text = serde_json::to_string_pretty(value).unwrap_or_default();
    emit(&format!("{text}\n"))
}

/// The scenario with its file, the fault flags laid over the file's `[faults]`, and the run
/// flags over its `[run]`. Commands that do not run the loop still pass (default) run flags, so
/// a mistake anywhere in a file is reported wherever the file is used.
fn resolve_all(
    scenario: &ScenarioArgs,
    fault_flags: &[String],
    run: &RunArgs,
) -> Result<(ResolvedScenario, FaultPlan, RunSettings), CliError> {
    let resolved = scenario.resolve()?;
    let faults = FaultPlan::parse_over_file(fault_flags, resolved.file.as_ref())?;
    faults.check_horizon(resolved.scenario.horizon)?;
    let settings = run.validate_in(&resolved.scenario, resolved.file.as_ref())?;
    Ok((resolved, faults, settings))
}

/// Runs a parsed command and returns its exit code.
pub fn run(cli: Cli) -> Result<u8, CliError> {
    match cli.command {
        Command::Bounds(args) => {
            let scenario = resolve_all(&args.scenario, &[], &RunArgs::default())?
                .0
                .scenario;
            let report = bounds_report(&scenario);
            if args.json {
                print_json(&report)?;
            } else {
                emit(&bounds_text(&scenario, &report))?;
            }
            Ok(if report.bounds.admissible { 0 } else { 1 })
        }
        Command::Simulate(args) => {
            let (resolved, faults, _) =
                resolve_all(&args.scenario, &args.fault, &RunArgs::default())?;
            let scenario = resolved.scenario;
            if let Some(path) = &args.plot {
                check_output_path("plot", path, FIGURE_EXTENSIONS)?;
            }
            if let Some(path) = &args.csv {
                check_output_path("csv", path, &["csv"])?;
            }
            if let Some(dir) = &args.plot_dir {
                check_plot_dir(dir)?;
            }
            let record = args.plot.is_some() || args.csv.is_some() || args.plot_dir.is_some();
            let mut status = crate::progress::StatusLine::new(args.quiet);
            let horizon = scenario.horizon;
            let (report, outcome) =
                crate::report::simulate_observed(&scenario, record, &faults, &mut |t| {
                    status.update(|| {
                        format!(
                            "{} t {t:.1}/{horizon} model s",
                            crate::progress::bar(t, horizon, 20)
                        )
                    })
                });
            status.finish();
            if let Some(t) = outcome.trajectory_truncated_at {
                eprintln!(
                    "etic: warning: the trajectory's recording stopped at t = {t} after {} \
                     points, the most a run records; the figures and the CSV end there (a \
                     shorter --horizon records all of it)",
                    crate::simulate::MAX_TRAJECTORY_POINTS
                );
            }
            let title = format!("{scenario}");
            let trajectory = || {
                TrajectoryFigure {
                    title: &title,
                    trajectory: &outcome.trajectory,
                    events: &report.events,
                    line: scenario.line,
                    horizon: scenario.horizon,
                }
                .to_svg()
            };
            let mut figures = FigureWriter::new();
            if let Some(path) = &args.plot {
                figures.write(path, &trajectory())?;
            }
            if let Some(dir) = &args.plot_dir {
                figures.write_both(dir, "trajectory", &trajectory())?;
                let components = crate::figures::components_plot::ComponentsFigure {
                    title: &title,
                    trajectory: &outcome.trajectory,
                    events: &report.events,
                    horizon: scenario.horizon,
                }
                .to_svg();
                figures.write_both(dir, "components", &components)?;
            }
            if let Some(path) = &args.csv {
                let csv = crate::report::trajectory_csv::trajectory_csv(
                    &outcome.trajectory,
                    scenario.plant.dim(),
                    scenario.line,
                );
                write_atomically(path, csv.as_bytes())?;
            }
            if args.json {
                print_json(&report)?;
            } else {
                let mut text = simulation_text(&scenario, &report);
                if let Some(line) = figures.summary_line() {
                    text.push_str(&format!("{line}\n"));
                }
                if let Some(path) = &args.csv {
                    text.push_str(&format!("  trajectory: {}\n", path.display()));
                }
                emit(&text)?;
            }
            Ok(report.exit_code())
        }
        Command::Run(args) => run_loop_command(args),
        Command::Scenario(ScenarioCommand::Show(args)) => {
            let mut run = args.run.clone();
            if run.run_id.is_none() {
                run.run_id = Some("show".into());
            }
            let (resolved, faults, settings) = resolve_all(&args.scenario, &args.fault, &run)?;
            let text =
                etic_common::scenario_file::effective_toml(&resolved.scenario, &settings, &faults);
            if args.json {
                // The same document as JSON: parse our own TOML back as a generic table.
                let table: toml::Table = toml::from_str(&text).unwrap_or_default();
                print_json(&table)?;
            } else {
                emit(&text)?;
            }
            Ok(0)
        }
        Command::Sweep(args) => run_sweep_command(&args),
        Command::Bench { args } => run_bench(&args),
    }
}

fn run_sweep_command(args: &SweepArgs) -> Result<u8, CliError> {
    use crate::sweep::{SweepPlan, SweepSpec};
    let plan = SweepPlan::new(
        &args.scenario,
        SweepSpec {
            param: args.param,
            from: args.from,
            to: args.to,
            steps: args.steps,
        },
    )?;
    let mut plan = plan;
    plan.faults = resolve_all(&args.scenario, &args.fault, &RunArgs::default())?.1;
    if let Some(path) = &args.plot {
        check_output_path("plot", path, FIGURE_EXTENSIONS)?;
    }
    if let Some(dir) = &args.plot_dir {
        check_plot_dir(dir)?;
    }
    let n = plan.points.len();
    let mut status = crate::progress::StatusLine::new(args.quiet);
    let text = |done: usize| {
        format!(
            "{} {done}/{n} points",
            crate::progress::bar(done as f64, n as f64, 20)
        )
    };
    status.update(|| text(0));
    let report = crate::sweep::run(&plan, crate::sweep::default_workers(), &mut |done| {
        status.update(|| text(done));
    })?;
    status.finish();
    let mut figures = FigureWriter::new();
    if args.plot.is_some() || args.plot_dir.is_some() {
        let title = format!("{} swept: {}", args.param.name(), plan.fixed_text());
        let svg = crate::figures::sweep_plot::SweepFigure {
            title: &title,
            axis_label: &args.param.label(),
            report: &report,
        }
        .to_svg();
        if let Some(path) = &args.plot {
            figures.write(path, &svg)?;
        }
        if let Some(dir) = &args.plot_dir {
            figures.write_both(dir, "stability", &svg)?;
        }
    }
    if args.json {
        print_json(&report)?;
    } else {
        let mut text = crate::sweep::sweep_text(&plan, &report);
        if let Some(line) = figures.summary_line() {
            text.push_str(&format!("{line}\n"));
        }
        emit(&text)?;
    }
    // Unstable or inadmissible points are findings of the exploration, not failures.
    Ok(0)
}

fn run_bench(args: &[String]) -> Result<u8, CliError> {
    let path = crate::launch::find_binary("etic-bench")?;
    // The bench replaces this process (same pid, same signals, same exit code): a wrapper left
    // waiting could be killed alone and leave the bench running.
    use std::os::unix::process::CommandExt as _;
    let source = std::process::Command::new(&path).args(args).exec();
    Err(CliError::Launch(crate::launch::LaunchError::Spawn {
        role: "etic-bench",
        source,
    }))
}

fn run_loop_command(args: RunCommandArgs) -> Result<u8, CliError> {
    let mut run = args.run.clone();
    if run.run_id.is_none() {
        run.run_id = Some(RunId::fresh().to_string());
    }
    let (resolved, faults, settings) = resolve_all(&args.scenario, &args.fault, &run)?;
    let explicit_interval = run.sample_interval.is_some()
        || resolved
            .file
            .as_ref()
            .is_some_and(|f| f.file.run.sample_interval.is_some());
    let scenario = resolved.scenario;
    settings.check_servable(&scenario, explicit_interval)?;
    let process_faults = etic_common::process_faults::ProcessFaultPlan::parse(
        &args.kill,
        &args.pause,
        scenario.horizon,
    )?;
    // A process stopped for longer than the stall timeout is given up on by its peers: such a
    // pause can only end the run as a failure, so it is refused here.
    for f in &process_faults.faults {
        // A killed process needs a moment of wall time to start again and rejoin; one killed in
        // the run's last moment would miss the end of the run and hang its peers.
        let rejoin = KILL_REJOIN_WALL_S * settings.speed;
        if f.action == etic_common::process_faults::ProcessAction::Kill
            && f.at + rejoin >= scenario.horizon
        {
            return Err(CliError::BadProcessFault(format!(
                "{f}: too close to the horizon {}: a restarted process needs about \
                 {KILL_REJOIN_WALL_S} s of wall time ({rejoin} model s at speed {}) to rejoin \
                 before the run ends",
                scenario.horizon, settings.speed
            )));
        }
        if let etic_common::process_faults::ProcessAction::Pause { duration } = f.action {
            let wall = duration / settings.speed;
            let stall = settings.stall_timeout_ns as f64 / 1e9;
            if wall >= stall {
                use etic_common::process_faults::short;
                return Err(CliError::BadProcessFault(format!(
                    "{f}: {} model s is {} s of wall time at speed {}, not shorter than the \
                     stall timeout ({stall} s) after which the peers give up; raise \
                     --stall-timeout or shorten the pause",
                    short(duration),
                    short(wall),
                    settings.speed
                )));
            }
        }
    }
    if let Some(path) = &args.report {
        check_output_path("report", path, &["json"])?;
    }
    if let Some(dir) = &args.histograms {
        check_output_dir("histograms", dir)?;
    }
    if let Some(dir) = &args.plot_dir {
        check_plot_dir(dir)?;
    }
    etic_common::ipc::signals::install_stop_handler();
    etic_common::ipc::run::quiet_transport_logs();
    let ctx = RunContext::new(scenario, settings).with_faults(faults);
    let mut status = crate::progress::StatusLine::new(args.quiet);
    let (horizon, tau, tau_max) = (
        ctx.scenario.horizon,
        ctx.scenario.tau,
        ctx.scenario.analysis().tau_max,
    );
    let launched = crate::launch::launch(
        &ctx,
        args.histograms.as_deref(),
        &process_faults,
        &mut |s| status.update(|| crate::progress::run_status(s, horizon, tau, tau_max)),
    )?;
    status.finish();
    for child in &launched.children {
        for line in child.stderr.lines() {
            eprintln!("  [{}] {line}", child.role.as_str());
        }
    }
    let report = crate::report::run::merge(&ctx, &launched, &process_faults);
    let json = serde_json::to_string_pretty(&report).unwrap_or_default();
    if let Some(path) = &args.report {
        write_atomically(path, format!("{json}\n").as_bytes())?;
    }
    let mut figures = FigureWriter::new();
    if let Some(dir) = &args.plot_dir {
        write_run_figures(&mut figures, dir, &ctx, &report)?;
    }
    if args.json {
        emit(&format!("{json}\n"))?;
    } else {
        let mut text = crate::report::run::run_text(&ctx, &report);
        if let Some(line) = figures.summary_line() {
            text.push_str(&format!("{line}\n"));
        }
        emit(&text)?;
    }
    Ok(report.exit_code())
}

/// The figures of a real-loop run: its report has no trajectory (the plant does not send one
/// back), so these are the real delays and the per-hop latencies.
fn write_run_figures(
    figures: &mut FigureWriter,
    dir: &Path,
    ctx: &RunContext,
    report: &crate::report::run::RunReport,
) -> Result<(), CliError> {
    use crate::figures::run_plot::{real_delays, LatencyFigure, RealDelayFigure};
    let delays = real_delays(report);
    let title = format!(
        "real delay of each impulse: {}, tau = {}, speed {}",
        report.trigger, ctx.scenario.tau, report.params.speed
    );
    let svg = RealDelayFigure::of(&title, report, &delays).to_svg();
    figures.write_both(dir, "real-delay", &svg)?;
    let title = format!(
        "one-way latency per hop: run {} at speed {}",
        report.params.run_id, report.params.speed
    );
    let hops = LatencyFigure::hops_of(report);
    let svg = LatencyFigure {
        title: &title,
        hops: &hops,
    }
    .to_svg();
    Ok(figures.write_both(dir, "latency", &svg)?)
}

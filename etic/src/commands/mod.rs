//! The `etic` command line: the subcommands (one module each), the error every command returns,
//! and what they share (output checks, printing); exit codes follow the project's conventions
//! (0 guarantee held, 1 bound violated or unstable, 2 bad input, 3 failure).

use crate::figures::plot::TrajectoryFigure;
pub use crate::figures::{FigureWriter, FIGURE_EXTENSIONS};
use crate::report::{bounds_report, bounds_text, simulation_text};
use clap::{Args, Parser, Subcommand};
use etic_common::ipc::run::{RunArgs, RunArgsError, RunContext, RunSettings};
use etic_spec::process_faults::ProcessFaultArgs;
use etic_spec::resolve::{ResolvedRun, RunFlags, RunSpecError};
use etic_spec::scenario::{ScenarioArgs, ScenarioError};
use std::path::{Path, PathBuf};

mod bench;
mod bounds;
mod campaign;
mod replay;
mod run;
mod scenario;
mod simulate;
mod sweep;
mod watch;

pub use bounds::BoundsArgs;
pub use campaign::CampaignArgs;
pub use replay::ReplayArgs;
pub use run::RunCommandArgs;
pub use scenario::{ScenarioCommand, ShowArgs};
pub use simulate::SimulateArgs;
pub use sweep::SweepArgs;
pub use watch::WatchArgs;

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
    /// Re-simulate a recording (`etic run --record FILE.mcap`) in virtual time with the event
    /// times and delays the real run had, and compare: per event the state the trigger
    /// snapshotted, per impulse the state after the jump, and every sample of the trajectory.
    #[command(after_help = REPLAY_EXIT_CODES)]
    Replay(ReplayArgs),
    /// Watch a running loop from another terminal, read-only (the loop never waits for the
    /// watcher): per-channel rates, per-hop latencies over the last seconds, events, impulses,
    /// the largest real delay against tau_max; without a run id, the live runs.
    #[command(after_help = WATCH_EXIT_CODES)]
    Watch(WatchArgs),
    /// Scenario files: `etic scenario show` prints the effective scenario (file, then flags);
    /// `etic scenario wire` the run's wire card, for a process of your own (docs/wire.md).
    #[command(subcommand)]
    Scenario(ScenarioCommand),
    /// Step one parameter (tau, delta, a or b) over an even grid and simulate every point in one
    /// process, in parallel over the cores: where the loop stays stable, beside where the
    /// theorem's conditions hold and, for tau, the theorem's tau_max.
    #[command(after_help = SWEEP_EXIT_CODES)]
    Sweep(SweepArgs),
    /// Check the theorems on many random systems: draw --systems N plants (linear family and
    /// formula plants), certify their constants, pick trigger parameters inside the theorem's
    /// conditions, simulate, and check every promise; each broken one is a counterexample, kept
    /// as a scenario file (docs/campaign.md). `etic campaign merge` joins sharded runs.
    #[command(after_help = CAMPAIGN_EXIT_CODES)]
    Campaign(CampaignArgs),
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

const REPLAY_EXIT_CODES: &str = "Exit codes: 0 real and replay agree within the tolerance the \
run's integrator tolerances give; 1 they part (the first disagreement is named); 2 bad input (not \
an MCAP file, a truncated one, one from another etic version, no such file).";

const WATCH_EXIT_CODES: &str = "Exit codes: 0 the list was printed, or the watched run ended (its \
final line printed) or the watcher was interrupted; 2 bad input (no running run with that id, a \
bad --interval or --window). With --json stdout carries JSON lines: one document per refresh.";

const SWEEP_EXIT_CODES: &str = "Exit codes: 0 every point ran (a sweep is an exploration: a point \
where the loop is not stable or the theorem's conditions fail is a finding, shown in the table, not \
a failure); 2 bad input (a value of the grid that the scenario refuses, e.g. a negative tau or \
--param delta with etm1, included); 3 a point could not be run or an output could not be written.";

const CAMPAIGN_EXIT_CODES: &str = "Exit codes: 0 no counterexample of the certificate's kind \
nor of the theorem's (those of the integrator's tolerance are reported only); 1 a counterexample of \
either kind; 2 bad input (also for merge: reports of different campaigns, a shard missing); 3 a run \
failed or a file could not be written.";

/// Why a command could not do its work.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// An output path cannot be written.
    #[error(transparent)]
    BadOutputPath(#[from] crate::output_paths::BadOutputPath),
    /// A fault specification is invalid.
    #[error(transparent)]
    Fault(#[from] etic_spec::faults::FaultParseError),
    /// A process fault is invalid.
    #[error(transparent)]
    ProcessFault(#[from] etic_spec::process_faults::ProcessFaultError),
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
    /// This user's iceoryx2 root is not private.
    #[error(transparent)]
    Root(#[from] etic_common::ipc::run::PrivateRootError),
    /// Writing an output failed.
    #[error("writing {path}: {source}")]
    Write {
        /// The file.
        path: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The report could not be written to stdout (other than to a closed pipe).
    #[error(transparent)]
    Stdout(#[from] etic_common::report_out::StdoutError),
    /// A figure could not be written.
    #[error(transparent)]
    Figure(#[from] crate::figures::FigureError),
    /// The recording could not be finished.
    #[error(transparent)]
    Record(#[from] etic_record::RecordError),
    /// A file is not a recording etic can read.
    #[error(transparent)]
    Recording(#[from] etic_record::read::ReadError),
    /// A recording that cannot be replayed.
    #[error("{0}")]
    BadRecording(String),
    /// `etic watch` cannot watch what it was asked to.
    #[error("{0}")]
    BadWatch(String),
    /// A campaign could not finish.
    #[error(transparent)]
    Campaign(#[from] crate::campaign::CampaignError),
    /// Campaign reports that cannot be merged.
    #[error(transparent)]
    Merge(#[from] crate::campaign::report::MergeError),
    /// Flags that do not go together, or a value out of its range.
    #[error("{0}")]
    Usage(String),
    /// `etic watch` failed while attaching or watching (the transport, not the user's input).
    #[error("{0}")]
    WatchFailed(String),
}

impl From<RunSpecError> for CliError {
    fn from(e: RunSpecError) -> Self {
        match e {
            RunSpecError::Scenario(e) => Self::Scenario(e),
            RunSpecError::Run(e) => Self::Run(e),
            RunSpecError::Fault(e) => Self::Fault(e),
            RunSpecError::ProcessFault(e) => Self::ProcessFault(e),
        }
    }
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
            | Self::BadOutputPath(_)
            | Self::Recording(_)
            | Self::BadRecording(_)
            | Self::BadWatch(_)
            | Self::Merge(_)
            | Self::Usage(_) => 2,
            Self::Launch(e) => e.exit_code(),
            Self::Stdout(e) => e.exit_code(),
            Self::Root(e) => e.exit_code(),
            Self::Record(e) if e.is_bad_input() => 2,
            Self::Write { .. }
            | Self::Figure(_)
            | Self::SweepRun(_)
            | Self::Campaign(_)
            | Self::Record(_)
            | Self::WatchFailed(_) => 3,
        }
    }
}

pub use crate::output_paths::{check_output_dir, check_output_path, check_plot_dir};

/// Writes `contents` to a temporary file beside `path`, then renames it into place: a reader never
/// sees a half-written file.
/// The temporary file has a random name and is created exclusively, so a symlink another user
/// planted in a shared directory is never followed (see [`etic_spec::output_file`]).
pub fn write_atomically(path: &Path, contents: &[u8]) -> Result<(), CliError> {
    etic_spec::output_file::write_atomically(path, contents).map_err(|source| CliError::Write {
        path: path.display().to_string(),
        source,
    })
}

/// Writes `text` to stdout, where every report goes, under etic's one policy
/// ([`etic_common::report_out`]): a reader that went away is a quiet end with the verdict, a
/// stdout not open for writing exit 2, a failed write (a full disk) exit 3.
fn emit(text: &str) -> Result<(), CliError> {
    Ok(etic_common::report_out::write_report(text)?)
}

fn print_json<T: serde::Serialize>(value: &T) -> Result<(), CliError> {
    // Serialising our own report types cannot fail: they hold no maps with non-string keys.
    let text = serde_json::to_string_pretty(value).unwrap_or_default();
    emit(&format!("{text}\n"))
}

/// The run the flags describe, each over its part of the scenario file. Commands that do not run
/// the loop still pass (default) run flags, so a mistake anywhere in a file is reported wherever
/// the file is used.
fn resolve_all(
    scenario: &ScenarioArgs,
    fault_flags: &[String],
    run: &RunArgs,
    process_faults: &ProcessFaultArgs,
) -> Result<ResolvedRun, CliError> {
    Ok(ResolvedRun::resolve(RunFlags {
        scenario,
        run,
        faults: fault_flags,
        kills: &process_faults.kill,
        pauses: &process_faults.pause,
    })?)
}

/// Runs a parsed command and returns its exit code.
pub fn run(cli: Cli) -> Result<u8, CliError> {
    // A campaign certifies on many threads at once: its own status line says how it goes.
    if !matches!(cli.command, Command::Campaign(_)) {
        etic_model::formula_plant::report_certification_progress(crate::progress::certify_status);
    }
    match cli.command {
        Command::Bounds(args) => bounds::run(&args),
        Command::Simulate(args) => simulate::run(&args),
        Command::Run(args) => run::run(args),
        Command::Replay(args) => replay::run(&args),
        Command::Watch(args) => watch::run(&args),
        Command::Scenario(ScenarioCommand::Show(args)) => scenario::show(&args),
        Command::Scenario(ScenarioCommand::Wire(args)) => scenario::wire(&args),
        Command::Sweep(args) => sweep::run(&args),
        Command::Campaign(args) => campaign::run(&args),
        Command::Bench { args } => bench::run(&args),
    }
}

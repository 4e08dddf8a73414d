//! What every role process shares around its loop: the command line of the three binaries, the
//! report each prints as JSON when it ends, histogram files, and the mapping to exit codes.

use super::latency::{LatencyHistogram, LatencySummary};
use super::ports::{ConnectError, TransferError};
use super::run::{quiet_transport_logs, Role, RunArgs, RunArgsError, RunContext};
use super::signals::install_stop_handler;
// The journaled records are the journal's; the report parts hold them.
pub use super::journal::{AppliedImpulse, DetectedEvent};
use crate::scenario::ScenarioArgs;
use clap::Parser;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Command line of the `plant`, `trigger` and `actuator` binaries.
#[derive(Debug, Parser)]
pub struct RoleCli {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    run: RunArgs,
    /// Print the process report as one JSON document on stdout when the run ends.
    #[arg(long)]
    json: bool,
    /// Write each histogram as HdrHistogram percentile-distribution text (`.hgrm`) into DIR.
    #[arg(long, value_name = "DIR")]
    histograms: Option<PathBuf>,
    /// Message faults, repeatable: CHANNEL:SPEC (see `etic simulate --help`); each process
    /// injects those of the channel it sends on. Every process of a run must be given the same
    /// (`etic run` hands its children one run spec, `--spec FILE`, that holds them all).
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
    /// Append one JSON line per event to FILE, written so that it survives a SIGKILL (`etic run`
    /// gives each process one, and restarts a killed process with --resume).
    #[arg(long, value_name = "FILE")]
    journal: Option<PathBuf>,
    /// Go on from the journal of this role's killed predecessor instead of starting the run: the
    /// plant from the state after its last impulse, on the run's clock; the trigger with its event
    /// count and the impulse it was waiting for.
    #[arg(long, requires = "journal")]
    resume: bool,
}

/// How a process's part of the run ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ProcessStatus {
    /// Reached the end of the run.
    Completed,
    /// Stopped by SIGINT/SIGTERM.
    Interrupted,
    /// Failed; the message names the cause.
    Failed {
        /// What went wrong.
        message: String,
    },
}

/// Why a role could not run.
#[derive(Debug, thiserror::Error)]
pub enum RoleError {
    /// Bad flags or a bad run spec.
    #[error(transparent)]
    Spec(#[from] crate::run_spec::RunSpecError),
    /// Run settings the loop cannot serve.
    #[error(transparent)]
    Run(#[from] RunArgsError),
    /// No run id, neither as a flag nor in the run spec.
    #[error(
        "--run-id is required: the plant, trigger and actuator of a run meet by it (choose one \
         other users cannot guess; `etic run` makes a random one)"
    )]
    NoRunId,
    /// Ports could not be opened (includes a scenario that differs from the run's).
    #[error(transparent)]
    Connect(#[from] ConnectError),
    /// A message could not be moved.
    #[error(transparent)]
    Transfer(#[from] TransferError),
    /// A peer did not show up or went silent.
    #[error(transparent)]
    Peer(#[from] PeerError),
    /// The plant's integrator failed.
    #[error("integrator failed")]
    Integrator(#[from] crate::integrator::StepError),
    /// The journal could not be written or resumed from.
    #[error(transparent)]
    Journal(#[from] super::journal::JournalError),
}

/// How a peer let a role down.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PeerError {
    /// The peer was there and left.
    #[error(
        "the {peer} is gone (its process died or closed its port) and did not come back within \
         {grace_s:.1} s"
    )]
    Gone {
        /// The peer's role.
        peer: &'static str,
        /// How long it was waited for [wall s].
        grace_s: f64,
    },
    /// No state sample arrived for too long.
    #[error("no state sample from the plant for {silent_s:.1} s (hung or stopped)")]
    Silent {
        /// How long nothing came [wall s].
        silent_s: f64,
    },
    /// Peers never joined.
    #[error("the {missing} did not join within {timeout_s} s")]
    DidNotJoin {
        /// The roles missing, joined by "and".
        missing: String,
        /// How long they were waited for [wall s].
        timeout_s: u64,
    },
}

/// `e` and every error behind it, joined by ": " (what a user reads: our error says what failed,
/// its sources why).
pub fn with_causes(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut next = e.source();
    while let Some(cause) = next {
        text.push_str(": ");
        text.push_str(&cause.to_string());
        next = cause.source();
    }
    text
}

impl RoleError {
    /// Exit code: 2 for bad input (including a refused scenario), 3 for failures.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::Spec(_) | Self::Run(_) | Self::NoRunId => 2,
            Self::Connect(ConnectError::ScenarioMismatch { .. }) => 2,
            Self::Journal(super::journal::JournalError::NothingToResume { .. }) => 2,
            _ => 3,
        }
    }
}

/// Watches whether a peer's port is there. A peer may be absent for a while (it is being
/// restarted after a kill); only one gone for longer than the grace period has died for good.
#[derive(Debug, Clone)]
pub struct PeerPresence {
    peer: &'static str,
    grace_ns: u64,
    absent_since: Option<u64>,
    seen: bool,
}

impl PeerPresence {
    /// Watches `peer`, tolerating `grace_ns` of absence once it has been seen.
    pub fn new(peer: &'static str, grace_ns: u64) -> Self {
        Self {
            peer,
            grace_ns,
            absent_since: None,
            seen: false,
        }
    }

    /// Records whether the peer is there at wall time `now_ns`; fails once it has been gone for
    /// longer than the grace period.
    pub fn observe(&mut self, present: bool, now_ns: u64) -> Result<(), RoleError> {
        if present {
            self.seen = true;
            self.absent_since = None;
            return Ok(());
        }
        if !self.seen {
            return Ok(());
        }
        let since = *self.absent_since.get_or_insert(now_ns);
        if now_ns.saturating_sub(since) > self.grace_ns {
            return Err(PeerError::Gone {
                peer: self.peer,
                grace_s: self.grace_ns as f64 / 1e9,
            }
            .into());
        }
        Ok(())
    }

    /// Whether the peer is absent right now.
    pub fn is_absent(&self) -> bool {
        self.absent_since.is_some()
    }
}

/// The plant's part of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantPart {
    /// Every impulse applied.
    pub impulses: Vec<AppliedImpulse>,
    /// `V` at the end.
    pub final_norm: f64,
    /// Model time reached.
    pub final_time: f64,
    /// `max V/(a e^{-bt})` over step ends and impulses, and where.
    pub envelope_ratio: f64,
    /// Where the envelope ratio peaked.
    pub envelope_t: f64,
    /// Largest `V` in the first and second half of the horizon.
    pub half_peaks: [f64; 2],
    /// Samples published.
    pub samples: u64,
    /// Integrator steps.
    pub steps: u64,
    /// Whether `V` diverged (the run stops).
    pub diverged: bool,
    /// Largest lag of the plant behind the model clock when publishing [model s].
    pub max_lag: f64,
}

/// The trigger's part of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TriggerPart {
    /// Every event.
    pub events: Vec<DetectedEvent>,
    /// State samples received.
    pub samples: u64,
    /// Samples the trigger rule examined (grid points or interpolant evaluations).
    pub rule_samples: u64,
    /// Impulses the trigger gave up on (none applied within its deadline).
    #[serde(default)]
    pub missed_impulses: u64,
}

/// The actuator's part of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuatorPart {
    /// Impulses sent.
    pub fired: u64,
    /// Snapshots still pending when the run ended (due after the horizon).
    pub unfired: u64,
    /// Most snapshots pending at once.
    pub max_pending: usize,
    /// Snapshots that arrived after their fire time.
    pub arrived_late: u64,
}

/// What a process prints when it ends.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProcessReport {
    /// Which role.
    pub role: Role,
    /// Its process id.
    pub pid: u32,
    /// How it ended.
    pub status: ProcessStatus,
    /// Its histograms' summaries, by name.
    pub latency: BTreeMap<String, LatencySummary>,
    /// The plant's figures.
    pub plant: Option<PlantPart>,
    /// The trigger's figures.
    pub trigger: Option<TriggerPart>,
    /// The actuator's figures.
    pub actuator: Option<ActuatorPart>,
    /// Faults this process injected on the channel it sends on.
    pub faults: Vec<crate::faults::FaultRecord>,
    /// The signal (SIGINT, SIGTERM or SIGHUP) that stopped it, when one did: the launcher tells
    /// a stop it asked for from one nobody in the run asked for.
    #[serde(default)]
    pub stop_signal: Option<i32>,
}

/// A role's histograms while it runs: name, histogram, and the divisor for `.hgrm` text (1000 for
/// wall nanoseconds shown in microseconds).
pub type NamedHistograms = Vec<(&'static str, LatencyHistogram, f64)>;

impl ProcessReport {
    /// An empty report of `role` for this process.
    pub fn new(role: Role) -> Self {
        Self {
            role,
            pid: std::process::id(),
            status: ProcessStatus::Completed,
            latency: BTreeMap::new(),
            plant: None,
            trigger: None,
            actuator: None,
            faults: Vec::new(),
            stop_signal: None,
        }
    }

    /// Records how the loop ended: its status when it ended normally, or the error to report.
    pub fn settle(&mut self, outcome: Result<ProcessStatus, RoleError>) -> Option<RoleError> {
        match outcome {
            Ok(status) => {
                self.status = status;
                None
            }
            Err(e) => Some(e),
        }
    }

    /// Adds the summaries of `histograms`.
    pub fn add_histograms(&mut self, histograms: &NamedHistograms) {
        for (name, h, _) in histograms {
            self.latency.insert((*name).to_string(), h.summary());
        }
    }
}

/// Writes `role-name.hgrm` files into `dir`, each through an exclusive temporary file: the names
/// are fixed, so in a shared directory another user could have planted symlinks at them.
pub fn write_histograms(
    dir: &Path,
    role: Role,
    histograms: &NamedHistograms,
) -> std::io::Result<()> {
    std::fs::create_dir_all(dir)?;
    for (name, h, scale) in histograms {
        let path = dir.join(format!("{}-{name}.hgrm", role.as_str()));
        crate::output_file::write_atomically(&path, h.percentile_distribution(*scale).as_bytes())?;
    }
    Ok(())
}

/// The body of a role binary: parses flags, validates, runs `body` and prints the report.
/// `body` returns the report, the histograms, and the error that ended the run early, if any
/// (what [`super::role::run_role`] returns).
pub fn role_main<F>(role: Role, body: F) -> std::process::ExitCode
where
    F: FnOnce(&RunContext) -> super::role::RoleRun,
{
    use std::process::ExitCode;
    let cli = match RoleCli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            let text = e.render().to_string();
            let first = text.lines().next().unwrap_or("invalid arguments");
            eprintln!("{}: {}", role.as_str(), first.trim_start_matches("error: "));
            return ExitCode::from(2);
        }
    };
    let validated = crate::run_spec::ResolvedRun::resolve(crate::run_spec::RunFlags {
        scenario: &cli.scenario,
        run: &cli.run,
        faults: &cli.fault,
        kills: &[],
        pauses: &[],
    })
    .map_err(RoleError::from)
    .and_then(|run| {
        // The three processes of a run meet by its id: a fixed default would be a name another
        // user could guess and block (see `RunId::fresh`), and a fresh one per process would
        // meet no peer.
        if !run.run_id_given {
            return Err(RoleError::NoRunId);
        }
        // A role started by hand gets the launcher's pre-run checks too: a speed or sample
        // interval the loop cannot serve is refused here, not found out after a stall.
        run.settings
            .check_servable(&run.scenario, run.sample_interval_given)?;
        Ok(run)
    });
    let run = match validated {
        Ok(v) => v,
        Err(e) => {
            eprintln!("{}: {}", role.as_str(), with_causes(&e));
            return ExitCode::from(e.exit_code());
        }
    };
    if let Some(dir) = &cli.histograms {
        if dir.exists() && !dir.is_dir() {
            eprintln!(
                "{}: --histograms {}: exists and is not a directory",
                role.as_str(),
                dir.display()
            );
            return ExitCode::from(2);
        }
    }
    install_stop_handler();
    quiet_transport_logs();
    super::clock::tighten_timer_slack();
    let mut ctx = RunContext::of(run);
    ctx.journal = cli.journal.map(|path| super::journal::JournalTarget {
        path,
        resume: cli.resume,
    });
    // The plant and the actuator both spin around each impulse. On one core the one that wakes
    // second waits out the other's scheduler slice (measured: 2-5 ms fire errors at speed 100),
    // so the actuator gets a core of its own and the plant shares the other with the trigger,
    // which only blocks; both spinners get the scheduler's favour.
    if ctx.settings.wait != super::run::WaitStrategy::Block {
        let index = if role == Role::Actuator { 1 } else { 0 };
        // One allowed CPU: nothing to spread over, and the process runs where it may.
        if super::clock::allowed_cpus().len() >= 2 {
            if let Err(e) = super::clock::pin_to_cpu(index) {
                eprintln!("{}: running unpinned: {e}", role.as_str());
            }
        }
        if role != Role::Trigger {
            super::clock::favour_this_process();
        }
    }
    let (mut report, histograms, error) = body(&ctx);
    report.stop_signal = super::signals::stop_signal();
    // The last process of a run to leave takes the run's domain segment with it.
    super::ports::remove_domain_if_unused::<iceoryx2::prelude::ipc::Service>(&ctx);
    report.add_histograms(&histograms);
    let mut code = 0u8;
    // An error while a stop was requested is the stop's doing (iceoryx2 gives up opening a
    // service when a signal interrupts it): the process was interrupted, and says nothing more.
    let error = error.filter(|_| {
        if super::signals::stop_requested() {
            report.status = ProcessStatus::Interrupted;
            false
        } else {
            true
        }
    });
    if let Some(e) = &error {
        let message = with_causes(e);
        eprintln!("{}: {message}", role.as_str());
        report.status = ProcessStatus::Failed { message };
        code = e.exit_code();
    }
    if let Some(dir) = &cli.histograms {
        if let Err(e) = write_histograms(dir, role, &histograms) {
            eprintln!(
                "{}: writing histograms to {}: {e}",
                role.as_str(),
                dir.display()
            );
            code = code.max(3);
        }
    }
    if cli.json {
        // A launcher that died (its children are then stopped by their death signal) has closed
        // the pipe: the report has no reader left, and that is no reason to panic.
        use std::io::Write;
        let json = serde_json::to_string(&report).unwrap_or_else(|_| "{}".to_string());
        let _ = writeln!(std::io::stdout(), "{json}");
    } else if error.is_none() {
        // On failure the one line above has said it all.
        eprintln!(
            "{} (pid {}): {:?}; {}",
            role.as_str(),
            report.pid,
            report.status,
            report
                .latency
                .iter()
                .map(|(k, s)| format!("{k} p50 {} p99 {} max {}", s.p50, s.p99, s.max))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }
    ExitCode::from(code)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_peer_may_be_away_for_the_grace_period_but_not_longer() {
        let mut peer = PeerPresence::new("trigger", 1_000);
        // Not there yet: still joining, never an error.
        assert!(peer.observe(false, 0).is_ok());
        assert!(peer.observe(false, 5_000).is_ok());
        assert!(peer.observe(true, 6_000).is_ok());
        // Gone: tolerated for the grace period, then an error naming the peer.
        assert!(peer.observe(false, 7_000).is_ok());
        assert!(peer.is_absent());
        assert!(peer.observe(false, 8_000).is_ok());
        // Back again (restarted): the clock starts over.
        assert!(peer.observe(true, 8_500).is_ok());
        assert!(peer.observe(false, 9_000).is_ok());
        let err = peer.observe(false, 10_001).unwrap_err().to_string();
        assert!(err.contains("the trigger is gone"), "{err}");
    }
}

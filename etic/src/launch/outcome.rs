//! What the launcher saw of a run, once every child is reaped: each child's and bridge's
//! outcome, the process faults carried out, the journals' accounting; the run report is built
//! from it.

use super::journals::JournalAccounting;
use super::ReplicaCrash;
use etic_common::ipc::bridge_report::{BridgeReport, HostSide};
use etic_common::ipc::clock::ModelClock;
use etic_spec::process_faults::ProcessFault;
use etic_spec::role::Role;

/// A child's report as the launcher reads it: every field but the role's own part, which stays
/// JSON until the run report takes it as its role's type (the launcher needs none of it).
pub type ChildReport = etic_role::ProcessReport<serde_json::Value>;

/// What the launcher did about one scheduled process fault.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ProcessFaultRecord {
    /// The fault as scheduled.
    #[serde(flatten)]
    pub fault: ProcessFault,
    /// Model time the signal was sent (`null` if it never was).
    pub done_at: Option<f64>,
    /// Model time the process was back: restarted after a kill, continued after a pause.
    pub back_at: Option<f64>,
    /// The pid hit.
    pub pid: Option<u32>,
    /// The pid of the restarted process.
    pub new_pid: Option<u32>,
    /// Why it was not carried out, if it was not.
    pub skipped: Option<String>,
}

/// What one child did.
#[derive(Debug, Clone)]
pub struct ChildOutcome {
    /// Its role.
    pub role: Role,
    /// Which replica of its role (0 without replicas).
    pub replica: u32,
    /// Its name: the role, or with replicas `trigger.1`.
    pub name: String,
    /// Its pid.
    pub pid: u32,
    /// Its exit code (`None` when killed by a signal).
    pub exit_code: Option<i32>,
    /// The signal that ended it, if any.
    pub signal: Option<i32>,
    /// Its report, if it printed one.
    pub report: Option<ChildReport>,
    /// The launcher stopped it (after another process failed).
    pub stopped_by_launcher: bool,
    /// Which life of its role this was: 0 first, 1 after the first restart, ...
    pub life: u32,
    /// It was killed by a scheduled `--kill` fault (and restarted).
    pub killed_by_fault: bool,
    /// What it printed on stderr: the end of it, after a line saying how much came before if the
    /// launcher dropped some.
    pub stderr: String,
    /// What the launcher dropped of its output.
    pub output_dropped: OutputDropped,
}

/// How many bytes of a child's output the launcher dropped, keeping only the end of each stream
/// ([`crate::child_output::TAIL_LIMIT`]) and its report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct OutputDropped {
    /// Of its stdout.
    pub stdout: u64,
    /// Of its stderr.
    pub stderr: u64,
}

/// What the launcher saw.
#[derive(Debug, Clone)]
pub struct LaunchOutcome {
    /// The three children, in launch order.
    pub children: Vec<ChildOutcome>,
    /// The first failure, naming the process.
    pub failure: Option<String>,
    /// A stop was requested (Ctrl-C or SIGTERM).
    pub interrupted: bool,
    /// Wall seconds from launch to the last reap.
    pub wall_seconds: f64,
    /// CPU seconds (user + system) the children used.
    pub cpu_seconds: f64,
    /// Files of the run still present after cleanup, in /dev/shm and under iceoryx2's root.
    pub leftover_resources: Vec<String>,
    /// Dead nodes the launcher cleaned up.
    pub cleaned_dead_nodes: u64,
    /// What became of each scheduled process fault.
    pub process_faults: Vec<ProcessFaultRecord>,
    /// The replicas killed from outside the run that their peers outlived.
    pub replica_crashes: Vec<ReplicaCrash>,
    /// The signal that stopped the launcher itself, when `interrupted` by one.
    pub stop_signal: Option<i32>,
    /// The accounting read back from the journals.
    pub journal: JournalAccounting,
    /// The run's clock, once the plant had started it.
    pub clock: Option<ModelClock>,
    /// CPU seconds the launcher itself used (its supervision and, with `--record`, the
    /// recorder's threads).
    pub launcher_cpu_seconds: f64,
    /// The command that ran the plant in place of etic's (`--plant-cmd`).
    pub plant_command: Option<String>,
    /// With `--hosts`: the Zenoh endpoint the bridges met on, and what each bridge did.
    pub network: Option<NetworkOutcome>,
}

/// What the bridges of a run of two hosts did.
#[derive(Debug, Clone)]
pub struct NetworkOutcome {
    /// The endpoint the plant's bridge listened on and the control bridge connected to.
    pub endpoint: String,
    /// Each bridge, the plant's first.
    pub bridges: Vec<BridgeOutcome>,
}

impl NetworkOutcome {
    /// The report of the bridge of the host on `side`: its last life's (one a `--kill` ended
    /// printed none).
    pub fn report_of(&self, side: HostSide) -> Option<&BridgeReport> {
        self.bridges
            .iter()
            .rev()
            .find(|b| b.side == side)
            .and_then(|b| b.report.as_ref())
    }
}

/// What one bridge did.
#[derive(Debug, Clone)]
pub struct BridgeOutcome {
    /// The host it stood on.
    pub side: HostSide,
    /// `bridge.plant` or `bridge.control`.
    pub name: String,
    /// Its pid.
    pub pid: u32,
    /// Its exit code (`None` when killed by a signal).
    pub exit_code: Option<i32>,
    /// The signal that ended it, if any.
    pub signal: Option<i32>,
    /// Its report, if it printed one.
    pub report: Option<BridgeReport>,
    /// What it printed on stderr (the end of it, as a role's).
    pub stderr: String,
    /// What the launcher dropped of its output.
    pub output_dropped: OutputDropped,
    /// Which life of the host's bridge it was: 0, then one more after each `--kill`.
    pub life: u32,
    /// A `--kill` fault ended it.
    pub killed_by_fault: bool,
}

//! `etic run`: launches plant, trigger and actuator as child processes (with `--hosts`, in two
//! host domains with a bridge on each), watches them, carries out the scheduled process faults
//! (kill and restart, pause and continue), reaps them, cleans what a dead one left in shared
//! memory, and merges their reports.

use etic_common::ipc::bridge_report::{BridgeReport, HostSide};
use etic_common::ipc::clock::{monotonic_ns, ModelClock};
use etic_common::ipc::journal::{AppliedImpulse, DetectedEvent};
use etic_common::ipc::journal::{JournalRecord, JournalTail};
use etic_role::ProcessStatus;

/// A child's report as the launcher reads it: every field but the role's own part, which stays
/// JSON until the run report takes it as its role's type (the launcher needs none of it).
pub type ChildReport = etic_role::ProcessReport<serde_json::Value>;
use crate::child_output::{CapturedOutput, FollowedPipe};
use etic_common::ipc::dead_runs::LiveHoldings;
use etic_common::ipc::run::{resource_prefix, RunContext};
use etic_common::ipc::signals::{signal_name, stop_requested, stop_signal};
use etic_spec::process_faults::{FaultProcess, ProcessAction, ProcessFault, ProcessFaultPlan};
use etic_spec::role::Role;
use iceoryx2::prelude::*;
pub use standby::{ReplicaCrash, RESTART_REJOIN_WALL_S};
use std::collections::HashSet;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

mod standby;

/// Grace period between SIGTERM and SIGKILL when the launcher tears a run down.
const TERMINATE_GRACE_NS: u64 = 3_000_000_000;

/// Why the launcher could not run the loop.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// A binary `etic` launches is neither next to it nor on `PATH`.
    #[error(
        "cannot find the {role} binary: not in {next_to} (beside etic) nor on PATH ({path_var}); \
         install every etic binary (see the README's install command) or build them with \
         `cargo build --release --workspace`"
    )]
    MissingBinary {
        /// The binary.
        role: &'static str,
        /// The directory of the running `etic`.
        next_to: String,
        /// The `PATH` searched.
        path_var: String,
    },
    /// A child could not be started.
    #[error("cannot start the {role} process: {source}")]
    Spawn {
        /// The role.
        role: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// `etic run --hosts` without the bridge built.
    #[error(
        "--hosts needs the etic-bridge binary, which is not in {next_to} (beside etic) nor on \
         PATH; build it with `cargo build --release --manifest-path bridge/Cargo.toml \
         --target-dir target` (it stays out of the workspace's build for Zenoh's size)"
    )]
    MissingBridge {
        /// The directory of the running `etic`.
        next_to: String,
    },
    /// No port of 127.0.0.1 for the bridges to meet on.
    #[error("cannot find a free TCP port on 127.0.0.1 for the bridges: {0}")]
    NoPort(std::io::Error),
    /// The bridges' link secret could not be made.
    #[error("cannot make the bridges' link secret: {0}")]
    Secret(etic_common::secret::SecretError),
    /// The run directory's path is too long for the bridges' Unix socket.
    #[error(
        "the bridges' socket {path} is longer than a Unix socket's 107 bytes: set TMPDIR to a \
         shorter directory, or give --insecure-tcp"
    )]
    SocketPath {
        /// The socket's path.
        path: String,
    },
    /// The run's directory could not be made, or the run id is taken.
    #[error(transparent)]
    RunDir(#[from] crate::run_dir::RunDirError),
    /// The recording could not be started.
    #[error(transparent)]
    Record(#[from] etic_record::RecordError),
    /// A file of the run's directory could not be written.
    #[error("cannot write {path}: {source}")]
    JournalDir {
        /// The directory.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
}

impl LaunchError {
    /// The exit code: 2 for what the user can fix by what they typed, 3 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::RunDir(e) if e.is_bad_input() => 2,
            Self::Record(e) if e.is_bad_input() => 2,
            Self::MissingBridge { .. } | Self::SocketPath { .. } => 2,
            _ => 3,
        }
    }
}

/// What a running loop has done so far, read from its journals as they grow.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LiveStatus {
    /// Model time now (0 before the plant has started the clock).
    pub model_time: f64,
    /// Events the trigger published.
    pub events: u64,
    /// Impulses the plant applied.
    pub impulses: u64,
    /// The largest real delay so far.
    pub max_delay: Option<f64>,
}

/// The accounting as the journals hold it: what the roles wrote line by line, which survives a
/// process killed before it could print its report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JournalAccounting {
    /// Every event the trigger journalled, over all its lives; with replicas, each event once,
    /// as the replica that published it first journalled it.
    pub events: Vec<DetectedEvent>,
    /// With replicas: every copy of every event, by the trigger replica that journalled it.
    pub copies: Vec<(u32, DetectedEvent)>,
    /// Every impulse the plant journalled as applied, over all its lives.
    pub applied: Vec<AppliedImpulse>,
    /// Impulses the trigger gave up on.
    pub missed: u64,
    /// Model time the plant's last life ended (`None` if it never started the clock).
    pub plant_ended_at: Option<f64>,
}

/// Follows the plant's and the triggers' journals: the launcher's status and accounting as the
/// run goes, and what `etic watch` counts of a run it attached to late.
pub(crate) struct JournalWatch {
    plant: JournalTail,
    /// Each trigger replica's journal.
    triggers: Vec<(u32, JournalTail)>,
    clock: Option<ModelClock>,
    status: LiveStatus,
    journal: JournalAccounting,
}

impl JournalWatch {
    /// Follows, from their start, the journals of the run of `settings` in its directory `dir`.
    pub(crate) fn new(dir: &Path, settings: &etic_spec::settings::RunSettings) -> Self {
        let journal_of = |role, replica| {
            let name = settings.process_name(role, replica);
            dir.join(etic_common::ipc::journal::journal_file_name(&name))
        };
        Self {
            plant: JournalTail::new(journal_of(Role::Plant, 0)),
            triggers: (0..settings.replicas)
                .map(|i| (i, JournalTail::new(journal_of(Role::Trigger, i))))
                .collect(),
            clock: None,
            status: LiveStatus::default(),
            journal: JournalAccounting::default(),
        }
    }

    /// What the journals held at the last [`poll`](Self::poll).
    pub(crate) fn status(&self) -> &LiveStatus {
        &self.status
    }

    /// Whether the plant's journal was found at the last [`poll`](Self::poll) (a plant of the
    /// user's own keeps none, so the impulses it applied are not in the journals).
    pub(crate) fn plant_journals(&self) -> bool {
        self.plant.found()
    }

    /// Reads what the journals gained since the last call.
    pub(crate) fn poll(&mut self) {
        for record in self.plant.poll() {
            match record {
                JournalRecord::Start { epoch_ns, speed } => {
                    self.clock = Some(ModelClock { epoch_ns, speed })
                }
                JournalRecord::Applied { impulse, .. } => {
                    let d = impulse.real_delay;
                    self.status.max_delay = Some(self.status.max_delay.map_or(d, |m| m.max(d)));
                    self.journal.applied.push(impulse);
                }
                _ => {}
            }
        }
        let replicated = self.triggers.len() > 1;
        for (replica, tail) in &mut self.triggers {
            for record in tail.poll() {
                match record {
                    // A plant of the user's own keeps no journal: the trigger journals the
                    // clock its first sample carried.
                    JournalRecord::Start { epoch_ns, speed } => {
                        self.clock.get_or_insert(ModelClock { epoch_ns, speed });
                    }
                    JournalRecord::Event { event } => {
                        if replicated {
                            self.journal.copies.push((*replica, event));
                        }
                        self.journal.add_event(event);
                    }
                    JournalRecord::Missed { total } => {
                        self.journal.missed = self.journal.missed.max(total)
                    }
                    _ => {}
                }
            }
        }
        // The status counts what the journals hold, so the two can never disagree.
        self.status.events = self.journal.events.len() as u64;
        self.status.impulses = self.journal.applied.len() as u64;
        if let Some(c) = self.clock {
            self.status.model_time = c.now().max(0.0);
        }
    }
}

impl JournalAccounting {
    /// Adds an event journalled by a trigger: a replica's copy of an event already in counts
    /// once, published when its first copy was.
    fn add_event(&mut self, event: DetectedEvent) {
        match self.events.iter_mut().rev().find(|e| e.k == event.k) {
            Some(known) => known.t_published = known.t_published.min(event.t_published),
            None => self.events.push(event),
        }
    }
}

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

/// A child of the launcher: a process of one of the loop's roles or, in a run of two hosts, the
/// bridge of one host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Member {
    Role(Role),
    Bridge(HostSide),
}

impl Member {
    /// Its binary's name.
    fn binary(self) -> &'static str {
        match self {
            Self::Role(role) => role.as_str(),
            Self::Bridge(_) => BRIDGE_BINARY,
        }
    }
}

/// The bridge's binary, built on its own (bridge/Cargo.toml).
pub const BRIDGE_BINARY: &str = "etic-bridge";

/// The domain of each host of a run of two hosts, then the run's own (the launcher's); the
/// run's own alone otherwise.
pub fn run_domains(ctx: &RunContext) -> Vec<RunContext> {
    let mut domains = Vec::new();
    if ctx.settings.hosts {
        for side in HostSide::BOTH {
            let tag = etic_common::ipc::run::HostTag::new(side.as_str()).expect("a valid tag");
            domains.push(ctx.clone().on_host(Some(tag)));
        }
    }
    domains.push(ctx.clone());
    domains
}

struct Running {
    member: Member,
    replica: u32,
    /// `trigger`, or with replicas `trigger.1`: in every message about it.
    name: String,
    child: Child,
    stdout: Option<FollowedPipe>,
    stderr: Option<FollowedPipe>,
    /// Bytes of its stdout dropped before the tail the launcher kept.
    stdout_dropped: u64,
    /// It leads a process group of its own (a plant command), which goes when it does.
    own_group: bool,
    status: Option<std::process::ExitStatus>,
    /// The launcher itself sent it SIGTERM or SIGKILL.
    stopped_by_launcher: bool,
    life: u32,
    killed_by_fault: bool,
    /// Stopped by a `--pause` fault; continued at this wall time.
    paused_until: Option<u64>,
    /// Model time it was first seen stopped (state T) without a `--pause` of the launcher's.
    stopped_since: Option<f64>,
    /// Model time it ended (`None` before the clock started, or while it runs).
    ended_at: Option<f64>,
    /// Its report, read once it ended.
    report: Option<ChildReport>,
    /// The command of a plant of the user's own (`--plant-cmd`), named in what is said of it.
    command: Option<String>,
}

/// Makes the child of `command` get SIGTERM when the thread that spawns it ends (the launcher
/// dies), and end at once if its parent is already gone when that is armed.
pub fn die_with_parent(command: &mut Command) {
    // The parent's pid, taken before the fork: the child compares its parent with it once the
    // death signal is armed, which closes the race of a parent killed in between.
    // SAFETY: getpid has no preconditions.
    let parent = unsafe { libc::getpid() };
    // SAFETY: the closure runs in the child between fork and exec and calls only prctl, getppid
    // and _exit, which are async-signal-safe; it allocates nothing.
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGTERM as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
}

impl Running {
    fn start(
        who: (Member, u32, String),
        path: &Path,
        args: &[String],
        env: &[(&str, std::ffi::OsString)],
        life: u32,
    ) -> Result<Self, LaunchError> {
        Self::start_with(who, path, args, env, life, |_| {})
    }

    /// As [`Running::start`], with `configure` applied to the command before it is spawned.
    fn start_with(
        (member, replica, name): (Member, u32, String),
        path: &Path,
        args: &[String],
        env: &[(&str, std::ffi::OsString)],
        life: u32,
        configure: impl FnOnce(&mut Command),
    ) -> Result<Self, LaunchError> {
        let mut command = Command::new(path);
        command
            .args(args)
            .envs(env.iter().map(|(k, v)| (k, v)))
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());
        // A child dies with the launcher (SIGKILL, a crash, a hang-up), never running on to the
        // horizon unattended. SIGTERM rather than SIGKILL: a role stops on SIGTERM within one
        // peer check (100 ms) and removes its iceoryx2 node, shared memory and files on the way
        // out, where SIGKILL would leave them for a later run of the same id to clean, and run
        // ids are not reused. The price: a child that is stopped or hung when the launcher dies
        // does not act on SIGTERM until it runs again. The signal goes when the spawning thread
        // ends, so every child, restarts included, is spawned by `launch` on its own thread,
        // which lives as long as the launcher runs the loop.
        die_with_parent(&mut command);
        configure(&mut command);
        let mut child = command.spawn().map_err(|source| LaunchError::Spawn {
            role: member.binary(),
            source,
        })?;
        let stdout = child.stdout.take().map(FollowedPipe::start);
        let stderr = child.stderr.take().map(FollowedPipe::start);
        Ok(Self {
            member,
            replica,
            name,
            child,
            stdout,
            stderr,
            stdout_dropped: 0,
            own_group: false,
            status: None,
            stopped_by_launcher: false,
            life,
            killed_by_fault: false,
            paused_until: None,
            stopped_since: None,
            ended_at: None,
            report: None,
            command: None,
        })
    }

    fn is_running(&self) -> bool {
        self.status.is_none()
    }

    /// Sends `signal` to what is left of its process group, if it leads one: the helpers a plant
    /// command left behind. Its pid, the group's id, is not reused while the group has members.
    fn end_group(&self, signal: libc::c_int) {
        if self.own_group {
            // SAFETY: kill(2) of the group this child was made the leader of.
            unsafe {
                libc::kill(-(self.child.id() as libc::pid_t), signal);
            }
        }
    }

    /// Records that it ended: when, and what it reported (its stdout closes as it exits).
    fn ended(&mut self, status: std::process::ExitStatus, clock: Option<ModelClock>) {
        self.status = Some(status);
        self.ended_at = clock.map(|c| c.model_at(monotonic_ns()));
        // A bridge's report is of another shape: read when the run is collected.
        if matches!(self.member, Member::Bridge(_)) {
            return;
        }
        if let Some(pipe) = self.stdout.take() {
            let output = pipe.finish();
            self.stdout_dropped = output.dropped;
            self.report = output.report();
        }
    }

    fn at(&self, t: Option<f64>) -> String {
        t.map_or("before the run's clock started".into(), |t| {
            format!("at model t = {t:.4}")
        })
    }

    /// Why it ended if it was not asked to by the launcher and did not finish its part: killed
    /// or stopped by a signal from outside the run, or failed.
    fn unbidden_end(&self) -> Option<String> {
        let status = self.status?;
        let (role, pid, at) = (&self.name, self.child.id(), self.at(self.ended_at));
        if let Some(sig) = status.signal() {
            return Some(format!(
                "the {role} process (pid {pid}) was killed by signal {sig} ({}) {at}",
                signal_name(sig)
            ));
        }
        if let Some(rep) = &self.report {
            if rep.status == ProcessStatus::Interrupted {
                return Some(match rep.stop_signal {
                    Some(sig) => format!(
                        "the {role} process (pid {pid}) was stopped by signal {sig} ({}) {at}, \
                         which etic did not send",
                        signal_name(sig)
                    ),
                    None => format!("the {role} process (pid {pid}) stopped early {at}"),
                });
            }
        }
        match status.code() {
            Some(0) | None => None,
            // A bridge stopped by a signal says so by its exit code, 128 + the signal, as `etic
            // run` does.
            Some(code @ 129..=191) if matches!(self.member, Member::Bridge(_)) => {
                let sig = code - 128;
                Some(format!(
                    "the {role} process (pid {pid}) was stopped by signal {sig} ({}) {at}, which \
                     etic did not send",
                    signal_name(sig)
                ))
            }
            Some(code) => {
                Some(match &self.command {
                    Some(command) => {
                        format!("the plant command {command:?} (pid {pid}) exited with code {code} {at}")
                    }
                    None => format!("the {role} process exited with code {code}"),
                })
            }
        }
    }

    /// Why a plant of the user's own that exited with code 0 ended too early: before the run's
    /// clock started (it never published a sample) or before the horizon, where a plant exits
    /// only once it has published its final sample.
    fn left_before_the_horizon(&self, horizon: f64) -> Option<String> {
        let command = self.command.as_ref()?;
        if self.status?.code() != Some(0) || self.ended_at.is_some_and(|t| t >= horizon) {
            return None;
        }
        Some(format!(
            "the plant command {command:?} (pid {}) exited with code 0 {}: a plant exits only \
             once it has published its final sample, at the horizon {horizon}",
            self.child.id(),
            self.at(self.ended_at)
        ))
    }

    /// Whether the process is stopped (SIGSTOP, SIGTSTP or a tracer), from its /proc state.
    fn is_stopped(&self) -> bool {
        let path = format!("/proc/{}/stat", self.child.id());
        std::fs::read_to_string(path).is_ok_and(|stat| {
            // The state follows the command name, which is in parentheses and may hold spaces.
            stat.rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().next())
                .is_some_and(|state| state == "T" || state == "t")
        })
    }
}

/// Whether `path` is a file someone may execute.
pub fn is_executable(path: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

/// Where the role binaries live: next to the running `etic`, else on `PATH`.
pub fn role_binary(role: Role) -> Result<PathBuf, LaunchError> {
    find_binary(role.as_str())
}

/// Finds the binary `name` that `etic` runs: next to the running `etic` first (a build directory
/// or an install holds all of them), then in the directories of `PATH` (`cargo install` puts each
/// crate's binaries in `~/.cargo/bin`); empty `PATH` entries, the working directory, are skipped.
pub fn find_binary(name: &'static str) -> Result<PathBuf, LaunchError> {
    let next_to = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(Path::to_path_buf));
    let path_var = std::env::var_os("PATH").unwrap_or_default();
    let found = next_to
        .iter()
        .cloned()
        .chain(std::env::split_paths(&path_var).filter(|d| !d.as_os_str().is_empty()))
        .map(|dir| dir.join(name))
        .find(|p| is_executable(p.as_path()));
    found.ok_or_else(|| LaunchError::MissingBinary {
        role: name,
        next_to: next_to.map_or_else(|| "?".into(), |d| d.display().to_string()),
        path_var: path_var.to_string_lossy().into_owned(),
    })
}

fn signal_child(pid: u32, signal: libc::c_int) {
    // SAFETY: sending a signal to our own, not yet reaped child.
    unsafe {
        libc::kill(pid as libc::pid_t, signal);
    }
}

fn children_cpu_seconds() -> f64 {
    etic_common::ipc::clock::cpu_seconds_of(libc::RUSAGE_CHILDREN)
}

/// Removes the ports and nodes that dead processes of the run left behind, in each of its
/// domains; returns how many.
fn clean_dead_nodes(ctx: &RunContext) -> u64 {
    let mut cleaned = 0;
    for domain in run_domains(ctx) {
        let _ = Node::<ipc::Service>::list(&domain.config, |state| {
            if let NodeState::Dead(view) = state {
                if view.try_remove_stale_resources().is_ok() {
                    cleaned += 1;
                }
            }
            CallbackProgression::Continue
        });
    }
    cleaned
}

/// The run's files under `dir` and its subdirectories down to `depth` levels, by name prefix.
fn files_with_prefix(dir: &Path, prefix: &str, depth: u32, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        if is_dir && depth > 0 {
            files_with_prefix(&path, prefix, depth - 1, found);
        } else if entry.file_name().to_string_lossy().starts_with(prefix) {
            found.push(path);
        }
    }
}

/// The run's files in /dev/shm and under iceoryx2's root directory (node details and service
/// descriptions, `ROOT/{nodes/ID,services}/PREFIX*` in the user's private root).
fn run_files(ctx: &RunContext) -> Vec<PathBuf> {
    let prefix = resource_prefix(&ctx.settings.run_id);
    let mut found = Vec::new();
    files_with_prefix(Path::new("/dev/shm"), &prefix, 0, &mut found);
    let root = Path::new(ctx.config.global.root_path().as_str()).to_path_buf();
    files_with_prefix(&root, &prefix, 2, &mut found);
    found
}

/// Removes what nodes that died while being created left: iceoryx2 writes a node's details
/// (`nodes/ID/PREFIXnode.details`) before its monitoring token (`nodes/PREFIXID.node_monitor*`),
/// so a process killed in between (a `--kill` that lands on a process just restarted) leaves
/// details that no node list shows, or a dead node whose half-written details send
/// `try_remove_stale_resources` to iceoryx2's global configuration instead of the run's, where it
/// finds nothing to remove. Such a node never opened a port, so its files are all there is. Only
/// safe once no process of the run is left: a node being created looks the same.
fn remove_half_made_nodes(ctx: &RunContext) -> u64 {
    let (mut keep, mut stale) = (HashSet::new(), HashSet::new());
    let _ = Node::<ipc::Service>::list(&ctx.config, |state| {
        let id = state.node_id().value().to_string();
        // A dead node with readable details was cleaned above, or holds ports that iceoryx2's
        // own cleanup must remove from their services: left alone.
        match &state {
            NodeState::Dead(view) if iceoryx2::node::NodeView::details(view).is_none() => {
                stale.insert(id)
            }
            NodeState::Undefined(_) => stale.insert(id),
            _ => keep.insert(id),
        };
        CallbackProgression::Continue
    });
    let prefix = resource_prefix(&ctx.settings.run_id);
    let node_dir = PathBuf::from(ctx.config.global.node_dir().as_str());
    let ours = |f: &Path| {
        f.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with(&prefix))
    };
    let files_in = |dir: &Path| -> Vec<PathBuf> {
        std::fs::read_dir(dir)
            .map(|d| d.flatten().map(|e| e.path()).collect())
            .unwrap_or_default()
    };
    // Details without a token: a directory of the run's files that no listed node owns.
    for entry in std::fs::read_dir(&node_dir).into_iter().flatten().flatten() {
        let id = entry.file_name().to_string_lossy().into_owned();
        let files = files_in(&entry.path());
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        if is_dir && !keep.contains(&id) && !files.is_empty() && files.iter().all(|f| ours(f)) {
            stale.insert(id);
        }
    }
    let mut removed = 0;
    for id in &stale {
        let token = format!("{prefix}{id}.");
        let mut gone = false;
        for f in files_in(&node_dir) {
            if f.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(&token))
            {
                gone |= std::fs::remove_file(&f).is_ok();
            }
        }
        let dir = node_dir.join(id);
        let files = files_in(&dir);
        // Another run's node, or something not iceoryx2's: not ours to touch.
        if files.iter().all(|f| ours(f)) {
            for f in &files {
                let _ = std::fs::remove_file(f);
            }
            gone |= std::fs::remove_dir(&dir).is_ok();
        }
        removed += u64::from(gone);
    }
    removed
}

/// Removes the run's files once no node of the run is left, dead or alive: what a process killed
/// while it shut down left. The death signal makes a role shut down when its launcher dies, and a
/// SIGKILL that lands while it drops a listener leaves the listener's `.event_mgmt` segment after
/// the port has left its service, so no dead node's cleanup knows of it any more.
fn remove_orphans(ctx: &RunContext) {
    let mut nodes = 0;
    let listed = Node::<ipc::Service>::list(&ctx.config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    });
    if listed.is_ok() && nodes == 0 {
        for file in run_files(ctx) {
            let _ = std::fs::remove_file(file);
        }
    }
}

/// Removes what dead nodes of the run left behind and lists the run's files still present, in
/// /dev/shm and under iceoryx2's root, but those a live node holds (a watcher still attached).
/// Called once every process of the run has been reaped.
pub fn clean_run_resources(ctx: &RunContext) -> (u64, Vec<String>) {
    let mut cleaned = clean_dead_nodes(ctx);
    for domain in run_domains(ctx) {
        cleaned += remove_half_made_nodes(&domain);
        remove_orphans(&domain);
        etic_common::ipc::ports::remove_domain_if_unused::<ipc::Service>(&domain);
    }
    // A watcher still attached holds what it opened: not the run's.
    let held: Vec<LiveHoldings> = run_domains(ctx)
        .iter()
        .map(|d| LiveHoldings::of(&d.config))
        .collect();
    let leftovers = run_files(ctx)
        .iter()
        .filter(|f| !held.iter().any(|h| h.holds(f)))
        .map(|p| p.display().to_string())
        .collect();
    (cleaned, leftovers)
}

/// Launches the three roles for `ctx`, carries out `process_faults`, waits for them and reaps
/// them.
///
/// The children share the launcher's process group, so a Ctrl-C at the terminal reaches all of
/// them; a SIGINT or SIGTERM sent to the launcher alone is forwarded.
///
/// `on_status` is called about every 100 ms with what the loop has done so far.
pub fn launch(
    ctx: &RunContext,
    histograms: Option<&Path>,
    on_status: &mut dyn FnMut(&LiveStatus),
) -> Result<LaunchOutcome, LaunchError> {
    Ok(launch_recorded(
        ctx,
        histograms,
        None,
        None,
        BridgeLink::UnixSocket,
        on_status,
    )?
    .0)
}

/// As [`launch`], recording the run's messages to `record` (an MCAP file) when given: the
/// recording joins the channels before the roles start, and is handed back stopped, for the
/// caller to add the run's records and report and finish. With `plant_command`, that command
/// runs the plant in place of etic's (see [`PlantCommand`]). Across hosts the bridges meet on
/// `bridge_link`.
pub fn launch_recorded(
    ctx: &RunContext,
    histograms: Option<&Path>,
    record: Option<&Path>,
    plant_command: Option<&str>,
    bridge_link: BridgeLink,
    on_status: &mut dyn FnMut(&LiveStatus),
) -> Result<(LaunchOutcome, Option<etic_record::Recording>), LaunchError> {
    let process_faults = &ctx.process_faults;
    // First what the user can fix by what they typed (TMPDIR, a run id in use), and before any
    // iceoryx2 resource exists.
    let journals = crate::run_dir::RunDir::create(&ctx.settings.run_id)?;
    // What runs of any id left when their processes were killed (a launcher's recorder, a
    // benchmark) goes before this run makes anything.
    etic_common::ipc::dead_runs::sweep_dead_runs(&ctx.config);
    let binaries = Role::ALL
        .iter()
        .filter(|&&r| r != Role::Plant || plant_command.is_none())
        .map(|&r| role_binary(r).map(|p| (r, p)))
        .collect::<Result<Vec<_>, _>>()?;
    let run_flags = run_flags(ctx, &journals)?;
    let args = role_args(&run_flags, histograms);
    let bridges = if ctx.settings.hosts {
        Some(BridgeLaunch::prepare(&run_flags, &journals, bridge_link)?)
    } else {
        None
    };
    let foreign_plant = plant_command
        .map(|command| PlantCommand::prepare(command, ctx, &journals))
        .transpose()?;
    let cpu_before = self_cpu_seconds();
    // After the run directory: its lock says the run id is this run's alone, so the recording
    // joins no other run's channels.
    let mut recording = match record {
        Some(path) => Some(etic_record::Recording::start::<ipc::Service>(
            path,
            ctx,
            &ctx.spec().to_toml(),
            Some(journals.path().join(etic_record::recording::STATUS_FILE)),
        )?),
        None => None,
    };
    // Every child, restarts included, is spawned from here, on the thread that called `launch`,
    // which lives as long as the loop runs: the children's death signal follows that thread.
    let mut supervisor = match Supervisor::spawn_roles(
        ctx,
        &journals,
        binaries,
        args,
        process_faults,
        foreign_plant,
        bridges,
    ) {
        Ok(supervisor) => supervisor,
        Err(e) => {
            if let Some(recording) = recording {
                recording.abandon();
                // The recorder made the run's first iceoryx2 resources: nothing of them stays.
                clean_run_resources(ctx);
            }
            return Err(e);
        }
    };
    while supervisor.poll_children() {
        let now = monotonic_ns();
        supervisor.follow_journals(now, on_status);
        supervisor.apply_due_process_faults(now);
        supervisor.resume_paused(now);
        supervisor.forward_stop_request(now);
        supervisor.check_overall_deadline(now);
        supervisor.stop_all_after_failure(now);
        supervisor.kill_after_grace(now);
        std::thread::sleep(supervisor.tick());
    }
    // Before the run's shared memory is cleaned: the recorder's ports are the last of the run.
    let stopped = recording.as_mut().map(etic_record::Recording::stop);
    let mut outcome = supervisor.collect();
    drop(journals);
    if let Some(Err(e)) = stopped {
        outcome
            .failure
            .get_or_insert(format!("the recording failed: {e}"));
    }
    outcome.launcher_cpu_seconds = self_cpu_seconds() - cpu_before;
    outcome.plant_command = plant_command.map(str::to_string);
    Ok((outcome, recording))
}

fn self_cpu_seconds() -> f64 {
    etic_common::ipc::clock::process_cpu_seconds()
}

/// The flags that name the run, which every role and bridge gets: its spec, one file that holds
/// all of it (scenario, settings, faults), and its id.
fn run_flags(
    ctx: &RunContext,
    journals: &crate::run_dir::RunDir,
) -> Result<Vec<String>, LaunchError> {
    let spec_file = journals
        .write_file("run.toml", ctx.spec().to_toml().as_bytes())
        .map_err(|source| LaunchError::JournalDir {
            path: journals.path().join("run.toml").display().to_string(),
            source,
        })?;
    // The run id is in the spec too; on the command line as well, it lets `ps` and `pgrep`
    // tell which run a process belongs to.
    Ok(vec![
        "--spec".to_string(),
        spec_file.display().to_string(),
        "--run-id".into(),
        ctx.settings.run_id.to_string(),
    ])
}

/// The flags every role gets: the run's, and where its report and histograms go.
fn role_args(run_flags: &[String], histograms: Option<&Path>) -> Vec<String> {
    let mut args = run_flags.to_vec();
    args.push("--json".into());
    if let Some(dir) = histograms {
        args.extend(["--histograms".into(), dir.display().to_string()]);
    }
    args
}

/// Where the two bridges of `etic run --hosts` meet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BridgeLink {
    /// A Unix-domain socket in the run's private directory (mode 0700): only the run's user
    /// can open it.
    #[default]
    UnixSocket,
    /// Plain TCP on a free port of 127.0.0.1 (`--insecure-tcp`): any local user can connect,
    /// and only the link secret keeps them out.
    InsecureTcp,
}

/// The two bridges of a run of two hosts (`etic run --hosts`): `etic-bridge run` on each host's
/// domain, the plant's listening on the run's endpoint and the control host's connecting to it,
/// both given the run's link secret (a file of the run's directory, mode 0600: by path, never
/// on a command line that `ps` shows).
struct BridgeLaunch {
    path: PathBuf,
    endpoint: String,
    link: BridgeLink,
    secret_file: PathBuf,
    /// The run's spec and id (not the roles' `--json` and `--histograms`: the roles write
    /// their histograms; the network's hops are in the report).
    run_flags: Vec<String>,
}

/// The bridges' Unix socket in the run's directory.
pub const BRIDGE_SOCKET: &str = "bridge.sock";

/// A socket's path holds 107 bytes (`sun_path`, NUL-terminated).
pub fn refuse_a_socket_path_too_long(socket: &Path) -> Result<(), LaunchError> {
    if socket.as_os_str().len() > 107 {
        return Err(LaunchError::SocketPath {
            path: socket.display().to_string(),
        });
    }
    Ok(())
}

impl BridgeLaunch {
    fn prepare(
        run_flags: &[String],
        run_dir: &crate::run_dir::RunDir,
        link: BridgeLink,
    ) -> Result<Self, LaunchError> {
        let path = find_binary(BRIDGE_BINARY).map_err(|e| match e {
            LaunchError::MissingBinary { next_to, .. } => LaunchError::MissingBridge { next_to },
            other => other,
        })?;
        let endpoint = match link {
            BridgeLink::UnixSocket => {
                let socket = run_dir.path().join(BRIDGE_SOCKET);
                refuse_a_socket_path_too_long(&socket)?;
                format!("unixsock-stream/{}", socket.display())
            }
            BridgeLink::InsecureTcp => {
                let port = free_loopback_port().map_err(LaunchError::NoPort)?;
                format!("tcp/127.0.0.1:{port}")
            }
        };
        let secret_file = run_dir.create_link_secret().map_err(LaunchError::Secret)?;
        Ok(Self {
            path,
            endpoint,
            link,
            secret_file,
            run_flags: run_flags.to_vec(),
        })
    }

    /// `etic-bridge run` for the bridge on `side`.
    fn args(&self, side: HostSide) -> Vec<String> {
        let link = match side {
            HostSide::Plant => "--listen",
            HostSide::Control => "--connect",
        };
        let mut args: Vec<String> = [
            "run",
            "--side",
            side.as_str(),
            "--host",
            side.as_str(),
            link,
            &self.endpoint,
            "--secret-file",
            &self.secret_file.display().to_string(),
            "--json",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect();
        if self.link == BridgeLink::InsecureTcp {
            args.push("--insecure-tcp".into());
        }
        args.push("--".into());
        args.extend(self.run_flags.iter().cloned());
        args
    }
}

/// A TCP port of 127.0.0.1 free a moment ago: the kernel's pick for a socket bound to port 0,
/// closed again for the plant's bridge to listen on. Another process may take it in between;
/// the bridge then fails to listen and the run ends naming it.
fn free_loopback_port() -> std::io::Result<u16> {
    let socket = std::net::TcpListener::bind(("127.0.0.1", 0))?;
    Ok(socket.local_addr()?.port())
}

/// A plant of the user's own in place of etic's (`etic run --plant-cmd`): any process that speaks
/// the wire protocol (docs/wire.md). It is run by `/bin/sh -c 'exec COMMAND'`, so the shell's
/// quoting and variables apply and the plant is the launcher's child itself, which dies with it
/// as the roles do; it finds the run's wire card at the path in `ETIC_WIRE`.
struct PlantCommand {
    /// The command as the user gave it.
    command: String,
    /// `-c`, `exec COMMAND`.
    args: Vec<String>,
    /// The run's wire card, in the run's directory.
    wire_card: PathBuf,
}

/// The environment variable a plant of the user's own finds the run's wire card in.
pub const WIRE_CARD_ENV: &str = "ETIC_WIRE";
/// Set to `json` for a plant of the user's own: it may print its report, in the shape of etic's
/// processes' (`etic_role::ProcessReport`), on stdout, where the launcher takes its histograms.
pub const REPORT_ENV: &str = "ETIC_REPORT";

impl PlantCommand {
    fn prepare(
        command: &str,
        ctx: &RunContext,
        journals: &crate::run_dir::RunDir,
    ) -> Result<Self, LaunchError> {
        let card = etic_common::ipc::wire_card::WireCard::of(ctx);
        let json = serde_json::to_string_pretty(&card).unwrap_or_default();
        let wire_card = journals
            .write_file("wire.json", json.as_bytes())
            .map_err(|source| LaunchError::JournalDir {
                path: journals.path().join("wire.json").display().to_string(),
                source,
            })?;
        Ok(Self {
            command: command.to_string(),
            args: vec!["-c".into(), exec_line(command)],
            wire_card,
        })
    }
}

/// Whether `word` is a shell variable assignment, `NAME=value`, with nothing the shell would
/// expand in its name.
pub fn is_assignment(word: &str) -> bool {
    word.split_once('=').is_some_and(|(name, _)| {
        name.chars().next().is_some_and(|c| !c.is_ascii_digit())
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    })
}

/// The shell line that runs `command` as the shell's own process: `exec` after its leading
/// `NAME=value` words (`exec NAME=value prog` would look for a program named `NAME=value`), and
/// none added to a command that begins with its own.
fn exec_line(command: &str) -> String {
    let mut rest = command.trim_start();
    let mut assignments = String::new();
    while let Some(word) = rest.split_whitespace().next() {
        let plain = !word.contains(|c: char| "'\"\\$`".contains(c));
        if !(plain && is_assignment(word)) {
            break;
        }
        assignments.push_str(word);
        assignments.push(' ');
        rest = rest[word.len()..].trim_start();
    }
    if rest.split_whitespace().next() == Some("exec") {
        format!("{assignments}{rest}")
    } else {
        format!("{assignments}exec {rest}")
    }
}

/// One run's children and what the launcher knows of them, stepped by `launch` until every
/// child has been reaped.
struct Supervisor<'a> {
    ctx: &'a RunContext,
    journals: &'a crate::run_dir::RunDir,
    binaries: Vec<(Role, PathBuf)>,
    /// The flags every role gets; `args_of` adds the role's own.
    args: Vec<String>,
    /// The plant of the user's own, when it is one.
    foreign_plant: Option<PlantCommand>,
    /// The bridges, in a run of two hosts.
    bridges: Option<BridgeLaunch>,
    /// Every life of every role, and the bridges, in the order they were spawned.
    running: Vec<Running>,
    faults: Vec<ProcessFaultRecord>,
    /// Replicas killed from outside whose peers carried the loop on.
    crashes: Vec<ReplicaCrash>,
    watch: JournalWatch,
    started: u64,
    cpu_before: f64,
    next_status: u64,
    /// A run that has not ended long after its horizon has hung somewhere.
    overall_deadline: u64,
    failure: Option<String>,
    /// What started the failure when it came from outside the run (a signal etic did not send, a
    /// process stopped): named before whatever its peers reported on noticing it.
    cause: Option<(u32, String)>,
    interrupted: bool,
    terminate_at: Option<u64>,
}

impl<'a> Supervisor<'a> {
    /// Spawns the first life of every role; if one cannot start, the ones started are killed.
    fn spawn_roles(
        ctx: &'a RunContext,
        journals: &'a crate::run_dir::RunDir,
        binaries: Vec<(Role, PathBuf)>,
        args: Vec<String>,
        process_faults: &ProcessFaultPlan,
        foreign_plant: Option<PlantCommand>,
        bridges: Option<BridgeLaunch>,
    ) -> Result<Self, LaunchError> {
        let started = monotonic_ns();
        let cpu_before = children_cpu_seconds();
        let mut supervisor = Self {
            ctx,
            journals,
            binaries,
            args,
            foreign_plant,
            bridges,
            running: Vec::new(),
            faults: process_faults
                .faults
                .iter()
                .map(|&fault| ProcessFaultRecord {
                    fault,
                    done_at: None,
                    back_at: None,
                    pid: None,
                    new_pid: None,
                    skipped: None,
                })
                .collect(),
            crashes: Vec::new(),
            watch: JournalWatch::new(journals.path(), &ctx.settings),
            started,
            cpu_before,
            next_status: 0,
            overall_deadline: overall_deadline(ctx, started),
            failure: None,
            cause: None,
            interrupted: false,
            terminate_at: None,
        };
        let members = Role::ALL
            .into_iter()
            .flat_map(|role| (0..ctx.settings.replicas_of(role)).map(move |i| (role, i)));
        // The bridges first: the plant's listens before the control host's connects, and both
        // are there when the roles look for their peers.
        let bridge_sides = if supervisor.bridges.is_some() {
            &HostSide::BOTH[..]
        } else {
            &[]
        };
        let mut spawned = Ok(());
        for &side in bridge_sides {
            spawned = spawned.and_then(|()| supervisor.spawn_bridge(side, 0).map(drop));
        }
        for (role, replica) in members {
            spawned =
                spawned.and_then(|()| supervisor.spawn_role(role, replica, false, 0).map(drop));
        }
        if let Err(e) = spawned {
            for r in &mut supervisor.running {
                let _ = r.child.kill();
                let _ = r.child.wait();
            }
            return Err(e);
        }
        Ok(supervisor)
    }

    /// Spawns life `life` of the bridge of the host on `side`; returns its pid.
    fn spawn_bridge(&mut self, side: HostSide, life: u32) -> Result<u32, LaunchError> {
        let bridges = self.bridges.as_ref().expect("a run of two hosts");
        let name = FaultProcess::Bridge(side).as_str().to_string();
        let next = Running::start(
            (Member::Bridge(side), 0, name),
            &bridges.path,
            &bridges.args(side),
            &[],
            life,
        )?;
        let pid = next.child.id();
        self.running.push(next);
        Ok(pid)
    }

    /// Spawns one life of replica `replica` of `role`, resuming its journal after a restart;
    /// returns its pid.
    fn spawn_role(
        &mut self,
        role: Role,
        replica: u32,
        resume: bool,
        life: u32,
    ) -> Result<u32, LaunchError> {
        let name = self.ctx.settings.process_name(role, replica);
        if let Some(plant) = self.foreign_plant.as_ref().filter(|_| role == Role::Plant) {
            let env = [
                (WIRE_CARD_ENV, plant.wire_card.clone().into_os_string()),
                (REPORT_ENV, "json".into()),
            ];
            // In a process group of its own, so that the helpers it starts (`helper &`) can be
            // ended with it: the launcher forwards a stop to it as to the roles.
            let mut next = Running::start_with(
                (Member::Role(role), replica, name),
                Path::new("/bin/sh"),
                &plant.args,
                &env,
                life,
                |command| {
                    command.process_group(0);
                },
            )?;
            next.own_group = true;
            next.command = Some(plant.command.clone());
            let pid = next.child.id();
            self.running.push(next);
            return Ok(pid);
        }
        let path = &self
            .binaries
            .iter()
            .find(|(r, _)| *r == role)
            .expect("every role")
            .1;
        let replicas = self.ctx.settings.replicas_of(role);
        let mut args = self.args.clone();
        args.extend([
            "--journal".into(),
            self.journals.journal_of(&name).display().to_string(),
        ]);
        if replicas > 1 {
            args.extend(["--replica".into(), replica.to_string()]);
        }
        if resume {
            args.push("--resume".into());
        }
        if self.ctx.settings.hosts {
            let host = HostSide::of(role, self.ctx.settings.split);
            args.extend(["--host".into(), host.as_str().into()]);
        }
        let next = Running::start((Member::Role(role), replica, name), path, &args, &[], life)?;
        let pid = next.child.id();
        self.running.push(next);
        Ok(pid)
    }

    /// Reaps the children that ended and names the first that ended unbidden, unless it is a
    /// replica killed from outside whose peer carries on; returns whether any is still running.
    fn poll_children(&mut self) -> bool {
        // A plant of the user's own keeps no journal: the clock its exit is judged by is the one
        // the trigger journals, read before its exit is (see `left_before_the_horizon`).
        if self.foreign_plant.is_some() && self.watch.clock.is_none() {
            self.watch.poll();
        }
        let horizon = self.ctx.scenario.horizon;
        let mut unbidden = Vec::new();
        for (i, r) in self.running.iter_mut().enumerate() {
            if r.status.is_none() {
                if let Ok(Some(status)) = r.child.try_wait() {
                    // Its helpers first: one holding its pipes would hold up reading them.
                    r.end_group(libc::SIGTERM);
                    r.ended(status, self.watch.clock);
                    // A Ctrl-C at the terminal reaches the children with the launcher: theirs is
                    // a stop asked for, even before the launcher's loop has seen its own flag.
                    let asked = self.interrupted || stop_requested() || r.stopped_by_launcher;
                    let why = if asked {
                        None
                    } else {
                        r.unbidden_end()
                            .or_else(|| r.left_before_the_horizon(horizon))
                    };
                    if let Some(why) = why {
                        let from_outside = status.signal().is_some()
                            || r.report
                                .as_ref()
                                .is_some_and(|rep| rep.status == ProcessStatus::Interrupted);
                        unbidden.push((i, why, from_outside));
                    }
                }
            }
        }
        for (i, why, from_outside) in unbidden {
            if self.failure.is_some() {
                break;
            }
            if from_outside && self.standby_carries_on(i) {
                self.survive_replica_crash(i, why);
                continue;
            }
            if from_outside {
                self.cause = Some((self.running[i].child.id(), why.clone()));
            }
            self.failure = Some(why);
        }
        !self.running.iter().all(|r| r.status.is_some())
    }

    /// Reads the journals, reports the status about every 100 ms and notes which children are
    /// stopped by someone else.
    fn follow_journals(&mut self, now: u64, on_status: &mut dyn FnMut(&LiveStatus)) {
        // The clock is needed at once when faults are due; the status only every 100 ms.
        if (self.watch.clock.is_none() && !self.faults.is_empty()) || now >= self.next_status {
            self.watch.poll();
        }
        if now >= self.next_status {
            self.next_status = now + 100_000_000;
            on_status(&self.watch.status);
            // A process stopped by someone else hangs its peers, who then report the silence;
            // the one that stopped answering is known only from here.
            for r in self.running.iter_mut().filter(|r| r.is_running()) {
                let stopped = r.paused_until.is_none() && r.is_stopped();
                if !stopped {
                    r.stopped_since = None;
                } else if r.stopped_since.is_none() {
                    r.stopped_since = Some(self.watch.clock.map_or(0.0, |c| c.model_at(now)));
                }
            }
        }
    }

    /// Carries out the scheduled process faults whose time has come, once the run's clock has
    /// started and while the run is neither failing nor interrupted.
    fn apply_due_process_faults(&mut self, now: u64) {
        let Some(clock) = self.watch.clock else {
            return;
        };
        if self.failure.is_some() || self.interrupted {
            return;
        }
        let mut faults = std::mem::take(&mut self.faults);
        for record in faults
            .iter_mut()
            .filter(|f| f.done_at.is_none() && f.skipped.is_none())
        {
            if now >= clock.wall_ns_at(record.fault.at) {
                self.apply_process_fault(record, clock);
            }
        }
        self.faults = faults;
    }

    /// Carries out one due fault on the newest running life of the process it names, or says
    /// why not.
    fn apply_process_fault(&mut self, record: &mut ProcessFaultRecord, clock: ModelClock) {
        let (member, replica, name) = match record.fault.process {
            FaultProcess::Role(role) => {
                let replica = record.fault.replica_index();
                let name = self.ctx.settings.process_name(role, replica);
                (Member::Role(role), replica, name)
            }
            bridge @ FaultProcess::Bridge(side) => {
                (Member::Bridge(side), 0, bridge.as_str().to_string())
            }
        };
        let Some(i) = self
            .running
            .iter()
            .rposition(|r| r.member == member && r.replica == replica && r.is_running())
        else {
            record.skipped = Some(format!("the {name} process had already ended"));
            return;
        };
        if self.running[i].paused_until.is_some() {
            record.skipped = Some(format!("the {name} process was paused"));
            return;
        }
        record.pid = Some(self.running[i].child.id());
        match record.fault.action {
            ProcessAction::Kill => self.kill_and_restart(i, record, clock),
            ProcessAction::Pause { duration } => {
                signal_child(self.running[i].child.id(), libc::SIGSTOP);
                record.done_at = Some(clock.model_at(monotonic_ns()));
                self.running[i].paused_until = Some(clock.wall_ns_at(record.fault.at + duration));
            }
        }
    }

    /// A `--kill` fault: kills the child `i`, cleans what it left and starts its next life.
    fn kill_and_restart(&mut self, i: usize, record: &mut ProcessFaultRecord, clock: ModelClock) {
        let victim = &mut self.running[i];
        let _ = victim.child.kill();
        record.done_at = Some(clock.model_at(monotonic_ns()));
        victim.status = victim.child.wait().ok();
        victim.killed_by_fault = true;
        match self.restart(i) {
            Ok(pid) => {
                record.new_pid = Some(pid);
                record.back_at = Some(clock.model_at(monotonic_ns()));
            }
            Err(e) => self.failure = Some(format!("restarting after {}: {e}", record.fault)),
        }
    }

    /// Starts the next life of the child `i`, which has ended, once the ports it left are gone;
    /// returns the new pid.
    fn restart(&mut self, i: usize) -> Result<u32, LaunchError> {
        let dead = &self.running[i];
        let (member, replica, life) = (dead.member, dead.replica, dead.life + 1);
        // The dead process's ports must go before its successor opens its own.
        clean_dead_nodes(self.ctx);
        match member {
            Member::Role(role) => self.spawn_role(role, replica, true, life),
            // A bridge started again takes the run up where the other host's left off.
            Member::Bridge(side) => self.spawn_bridge(side, life),
        }
    }

    /// Continues the paused children whose pause is over, or all of them when the run ends.
    fn resume_paused(&mut self, now: u64) {
        let clock = self.watch.clock;
        let ending = self.failure.is_some() || self.interrupted;
        for r in self.running.iter_mut().filter(|r| r.is_running()) {
            let Some(until) = r.paused_until else {
                continue;
            };
            if now >= until || ending {
                signal_child(r.child.id(), libc::SIGCONT);
                r.paused_until = None;
                if let (Some(record), Some(clock)) = (
                    self.faults.iter_mut().rev().find(|f| {
                        f.pid == Some(r.child.id()) && f.back_at.is_none() && f.done_at.is_some()
                    }),
                    clock,
                ) {
                    record.back_at = Some(clock.model_at(monotonic_ns()));
                }
            }
        }
    }

    /// Passes a stop asked of the launcher (Ctrl-C, SIGTERM) on to the children, once.
    fn forward_stop_request(&mut self, now: u64) {
        if stop_requested() && !self.interrupted {
            self.interrupted = true;
            for r in self.running.iter().filter(|r| r.is_running()) {
                signal_child(r.child.id(), libc::SIGINT);
            }
            self.terminate_at = Some(now + TERMINATE_GRACE_NS + self.ctx.settings.stall_timeout_ns);
        }
    }

    /// Fails the run, naming the children still running, once it has overrun its deadline.
    fn check_overall_deadline(&mut self, now: u64) {
        if now > self.overall_deadline && self.failure.is_none() {
            let hung: Vec<String> = self
                .running
                .iter()
                .filter(|r| r.is_running())
                .map(|r| format!("{} (pid {})", r.name, r.child.id()))
                .collect();
            self.failure = Some(format!(
                "the run did not finish in time; still running: {}",
                hung.join(", ")
            ));
        }
    }

    /// Once the run has failed: names a child stopped from outside as the cause, and asks every
    /// child still running to stop (continued first, so that it can act on SIGTERM).
    fn stop_all_after_failure(&mut self, now: u64) {
        if self.failure.is_none() || self.terminate_at.is_some() {
            return;
        }
        if self.cause.is_none() && !self.interrupted {
            self.cause = self.stopped_from_outside(now);
        }
        for r in self.running.iter_mut().filter(|r| r.is_running()) {
            r.stopped_by_launcher = true;
            signal_child(r.child.id(), libc::SIGCONT);
            signal_child(r.child.id(), libc::SIGTERM);
        }
        self.terminate_at = Some(now + TERMINATE_GRACE_NS);
    }

    /// A running child that someone other than etic stopped, and the sentence that says so.
    fn stopped_from_outside(&self, now: u64) -> Option<(u32, String)> {
        self.running
            .iter()
            .filter(|r| r.is_running() && r.paused_until.is_none())
            .find(|r| r.stopped_since.is_some() || r.is_stopped())
            .map(|r| {
                let why = format!(
                    "the {} process (pid {}) stopped answering: it was stopped (SIGSTOP) \
                     {}, not by etic",
                    r.name,
                    r.child.id(),
                    r.at(r
                        .stopped_since
                        .or(self.watch.clock.map(|c| c.model_at(now))))
                );
                (r.child.id(), why)
            })
    }

    /// How long the launcher sleeps between two looks at its children: 2 ms while it has a time
    /// to keep (a process fault to apply, a paused process to resume, a run to stop), else 20 ms,
    /// which only delays its noticing a child's exit. A 2 ms tick throughout was a fiftieth of a
    /// core at speed 1 (`etic run --speed 1 --json`: `resources.launcher_cpu_seconds`).
    fn tick(&self) -> Duration {
        let fault_pending = self
            .faults
            .iter()
            .any(|f| f.done_at.is_none() && f.skipped.is_none());
        let pause_pending = self.running.iter().any(|r| r.paused_until.is_some());
        let ending = self.failure.is_some() || self.interrupted || self.terminate_at.is_some();
        if fault_pending || pause_pending || ending || stop_requested() {
            Duration::from_millis(2)
        } else {
            Duration::from_millis(20)
        }
    }

    /// Kills what still runs once the grace after SIGTERM or SIGINT has passed.
    fn kill_after_grace(&mut self, now: u64) {
        if self.terminate_at.is_some_and(|t| now > t) {
            for r in self.running.iter_mut().filter(|r| r.is_running()) {
                let _ = r.child.kill();
            }
        }
    }

    /// Once every child is reaped: what became of the faults, the journals' accounting, each
    /// child's outcome, the failure named, and the run's resources cleaned.
    fn collect(mut self) -> LaunchOutcome {
        let wall_seconds = (monotonic_ns() - self.started) as f64 * 1e-9;
        let cpu_seconds = children_cpu_seconds() - self.cpu_before;
        // A helper that did not go on SIGTERM when the plant command ended goes now.
        for r in &self.running {
            r.end_group(libc::SIGKILL);
        }
        self.skip_faults_not_done();
        let journal = self.read_journals();
        let (children, bridges) = self.collect_children();
        self.name_the_failure(&children);
        self.say_why_a_bridge_failed(&bridges);
        let network = self.bridges.as_ref().map(|b| NetworkOutcome {
            endpoint: b.endpoint.clone(),
            bridges,
        });
        let (cleaned_dead_nodes, leftover_resources) = clean_run_resources(self.ctx);
        LaunchOutcome {
            children,
            failure: self.failure,
            interrupted: self.interrupted,
            wall_seconds,
            cpu_seconds,
            leftover_resources,
            cleaned_dead_nodes,
            process_faults: self.faults,
            replica_crashes: self.crashes,
            stop_signal: if self.interrupted {
                stop_signal()
            } else {
                None
            },
            journal,
            clock: self.watch.clock,
            launcher_cpu_seconds: 0.0,
            plant_command: None,
            network,
        }
    }

    /// Says why each fault never carried out was not.
    fn skip_faults_not_done(&mut self) {
        for record in self
            .faults
            .iter_mut()
            .filter(|f| f.done_at.is_none() && f.skipped.is_none())
        {
            record.skipped = Some(if self.watch.clock.is_none() {
                "the run's clock never started".into()
            } else {
                "the run had ended".into()
            });
        }
    }

    /// The accounting as the journals hold it, with the model time the plant's last life ended.
    fn read_journals(&mut self) -> JournalAccounting {
        // Every line the roles journalled is in by now: the accounting of a process that died
        // without its report is rebuilt from them.
        self.watch.poll();
        let mut journal = std::mem::take(&mut self.watch.journal);
        journal.plant_ended_at = self
            .running
            .iter()
            .rev()
            .find(|r| r.member == Member::Role(Role::Plant) && r.replica == 0)
            .and_then(|r| r.ended_at)
            .map(|t| t.min(self.ctx.scenario.horizon));
        journal
    }

    /// Each child's outcome with its report and stderr, the bridges' apart; the first failure a
    /// report names, when nothing else failed first.
    fn collect_children(&mut self) -> (Vec<ChildOutcome>, Vec<BridgeOutcome>) {
        let (mut children, mut bridges) = (Vec::new(), Vec::new());
        for mut r in std::mem::take(&mut self.running) {
            let stdout = r.stdout.take().map(FollowedPipe::finish);
            let stderr = r
                .stderr
                .take()
                .map(FollowedPipe::finish)
                .unwrap_or_default();
            let status = r.status.take();
            let output = OutputDropped {
                stdout: stdout.as_ref().map_or(r.stdout_dropped, |o| o.dropped),
                stderr: stderr.dropped,
            };
            let role = match r.member {
                Member::Role(role) => role,
                Member::Bridge(side) => {
                    bridges.push(BridgeOutcome {
                        side,
                        name: r.name.clone(),
                        pid: r.child.id(),
                        exit_code: status.and_then(|s| s.code()),
                        signal: status.and_then(|s| s.signal()),
                        report: stdout.as_ref().and_then(CapturedOutput::report),
                        stderr: stderr.text_with_notice(),
                        output_dropped: output,
                        life: r.life,
                        killed_by_fault: r.killed_by_fault,
                    });
                    continue;
                }
            };
            if stdout.is_some() {
                r.report = stdout.as_ref().and_then(CapturedOutput::report);
            }
            let report = r.report.take();
            if let (Some(rep), None) = (&report, &self.failure) {
                if let ProcessStatus::Failed { message } = &rep.status {
                    self.failure = Some(format!("the {} process failed: {message}", r.name));
                }
            }
            children.push(ChildOutcome {
                role,
                replica: r.replica,
                name: r.name.clone(),
                pid: r.child.id(),
                exit_code: status.and_then(|s| s.code()),
                signal: status.and_then(|s| s.signal()),
                report,
                stderr: stderr.text_with_notice(),
                output_dropped: output,
                stopped_by_launcher: r.stopped_by_launcher,
                life: r.life,
                killed_by_fault: r.killed_by_fault,
            });
        }
        (children, bridges)
    }

    /// A failure that names a bridge's exit code gets what the bridge said of it: its own last
    /// line on stderr (`the trigger left before the end of the run ...`).
    fn say_why_a_bridge_failed(&mut self, bridges: &[BridgeOutcome]) {
        let Some(failure) = &mut self.failure else {
            return;
        };
        for b in bridges {
            let names_it = failure.contains(&format!("the {} process exited with code", b.name));
            let said = b
                .stderr
                .lines()
                .rev()
                .find(|l| l.starts_with("etic-bridge: ") && !l.contains("carrying run"));
            if let (true, Some(said)) = (names_it, said) {
                failure.push_str(&format!(" ({})", said.trim_start_matches("etic-bridge: ")));
            }
        }
    }

    /// Names the process whose own error started the failure, not the ones that noticed it; when
    /// a signal from outside the run started it, that process first, then what a peer saw.
    fn name_the_failure(&mut self, children: &[ChildOutcome]) {
        let cause_pid = self.cause.as_ref().map(|(pid, _)| *pid);
        if let Some(first) = children.iter().find(|c| {
            c.report
                .as_ref()
                .is_some_and(|r| matches!(r.status, ProcessStatus::Failed { .. }))
                && c.exit_code != Some(0)
                && Some(c.pid) != cause_pid
        }) {
            if let Some(ProcessStatus::Failed { message }) =
                first.report.as_ref().map(|r| &r.status)
            {
                self.failure = Some(match &self.cause {
                    Some((_, cause)) if !self.interrupted => {
                        format!("{cause}; the {} reported: {message}", first.name)
                    }
                    _ => format!("the {} process failed: {message}", first.name),
                });
            }
        } else if let (Some((_, cause)), false) = (&self.cause, self.interrupted) {
            self.failure = Some(cause.clone());
        }
    }
}

/// When a run that has not ended has hung (see [`RunContext::longest_run_ns`]).
fn overall_deadline(ctx: &RunContext, started: u64) -> u64 {
    started + ctx.longest_run_ns()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wait_until(what: &str, mut condition: impl FnMut() -> bool) {
        let deadline = monotonic_ns() + 10_000_000_000;
        while !condition() {
            assert!(monotonic_ns() < deadline, "timed out waiting until {what}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    #[test]
    fn a_plant_command_is_execed_after_its_assignments() {
        assert_eq!(exec_line("python3 plant.py"), "exec python3 plant.py");
        assert_eq!(
            exec_line("  A=1 B_2=x  python3 'my plant.py'"),
            "A=1 B_2=x exec python3 'my plant.py'"
        );
        assert_eq!(exec_line("exec ./plant --fast"), "exec ./plant --fast");
        assert_eq!(exec_line("X=1 exec ./plant"), "X=1 exec ./plant");
        // Not assignments: a quoted value, a name with a dash, an option.
        assert_eq!(exec_line("A='1 2' p"), "exec A='1 2' p");
        assert_eq!(exec_line("A-B=1 p"), "exec A-B=1 p");
        assert!(!is_assignment("--flag=1") && !is_assignment("=1") && !is_assignment("1A=2"));
    }

    #[test]
    fn a_child_stopped_by_a_signal_is_seen_stopped() {
        let mut r = Running::start(
            (Member::Role(Role::Trigger), 0, "trigger".into()),
            Path::new("/bin/sleep"),
            &["30".into()],
            &[],
            0,
        )
        .expect("sleep starts");
        let pid = r.child.id();
        signal_child(pid, libc::SIGSTOP);
        wait_until("the child is stopped", || r.is_stopped());
        signal_child(pid, libc::SIGCONT);
        wait_until("the child runs again", || !r.is_stopped());
        let _ = r.child.kill();
        let _ = r.child.wait();
    }

    // The death signal follows the thread that spawned the child: a child spawned by a thread
    // that ends gets SIGTERM at once, which is why `launch` spawns every child on its own thread.
    #[test]
    fn a_child_gets_sigterm_when_its_spawning_thread_ends() {
        let pid = std::thread::spawn(|| {
            let r = Running::start(
                (Member::Role(Role::Plant), 0, "plant".into()),
                Path::new("/bin/sleep"),
                &["30".into()],
                &[],
                0,
            )
            .expect("sleep starts");
            let pid = r.child.id();
            std::mem::forget(r);
            pid
        })
        .join()
        .expect("the spawning thread");
        let mut status = 0;
        // SAFETY: reaping our own child, whose Child handle was forgotten.
        let reaped = unsafe { libc::waitpid(pid as libc::pid_t, &mut status, 0) };
        assert_eq!(reaped, pid as libc::pid_t);
        assert!(libc::WIFSIGNALED(status), "status {status:#x}");
        assert_eq!(libc::WTERMSIG(status), libc::SIGTERM);
    }
}

//! `etic run`: launches plant, trigger and actuator as child processes, watches them, carries out
//! the scheduled process faults (kill and restart, pause and continue), reaps them, cleans what a
//! dead one left in shared memory, and merges their reports.

use etic_common::ipc::clock::monotonic_ns;
use etic_common::ipc::journal::{JournalRecord, JournalTail};
use etic_common::ipc::process::{ProcessReport, ProcessStatus};
use etic_common::ipc::run::{resource_prefix, Role, RunContext};
use etic_common::ipc::signals::stop_requested;
use etic_common::process_faults::{ProcessAction, ProcessFault, ProcessFaultPlan};
use iceoryx2::prelude::*;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::thread::JoinHandle;
use std::time::Duration;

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
    /// The run's directory could not be made, or the run id is taken.
    #[error(transparent)]
    RunDir(#[from] crate::run_dir::RunDirError),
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

/// Follows the plant's and the trigger's journals.
struct Watch {
    plant: JournalTail,
    trigger: JournalTail,
    clock: Option<etic_common::ipc::clock::ModelClock>,
    status: LiveStatus,
}

impl Watch {
    fn poll(&mut self) {
        for record in self.plant.poll() {
            match record {
                JournalRecord::Start { epoch_ns, speed } => {
                    self.clock = Some(etic_common::ipc::clock::ModelClock { epoch_ns, speed })
                }
                JournalRecord::Applied { impulse, .. } => {
                    self.status.impulses += 1;
                    let d = impulse.real_delay;
                    self.status.max_delay = Some(self.status.max_delay.map_or(d, |m| m.max(d)));
                }
                _ => {}
            }
        }
        self.status.events += self
            .trigger
            .poll()
            .iter()
            .filter(|r| matches!(r, JournalRecord::Event { .. }))
            .count() as u64;
        if let Some(c) = self.clock {
            self.status.model_time = c.now().max(0.0);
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
    /// Its pid.
    pub pid: u32,
    /// Its exit code (`None` when killed by a signal).
    pub exit_code: Option<i32>,
    /// The signal that ended it, if any.
    pub signal: Option<i32>,
    /// Its report, if it printed one.
    pub report: Option<ProcessReport>,
    /// The launcher stopped it (after another process failed).
    pub stopped_by_launcher: bool,
    /// Which life of its role this was: 0 first, 1 after the first restart, ...
    pub life: u32,
    /// It was killed by a scheduled `--kill` fault (and restarted).
    pub killed_by_fault: bool,
    /// What it printed on stderr.
    pub stderr: String,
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
    /// Shared-memory files of the run still present after cleanup.
    pub leftover_resources: Vec<String>,
    /// Dead nodes the launcher cleaned up.
    pub cleaned_dead_nodes: u64,
    /// What became of each scheduled process fault.
    pub process_faults: Vec<ProcessFaultRecord>,
}

struct Running {
    role: Role,
    child: Child,
    stdout: Option<JoinHandle<String>>,
    stderr: Option<JoinHandle<String>>,
    status: Option<std::process::ExitStatus>,
    /// The launcher itself sent it SIGTERM or SIGKILL.
    stopped_by_launcher: bool,
    life: u32,
    killed_by_fault: bool,
    /// Stopped by a `--pause` fault; continued at this wall time.
    paused_until: Option<u64>,
}

impl Running {
    fn start(role: Role, path: &Path, args: &[String], life: u32) -> Result<Self, LaunchError> {
        let mut child = Command::new(path)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|source| LaunchError::Spawn {
                role: role.as_str(),
                source,
            })?;
        let stdout = child.stdout.take().map(drain);
        let stderr = child.stderr.take().map(drain);
        Ok(Self {
            role,
            child,
            stdout,
            stderr,
            status: None,
            stopped_by_launcher: false,
            life,
            killed_by_fault: false,
            paused_until: None,
        })
    }

    fn is_running(&self) -> bool {
        self.status.is_none()
    }
}

fn drain(mut pipe: impl Read + Send + 'static) -> JoinHandle<String> {
    // Each pipe is read on its own thread: a report larger than the pipe buffer would otherwise
    // block the child before it exits.
    std::thread::spawn(move || {
        let mut text = String::new();
        let _ = pipe.read_to_string(&mut text);
        text
    })
}

/// Where the role binaries live: next to the running `etic`, else on `PATH`.
pub fn role_binary(role: Role) -> Result<PathBuf, LaunchError> {
    find_binary(role.as_str())
}

/// Finds the binary `name` that `etic` runs: next to the running `etic` first (a build directory
/// or an install holds all of them), then in the directories of `PATH` (`cargo install` puts each
/// crate's binaries in `~/.cargo/bin`); empty `PATH` entries, the working directory, are skipped.
pub fn find_binary(name: &'static str) -> Result<PathBuf, LaunchError> {
    use std::os::unix::fs::PermissionsExt;
    let is_executable = |p: &Path| {
        std::fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
    };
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
    // SAFETY: getrusage writes into the zeroed struct we own.
    let usage = unsafe {
        let mut u: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_CHILDREN, &mut u);
        u
    };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(usage.ru_utime) + tv(usage.ru_stime)
}

/// Removes the ports and nodes that dead processes of the run left behind; returns how many.
fn clean_dead_nodes(ctx: &RunContext) -> u64 {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(&ctx.config, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
    cleaned
}

/// Removes what dead nodes of the run left behind and lists the run's files still in /dev/shm.
pub fn clean_run_resources(ctx: &RunContext) -> (u64, Vec<String>) {
    let cleaned = clean_dead_nodes(ctx);
    etic_common::ipc::ports::remove_domain_if_unused::<ipc::Service>(ctx);
    let prefix = resource_prefix(&ctx.settings.run_id);
    let leftovers = std::fs::read_dir("/dev/shm")
        .map(|dir| {
            dir.filter_map(|e| e.ok())
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with(&prefix))
                .collect()
        })
        .unwrap_or_default();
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
    process_faults: &ProcessFaultPlan,
    on_status: &mut dyn FnMut(&LiveStatus),
) -> Result<LaunchOutcome, LaunchError> {
    // First what the user can fix by what they typed (TMPDIR, a run id in use), and before any
    // iceoryx2 resource exists.
    let journals = crate::run_dir::RunDir::create(&ctx.settings.run_id)?;
    let binaries = Role::ALL
        .iter()
        .map(|&r| role_binary(r).map(|p| (r, p)))
        .collect::<Result<Vec<_>, _>>()?;
    // The flags carry every number of the scenario but not the plant's matrices: those go to the
    // children as a scenario file holding just the [plant] table (the flags override the rest).
    let plant_toml = etic_common::scenario_file::plant_toml(&ctx.scenario.plant);
    let plant_file = journals
        .write_file("plant.toml", plant_toml.as_bytes())
        .map_err(|source| LaunchError::JournalDir {
            path: journals.path().join("plant.toml").display().to_string(),
            source,
        })?;
    let mut args = vec!["--scenario".to_string(), plant_file.display().to_string()];
    args.extend(ctx.scenario.to_args());
    args.extend(ctx.settings.to_args());
    args.extend(ctx.faults.to_args());
    args.push("--json".into());
    if let Some(dir) = histograms {
        args.extend(["--histograms".into(), dir.display().to_string()]);
    }
    let args_of = |role: Role, resume: bool| {
        let mut a = args.clone();
        a.extend([
            "--journal".into(),
            journals.journal_of(role).display().to_string(),
        ]);
        if resume {
            a.push("--resume".into());
        }
        a
    };
    let started = monotonic_ns();
    let cpu_before = children_cpu_seconds();
    let mut running: Vec<Running> = Vec::new();
    for (role, path) in &binaries {
        match Running::start(*role, path, &args_of(*role, false), 0) {
            Ok(r) => running.push(r),
            Err(e) => {
                for r in &mut running {
                    let _ = r.child.kill();
                    let _ = r.child.wait();
                }
                return Err(e);
            }
        }
    }
    let mut faults: Vec<ProcessFaultRecord> = process_faults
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
        .collect();
    let mut watch = Watch {
        plant: JournalTail::new(journals.journal_of(Role::Plant)),
        trigger: JournalTail::new(journals.journal_of(Role::Trigger)),
        clock: None,
        status: LiveStatus::default(),
    };
    let mut next_status = 0u64;

    // A run that has not ended long after its horizon has hung somewhere.
    let speed = ctx.settings.speed;
    let expected_ns = (ctx.scenario.horizon + process_faults.total_pause()) / speed * 1e9;
    let restarts = process_faults.faults.len() as u64;
    let overall_deadline = started
        + expected_ns as u64
        + etic_common::ipc::run::JOIN_TIMEOUT_NS
        + (4 + restarts) * ctx.settings.stall_timeout_ns
        + 10_000_000_000;
    let mut failure: Option<String> = None;
    let mut interrupted = false;
    let mut terminate_at: Option<u64> = None;
    loop {
        for r in &mut running {
            if r.status.is_none() {
                if let Ok(Some(status)) = r.child.try_wait() {
                    r.status = Some(status);
                    if !status.success() && failure.is_none() && !interrupted {
                        failure = Some(match status.code() {
                            Some(code) => {
                                format!("the {} process exited with code {code}", r.role.as_str())
                            }
                            None => {
                                format!("the {} process was killed by a signal", r.role.as_str())
                            }
                        });
                    }
                }
            }
        }
        if running.iter().all(|r| r.status.is_some()) {
            break;
        }
        let now = monotonic_ns();
        // The clock is needed at once when faults are due; the status only every 100 ms.
        if (watch.clock.is_none() && !faults.is_empty()) || now >= next_status {
            watch.poll();
        }
        if now >= next_status {
            next_status = now + 100_000_000;
            on_status(&watch.status);
        }
        let clock = watch.clock;
        if let (Some(clock), true) = (clock, failure.is_none() && !interrupted) {
            for record in faults
                .iter_mut()
                .filter(|f| f.done_at.is_none() && f.skipped.is_none())
            {
                if now < clock.wall_ns_at(record.fault.at) {
                    continue;
                }
                let role = record.fault.role;
                let Some(i) = running
                    .iter()
                    .rposition(|r| r.role == role && r.is_running())
                else {
                    record.skipped =
                        Some(format!("the {} process had already ended", role.as_str()));
                    continue;
                };
                if running[i].paused_until.is_some() {
                    record.skipped = Some(format!("the {} process was paused", role.as_str()));
                    continue;
                }
                record.pid = Some(running[i].child.id());
                match record.fault.action {
                    ProcessAction::Kill => {
                        let victim = &mut running[i];
                        let _ = victim.child.kill();
                        record.done_at = Some(clock.model_at(monotonic_ns()));
                        victim.status = victim.child.wait().ok();
                        victim.killed_by_fault = true;
                        // The dead process's ports must go before its successor opens its own.
                        clean_dead_nodes(ctx);
                        let path = &binaries
                            .iter()
                            .find(|(r, _)| *r == role)
                            .expect("every role")
                            .1;
                        let life = victim.life + 1;
                        match Running::start(role, path, &args_of(role, true), life) {
                            Ok(next) => {
                                record.new_pid = Some(next.child.id());
                                record.back_at = Some(clock.model_at(monotonic_ns()));
                                running.push(next);
                            }
                            Err(e) => {
                                failure = Some(format!("restarting after {}: {e}", record.fault))
                            }
                        }
                    }
                    ProcessAction::Pause { duration } => {
                        signal_child(running[i].child.id(), libc::SIGSTOP);
                        record.done_at = Some(clock.model_at(monotonic_ns()));
                        running[i].paused_until =
                            Some(clock.wall_ns_at(record.fault.at + duration));
                    }
                }
            }
        }
        for r in running.iter_mut().filter(|r| r.is_running()) {
            let Some(until) = r.paused_until else {
                continue;
            };
            let ending = failure.is_some() || interrupted;
            if now >= until || ending {
                signal_child(r.child.id(), libc::SIGCONT);
                r.paused_until = None;
                if let (Some(record), Some(clock)) = (
                    faults.iter_mut().rev().find(|f| {
                        f.pid == Some(r.child.id()) && f.back_at.is_none() && f.done_at.is_some()
                    }),
                    clock,
                ) {
                    record.back_at = Some(clock.model_at(monotonic_ns()));
                }
            }
        }
        if stop_requested() && !interrupted {
            interrupted = true;
            for r in running.iter().filter(|r| r.is_running()) {
                signal_child(r.child.id(), libc::SIGINT);
            }
            terminate_at = Some(now + TERMINATE_GRACE_NS + ctx.settings.stall_timeout_ns);
        }
        if now > overall_deadline && failure.is_none() {
            let hung: Vec<String> = running
                .iter()
                .filter(|r| r.is_running())
                .map(|r| format!("{} (pid {})", r.role.as_str(), r.child.id()))
                .collect();
            failure = Some(format!(
                "the run did not finish in time; still running: {}",
                hung.join(", ")
            ));
        }
        if failure.is_some() && terminate_at.is_none() {
            for r in running.iter_mut().filter(|r| r.is_running()) {
                r.stopped_by_launcher = true;
                signal_child(r.child.id(), libc::SIGCONT);
                signal_child(r.child.id(), libc::SIGTERM);
            }
            terminate_at = Some(now + TERMINATE_GRACE_NS);
        }
        if terminate_at.is_some_and(|t| now > t) {
            for r in running.iter_mut().filter(|r| r.is_running()) {
                let _ = r.child.kill();
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    let wall_seconds = (monotonic_ns() - started) as f64 * 1e-9;
    let cpu_seconds = children_cpu_seconds() - cpu_before;
    for record in faults
        .iter_mut()
        .filter(|f| f.done_at.is_none() && f.skipped.is_none())
    {
        record.skipped = Some(if watch.clock.is_none() {
            "the run's clock never started".into()
        } else {
            "the run had ended".into()
        });
    }

    let mut children = Vec::new();
    for mut r in running {
        let stdout = r
            .stdout
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        let stderr = r
            .stderr
            .take()
            .and_then(|h| h.join().ok())
            .unwrap_or_default();
        let status = r.status.take();
        use std::os::unix::process::ExitStatusExt;
        let report: Option<ProcessReport> = serde_json::from_str(stdout.trim()).ok();
        if let (Some(rep), None) = (&report, &failure) {
            if let ProcessStatus::Failed { message } = &rep.status {
                failure = Some(format!("the {} process failed: {message}", r.role.as_str()));
            }
        }
        children.push(ChildOutcome {
            role: r.role,
            pid: r.child.id(),
            exit_code: status.and_then(|s| s.code()),
            signal: status.and_then(|s| s.signal()),
            report,
            stderr,
            stopped_by_launcher: r.stopped_by_launcher,
            life: r.life,
            killed_by_fault: r.killed_by_fault,
        });
    }
    // Name the process whose own error started the failure, not the ones that noticed it.
    if let Some(first) = children.iter().find(|c| {
        c.report
            .as_ref()
            .is_some_and(|r| matches!(r.status, ProcessStatus::Failed { .. }))
            && c.exit_code != Some(0)
    }) {
        if let Some(ProcessStatus::Failed { message }) = first.report.as_ref().map(|r| &r.status) {
            let dead: Vec<&ChildOutcome> = children
                .iter()
                .filter(|c| c.signal.is_some() && !c.stopped_by_launcher && !c.killed_by_fault)
                .collect();
            failure = Some(match dead.first() {
                Some(d) if !interrupted => format!(
                    "the {} process (pid {}) was killed by signal {}; the {} reported: {message}",
                    d.role.as_str(),
                    d.pid,
                    d.signal.unwrap_or(0),
                    first.role.as_str()
                ),
                _ => format!("the {} process failed: {message}", first.role.as_str()),
            });
        }
    }
    let (cleaned_dead_nodes, leftover_resources) = clean_run_resources(ctx);
    drop(journals);
    Ok(LaunchOutcome {
        children,
        failure,
        interrupted,
        wall_seconds,
        cpu_seconds,
        leftover_resources,
        cleaned_dead_nodes,
        process_faults: faults,
    })
}

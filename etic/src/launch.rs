//! `etic run`: launches plant, trigger and actuator as child processes, watches them, reaps them,
//! cleans what a dead one left in shared memory, and merges their reports.

use etic_common::ipc::clock::monotonic_ns;
use etic_common::ipc::process::{ProcessReport, ProcessStatus};
use etic_common::ipc::run::{resource_prefix, Role, RunContext};
use etic_common::ipc::signals::stop_requested;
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
    /// A role binary is not where it should be.
    #[error("cannot find the {role} binary at {path} (build all binaries with `cargo build --workspace`)")]
    MissingBinary {
        /// The role.
        role: &'static str,
        /// Where it was looked for.
        path: String,
    },
    /// A child could not be started.
    #[error("cannot start the {role} process: {source}")]
    Spawn {
        /// The role.
        role: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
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
}

struct Running {
    role: Role,
    child: Child,
    stdout: Option<JoinHandle<String>>,
    stderr: Option<JoinHandle<String>>,
    status: Option<std::process::ExitStatus>,
    /// The launcher itself sent it SIGTERM or SIGKILL.
    stopped_by_launcher: bool,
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

/// Where the role binaries live: next to the running `etic`.
pub fn role_binary(role: Role) -> Result<PathBuf, LaunchError> {
    let exe = std::env::current_exe().unwrap_or_default();
    let path = exe
        .parent()
        .map(|d| d.join(role.as_str()))
        .unwrap_or_default();
    if path.is_file() {
        Ok(path)
    } else {
        Err(LaunchError::MissingBinary {
            role: role.as_str(),
            path: path.display().to_string(),
        })
    }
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

/// Removes what dead nodes of the run left behind and lists the run's files still in /dev/shm.
pub fn clean_run_resources(ctx: &RunContext) -> (u64, Vec<String>) {
    let mut cleaned = 0;
    let _ = Node::<ipc::Service>::list(&ctx.config, |state| {
        if let NodeState::Dead(view) = state {
            if view.try_remove_stale_resources().is_ok() {
                cleaned += 1;
            }
        }
        CallbackProgression::Continue
    });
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

/// Launches the three roles for `ctx`, waits for them and reaps them.
///
/// The children share the launcher's process group, so a Ctrl-C at the terminal reaches all of
/// them; a SIGINT or SIGTERM sent to the launcher alone is forwarded.
pub fn launch(ctx: &RunContext, histograms: Option<&Path>) -> Result<LaunchOutcome, LaunchError> {
    let binaries = Role::ALL
        .iter()
        .map(|&r| role_binary(r).map(|p| (r, p)))
        .collect::<Result<Vec<_>, _>>()?;
    let mut args = ctx.scenario.to_args();
    args.extend(ctx.settings.to_args());
    args.extend(ctx.faults.to_args());
    args.push("--json".into());
    if let Some(dir) = histograms {
        args.extend(["--histograms".into(), dir.display().to_string()]);
    }
    let started = monotonic_ns();
    let cpu_before = children_cpu_seconds();
    let mut running: Vec<Running> = Vec::new();
    for (role, path) in binaries {
        let spawned = Command::new(&path)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn();
        let mut child = match spawned {
            Ok(c) => c,
            Err(source) => {
                for r in &mut running {
                    let _ = r.child.kill();
                    let _ = r.child.wait();
                }
                return Err(LaunchError::Spawn {
                    role: role.as_str(),
                    source,
                });
            }
        };
        let stdout = child.stdout.take().map(drain);
        let stderr = child.stderr.take().map(drain);
        running.push(Running {
            role,
            child,
            stdout,
            stderr,
            status: None,
            stopped_by_launcher: false,
        });
    }

    // A run that has not ended long after its horizon has hung somewhere.
    let expected_ns = ctx.scenario.horizon / ctx.settings.speed * 1e9;
    let overall_deadline = started
        + expected_ns as u64
        + etic_common::ipc::run::JOIN_TIMEOUT_NS
        + 4 * ctx.settings.stall_timeout_ns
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
        if stop_requested() && !interrupted {
            interrupted = true;
            for r in running.iter().filter(|r| r.status.is_none()) {
                signal_child(r.child.id(), libc::SIGINT);
            }
            terminate_at = Some(now + TERMINATE_GRACE_NS + ctx.settings.stall_timeout_ns);
        }
        if now > overall_deadline && failure.is_none() {
            let hung: Vec<String> = running
                .iter()
                .filter(|r| r.status.is_none())
                .map(|r| format!("{} (pid {})", r.role.as_str(), r.child.id()))
                .collect();
            failure = Some(format!(
                "the run did not finish in time; still running: {}",
                hung.join(", ")
            ));
        }
        if failure.is_some() && terminate_at.is_none() {
            for r in running.iter_mut().filter(|r| r.status.is_none()) {
                r.stopped_by_launcher = true;
                signal_child(r.child.id(), libc::SIGTERM);
            }
            terminate_at = Some(now + TERMINATE_GRACE_NS);
        }
        if terminate_at.is_some_and(|t| now > t) {
            for r in running.iter_mut().filter(|r| r.status.is_none()) {
                let _ = r.child.kill();
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let wall_seconds = (monotonic_ns() - started) as f64 * 1e-9;
    let cpu_seconds = children_cpu_seconds() - cpu_before;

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
                .filter(|c| c.signal.is_some() && !c.stopped_by_launcher)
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
    Ok(LaunchOutcome {
        children,
        failure,
        interrupted,
        wall_seconds,
        cpu_seconds,
        leftover_resources,
        cleaned_dead_nodes,
    })
}

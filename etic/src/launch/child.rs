//! One child of the launcher, a role's process or a host's bridge: started so that it dies with
//! the launcher, its output followed, its end read and judged (asked for, or unbidden and why).

use super::binaries::BRIDGE_BINARY;
use super::error::LaunchError;
use super::outcome::ChildReport;
use crate::child_output::FollowedPipe;
use etic_common::ipc::bridge_report::HostSide;
use etic_common::ipc::clock::{monotonic_ns, ModelClock};
use etic_common::ipc::signals::signal_name;
use etic_role::ProcessStatus;
use etic_spec::role::Role;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::Path;
use std::process::{Child, Command, Stdio};

/// A child of the launcher: a process of one of the loop's roles or, in a run of two hosts, the
/// bridge of one host.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Member {
    Role(Role),
    Bridge(HostSide),
}

impl Member {
    /// Its binary's name.
    pub(super) fn binary(self) -> &'static str {
        match self {
            Self::Role(role) => role.as_str(),
            Self::Bridge(_) => BRIDGE_BINARY,
        }
    }
}

/// One life of a child: its process, its followed output, and what the launcher knows of it.
pub(super) struct Running {
    pub(super) member: Member,
    pub(super) replica: u32,
    /// `trigger`, or with replicas `trigger.1`: in every message about it.
    pub(super) name: String,
    pub(super) child: Child,
    pub(super) stdout: Option<FollowedPipe>,
    pub(super) stderr: Option<FollowedPipe>,
    /// Bytes of its stdout dropped before the tail the launcher kept.
    pub(super) stdout_dropped: u64,
    /// It leads a process group of its own (a plant command), which goes when it does.
    pub(super) own_group: bool,
    pub(super) status: Option<std::process::ExitStatus>,
    /// The launcher itself sent it SIGTERM or SIGKILL.
    pub(super) stopped_by_launcher: bool,
    pub(super) life: u32,
    pub(super) killed_by_fault: bool,
    /// Stopped by a `--pause` fault; continued at this wall time.
    pub(super) paused_until: Option<u64>,
    /// Model time it was first seen stopped (state T) without a `--pause` of the launcher's.
    pub(super) stopped_since: Option<f64>,
    /// Model time it ended (`None` before the clock started, or while it runs).
    pub(super) ended_at: Option<f64>,
    /// Its report, read once it ended.
    pub(super) report: Option<ChildReport>,
    /// The command of a plant of the user's own (`--plant-cmd`), named in what is said of it.
    pub(super) command: Option<String>,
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
    pub(super) fn start(
        who: (Member, u32, String),
        path: &Path,
        args: &[String],
        env: &[(&str, std::ffi::OsString)],
        life: u32,
    ) -> Result<Self, LaunchError> {
        Self::start_with(who, path, args, env, life, |_| {})
    }

    /// As [`Running::start`], with `configure` applied to the command before it is spawned.
    pub(super) fn start_with(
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

    pub(super) fn is_running(&self) -> bool {
        self.status.is_none()
    }

    /// Sends `signal` to what is left of its process group, if it leads one: the helpers a plant
    /// command left behind. Its pid, the group's id, is not reused while the group has members.
    pub(super) fn end_group(&self, signal: libc::c_int) {
        if self.own_group {
            // SAFETY: kill(2) of the group this child was made the leader of.
            unsafe {
                libc::kill(-(self.child.id() as libc::pid_t), signal);
            }
        }
    }

    /// Records that it ended: when, and what it reported (its stdout closes as it exits).
    pub(super) fn ended(&mut self, status: std::process::ExitStatus, clock: Option<ModelClock>) {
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

    pub(super) fn at(&self, t: Option<f64>) -> String {
        t.map_or("before the run's clock started".into(), |t| {
            format!("at model t = {t:.4}")
        })
    }

    /// Why it ended if it was not asked to by the launcher and did not finish its part: killed
    /// or stopped by a signal from outside the run, or failed.
    pub(super) fn unbidden_end(&self) -> Option<String> {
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
    pub(super) fn left_before_the_horizon(&self, horizon: f64) -> Option<String> {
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
    pub(super) fn is_stopped(&self) -> bool {
        let path = format!("/proc/{}/stat", self.child.id());
        std::fs::read_to_string(path).is_ok_and(|stat| {
            // The state follows the command name, which is in parentheses and may hold spaces.
            stat.rsplit_once(')')
                .and_then(|(_, rest)| rest.split_whitespace().next())
                .is_some_and(|state| state == "T" || state == "t")
        })
    }
}

pub(super) fn signal_child(pid: u32, signal: libc::c_int) {
    // SAFETY: sending a signal to our own, not yet reaped child.
    unsafe {
        libc::kill(pid as libc::pid_t, signal);
    }
}

pub(super) fn children_cpu_seconds() -> f64 {
    etic_common::ipc::clock::cpu_seconds_of(libc::RUSAGE_CHILDREN)
}

#[cfg(test)]
mod tests {
    use super::*;
    use etic_common::ipc::clock::monotonic_ns;
    use std::time::Duration;

    fn wait_until(what: &str, mut condition: impl FnMut() -> bool) {
        let deadline = monotonic_ns() + 10_000_000_000;
        while !condition() {
            assert!(monotonic_ns() < deadline, "timed out waiting until {what}");
            std::thread::sleep(Duration::from_millis(5));
        }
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

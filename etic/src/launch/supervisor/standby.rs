//! Hot standby against a crash from outside the run: a replica killed by a signal etic did not
//! send, while the other replica of its role runs, is named and started again as a `--kill`
//! would start it, and the run goes on.

use super::Supervisor;
use crate::launch::child::Member;
use etic_common::ipc::clock::monotonic_ns;
use etic_spec::role::Role;
use std::os::unix::process::ExitStatusExt;

/// A replica that died by a signal from outside the run while its peer ran on (hot standby):
/// the run goes on, and the replica is started again as after a `--kill`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ReplicaCrash {
    /// Its name, `trigger.1`.
    pub process: String,
    /// Its pid.
    pub pid: u32,
    /// The signal that killed it, or that it caught and stopped on.
    pub signal: Option<i32>,
    /// Model time it was seen dead.
    pub at: Option<f64>,
    /// What ended it, in words.
    pub message: String,
    /// The pid of its next life.
    pub new_pid: Option<u32>,
    /// Model time its next life was started.
    pub back_at: Option<f64>,
    /// Why it was not started again, if it was not.
    pub not_restarted: Option<String>,
}

/// Wall seconds a restarted process needs to rejoin the run: one started again later than that
/// before the horizon would miss the end of the run and hang its peers.
pub const RESTART_REJOIN_WALL_S: f64 = 0.2;

impl Supervisor<'_> {
    /// Whether the loop goes on without the ended child `i`: it is one replica of a role whose
    /// other replica runs (not paused or stopped), in a mid-run on one host (across hosts a
    /// bridge ends the run when a process it stands in for leaves) and not a plant of the user's
    /// own (which keeps no journal to start again from).
    pub(super) fn standby_carries_on(&self, i: usize) -> bool {
        let dead = &self.running[i];
        let Member::Role(role) = dead.member else {
            return false;
        };
        let restartable = !(role == Role::Plant && self.foreign_plant.is_some());
        let peer_runs = self.running.iter().any(|r| {
            r.member == dead.member
                && r.replica != dead.replica
                && r.is_running()
                && r.paused_until.is_none()
                && r.stopped_since.is_none()
        });
        self.watch.clock.is_some()
            && !self.ctx.settings.hosts
            && self.ctx.settings.replicas_of(role) > 1
            && restartable
            && peer_runs
    }

    /// Records the crash of the replica `i` its peer outlives and starts its next life, as a
    /// `--kill` would, unless the run is too near its end for it to rejoin.
    pub(super) fn survive_replica_crash(&mut self, i: usize, message: String) {
        let dead = &self.running[i];
        let signal = dead
            .status
            .and_then(|s| s.signal())
            .or(dead.report.as_ref().and_then(|r| r.stop_signal));
        let mut crash = ReplicaCrash {
            process: dead.name.clone(),
            pid: dead.child.id(),
            signal,
            at: dead.ended_at,
            message,
            new_pid: None,
            back_at: None,
            not_restarted: None,
        };
        let clock = self.watch.clock.expect("a crash survived in mid-run");
        let rejoin = RESTART_REJOIN_WALL_S * self.ctx.settings.speed;
        if clock.now() + rejoin >= self.ctx.scenario.horizon {
            crash.not_restarted = Some(format!(
                "within {rejoin} model s ({RESTART_REJOIN_WALL_S} s of wall time) of the \
                 horizon: too late to rejoin"
            ));
        } else {
            match self.restart(i) {
                Ok(pid) => {
                    crash.new_pid = Some(pid);
                    crash.back_at = Some(clock.model_at(monotonic_ns()));
                    // The restart takes its time as a planned one's does.
                    self.overall_deadline += self.ctx.settings.stall_timeout_ns;
                }
                Err(e) => self.failure = Some(format!("{}; starting it again: {e}", crash.message)),
            }
        }
        self.crashes.push(crash);
    }
}

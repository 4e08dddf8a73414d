//! The scheduled process faults (`--kill`, `--pause`) carried out on the run's children: a
//! kill restarts the process's next life once its ports are gone, a pause continues it on time.

use super::Supervisor;
use crate::launch::child::{signal_child, Member};
use crate::launch::cleanup::clean_dead_nodes;
use crate::launch::error::LaunchError;
use crate::launch::outcome::ProcessFaultRecord;
use etic_common::ipc::clock::{monotonic_ns, ModelClock};
use etic_spec::process_faults::{FaultProcess, ProcessAction};

impl Supervisor<'_> {
    /// Carries out the scheduled process faults whose time has come, once the run's clock has
    /// started and while the run is neither failing nor interrupted.
    pub(in crate::launch) fn apply_due_process_faults(&mut self, now: u64) {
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
    pub(super) fn restart(&mut self, i: usize) -> Result<u32, LaunchError> {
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
    pub(in crate::launch) fn resume_paused(&mut self, now: u64) {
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
}

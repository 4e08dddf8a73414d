//! Once every child is reaped: what became of the faults, the journals' accounting, each
//! child's and bridge's outcome, the failure named after the process that started it, and the
//! run's resources cleaned.

use super::Supervisor;
use crate::child_output::{CapturedOutput, FollowedPipe};
use crate::launch::child::{children_cpu_seconds, Member};
use crate::launch::cleanup::clean_run_resources;
use crate::launch::journals::JournalAccounting;
use crate::launch::outcome::{
    BridgeOutcome, ChildOutcome, LaunchOutcome, NetworkOutcome, OutputDropped,
};
use etic_common::ipc::clock::monotonic_ns;
use etic_common::ipc::signals::stop_signal;
use etic_role::ProcessStatus;
use etic_spec::role::Role;
use std::os::unix::process::ExitStatusExt;

impl Supervisor<'_> {
    /// Once every child is reaped: what became of the faults, the journals' accounting, each
    /// child's outcome, the failure named, and the run's resources cleaned.
    pub(in crate::launch) fn collect(mut self) -> LaunchOutcome {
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

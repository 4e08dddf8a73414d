//! One run's children, stepped by `launch` until every one is reaped: spawned, polled, their
//! journals followed, stopped on a failure or a stop request; the process faults
//! ([`faults`]), the hot standby of replicas ([`standby`]) and the outcome collected once all
//! have ended ([`collect`]) each in a part of their own.

use super::bridges::BridgeLaunch;
use super::child::{children_cpu_seconds, signal_child, Member, Running};
use super::error::LaunchError;
use super::journals::{JournalWatch, LiveStatus};
use super::outcome::ProcessFaultRecord;
use super::plant_command::{PlantCommand, REPORT_ENV, WIRE_CARD_ENV};
use super::ReplicaCrash;
use etic_common::ipc::bridge_report::HostSide;
use etic_common::ipc::clock::monotonic_ns;
use etic_common::ipc::run::RunContext;
use etic_common::ipc::signals::stop_requested;
use etic_role::ProcessStatus;
use etic_spec::process_faults::{FaultProcess, ProcessFaultPlan};
use etic_spec::role::Role;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::time::Duration;

mod collect;
mod faults;
pub(super) mod standby;

/// Grace period between SIGTERM and SIGKILL when the launcher tears a run down.
const TERMINATE_GRACE_NS: u64 = 3_000_000_000;

/// One run's children and what the launcher knows of them, stepped by `launch` until every
/// child has been reaped.
pub(super) struct Supervisor<'a> {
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
    pub(super) fn spawn_roles(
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
    pub(super) fn poll_children(&mut self) -> bool {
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
    pub(super) fn follow_journals(&mut self, now: u64, on_status: &mut dyn FnMut(&LiveStatus)) {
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

    /// Passes a stop asked of the launcher (Ctrl-C, SIGTERM) on to the children, once.
    pub(super) fn forward_stop_request(&mut self, now: u64) {
        if stop_requested() && !self.interrupted {
            self.interrupted = true;
            for r in self.running.iter().filter(|r| r.is_running()) {
                signal_child(r.child.id(), libc::SIGINT);
            }
            self.terminate_at = Some(now + TERMINATE_GRACE_NS + self.ctx.settings.stall_timeout_ns);
        }
    }

    /// Fails the run, naming the children still running, once it has overrun its deadline.
    pub(super) fn check_overall_deadline(&mut self, now: u64) {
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
    pub(super) fn stop_all_after_failure(&mut self, now: u64) {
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
    /// which only delays its noticing a child's exit. A 2 ms tick throughout was most of the
    /// launcher's CPU at speed 1 (`etic run --speed 1 --json`: `resources.launcher_cpu_seconds`;
    /// docs/benchmarks.md).
    pub(super) fn tick(&self) -> Duration {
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
    pub(super) fn kill_after_grace(&mut self, now: u64) {
        if self.terminate_at.is_some_and(|t| now > t) {
            for r in self.running.iter_mut().filter(|r| r.is_running()) {
                let _ = r.child.kill();
            }
        }
    }
}

/// When a run that has not ended has hung (see [`RunContext::longest_run_ns`]).
fn overall_deadline(ctx: &RunContext, started: u64) -> u64 {
    started + ctx.longest_run_ns()
}

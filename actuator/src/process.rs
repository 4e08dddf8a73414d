//! The actuator process: buffers snapshots and fires each at `t_k + tau` by the model clock with a
//! precise timer (absolute sleep, spin, or sleep then spin, by the wait strategy), measuring how far
//! each send lands from its target.

use crate::report::ActuatorPart;
use crate::{Snapshot, SnapshotBuffer};
use etic_common::ipc::clock::{monotonic_ns, spin_until_ns, ModelClock};
use etic_common::ipc::journal::{Journal, JournalRecord};
use etic_common::ipc::latency::LatencyHistogram;
use etic_common::ipc::ports::{
    wait_precisely_until, FaultyOutbox, Inbox, LoopService, Outbox, HYBRID_SPIN_NS, IMPULSE_QOS,
    SNAPSHOT_QOS,
};
use etic_common::ipc::run::{
    RunContext, WaitStrategy, IMPULSE_CHANNEL, PEER_CHECK_NS, SNAPSHOT_CHANNEL,
};
use etic_common::ipc::signals::stop_requested;
use etic_common::ipc::wire::{ControllerSnapshot, Impulse, IMPULSE_ANNOUNCE, SNAPSHOT_END};
use etic_common::ipc::wire_check::RunLimits;
use etic_role::{give_up_unless_joined, PeerPresence, ProcessStatus, RoleError};
use etic_role::{run_role, Finished, FirstCopies, RoleProcess, RoleRun};
use etic_spec::role::Role;
use iceoryx2::prelude::*;

struct ActuatorLoop<'a, S: LoopService, const N: usize> {
    ctx: &'a RunContext,
    /// The node its ports belong to, alive as long as they are.
    _node: Node<S>,
    snapshots: Inbox<S, ControllerSnapshot>,
    impulses: FaultyOutbox<S, Impulse>,
    buffer: SnapshotBuffer<N>,
    clock: Option<ModelClock>,
    part: ActuatorPart,
    snapshot_hop: LatencyHistogram,
    fire_error: LatencyHistogram,
    /// Impulses made ahead of their fire instant (see `stage_due`), kept for its reuse.
    staged: Vec<Impulse>,
    journal: Journal,
    /// With replicas, the events whose snapshot this actuator holds or fired: the other trigger's
    /// copy is dropped.
    first_copies: FirstCopies,
    /// What the run's snapshots can hold.
    limits: RunLimits,
}

impl<S: LoopService, const N: usize> ActuatorLoop<'_, S, N> {
    fn on_snapshot(&mut self, s: &ControllerSnapshot) -> Result<(), RoleError> {
        let received = monotonic_ns();
        self.limits
            .check_snapshot(s, received)
            .map_err(|e| RoleError::BadMessage {
                peer: Role::Trigger.as_str().to_string(),
                reason: e.to_string(),
            })?;
        self.snapshot_hop.record(received as i64 - s.send_ns as i64);
        if self.ctx.settings.replicas > 1 && !self.first_copies.take(s.k) {
            return Ok(());
        }
        let clock = ModelClock {
            epoch_ns: s.epoch_ns,
            speed: s.speed,
        };
        self.clock = Some(clock);
        if s.fire_at < clock.model_at(received) {
            self.part.arrived_late += 1;
        }
        self.buffer.push(Snapshot {
            k: s.k,
            t_event: s.t_event,
            fire_at: s.fire_at,
            u: s.control::<N>(),
        });
        self.part.max_pending = self.buffer.max_pending();
        // Tell the plant when to be awake; the impulse itself still decides when it jumps. With
        // replicas the plant spins for no impulse (`place_process`), and each notice only woke it
        // between an event and its fire time, on both CPUs.
        if self.ctx.settings.wait == WaitStrategy::Hybrid && self.ctx.settings.replicas == 1 {
            let mut notice = Impulse::of(s);
            notice.flags = IMPULSE_ANNOUNCE;
            notice.u = [0.0; etic_common::ipc::wire::MAX_DIM];
            notice.target_ns = clock.wall_ns_reaching(s.fire_at);
            notice.replica = self.ctx.replica;
            notice.send_ns = monotonic_ns();
            self.impulses.outbox().send(notice)?;
        }
        Ok(())
    }

    /// Takes every snapshot due by wall instant `fire_ns` from the buffer and makes its impulse,
    /// ahead of the instant: after the wait only the stamp and the send are left. Done after it,
    /// this bookkeeping ran on caches cold from the sleep before the spin and made the fire error
    /// several times what a spin alone leaves (`etic run --horizon 75 --json`, alternated:
    /// docs/benchmarks.md, "Speed 1, the default wait and the fire path").
    fn stage_due(&mut self, clock: ModelClock, fire_ns: u64) {
        let due_at = clock.model_at(fire_ns);
        while let Some(s) = self.buffer.pop_due(due_at) {
            let mut impulse = Impulse::new(s.k, s.t_event, s.fire_at, &s.u);
            impulse.target_ns = clock.wall_ns_reaching(s.fire_at);
            impulse.replica = self.ctx.replica;
            self.staged.push(impulse);
        }
    }

    /// Sends the staged impulses, each stamped as it goes.
    fn fire_staged(&mut self, clock: ModelClock) -> Result<(), RoleError> {
        for i in 0..self.staged.len() {
            let impulse = self.staged[i];
            let fired = monotonic_ns();
            self.impulses
                .send(impulse, impulse.k, impulse.t_event, &clock, |i| {
                    i.send_ns = monotonic_ns()
                })?;
            // The actuator's own timing; an injected delay shows in the real delay instead.
            self.fire_error
                .record(fired as i64 - impulse.target_ns as i64);
            self.part.fired += 1;
            self.journal
                .append(&JournalRecord::Fired { k: impulse.k })?;
        }
        self.staged.clear();
        Ok(())
    }
}

impl<'a, S: LoopService, const N: usize> RoleProcess<'a, S> for ActuatorLoop<'a, S, N> {
    const ROLE: Role = Role::Actuator;
    /// The actuator only needs the dimension of the controls it holds.
    type Model = ();
    type Part = ActuatorPart;

    fn open(ctx: &'a RunContext, node: Node<S>, _: ()) -> Result<Option<Self>, RoleError> {
        let snapshots =
            Inbox::<S, ControllerSnapshot>::open(&node, ctx, SNAPSHOT_CHANNEL, SNAPSHOT_QOS)?;
        let impulses = Outbox::<S, Impulse>::open(&node, ctx, IMPULSE_CHANNEL, IMPULSE_QOS)?;
        let (journal, earlier) = Journal::open(ctx.journal.as_ref())?;
        // A restarted actuator counts its predecessor's impulses; the snapshots it held died with
        // it.
        let mut first_copies = FirstCopies::default();
        let mut fired_before = 0;
        for record in &earlier {
            if let JournalRecord::Fired { k } = record {
                first_copies.mark_taken(*k);
                fired_before += 1;
            }
        }
        let impulses = FaultyOutbox::new(
            impulses,
            etic_spec::faults::Channel::Impulse,
            ctx.faults_sent_by_role(etic_spec::faults::Channel::Impulse),
        );
        Ok(Some(ActuatorLoop {
            ctx,
            _node: node,
            snapshots,
            impulses,
            buffer: SnapshotBuffer::<N>::new(),
            clock: None,
            part: ActuatorPart {
                fired: fired_before,
                unfired: 0,
                max_pending: 0,
                arrived_late: 0,
                duplicate_snapshots: 0,
                woke_past_fire_time: 0,
                observer_drops: 0,
            },
            snapshot_hop: LatencyHistogram::new(),
            fire_error: LatencyHistogram::new(),
            staged: Vec::with_capacity(4),
            journal,
            first_copies,
            limits: RunLimits::of(ctx, N),
        }))
    }

    fn run(&mut self) -> Result<ProcessStatus, RoleError> {
        let wait = self.ctx.settings.wait;
        // How long before a fire time the actuator stops listening and spins: two hybrid leads, a
        // wake-up a millisecond late still leaves a millisecond of spin (as before the listening
        // wait stopped spinning, when its own last 1 ms spun and then the precise wait's).
        let margin = match wait {
            WaitStrategy::Block => 0,
            WaitStrategy::Hybrid | WaitStrategy::Spin => 2 * HYBRID_SPIN_NS,
        };
        let mut ending = false;
        let mut trigger = PeerPresence::new("trigger", self.ctx.settings.stall_timeout_ns);
        // The plant is only waited for: once there, its absence shows in the trigger.
        let mut plant_joined = false;
        let started = monotonic_ns();
        let mut next_peer_check = 0;
        loop {
            if stop_requested() {
                return Ok(ProcessStatus::Interrupted);
            }
            let now = monotonic_ns();
            if now >= next_peer_check {
                next_peer_check = now + PEER_CHECK_NS;
                let trigger_there = self.snapshots.senders() > 0 || ending;
                trigger.observe(trigger_there, now)?;
                plant_joined |= self.impulses.outbox().receivers() > 0;
                let joined = [("plant", plant_joined), ("trigger", trigger.has_joined())];
                give_up_unless_joined(&joined, started, now)?;
            }
            let next_fire = self
                .clock
                .zip(self.buffer.next_fire_time())
                .map(|(c, t)| c.wall_ns_reaching(t));
            // An impulse a delay fault holds back past the horizon can no longer land either:
            // waiting for its release (a jitter of 1e3 model s) would outlive the run.
            let horizon_ns = self.clock.map(|c| c.wall_ns_at(self.ctx.scenario.horizon));
            let held_can_land = self
                .impulses
                .next_release()
                .is_some_and(|r| horizon_ns.is_none_or(|h| r <= h));
            if ending && next_fire.is_none() && !held_can_land {
                return Ok(ProcessStatus::Completed);
            }
            let wake = next_fire
                .map_or(next_peer_check, |f| f.saturating_sub(margin))
                .min(next_peer_check);
            let wake = self.impulses.next_release().map_or(wake, |r| r.min(wake));
            // Listening never spins: most wakes are peer checks (every 100 ms), and a hybrid spin
            // before each is CPU spent for nothing (the cores per process of `etic bench loop
            // --speeds 1` show it); the spin belongs to the fire time alone, below.
            let received = self.snapshots.receive_until_spinning_from(wake, u64::MAX)?;
            self.impulses.flush(|i| i.send_ns = monotonic_ns())?;
            if let Some(s) = received {
                if s.flags & SNAPSHOT_END != 0 {
                    ending = true;
                    // Impulses due after the plant's horizon can no longer land.
                    self.part.unfired = self.buffer.len() as u64;
                    while self.buffer.pop_due(f64::INFINITY).is_some() {}
                } else {
                    self.on_snapshot(&s)?;
                }
                continue;
            }
            if let (Some(fire_ns), Some(clock)) = (next_fire, self.clock) {
                let now = monotonic_ns();
                if now + margin >= fire_ns {
                    // Woken past the fire time: the lead did not cover the wake-up, as opposed
                    // to a stall while spinning (what the fire error's tail is made of).
                    if now > fire_ns {
                        self.part.woke_past_fire_time += 1;
                    }
                    self.stage_due(clock, fire_ns);
                    match wait {
                        WaitStrategy::Block => wait_precisely_until(fire_ns, wait),
                        // Woken `margin` before the fire time: spin from here.
                        WaitStrategy::Hybrid | WaitStrategy::Spin => spin_until_ns(fire_ns),
                    }
                    self.fire_staged(clock)?;
                }
            }
        }
    }

    fn finish(&mut self) -> Finished<ActuatorPart> {
        self.part.duplicate_snapshots = self.first_copies.dropped();
        self.part.observer_drops = self.impulses.outbox().dropped_for_observers();
        Finished {
            part: self.part.clone(),
            faults: self.impulses.log().to_vec(),
            histograms: vec![
                ("snapshot", self.snapshot_hop.clone(), 1000.0),
                ("fire_error", self.fire_error.clone(), 1000.0),
            ],
        }
    }
}

/// Runs the actuator's part of the run over the service type `S`.
pub fn run_actuator<S: LoopService>(ctx: &RunContext) -> RoleRun<ActuatorPart> {
    etic_model::with_plant!(&ctx.scenario.plant, |_model, N| {
        run_role::<S, ActuatorLoop<S, N>>(ctx, ())
    })
}

//! The trigger process: runs the chosen rule on the stream of state samples (each carries its
//! step's interpolant, so ETM1 locates crossings between samples exactly as in-process), publishes
//! a snapshot at each event, and re-arms only when a sample shows the plant applied the impulse.

use crate::report::TriggerPart;
use crate::Trigger;
use etic_common::ipc::clock::{monotonic_ns, ModelClock};
use etic_common::ipc::journal::DetectedEvent;
use etic_common::ipc::journal::{read_journal, Journal, JournalRecord};
use etic_common::ipc::latency::LatencyHistogram;
use etic_common::ipc::ports::{
    FaultyOutbox, Inbox, LoopService, Outbox, HYBRID_SPIN_NS, SNAPSHOT_QOS, STATE_QOS,
};
use etic_common::ipc::run::{
    RunContext, JOIN_TIMEOUT_NS, PEER_CHECK_NS, SNAPSHOT_CHANNEL, STATE_CHANNEL,
};
use etic_common::ipc::signals::stop_requested;
use etic_common::ipc::wire::{
    ControllerSnapshot, StateSample, SAMPLE_FINAL, SAMPLE_IMPULSE, SNAPSHOT_END,
};
use etic_common::ipc::wire_check::{RunLimits, WireViolation};
use etic_model::Plant;
use etic_role::{give_up_unless_joined, PeerError, PeerPresence, ProcessStatus, RoleError};
use etic_role::{run_role, Finished, RoleProcess, RoleRun};
use etic_spec::role::Role;
use iceoryx2::prelude::*;

struct TriggerLoop<'a, S: LoopService, P: Plant<N>, const N: usize> {
    ctx: &'a RunContext,
    node: Node<S>,
    states: Inbox<S, StateSample>,
    snapshots: FaultyOutbox<S, ControllerSnapshot>,
    rule: Trigger,
    model: P,
    part: TriggerPart,
    state_hop: LatencyHistogram,
    detection_lag: LatencyHistogram,
    /// The plant's publish lag and real delays, from its samples (see `PlantSeen`).
    plant_publish_lag: LatencyHistogram,
    plant_real_delay: LatencyHistogram,
    journal: Journal,
    plant_presence: PeerPresence,
    actuator_presence: PeerPresence,
    /// With plant replicas, the highest sequence number taken: copies of it and of anything
    /// older are dropped.
    highest_seq: Option<u64>,
    /// The last samples taken, to compare later copies with.
    recent: std::collections::VecDeque<StateSample>,
    /// The segment each sample shows (its dense output, or one built from bare samples).
    segments: crate::sampled::SampleSegments<N>,
    /// Each sample against the plant's declared `f`.
    drift: crate::drift::DriftCheck<N>,
    /// What the run's samples can hold.
    limits: RunLimits,
    /// The loop failed (a silent plant, a protocol error): no end marker goes out.
    failed: bool,
}

/// Samples kept to compare a later copy with: the other plant's copy comes within a few steps.
const RECENT_SAMPLES: usize = 64;

impl<S: LoopService, P: Plant<N>, const N: usize> TriggerLoop<'_, S, P, N> {
    /// Says the snapshots have ended (after those a delay fault still holds), and gives the
    /// actuators the time to read it: they end their run on it.
    fn send_end_marker(&mut self) {
        let mut end = ControllerSnapshot::new::<N>(
            0,
            0.0,
            f64::INFINITY,
            &etic_model::State::<N>::zeros(),
            &etic_model::State::<N>::zeros(),
        );
        end.flags = SNAPSHOT_END;
        // Delayed snapshots still on their way go out first.
        self.snapshots
            .close_with(end, &self.node, self.ctx.settings.stall_timeout_ns, |s| {
                s.send_ns = monotonic_ns()
            });
    }

    /// Whether `sample` is the first copy of its step (always, with one plant); a later copy is
    /// compared with the first and dropped.
    ///
    /// Samples are taken in order of their numbers, and one older than the newest taken is
    /// dropped even if it is the first of its number (`stale_samples`): two senders' queues are
    /// read in no set order, and the shadow's first sample after an impulse, read before the
    /// plant's sample carrying the jump, would have re-armed the rule ahead of that sample, whose
    /// interpolant runs up to the jump with the state before it (seen: a bogus event at the
    /// impulse's instant, its control computed from the state before the jump). Nothing is lost
    /// by dropping it: its step ends at the jump, which the rule was waiting for, disarmed.
    fn first_copy(&mut self, sample: &StateSample) -> bool {
        if self.ctx.settings.plant_replicas == 1 {
            return true;
        }
        if self.highest_seq.is_some_and(|h| sample.seq <= h) {
            match self.recent.iter().find(|first| first.seq == sample.seq) {
                Some(first) => {
                    self.part.duplicate_samples += 1;
                    let differs = (first.t0, first.t1, first.flags)
                        != (sample.t0, sample.t1, sample.flags)
                        || first.x_end != sample.x_end
                        || first.coefficients != sample.coefficients;
                    if differs {
                        self.part.differing_copies += 1;
                    }
                }
                None => self.part.stale_samples += 1,
            }
            return false;
        }
        self.highest_seq = Some(sample.seq);
        if self.recent.len() == RECENT_SAMPLES {
            self.recent.pop_front();
        }
        self.recent.push_back(*sample);
        if sample.replica > 0 {
            self.part.shadow_samples += 1;
        }
        true
    }

    /// Refuses a sample no plant of this run may send: a number, time or clock no run reaches
    /// (see `RunLimits`), or, with one trigger, an impulse applied that this trigger never
    /// numbered (with replicas the peer may have numbered it: `Trigger::catch_up`).
    fn check(&self, sample: &StateSample, received: u64) -> Result<(), RoleError> {
        let checked = self.limits.check_sample(sample, received).and_then(|()| {
            let published = self.rule.detections();
            if self.ctx.settings.replicas == 1 && sample.last_impulse_k > published {
                return Err(WireViolation {
                    message: "sample",
                    number: sample.seq,
                    field: "last_impulse_k",
                    value: sample.last_impulse_k.to_string(),
                    expected: format!(
                        "at most {published}, the events the trigger published (an impulse is \
                         fired for one only)"
                    ),
                });
            }
            Ok(())
        });
        checked.map_err(|e| RoleError::BadMessage {
            peer: self.ctx.settings.process_name(Role::Plant, sample.replica),
            reason: e.to_string(),
        })
    }

    fn on_sample(&mut self, sample: &StateSample) -> Result<(), RoleError> {
        let received = monotonic_ns();
        self.check(sample, received)?;
        self.state_hop
            .record(received as i64 - sample.send_ns as i64);
        if !self.first_copy(sample) {
            return Ok(());
        }
        self.part.samples += 1;
        let clock = ModelClock {
            epoch_ns: sample.epoch_ns,
            speed: sample.speed,
        };
        if self.part.samples == 1 {
            // The launcher takes the run's clock from here when the plant is not etic's and
            // keeps no journal.
            self.journal.append(&JournalRecord::Start {
                epoch_ns: sample.epoch_ns,
                speed: sample.speed,
            })?;
        }
        let segment = self
            .segments
            .segment(sample)
            .map_err(|e| RoleError::BadMessage {
                peer: self.ctx.settings.process_name(Role::Plant, sample.replica),
                reason: e.to_string(),
            })?;
        self.part.interpolation = self.segments.interpolation();
        // An impulse applied before this segment began (the first sample a restarted trigger
        // sees) re-arms before the segment is inspected, so its deadline does not pass first. Not
        // on the sample that carries the jump itself: its segment ends with the state before the
        // jump (at its start, when the impulse landed on the step's first instant), which the
        // re-armed rule must not see. (Trigger::impulse_applied ignores every impulse but the
        // awaited one, so repeating it is harmless.)
        let carries_jump = sample.flags & SAMPLE_IMPULSE != 0;
        if self.ctx.settings.replicas > 1
            && self
                .rule
                .catch_up(sample.last_impulse_k, sample.last_impulse_t)
        {
            self.part.caught_up += 1;
        }
        if !carries_jump && sample.last_impulse_t <= segment.t0 {
            self.rule
                .impulse_applied(sample.last_impulse_k, sample.last_impulse_t);
        }
        let model = &self.model;
        while let Some(hit) = self.rule.inspect(&segment, |x| model.lyapunov(x)) {
            // A give-up inside this inspection is journaled before the event it let through, so
            // a restarted trigger reads them in the order they happened.
            Self::journal_give_ups(&self.rule, &mut self.part, &mut self.journal)?;
            let k = self.rule.detections();
            let u = model.impulse(hit.t, &hit.x);
            let mut snapshot =
                ControllerSnapshot::new(k, hit.t, hit.t + self.ctx.scenario.tau, &hit.x, &u);
            snapshot.epoch_ns = sample.epoch_ns;
            snapshot.speed = sample.speed;
            snapshot.sample_send_ns = sample.send_ns;
            let submitted = monotonic_ns();
            let t_published = clock.model_at(submitted);
            let event = DetectedEvent {
                k,
                t_event: hit.t,
                norm_at_event: model.lyapunov(&hit.x),
                t_published,
                plant_replica: sample.replica,
            };
            // Journaled before it is sent: a kill in between leaves an event that shows as
            // lost, never a number that a restarted trigger would use twice.
            self.journal.append(&JournalRecord::Event { event })?;
            self.snapshots
                .send(snapshot, k, hit.t, &clock, |s| s.send_ns = monotonic_ns())?;
            self.rule.snapshot_sent(t_published);
            self.detection_lag
                .record(((t_published - hit.t) * 1e9) as i64);
            self.part.events.push(event);
        }
        Self::journal_give_ups(&self.rule, &mut self.part, &mut self.journal)?;
        self.see_plant(sample, &segment, &clock, carries_jump);
        // Every sample names the last impulse applied, so a re-arm is not lost with one sample.
        self.rule
            .impulse_applied(sample.last_impulse_k, sample.last_impulse_t);
        // Last, after the sample's event decision: the check never delays a snapshot.
        self.check_drift(sample, carries_jump);
        Ok(())
    }

    /// Predicts `sample` from the one before by the declared `f` (see `DriftCheck`), and says
    /// the first drift on stderr, for a trigger started by hand.
    fn check_drift(&mut self, sample: &StateSample, carries_jump: bool) {
        let checked = crate::drift::DriftSample {
            seq: sample.seq,
            t: sample.t1,
            x: etic_model::State::<N>::from_column_slice(&sample.x_end[..N]),
            carries_jump,
            last_impulse_k: sample.last_impulse_k,
        };
        if let Some(drift) = self.drift.take(&self.model, checked, monotonic_ns) {
            etic_common::eprintln_whole!("trigger: {drift}");
        }
    }

    /// Adds `sample` to what the trigger sees of the plant.
    fn see_plant(
        &mut self,
        sample: &StateSample,
        segment: &etic_model::DenseSegment<N>,
        clock: &ModelClock,
        carries_jump: bool,
    ) {
        let x = etic_model::State::<N>::from_column_slice(&sample.x_end[..N]);
        let lag = clock.model_at(sample.send_ns) - sample.t1;
        self.plant_publish_lag.record((lag * 1e9) as i64);
        let seen = &mut self.part.plant_seen;
        let impulses_before = seen.impulses.len();
        let events = &self.part.events;
        seen.take(
            crate::plant_seen::SeenSample {
                t: sample.t1,
                v: self.model.lyapunov(&x),
                // The segment of a sample that carries a jump ends with the state before it.
                v_before_jump: carries_jump.then(|| self.model.lyapunov(&segment.end())),
                last_impulse: (sample.last_impulse_k, sample.last_impulse_t),
                lag,
                last: sample.flags & SAMPLE_FINAL != 0,
            },
            self.ctx.scenario.line,
            self.ctx.scenario.horizon,
            |k| events.iter().rev().find(|e| e.k == k).map(|e| e.t_event),
        );
        if let Some(applied) = seen.impulses.get(impulses_before) {
            self.plant_real_delay
                .record((applied.real_delay * 1e9) as i64);
        }
    }

    /// Journals the impulses `rule` gave up on since the last call (by fields, so it can run
    /// while the model is borrowed).
    fn journal_give_ups(
        rule: &Trigger,
        part: &mut TriggerPart,
        journal: &mut Journal,
    ) -> Result<(), RoleError> {
        if rule.missed_impulses() > part.missed_impulses {
            part.missed_impulses = rule.missed_impulses();
            journal.append(&JournalRecord::Missed {
                total: part.missed_impulses,
            })?;
        }
        Ok(())
    }

    /// Takes over the events of the killed predecessor: their numbers go on, and the last one's
    /// impulse is awaited as if this process had sent it. A replica goes on from whichever
    /// journal of its role is furthest on, its own or a peer's that ran on while it was dead.
    fn resume_from(&mut self, records: &[JournalRecord]) -> Result<(), RoleError> {
        let own = ResumePoint::of(records);
        self.part.events = own.events.clone();
        self.part.missed_impulses = own.missed;
        let mut furthest = own;
        let replicas = self.ctx.settings.replicas;
        // The peers' journals lie beside this one.
        if let Some(journal) = &self.ctx.journal {
            for replica in (0..replicas).filter(|&r| r != self.ctx.replica) {
                let peer = journal.sibling(&self.ctx.settings.process_name(Role::Trigger, replica));
                let peer = ResumePoint::of(&read_journal(&peer)?);
                if peer.key() > furthest.key() {
                    furthest = peer;
                }
            }
        }
        self.rule
            .resume(furthest.detections(), furthest.missed, furthest.awaiting);
        Ok(())
    }
}

/// Where a trigger's journal leaves off: its events, the impulses given up on, and the event
/// whose impulse was awaited when it ended.
struct ResumePoint {
    events: Vec<DetectedEvent>,
    missed: u64,
    awaiting: Option<(u64, f64)>,
}

impl ResumePoint {
    fn of(records: &[JournalRecord]) -> Self {
        let mut point = Self {
            events: Vec::new(),
            missed: 0,
            awaiting: None,
        };
        for record in records {
            match record {
                JournalRecord::Event { event } => {
                    point.events.push(*event);
                    point.awaiting = Some((event.k, event.t_published.max(event.t_event)));
                }
                JournalRecord::Missed { total } => {
                    point.missed = point.missed.max(*total);
                    point.awaiting = None;
                }
                _ => {}
            }
        }
        point
    }

    fn detections(&self) -> u64 {
        self.events.iter().map(|e| e.k).max().unwrap_or(0)
    }

    /// How far on it is: events numbered, then impulses given up on.
    fn key(&self) -> (u64, u64) {
        (self.detections(), self.missed)
    }
}

impl<'a, S: LoopService, P: Plant<N>, const N: usize> RoleProcess<'a, S>
    for TriggerLoop<'a, S, P, N>
{
    const ROLE: Role = Role::Trigger;
    type Model = P;
    type Part = TriggerPart;

    fn open(ctx: &'a RunContext, node: Node<S>, model: P) -> Result<Option<Self>, RoleError> {
        let snapshots =
            Outbox::<S, ControllerSnapshot>::open(&node, ctx, SNAPSHOT_CHANNEL, SNAPSHOT_QOS)?;
        let states = Inbox::<S, StateSample>::open(&node, ctx, STATE_CHANNEL, STATE_QOS)?;
        let s = &ctx.scenario;
        let (journal, earlier) = Journal::open(ctx.journal.as_ref())?;
        let snapshots = FaultyOutbox::new(
            snapshots,
            etic_spec::faults::Channel::Snapshot,
            ctx.faults_sent_by_role(etic_spec::faults::Channel::Snapshot),
        );
        let mut lp = TriggerLoop {
            ctx,
            node,
            states,
            snapshots,
            rule: Trigger::new(
                s.trigger,
                s.line,
                s.delta.unwrap_or(0.0),
                s.period.unwrap_or(0.0),
            )
            .with_impulse_deadline(Trigger::default_impulse_deadline(
                s.tau,
                s.analysis().tau_max,
            )),
            model,
            part: TriggerPart::default(),
            state_hop: LatencyHistogram::new(),
            detection_lag: LatencyHistogram::new(),
            plant_publish_lag: LatencyHistogram::new(),
            plant_real_delay: LatencyHistogram::new(),
            journal,
            plant_presence: PeerPresence::new("plant", ctx.settings.stall_timeout_ns),
            actuator_presence: PeerPresence::new("actuator", ctx.settings.stall_timeout_ns),
            highest_seq: None,
            // Kept only with plant replicas: grown, not allocated up front.
            recent: std::collections::VecDeque::new(),
            segments: crate::sampled::SampleSegments::new(),
            drift: crate::drift::DriftCheck::new(s.tolerances),
            limits: RunLimits::of(ctx, N),
            failed: false,
        };
        if ctx.journal.as_ref().is_some_and(|j| j.resume) {
            lp.resume_from(&earlier)?;
        }
        Ok(Some(lp))
    }

    fn run(&mut self) -> Result<ProcessStatus, RoleError> {
        let stall = self.ctx.settings.stall_timeout_ns;
        let started = monotonic_ns();
        let mut silent_since = started;
        let mut next_peer_check = 0;
        // Before the first sample the plant may still be waiting for the actuator. Once both are
        // there, a plant of this host with no shadow starts the clock at once (its first sample
        // comes 20 ms later, docs/wire.md), and its silence from then on is a stall like any
        // other. Not across hosts, where the ports seen are a bridge's, nor with the shadow, which
        // the plant also waits for and the trigger does not see.
        let mut patience = JOIN_TIMEOUT_NS + stall;
        let starts_at_once = self.ctx.host.is_none()
            && !self.ctx.settings.hosts
            && self.ctx.settings.plant_replicas == 1;
        loop {
            let now = monotonic_ns();
            if now >= next_peer_check {
                next_peer_check = now + PEER_CHECK_NS;
                self.plant_presence
                    .observe(self.states.senders() > 0, now)?;
                self.actuator_presence
                    .observe(self.snapshots.outbox().receivers() > 0, now)?;
                let joined = [
                    ("plant", self.plant_presence.has_joined()),
                    ("actuator", self.actuator_presence.has_joined()),
                ];
                give_up_unless_joined(&joined, started, now)?;
                let both_there = joined.iter().all(|&(_, j)| j);
                if starts_at_once && both_there && self.part.samples == 0 && patience > stall {
                    patience = stall;
                    silent_since = now;
                }
            }
            let deadline = (silent_since + patience).min(next_peer_check);
            let release = self.snapshots.next_release();
            let deadline = release.map_or(deadline, |r| r.min(deadline));
            // Only a held-back snapshot's release is a time to keep: a hybrid spin before each
            // peer check (every 100 ms) was CPU spent at speed 1 for nothing (`etic run --speed 1
            // --horizon 20 --replicas 2 --json`, before and after: docs/benchmarks.md).
            let spin_from = release.map_or(u64::MAX, |r| r.saturating_sub(HYBRID_SPIN_NS));
            let received = self
                .states
                .receive_until_spinning_from(deadline, spin_from)?;
            self.snapshots.flush(|s| s.send_ns = monotonic_ns())?;
            match received {
                Some(sample) => {
                    silent_since = monotonic_ns();
                    patience = stall;
                    self.on_sample(&sample)?;
                    if sample.flags & SAMPLE_FINAL != 0 {
                        return Ok(ProcessStatus::Completed);
                    }
                }
                None if stop_requested() => return Ok(ProcessStatus::Interrupted),
                None if monotonic_ns() >= silent_since + patience => {
                    return Err(PeerError::Silent {
                        silent_s: patience as f64 / 1e9,
                    }
                    .into());
                }
                None => {}
            }
        }
    }

    fn loop_failed(&mut self) {
        self.failed = true;
    }

    fn finish(&mut self) -> Finished<TriggerPart> {
        if !self.failed {
            self.send_end_marker();
        }
        self.part.rule_samples = self.rule.samples_examined();
        self.part.snapshots_discarded = self.snapshots.outbox().discarded();
        self.part.observer_drops = self.snapshots.outbox().dropped_for_observers();
        self.part.missed_impulses = self.rule.missed_impulses();
        self.part.drift = self.drift.report().clone();
        Finished {
            part: self.part.clone(),
            faults: self.snapshots.log().to_vec(),
            histograms: vec![
                ("state", self.state_hop.clone(), 1000.0),
                ("detection_lag", self.detection_lag.clone(), 1e9),
                ("plant_publish_lag", self.plant_publish_lag.clone(), 1e9),
                ("plant_real_delay", self.plant_real_delay.clone(), 1e9),
            ],
        }
    }
}

/// Runs the trigger's part of the run over the service type `S`.
pub fn run_trigger<S: LoopService>(ctx: &RunContext) -> RoleRun<TriggerPart> {
    etic_model::with_plant!(&ctx.scenario.plant, |model, N| {
        run_role::<S, TriggerLoop<S, _, N>>(ctx, model)
    })
}

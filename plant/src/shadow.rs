//! The plant's shadow, `plant.1` of `--plant-replicas 2`: a second integrator of the same flow,
//! on the other CPU, publishing the same state samples as the plant so that a stall of the
//! plant's CPU does not hold up the sample an event is found in (the triggers take the first
//! copy of each). It applies no impulse: from each event on it holds, until a sample of the plant
//! shows the impulse applied, and goes on from that sample's state and step controller, so its
//! steps are the plant's, bit for bit.

use crate::group::{GroupRule, Step, MAX_GROUP_STEPS};
use crate::report::{PlantPart, ShadowCounts};
use crate::sample::{publish_sample, SampleHeader};
use crate::PlantSimulator;
use etic_common::ipc::clock::{monotonic_ns, ModelClock};
use etic_common::ipc::latency::LatencyHistogram;
use etic_common::ipc::ports::{FaultyOutbox, Inbox, LoopService, Outbox, SNAPSHOT_QOS, STATE_QOS};
use etic_common::ipc::run::{
    RunContext, JOIN_TIMEOUT_NS, PEER_CHECK_NS, SNAPSHOT_CHANNEL, STATE_CHANNEL,
};
use etic_common::ipc::signals::stop_requested;
use etic_common::ipc::wire::{ControllerSnapshot, StateSample, SAMPLE_FINAL, SNAPSHOT_END};
use etic_model::integrator::StepController;
use etic_model::Plant;
use etic_role::{give_up_unless_joined, Finished, PeerError, PeerPresence, ProcessStatus};
use etic_role::{RoleError, RoleProcess};
use etic_spec::role::Role;
use iceoryx2::prelude::*;

/// What the shadow waits for before it publishes again.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Holding {
    /// A sample of the plant that shows impulse `k` (or a later one) applied: the shadow goes on
    /// from it. `Impulse(0)` is any sample: where a shadow starts.
    Impulse(u64),
    /// The plant's last sample: the shadow reached the horizon.
    End,
}

pub(crate) struct ShadowLoop<'a, S: LoopService, P: Plant<N>, const N: usize> {
    ctx: &'a RunContext,
    /// The node its ports belong to, alive as long as they are.
    _node: Node<S>,
    states: FaultyOutbox<S, StateSample>,
    /// The state channel as the triggers see it: the plant's samples (and this shadow's own).
    plant_samples: Inbox<S, StateSample>,
    snapshots: Inbox<S, ControllerSnapshot>,
    plant: PlantSimulator<P, N>,
    /// The run's clock, taken from the first sample of the plant followed.
    header: Option<SampleHeader>,
    holding: Option<Holding>,
    /// Model time up to which this shadow has published.
    published_to: f64,
    part: PlantPart,
    counts: ShadowCounts,
    publish_lag: LatencyHistogram,
    plant_presence: PeerPresence,
    silent_since: u64,
    /// When it started: the plant must have joined within the join timeout.
    started: u64,
    /// The model's `D+V <= mu V`, for grouping steps as the plant does.
    mu: f64,
    /// The steps of the group in hand (kept to reuse its room).
    group: Vec<Step<N>>,
}

/// What the plant's samples did to the shadow.
enum Followed {
    /// Nothing: it goes on as it was.
    Same,
    /// It goes on from a sample of the plant now.
    Moved,
    /// The plant's last sample is in.
    Ended,
}

impl<S: LoopService, P: Plant<N>, const N: usize> ShadowLoop<'_, S, P, N> {
    /// Takes `first` and every sample of the plant waiting (this shadow's own copies are passed
    /// over) and goes on from the newest that ends the hold.
    fn take_plant_samples(&mut self, first: Option<StateSample>) -> Result<Followed, RoleError> {
        let mut newest: Option<StateSample> = None;
        let mut next = first;
        loop {
            let sample = match next.take() {
                Some(sample) => sample,
                None => match self.plant_samples.try_receive()? {
                    Some(sample) => sample,
                    None => break,
                },
            };
            if sample.replica == self.ctx.replica {
                continue;
            }
            self.silent_since = monotonic_ns();
            if sample.flags & SAMPLE_FINAL != 0 {
                return Ok(Followed::Ended);
            }
            if newest.is_none_or(|n| sample.seq > n.seq) {
                newest = Some(sample);
            }
        }
        let Some(sample) = newest else {
            return Ok(Followed::Same);
        };
        let ends_hold = match self.holding {
            Some(Holding::Impulse(k)) => sample.last_impulse_k >= k,
            Some(Holding::End) => false,
            // Not holding: the plant applied an impulse this shadow did not hold for (its
            // snapshot came too late to be seen), so the samples since are not the plant's.
            None => sample.last_impulse_k > self.last_impulse_k(),
        };
        if ends_hold {
            if self.holding.is_none() && sample.last_impulse_t < self.published_to {
                self.counts.overruns += 1;
            }
            self.follow(&sample);
            return Ok(Followed::Moved);
        }
        Ok(Followed::Same)
    }

    fn last_impulse_k(&self) -> u64 {
        self.header.as_ref().map_or(0, |h| h.last_impulse.0)
    }

    /// Goes on from the plant's `sample`.
    fn follow(&mut self, sample: &StateSample) {
        let controller = StepController {
            next_step: sample.next_step,
            err_old: sample.err_old,
        };
        self.plant
            .follow(sample.t1, sample.state::<N>(), controller);
        self.header = Some(SampleHeader {
            seq: sample.seq + 1,
            clock: ModelClock {
                epoch_ns: sample.epoch_ns,
                speed: sample.speed,
            },
            last_impulse: (sample.last_impulse_k, sample.last_impulse_t),
            replica: self.ctx.replica,
        });
        self.holding = None;
        self.counts.follows += 1;
    }

    /// Holds for event `k`'s impulse, if a snapshot of a later event than the last impulse
    /// followed came in.
    fn take_snapshots(&mut self) -> Result<(), RoleError> {
        while let Some(snapshot) = self.snapshots.try_receive()? {
            self.hold_for(&snapshot);
        }
        Ok(())
    }

    fn hold_for(&mut self, snapshot: &ControllerSnapshot) {
        if snapshot.flags & SNAPSHOT_END != 0 || snapshot.k <= self.last_impulse_k() {
            return;
        }
        match self.holding {
            None => {
                self.counts.holds += 1;
                self.holding = Some(Holding::Impulse(snapshot.k));
            }
            Some(Holding::Impulse(k)) if snapshot.k > k => {
                self.holding = Some(Holding::Impulse(snapshot.k));
            }
            _ => {}
        }
    }

    /// Waits for the plant's sample that ends the hold.
    fn wait_for_plant(&mut self) -> Result<Followed, RoleError> {
        let now = monotonic_ns();
        self.plant_presence
            .observe(self.plant_samples.senders() > 1, now)?;
        let joined = [("plant", self.plant_presence.has_joined())];
        give_up_unless_joined(&joined, self.started, now)?;
        // Before the first sample the plant may still be waiting for its peers.
        let patience = match self.header {
            None => JOIN_TIMEOUT_NS + self.ctx.settings.stall_timeout_ns,
            Some(_) => self.ctx.settings.stall_timeout_ns,
        };
        if now >= self.silent_since + patience {
            return Err(PeerError::Silent {
                silent_s: patience as f64 / 1e9,
            }
            .into());
        }
        // It never spins: its CPU is the second trigger's and actuator's.
        let first = self
            .plant_samples
            .receive_until_spinning_from(now + PEER_CHECK_NS, u64::MAX)?;
        self.take_snapshots()?;
        self.take_plant_samples(first)
    }

    /// One group of steps of its own, grouped by the plant's rule (`crate::group`): integrated,
    /// held back until the clock reaches the last one's end, and published unless an event came
    /// in meanwhile.
    fn step(&mut self, header: SampleHeader) -> Result<Followed, RoleError> {
        let horizon = self.ctx.scenario.horizon;
        if self.plant.time() >= horizon {
            self.holding = Some(Holding::End);
            return Ok(Followed::Same);
        }
        let grouping = GroupRule {
            line: self.ctx.scenario.line,
            mu: self.mu,
            longest: crate::group::longest_group(self.ctx, header.clock.speed),
            horizon,
            interval: self.ctx.settings.sample_interval,
            divergence: f64::INFINITY,
        };
        let mut group = std::mem::take(&mut self.group);
        grouping.next_group(&mut self.plant, &mut group)?;
        self.part.count_group(&group);
        let published = self.wait_and_publish(header, &group);
        self.group = group;
        published
    }

    /// Waits for the clock to reach the end of `group`'s last step, then publishes its steps,
    /// unless an event came in meanwhile (then it holds, and the group is dropped: the plant's
    /// copies carry it).
    fn wait_and_publish(
        &mut self,
        header: SampleHeader,
        group: &[Step<N>],
    ) -> Result<Followed, RoleError> {
        let due = header.clock.wall_ns_at(group[group.len() - 1].segment.t1);
        loop {
            let wake = self.states.next_release().map_or(due, |r| r.min(due));
            if let Some(snapshot) = self.snapshots.receive_until_spinning_from(wake, u64::MAX)? {
                self.hold_for(&snapshot);
                if self.holding.is_some() {
                    return Ok(Followed::Same);
                }
                continue;
            }
            self.states.flush(|s| s.send_ns = monotonic_ns())?;
            if stop_requested() || monotonic_ns() >= due {
                break;
            }
        }
        match self.take_plant_samples(None)? {
            Followed::Same if self.holding.is_none() => {}
            other => return Ok(other),
        }
        let mut header = header;
        for step in group {
            let sample = header.sample(&step.segment, &step.x_end, step.controller, 0);
            publish_sample(
                &mut self.states,
                sample,
                &header.clock,
                &mut self.part,
                &mut self.publish_lag,
            )?;
            self.published_to = step.segment.t1;
            header.seq += 1;
        }
        self.header = Some(header);
        Ok(Followed::Same)
    }
}

impl<'a, S: LoopService, P: Plant<N>, const N: usize> RoleProcess<'a, S>
    for ShadowLoop<'a, S, P, N>
{
    const ROLE: Role = Role::Plant;
    type Model = P;
    type Part = PlantPart;

    fn open(ctx: &'a RunContext, node: Node<S>, model: P) -> Result<Option<Self>, RoleError> {
        let s = &ctx.scenario;
        let mu = model.constants().mu;
        let states = Outbox::<S, StateSample>::open(&node, ctx, STATE_CHANNEL, STATE_QOS)?;
        let plant_samples = Inbox::<S, StateSample>::open(&node, ctx, STATE_CHANNEL, STATE_QOS)?;
        let snapshots =
            Inbox::<S, ControllerSnapshot>::open(&node, ctx, SNAPSHOT_CHANNEL, SNAPSHOT_QOS)?;
        // The state channel's faults hit the shadow's copies as they hit the plant's: a fault
        // injected on the channel is not masked by the copy that bypassed it.
        let states = FaultyOutbox::new(
            states,
            etic_spec::faults::Channel::State,
            ctx.faults_sent_by_role(etic_spec::faults::Channel::State),
        );
        Ok(Some(ShadowLoop {
            ctx,
            _node: node,
            states,
            plant_samples,
            snapshots,
            plant: PlantSimulator::new(model, s.x0_state::<N>(), s.tolerances),
            header: None,
            holding: Some(Holding::Impulse(0)),
            published_to: f64::NEG_INFINITY,
            part: PlantPart {
                // It watches no envelope (the plant does); JSON has no -inf for "none yet".
                envelope_ratio: 0.0,
                max_lag: 0.0,
                ..PlantPart::empty()
            },
            counts: ShadowCounts::default(),
            publish_lag: LatencyHistogram::new(),
            plant_presence: PeerPresence::new("plant", ctx.settings.stall_timeout_ns),
            silent_since: monotonic_ns(),
            started: monotonic_ns(),
            mu,
            group: Vec::with_capacity(MAX_GROUP_STEPS),
        }))
    }

    fn run(&mut self) -> Result<ProcessStatus, RoleError> {
        loop {
            if stop_requested() {
                return Ok(ProcessStatus::Interrupted);
            }
            let followed = match (self.holding, self.header) {
                (None, Some(header)) => self.step(header)?,
                _ => self.wait_for_plant()?,
            };
            if let Followed::Ended = followed {
                return Ok(ProcessStatus::Completed);
            }
        }
    }

    fn finish(&mut self) -> Finished<PlantPart> {
        self.part.final_time = self.plant.time();
        self.part.steps = self.plant.stats().steps;
        self.part.samples_discarded = self.states.outbox().discarded();
        self.part.observer_drops = self.states.outbox().dropped_for_observers();
        self.part.shadow = Some(self.counts);
        Finished {
            part: self.part.clone(),
            faults: self.states.log().to_vec(),
            histograms: vec![("publish_lag", self.publish_lag.clone(), 1e9)],
        }
    }
}

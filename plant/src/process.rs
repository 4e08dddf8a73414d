//! The plant process: integrates in model time locked to the run's clock (a step is computed ahead
//! but published only when the clock reaches its end), and applies each impulse at the model time
//! it arrives, cutting the step there. It is never told `t_k + tau`, so the delay it sees is real.

use crate::group::{GroupRule, Step, MAX_GROUP_STEPS};
use crate::report::PlantPart;
use crate::sample::{publish_sample, SampleHeader};
use crate::PlantSimulator;
use etic_common::ipc::clock::{monotonic_ns, ModelClock};
use etic_common::ipc::journal::AppliedImpulse;
use etic_common::ipc::journal::{Journal, JournalError, JournalRecord};
use etic_common::ipc::latency::LatencyHistogram;
use etic_common::ipc::ports::HYBRID_SPIN_NS;
use etic_common::ipc::ports::{
    wait_precisely_until, FaultyOutbox, Inbox, LoopService, Outbox, IMPULSE_QOS, STATE_QOS,
};
use etic_common::ipc::run::{RunContext, IMPULSE_CHANNEL, PEER_CHECK_NS, STATE_CHANNEL};
use etic_common::ipc::signals::stop_requested;
use etic_common::ipc::wire::{
    Impulse, StateSample, IMPULSE_ANNOUNCE, IMPULSE_END, SAMPLE_FINAL, SAMPLE_IMPULSE,
};
use etic_common::ipc::wire_check::RunLimits;
use etic_model::integrator::DenseSegment;
use etic_model::{Plant, State};
use etic_role::{give_up_unless_joined, PeerPresence, ProcessStatus, RoleError};
use etic_role::{run_role, Finished, FirstCopies, RoleProcess, RoleRun};
use etic_spec::role::Role;
use iceoryx2::prelude::*;

/// Model time between the plant choosing the epoch and model time 0: lets every process see the
/// first sample on time.
const START_LEAD_NS: u64 = 20_000_000;
use etic_model::theory::DIVERGENCE_FACTOR;

struct PlantLoop<'a, S: LoopService, P: Plant<N>, const N: usize> {
    ctx: &'a RunContext,
    node: Node<S>,
    states: FaultyOutbox<S, StateSample>,
    impulses: Inbox<S, Impulse>,
    plant: PlantSimulator<P, N>,
    clock: ModelClock,
    seq: u64,
    last_impulse: (u64, f64),
    part: PlantPart,
    impulse_hop: LatencyHistogram,
    real_delay: LatencyHistogram,
    /// The fire error of each impulse applied (with replicas, of the copy that came first).
    applied_fire_error: LatencyHistogram,
    publish_lag: LatencyHistogram,
    next_peer_check: u64,
    /// Impulses the actuator announced: (k, wall ns it aims at).
    announced: Vec<(u64, u64)>,
    journal: Journal,
    trigger_presence: PeerPresence,
    actuator_presence: PeerPresence,
    /// Model time this life starts at: 0, or where a restarted plant took over.
    resumed_at: Option<f64>,
    /// With replicas, the events whose impulse has been applied: later copies are dropped.
    first_copies: FirstCopies,
    /// With replicas, impulses read ahead while looking for an earlier-stamped copy of the one
    /// in hand: taken before the inbox.
    read_ahead: std::collections::VecDeque<Impulse>,
    /// What the run's impulses can hold.
    limits: RunLimits,
    /// The model's `D+V <= mu V`: how soon an event can come (see `crate::group`).
    mu: f64,
}

impl<S: LoopService, P: Plant<N>, const N: usize> PlantLoop<'_, S, P, N> {
    /// A later copy of impulse `k` (another actuator replica's): how far it trailed the one
    /// applied goes into that impulse's record.
    fn note_trailing_copy(&mut self, copy: &Impulse) {
        // Fired when its actuator sent it, as the applied copy was (see `apply`).
        let fired = self.clock.model_at(copy.send_ns.min(monotonic_ns()));
        if let Some(applied) = self.part.impulses.iter_mut().rev().find(|a| a.k == copy.k) {
            applied
                .other_trailed_by
                .get_or_insert(fired - applied.t_apply);
        }
    }

    /// Where the next sample stands: its number, the run's clock, the last impulse applied.
    fn header(&self) -> SampleHeader {
        SampleHeader {
            seq: self.seq,
            clock: self.clock,
            last_impulse: self.last_impulse,
            replica: 0,
        }
    }

    /// The next sample of `segment`, carrying the run's clock and the last impulse applied.
    fn sample(&self, segment: &DenseSegment<N>, x_end: &State<N>, flags: u32) -> StateSample {
        self.header()
            .sample(segment, x_end, self.plant.controller(), flags)
    }

    fn publish(
        &mut self,
        segment: &DenseSegment<N>,
        x_end: &State<N>,
        flags: u32,
    ) -> Result<(), RoleError> {
        let sample = self.sample(segment, x_end, flags);
        self.send_sample(sample)
    }

    fn send_sample(&mut self, sample: StateSample) -> Result<(), RoleError> {
        publish_sample(
            &mut self.states,
            sample,
            &self.clock,
            &mut self.part,
            &mut self.publish_lag,
        )?;
        self.seq += 1;
        Ok(())
    }

    /// Publishes one step of a group with the step controller it ended with, and takes its end
    /// into the running figures.
    fn publish_step(&mut self, step: &Step<N>) -> Result<(), RoleError> {
        let sample = self
            .header()
            .sample(&step.segment, &step.x_end, step.controller, 0);
        self.send_sample(sample)?;
        self.observe(step.segment.t1, step.v);
        Ok(())
    }

    fn observe(&mut self, t: f64, v: f64) {
        let part = &mut self.part;
        self.ctx.scenario.line.observe(
            t,
            v,
            self.ctx.scenario.horizon,
            (&mut part.envelope_ratio, &mut part.envelope_t),
            &mut part.half_peaks,
        );
    }

    /// Refuses an impulse no actuator of this run may send (see `RunLimits`).
    fn check(&self, impulse: &Impulse) -> Result<(), RoleError> {
        self.limits
            .check_impulse(impulse, monotonic_ns)
            .map_err(|e| RoleError::BadMessage {
                peer: self
                    .ctx
                    .settings
                    .process_name(Role::Actuator, impulse.replica),
                reason: e.to_string(),
            })
    }

    fn check_peers(&mut self) -> Result<(), RoleError> {
        let now = monotonic_ns();
        if now < self.next_peer_check {
            return Ok(());
        }
        self.next_peer_check = now + PEER_CHECK_NS;
        // The janitor thread removes dead nodes' ports, so the counts below see who is there.
        self.trigger_presence
            .observe(self.states.outbox().receivers() > 0, now)?;
        self.actuator_presence
            .observe(self.impulses.senders() > 0, now)?;
        Ok(())
    }

    /// Applies an impulse that arrived while the plant was waiting to publish `segment`, at the
    /// model time it was delivered.
    ///
    /// Delivered means published into shared memory (the actuator stamps the moment): the plant
    /// process stands for physics, which does not wait for its emulator to be scheduled, so how
    /// late this process reads the impulse is not part of the loop's delay (it shows in the
    /// impulse hop's latency). The delivery time is never before what the plant has already
    /// published (`segment.t0`); normally it lies inside the step, which is cut there. If the
    /// plant had fallen behind the clock, it first publishes the step, integrates on to the
    /// delivery time and applies the jump there.
    ///
    /// Returns whether it applied it: an impulse delivered after the horizon (read late by a plant
    /// held up before its last step's end) lands after the run has ended, and its event is left
    /// pending, as one whose impulse is still on its way at the end. Applying it at the horizon
    /// would give it a real delay below tau.
    fn apply(&mut self, impulse: &Impulse, group: &[Step<N>]) -> Result<bool, RoleError> {
        let received = monotonic_ns();
        self.impulse_hop
            .record(received as i64 - impulse.send_ns as i64);
        let horizon = self.ctx.scenario.horizon;
        let delivered = self.clock.model_at(impulse.send_ns.min(received));
        if delivered > horizon {
            return Ok(false);
        }
        let t_arrival = delivered.max(group[0].segment.t0);
        let landed_in = group.iter().position(|s| t_arrival <= s.segment.t1);
        let cut = if let Some(j) = landed_in {
            // The group's steps before it go out whole, the one it lands in is cut there.
            for step in &group[..j] {
                self.publish_step(step)?;
            }
            let mut cut = group[j].segment;
            cut.truncate(t_arrival);
            self.plant.rewind_into(&group[j].segment, t_arrival);
            cut
        } else {
            for step in group {
                self.publish_step(step)?;
            }
            while self.plant.time() < t_arrival {
                let limit = (self.plant.time() + self.ctx.settings.sample_interval).min(t_arrival);
                let step = self.plant.advance_toward(limit)?;
                let x = *self.plant.state();
                if self.plant.time() < t_arrival {
                    self.publish(&step, &x, 0)?;
                    self.observe(step.t1, self.plant.lyapunov());
                } else {
                    // The last piece is published below, with the jump at its end.
                    return self.jump(impulse, &step, t_arrival).map(|()| true);
                }
            }
            let x = *self.plant.state();
            DenseSegment::point(t_arrival, x)
        };
        self.jump(impulse, &cut, t_arrival).map(|()| true)
    }

    /// Adds the impulse to the state at `t_apply` (the end of `cut`) and publishes `cut` with the
    /// post-impulse state.
    fn jump(
        &mut self,
        impulse: &Impulse,
        cut: &DenseSegment<N>,
        t_apply: f64,
    ) -> Result<(), RoleError> {
        let applied = self.plant.apply_impulse(&impulse.control::<N>());
        let model = self.plant.model();
        let (before, after) = (
            model.lyapunov(&applied.before),
            model.lyapunov(&applied.after),
        );
        let real_delay = t_apply - impulse.t_event;
        self.real_delay.record((real_delay * 1e9) as i64);
        self.applied_fire_error
            .record(impulse.send_ns as i64 - impulse.target_ns as i64);
        self.part.impulses.push(AppliedImpulse {
            k: impulse.k,
            t_event: impulse.t_event,
            t_apply,
            real_delay,
            norm_before: before,
            norm_after: after,
            replica: impulse.replica,
            other_trailed_by: None,
        });
        self.last_impulse = (impulse.k, t_apply);
        self.observe(t_apply, before);
        self.observe(t_apply, after);
        self.publish(cut, &applied.after, SAMPLE_IMPULSE)?;
        let record = JournalRecord::Applied {
            impulse: *self.part.impulses.last().expect("pushed above"),
            x_after: applied.after.iter().copied().collect(),
            next_seq: self.seq,
            envelope_ratio: self.part.envelope_ratio,
            envelope_t: self.part.envelope_t,
            half_peaks: self.part.half_peaks,
            samples: self.part.samples,
        };
        Ok(self.journal.append(&record)?)
    }

    /// A restarted plant: the flow went on while no process integrated it, so integrate from the
    /// journal's last state up to the clock and publish those steps at once, late: the trigger
    /// then finds a crossing of the gap at its true time, and the delay it causes is counted.
    fn catch_up(&mut self, from: f64) -> Result<(), RoleError> {
        let horizon = self.ctx.scenario.horizon;
        let line = self.ctx.scenario.line;
        let now = self.clock.now().min(horizon);
        while self.plant.time() < now {
            self.plant
                .set_atol_scale(line.at(self.plant.time()) / line.a);
            let limit = (self.plant.time() + self.ctx.settings.sample_interval).min(now);
            let step = self.plant.advance_toward(limit)?;
            let x = *self.plant.state();
            self.publish(&step, &x, 0)?;
            self.observe(step.t1, self.plant.lyapunov());
        }
        self.journal.append(&JournalRecord::Resumed { t: from })?;
        Ok(())
    }
}

impl<'a, S: LoopService, P: Plant<N>, const N: usize> RoleProcess<'a, S>
    for PlantLoop<'a, S, P, N>
{
    const ROLE: Role = Role::Plant;
    type Model = P;
    type Part = PlantPart;

    fn open(ctx: &'a RunContext, node: Node<S>, model: P) -> Result<Option<Self>, RoleError> {
        let s = &ctx.scenario;
        let (mut journal, earlier) = Journal::open(ctx.journal.as_ref())?;
        let resume = match ctx.journal.as_ref().filter(|j| j.resume) {
            Some(target) => Some(Resume::<N>::from_journal(&earlier, s).map_err(|detail| {
                JournalError::NothingToResume {
                    path: target.path.display().to_string(),
                    detail,
                }
            })?),
            None => None,
        };
        let states = Outbox::<S, StateSample>::open(&node, ctx, STATE_CHANNEL, STATE_QOS)?;
        let impulses = Inbox::<S, Impulse>::open(&node, ctx, IMPULSE_CHANNEL, IMPULSE_QOS)?;
        // A restarted plant joins a run in progress: its peers are there, or coming back.
        if resume.is_none()
            && !wait_for_peers(&node, &states, &impulses, ctx.settings.plant_replicas)?
        {
            return Ok(None);
        }
        let clock = match &resume {
            Some(r) => r.clock,
            None => ModelClock {
                epoch_ns: monotonic_ns() + START_LEAD_NS,
                speed: ctx.settings.speed,
            },
        };
        if resume.is_none() {
            journal.append(&JournalRecord::Start {
                epoch_ns: clock.epoch_ns,
                speed: clock.speed,
            })?;
        }
        let states = FaultyOutbox::new(
            states,
            etic_spec::faults::Channel::State,
            ctx.faults_sent_by_role(etic_spec::faults::Channel::State),
        );
        let (plant, seq, last_impulse, part, resumed_at) = match resume {
            Some(r) => (
                PlantSimulator::resume_at(
                    model,
                    r.t,
                    r.x,
                    s.tolerances,
                    r.part.impulses.len() as u64,
                ),
                r.next_seq,
                r.last_impulse,
                r.part,
                Some(r.t),
            ),
            None => (
                PlantSimulator::new(model, s.x0_state::<N>(), s.tolerances),
                0,
                (0, 0.0),
                PlantPart::empty(),
                None,
            ),
        };
        let grace = ctx.settings.stall_timeout_ns;
        let mu = plant.model().constants().mu;
        // A restarted plant drops the copies of impulses its dead self applied.
        let mut first_copies = FirstCopies::default();
        for applied in &part.impulses {
            first_copies.mark_taken(applied.k);
        }
        Ok(Some(PlantLoop {
            ctx,
            node,
            states,
            impulses,
            plant,
            clock,
            seq,
            last_impulse,
            part,
            impulse_hop: LatencyHistogram::new(),
            real_delay: LatencyHistogram::new(),
            applied_fire_error: LatencyHistogram::new(),
            publish_lag: LatencyHistogram::new(),
            next_peer_check: 0,
            announced: Vec::new(),
            journal,
            trigger_presence: PeerPresence::new("trigger", grace),
            actuator_presence: PeerPresence::new("actuator", grace),
            resumed_at,
            first_copies,
            read_ahead: std::collections::VecDeque::new(),
            limits: RunLimits::of(ctx, N),
            mu,
        }))
    }

    fn run(&mut self) -> Result<ProcessStatus, RoleError> {
        let horizon = self.ctx.scenario.horizon;
        let interval = self.ctx.settings.sample_interval;
        let wait = self.ctx.settings.wait;
        let v0 = self.plant.lyapunov();
        let divergence = DIVERGENCE_FACTOR * self.ctx.scenario.line.a.max(v0);
        let grouping = GroupRule {
            line: self.ctx.scenario.line,
            mu: self.mu,
            longest: crate::group::longest_group(self.ctx, self.clock.speed),
            horizon,
            interval,
            divergence,
        };
        match self.resumed_at {
            Some(from) => self.catch_up(from)?,
            None => {
                let x0 = *self.plant.state();
                let start = DenseSegment::point(0.0, x0);
                wait_precisely_until(self.clock.wall_ns_at(0.0), wait);
                self.observe(0.0, v0);
                self.publish(&start, &x0, 0)?;
            }
        }
        let mut group = Vec::with_capacity(MAX_GROUP_STEPS);
        'run: while self.plant.time() < horizon {
            if stop_requested() {
                return Ok(ProcessStatus::Interrupted);
            }
            self.check_peers()?;
            grouping.next_group(&mut self.plant, &mut group)?;
            self.part.count_group(&group);
            let due = self.clock.wall_ns_at(group[group.len() - 1].segment.t1);
            loop {
                // A hybrid wait spins only around announced impulses: publishing a sample a few
                // microseconds late costs nothing, applying an impulse late costs slack. Not with
                // replicas: actuator.0 spins on the plant's CPU then, and of two spinners on one
                // CPU the second waits out the first's slice (fire errors of milliseconds:
                // docs/real-loop.md, "Wait strategies").
                // Nor past 1 ms after the aim: an impulse that late was held up (its actuator's
                // CPU stalled), and spinning on for it at the plant's priority would take the
                // CPU from the trigger beside it, making the state path late too. The jump
                // lands at the impulse's own stamp however late it is read.
                let spin_from = if self.ctx.settings.replicas == 1 {
                    let now = monotonic_ns();
                    self.announced
                        .iter()
                        .filter(|&&(_, t)| now < t + HYBRID_SPIN_NS)
                        .map(|&(_, t)| t.saturating_sub(HYBRID_SPIN_NS))
                        .min()
                        .unwrap_or(u64::MAX)
                } else {
                    u64::MAX
                };
                let wake = self.states.next_release().map_or(due, |r| r.min(due));
                let next = match self.read_ahead.pop_front() {
                    // Checked as it was read ahead.
                    Some(impulse) => Some(impulse),
                    None => {
                        let received =
                            self.impulses.receive_until_spinning_from(wake, spin_from)?;
                        if let Some(impulse) = &received {
                            self.check(impulse)?;
                        }
                        received
                    }
                };
                let Some(impulse) = next else {
                    self.states.flush(|s| s.send_ns = monotonic_ns())?;
                    if monotonic_ns() < due && !stop_requested() {
                        continue;
                    }
                    break;
                };
                if impulse.flags & IMPULSE_END != 0 {
                    continue;
                }
                if impulse.flags & IMPULSE_ANNOUNCE != 0 {
                    // Spun for with one actuator only (see `spin_from`).
                    if self.ctx.settings.replicas == 1 {
                        self.announced.push((impulse.k, impulse.target_ns));
                    }
                    continue;
                }
                self.announced.retain(|&(k, _)| k != impulse.k);
                if self.ctx.settings.replicas == 1 {
                    if self.apply(&impulse, &group)? {
                        continue 'run;
                    }
                    continue;
                }
                if !self.first_copies.take(impulse.k) {
                    self.note_trailing_copy(&impulse);
                    continue;
                }
                // The other replica's copy may be waiting too, stamped earlier.
                while let Some(queued) = self.impulses.try_receive()? {
                    self.check(&queued)?;
                    self.read_ahead.push_back(queued);
                }
                let (earliest, later) =
                    self.first_copies
                        .earliest_of(impulse, &mut self.read_ahead, |i| {
                            let copy = i.flags & (IMPULSE_END | IMPULSE_ANNOUNCE) == 0;
                            // Notices are never copies of an impulse.
                            (if copy { i.k } else { u64::MAX }, i.send_ns)
                        });
                let applied = self.apply(&earliest, &group)?;
                for copy in &later {
                    self.note_trailing_copy(copy);
                }
                if applied {
                    continue 'run;
                }
            }
            if stop_requested() {
                return Ok(ProcessStatus::Interrupted);
            }
            for step in &group {
                self.publish_step(step)?;
            }
            let v = group[group.len() - 1].v;
            if v.is_nan() || v > divergence {
                self.part.diverged = true;
                break;
            }
        }
        Ok(ProcessStatus::Completed)
    }

    fn finish(&mut self) -> Finished<PlantPart> {
        let x = *self.plant.state();
        let t = self.plant.time();
        let end = DenseSegment::point(t, x);
        self.part.final_norm = self.plant.lyapunov();
        self.part.final_time = t;
        self.part.steps = self.plant.stats().steps;
        self.part.duplicate_impulses = self.first_copies.dropped();
        self.part.samples_discarded = self.states.outbox().discarded();
        // Delayed samples still on their way go out first; the trigger reads the final sample
        // and leaves before this publisher goes.
        let end_sample = self.sample(&end, &x, SAMPLE_FINAL);
        self.states.close_with(
            end_sample,
            &self.node,
            self.ctx.settings.stall_timeout_ns,
            |s| s.send_ns = monotonic_ns(),
        );
        self.part.observer_drops = self.states.outbox().dropped_for_observers();
        Finished {
            part: self.part.clone(),
            faults: self.states.log().to_vec(),
            histograms: vec![
                ("impulse", self.impulse_hop.clone(), 1000.0),
                ("real_delay", self.real_delay.clone(), 1e9),
                ("publish_lag", self.publish_lag.clone(), 1e9),
                ("fire_error", self.applied_fire_error.clone(), 1000.0),
            ],
        }
    }
}

/// Where a restarted plant goes on from: the state after the last impulse its killed predecessor
/// journaled (or the initial state), on the run's clock.
struct Resume<const N: usize> {
    clock: ModelClock,
    t: f64,
    x: State<N>,
    next_seq: u64,
    last_impulse: (u64, f64),
    part: PlantPart,
}

impl<const N: usize> Resume<N> {
    fn from_journal(
        records: &[JournalRecord],
        s: &etic_spec::scenario::Scenario,
    ) -> Result<Self, &'static str> {
        let (epoch_ns, speed) = etic_common::ipc::journal::journal_clock(records)
            .ok_or("has no start record (the plant never fixed the run's clock)")?;
        let mut r = Resume {
            clock: ModelClock { epoch_ns, speed },
            t: 0.0,
            x: s.x0_state::<N>(),
            next_seq: 0,
            last_impulse: (0, 0.0),
            part: PlantPart::empty(),
        };
        for record in records {
            if let JournalRecord::Applied {
                impulse,
                x_after,
                next_seq,
                envelope_ratio,
                envelope_t,
                half_peaks,
                samples,
            } = record
            {
                if x_after.len() != N {
                    return Err("records a state of another dimension");
                }
                r.t = impulse.t_apply;
                r.x = State::<N>::from_column_slice(x_after);
                r.next_seq = *next_seq;
                r.last_impulse = (impulse.k, impulse.t_apply);
                r.part.impulses.push(*impulse);
                r.part.envelope_ratio = *envelope_ratio;
                r.part.envelope_t = *envelope_t;
                r.part.half_peaks = *half_peaks;
                r.part.samples = *samples;
            }
        }
        // Samples the killed plant published after its last journaled impulse are not counted
        // again; sequence numbers jump past them so none repeats.
        r.next_seq += 1 << 20;
        Ok(r)
    }
}

/// Waits until a trigger and an actuator are there (and the shadow, whose subscription to the
/// state channel is one of `plant_replicas` the plant waits for).
fn wait_for_peers<S: LoopService>(
    node: &Node<S>,
    states: &Outbox<S, StateSample>,
    impulses: &Inbox<S, Impulse>,
    plant_replicas: u32,
) -> Result<bool, RoleError> {
    let started = monotonic_ns();
    loop {
        let receivers = states.receivers();
        let joined = [
            ("trigger", receivers > 0),
            // The shadow, when the run has one.
            (
                "plant.1",
                plant_replicas == 1 || receivers >= plant_replicas as usize,
            ),
            ("actuator", impulses.senders() > 0),
        ];
        if joined.iter().all(|&(_, j)| j) {
            return Ok(true);
        }
        if stop_requested() {
            return Ok(false);
        }
        give_up_unless_joined(&joined, started, monotonic_ns())?;
        node.try_cleanup_dead_nodes();
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

/// Runs the plant's part of the run over the service type `S`, with the scenario's plant: the
/// plant itself, or as replica 1 its shadow.
pub fn run_plant<S: LoopService>(ctx: &RunContext) -> RoleRun<PlantPart> {
    etic_model::with_plant!(&ctx.scenario.plant, |model, N| {
        if ctx.replica == 0 {
            run_role::<S, PlantLoop<S, _, N>>(ctx, model)
        } else {
            run_role::<S, crate::shadow::ShadowLoop<S, _, N>>(ctx, model)
        }
    })
}

//! The plant process: integrates in model time locked to the run's clock (a step is computed ahead
//! but published only when the clock reaches its end), and applies each impulse at the model time
//! it arrives, cutting the step there. It is never told `t_k + tau`, so the delay it sees is real.

use crate::PlantSimulator;
use etic_common::integrator::DenseSegment;
use etic_common::ipc::clock::{monotonic_ns, ModelClock};
use etic_common::ipc::latency::LatencyHistogram;
use etic_common::ipc::ports::HYBRID_SPIN_NS;
use etic_common::ipc::ports::{
    create_node, wait_precisely_until, ChannelQos, FaultyOutbox, Inbox, LoopService, Outbox,
};
use etic_common::ipc::process::{
    AppliedImpulse, NamedHistograms, PlantPart, ProcessReport, ProcessStatus, RoleError,
};
use etic_common::ipc::run::{
    Role, RunContext, IMPULSE_CHANNEL, JOIN_TIMEOUT_NS, PEER_CHECK_NS, STATE_CHANNEL,
};
use etic_common::ipc::signals::stop_requested;
use etic_common::ipc::wire::{
    Impulse, StateSample, IMPULSE_ANNOUNCE, IMPULSE_END, SAMPLE_FINAL, SAMPLE_IMPULSE,
};
use etic_common::{PaperExample, Plant, State};
use iceoryx2::prelude::*;

const N: usize = 3;
/// Model time between the plant choosing the epoch and model time 0: lets every process see the
/// first sample on time.
const START_LEAD_NS: u64 = 20_000_000;
/// `V` growing this many times past `max(a, V(x0))` ends the run as diverged.
const DIVERGENCE_FACTOR: f64 = 1e6;

struct PlantLoop<'a, S: LoopService> {
    ctx: &'a RunContext,
    node: Node<S>,
    states: FaultyOutbox<S, StateSample>,
    impulses: Inbox<S, Impulse>,
    plant: PlantSimulator<PaperExample, N>,
    clock: ModelClock,
    seq: u64,
    last_impulse: (u64, f64),
    part: PlantPart,
    impulse_hop: LatencyHistogram,
    real_delay: LatencyHistogram,
    publish_lag: LatencyHistogram,
    next_peer_check: u64,
    /// Impulses the actuator announced: (k, wall ns it aims at).
    announced: Vec<(u64, u64)>,
}

impl<S: LoopService> PlantLoop<'_, S> {
    /// The next sample of `segment`, carrying the run's clock and the last impulse applied.
    fn sample(&self, segment: &DenseSegment<N>, x_end: &State<N>, flags: u32) -> StateSample {
        let mut sample = StateSample::new(segment, x_end);
        sample.seq = self.seq;
        sample.epoch_ns = self.clock.epoch_ns;
        sample.speed = self.clock.speed;
        sample.flags = flags;
        sample.last_impulse_k = self.last_impulse.0;
        sample.last_impulse_t = self.last_impulse.1;
        sample
    }

    fn publish(
        &mut self,
        segment: &DenseSegment<N>,
        x_end: &State<N>,
        flags: u32,
    ) -> Result<(), RoleError> {
        let sample = self.sample(segment, x_end, flags);
        let submitted = monotonic_ns();
        let lag = self.clock.model_at(submitted) - segment.t1;
        self.part.max_lag = self.part.max_lag.max(lag);
        self.publish_lag.record((lag * 1e9) as i64);
        self.states
            .send(sample, self.seq, segment.t1, &self.clock, |s| {
                s.send_ns = monotonic_ns()
            })?;
        self.seq += 1;
        self.part.samples += 1;
        Ok(())
    }

    fn observe(&mut self, t: f64, v: f64) {
        let line = self.ctx.scenario.line;
        let ratio = v / line.at(t);
        if ratio > self.part.envelope_ratio {
            self.part.envelope_ratio = ratio;
            self.part.envelope_t = t;
        }
        let half = usize::from(t >= self.ctx.scenario.horizon / 2.0);
        self.part.half_peaks[half] = self.part.half_peaks[half].max(v);
    }

    fn check_peers(&mut self) -> Result<(), RoleError> {
        let now = monotonic_ns();
        if now < self.next_peer_check {
            return Ok(());
        }
        self.next_peer_check = now + PEER_CHECK_NS;
        // Removing dead nodes drops their ports, so the counts below see who is really there.
        self.node.try_cleanup_dead_nodes();
        if self.states.outbox().receivers() == 0 {
            return Err(RoleError::Peer(
                "the trigger is gone (its process died or closed its port)".into(),
            ));
        }
        if self.impulses.senders() == 0 {
            return Err(RoleError::Peer(
                "the actuator is gone (its process died or closed its port)".into(),
            ));
        }
        Ok(())
    }

    /// Applies an impulse that arrived while the plant was waiting to publish `segment`, at the
    /// model time of its arrival.
    ///
    /// Normally that time lies inside the step: the step is cut there. If the plant had fallen
    /// behind the clock (a late wake-up), it first publishes the step, integrates on to the
    /// arrival time and applies the jump there, so the delay it reports is the real one.
    fn apply(&mut self, impulse: &Impulse, segment: &DenseSegment<N>) -> Result<(), RoleError> {
        let received = monotonic_ns();
        self.impulse_hop
            .record(received as i64 - impulse.send_ns as i64);
        let horizon = self.ctx.scenario.horizon;
        let t_arrival = self.clock.model_at(received).max(segment.t0).min(horizon);
        let cut = if t_arrival <= segment.t1 {
            let mut cut = *segment;
            cut.truncate(t_arrival);
            self.plant.rewind_to(t_arrival);
            cut
        } else {
            let x = *self.plant.state();
            self.publish(segment, &x, 0)?;
            self.observe(segment.t1, self.plant.lyapunov());
            while self.plant.time() < t_arrival {
                let limit = (self.plant.time() + self.ctx.settings.sample_interval).min(t_arrival);
                let step = self
                    .plant
                    .advance_toward(limit)
                    .map_err(|e| RoleError::Integrator(e.to_string()))?;
                let x = *self.plant.state();
                if self.plant.time() < t_arrival {
                    self.publish(&step, &x, 0)?;
                    self.observe(step.t1, self.plant.lyapunov());
                } else {
                    // The last piece is published below, with the jump at its end.
                    return self.jump(impulse, &step, t_arrival);
                }
            }
            let x = *self.plant.state();
            DenseSegment::point(t_arrival, x)
        };
        self.jump(impulse, &cut, t_arrival)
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
        self.part.impulses.push(AppliedImpulse {
            k: impulse.k,
            t_event: impulse.t_event,
            t_apply,
            real_delay,
            norm_before: before,
            norm_after: after,
        });
        self.last_impulse = (impulse.k, t_apply);
        self.observe(t_apply, before);
        self.observe(t_apply, after);
        self.publish(cut, &applied.after, SAMPLE_IMPULSE)
    }

    fn run(&mut self) -> Result<ProcessStatus, RoleError> {
        let horizon = self.ctx.scenario.horizon;
        let interval = self.ctx.settings.sample_interval;
        let wait = self.ctx.settings.wait;
        let v0 = self.plant.lyapunov();
        let divergence = DIVERGENCE_FACTOR * self.ctx.scenario.line.a.max(v0);
        let x0 = *self.plant.state();
        let start = DenseSegment::point(0.0, x0);
        wait_precisely_until(self.clock.wall_ns_at(0.0), wait);
        self.observe(0.0, v0);
        self.publish(&start, &x0, 0)?;
        'run: while self.plant.time() < horizon {
            if stop_requested() {
                return Ok(ProcessStatus::Interrupted);
            }
            self.check_peers()?;
            // The absolute tolerance decays with the threshold line, as in the one-process loop.
            let line = self.ctx.scenario.line;
            self.plant
                .set_atol_scale(line.at(self.plant.time()) / line.a);
            let limit = (self.plant.time() + interval).min(horizon);
            let segment = self
                .plant
                .advance_toward(limit)
                .map_err(|e| RoleError::Integrator(e.to_string()))?;
            let due = self.clock.wall_ns_at(segment.t1);
            loop {
                // A hybrid wait spins only around announced impulses: publishing a sample a few
                // microseconds late costs nothing, applying an impulse late costs slack.
                let spin_from = self
                    .announced
                    .iter()
                    .map(|&(_, t)| t.saturating_sub(HYBRID_SPIN_NS))
                    .min()
                    .unwrap_or(u64::MAX);
                let wake = self.states.next_release().map_or(due, |r| r.min(due));
                let Some(impulse) = self.impulses.receive_until_spinning_from(wake, spin_from)?
                else {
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
                    self.announced.push((impulse.k, impulse.target_ns));
                    continue;
                }
                self.announced.retain(|&(k, _)| k != impulse.k);
                self.apply(&impulse, &segment)?;
                continue 'run;
            }
            if stop_requested() {
                return Ok(ProcessStatus::Interrupted);
            }
            let x = *self.plant.state();
            self.publish(&segment, &x, 0)?;
            let v = self.plant.lyapunov();
            self.observe(segment.t1, v);
            if v.is_nan() || v > divergence {
                self.part.diverged = true;
                break;
            }
        }
        Ok(ProcessStatus::Completed)
    }

    fn finish(&mut self) {
        let x = *self.plant.state();
        let t = self.plant.time();
        let end = DenseSegment::point(t, x);
        self.part.final_norm = self.plant.lyapunov();
        self.part.final_time = t;
        self.part.steps = self.plant.stats().steps;
        // Delayed samples still on their way go out first, and the final marker is never faulted.
        let mut end_sample = self.sample(&end, &x, SAMPLE_FINAL);
        while let Some(r) = self.states.next_release() {
            etic_common::ipc::clock::sleep_until_ns(r);
            if self.states.flush(|s| s.send_ns = monotonic_ns()).is_err() {
                break;
            }
        }
        end_sample.send_ns = monotonic_ns();
        if self.states.outbox().send(end_sample).is_ok() {
            // Stay until the trigger has read the final sample and left, so it is not lost with
            // this publisher.
            self.states
                .outbox()
                .wait_for_receivers_to_leave(&self.node, self.ctx.settings.stall_timeout_ns);
        }
    }
}

fn wait_for_peers<S: LoopService>(
    node: &Node<S>,
    states: &Outbox<S, StateSample>,
    impulses: &Inbox<S, Impulse>,
) -> Result<bool, RoleError> {
    let give_up = monotonic_ns() + JOIN_TIMEOUT_NS;
    loop {
        if states.receivers() > 0 && impulses.senders() > 0 {
            return Ok(true);
        }
        if stop_requested() {
            return Ok(false);
        }
        if monotonic_ns() > give_up {
            let missing: Vec<&str> = [
                (states.receivers() == 0, "trigger"),
                (impulses.senders() == 0, "actuator"),
            ]
            .iter()
            .filter(|(m, _)| *m)
            .map(|(_, n)| *n)
            .collect();
            return Err(RoleError::Peer(format!(
                "the {} did not join within {} s",
                missing.join(" and "),
                JOIN_TIMEOUT_NS / 1_000_000_000
            )));
        }
        node.try_cleanup_dead_nodes();
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
}

/// Runs the plant's part of the run over the service type `S`.
pub fn run_plant<S: LoopService>(
    ctx: &RunContext,
) -> (ProcessReport, NamedHistograms, Option<RoleError>) {
    let mut report = ProcessReport::new(Role::Plant);
    let mut histograms: NamedHistograms = Vec::new();
    let setup = (|| {
        let node = create_node::<S>(ctx, &ctx.node_name(Role::Plant))?;
        let states =
            Outbox::<S, StateSample>::open(&node, ctx, STATE_CHANNEL, ChannelQos { buffer: 256 })?;
        let impulses =
            Inbox::<S, Impulse>::open(&node, ctx, IMPULSE_CHANNEL, ChannelQos { buffer: 64 })?;
        Ok::<_, RoleError>((node, states, impulses))
    })();
    let (node, states, impulses) = match setup {
        Ok(v) => v,
        Err(e) => return (report, histograms, Some(e)),
    };
    match wait_for_peers(&node, &states, &impulses) {
        Ok(true) => {}
        Ok(false) => {
            report.status = ProcessStatus::Interrupted;
            return (report, histograms, None);
        }
        Err(e) => return (report, histograms, Some(e)),
    }
    let s = &ctx.scenario;
    let states = FaultyOutbox::new(
        states,
        etic_common::faults::Channel::State,
        ctx.faults.state,
    );
    let mut lp = PlantLoop {
        ctx,
        node,
        states,
        impulses,
        plant: PlantSimulator::new(PaperExample::new(), s.x0, s.tolerances),
        clock: ModelClock {
            epoch_ns: monotonic_ns() + START_LEAD_NS,
            speed: ctx.settings.speed,
        },
        seq: 0,
        last_impulse: (0, 0.0),
        part: PlantPart {
            impulses: Vec::new(),
            final_norm: 0.0,
            final_time: 0.0,
            envelope_ratio: f64::NEG_INFINITY,
            envelope_t: 0.0,
            half_peaks: [0.0; 2],
            samples: 0,
            steps: 0,
            diverged: false,
            max_lag: f64::NEG_INFINITY,
        },
        impulse_hop: LatencyHistogram::new(),
        real_delay: LatencyHistogram::new(),
        publish_lag: LatencyHistogram::new(),
        next_peer_check: 0,
        announced: Vec::new(),
    };
    let outcome = lp.run();
    lp.finish();
    let error = report.settle(outcome);
    let (part, impulse_hop, real_delay, publish_lag) = (
        lp.part.clone(),
        lp.impulse_hop.clone(),
        lp.real_delay.clone(),
        lp.publish_lag.clone(),
    );
    report.plant = Some(part);
    report.faults = lp.states.log().to_vec();
    histograms.push(("impulse", impulse_hop, 1000.0));
    histograms.push(("real_delay", real_delay, 1e9));
    histograms.push(("publish_lag", publish_lag, 1e9));
    (report, histograms, error)
}

//! The closed loop in one process and in virtual time: plant, trigger and actuator state machines
//! wired together with the exact delay `tau`, producing the event record and the checks of the
//! theorems' promises (inter-event bound, envelope, stability).

use etic_actuator::{Snapshot, SnapshotBuffer};
use etic_model::decay::{DecayFit, DecayRate, DecayVerdict};
use etic_model::integrator::IntegratorStats;
use etic_model::theory::{ThresholdLine, TriggerKind};
use etic_model::DenseSegment;
use etic_model::{Method, Plant, State, Tolerances};
use etic_plant::PlantSimulator;
use etic_spec::faults::{Channel, FaultPlan, FaultRecord, Release, ReleaseQueue};
use etic_trigger::Trigger;
use serde::Serialize;

/// Consecutive events closer than this are taken to happen at the same instant.
const SAME_INSTANT: f64 = 1e-12;
/// That many events at one instant is Zeno behaviour: the run stops instead of looping forever.
const ZENO_BURST: u32 = 1000;
/// `V` growing this many times past `max(a, V(x0))` is divergence: the run stops.
const DIVERGENCE_FACTOR: f64 = 1e6;
/// Points recorded inside each step when a trajectory is wanted (for figures and the CSV).
const TRAJECTORY_POINTS_PER_STEP: usize = 4;
/// The most trajectory points recorded (about 100 bytes each for the largest plant: 0.2 GB);
/// past it recording stops and the outcome says where.
pub const MAX_TRAJECTORY_POINTS: usize = 2_000_000;
/// The most events a run records: the scenario's check refuses a schedule above it, and a loop
/// that fires faster than its parameters foretell (outside the theorem) stops here.
pub const MAX_EVENTS: usize = etic_spec::scenario::MAX_EVENTS as usize;

/// What the loop runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Which trigger.
    pub trigger: TriggerKind,
    /// The threshold line.
    pub line: ThresholdLine,
    /// Actuation delay.
    pub tau: f64,
    /// Sampling period of ETM2/ETM3.
    pub delta: f64,
    /// Impulse period of the time-triggered loop.
    pub period: f64,
    /// Model time to reach.
    pub horizon: f64,
    /// Integrator tolerances.
    pub tolerances: Tolerances,
    /// The integrator's Runge-Kutta pair.
    pub method: Method,
    /// `V < a e^{-bt} * envelope_factor` is the promise checked along the run.
    pub envelope_factor: f64,
    /// Keep `(t, V)` points for figures.
    pub record_trajectory: bool,
    /// Message faults, applied in virtual time.
    pub faults: FaultPlan,
    /// Model time after an event at which the trigger gives up on its impulse.
    pub impulse_deadline: f64,
    /// The most events recorded before the run stops ([`MAX_EVENTS`] for every command).
    pub max_events: usize,
    /// The most trajectory points recorded ([`MAX_TRAJECTORY_POINTS`] for every command).
    pub max_trajectory_points: usize,
    /// The most integrator steps before the run stops ([`StopReason::StepBudget`]): unlimited
    /// (`u64::MAX`) for every command; a bound where a caller runs many loops and one must not
    /// hold up the rest (the campaign's boundary search).
    pub max_steps: u64,
    /// How the trigger sees the flow: the integrator's dense output, or only the samples at each
    /// step's ends (a plant that sends no interpolant).
    pub sampling: Sampling,
}

/// How the trigger sees the flow in the one-process loop: as the trigger process sees a plant
/// that publishes dense steps, or one that publishes only samples `(t, x[, f(x)])` at most
/// `interval` apart (the integrator then takes no longer steps, as such a plant's own would be).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sampling {
    /// The interpolant the trigger builds between samples.
    pub interpolation: etic_model::Interpolation,
    /// The longest step between samples [model s] (infinite: the integrator's own steps).
    pub interval: f64,
}

impl Sampling {
    /// The integrator's dense output, its own steps: what the built-in plant sends.
    pub const DENSE: Sampling = Sampling {
        interpolation: etic_model::Interpolation::Dense,
        interval: f64::INFINITY,
    };
}

/// What detecting events from samples cost against the exact flow, measured event by event in
/// the one-process loop: the trigger decides on the interpolant, and each event is checked
/// against the integrator's dense output of the same step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Default)]
pub struct DetectionCost {
    /// Events checked.
    pub events: u64,
    /// Events detected after the flow had really crossed the line.
    pub late_events: u64,
    /// The largest such lateness [model s]: it adds to the impulse's delay from the true
    /// crossing, so it is taken from the slack `tau_max - tau`.
    pub max_late: f64,
    /// The largest earliness [model s] of an event detected before the true crossing (harmless
    /// for the delay bound: the impulse comes early).
    pub max_early: f64,
    /// Events where the interpolant crossed the line but the flow did not, within the step.
    pub spurious_events: u64,
    /// The largest `|V(x(t_k)) / (a e^{-b t_k}) - 1|` at a detected event, `x` the true state.
    pub max_line_miss: f64,
}

/// One event and what became of its impulse.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EventRecord {
    /// Event number, from 1.
    pub k: u64,
    /// The event time `t_k`.
    pub t_event: f64,
    /// When the impulse was applied (`null` when the horizon came first).
    pub t_impulse: Option<f64>,
    /// `V(x(t_k))`.
    pub norm_at_event: f64,
    /// `V(x((t_k + tau)^-))`, just before the jump.
    pub norm_before_impulse: Option<f64>,
    /// `V(x(t_k + tau))`, just after the jump.
    pub norm_after_impulse: Option<f64>,
    /// `t_impulse - t_event`: `tau` exactly, unless faults delayed the impulse.
    pub real_delay: Option<f64>,
}

/// Why the loop stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum StopReason {
    /// The horizon was reached.
    Horizon,
    /// `V` grew past the divergence limit.
    Diverged {
        /// Model time.
        t: f64,
        /// `V` there.
        norm: f64,
    },
    /// Events piled up at one instant.
    Zeno {
        /// Model time.
        t: f64,
    },
    /// The loop fired more events than a run may record ([`MAX_EVENTS`]).
    TooManyEvents {
        /// Model time.
        t: f64,
        /// Events recorded.
        events: usize,
    },
    /// The run took [`LoopConfig::max_steps`] integrator steps before the horizon.
    StepBudget {
        /// Model time.
        t: f64,
        /// Steps taken.
        steps: u64,
    },
    /// The integrator failed.
    IntegratorFailed {
        /// Model time.
        t: f64,
        /// The integrator's message.
        message: String,
    },
}

impl std::fmt::Display for StopReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Horizon => write!(f, "reached the horizon"),
            Self::Diverged { t, norm } => write!(f, "diverged at t = {t:.4} (norm {norm:.3e})"),
            Self::Zeno { t } => write!(f, "Zeno behaviour at t = {t:.4}"),
            Self::TooManyEvents { t, events } => {
                write!(f, "too many events: {events} by t = {t:.4}")
            }
            Self::StepBudget { t, steps } => {
                write!(f, "stopped at its step budget: {steps} steps by t = {t:.4}")
            }
            Self::IntegratorFailed { t, message } => {
                write!(f, "the integrator failed at t = {t:.4}: {message}")
            }
        }
    }
}

/// The largest `V / (a e^{-bt})` seen, and where.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnvelopePeak {
    /// `max V(x(t)) / (a e^{-bt})` over the checked points.
    pub ratio: f64,
    /// Where it was reached.
    pub t: f64,
    /// Points checked.
    pub points: u64,
}

/// One recorded point of the trajectory, for figures and the CSV export.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryPoint {
    /// Model time.
    pub t: f64,
    /// The state `x(t)` (a `Vec`, so the outcome does not carry the plant's dimension).
    pub x: Vec<f64>,
    /// `V(x(t))`.
    pub v: f64,
}

impl TrajectoryPoint {
    fn new<P: Plant<N>, const N: usize>(model: &P, t: f64, x: &State<N>) -> Self {
        Self {
            t,
            x: x.iter().copied().collect(),
            v: model.lyapunov(x),
        }
    }
}

/// Everything the loop produced.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopOutcome {
    /// Every event, in order.
    pub events: Vec<EventRecord>,
    /// Impulses applied.
    pub impulses: u64,
    /// `V` at the end.
    pub final_norm: f64,
    /// Model time reached.
    pub final_time: f64,
    /// Smallest gap between consecutive events.
    pub min_inter_event: Option<f64>,
    /// The envelope check.
    pub envelope: EnvelopePeak,
    /// Largest `V` over the first and the second half of the horizon.
    pub half_peaks: [f64; 2],
    /// The decay rate of `log V` fitted over the second half of the horizon
    /// ([`etic_model::decay`]); `None` when the run stopped before the second half began.
    pub decay: Option<DecayRate>,
    /// Why it stopped.
    pub stop: StopReason,
    /// Integrator work.
    pub integrator: IntegratorStats,
    /// Samples the trigger examined.
    pub trigger_samples: u64,
    /// The part of them its root finder took (ETM1).
    pub trigger_root_samples: u64,
    /// Impulses the trigger gave up on.
    pub missed_impulses: u64,
    /// Most snapshots pending in the actuator at once.
    pub max_pending: usize,
    /// Recorded points in time order, with two at each impulse time (before and after the jump);
    /// empty unless `record_trajectory` was set.
    pub trajectory: Vec<TrajectoryPoint>,
    /// Every fault injected.
    pub faults: Vec<FaultRecord>,
    /// Where recording stopped at [`MAX_TRAJECTORY_POINTS`], if it did.
    pub trajectory_truncated_at: Option<f64>,
    /// With sampled detection ([`Sampling`]), what it cost against the exact flow.
    pub detection_cost: Option<DetectionCost>,
}

impl LoopOutcome {
    /// Every point checked stayed inside the envelope (equal to it within rounding counts as
    /// inside: see [`etic_model::theory::ROUNDING_TOLERANCE`]).
    pub fn envelope_ok(&self, factor: f64) -> bool {
        etic_model::theory::within_bound(self.envelope.ratio, factor)
    }

    /// The run reached the horizon and `V` peaked lower in its second half than in its first: the
    /// finite-horizon evidence of convergence that needs no long horizon. It asks for no
    /// particular rate (asymptotic stability does not), and it is independent of the theorem, so
    /// it still means something for parameters the theorem does not cover. [`Self::stability`] is
    /// the stricter judge.
    pub fn stable(&self) -> bool {
        self.stop == StopReason::Horizon && etic_model::theory::decayed(self.half_peaks)
    }

    /// What the run says of convergence: [`DecayVerdict::Grows`] also when it diverged or stopped
    /// early (too many events, Zeno), [`DecayVerdict::Undecided`] when the second half's rate
    /// cannot be told from 0 (a longer horizon can) or the run ran out of steps first (it says
    /// nothing of the trend: only that the flow became costly to follow).
    pub fn stability(&self) -> DecayVerdict {
        match (&self.stop, self.decay) {
            (StopReason::Horizon, Some(d)) => d.verdict,
            (StopReason::Horizon, None) | (StopReason::StepBudget { .. }, _) => {
                DecayVerdict::Undecided
            }
            _ => DecayVerdict::Grows,
        }
    }
}

struct EnvelopeMonitor {
    line: ThresholdLine,
    peak: EnvelopePeak,
    half_time: f64,
    half_peaks: [f64; 2],
    decay: DecayFit,
}

impl EnvelopeMonitor {
    fn check(&mut self, t: f64, v: f64) {
        let half = usize::from(t >= self.half_time);
        self.half_peaks[half] = self.half_peaks[half].max(v);
        self.decay.observe(t, v);
        let ratio = v / self.line.at(t);
        self.peak.points += 1;
        if ratio > self.peak.ratio || ratio.is_nan() {
            self.peak.ratio = ratio;
            self.peak.t = t;
        }
    }
}

/// When each event's impulse is due, by event number `k` (from 1).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum DelaySchedule {
    /// `tau` after its event: the paper's loop.
    #[default]
    Nominal,
    /// `delays[k - 1]` after its event (`None`: never applied); past the list, the list again from
    /// its start, or its last entry held. A real run's delays applied to another scenario.
    Delays {
        /// The delays, by event number.
        delays: Vec<Option<f64>>,
        /// What events past the list get.
        beyond: Beyond,
    },
}

/// What [`DelaySchedule::Delays`] gives events past its list.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Beyond {
    /// The list again from its start.
    #[default]
    Cycle,
    /// Its last entry, for ever.
    Hold,
}

impl DelaySchedule {
    /// When event `k` at `t_event` has its impulse due, `None` if never.
    pub fn fire_at(&self, k: u64, t_event: f64, tau: f64) -> Option<f64> {
        let index = (k as usize).saturating_sub(1);
        match self {
            Self::Nominal => Some(t_event + tau),
            Self::Delays { delays, .. } if delays.is_empty() => Some(t_event + tau),
            Self::Delays { delays, beyond } => {
                let delay = match (delays.get(index), beyond) {
                    (Some(d), _) => *d,
                    (None, Beyond::Cycle) => delays[index % delays.len()],
                    (None, Beyond::Hold) => delays[delays.len() - 1],
                };
                delay.map(|d| t_event + d)
            }
        }
    }
}

/// Runs the loop from `x0` until the horizon (or until it diverges or goes Zeno).
pub fn run_loop<P: Plant<N>, const N: usize>(
    model: P,
    x0: State<N>,
    cfg: &LoopConfig,
) -> LoopOutcome {
    run_loop_observed(model, x0, cfg, &mut |_| {})
}

/// Integrator steps between two calls of a progress observer: often enough for a terminal, rare
/// enough to cost nothing.
const PROGRESS_EVERY_STEPS: u64 = 8192;

/// As [`run_loop`], calling `progress` with the model time reached every few thousand steps.
pub fn run_loop_observed<P: Plant<N>, const N: usize>(
    model: P,
    x0: State<N>,
    cfg: &LoopConfig,
    progress: &mut dyn FnMut(f64),
) -> LoopOutcome {
    run_loop_scheduled(model, x0, cfg, &DelaySchedule::Nominal, progress)
}

/// As [`run_loop_observed`], each impulse due when `schedule` says.
pub fn run_loop_scheduled<P: Plant<N>, const N: usize>(
    model: P,
    x0: State<N>,
    cfg: &LoopConfig,
    schedule: &DelaySchedule,
    progress: &mut dyn FnMut(f64),
) -> LoopOutcome {
    // The pair is a type: each loop compiles with its own segment, DOPRI5's of five coefficients.
    match cfg.method {
        Method::Dopri5 => drive(
            ClosedLoop::<P, N, 5>::new(model, x0, cfg, schedule),
            progress,
        ),
        Method::Dop853 => drive(
            ClosedLoop::<P, N, 8>::new(model, x0, cfg, schedule),
            progress,
        ),
    }
}

/// Steps `closed` until it stops.
fn drive<P: Plant<N>, const N: usize, const K: usize>(
    mut closed: ClosedLoop<'_, P, N, K>,
    progress: &mut dyn FnMut(f64),
) -> LoopOutcome {
    let stop = loop {
        if let Some(stop) = closed.step(progress) {
            break stop;
        }
    };
    closed.finish(stop)
}

/// The closed loop in virtual time, one integrator step at a time: the plant, the trigger, the
/// actuator's buffer, the three channels' faults, and what the run records. `K` is the count of
/// the integrator's dense-output coefficients: its pair (see [`etic_model::Integrator`]).
struct ClosedLoop<'c, P: Plant<N>, const N: usize, const K: usize> {
    cfg: &'c LoopConfig,
    schedule: &'c DelaySchedule,
    plant: PlantSimulator<P, N, K>,
    trigger: Trigger,
    buffer: SnapshotBuffer<N>,
    events: Vec<EventRecord>,
    divergence: f64,
    monitor: EnvelopeMonitor,
    trajectory: Vec<TrajectoryPoint>,
    min_gap: Option<f64>,
    burst: u32,
    // The three channels' faults, the same release queues the real loop's senders use.
    state_faults: ReleaseQueue<()>,
    /// What the state channel released for the current step (one buffer for the whole run).
    released_samples: Vec<Release<()>>,
    snapshot_faults: ReleaseQueue<Snapshot<N>>,
    impulse_faults: ReleaseQueue<Snapshot<N>>,
    fault_log: Vec<FaultRecord>,
    // An impulse whose sample was dropped: the trigger learns of it from the next sample.
    pending_rearm: Option<(u64, f64)>,
    sample_seq: u64,
    truncated_at: Option<f64>,
    detection_cost: DetectionCost,
    /// The last event number `note_detection_cost` looked at.
    checked_up_to: u64,
}

impl<'c, P: Plant<N>, const N: usize, const K: usize> ClosedLoop<'c, P, N, K> {
    fn new(model: P, x0: State<N>, cfg: &'c LoopConfig, schedule: &'c DelaySchedule) -> Self {
        let plant = PlantSimulator::starting(model, x0, cfg.tolerances);
        let v0 = plant.lyapunov();
        let mut monitor = EnvelopeMonitor {
            line: cfg.line,
            peak: EnvelopePeak {
                ratio: f64::NEG_INFINITY,
                t: 0.0,
                points: 0,
            },
            half_time: cfg.horizon / 2.0,
            half_peaks: [0.0; 2],
            decay: DecayFit::new(cfg.horizon / 2.0, cfg.horizon),
        };
        monitor.check(0.0, v0);
        let mut trajectory = Vec::new();
        if cfg.record_trajectory {
            trajectory.push(TrajectoryPoint::new(plant.model(), 0.0, &x0));
        }
        Self {
            cfg,
            schedule,
            trigger: Trigger::new(cfg.trigger, cfg.line, cfg.delta, cfg.period)
                .with_impulse_deadline(cfg.impulse_deadline),
            buffer: SnapshotBuffer::<N>::new(),
            events: Vec::new(),
            divergence: DIVERGENCE_FACTOR * cfg.line.a.max(v0),
            monitor,
            trajectory,
            min_gap: None,
            burst: 0,
            state_faults: ReleaseQueue::new(Channel::State, cfg.faults.state),
            released_samples: Vec::with_capacity(2),
            snapshot_faults: ReleaseQueue::new(Channel::Snapshot, cfg.faults.snapshot),
            impulse_faults: ReleaseQueue::new(Channel::Impulse, cfg.faults.impulse),
            fault_log: Vec::new(),
            pending_rearm: None,
            sample_seq: 0,
            truncated_at: None,
            detection_cost: DetectionCost::default(),
            checked_up_to: 0,
            plant,
        }
    }

    /// One integrator step toward the next impulse or the horizon, the trigger's look at it, and
    /// the impulses due at its end; `Some` when the run stops.
    fn step(&mut self, progress: &mut dyn FnMut(f64)) -> Option<StopReason> {
        let cfg = self.cfg;
        if self.plant.time() >= cfg.horizon {
            return Some(StopReason::Horizon);
        }
        if self.sample_seq >= cfg.max_steps {
            return Some(StopReason::StepBudget {
                t: self.plant.time(),
                steps: self.sample_seq,
            });
        }
        let limit = self
            .buffer
            .next_fire_time()
            .map_or(cfg.horizon, |f| f.min(cfg.horizon))
            .min(self.plant.time() + cfg.sampling.interval);
        // The state decays with the threshold line; so does the absolute tolerance, which keeps
        // long runs as accurate as short ones (scale-free error control).
        self.plant
            .set_atol_scale(cfg.line.at(self.plant.time()) / cfg.line.a);
        let mut segment = match self.plant.advance_toward(limit) {
            Ok(s) => s,
            Err(e) => {
                return Some(StopReason::IntegratorFailed {
                    t: self.plant.time(),
                    message: e.to_string(),
                })
            }
        };
        self.sample_seq += 1;
        if self.sample_seq.is_multiple_of(PROGRESS_EVERY_STEPS) {
            progress(self.plant.time());
        }
        let state_delay = self.deliver_sample(&segment);
        if let Some(delay) = state_delay {
            // A dropped sample is not inspected: the trigger never saw that piece of the flow.
            let stop = if cfg.sampling.interpolation == etic_model::Interpolation::Dense {
                self.inspect(&mut segment, delay)
            } else {
                let mut seen = self.sampled(&segment);
                let stop = self.inspect(&mut seen, delay);
                self.note_detection_cost(&segment, &seen);
                // An impulse landing inside the step cut the trigger's view there; the flow too.
                if seen.t1 < segment.t1 {
                    segment.truncate(seen.t1.max(segment.t0));
                }
                stop
            };
            if stop.is_some() {
                return stop;
            }
        }
        if segment.t1 < self.plant.time() {
            self.plant.rewind_to(segment.t1);
        }
        self.record_trajectory(&segment);
        let v = self.plant.lyapunov();
        self.monitor.check(self.plant.time(), v);
        if v.is_nan() || v > self.divergence {
            return Some(StopReason::Diverged {
                t: self.plant.time(),
                norm: v,
            });
        }
        self.apply_due_impulses(state_delay.is_some());
        None
    }

    /// The step as a plant without dense output shows it: the interpolant through the samples
    /// at its two ends (with `f(x)` at each for Hermite).
    fn sampled(&self, segment: &DenseSegment<N, K>) -> DenseSegment<N> {
        let model = self.plant.model();
        let point = |t: f64| {
            let x = segment.eval(t);
            let mut dx = State::<N>::zeros();
            model.flow(&x, &mut dx);
            etic_model::SamplePoint { t, x, dx: Some(dx) }
        };
        let (from, to) = (point(segment.t0), point(segment.t1));
        DenseSegment::between(&from, &to, self.cfg.sampling.interpolation).0
    }

    /// Checks the events the trigger found in `seen` (the sampled view of `truth`, this step's
    /// dense output) against the true flow: how late or early each was, and how far from the
    /// line the true `V` stood at it.
    fn note_detection_cost(&mut self, truth: &DenseSegment<N, K>, seen: &DenseSegment<N>) {
        let model = self.plant.model();
        let line = self.cfg.line;
        let excess = |t: f64| model.lyapunov(&truth.eval(t)) - line.at(t);
        let cost = &mut self.detection_cost;
        for e in self.events.iter().rev() {
            if e.t_event < seen.t0 || e.t_event > seen.t1 || e.k <= self.checked_up_to {
                break;
            }
            cost.events += 1;
            let miss = (model.lyapunov(&truth.eval(e.t_event)) / line.at(e.t_event) - 1.0).abs();
            cost.max_line_miss = cost.max_line_miss.max(miss);
            if excess(e.t_event) > 0.0 {
                // Really crossed before: where, within this step (at its start if it was above
                // the line all along, the least the lateness can be).
                let crossed = if excess(truth.t0) >= 0.0 {
                    truth.t0
                } else {
                    etic_model::roots::first_crossing(excess, truth.t0, e.t_event)
                };
                cost.late_events += 1;
                cost.max_late = cost.max_late.max(e.t_event - crossed);
            } else if excess(truth.t1) >= 0.0 {
                let crossed = etic_model::roots::first_crossing(excess, e.t_event, truth.t1);
                cost.max_early = cost.max_early.max(crossed - e.t_event);
            } else {
                cost.spurious_events += 1;
            }
        }
        self.checked_up_to = self.events.last().map_or(0, |e| e.k);
    }

    /// The state channel's fault for this step's sample: its delay, `None` when it is dropped.
    /// The sample leaves the plant at its end time; a state delay makes everything the trigger
    /// decides from it later by as much.
    fn deliver_sample(&mut self, segment: &DenseSegment<N, K>) -> Option<f64> {
        // Without state faults (the common case, once per integrator step) no queue is asked.
        let delay = if self.state_faults.has_faults() {
            self.released_samples.clear();
            self.state_faults.offer_into(
                (),
                self.sample_seq,
                segment.t1,
                segment.t1,
                &mut self.released_samples,
            );
            self.fault_log.extend(self.state_faults.take_log());
            self.released_samples.first().map(|r| r.at - segment.t1)?
        } else {
            0.0
        };
        if let Some((k, t)) = self.pending_rearm.take() {
            self.trigger.impulse_applied(k, t);
        }
        Some(delay)
    }

    /// Every event the trigger finds in `segment`, each snapshot sent through the snapshot and
    /// impulse channels into the actuator's buffer; the segment is cut at the first impulse
    /// that lands inside it. `Some` when the run stops (Zeno, too many events). The segment is
    /// the integrator's (`M = K`) or its sampled view (DOPRI5's five coefficients).
    fn inspect<const M: usize>(
        &mut self,
        segment: &mut DenseSegment<N, M>,
        state_delay: f64,
    ) -> Option<StopReason> {
        let cfg = self.cfg;
        let model = self.plant.model();
        while let Some(hit) = self.trigger.inspect(segment, |x| model.lyapunov(x)) {
            let k = self.trigger.detections();
            let norm_at_event = model.lyapunov(&hit.x);
            if let Some(prev) = self.events.last() {
                let gap = hit.t - prev.t_event;
                self.min_gap = Some(self.min_gap.map_or(gap, |g: f64| g.min(gap)));
                self.burst = if gap < SAME_INSTANT {
                    self.burst + 1
                } else {
                    0
                };
                if self.burst >= ZENO_BURST {
                    return Some(StopReason::Zeno { t: hit.t });
                }
            }
            self.monitor.check(hit.t, norm_at_event);
            if self.events.len() >= cfg.max_events {
                return Some(StopReason::TooManyEvents {
                    t: hit.t,
                    events: self.events.len(),
                });
            }
            self.events.push(EventRecord {
                k,
                t_event: hit.t,
                t_impulse: None,
                norm_at_event,
                norm_before_impulse: None,
                norm_after_impulse: None,
                real_delay: None,
            });
            // The schedule's impulse never fired: the trigger waits for it as for a lost one.
            let Some(due) = self.schedule.fire_at(k, hit.t, cfg.tau) else {
                continue;
            };
            // The snapshot leaves the trigger once it has seen the sample; the actuator fires
            // each copy that arrives at t_k + tau, or on arrival if that is later; the impulse
            // then travels to the plant. Held copies leave behind the next message.
            let snapshot = Snapshot {
                k,
                t_event: hit.t,
                fire_at: due,
                u: model.impulse(hit.t, &hit.x),
            };
            let arrivals = self
                .snapshot_faults
                .offer(snapshot, k, hit.t, hit.t + state_delay);
            self.fault_log.extend(self.snapshot_faults.take_log());
            for arrival in arrivals {
                let s = arrival.value;
                let fired = s.fire_at.max(arrival.at);
                let delivered = self.impulse_faults.offer(s, s.k, s.t_event, fired);
                self.fault_log.extend(self.impulse_faults.take_log());
                for impulse in delivered {
                    self.buffer.push(Snapshot {
                        fire_at: impulse.at,
                        ..impulse.value
                    });
                }
            }
            // An impulse lands inside this step: the flow after it is not this step's any more.
            if let Some(next) = self.buffer.next_fire_time() {
                if next < segment.t1 {
                    segment.truncate(next.max(segment.t0));
                }
            }
        }
        None
    }

    /// The step's points of the trajectory, while the recording has room.
    fn record_trajectory(&mut self, segment: &DenseSegment<N, K>) {
        let cfg = self.cfg;
        if cfg.record_trajectory && self.trajectory.len() >= cfg.max_trajectory_points {
            self.truncated_at.get_or_insert(segment.t0);
        }
        if cfg.record_trajectory && self.truncated_at.is_none() {
            let model = self.plant.model();
            for i in 1..=TRAJECTORY_POINTS_PER_STEP {
                let t = segment.t0
                    + (segment.t1 - segment.t0) * i as f64 / TRAJECTORY_POINTS_PER_STEP as f64;
                self.trajectory
                    .push(TrajectoryPoint::new(model, t, &segment.eval(t)));
            }
        }
    }

    /// Applies every impulse due by now and records it with its event; the trigger re-arms now
    /// if it saw this step's sample, else with the next sample it sees.
    fn apply_due_impulses(&mut self, sample_delivered: bool) {
        while let Some(due) = self.buffer.pop_due(self.plant.time()) {
            let applied = self.plant.apply_impulse(&due.u);
            if sample_delivered {
                self.trigger.impulse_applied(due.k, applied.t);
            } else {
                self.pending_rearm = Some((due.k, applied.t));
            }
            let model = self.plant.model();
            let (before, after) = (
                model.lyapunov(&applied.before),
                model.lyapunov(&applied.after),
            );
            let record = &mut self.events[(due.k - 1) as usize];
            // A duplicated impulse jumps twice; the record keeps the first.
            if record.t_impulse.is_none() {
                record.t_impulse = Some(applied.t);
                record.real_delay = Some(applied.t - record.t_event);
                record.norm_before_impulse = Some(before);
                record.norm_after_impulse = Some(after);
            }
            self.monitor.check(applied.t, after);
            self.monitor.decay.impulse_at(applied.t);
            if self.cfg.record_trajectory && self.truncated_at.is_none() {
                self.trajectory
                    .push(TrajectoryPoint::new(model, applied.t, &applied.after));
            }
        }
    }

    /// What the run did, once it stopped for `stop`.
    fn finish(self, stop: StopReason) -> LoopOutcome {
        LoopOutcome {
            impulses: self.plant.impulses_applied(),
            final_norm: self.plant.lyapunov(),
            final_time: self.plant.time(),
            min_inter_event: self.min_gap,
            envelope: self.monitor.peak,
            half_peaks: self.monitor.half_peaks,
            decay: self.monitor.decay.rate(),
            stop,
            integrator: self.plant.stats(),
            trigger_samples: self.trigger.samples_examined(),
            trigger_root_samples: self.trigger.root_samples_examined(),
            missed_impulses: self.trigger.missed_impulses(),
            max_pending: self.buffer.max_pending(),
            trajectory: self.trajectory,
            events: self.events,
            faults: self.fault_log,
            trajectory_truncated_at: self.truncated_at,
            detection_cost: (self.cfg.sampling.interpolation != etic_model::Interpolation::Dense)
                .then_some(self.detection_cost),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use etic_model::theory::{analyse, RunParameters};
    use etic_model::PaperExample;

    fn x0() -> State<3> {
        State::<3>::new(0.1, 0.2, -0.1)
    }

    fn config(trigger: TriggerKind, tau: f64, delta: f64, horizon: f64) -> LoopConfig {
        let line = ThresholdLine { a: 0.294, b: 0.1 };
        let plant = PaperExample::new();
        let analysis = analyse(
            &plant.constants(),
            &RunParameters {
                trigger,
                line,
                tau,
                delta,
                period: 0.0,
                v0: plant.lyapunov(&x0()),
            },
        );
        LoopConfig {
            trigger,
            line,
            tau,
            delta,
            period: 0.0,
            horizon,
            tolerances: Tolerances::default(),
            method: Method::default(),
            envelope_factor: analysis.envelope_factor,
            record_trajectory: false,
            faults: FaultPlan::default(),
            impulse_deadline: Trigger::default_impulse_deadline(tau, analysis.tau_max),
            max_events: MAX_EVENTS,
            max_trajectory_points: MAX_TRAJECTORY_POINTS,
            max_steps: u64::MAX,
            sampling: Sampling::DENSE,
        }
    }

    #[test]
    fn a_loop_firing_past_the_event_cap_stops_there_and_recording_stops_at_its_cap() {
        let mut cfg = config(TriggerKind::Tt, 0.05, 0.0, 10.0);
        cfg.period = 0.06;
        cfg.max_events = 50;
        cfg.record_trajectory = true;
        cfg.max_trajectory_points = 100;
        let out = run_loop(PaperExample::new(), x0(), &cfg);
        assert!(
            matches!(out.stop, StopReason::TooManyEvents { events: 50, .. }),
            "{:?}",
            out.stop
        );
        assert_eq!(out.events.len(), 50);
        assert!(!out.stable());
        let cut = out.trajectory_truncated_at.expect("recording stopped");
        assert!(cut > 0.0 && cut < out.final_time, "{cut}");
        // The last step's points and an impulse's pair may land past the cap, no more.
        assert!(out.trajectory.len() <= 100 + TRAJECTORY_POINTS_PER_STEP + 2);
    }

    #[test]
    fn a_loop_out_of_steps_stops_there_and_says_nothing_of_its_trend() {
        let mut cfg = config(TriggerKind::Etm1, 0.05, 0.0, 10.0);
        let whole = run_loop(PaperExample::new(), x0(), &cfg);
        assert_eq!(whole.stop, StopReason::Horizon);
        cfg.max_steps = whole.integrator.steps / 2;
        let cut = run_loop(PaperExample::new(), x0(), &cfg);
        assert_eq!(
            cut.stop,
            StopReason::StepBudget {
                t: cut.final_time,
                steps: cfg.max_steps
            }
        );
        assert!(cut.final_time > 0.0 && cut.final_time < 10.0);
        assert_eq!(cut.integrator.steps, cfg.max_steps);
        assert_eq!(cut.stability(), DecayVerdict::Undecided);
        assert!(!cut.stable());
    }

    /// The real loop's trigger sends a reordered snapshot right behind the next one, and the
    /// actuator fires it then (its `t_k + tau` long past): the virtual-time loop, through the same
    /// release queue, must do the same, not hold it until the next impulse.
    #[test]
    fn a_reordered_snapshot_fires_when_the_next_one_arrives() {
        let mut cfg = config(TriggerKind::Etm1, 0.05, 0.0, 20.0);
        cfg.faults = FaultPlan::parse(&["snapshot:reorder=0.3,seed=6".to_string()]).unwrap();
        let out = run_loop(PaperExample::new(), x0(), &cfg);
        let reordered: Vec<u64> = out
            .faults
            .iter()
            .filter(|r| r.channel == Channel::Snapshot && r.decision.reordered)
            .map(|r| r.message)
            .collect();
        let event = |k: u64| out.events.iter().find(|e| e.k == k);
        let mut checked = 0;
        for &k in &reordered {
            let (Some(held), Some(next)) = (event(k), event(k + 1)) else {
                continue;
            };
            if reordered.contains(&(k + 1)) {
                continue; // both held: they leave behind a later one
            }
            let fired = held
                .t_impulse
                .expect("the held snapshot's impulse is applied");
            let expected = (held.t_event + cfg.tau).max(next.t_event);
            assert!(
                (fired - expected).abs() < 1e-9,
                "k {k}: {fired} vs {expected}"
            );
            checked += 1;
        }
        assert!(
            checked >= 3,
            "only {checked} reordered snapshots checked of {reordered:?}"
        );
    }

    #[test]
    fn etm1_example_is_stable_zeno_free_and_inside_the_envelope() {
        let cfg = config(TriggerKind::Etm1, 0.05, 0.0, 10.0);
        let out = run_loop(PaperExample::new(), x0(), &cfg);
        assert_eq!(out.stop, StopReason::Horizon);
        assert!(out.events.len() > 10, "{} events", out.events.len());
        assert!(out.min_inter_event.unwrap() >= 0.0629474432 - 1e-9);
        assert!(out.envelope_ok(cfg.envelope_factor), "{:?}", out.envelope);
        assert!(out.stable());
        for e in &out.events {
            // Each event sits on the line (exact crossing) and each impulse brings V below it.
            assert!(
                (e.norm_at_event / cfg.line.at(e.t_event) - 1.0).abs() < 1e-9,
                "{e:?}"
            );
            if let Some(t) = e.t_impulse {
                assert!((t - e.t_event - 0.05).abs() < 1e-12);
                assert!(e.norm_after_impulse.unwrap() < cfg.line.at(t));
            }
        }
    }

    #[test]
    fn periodic_events_lie_on_their_grids() {
        for kind in [TriggerKind::Etm2, TriggerKind::Etm3] {
            let cfg = config(kind, 0.04, 0.015, 10.0);
            let out = run_loop(PaperExample::new(), x0(), &cfg);
            assert_eq!(out.stop, StopReason::Horizon);
            assert!(out.stable(), "{kind:?}");
            let first = out.events[0].t_event / 0.015;
            assert!((first - first.round()).abs() < 1e-9);
            for pair in out.events.windows(2) {
                let origin = match kind {
                    TriggerKind::Etm2 => 0.0,
                    _ => pair[0].t_impulse.unwrap(),
                };
                let j = (pair[1].t_event - origin) / 0.015;
                assert!((j - j.round()).abs() < 1e-6, "{kind:?} {pair:?}");
                assert!(pair[1].t_event - pair[0].t_event >= 0.015 - 1e-12);
            }
        }
    }

    #[test]
    fn runs_are_bitwise_deterministic() {
        let cfg = config(TriggerKind::Etm1, 0.05, 0.0, 5.0);
        let a = run_loop(PaperExample::new(), x0(), &cfg);
        let b = run_loop(PaperExample::new(), x0(), &cfg);
        assert_eq!(a, b);
    }

    #[test]
    fn tighter_tolerances_converge_on_the_first_events() {
        let mut loose = config(TriggerKind::Etm1, 0.05, 0.0, 10.0);
        loose.tolerances = Tolerances {
            rtol: 1e-9,
            atol: 1e-12,
        };
        let mut tight = loose;
        tight.tolerances = Tolerances {
            rtol: 1e-12,
            atol: 1e-14,
        };
        let a = run_loop(PaperExample::new(), x0(), &loose);
        let b = run_loop(PaperExample::new(), x0(), &tight);
        assert!(a.events.len() >= 5);
        for (ea, eb) in a.events.iter().zip(&b.events).take(5) {
            assert!((ea.t_event - eb.t_event).abs() < 1e-6, "{ea:?} vs {eb:?}");
        }
    }

    #[test]
    fn zero_delay_still_works() {
        let cfg = config(TriggerKind::Etm1, 0.0, 0.0, 5.0);
        let out = run_loop(PaperExample::new(), x0(), &cfg);
        assert_eq!(out.stop, StopReason::Horizon);
        for e in &out.events {
            assert_eq!(e.t_impulse, Some(e.t_event));
        }
    }

    #[test]
    fn a_delay_far_beyond_the_bound_destabilises_the_loop() {
        let cfg = config(TriggerKind::Etm1, 0.5, 0.0, 10.0);
        let out = run_loop(PaperExample::new(), x0(), &cfg);
        assert!(!out.stable(), "{:?}", out.stop);
    }

    #[test]
    fn time_triggered_fires_on_schedule_with_several_snapshots_pending() {
        // A horizon short enough to end before this loop diverges (it does, see the next test).
        let mut cfg = config(TriggerKind::Tt, 0.05, 0.0, 0.5);
        cfg.period = 0.0135639768;
        let out = run_loop(PaperExample::new(), x0(), &cfg);
        assert_eq!(out.stop, StopReason::Horizon);
        let expected = ((0.5 - 0.05) / cfg.period).floor() as u64;
        assert_eq!(out.impulses, expected);
        assert_eq!(out.max_pending, 4);
    }

    #[test]
    fn time_triggered_loop_is_stable_only_with_one_impulse_per_delay_window() {
        // Each impulse subtracts a stale copy of the state; with several in flight they overshoot.
        let mut cfg = config(TriggerKind::Tt, 0.05, 0.0, 10.0);
        cfg.period = 0.0135639768;
        let fast = run_loop(PaperExample::new(), x0(), &cfg);
        assert!(
            matches!(fast.stop, StopReason::Diverged { .. }),
            "{:?}",
            fast.stop
        );
        cfg.period = 0.06;
        let slow = run_loop(PaperExample::new(), x0(), &cfg);
        assert!(slow.stable());
    }

    #[test]
    fn a_stop_reason_reads_as_a_sentence_not_a_debug_dump() {
        let stop = StopReason::IntegratorFailed {
            t: 0.0,
            message: "step size underflow".into(),
        };
        assert_eq!(
            stop.to_string(),
            "the integrator failed at t = 0.0000: step size underflow"
        );
        assert!(!StopReason::Zeno { t: 1.0 }.to_string().contains('{'));
    }
}

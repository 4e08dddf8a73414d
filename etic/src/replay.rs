//! The sim-vs-real certificate: a recorded run re-simulated in virtual time with the event times
//! and delays it really had (each impulse applied at the model time the real plant applied it),
//! then compared event by event (`x(t_k)` the trigger snapshotted), jump by jump (the state after
//! each impulse) and sample by sample along the whole trajectory.
//!
//! Real and replay agree when every compared component differs by at most
//! `TOLERANCE_FACTOR * (atol * a e^{-bt} / a + rtol * max_i |x_i|)`: the error per step the
//! integrators of both are held to (the absolute tolerance scaled with the threshold line, as both
//! scale it), times a factor for the steps and jumps the error accumulates over: an impulse
//! cancels most of the state and little of its error, so the error relative to the state grows
//! jump by jump. Measured on the paper's example over 750 model s at 100x: 1208 events, the worst
//! sample at 0.02 of this tolerance (1.8e-11 at most in absolute terms); with `--replicas 2`, 1188
//! events of which one impulse 0.397 model s late, at 0.18 (a difference of 1e-7 of the state at
//! t = 639, after a thousand jumps). The two integrate the same flow with
//! different steps (the plant cuts its steps at the sample interval and where impulses arrive, the
//! replay where they are due), so they differ by what the tolerances allow, and by no more.

use etic_model::{DenseSegment, Plant, State};
use etic_record::json::{ImpulseJson, SnapshotJson, StateJson};
use etic_record::read::RecordedRun;
use etic_spec::scenario::Scenario;
use serde::Serialize;
use std::collections::HashMap;

/// How many per-step errors real and replay may differ by (see the module's documentation).
pub const TOLERANCE_FACTOR: f64 = 1e4;

/// A recorded event, as the replay uses it.
#[derive(Debug, Clone, PartialEq)]
pub struct RealEvent {
    /// Event number.
    pub k: u64,
    /// `t_k`.
    pub t_event: f64,
    /// When the real plant applied its impulse (`None`: never).
    pub t_impulse: Option<f64>,
    /// `x(t_k)` as the trigger snapshotted it (`None` when no snapshot was recorded).
    pub x: Option<Vec<f64>>,
}

/// The real run as the recording has it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RealRun {
    /// Its events, by number.
    pub events: Vec<RealEvent>,
    /// The plant's samples (replica 0), in order.
    pub samples: Vec<StateJson>,
    /// The triggers' snapshots of events (end markers left out), in order.
    pub snapshots: Vec<SnapshotJson>,
    /// The actuators' impulses and announcements (end markers left out), in order.
    pub impulses: Vec<ImpulseJson>,
}

impl RealRun {
    /// The events (from the run's `/events` records, with `x(t_k)` from the first snapshot of
    /// each) and the plant's samples of a recording; `None` without event records (a run killed
    /// before it could write them).
    pub fn of(recorded: &RecordedRun) -> Option<Self> {
        let mut snapshots: HashMap<u64, &SnapshotJson> = HashMap::new();
        for s in recorded.snapshots.iter().filter(|s| !s.end) {
            snapshots.entry(s.k).or_insert(s);
        }
        let report_events = recorded
            .report
            .as_ref()
            .and_then(|r| r["events"].as_array())
            .map(Vec::len);
        if recorded.events.is_empty() && report_events != Some(0) {
            return None;
        }
        let mut events: Vec<RealEvent> = recorded
            .events
            .iter()
            .filter_map(|e| {
                let k = e["k"].as_u64()?;
                Some(RealEvent {
                    k,
                    t_event: e["t_event"].as_f64()?,
                    t_impulse: e["t_impulse"].as_f64(),
                    x: snapshots.get(&k).map(|s| s.x.clone()),
                })
            })
            .collect();
        events.sort_by_key(|e| e.k);
        let samples = recorded
            .states
            .iter()
            .filter(|s| s.replica == 0)
            .cloned()
            .collect();
        Some(Self {
            events,
            samples,
            snapshots: recorded
                .snapshots
                .iter()
                .filter(|s| !s.end)
                .cloned()
                .collect(),
            impulses: recorded
                .impulses
                .iter()
                .filter(|i| !i.end)
                .cloned()
                .collect(),
        })
    }

    /// The events as a run numbers them: 1 to n in the order of their times, each time finite
    /// and each impulse after its event (what `--delays-from` relies on, and the replay).
    pub fn check_events(&self) -> Result<(), String> {
        let mut previous = f64::NEG_INFINITY;
        for (i, e) in self.events.iter().enumerate() {
            if e.k != i as u64 + 1 {
                return Err(format!(
                    "its event records skip or repeat a number: by number, record {} of {} is \
                     event {}, expected each of 1 to {} once (event numbers were changed or \
                     records lost)",
                    i + 1,
                    self.events.len(),
                    e.k,
                    self.events.len()
                ));
            }
            let impulse_ok = e.t_impulse.is_none_or(|t| t.is_finite() && t >= e.t_event);
            if !e.t_event.is_finite() || e.t_event < previous || !impulse_ok {
                return Err(format!(
                    "event {} has t_event = {} and t_impulse = {}: expected finite times, \
                     events in time order and each impulse at or after its event",
                    e.k,
                    shown(e.t_event),
                    e.t_impulse.map_or("none".into(), shown)
                ));
            }
            previous = e.t_event;
        }
        Ok(())
    }

    /// The recording against the spec it holds: every message of the plant's dimension, every
    /// model time within the run, every snapshot and impulse due `tau` after its event and at
    /// the time its event has. A doctored file is refused here, before any comparison.
    pub fn check_against(&self, scenario: &Scenario) -> Result<(), String> {
        self.check_events()?;
        if self.samples.is_empty() {
            return Err(
                "it holds no state samples of the plant (/state): nothing to compare \
                        the replay with"
                    .into(),
            );
        }
        let n = scenario.x0.len();
        let within = |t: f64| t.is_finite() && t >= 0.0 && t <= scenario.horizon * (1.0 + 1e-12);
        for (i, s) in self.samples.iter().enumerate() {
            let rows_ok = s.coefficients.iter().all(|c| c.len() == n);
            let dx_ok = s.dx.is_empty() || s.dx.len() == n;
            if s.x.len() != n || !rows_ok || !dx_ok {
                return Err(dimension_error("/state", i, s.x.len().max(s.dx.len()), n));
            }
            if !within(s.t) || !within(s.t0) || s.t0 > s.t {
                return Err(format!(
                    "sample {} on /state is at t = {} from t0 = {}: expected 0 <= t0 <= t <= \
                     {} (the recorded spec's horizon)",
                    s.seq,
                    shown(s.t),
                    shown(s.t0),
                    scenario.horizon
                ));
            }
        }
        let event_at: HashMap<u64, f64> = self.events.iter().map(|e| (e.k, e.t_event)).collect();
        let timed = |topic: &str, i: usize, k: u64, t_event: f64, fire_at: f64| {
            let known = event_at.get(&k).is_none_or(|&t| same_time(t, t_event));
            if !known {
                return Err(format!(
                    "message {i} on {topic} is of event {k} at t = {}, but the event records \
                     have event {k} at t = {}",
                    shown(t_event),
                    shown(event_at[&k])
                ));
            }
            if !same_time(fire_at - t_event, scenario.tau) {
                return Err(format!(
                    "message {i} on {topic}: event {k} at t = {} is due at {}, {} after it, but \
                     the recorded spec's tau is {}",
                    shown(t_event),
                    shown(fire_at),
                    shown(fire_at - t_event),
                    scenario.tau
                ));
            }
            Ok(())
        };
        for (i, s) in self.snapshots.iter().enumerate() {
            if s.x.len() != n || s.u.len() != n {
                return Err(dimension_error("/snapshot", i, s.x.len().max(s.u.len()), n));
            }
            timed("/snapshot", i, s.k, s.t, s.fire_at)?;
        }
        for (i, m) in self.impulses.iter().enumerate() {
            if m.u.len() != n {
                return Err(dimension_error("/impulse", i, m.u.len(), n));
            }
            timed("/impulse", i, m.k, m.t_event, m.t)?;
        }
        Ok(())
    }
}

/// A model time or value in a message: 10 significant digits at most, never 300.
fn shown(x: f64) -> String {
    if x != 0.0 && x.is_finite() && !(1e-4..1e6).contains(&x.abs()) {
        return format!("{x:.6e}");
    }
    let fixed = format!("{x:.10}");
    let trimmed = fixed.trim_end_matches('0').trim_end_matches('.');
    trimmed.to_string()
}

/// Two model times that are one (a difference of rounding, in the sum `t_k + tau`).
fn same_time(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1.0)
}

fn dimension_error(topic: &str, index: usize, found: usize, n: usize) -> String {
    format!(
        "message {index} on {topic} has vectors of {found} components, but the recorded spec's \
         plant has {n}"
    )
}

/// The largest difference found in one kind of comparison.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Worst {
    /// Comparisons made.
    pub compared: u64,
    /// The largest difference of one component.
    pub max_difference: f64,
    /// The largest difference over its tolerance (at most 1 when they agree).
    pub max_over_tolerance: f64,
    /// Model time of the largest difference over tolerance.
    pub at: Option<f64>,
}

impl Worst {
    fn add(&mut self, t: f64, difference: f64, tolerance: f64) {
        self.compared += 1;
        self.max_difference = self.max_difference.max(difference);
        let ratio = difference / tolerance;
        if ratio > self.max_over_tolerance || ratio.is_nan() {
            self.max_over_tolerance = ratio;
            self.at = Some(t);
        }
    }
}

/// The first place real and replay part.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Disagreement {
    /// `event`, `impulse`, `sample` or `events` (a count that differs).
    pub what: &'static str,
    /// The event or impulse number, or the sample's sequence number.
    pub number: u64,
    /// Model time.
    pub t: f64,
    /// What the real run had.
    pub real: Vec<f64>,
    /// What the replay had.
    pub replayed: Vec<f64>,
    /// The component that differs most, and by how much.
    pub component: usize,
    /// Its difference.
    pub difference: f64,
    /// Its tolerance.
    pub tolerance: f64,
}

impl std::fmt::Display for Disagreement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let vector = |v: &[f64]| {
            let parts: Vec<String> = v.iter().map(|x| format!("{x:.9}")).collect();
            format!("({})", parts.join(", "))
        };
        match self.what {
            "integrator" => write!(f, "t = {:.6}: the replay's integrator failed", self.t),
            "events" => write!(
                f,
                "event {} at t = {:.6}: the {} run has it, the other does not",
                self.number,
                self.t,
                if self.real.is_empty() {
                    "replayed"
                } else {
                    "real"
                }
            ),
            what => write!(
                f,
                "{what} {} at t = {:.6}: real {} against replayed {}: component {} differs by {:.3e}, \
                 more than the tolerance {:.3e}",
                self.number,
                self.t,
                vector(&self.real),
                vector(&self.replayed),
                self.component,
                self.difference,
                self.tolerance
            ),
        }
    }
}

/// What the replay found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayOutcome {
    /// Events in the real run and in the replay.
    pub events: [u64; 2],
    /// `V(x(t_k)) / (a e^{-b t_k})` of the replay's state at the real event times, lowest and
    /// highest: 1 for ETM1's crossings, at least 1 for the periodic triggers' samples.
    pub event_norm_over_line: [f64; 2],
    /// `x(t_k)` snapshotted against the replay's.
    pub event_states: Worst,
    /// The recorded controls (each snapshot's and impulse's `u_k`) against the model's control
    /// of the snapshotted `x(t_k)`.
    pub controls: Worst,
    /// The state after each jump against the replay's.
    pub jumps: Worst,
    /// Every sample of the plant against the replay's flow.
    pub samples: Worst,
    /// The largest difference of `V` (`||x||`, or `sqrt(x' P x)`) over all samples.
    pub max_norm_difference: f64,
    /// The largest difference per component over all samples.
    pub max_component_difference: Vec<f64>,
    /// The tolerance factor applied.
    pub tolerance_factor: f64,
    /// The first disagreement in model time, if any.
    pub first_disagreement: Option<Disagreement>,
    /// Real and replay agree within tolerance everywhere.
    pub agree: bool,
    /// Points for the figure: `(t, V real, V replayed)` per sample.
    #[serde(skip)]
    pub norms: Vec<[f64; 3]>,
}

/// What the replay did: its flow step by step, its state at each event, and each jump.
struct Replayed<const N: usize> {
    segments: Vec<DenseSegment<N>>,
    events: Vec<(u64, f64, State<N>)>,
    jumps: HashMap<u64, (f64, State<N>)>,
    /// `V(x(t_k)) / (a e^{-b t_k})` at each event, lowest and highest.
    norm_over_line: [f64; 2],
    /// Where the integrator failed, if it did.
    failed_at: Option<(f64, String)>,
}

impl<const N: usize> Replayed<N> {
    /// The replay's state at `t` on the flow (before a jump at `t`).
    fn flow_at(&self, t: f64) -> Option<State<N>> {
        let i = self.segments.partition_point(|s| s.t1 < t);
        let s = self.segments.get(i)?;
        (s.t0 <= t + 1e-12).then(|| s.eval(t))
    }
}

/// A moment the replay stops at: an event of the real run, or the real plant's jump.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Stop {
    /// Event `k`: the replay takes its own `x(t_k)` and computes `g` of it.
    Event(u64),
    /// Event `k`'s impulse, applied where the real plant applied it.
    Impulse(u64),
}

/// Replays `real` under `scenario` (the recording's own) and compares. The replay does not
/// detect events itself: at each real event time it takes its own state and control, and applies
/// the impulse at the model time the real plant did, so what is compared is the flow and the
/// jumps the real loop computed, not where two event detectors place a crossing (a crossing the
/// flow meets at a shallow angle moves by far more than the state's error).
///
/// `real` is checked against `scenario` first ([`RealRun::check_against`]): a recording that
/// contradicts its spec or itself is refused, with what is wrong.
pub fn replay(scenario: &Scenario, real: &RealRun) -> Result<ReplayOutcome, String> {
    real.check_against(scenario)?;
    Ok(etic_model::with_plant!(&scenario.plant, |plant, N| {
        let new_verdicts = || Verdicts {
            scenario,
            disagreements: Vec::new(),
        };
        let mut control_verdicts = new_verdicts();
        let controls = compare_controls::<_, N>(&plant, real, &mut control_verdicts);
        let replayed = replay_flow::<_, N>(plant, scenario, real);
        compare(
            real,
            &replayed,
            (controls, control_verdicts),
            new_verdicts(),
        )
    }))
}

fn replay_flow<P: etic_model::Plant<N>, const N: usize>(
    model: P,
    scenario: &Scenario,
    real: &RealRun,
) -> Replayed<N> {
    let mut stops: Vec<(f64, Stop)> = Vec::new();
    for e in real.events.iter().filter(|e| e.t_event <= scenario.horizon) {
        stops.push((e.t_event, Stop::Event(e.k)));
        if let Some(t) = e.t_impulse.filter(|t| *t <= scenario.horizon) {
            stops.push((t, Stop::Impulse(e.k)));
        }
    }
    // In time order. At one instant, by event number, then an event before its own impulse: an
    // impulse that lands where the next event is found comes first (that event is found in the
    // jump's sample: the state after it is still above the line), and with tau = 0 an event
    // comes before its own impulse.
    let order = |stop: &Stop| match *stop {
        Stop::Event(k) => (k, 0),
        Stop::Impulse(k) => (k, 1),
    };
    stops.sort_by(|a, b| a.0.total_cmp(&b.0).then(order(&a.1).cmp(&order(&b.1))));
    stops.push((scenario.horizon, Stop::Event(0)));
    let line = scenario.line;
    let mut plant =
        etic_plant::PlantSimulator::new(model, scenario.x0_state::<N>(), scenario.tolerances);
    let mut replayed = Replayed {
        segments: Vec::new(),
        events: Vec::new(),
        jumps: HashMap::new(),
        norm_over_line: [f64::INFINITY, f64::NEG_INFINITY],
        failed_at: None,
    };
    let mut controls: HashMap<u64, State<N>> = HashMap::new();
    for (t, stop) in stops {
        while plant.time() < t {
            // The integrators of the loop scale the absolute tolerance with the threshold line.
            plant.set_atol_scale(line.at(plant.time()) / line.a);
            match plant.advance_toward(t) {
                Ok(segment) => replayed.segments.push(segment),
                Err(e) => {
                    replayed.failed_at = Some((plant.time(), e.to_string()));
                    return replayed;
                }
            }
        }
        match stop {
            Stop::Event(0) => {}
            Stop::Event(k) => {
                let x = *plant.state();
                let ratio = plant.model().lyapunov(&x) / line.at(t);
                replayed.norm_over_line[0] = replayed.norm_over_line[0].min(ratio);
                replayed.norm_over_line[1] = replayed.norm_over_line[1].max(ratio);
                controls.insert(k, plant.model().impulse(t, &x));
                replayed.events.push((k, t, x));
            }
            Stop::Impulse(k) => {
                if let Some(u) = controls.get(&k) {
                    let applied = plant.apply_impulse(u);
                    replayed
                        .jumps
                        .entry(k)
                        .or_insert((applied.t, applied.after));
                }
            }
        }
    }
    replayed
}

/// Per-component tolerance at `t` for state `x`.
fn tolerance(scenario: &Scenario, t: f64, x: &[f64]) -> f64 {
    let tol = scenario.tolerances;
    let scale = scenario.line.at(t) / scenario.line.a;
    let largest = x.iter().fold(0.0, |m: f64, c| m.max(c.abs()));
    TOLERANCE_FACTOR * (tol.atol * scale + tol.rtol * largest)
}

/// The component that differs most over its tolerance: `(index, difference, tolerance)`.
fn worst_component(
    scenario: &Scenario,
    t: f64,
    real: &[f64],
    replayed: &[f64],
) -> (usize, f64, f64) {
    let tol = tolerance(scenario, t, real);
    let mut worst = (0, 0.0, tol);
    for (i, (&a, &b)) in real.iter().zip(replayed).enumerate() {
        let difference = (a - b).abs();
        if difference / tol > worst.1 / worst.2 || difference.is_nan() {
            worst = (i, difference, tol);
        }
    }
    worst
}

/// The comparisons made so far: where real and replay parted.
struct Verdicts<'a> {
    scenario: &'a Scenario,
    disagreements: Vec<Disagreement>,
}

impl Verdicts<'_> {
    /// Compares `real` with `replayed` (the `what` numbered `number` at `t`) into `worst`.
    fn check(
        &mut self,
        what: &'static str,
        number: u64,
        t: f64,
        real: &[f64],
        replayed: &[f64],
        worst: &mut Worst,
    ) {
        let (component, difference, tol) = worst_component(self.scenario, t, real, replayed);
        worst.add(t, difference, tol);
        if difference > tol || difference.is_nan() || real.len() != replayed.len() {
            self.disagreements.push(Disagreement {
                what,
                number,
                t,
                real: real.to_vec(),
                replayed: replayed.to_vec(),
                component,
                difference,
                tolerance: tol,
            });
        }
    }
}

/// The recorded controls, each snapshot's `u_k` and each impulse's, against the control the
/// model computes of the snapshotted `x(t_k)`: the same function of the same state, so they
/// differ by rounding at most.
fn compare_controls<P: Plant<N>, const N: usize>(
    model: &P,
    real: &RealRun,
    verdicts: &mut Verdicts<'_>,
) -> Worst {
    let mut controls = Worst::default();
    let mut computed: HashMap<u64, (f64, State<N>)> = HashMap::new();
    for s in real.snapshots.iter().filter(|s| s.x.len() == N) {
        let u = model.impulse(s.t, &State::<N>::from_column_slice(&s.x));
        computed.entry(s.k).or_insert((s.t, u));
        verdicts.check("control", s.k, s.t, &s.u, u.as_slice(), &mut controls);
    }
    // An announcement carries no control.
    for m in real.impulses.iter().filter(|m| !m.announce) {
        if let Some((t, u)) = computed.get(&m.k) {
            verdicts.check("control", m.k, *t, &m.u, u.as_slice(), &mut controls);
        }
    }
    controls
}

fn compare<const N: usize>(
    real: &RealRun,
    watched: &Replayed<N>,
    (controls, control_verdicts): (Worst, Verdicts<'_>),
    mut verdicts: Verdicts<'_>,
) -> ReplayOutcome {
    let event_states = compare_event_states(real, watched, &mut verdicts);
    note_unmatched_events(real, watched, &mut verdicts);
    let states = compare_samples(real, watched, &mut verdicts);
    if let Some((t, message)) = &watched.failed_at {
        verdicts.disagreements.push(Disagreement {
            what: "integrator",
            number: 0,
            t: *t,
            real: Vec::new(),
            replayed: Vec::new(),
            component: 0,
            difference: f64::INFINITY,
            tolerance: 0.0,
        });
        etic_common::eprintln_whole!("etic: the replay's integrator failed at t = {t}: {message}");
    }
    // After the states: at one instant, a snapshotted state that differs is named before the
    // control computed of it (the first of equals wins).
    verdicts
        .disagreements
        .extend(control_verdicts.disagreements);
    let first_disagreement = verdicts
        .disagreements
        .into_iter()
        .min_by(|a, b| a.t.total_cmp(&b.t));
    ReplayOutcome {
        events: [real.events.len() as u64, watched.events.len() as u64],
        event_norm_over_line: watched.norm_over_line,
        event_states,
        controls,
        jumps: states.jumps,
        samples: states.samples,
        max_norm_difference: states.max_norm_difference,
        max_component_difference: states.max_component_difference,
        tolerance_factor: TOLERANCE_FACTOR,
        agree: first_disagreement.is_none(),
        first_disagreement,
        norms: states.norms,
    }
}

/// The state each event's snapshot carried against the replay's at that event.
fn compare_event_states<const N: usize>(
    real: &RealRun,
    watched: &Replayed<N>,
    verdicts: &mut Verdicts<'_>,
) -> Worst {
    let mut event_states = Worst::default();
    let replayed: HashMap<u64, &State<N>> =
        watched.events.iter().map(|(k, _, x)| (*k, x)).collect();
    for e in &real.events {
        let (Some(x), Some(snapshot)) = (replayed.get(&e.k), &e.x) else {
            continue;
        };
        let (k, t) = (e.k, e.t_event);
        verdicts.check("event", k, t, snapshot, x.as_slice(), &mut event_states);
    }
    event_states
}

/// An event one side has and the other has not, each a disagreement at its time.
fn note_unmatched_events<const N: usize>(
    real: &RealRun,
    watched: &Replayed<N>,
    verdicts: &mut Verdicts<'_>,
) {
    let replayed_ks: std::collections::HashSet<u64> =
        watched.events.iter().map(|(k, _, _)| *k).collect();
    let real_ks: std::collections::HashSet<u64> = real.events.iter().map(|e| e.k).collect();
    let only_real = real
        .events
        .iter()
        .filter(|e| !replayed_ks.contains(&e.k))
        .map(|e| (e.k, e.t_event, true));
    let only_replayed = watched
        .events
        .iter()
        .filter(|(k, _, _)| !real_ks.contains(k))
        .map(|(k, t, _)| (*k, *t, false));
    let counted: Vec<_> = only_real.chain(only_replayed).collect();
    for (k, t, real_has_it) in counted {
        verdicts.disagreements.push(Disagreement {
            what: "events",
            number: k,
            t,
            real: if real_has_it { vec![t] } else { Vec::new() },
            replayed: if real_has_it { Vec::new() } else { vec![t] },
            component: 0,
            difference: f64::INFINITY,
            tolerance: 0.0,
        });
    }
}

/// How the real plant's samples and jumps compare with the replay's states at their times.
struct SampleComparison {
    jumps: Worst,
    samples: Worst,
    max_norm_difference: f64,
    max_component_difference: Vec<f64>,
    /// `[t, V real, V replayed]` per sample.
    norms: Vec<[f64; 3]>,
}

/// Each real sample against the replay's flow at its time, each jump against the replay's jump.
fn compare_samples<const N: usize>(
    real: &RealRun,
    watched: &Replayed<N>,
    verdicts: &mut Verdicts<'_>,
) -> SampleComparison {
    let mut out = SampleComparison {
        jumps: Worst::default(),
        samples: Worst::default(),
        max_norm_difference: 0.0,
        max_component_difference: vec![0.0; N],
        norms: Vec::with_capacity(real.samples.len()),
    };
    let plant = &verdicts.scenario.plant;
    for s in &real.samples {
        let replayed_state = if s.impulse {
            watched.jumps.get(&s.last_impulse_k).map(|(_, x)| *x)
        } else {
            watched.flow_at(s.t)
        };
        let Some(p) = replayed_state else {
            if s.impulse {
                // A jump the real plant made that the replay has no impulse for.
                verdicts.disagreements.push(Disagreement {
                    what: "impulse",
                    number: s.last_impulse_k,
                    t: s.t,
                    real: s.x.clone(),
                    replayed: Vec::new(),
                    component: 0,
                    difference: f64::INFINITY,
                    tolerance: 0.0,
                });
            }
            continue;
        };
        let p = p.as_slice();
        if s.impulse {
            verdicts.check("impulse", s.last_impulse_k, s.t, &s.x, p, &mut out.jumps);
        } else {
            verdicts.check("sample", s.seq, s.t, &s.x, p, &mut out.samples);
        }
        // The plant's V: ||x||, or a formula plant's sqrt(x' P x).
        let (nr, np) = (plant.lyapunov(&s.x), plant.lyapunov(p));
        out.max_norm_difference = out.max_norm_difference.max((nr - np).abs());
        let components = out.max_component_difference.iter_mut();
        for (m, (a, b)) in components.zip(s.x.iter().zip(p)) {
            *m = f64::max(*m, (a - b).abs());
        }
        out.norms.push([s.t, nr, np]);
    }
    out
}

/// How real and replay are held to agree.
#[derive(Debug, Clone, Serialize)]
pub struct ToleranceRule {
    /// The factor on the per-step tolerance.
    pub factor: f64,
    /// The run's relative tolerance.
    pub rtol: f64,
    /// The run's absolute tolerance (scaled with the threshold line, as the integrators scale it).
    pub atol: f64,
    /// The rule in words.
    pub rule: &'static str,
}

/// The certificate.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayReport {
    /// The recording.
    pub recording: String,
    /// The recorded run's id.
    pub run_id: String,
    /// The recorded run's summary line.
    pub summary: String,
    /// The tolerance applied.
    pub tolerance: ToleranceRule,
    /// What the comparison found.
    #[serde(flatten)]
    pub outcome: ReplayOutcome,
}

//! Whether the plant runs the system it declared: each state sample predicted from the one before
//! it by integrating the declared `f` over the interval between them, and compared. A pure state
//! machine with the wall clock injected; the trigger process feeds it each sample after deciding
//! the sample's event.
//!
//! The certificate is of the `f` the spec declares (formulas, or a built-in model), so a plant
//! that runs another system (a `--plant-cmd` process with a changed coefficient, or one claiming
//! `model = "paper"` and running something else) is not covered by it. The trigger knows `f` for
//! every model, so every plant is checked the same way.
//!
//! Only intervals of pure flow are checked: both samples of the same run of numbers (a gap, from
//! a lost sample or a restarted plant, starts afresh), and no impulse applied in between, which
//! the samples themselves say (the jump's own sample carries `SAMPLE_IMPULSE`, and every sample
//! names the last impulse applied). An interval is predicted with the crate's Dormand-Prince at
//! the scenario's tolerances, and a component differing by more than
//! `DRIFT_SAFETY * (rtol * |x| + atol)` is off (see [`DRIFT_SAFETY`]); [`DRIFT_PERSISTENCE`]
//! checked intervals off in a row are drift, named at the first of them. The wire carries `f64`
//! states as they are, so it adds nothing to the tolerance.
//!
//! The check must never delay event detection: it runs after the sample's event decision, each
//! interval is given at most [`MAX_STEPS_PER_INTERVAL`] integrator steps, and the check as a
//! whole at most [`CHECK_SHARE`] of the wall time since the first sample; intervals past the
//! budget are skipped and counted (a plant that runs another `f` drifts on every interval, so a
//! sampled check still finds it).

use etic_model::{Dopri5, Plant, State, Tolerances};
use serde::{Deserialize, Serialize};

/// How many integration tolerances a received state may differ from its prediction before it is
/// drift. Each accepted Dormand-Prince step keeps its error estimate within one tolerance (the RMS
/// over components, so one component within `sqrt(N) <= 3` of it), the prediction and an
/// integrating plant each take a few steps over an interval, and the estimate is asymptotic,
/// not a bound: 100 leaves room for all of it and for a fixed-step plant at the default sample
/// interval (examples/python/plant.py's RK4 at 5 ms differs from the prediction by at most a few
/// tolerances), while a plant whose `f` differs by a coefficient misses by orders of magnitude
/// more (a change of 0.1 in one entry of the paper's `B` by about 1e5 tolerances per 5 ms step).
pub const DRIFT_SAFETY: f64 = 100.0;

/// How many checked intervals in a row must be off for the plant to be named. A plant that runs
/// another `f` is off on every interval of flow; one that runs the declared `f` with a fixed-step
/// method is off, alone, on an interval where its order drops: one that steps across a kink of
/// `sat`, `abs`, `min` or `max` (seen: examples/python/plant.py's RK4 across `sat`'s kink at
/// `x1 = 1`, once the state had grown past it while impulses came late, off by 250 times the
/// tolerance for that one interval, the next predicted from its state matching again).
pub const DRIFT_PERSISTENCE: u32 = 3;

/// The most integrator steps an interval between two samples is given; one that needs more
/// (a stiff stretch, a state far out) is left unchecked and counted.
pub const MAX_STEPS_PER_INTERVAL: u32 = 64;

/// The share of the wall time since the first sample the check may spend.
pub const CHECK_SHARE: f64 = 0.1;

/// Wall time the check may spend before the share applies, so that the first intervals of a run
/// are checked [ns].
const BUDGET_GRACE_NS: u64 = 2_000_000;

/// One sample as the check needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriftSample<const N: usize> {
    /// Its number.
    pub seq: u64,
    /// Its model time (`t1`).
    pub t: f64,
    /// Its state (`x_end`: after the jump on a sample that carries one).
    pub x: State<N>,
    /// It carries a jump (`SAMPLE_IMPULSE`).
    pub carries_jump: bool,
    /// The number of the last impulse applied (`last_impulse_k`).
    pub last_impulse_k: u64,
}

/// The first sample that drifted from its prediction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantDrift {
    /// Its model time.
    pub t: f64,
    /// The model time of the sample it was predicted from.
    pub t_from: f64,
    /// The largest `|predicted - received|` over its components.
    pub deviation: f64,
    /// The tolerance, `DRIFT_SAFETY * (rtol * |x| + atol)` with `|x|` the larger norm of the two.
    pub tolerance: f64,
    /// The components past the tolerance, from 1 (`x1`).
    pub components: Vec<usize>,
    /// The state the declared `f` gives.
    pub predicted: Vec<f64>,
    /// The state the plant sent.
    pub received: Vec<f64>,
}

impl std::fmt::Display for PlantDrift {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let components: Vec<String> = self.components.iter().map(|i| format!("x{i}")).collect();
        write!(
            f,
            "the plant drifts from its declared f at t = {}: |predicted - received| = {:.3e} in \
             {}, tolerance {:.3e} (predicted from its sample at t = {}): the certificate does \
             not apply to it",
            self.t,
            self.deviation,
            components.join(", "),
            self.tolerance,
            self.t_from
        )
    }
}

/// What the check found over a run.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DriftReport {
    /// Intervals predicted and compared.
    pub checked: u64,
    /// Of those, intervals whose end was off by more than the tolerance, in a run of
    /// [`DRIFT_PERSISTENCE`] or alone.
    pub drifting: u64,
    /// Intervals skipped because an impulse was applied in them.
    pub across_impulses: u64,
    /// Intervals skipped because the numbers had a gap (a lost sample, a restarted plant).
    pub after_gaps: u64,
    /// Intervals skipped to keep the check within its share of the wall time.
    pub over_budget: u64,
    /// Intervals the declared `f` could not be integrated over within
    /// [`MAX_STEPS_PER_INTERVAL`] steps.
    pub not_integrable: u64,
    /// The largest `|predicted - received| / tolerance` of any checked interval (below 1: no
    /// drift).
    pub worst: f64,
    /// The first sample of the first run of [`DRIFT_PERSISTENCE`] checked intervals in a row
    /// that were off (`null`: the plant followed its declared `f`).
    pub first: Option<PlantDrift>,
    /// Wall time the predictions took, all together [ns]: divided by `checked`, the check's
    /// cost per sample.
    pub wall_ns: u64,
    /// The integration tolerances the check used.
    pub rtol: f64,
    /// The absolute one.
    pub atol: f64,
}

/// The last sample taken, to predict the next from.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Previous<const N: usize> {
    seq: u64,
    t: f64,
    x: State<N>,
    last_impulse_k: u64,
}

/// The check's share of the wall time.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Budget {
    since_ns: Option<u64>,
    spent_ns: u64,
}

impl Budget {
    fn allows(&mut self, now_ns: u64) -> bool {
        let since = *self.since_ns.get_or_insert(now_ns);
        let allowed = CHECK_SHARE * now_ns.saturating_sub(since) as f64 + BUDGET_GRACE_NS as f64;
        (self.spent_ns as f64) < allowed
    }
}

/// The drift check of a run: takes each sample in order, with the plant's declared model.
#[derive(Debug, Clone)]
pub struct DriftCheck<const N: usize> {
    tolerances: Tolerances,
    previous: Option<Previous<N>>,
    /// Kept between intervals for its step controller: each interval starts with the step size
    /// the last one found, not with the starting-step heuristic's extra evaluations.
    integrator: Option<Dopri5<N>>,
    budget: Budget,
    /// Checked intervals off in a row, and the first of them.
    streak: (u32, Option<PlantDrift>),
    report: DriftReport,
}

impl<const N: usize> DriftCheck<N> {
    /// A check at the scenario's integration `tolerances`.
    pub fn new(tolerances: Tolerances) -> Self {
        Self {
            tolerances,
            previous: None,
            integrator: None,
            budget: Budget {
                since_ns: None,
                spent_ns: 0,
            },
            streak: (0, None),
            report: DriftReport {
                rtol: tolerances.rtol,
                atol: tolerances.atol,
                ..DriftReport::default()
            },
        }
    }

    /// What the check found so far.
    pub fn report(&self) -> &DriftReport {
        &self.report
    }

    /// Takes the next sample (the first copy of its step): predicts it from the previous one
    /// with `plant`'s `f` when the interval between them is pure flow and the budget allows,
    /// reading the wall clock `now_ns` before and after. Returns the drift when this sample
    /// makes it one: the first of [`DRIFT_PERSISTENCE`] intervals off in a row, once per run.
    pub fn take<P: Plant<N>>(
        &mut self,
        plant: &P,
        sample: DriftSample<N>,
        mut now_ns: impl FnMut() -> u64,
    ) -> Option<PlantDrift> {
        let previous = self.previous.replace(Previous {
            seq: sample.seq,
            t: sample.t,
            x: sample.x,
            last_impulse_k: sample.last_impulse_k,
        })?;
        if sample.seq != previous.seq.wrapping_add(1) || sample.t < previous.t {
            self.report.after_gaps += 1;
            return None;
        }
        if sample.carries_jump || sample.last_impulse_k != previous.last_impulse_k {
            self.report.across_impulses += 1;
            return None;
        }
        let started = now_ns();
        if !self.budget.allows(started) {
            self.report.over_budget += 1;
            return None;
        }
        let predicted = self.predict(plant, &previous, sample.t);
        let took = now_ns().saturating_sub(started);
        self.budget.spent_ns += took;
        self.report.wall_ns += took;
        let Some(predicted) = predicted else {
            self.report.not_integrable += 1;
            return None;
        };
        self.compare(&previous, &sample, &predicted)
    }

    /// `x(t)` from `previous` by the declared flow, or `None` if it cannot be had within
    /// [`MAX_STEPS_PER_INTERVAL`] steps.
    fn predict<P: Plant<N>>(
        &mut self,
        plant: &P,
        previous: &Previous<N>,
        t: f64,
    ) -> Option<State<N>> {
        if t == previous.t {
            return Some(previous.x);
        }
        let integrator = match self.integrator.as_mut() {
            Some(i) => {
                let controller = i.controller();
                i.resume_exactly(plant, previous.t, previous.x, controller);
                i
            }
            None => {
                self.integrator
                    .insert(Dopri5::new(plant, previous.t, previous.x, self.tolerances))
            }
        };
        for _ in 0..MAX_STEPS_PER_INTERVAL {
            if integrator.step_toward(plant, t).is_err() {
                break;
            }
            if integrator.time() >= t {
                return Some(*integrator.state());
            }
        }
        // A failed interval says nothing of the step size the next one needs.
        self.integrator = None;
        None
    }

    fn compare(
        &mut self,
        previous: &Previous<N>,
        sample: &DriftSample<N>,
        predicted: &State<N>,
    ) -> Option<PlantDrift> {
        self.report.checked += 1;
        let scale = predicted.norm().max(sample.x.norm());
        let tolerance = DRIFT_SAFETY * (self.tolerances.rtol * scale + self.tolerances.atol);
        let difference = predicted - sample.x;
        let deviation = difference.amax();
        self.report.worst = self.report.worst.max(deviation / tolerance);
        // A NaN anywhere (a tolerance of NaN included) fails this, and is no match.
        if deviation <= tolerance {
            self.streak = (0, None);
            return None;
        }
        self.report.drifting += 1;
        let drift = PlantDrift {
            t: sample.t,
            t_from: previous.t,
            deviation,
            tolerance,
            components: (0..N)
                .filter(|&i| difference[i].abs() > tolerance || difference[i].is_nan())
                .map(|i| i + 1)
                .collect(),
            predicted: predicted.as_slice().to_vec(),
            received: sample.x.as_slice().to_vec(),
        };
        let (in_a_row, first_of_them) = &mut self.streak;
        *in_a_row += 1;
        let first_of_them = first_of_them.get_or_insert(drift);
        if *in_a_row < DRIFT_PERSISTENCE || self.report.first.is_some() {
            return None;
        }
        self.report.first = Some(first_of_them.clone());
        self.report.first.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use etic_model::{PaperExample, PlantConstants};
    use std::cell::Cell;

    /// `x' = -c x`, whose flow is `x e^{-c t}`.
    struct Decay(f64);

    impl Plant<1> for Decay {
        fn name(&self) -> &'static str {
            "decay"
        }
        fn flow(&self, x: &State<1>, dx: &mut State<1>) {
            *dx = -self.0 * x;
        }
        fn impulse(&self, _t: f64, x: &State<1>) -> State<1> {
            -x
        }
        fn constants(&self) -> PlantConstants {
            PlantConstants {
                l1: self.0,
                l2: 0.0,
                mu: self.0,
                radius: f64::INFINITY,
            }
        }
    }

    fn sample(seq: u64, t: f64, x: f64) -> DriftSample<1> {
        DriftSample {
            seq,
            t,
            x: State::<1>::new(x),
            carries_jump: false,
            last_impulse_k: 0,
        }
    }

    /// A wall clock that moves on by `step_ns` at each reading.
    fn ticking(step_ns: u64) -> impl Fn() -> u64 {
        let now = Cell::new(0u64);
        move || {
            now.set(now.get() + step_ns);
            now.get()
        }
    }

    fn check() -> DriftCheck<1> {
        DriftCheck::new(Tolerances::default())
    }

    #[test]
    fn samples_of_the_exact_flow_give_no_finding() {
        let (plant, clock) = (Decay(2.0), ticking(1_000));
        let mut check = check();
        for i in 0..200 {
            let t = i as f64 * 0.005;
            assert_eq!(
                check.take(&plant, sample(i, t, (-2.0 * t).exp()), &clock),
                None
            );
        }
        let report = check.report();
        assert_eq!((report.checked, report.drifting), (199, 0));
        assert!(report.worst < 0.1, "{report:?}");
        assert!(report.first.is_none());
    }

    #[test]
    fn a_plant_that_runs_another_f_is_named_at_its_first_sample() {
        // The plant decays at rate 2.02, the declaration says 2.
        let (declared, clock) = (Decay(2.0), ticking(1_000));
        let mut check = check();
        assert_eq!(check.take(&declared, sample(0, 0.0, 1.0), &clock), None);
        let off = |i: u64| sample(i, i as f64 * 0.005, (-2.02 * i as f64 * 0.005).exp());
        assert_eq!(check.take(&declared, off(1), &clock), None);
        assert_eq!(check.take(&declared, off(2), &clock), None);
        let drift = check.take(&declared, off(3), &clock).expect("drift");
        assert_eq!(
            (drift.t, drift.t_from, drift.components.clone()),
            (0.005, 0.0, vec![1])
        );
        let expected = (-2.0_f64 * 0.005).exp() - (-2.02_f64 * 0.005).exp();
        assert!((drift.deviation - expected).abs() < 1e-12, "{drift:?}");
        assert!((drift.tolerance - DRIFT_SAFETY * (1e-10 * 0.99 + 1e-12)).abs() < 1e-12);
        assert!(drift.to_string().starts_with(
            "the plant drifts from its declared f at t = 0.005: |predicted - received| = 9.90"
        ));
        // Later drifts are counted; the first stays the one named.
        assert_eq!(check.take(&declared, off(4), &clock), None);
        let report = check.report();
        assert_eq!((report.checked, report.drifting), (4, 4));
        assert_eq!(report.first.as_ref().unwrap().t, 0.005);
    }

    #[test]
    fn one_interval_off_alone_is_counted_but_not_drift() {
        // A fixed-step plant across a kink: off on one interval, the next predicted from its
        // state matching again.
        let (plant, clock) = (Decay(1.0), ticking(1_000));
        let mut check = check();
        let mut x = 1.0;
        for i in 0..20u64 {
            if i > 0 {
                x *= (-0.01_f64).exp();
            }
            if i % 5 == 4 {
                x *= 1.0 + 1e-6;
            }
            assert_eq!(
                check.take(&plant, sample(i, i as f64 * 0.01, x), &clock),
                None
            );
        }
        let report = check.report();
        assert_eq!((report.checked, report.drifting), (19, 4));
        assert!(report.first.is_none() && report.worst > 1.0, "{report:?}");
    }

    #[test]
    fn intervals_with_an_impulse_are_skipped_and_the_flow_goes_on_after_the_jump() {
        let (plant, clock) = (Decay(1.0), ticking(1_000));
        let mut check = check();
        let at = |t: f64, x0: f64, t0: f64| x0 * (-(t - t0)).exp();
        check.take(&plant, sample(0, 0.0, 1.0), &clock);
        // The state just before the jump at 0.1, then the jump's own sample (to 0.2 of it).
        check.take(&plant, sample(1, 0.1, at(0.1, 1.0, 0.0)), &clock);
        let mut jump = sample(2, 0.1, 0.2 * at(0.1, 1.0, 0.0));
        jump.carries_jump = true;
        jump.last_impulse_k = 1;
        assert_eq!(check.take(&plant, jump, &clock), None);
        // The flow from the jump on.
        let mut after = sample(3, 0.2, at(0.2, jump.x[0], 0.1));
        after.last_impulse_k = 1;
        assert_eq!(check.take(&plant, after, &clock), None);
        // A plant that says in its next sample's number that it applied an impulse, without
        // the jump's own sample (a dense plant's jump lands on the step's end): skipped too.
        let mut unannounced = sample(4, 0.3, 0.1);
        unannounced.last_impulse_k = 2;
        assert_eq!(check.take(&plant, unannounced, &clock), None);
        let report = check.report();
        assert_eq!((report.checked, report.across_impulses), (2, 2));
        assert_eq!(report.drifting, 0);
    }

    #[test]
    fn a_gap_in_the_numbers_starts_afresh() {
        let (plant, clock) = (Decay(1.0), ticking(1_000));
        let mut check = check();
        check.take(&plant, sample(0, 0.0, 1.0), &clock);
        // A restarted plant numbers from a new block, from another state.
        assert_eq!(check.take(&plant, sample(1 << 20, 0.5, 0.3), &clock), None);
        let next = sample((1 << 20) + 1, 0.6, 0.3 * (-0.1_f64).exp());
        assert_eq!(check.take(&plant, next, &clock), None);
        assert_eq!((check.report().after_gaps, check.report().checked), (1, 1));
    }

    #[test]
    fn past_its_share_of_the_wall_time_the_check_skips_intervals() {
        let plant = Decay(1.0);
        // Each check takes 10 ms of wall time, each sample comes 1 ms after the last: the check
        // may take a tenth of the time, so after the grace it checks about one interval in 100.
        let now = Cell::new(0u64);
        let mut check = check();
        for i in 0..1000u64 {
            now.set(i * 1_000_000);
            let mut readings = 0;
            let clock = || {
                readings += 1;
                now.get() + if readings > 1 { 10_000_000 } else { 0 }
            };
            check.take(
                &plant,
                sample(i, i as f64 * 0.01, (-(i as f64) * 0.01).exp()),
                clock,
            );
        }
        let report = check.report();
        assert_eq!(report.checked + report.over_budget, 999);
        assert!((9..=12).contains(&report.checked), "{report:?}");
        assert_eq!(report.drifting, 0);
    }

    #[test]
    fn the_papers_example_is_predicted_from_its_own_integration() {
        // The plant's integrator steps on; the check predicts each 5 ms sample from the last.
        let (plant, clock) = (PaperExample::new(), ticking(1_000));
        let x0 = State::<3>::new(0.1, 0.2, -0.1);
        let mut run = Dopri5::new(&plant, 0.0, x0, Tolerances::default());
        let mut check = DriftCheck::<3>::new(Tolerances::default());
        for i in 0..400u64 {
            let t = i as f64 * 0.005;
            if i > 0 {
                run.advance_to(&plant, t).unwrap();
            }
            let x = *run.state();
            let s = DriftSample {
                seq: i,
                t,
                x,
                carries_jump: false,
                last_impulse_k: 0,
            };
            assert_eq!(check.take(&plant, s, &clock), None, "t = {t}");
        }
        assert!(check.report().worst < 1.0, "{:?}", check.report());
    }
}

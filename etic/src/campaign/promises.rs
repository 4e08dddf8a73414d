//! Every promise of the theorem checked on a simulated run, and each broken one classified:
//! `certificate` (a sampled `||f(x)||/||x||`, `<x, f(x)>/||x||^2` or `||x + g(t, x)||/||x||`
//! exceeds the constant it is bounded by: etic's bug), `tolerance` (the run again at a tight
//! `rtol` keeps the promise: the integrator's error), or `theorem` (neither).
//!
//! Convergence is the decay fit's verdict ([`etic_model::decay`]); a run it does not find
//! decaying is run again with the horizon doubled, up to [`MAX_HORIZON_DOUBLINGS`] times (as
//! `etic bench faults` does for undecided runs), and one still undecided is recorded as
//! undecided, not as a broken promise.

use super::rng::SplitMix64;
use super::worktime::{charged, Part};
use crate::closed_loop::simulate::{LoopOutcome, StopReason, TrajectoryPoint};
use crate::report::simulation::simulate_without_comparison;
use crate::report::simulation::GAP_TOLERANCE;
use crate::report::SimulationReport;
use etic_model::decay::{DecayVerdict, CONCLUSIVE_CYCLES};
use etic_model::integrator::Tolerances;
use etic_model::theory::{within_bound, Analysis};
use etic_model::{Plant, State};
use etic_spec::scenario::{Scenario, MIN_LINE_HEIGHT};
use serde::{Deserialize, Serialize};

/// How many times an undecided run's horizon is doubled.
pub const MAX_HORIZON_DOUBLINGS: u32 = 3;

/// The tight tolerances a broken promise is checked again at.
pub const TIGHT: Tolerances = Tolerances {
    rtol: 1e-13,
    atol: 1e-15,
};

/// Relative excess of a sampled ratio over its constant that counts as the certificate being
/// wrong (the ratio's own rounding is a few ulps).
const SAMPLE_TOLERANCE: f64 = 1e-9;

/// Random points of the ball the certificate check samples beside the trajectory.
const BALL_SAMPLES: usize = 256;

/// A promise of the theorem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Promise {
    /// `V(x(t)) < a e^{-bt} e^{(b+mu) tau}` (`tau + delta` for ETM2, ETM3).
    Envelope,
    /// Inter-event times at least `Gamma` (and `delta`, `tau + delta`).
    InterEvent,
    /// No Zeno behaviour: events do not pile up.
    NoZeno,
    /// Convergence: the decay fit does not find `V` growing.
    Convergence,
}

impl Promise {
    /// The promise's name in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Envelope => "envelope",
            Self::InterEvent => "inter_event",
            Self::NoZeno => "no_zeno",
            Self::Convergence => "convergence",
        }
    }
}

/// A broken promise: what was measured against which bound, and when it first broke.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Broken {
    /// The promise.
    pub promise: Promise,
    /// The value measured (largest `V/(a e^{-bt})`, smallest gap, decay rate).
    pub measured: Option<f64>,
    /// The bound it broke (envelope factor, inter-event bound, 0 for the rate).
    pub bound: Option<f64>,
    /// The model time it first broke at, where the run says.
    pub at: Option<f64>,
}

/// Who is to blame for a counterexample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Class {
    /// A sampled ratio exceeds the certified constant: etic's certificate is wrong.
    Certificate,
    /// The promise holds again at `rtol = 1e-13`: the integrator's tolerance.
    Tolerance,
    /// Neither: the theorem's promise is broken by an exact-enough run of a system it covers.
    Theorem,
}

/// Where a sampled ratio exceeded its constant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Witness {
    /// `L1`, `L2` or `mu`.
    pub constant: String,
    /// The sampled ratio.
    pub value: f64,
    /// The constant it exceeds.
    pub bound: f64,
    /// The state.
    pub x: Vec<f64>,
    /// The time (the impulse's `t`).
    pub t: f64,
}

/// `Some(v)` for a finite `v`: JSON has no infinity or NaN.
pub fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// Runs `s`, doubling the horizon while the decay fit does not find `V` decaying in a run that
/// reached its horizon (first as often as the rate of impulses says the second half needs to
/// hold [`CONCLUSIVE_CYCLES`] of them); returns the last run, its outcome and the scenario with
/// the horizon it ran. So a growth the fit sees is kept as a broken promise only when it is seen
/// at the longest horizon too, or when the loop diverged.
pub fn judged(s: &Scenario, record: bool) -> (SimulationReport, LoopOutcome, Scenario) {
    let longest = ((s.line.a / MIN_LINE_HEIGHT).ln() / s.line.b)
        .min(s.horizon * f64::from(1u32 << MAX_HORIZON_DOUBLINGS));
    let mut run = s.clone();
    let mut part = Part::Simulation;
    loop {
        let (r, outcome) = charged(part, || simulate_without_comparison(&run, record));
        part = Part::LongerHorizons;
        // Growth seen over a second half without a single impulse in it is the flow between two
        // impulses (the line far above V), not the loop's trend: only a longer horizon tells.
        let reached = outcome.stop == StopReason::Horizon;
        if outcome.stability() == DecayVerdict::Decays || !reached || run.horizon >= longest {
            return (r, outcome, run);
        }
        let needed = 2.5 * CONCLUSIVE_CYCLES as f64 * run.horizon / r.impulses.max(1) as f64;
        let mut longer = run.horizon * 2.0;
        while longer < needed && longer < longest {
            longer *= 2.0;
        }
        run.horizon = longer.min(longest);
    }
}

/// The decay fit's verdict as the campaign takes it: growth over a second half with fewer than
/// [`CONCLUSIVE_CYCLES`] impulses in a run that reached its horizon is undecided (the fit calls
/// such a window conclusive, but the flow between impulses grows by design, and V cannot grow
/// for long without meeting the line and drawing an impulse); divergence is growth.
pub fn stability(r: &SimulationReport) -> DecayVerdict {
    let few_cycles = r.decay.is_some_and(|d| d.cycles < CONCLUSIVE_CYCLES);
    match r.verdict.stability {
        DecayVerdict::Grows if r.stop == StopReason::Horizon && few_cycles => {
            DecayVerdict::Undecided
        }
        v => v,
    }
}

/// Every promise `r` broke against `analysis` (the constants the campaign picked with).
pub fn broken_promises(analysis: &Analysis, r: &SimulationReport) -> Vec<Broken> {
    let mut broken = Vec::new();
    if !within_bound(r.envelope.ratio, analysis.envelope_factor) {
        broken.push(Broken {
            promise: Promise::Envelope,
            measured: finite(r.envelope.ratio),
            bound: finite(analysis.envelope_factor),
            at: Some(r.envelope.t),
        });
    }
    let bound = analysis.inter_event_bound;
    let short = r
        .events
        .windows(2)
        .find(|w| w[1].t_event - w[0].t_event < bound * (1.0 - GAP_TOLERANCE));
    if let Some(w) = short {
        broken.push(Broken {
            promise: Promise::InterEvent,
            measured: r.min_inter_event.and_then(finite),
            bound: finite(bound),
            at: Some(w[1].t_event),
        });
    }
    if let StopReason::Zeno { t } | StopReason::TooManyEvents { t, .. } = r.stop {
        broken.push(Broken {
            promise: Promise::NoZeno,
            measured: None,
            bound: None,
            at: Some(t),
        });
    }
    if stability(r) == DecayVerdict::Grows {
        let at = match r.stop {
            StopReason::Diverged { t, .. } => Some(t),
            _ => None,
        };
        broken.push(Broken {
            promise: Promise::Convergence,
            measured: r.decay.map(|d| d.rate).and_then(finite),
            bound: Some(0.0),
            at,
        });
    }
    broken
}

/// Classifies the counterexample `s` (the scenario with the horizon that broke `broken`).
pub fn classify(
    s: &Scenario,
    analysis: &Analysis,
    broken: &[Broken],
    rng: &mut SplitMix64,
) -> (Class, Option<Witness>) {
    let (_, recorded) = simulate_without_comparison(s, true);
    classify_run(s, analysis, broken, &recorded.trajectory, rng)
}

/// As [`classify`], given the trajectory of `s`'s run (recorded).
pub fn classify_run(
    s: &Scenario,
    analysis: &Analysis,
    broken: &[Broken],
    trajectory: &[TrajectoryPoint],
    rng: &mut SplitMix64,
) -> (Class, Option<Witness>) {
    if let Some(w) = certificate_witness(s, analysis, trajectory, rng) {
        return (Class::Certificate, Some(w));
    }
    let tight = Scenario {
        tolerances: TIGHT,
        ..s.clone()
    };
    let (r, _) = simulate_without_comparison(&tight, false);
    let still = broken_promises(analysis, &r);
    if broken
        .iter()
        .any(|b| still.iter().any(|t| t.promise == b.promise))
    {
        (Class::Theorem, None)
    } else {
        (Class::Tolerance, None)
    }
}

/// The first sampled ratio that exceeds its constant: along the trajectory (each point's `x` and
/// `t`), then at random points of the ball the trajectory reached (within `R`).
fn certificate_witness(
    s: &Scenario,
    analysis: &Analysis,
    trajectory: &[TrajectoryPoint],
    rng: &mut SplitMix64,
) -> Option<Witness> {
    let n = s.plant.dim();
    let reach = trajectory
        .iter()
        .map(|p| p.v)
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max)
        .min(analysis.radius);
    let mut points: Vec<(Vec<f64>, f64)> =
        (trajectory.iter()).map(|p| (p.x.clone(), p.t)).collect();
    for _ in 0..BALL_SAMPLES {
        let r = reach * rng.unit().powf(1.0 / n as f64);
        let x = rng.direction(n).into_iter().map(|v| v * r).collect();
        points.push((x, rng.uniform(0.0, s.horizon)));
    }
    etic_model::with_plant!(&s.plant, |plant, N| {
        points
            .iter()
            .find_map(|(x, t)| exceeded::<_, N>(&plant, analysis, x, *t))
    })
}

/// Which constant the ratios at `x` exceed, if any.
fn exceeded<P: Plant<N>, const N: usize>(
    plant: &P,
    analysis: &Analysis,
    x: &[f64],
    t: f64,
) -> Option<Witness> {
    let state = State::<N>::from_iterator(x.iter().copied());
    let norm = state.norm();
    if !(norm > 1e-150 && norm <= analysis.radius) {
        return None;
    }
    let mut dx = State::<N>::zeros();
    plant.flow(&state, &mut dx);
    let jumped = state + plant.impulse(t, &state);
    let ratios = [
        ("L1", dx.norm() / norm, analysis.l1),
        ("mu", state.dot(&dx) / (norm * norm), analysis.mu),
        ("L2", jumped.norm() / norm, analysis.l2),
    ];
    ratios
        .into_iter()
        .find(|(_, value, bound)| *value > bound * (1.0 + SAMPLE_TOLERANCE))
        .map(|(constant, value, bound)| Witness {
            constant: constant.to_string(),
            value,
            bound,
            x: x.to_vec(),
            t,
        })
}

//! The theorems' promises for a run's parameters: `rho`, `eps1`, `eps2`, `Gamma`, every condition of
//! Theorems 1 and 2 with its margin, the admissible delay bound `tau_max`, and the time-triggered
//! comparison's `sigma` and `T*`.

use crate::model::PlantConstants;
use crate::roots::monotone_boundary;
use serde::Serialize;

/// The threshold line `a e^{-b t}` that the event triggers compare `V(x(t))` against.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ThresholdLine {
    /// Height at `t = 0`.
    pub a: f64,
    /// Decay rate.
    pub b: f64,
}

impl ThresholdLine {
    /// `a e^{-b t}`.
    pub fn at(&self, t: f64) -> f64 {
        self.a * (-self.b * t).exp()
    }

    /// Takes `V = v` at `t` into a run's running figures: the largest `V/(a e^{-bt})` and where
    /// (`envelope`), and the largest `V` in each half of the horizon (`half_peaks`). What the
    /// plant reports, and what the trigger reads of a plant in its samples.
    pub fn observe(
        &self,
        t: f64,
        v: f64,
        horizon: f64,
        envelope: (&mut f64, &mut f64),
        half_peaks: &mut [f64; 2],
    ) {
        let ratio = v / self.at(t);
        if ratio > *envelope.0 {
            *envelope.0 = ratio;
            *envelope.1 = t;
        }
        let half = usize::from(t >= horizon / 2.0);
        half_peaks[half] = half_peaks[half].max(v);
    }
}

impl ThresholdLine {
    /// The earliest model time at which `V`, equal to `v` at `t`, can reach this line while no
    /// impulse lands, given `D+V <= mu V`: `V` grows at most as `v e^{mu (s - t)}` and the line
    /// falls as `e^{-b s}`, so they meet no sooner than `t + ln(line(t) / v) / (mu + b)`. Every
    /// trigger's event needs `V` at or above the line (ETM1 anywhere, ETM2 and ETM3 at a grid
    /// time), so none comes before. `t` when `v` is already there (or is NaN), infinity when `V`
    /// is 0 or cannot catch the line (`mu + b <= 0`). Rounded toward `t` by a relative 1e-12 of
    /// the interval, more than the rounding of the logarithm and the division.
    pub fn earliest_crossing(&self, mu: f64, t: f64, v: f64) -> f64 {
        let line = self.at(t);
        if v.is_nan() || v >= line {
            return t;
        }
        if v <= 0.0 || mu + self.b <= 0.0 {
            return f64::INFINITY;
        }
        let interval = (line / v).ln() / (mu + self.b);
        t + interval * (1.0 - ROUNDING_TOLERANCE)
    }
}

/// `V` growing this many times past `max(a, V(x0))` counts as divergence: etic's plant ends the
/// run there, and the trigger judges a plant of the user's own by the same level.
pub const DIVERGENCE_FACTOR: f64 = 1e6;

/// Relative slack within which a measured value equal to its bound counts as within it.
///
/// At an exact crossing, `V / (a e^{-bt})` is 1 up to the rounding of the event location (to
/// about 2 ulps of `t`), of the norm and of the exponential: a few ulps, 1e-15 relative. With
/// `tau = 0` the envelope factor is exactly 1, so every event sits on the bound and an exact `<`
/// reported "VIOLATED 1.0000 vs 1.0000". 1e-12 is ~4500 ulps, room for that rounding, and six
/// orders of magnitude below any excess the theorem's envelope could meaningfully show.
pub const ROUNDING_TOLERANCE: f64 = 1e-12;

/// `value < bound`, or equal to it within [`ROUNDING_TOLERANCE`]; never for NaN.
pub fn within_bound(value: f64, bound: f64) -> bool {
    value < bound || value <= bound + bound.abs() * ROUNDING_TOLERANCE
}

/// The finite-horizon evidence of convergence from the largest `V` over the first and the second
/// half of a run: the second peak is lower, or `V` is zero throughout (the loop started at the
/// equilibrium and stayed there, which is stable though nothing decays).
pub fn decayed(half_peaks: [f64; 2]) -> bool {
    half_peaks[1] < half_peaks[0] || half_peaks == [0.0, 0.0]
}

/// Which rule decides the event times.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TriggerKind {
    /// Continuous detection (eq. `ETM1`).
    Etm1,
    /// Periodic detection on the global grid `j delta` (eq. `ETM2`).
    Etm2,
    /// Periodic detection on a grid restarting at each impulse (eq. `ETM3`, Remark 3).
    Etm3,
    /// Impulses at fixed period: the paper's time-triggered comparison.
    Tt,
}

impl TriggerKind {
    /// The name used on the command line and in reports.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Etm1 => "etm1",
            Self::Etm2 => "etm2",
            Self::Etm3 => "etm3",
            Self::Tt => "tt",
        }
    }
}

/// Everything the theorems need to know about a run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunParameters {
    /// Which trigger runs.
    pub trigger: TriggerKind,
    /// The threshold line.
    pub line: ThresholdLine,
    /// Actuation delay.
    pub tau: f64,
    /// Sampling period of ETM2/ETM3 (ignored otherwise).
    pub delta: f64,
    /// Impulse period of the time-triggered loop (ignored otherwise).
    pub period: f64,
    /// `V(x0)`.
    pub v0: f64,
}

/// One inequality of a theorem, evaluated: `lhs < rhs` (or `<=`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Condition {
    /// The paper's label, or a short name for conditions it states inline.
    pub name: &'static str,
    /// The inequality in words.
    pub statement: &'static str,
    /// Left-hand side.
    pub lhs: f64,
    /// Right-hand side (`null` in JSON when infinite).
    pub rhs: f64,
    /// Whether the inequality is strict.
    pub strict: bool,
    /// Whether it holds.
    pub holds: bool,
    /// `rhs - lhs`: the slack when it holds, minus the excess when it fails.
    pub margin: f64,
}

impl Condition {
    fn new(name: &'static str, statement: &'static str, lhs: f64, rhs: f64, strict: bool) -> Self {
        let holds = if strict { lhs < rhs } else { lhs <= rhs };
        Self {
            name,
            statement,
            lhs,
            rhs,
            strict,
            holds,
            // Equal sides are a tie, margin 0, also when both are the same infinity (an
            // overflowing rho against an infinite radius), where `rhs - lhs` would be NaN.
            margin: if lhs == rhs { 0.0 } else { rhs - lhs },
        }
    }
}

/// The time-triggered comparison of the paper (from its reference KZ-EB:2021).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TimeTriggeredBounds {
    /// Convergence rate chosen equal to the threshold's `b`.
    pub lambda: f64,
    /// The delay the comparison is made at.
    pub tau: f64,
    /// `rho(tau)` at that delay.
    pub rho: f64,
    /// `sigma = ln(1/rho)`, its largest value (one impulse in each window `(s_k - tau, s_k]`).
    pub sigma: f64,
    /// `T* = sigma / (L1 + lambda)`: at least one impulse per `T*` on average.
    pub t_star: f64,
}

impl TimeTriggeredBounds {
    /// The comparison at delay `tau` with rate `lambda`.
    pub fn new(constants: &PlantConstants, tau: f64, lambda: f64) -> Self {
        let rho = constants.rho(tau);
        let sigma = (1.0 / rho).ln();
        Self {
            lambda,
            tau,
            rho,
            sigma,
            t_star: sigma / (constants.l1 + lambda),
        }
    }
}

/// The theorems' verdict on a run's parameters.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Analysis {
    /// `||f(x)|| <= L1 ||x||`.
    #[serde(rename = "L1")]
    pub l1: f64,
    /// `||x + g(x)|| <= L2 ||x||`.
    #[serde(rename = "L2")]
    pub l2: f64,
    /// `D+V <= mu V`.
    pub mu: f64,
    /// Radius of validity of the assumptions (`null` when infinite).
    #[serde(rename = "R")]
    pub radius: f64,
    /// `rho(tau)`.
    pub rho: f64,
    /// Theorem 1's `eps1 = ln(alpha1(R)/a) / mu` (`null` when infinite).
    pub eps1: f64,
    /// Theorem 1's `eps2 = ln(1/rho) / b`.
    pub eps2: f64,
    /// The theorem's lower bound `Gamma` on inter-event times (Theorem 1 for ETM1, Theorem 2 for
    /// ETM2/ETM3; `null` for the time-triggered loop).
    pub gamma: Option<f64>,
    /// The bound every gap between events must respect: `Gamma`, raised by Remark 2 (`delta`) for
    /// ETM2 and Remark 3 (`tau + delta`) for ETM3; the period for the time-triggered loop.
    pub inter_event_bound: f64,
    /// Largest admissible delay for this trigger and the other parameters (`null` when no delay is
    /// admissible, infinite never happens for `b > 0`).
    pub tau_max: Option<f64>,
    /// `V(x(t)) < a e^{-bt} * envelope_factor` is promised for all `t`.
    pub envelope_factor: f64,
    /// Every condition, in the theorem's order.
    pub conditions: Vec<Condition>,
    /// All conditions hold.
    pub admissible: bool,
    /// The time-triggered comparison at the same delay.
    pub time_triggered: TimeTriggeredBounds,
    /// Remarks on how the paper was read, with this run's numbers.
    pub notes: Vec<String>,
}

/// The note shown wherever Theorem 2's conditions are evaluated: the paper's example condition
/// (`example-condtion2`) has `e^{L1 tau}` where the theorem has `e^{mu delta}`.
fn paper_slip_note(c: &PlantConstants, p: &RunParameters) -> String {
    let (b, tau, delta) = (p.line.b, p.tau, p.delta);
    let common = c.rho(tau) * (b * (tau + delta)).exp();
    format!(
        "the paper's example condition (example-condtion2) writes e^{{L1 tau}} where Theorem 2's \
         inequality (2.3) has e^{{mu delta}}; etic follows the theorem: here rho e^{{b(tau+delta)}} \
         e^{{mu delta}} = {:.4}, while the printed e^{{L1 tau}} would give {:.4}",
        common * (c.mu * delta).exp(),
        common * (c.l1 * tau).exp()
    )
}

/// `rho * e^{x_1} * e^{x_2} ...`, as the theorems write it, except where that product is 0 * inf
/// (rho = 0 for a plant whose impulse zeroes the state, and a delay long enough for `e^{b tau}` to
/// overflow): there it is taken in logarithms, which gives the limit 0 instead of NaN. Elsewhere
/// the product is kept as it is, so every ordinary figure keeps its bits.
fn times_exp(rho: f64, exponents: &[f64]) -> f64 {
    let product = exponents.iter().fold(rho, |p, x| p * x.exp());
    if product.is_nan() {
        (rho.ln() + exponents.iter().sum::<f64>()).exp()
    } else {
        product
    }
}

/// The note shown for the time-triggered loop.
pub const TIME_TRIGGERED_NOTE: &str = "the time-triggered condition rho e^{sigma N} <= 1 counts \
the N impulses in each window (s_k - tau, s_k]; the paper's T* assumes N = 1, which a period \
shorter than tau contradicts, so etic checks the period against T*/N with N = ceil(tau/period)";

fn theorem1_conditions(c: &PlantConstants, p: &RunParameters) -> Vec<Condition> {
    let a = p.line.a;
    let rho = c.rho(p.tau);
    let eps1 = (c.radius / a).ln() / c.mu;
    let eps2 = (1.0 / rho).ln() / p.line.b;
    vec![
        Condition::new("x0_in_ball", "V(x0) < a", p.v0, a, true),
        Condition::new("rho_below_one", "rho < 1", rho, 1.0, true),
        Condition::new("a_below_alpha1_R", "a < alpha1(R)", a, c.radius, true),
        Condition::new(
            "tau_below_eps1",
            "tau < eps1 = ln(alpha1(R)/a)/mu",
            p.tau,
            eps1,
            true,
        ),
        Condition::new(
            "tau_below_eps2",
            "tau < eps2 = ln(1/rho)/b",
            p.tau,
            eps2,
            true,
        ),
        Condition::new(
            "inequality1",
            "rho(tau) < R / alpha1^{-1}(a)",
            rho,
            c.radius / a,
            true,
        ),
    ]
}

fn theorem2_conditions(c: &PlantConstants, p: &RunParameters) -> Vec<Condition> {
    let (a, b, mu, tau, delta) = (p.line.a, p.line.b, c.mu, p.tau, p.delta);
    let rho = c.rho(tau);
    let a_bar = a * ((mu + b) * delta).exp();
    let growth = ((mu + b) * delta).exp().max((mu * (tau + delta)).exp());
    vec![
        Condition::new("x0_in_ball", "V(x0) < a", p.v0, a, true),
        Condition::new(
            "inequality2.1",
            "max(e^{(mu+b) delta}, e^{mu (tau+delta)}) <= alpha1(R)/a",
            growth,
            c.radius / a,
            false,
        ),
        Condition::new(
            "inequality2.3",
            "rho e^{b (tau+delta)} e^{mu delta} < 1",
            times_exp(rho, &[b * (tau + delta), mu * delta]),
            1.0,
            true,
        ),
        Condition::new(
            "inequality1_abar",
            "rho(tau) < R / alpha1^{-1}(a e^{(mu+b) delta})",
            rho,
            c.radius / a_bar,
            true,
        ),
    ]
}

/// Impulses in each window `(s_k - tau, s_k]` of a loop firing every `period`.
fn impulses_per_delay_window(tau: f64, period: f64) -> f64 {
    (tau / period).ceil().max(1.0)
}

fn time_triggered_conditions(c: &PlantConstants, p: &RunParameters) -> Vec<Condition> {
    let rho = c.rho(p.tau);
    let per_window = impulses_per_delay_window(p.tau, p.period);
    let t_star_n = (1.0 / rho).ln() / per_window / (c.l1 + p.line.b);
    vec![
        Condition::new("rho_below_one", "rho < 1", rho, 1.0, true),
        Condition::new(
            "reverse_adt",
            "period <= T*/N = ln(1/rho) / (N (L1 + lambda)), N = ceil(tau/period)",
            p.period,
            t_star_n,
            false,
        ),
    ]
}

fn conditions_for(c: &PlantConstants, p: &RunParameters) -> Vec<Condition> {
    match p.trigger {
        TriggerKind::Etm1 => theorem1_conditions(c, p),
        TriggerKind::Etm2 | TriggerKind::Etm3 => theorem2_conditions(c, p),
        TriggerKind::Tt => time_triggered_conditions(c, p),
    }
}

/// Evaluates the theorem that covers `params.trigger`.
pub fn analyse(c: &PlantConstants, params: &RunParameters) -> Analysis {
    let RunParameters {
        trigger,
        line,
        tau,
        delta,
        period,
        ..
    } = *params;
    let (b, mu) = (line.b, c.mu);
    let rho = c.rho(tau);
    let conditions = conditions_for(c, params);
    let admissible = conditions.iter().all(|k| k.holds);

    let (gamma, inter_event_bound, envelope_factor) = match trigger {
        TriggerKind::Etm1 => {
            let gamma = tau - times_exp(rho, &[b * tau]).ln() / (b + mu);
            (Some(gamma), gamma, ((b + mu) * tau).exp())
        }
        TriggerKind::Etm2 | TriggerKind::Etm3 => {
            let gamma = tau - times_exp(rho, &[b * (tau + delta), mu * delta]).ln() / (b + mu);
            let remark = if trigger == TriggerKind::Etm2 {
                delta
            } else {
                tau + delta
            };
            (
                Some(gamma),
                gamma.max(remark),
                ((b + mu) * (tau + delta)).exp(),
            )
        }
        TriggerKind::Tt => (None, period, ((b + mu) * tau).exp()),
    };

    let tau_max = admissible_delay(c, params);
    let mut notes = Vec::new();
    if matches!(trigger, TriggerKind::Etm2 | TriggerKind::Etm3) {
        notes.push(paper_slip_note(c, params));
    }
    if trigger == TriggerKind::Tt {
        notes.push(TIME_TRIGGERED_NOTE.to_string());
    }
    Analysis {
        l1: c.l1,
        l2: c.l2,
        mu,
        radius: c.radius,
        rho,
        eps1: (c.radius / line.a).ln() / mu,
        eps2: (1.0 / rho).ln() / b,
        gamma,
        inter_event_bound,
        tau_max,
        envelope_factor,
        conditions,
        admissible,
        time_triggered: TimeTriggeredBounds::new(c, tau, b),
        notes,
    }
}

/// The largest delay under which the theorem for `params.trigger` still holds, the other
/// parameters fixed: `sup{tau : every tau-dependent condition holds}`.
///
/// Each condition only gets harder as `tau` grows (`rho(tau)` and the exponentials increase), so
/// the admissible set is an interval starting at 0 and its end is found by bisection. The
/// condition on `V(x0)` does not depend on the delay and is left out.
pub fn admissible_delay(c: &PlantConstants, params: &RunParameters) -> Option<f64> {
    let holds = |tau: f64| {
        let probe = RunParameters {
            tau,
            v0: 0.0,
            ..*params
        };
        conditions_for(c, &probe).iter().all(|k| k.holds)
    };
    monotone_boundary(holds, 0.0, 1e-3)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bound holds against the flow sampled densely, and is tight enough that half of `mu`
    /// breaks it (checked by hand when written: with `mu / 2` this test fails).
    #[test]
    fn no_sampled_state_of_the_flow_reaches_the_line_before_its_earliest_crossing() {
        use crate::{Dopri5, PaperExample, Plant, State, Tolerances};
        let plant = PaperExample::new();
        let mu = plant.constants().mu;
        let line = ThresholdLine { a: 0.294, b: 0.1 };
        let starts = [
            State::<3>::new(0.1, 0.2, -0.1),
            State::<3>::new(-0.05, 0.01, 0.02),
            State::<3>::new(0.001, -0.002, 0.0005),
            State::<3>::new(0.2, -0.1, 0.15),
        ];
        let mut checked = 0;
        for x0 in starts {
            let mut integrator = Dopri5::new(&plant, 0.0, x0, Tolerances::default());
            let mut samples = vec![(0.0, plant.lyapunov(&x0))];
            while integrator.time() < 20.0 {
                let segment = integrator.step_toward(&plant, 20.0).unwrap();
                // Dense points between the steps too: the bound is for every instant.
                for i in 1..=8 {
                    let t = segment.t0 + (segment.t1 - segment.t0) * f64::from(i) / 8.0;
                    samples.push((t, plant.lyapunov(&segment.eval(t))));
                }
            }
            for (i, &(t, v)) in samples.iter().enumerate() {
                let earliest = line.earliest_crossing(mu, t, v);
                assert!(earliest >= t, "{earliest} before {t}");
                for &(s, w) in samples[i + 1..].iter().take_while(|&&(s, _)| s < earliest) {
                    assert!(
                        w < line.at(s),
                        "from t = {t} (V = {v}): V = {w} at {s} < {earliest}"
                    );
                    checked += 1;
                }
            }
        }
        assert!(checked > 10_000, "{checked} pairs checked");
    }

    #[test]
    fn the_earliest_crossing_is_now_at_the_line_and_never_for_a_state_at_rest() {
        let line = ThresholdLine { a: 1.0, b: 0.5 };
        assert_eq!(line.earliest_crossing(2.0, 3.0, line.at(3.0)), 3.0);
        assert_eq!(line.earliest_crossing(2.0, 3.0, f64::NAN), 3.0);
        assert_eq!(line.earliest_crossing(2.0, 3.0, 0.0), f64::INFINITY);
        assert_eq!(line.earliest_crossing(-1.0, 3.0, 0.1), f64::INFINITY);
        // V = line(t) / e grows to the line in 1 / (mu + b) at most.
        let t = line.earliest_crossing(2.0, 1.0, line.at(1.0) / std::f64::consts::E);
        assert!((t - 1.4).abs() < 1e-9 && t <= 1.4, "{t}");
    }
    use crate::model::{PaperExample, Plant};

    fn paper(trigger: TriggerKind, tau: f64, delta: f64, period: f64) -> RunParameters {
        RunParameters {
            trigger,
            line: ThresholdLine { a: 0.294, b: 0.1 },
            tau,
            delta,
            period,
            v0: (0.1f64 * 0.1 + 0.2 * 0.2 + 0.1 * 0.1).sqrt(),
        }
    }

    fn constants() -> PlantConstants {
        PaperExample::new().constants()
    }

    #[test]
    fn a_value_on_its_bound_within_rounding_holds_and_nan_never_does() {
        assert!(within_bound(1.0, 1.0));
        assert!(within_bound(1.0 + 4.0 * f64::EPSILON, 1.0));
        assert!(!within_bound(1.0 + 1e-9, 1.0));
        assert!(!within_bound(f64::NAN, 1.0));
        assert!(!within_bound(1.0, f64::NAN));
        assert!(decayed([0.0, 0.0]));
        assert!(decayed([1.0, 0.5]));
        assert!(!decayed([1.0, 1.0]));
        assert!(!decayed([f64::NAN, 0.0]));
    }

    #[test]
    fn an_impulse_that_zeroes_the_state_gives_no_nan_even_at_long_delays() {
        let zero = PlantConstants {
            l1: 0.0,
            l2: 0.0,
            mu: 0.0,
            radius: f64::INFINITY,
        };
        for trigger in [TriggerKind::Etm1, TriggerKind::Etm2, TriggerKind::Etm3] {
            let a = analyse(&zero, &paper(trigger, 1e4, 0.015, 0.0));
            assert_eq!(a.gamma, Some(f64::INFINITY), "{trigger:?}");
            assert!(!a.inter_event_bound.is_nan(), "{trigger:?}");
            for c in &a.conditions {
                assert!(!c.lhs.is_nan() && !c.rhs.is_nan(), "{trigger:?}: {c:?}");
            }
        }
    }

    #[test]
    fn theorem1_reproduces_the_paper() {
        let a = analyse(&constants(), &paper(TriggerKind::Etm1, 0.05, 0.0, 0.0));
        assert!((a.rho - 0.8958324081).abs() < 1e-9);
        assert!((a.gamma.unwrap() - 0.0629474432).abs() < 1e-9);
        assert!(a.admissible, "{:#?}", a.conditions);
        assert!(a.gamma.unwrap() > 0.05);
    }

    #[test]
    fn theorem2_reproduces_the_paper() {
        for kind in [TriggerKind::Etm2, TriggerKind::Etm3] {
            let a = analyse(&constants(), &paper(kind, 0.04, 0.015, 0.0));
            assert!((a.rho - 0.7792800935).abs() < 1e-9);
            assert!((a.gamma.unwrap() - 0.0552575875).abs() < 1e-9);
            assert!(a.admissible, "{:#?}", a.conditions);
            let ineq = a
                .conditions
                .iter()
                .find(|k| k.name == "inequality2.3")
                .unwrap();
            assert!((ineq.lhs - 0.884).abs() < 5e-4, "{}", ineq.lhs);
            assert!(a.notes[0].contains("= 0.8836") && a.notes[0].contains("give 1.0795"));
        }
        let etm3 = analyse(&constants(), &paper(TriggerKind::Etm3, 0.04, 0.015, 0.0));
        assert!(etm3.inter_event_bound >= 0.055);
    }

    #[test]
    fn papers_slip_would_fail_its_own_parameters() {
        let c = constants();
        let slip = c.rho(0.04) * (0.1f64 * 0.055).exp() * (c.l1 * 0.04).exp();
        assert!((slip - 1.08).abs() < 5e-3 && slip > 1.0, "{slip}");
    }

    #[test]
    fn time_triggered_matches_the_paper() {
        let t = TimeTriggeredBounds::new(&constants(), 0.05, 0.1);
        assert!((t.sigma - 0.1100019281).abs() < 1e-9);
        assert!((t.t_star - 0.0135639768).abs() < 1e-9);
    }

    #[test]
    fn tau_max_is_the_boundary_of_rho_e_btau_below_one() {
        let c = constants();
        let tau_max = admissible_delay(&c, &paper(TriggerKind::Etm1, 0.05, 0.0, 0.0)).unwrap();
        let at = |tau: f64| c.rho(tau) * (0.1 * tau).exp();
        assert!(at(tau_max) < 1.0);
        assert!(at(tau_max * (1.0 + 1e-12)) >= 1.0 || at(tau_max + 1e-15) >= 1.0);
        assert!(tau_max > 0.05 && tau_max < 0.1, "{tau_max}");
    }

    #[test]
    fn theorem2_tau_max_shrinks_with_delta() {
        let c = constants();
        let small = admissible_delay(&c, &paper(TriggerKind::Etm2, 0.0, 0.005, 0.0)).unwrap();
        let large = admissible_delay(&c, &paper(TriggerKind::Etm2, 0.0, 0.015, 0.0)).unwrap();
        assert!(large < small, "{large} vs {small}");
        assert!(large > 0.04);
    }

    #[test]
    fn failing_conditions_say_by_how_much() {
        let a = analyse(&constants(), &paper(TriggerKind::Etm1, 0.2, 0.0, 0.0));
        assert!(!a.admissible);
        let failing: Vec<_> = a.conditions.iter().filter(|k| !k.holds).collect();
        assert!(failing.iter().any(|k| k.name == "rho_below_one"));
        assert!(failing.iter().all(|k| k.margin < 0.0));
    }

    #[test]
    fn initial_state_outside_the_ball_is_flagged() {
        let mut p = paper(TriggerKind::Etm1, 0.05, 0.0, 0.0);
        p.v0 = 0.5;
        let a = analyse(&constants(), &p);
        assert!(!a.admissible);
        assert!(a
            .conditions
            .iter()
            .any(|k| k.name == "x0_in_ball" && !k.holds));
        // The delay bound itself does not depend on x0.
        assert!(a.tau_max.is_some());
    }

    #[test]
    fn finite_radius_makes_eps1_and_inequality1_bind() {
        // f = g = x^3 on B(R): L1 = L2 = R^2 (the paper's remark).
        let r: f64 = 0.8;
        let c = PlantConstants {
            l1: r * r,
            l2: r * r,
            mu: r * r,
            radius: r,
        };
        let p = RunParameters {
            trigger: TriggerKind::Etm1,
            line: ThresholdLine { a: 0.5, b: 0.1 },
            tau: 0.1,
            delta: 0.0,
            period: 0.0,
            v0: 0.1,
        };
        let a = analyse(&c, &p);
        let eps1 = a
            .conditions
            .iter()
            .find(|k| k.name == "tau_below_eps1")
            .unwrap();
        assert!(eps1.rhs.is_finite());
        let tau_max = a.tau_max.unwrap();
        assert!(tau_max <= a.eps1);
    }

    #[test]
    fn no_delay_is_admissible_when_l2_is_too_large() {
        let c = PlantConstants {
            l1: 1.0,
            l2: 1.2,
            mu: 1.0,
            radius: f64::INFINITY,
        };
        assert_eq!(
            admissible_delay(&c, &paper(TriggerKind::Etm1, 0.0, 0.0, 0.0)),
            None
        );
    }

    #[test]
    fn a_tie_has_margin_zero_even_between_infinities() {
        let c = Condition::new("t", "inf < inf", f64::INFINITY, f64::INFINITY, true);
        assert!(!c.holds);
        assert_eq!(c.margin, 0.0);
        let c = Condition::new("t", "1 <= 1", 1.0, 1.0, false);
        assert!(c.holds);
        assert_eq!(c.margin, 0.0);
        assert_eq!(Condition::new("t", "", 1.0, 3.0, true).margin, 2.0);
    }
}

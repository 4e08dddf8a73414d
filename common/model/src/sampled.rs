//! Interpolants a trigger builds from bare samples `(t, x)` or `(t, x, f(x))`, for plants that
//! publish no dense output (a plant of the user's own, in another language): cubic Hermite when
//! each sample carries the derivative, linear otherwise. Both come out as a [`DenseSegment`], in
//! the form of Hairer's dense output, so every trigger rule reads them as it reads Dormand-Prince
//! steps.
//!
//! Hairer's form is `r1 + θ (r2 + θ' (r3 + θ (r4 + θ' r5)))` with `θ = (t - t0)/h`, `θ' = 1 - θ`.
//! With `r5 = 0`, `r1 = x0`, `r2 = x1 - x0`, `r3 = h f0 - r2` and `r4 = r2 - h f1 - r3` it is the
//! cubic through `x0`, `x1` with slopes `f0`, `f1` at the ends: the cubic Hermite interpolant
//! (Dormand-Prince's own is this plus the `r5` correction). With `r3 = r4 = r5 = 0` it is the
//! straight line.

use crate::integrator::DenseSegment;
use crate::model::State;

/// How the flow between two consecutive samples is known, ordered from the most exact to the least
/// (so the least exact of several is their `max`).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum Interpolation {
    /// The integrator's own dense output (Dormand-Prince 5(4), Hairer's coefficients): crossings
    /// are located to the integrator's tolerance.
    Dense,
    /// Cubic Hermite through two samples and their derivatives: error at most
    /// `h^4/384 max|x''''|` over a step of length `h`.
    Hermite,
    /// A straight line between two samples: error at most `h^2/8 max|x''|`.
    Linear,
}

impl Interpolation {
    /// Its name in reports and on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Dense => "dense",
            Self::Hermite => "hermite",
            Self::Linear => "linear",
        }
    }

    /// The bound on the interpolation error over a step of length `h`, in terms of the largest
    /// derivative of the solution it involves (`x''''` for Hermite, `x''` for linear; nothing for
    /// the dense output, whose error is the integrator's).
    pub fn error_bound(self, h: f64, max_derivative: f64) -> Option<f64> {
        match self {
            Self::Dense => None,
            Self::Hermite => Some(h.powi(4) / 384.0 * max_derivative),
            Self::Linear => Some(h * h / 8.0 * max_derivative),
        }
    }
}

/// One end of a sampled step: the time, the state and, for Hermite, `f(x)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SamplePoint<const N: usize> {
    /// Model time.
    pub t: f64,
    /// The state.
    pub x: State<N>,
    /// `f(x)`, where the plant sends it.
    pub dx: Option<State<N>>,
}

impl<const N: usize> DenseSegment<N> {
    /// The cubic Hermite interpolant on `[t0, t1]` through `x0`, `x1` with slopes `f0`, `f1`.
    pub fn hermite(
        t0: f64,
        x0: State<N>,
        f0: State<N>,
        t1: f64,
        x1: State<N>,
        f1: State<N>,
    ) -> Self {
        let h = t1 - t0;
        if h <= 0.0 {
            return Self::point(t1, x1);
        }
        let r2 = x1 - x0;
        let r3 = f0 * h - r2;
        let r4 = r2 - f1 * h - r3;
        Self {
            t0,
            t1,
            h,
            coefficients: [x0, r2, r3, r4, State::zeros()],
        }
    }

    /// The straight line on `[t0, t1]` from `x0` to `x1`.
    pub fn linear(t0: f64, x0: State<N>, t1: f64, x1: State<N>) -> Self {
        let h = t1 - t0;
        if h <= 0.0 {
            return Self::point(t1, x1);
        }
        Self {
            t0,
            t1,
            h,
            coefficients: [x0, x1 - x0, State::zeros(), State::zeros(), State::zeros()],
        }
    }

    /// The interpolant between two samples: Hermite where `interpolation` asks for it and both
    /// carry `f(x)`, linear otherwise; which one it made.
    pub fn between(
        from: &SamplePoint<N>,
        to: &SamplePoint<N>,
        interpolation: Interpolation,
    ) -> (Self, Interpolation) {
        match (interpolation, from.dx, to.dx) {
            (Interpolation::Hermite | Interpolation::Dense, Some(f0), Some(f1)) => (
                Self::hermite(from.t, from.x, f0, to.t, to.x, f1),
                Interpolation::Hermite,
            ),
            _ => (
                Self::linear(from.t, from.x, to.t, to.x),
                Interpolation::Linear,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s1(v: f64) -> State<1> {
        State::<1>::new(v)
    }

    #[test]
    fn hermite_reproduces_a_cubic_exactly_and_matches_its_ends() {
        // x(t) = t^3 - 2t on [1, 3]: x' = 3t^2 - 2.
        let x = |t: f64| t * t * t - 2.0 * t;
        let dx = |t: f64| 3.0 * t * t - 2.0;
        let seg = DenseSegment::hermite(1.0, s1(x(1.0)), s1(dx(1.0)), 3.0, s1(x(3.0)), s1(dx(3.0)));
        for i in 0..=20 {
            let t = 1.0 + 0.1 * i as f64;
            assert!((seg.eval(t)[0] - x(t)).abs() < 1e-12, "t {t}");
        }
        // The slope at each end, by a central difference just inside.
        let eps = 1e-6;
        let slope0 = (seg.eval(1.0 + 2.0 * eps)[0] - seg.eval(1.0)[0]) / (2.0 * eps);
        assert!((slope0 - dx(1.0)).abs() < 1e-4, "{slope0}");
    }

    #[test]
    fn hermite_error_stays_within_its_bound_on_an_exponential() {
        // x = e^t on [0, h]: max|x''''| = e^h.
        let h: f64 = 0.2;
        let seg = DenseSegment::hermite(0.0, s1(1.0), s1(1.0), h, s1(h.exp()), s1(h.exp()));
        let bound = Interpolation::Hermite.error_bound(h, h.exp()).unwrap();
        let worst = (0..=100)
            .map(|i| {
                let t = h * i as f64 / 100.0;
                (seg.eval(t)[0] - t.exp()).abs()
            })
            .fold(0.0, f64::max);
        assert!(worst <= bound && worst > bound / 10.0, "{worst} vs {bound}");
    }

    #[test]
    fn linear_error_stays_within_its_bound() {
        let h: f64 = 0.2;
        let seg = DenseSegment::linear(0.0, s1(1.0), h, s1(h.exp()));
        let bound = Interpolation::Linear.error_bound(h, h.exp()).unwrap();
        let mid = (seg.eval(h / 2.0)[0] - (h / 2.0).exp()).abs();
        assert!(mid <= bound && mid > bound / 2.0, "{mid} vs {bound}");
    }

    #[test]
    fn a_missing_derivative_falls_back_to_the_line_and_says_so() {
        let a = SamplePoint {
            t: 0.0,
            x: s1(0.0),
            dx: Some(s1(1.0)),
        };
        let b = SamplePoint {
            t: 1.0,
            x: s1(1.0),
            dx: None,
        };
        let (seg, used) = DenseSegment::between(&a, &b, Interpolation::Hermite);
        assert_eq!(used, Interpolation::Linear);
        assert!((seg.eval(0.5)[0] - 0.5).abs() < 1e-15);
        let b = SamplePoint {
            dx: Some(s1(1.0)),
            ..b
        };
        assert_eq!(
            DenseSegment::between(&a, &b, Interpolation::Hermite).1,
            Interpolation::Hermite
        );
        // Asked for a line, a line it is, derivatives or not.
        assert_eq!(
            DenseSegment::between(&a, &b, Interpolation::Linear).1,
            Interpolation::Linear
        );
        // Two samples at one instant: a point at the later one's state.
        let (seg, _) =
            DenseSegment::between(&b, &SamplePoint { x: s1(5.0), ..b }, Interpolation::Linear);
        assert_eq!((seg.t0, seg.t1, seg.eval(1.0)[0]), (1.0, 1.0, 5.0));
    }
}

//! The explicit Runge-Kutta integrator with dense output, driven one step at a time: Dormand-Prince
//! 5(4) (Hairer's DOPRI5 with `contd5`) or Dormand-Prince 8(5,3) (Hairer's DOP853 with `contd8`,
//! in [`dop853`]); it advances exactly to a stop time, hands out each step's interpolant, and
//! restarts after a jump.
//!
//! Written here rather than taken from a crate: no Rust ODE crate combines a correct Dormand-Prince
//! interpolant with step-by-step control and state jumps (see the README's design section).

mod dop853;

use crate::model::{Plant, State};

/// The Runge-Kutta pair an [`Integrator`] steps with.
///
/// DOPRI5 is the default everywhere: the real plant process steps with it (its samples carry
/// DOPRI5's five dense-output coefficients, see docs/wire.md), and a run reproduces bit for bit
/// from the same scenario. DOP853 takes far fewer steps at tight tolerances (rtol 1e-9 and below)
/// and is chosen for the one-process simulation by `--method dop853`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Dormand-Prince 5(4) with Hairer's 4th-order dense output (`contd5`): 6 evaluations of `f`
    /// per accepted step (FSAL).
    #[default]
    Dopri5,
    /// Dormand-Prince 8(5,3) with Hairer's 7th-order dense output (`contd8`): 12 evaluations of
    /// `f` per accepted step (FSAL) and 3 more for the interpolant.
    Dop853,
}

impl Method {
    /// The name used on the command line and in files.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Dopri5 => "dopri5",
            Self::Dop853 => "dop853",
        }
    }

    /// The order of the step's solution, which sets the starting step's exponent.
    fn order(self) -> i32 {
        match self {
            Self::Dopri5 => 5,
            Self::Dop853 => 8,
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Error tolerances of the adaptive step control.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tolerances {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
}

impl Default for Tolerances {
    fn default() -> Self {
        Self {
            rtol: 1e-10,
            atol: 1e-12,
        }
    }
}

/// One accepted step's continuous extension: `x(t)` for `t` in `[t0, t1]`, accurate to the order
/// of the step's own error.
///
/// The coefficient vectors are all a receiver needs to rebuild the plant's interpolant, so a
/// segment can travel between processes and the trigger locates crossings exactly as in-process.
/// `K` is their number: 5 for DOPRI5 (the default, the segment the plant process sends), 8 for
/// DOP853. The count is in the type so that a DOPRI5 segment evaluates and copies its five and
/// nothing more, with no test of the method at run time.
///
/// ```
/// use etic_model::{Dop853, PaperExample, Plant, State, Tolerances};
///
/// let plant = PaperExample::new();
/// let x0 = State::<3>::new(1.0, -1.0, 0.5);
/// let mut integrator = Dop853::new(&plant, 0.0, x0, Tolerances::default());
/// integrator.advance_to(&plant, 0.1).unwrap();
/// let segment = integrator.last_segment().unwrap();
/// // The interpolant meets the integrator's state at the step's end, and x(t) between steps
/// // comes from the segment alone.
/// assert!((segment.eval(segment.t1) - integrator.state()).norm() < 1e-12);
/// let midway = segment.eval((segment.t0 + segment.t1) / 2.0);
/// assert!(midway.iter().all(|v| v.is_finite()));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DenseSegment<const N: usize, const K: usize = 5> {
    /// Start of the step.
    pub t0: f64,
    /// End of the step; may be pulled back below the integrator's step end (see [`Self::truncate`]).
    pub t1: f64,
    /// Length of the step that produced the coefficients.
    pub h: f64,
    /// Hairer's `rcont1..rcont5` (DOPRI5) or `cont(1..8)` (DOP853): with `s = (t - t0)/h`,
    /// `x(t) = c0 + s(c1 + (1-s)(c2 + s(c3 + (1-s)(c4 + ...))))`, the factors alternating to the
    /// last coefficient.
    pub coefficients: [State<N>; K],
}

impl<const N: usize, const K: usize> DenseSegment<N, K> {
    /// A segment of length zero at `(t, x)`: the first sample of a run, or the piece before a
    /// jump that lands exactly where the plant stands.
    pub fn point(t: f64, x: State<N>) -> Self {
        Self {
            t0: t,
            t1: t,
            h: 0.0,
            coefficients: std::array::from_fn(|i| if i == 0 { x } else { State::zeros() }),
        }
    }

    /// The interpolated state at `t`; `t` is clamped into the step so rounding never extrapolates.
    pub fn eval(&self, t: f64) -> State<N> {
        let theta = if self.h > 0.0 {
            ((t - self.t0) / self.h).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let theta1 = 1.0 - theta;
        // Horner's scheme from the innermost coefficient out, unrolled for the constant `K`: for
        // K = 5 the same operations in the same order as Hairer's contd5, for K = 8 as contd8.
        let c = &self.coefficients;
        let mut sum = c[K - 1];
        for k in (0..K - 1).rev() {
            let factor = if k % 2 == 0 { theta } else { theta1 };
            sum = c[k] + sum * factor;
        }
        sum
    }

    /// The state at the start of the step.
    pub fn start(&self) -> State<N> {
        self.coefficients[0]
    }

    /// The state at the (possibly truncated) end of the step.
    pub fn end(&self) -> State<N> {
        self.eval(self.t1)
    }

    /// Shortens the segment to `[t0, t]`, as when an impulse lands inside the step.
    pub fn truncate(&mut self, t: f64) {
        debug_assert!(t >= self.t0 && t <= self.t1);
        self.t1 = t;
    }
}

/// Counters of the integrator's work.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct IntegratorStats {
    /// Accepted steps.
    pub steps: u64,
    /// Rejected step attempts.
    pub rejected: u64,
    /// Evaluations of `f`.
    pub f_evals: u64,
}

/// Why a step could not be taken.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum StepError {
    /// The step size fell below what the floating-point time axis resolves.
    #[error("step size underflow at t = {t} (h = {h:e}): the solution is too stiff or not smooth")]
    StepSizeUnderflow {
        /// Model time of the failure.
        t: f64,
        /// The step size that was too small.
        h: f64,
    },
    /// The state stopped being finite.
    #[error("state is not finite at t = {t}: the solution blew up")]
    NonFinite {
        /// Model time of the failure.
        t: f64,
    },
}

// Dormand-Prince 5(4) tableau and Hairer's dense-output coefficients (DOPRI5, contd5). The nodes
// c_i are not needed: the plants are autonomous, `x' = f(x)`.
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const A71: f64 = 35.0 / 384.0;
const A73: f64 = 500.0 / 1113.0;
const A74: f64 = 125.0 / 192.0;
const A75: f64 = -2187.0 / 6784.0;
const A76: f64 = 11.0 / 84.0;
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;
const D1: f64 = -12715105075.0 / 11282082432.0;
const D3: f64 = 87487479700.0 / 32700410799.0;
const D4: f64 = -10690763975.0 / 1880347072.0;
const D5: f64 = 701980252875.0 / 199316789632.0;
const D6: f64 = -1453857185.0 / 822651844.0;
const D7: f64 = 69997945.0 / 29380423.0;

// Step-size control as in Hairer's DOPRI5: safety factor, growth limits and Lund stabilisation.
const SAFETY: f64 = 0.9;
const MAX_GROWTH: f64 = 10.0;
const MAX_SHRINK: f64 = 5.0;
const BETA: f64 = 0.04;
const EXPO1: f64 = 0.2 - BETA * 0.75;

/// What decides an integrator's next step besides its state: see [`Integrator::controller`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepController {
    /// The next step's size [model s].
    pub next_step: f64,
    /// The last accepted step's error norm (the stabilised controller's memory).
    pub err_old: f64,
}

/// The integrator state: current time and state, the FSAL derivative, the step-size proposal and
/// the last accepted step's interpolant.
///
/// `K`, its segments' coefficient count, is the pair it steps with: 5 for DOPRI5 ([`Dopri5`]),
/// 8 for DOP853 ([`Dop853`]); no other count compiles.
#[derive(Debug, Clone)]
pub struct Integrator<const N: usize, const K: usize = 5> {
    t: f64,
    x: State<N>,
    dx: State<N>,
    h: f64,
    err_old: f64,
    tolerances: Tolerances,
    atol_scale: f64,
    last: Option<DenseSegment<N, K>>,
    stats: IntegratorStats,
}

/// Dormand-Prince 5(4): the integrator of the plant process and the default everywhere.
pub type Dopri5<const N: usize> = Integrator<N, 5>;

/// Dormand-Prince 8(5,3): the one-process simulation's `--method dop853`.
pub type Dop853<const N: usize> = Integrator<N, 8>;

impl<const N: usize, const K: usize> Integrator<N, K> {
    /// The pair of a `K`-coefficient segment; any other `K` fails to compile where it is used.
    pub const METHOD: Method = match K {
        5 => Method::Dopri5,
        8 => Method::Dop853,
        _ => panic!("an integrator's segments carry 5 (DOPRI5) or 8 (DOP853) coefficients"),
    };

    /// Starts at `(t, x)`.
    pub fn new<P: Plant<N>>(plant: &P, t: f64, x: State<N>, tolerances: Tolerances) -> Self {
        let mut me = Self {
            t,
            x,
            dx: State::zeros(),
            h: 0.0,
            err_old: 1e-4,
            tolerances,
            atol_scale: 1.0,
            last: None,
            stats: IntegratorStats::default(),
        };
        me.restart(plant, t, x);
        me
    }

    /// Current model time.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// The pair it steps with.
    pub fn method(&self) -> Method {
        Self::METHOD
    }

    /// Current state.
    pub fn state(&self) -> &State<N> {
        &self.x
    }

    /// The last accepted step's interpolant.
    pub fn last_segment(&self) -> Option<&DenseSegment<N, K>> {
        self.last.as_ref()
    }

    /// Work counters.
    pub fn stats(&self) -> IntegratorStats {
        self.stats
    }

    /// Multiplies the absolute tolerance by `scale` from the next step on: a solution that decays
    /// by orders of magnitude keeps its relative accuracy when the absolute tolerance decays too.
    pub fn set_atol_scale(&mut self, scale: f64) {
        if scale.is_finite() && scale > 0.0 {
            self.atol_scale = scale;
        }
    }

    /// Continues from `(t, x)`: after a state jump, or from a point inside the last step.
    ///
    /// The step size is chosen afresh (Hairer's starting-step heuristic) because the jump may have
    /// changed the solution's scale by orders of magnitude.
    pub fn restart<P: Plant<N>>(&mut self, plant: &P, t: f64, x: State<N>) {
        self.t = t;
        self.x = x;
        let mut dx = State::zeros();
        self.eval(plant, &x, &mut dx);
        self.dx = dx;
        self.h = self.initial_step(plant);
        self.err_old = 1e-4;
    }

    /// The step controller's state: the next step's size [model s] and the last error norm.
    pub fn controller(&self) -> StepController {
        StepController {
            next_step: self.h,
            err_old: self.err_old,
        }
    }

    /// Goes on from `(t, x)` with the step controller of another integrator of the same plant
    /// that stood there: the steps that follow are the other's, bit for bit (the derivative is
    /// recomputed from `x`, as the other's last stage computed it). Nothing is left to rewind into.
    pub fn resume_exactly<P: Plant<N>>(
        &mut self,
        plant: &P,
        t: f64,
        x: State<N>,
        controller: StepController,
    ) {
        self.t = t;
        self.x = x;
        let mut dx = State::zeros();
        self.eval(plant, &x, &mut dx);
        self.dx = dx;
        self.h = controller.next_step;
        self.err_old = controller.err_old;
        self.last = None;
    }

    /// Moves back to time `t` inside `segment`, an accepted step of this integrator's (not
    /// necessarily the last), taking the state from its interpolant as [`Self::rewind_to`] does.
    pub fn rewind_into<P: Plant<N>>(&mut self, plant: &P, segment: &DenseSegment<N, K>, t: f64) {
        self.last = Some(*segment);
        self.rewind_to(plant, t);
    }

    /// Moves back to time `t` inside the last accepted step, taking the state from its interpolant.
    /// Without an accepted step there is nothing to rewind into, and the call does nothing.
    pub fn rewind_to<P: Plant<N>>(&mut self, plant: &P, t: f64) {
        let Some(seg) = self.last.as_mut() else {
            return;
        };
        seg.truncate(t);
        let x = seg.eval(t);
        let h = self.h;
        self.restart(plant, t, x);
        // Keep the proven step size: rewinding does not change the solution's scale.
        self.h = self.h.max(h);
    }

    fn eval<P: Plant<N>>(&mut self, plant: &P, x: &State<N>, dx: &mut State<N>) {
        self.stats.f_evals += 1;
        plant.flow(x, dx);
    }

    fn error_scale(&self, a: &State<N>, b: &State<N>) -> State<N> {
        let Tolerances { rtol, atol } = self.tolerances;
        // Never below the smallest normal f64: a decayed tolerance that reaches subnormals (and
        // then 0, once e^(-bt) underflows near t = 745/b) divides every error estimate by 0.
        let atol = (atol * self.atol_scale).max(f64::MIN_POSITIVE);
        a.zip_map(b, |p, q| atol + rtol * p.abs().max(q.abs()))
    }

    fn initial_step<P: Plant<N>>(&mut self, plant: &P) -> f64 {
        let sk = self.error_scale(&self.x, &self.x);
        let dnf = self.dx.component_div(&sk).norm_squared();
        let dny = self.x.component_div(&sk).norm_squared();
        let h0 = if dnf <= 1e-10 || dny <= 1e-10 {
            1e-6
        } else {
            (dny / dnf).sqrt() * 0.01
        };
        let x1 = self.x + self.dx * h0;
        let mut dx1 = State::zeros();
        self.eval(plant, &x1, &mut dx1);
        let der2 = (dx1 - self.dx).component_div(&sk).norm() / h0;
        let der12 = der2.abs().max(dnf.sqrt());
        let h1 = if der12 <= 1e-15 {
            (h0 * 1e-3).max(1e-6)
        } else {
            (0.01 / der12).powf(1.0 / f64::from(Self::METHOD.order()))
        };
        (100.0 * h0).min(h1)
    }

    /// Takes one accepted step that ends no later than `t_stop` (exactly at it when it is within
    /// reach) and returns the step's interpolant.
    #[inline]
    pub fn step_toward<P: Plant<N>>(
        &mut self,
        plant: &P,
        t_stop: f64,
    ) -> Result<DenseSegment<N, K>, StepError> {
        // A constant: each integrator type compiles to one of the two.
        match Self::METHOD {
            Method::Dopri5 => self.step_dopri5(plant, t_stop),
            Method::Dop853 => self.step_dop853(plant, t_stop),
        }
    }

    /// `coefficients` as the segment's `K`: the same array for the pair's own count (the other
    /// pair's step is never taken by this type, see [`Self::step_toward`]).
    #[inline(always)]
    fn fitted<const M: usize>(coefficients: [State<N>; M]) -> [State<N>; K] {
        std::array::from_fn(|i| coefficients.get(i).copied().unwrap_or_else(State::zeros))
    }

    // One function of about 90 lines, on purpose: one step of Dormand-Prince with its error
    // control (the seven stages, the error estimate, accept or shrink and retry, the dense
    // coefficients), kept together so the optimiser sees the stages and the accepted step's
    // use of them as one body, and the figure `etic-bench sim-speed` measures holds. Its error
    // paths are single `return`s already: there is no cold part worth moving out.
    fn step_dopri5<P: Plant<N>>(
        &mut self,
        plant: &P,
        t_stop: f64,
    ) -> Result<DenseSegment<N, K>, StepError> {
        debug_assert!(t_stop > self.t);
        let mut h = self.h;
        let (mut k2, mut k3, mut k4, mut k5, mut k6, mut k7) = (
            State::zeros(),
            State::zeros(),
            State::zeros(),
            State::zeros(),
            State::zeros(),
            State::zeros(),
        );
        loop {
            let lands_on_stop = self.t + h >= t_stop;
            if lands_on_stop {
                h = t_stop - self.t;
            }
            if h <= self.t.abs().max(1.0) * f64::EPSILON * 4.0 && !lands_on_stop {
                return Err(StepError::StepSizeUnderflow { t: self.t, h });
            }
            let x = self.x;
            let k1 = self.dx;
            self.eval(plant, &(x + k1 * (h * A21)), &mut k2);
            self.eval(plant, &(x + (k1 * A31 + k2 * A32) * h), &mut k3);
            self.eval(plant, &(x + (k1 * A41 + k2 * A42 + k3 * A43) * h), &mut k4);
            self.eval(
                plant,
                &(x + (k1 * A51 + k2 * A52 + k3 * A53 + k4 * A54) * h),
                &mut k5,
            );
            self.eval(
                plant,
                &(x + (k1 * A61 + k2 * A62 + k3 * A63 + k4 * A64 + k5 * A65) * h),
                &mut k6,
            );
            let x_new = x + (k1 * A71 + k3 * A73 + k4 * A74 + k5 * A75 + k6 * A76) * h;
            self.eval(plant, &x_new, &mut k7);
            if !x_new.iter().all(|v| v.is_finite()) || !k7.iter().all(|v| v.is_finite()) {
                return Err(StepError::NonFinite { t: self.t });
            }

            let err_vec = (k1 * E1 + k3 * E3 + k4 * E4 + k5 * E5 + k6 * E6 + k7 * E7) * h;
            let sk = self.error_scale(&x, &x_new);
            let err = (err_vec.component_div(&sk).norm_squared() / N as f64).sqrt();

            let growth_base = err.powf(EXPO1);
            if err <= 1.0 {
                // Lund stabilisation damps the step-size oscillation of plain error-per-step control.
                let fac = (growth_base / self.err_old.powf(BETA) / SAFETY)
                    .clamp(1.0 / MAX_GROWTH, MAX_SHRINK);
                self.err_old = err.max(1e-4);
                let t_new = if lands_on_stop { t_stop } else { self.t + h };
                let ydiff = x_new - x;
                let bspl = k1 * h - ydiff;
                let segment = DenseSegment {
                    t0: self.t,
                    t1: t_new,
                    h,
                    coefficients: Self::fitted([
                        x,
                        ydiff,
                        bspl,
                        ydiff - k7 * h - bspl,
                        (k1 * D1 + k3 * D3 + k4 * D4 + k5 * D5 + k6 * D6 + k7 * D7) * h,
                    ]),
                };
                // A step clipped to the stop time says little about the natural step size; keep
                // the larger of the old proposal and the new one so the next step is not crippled.
                let h_next = h / fac;
                self.h = if lands_on_stop {
                    h_next.max(self.h)
                } else {
                    h_next
                };
                self.t = t_new;
                self.x = x_new;
                self.dx = k7;
                self.stats.steps += 1;
                self.last = Some(segment);
                return Ok(segment);
            }
            self.stats.rejected += 1;
            h /= (growth_base / SAFETY).min(MAX_SHRINK);
            self.h = h;
        }
    }

    /// Integrates to exactly `t_end`, with no jumps on the way.
    pub fn advance_to<P: Plant<N>>(&mut self, plant: &P, t_end: f64) -> Result<(), StepError> {
        while self.t < t_end {
            self.step_toward(plant, t_end)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::PlantConstants;
    use nalgebra::Matrix3;

    /// `x' = M x` with `M` a damped rotation about the z axis: the exact solution is known.
    struct DampedRotation {
        m: Matrix3<f64>,
    }

    impl DampedRotation {
        fn new() -> Self {
            Self {
                m: Matrix3::new(-0.05, -1.0, 0.0, 1.0, -0.05, 0.0, 0.0, 0.0, -0.05),
            }
        }
        fn exact(&self, t: f64, x0: &State<3>) -> State<3> {
            let (s, c) = t.sin_cos();
            let r = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
            r * x0 * (-0.05 * t).exp()
        }
    }

    impl Plant<3> for DampedRotation {
        fn name(&self) -> &'static str {
            "damped-rotation"
        }
        fn flow(&self, x: &State<3>, dx: &mut State<3>) {
            *dx = self.m * x;
        }
        fn impulse(&self, _t: f64, x: &State<3>) -> State<3> {
            -x * 0.5
        }
        fn constants(&self) -> PlantConstants {
            PlantConstants {
                l1: 1.01,
                l2: 0.5,
                mu: 0.0,
                radius: f64::INFINITY,
            }
        }
    }

    /// `x' = x` in one dimension, `x(t) = e^t`.
    struct Growth;
    impl Plant<1> for Growth {
        fn name(&self) -> &'static str {
            "growth"
        }
        fn flow(&self, x: &State<1>, dx: &mut State<1>) {
            *dx = *x;
        }
        fn impulse(&self, _t: f64, x: &State<1>) -> State<1> {
            -x
        }
        fn constants(&self) -> PlantConstants {
            PlantConstants {
                l1: 1.0,
                l2: 0.0,
                mu: 1.0,
                radius: f64::INFINITY,
            }
        }
    }

    #[test]
    fn an_integrator_resumed_with_anothers_controller_takes_the_same_steps_bit_for_bit() {
        let plant = DampedRotation::new();
        let tol = Tolerances::default();
        let mut leader = Dopri5::new(&plant, 0.0, State::<3>::new(1.0, 0.5, -0.2), tol);
        for _ in 0..7 {
            leader.step_toward(&plant, 10.0).unwrap();
        }
        let mut follower = Dopri5::new(&plant, 3.0, State::<3>::new(9.0, 9.0, 9.0), tol);
        follower.resume_exactly(&plant, leader.time(), *leader.state(), leader.controller());
        for _ in 0..50 {
            let (a, b) = (
                leader.step_toward(&plant, 10.0).unwrap(),
                follower.step_toward(&plant, 10.0).unwrap(),
            );
            assert_eq!((a.t0, a.t1, a.h), (b.t0, b.t1, b.h));
            assert_eq!(a.coefficients, b.coefficients);
        }
        assert_eq!(leader.state(), follower.state());
        // Resumed from its state alone (a fresh controller) it would not: the steps differ.
        let mut fresh = Dopri5::new(&plant, leader.time(), *leader.state(), tol);
        let (a, b) = (
            leader.step_toward(&plant, 10.0).unwrap(),
            fresh.step_toward(&plant, 10.0).unwrap(),
        );
        assert_ne!(a.t1, b.t1);
    }

    #[test]
    fn step_ends_match_the_closed_form() {
        let p = DampedRotation::new();
        let x0 = State::<3>::new(1.0, 0.0, 0.5);
        let mut integ = Dopri5::new(&p, 0.0, x0, Tolerances::default());
        integ.advance_to(&p, 10.0).unwrap();
        assert_eq!(integ.time(), 10.0);
        let err = (integ.state() - p.exact(10.0, &x0)).norm();
        assert!(err < 1e-9, "error at t = 10: {err:e}");
    }

    #[test]
    fn dense_output_is_accurate_between_steps() {
        let p = DampedRotation::new();
        let x0 = State::<3>::new(1.0, 0.0, 0.5);
        let mut integ = Dopri5::new(&p, 0.0, x0, Tolerances::default());
        let mut worst: f64 = 0.0;
        while integ.time() < 10.0 {
            let seg = integ.step_toward(&p, 10.0).unwrap();
            for i in 1..10 {
                let t = seg.t0 + (seg.t1 - seg.t0) * i as f64 / 10.0;
                worst = worst.max((seg.eval(t) - p.exact(t, &x0)).norm());
            }
        }
        assert!(worst < 1e-9, "worst interpolation error: {worst:e}");
    }

    #[test]
    fn tighter_tolerance_gives_smaller_error() {
        let x0 = State::<1>::new(1.0);
        let run = |rtol: f64| {
            let mut integ = Dopri5::new(&Growth, 0.0, x0, Tolerances { rtol, atol: 0.0 });
            integ.advance_to(&Growth, 5.0).unwrap();
            ((integ.state()[0] - 5.0_f64.exp()) / 5.0_f64.exp()).abs()
        };
        let loose = run(1e-6);
        let tight = run(1e-11);
        assert!(tight < loose / 100.0, "loose {loose:e}, tight {tight:e}");
        assert!(tight < 1e-9, "tight {tight:e}");
    }

    #[test]
    fn stops_exactly_at_the_stop_time() {
        let x0 = State::<1>::new(1.0);
        let mut integ = Dopri5::new(&Growth, 0.0, x0, Tolerances::default());
        let stop = 0.123456789;
        let mut last = 0.0;
        while integ.time() < stop {
            let seg = integ.step_toward(&Growth, stop).unwrap();
            assert!(seg.t1 <= stop);
            last = seg.t1;
        }
        assert_eq!(last, stop);
        assert_eq!(integ.time(), stop);
    }

    #[test]
    fn jump_and_continue_follows_the_piecewise_solution() {
        // x' = x, x(0) = 1, jump x -> x/2 at t = 1, then on to t = 2: x(2) = e^2 / 2.
        let x0 = State::<1>::new(1.0);
        let mut integ = Dopri5::new(&Growth, 0.0, x0, Tolerances::default());
        integ.advance_to(&Growth, 1.0).unwrap();
        let x = *integ.state() * 0.5;
        integ.restart(&Growth, 1.0, x);
        integ.advance_to(&Growth, 2.0).unwrap();
        let rel = (integ.state()[0] - 2.0_f64.exp() / 2.0).abs() / (2.0_f64.exp() / 2.0);
        assert!(rel < 1e-9, "relative error {rel:e}");
    }

    #[test]
    fn rewind_continues_from_the_interpolant() {
        let x0 = State::<1>::new(1.0);
        let mut integ = Dopri5::new(&Growth, 0.0, x0, Tolerances::default());
        let seg = integ.step_toward(&Growth, 10.0).unwrap();
        let mid = 0.5 * (seg.t0 + seg.t1);
        integ.rewind_to(&Growth, mid);
        assert_eq!(integ.time(), mid);
        assert!((integ.state()[0] - mid.exp()).abs() < 1e-10);
        assert_eq!(integ.last_segment().unwrap().t1, mid);
        integ.advance_to(&Growth, 1.0).unwrap();
        assert!((integ.state()[0] - 1.0_f64.exp()).abs() < 1e-9);
    }

    #[test]
    fn a_scaled_absolute_tolerance_keeps_a_decaying_solution_accurate() {
        // x' = -x from 1e-20: far below atol = 1e-12, so without scaling the error control is
        // blind and the steps grow wild; with the tolerance scaled to the solution it is not.
        struct Decay;
        impl Plant<1> for Decay {
            fn name(&self) -> &'static str {
                "decay"
            }
            fn flow(&self, x: &State<1>, dx: &mut State<1>) {
                *dx = -x;
            }
            fn impulse(&self, _t: f64, x: &State<1>) -> State<1> {
                -x
            }
            fn constants(&self) -> PlantConstants {
                PlantConstants {
                    l1: 1.0,
                    l2: 0.0,
                    mu: 1.0,
                    radius: f64::INFINITY,
                }
            }
        }
        let run = |scale: f64| {
            let x0 = State::<1>::new(1e-20);
            let mut integ = Dopri5::new(&Decay, 0.0, x0, Tolerances::default());
            integ.set_atol_scale(scale);
            integ.restart(&Decay, 0.0, x0);
            integ.advance_to(&Decay, 5.0).unwrap();
            (integ.state()[0] / (1e-20 * (-5.0f64).exp()) - 1.0).abs()
        };
        assert!(run(1e-20) < 1e-8, "{:e}", run(1e-20));
        assert!(run(1.0) > 1e-6, "{:e}", run(1.0));
    }

    #[test]
    fn blow_up_is_reported_not_hidden() {
        struct Cubic;
        impl Plant<1> for Cubic {
            fn name(&self) -> &'static str {
                "cubic"
            }
            fn flow(&self, x: &State<1>, dx: &mut State<1>) {
                dx[0] = x[0] * x[0] * x[0];
            }
            fn impulse(&self, _t: f64, x: &State<1>) -> State<1> {
                -x
            }
            fn constants(&self) -> PlantConstants {
                PlantConstants {
                    l1: 1.0,
                    l2: 0.0,
                    mu: 1.0,
                    radius: 1.0,
                }
            }
        }
        // x' = x^3 from x(0) = 1 escapes at t = 1/2.
        let mut integ = Dopri5::new(&Cubic, 0.0, State::<1>::new(1.0), Tolerances::default());
        assert!(integ.advance_to(&Cubic, 1.0).is_err());
    }

    /// Global error at t = 4 of `x' = M x` (the damped rotation) in fixed steps of `h`: the
    /// tolerances are so loose that no step is rejected or shortened, and each step ends on the
    /// stop time it is given.
    fn fixed_step_error<const K: usize>(h: f64) -> f64 {
        let p = DampedRotation::new();
        let x0 = State::<3>::new(1.0, 0.0, 0.5);
        let loose = Tolerances {
            rtol: 1e3,
            atol: 1e3,
        };
        let mut integ = Integrator::<3, K>::new(&p, 0.0, x0, loose);
        let steps = (4.0 / h).round() as usize;
        for i in 1..=steps {
            let seg = integ.step_toward(&p, i as f64 * h).unwrap();
            assert_eq!(seg.h, h * i as f64 - seg.t0, "a step was not the fixed one");
        }
        assert_eq!(integ.stats().rejected, 0);
        (integ.state() - p.exact(4.0, &x0)).norm()
    }

    /// The worst error of the interpolant over one step of `h` from the exact state at t = 0.3.
    fn one_step_interpolation_error<const K: usize>(h: f64) -> f64 {
        let p = DampedRotation::new();
        let x0 = State::<3>::new(1.0, 0.0, 0.5);
        let t0 = 0.3;
        let loose = Tolerances {
            rtol: 1e3,
            atol: 1e3,
        };
        let mut integ = Integrator::<3, K>::new(&p, t0, p.exact(t0, &x0), loose);
        let seg = integ.step_toward(&p, t0 + h).unwrap();
        assert_eq!(seg.t1, t0 + h);
        (1..20)
            .map(|i| {
                let t = t0 + h * i as f64 / 20.0;
                (seg.eval(t) - p.exact(t, &x0)).norm()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn dop853_converges_with_order_8_on_halving_the_step() {
        let (coarse, fine) = (fixed_step_error::<8>(0.4), fixed_step_error::<8>(0.2));
        let ratio = coarse / fine;
        // 2^8 = 256 for an 8th-order method (a 5th-order one gives 32).
        assert!(
            (200.0..330.0).contains(&ratio),
            "{coarse:e} / {fine:e} = {ratio}"
        );
        assert!(fine < 1e-8, "{fine:e}");
    }

    #[test]
    fn dopri5_converges_with_order_5_on_halving_the_step() {
        let ratio = fixed_step_error::<5>(0.2) / fixed_step_error::<5>(0.1);
        assert!((26.0..40.0).contains(&ratio), "{ratio}");
    }

    #[test]
    fn dop853_dense_output_is_of_order_7() {
        // A 7th-order interpolant is off by O(h^8) inside one step: halving h divides its error
        // by about 2^8.
        let coarse = one_step_interpolation_error::<8>(0.8);
        let fine = one_step_interpolation_error::<8>(0.4);
        let ratio = coarse / fine;
        assert!(
            (180.0..360.0).contains(&ratio),
            "{coarse:e} / {fine:e} = {ratio}"
        );
        // DOPRI5's 4th-order interpolant: O(h^5), a ratio near 32.
        let dopri = one_step_interpolation_error::<5>(0.8) / one_step_interpolation_error::<5>(0.4);
        assert!((24.0..44.0).contains(&dopri), "{dopri}");
    }

    #[test]
    fn dop853_meets_tight_tolerances_in_fewer_steps_than_dopri5() {
        let p = DampedRotation::new();
        let x0 = State::<3>::new(1.0, 0.0, 0.5);
        let tol = Tolerances {
            rtol: 1e-12,
            atol: 1e-14,
        };
        fn run<const K: usize>(p: &DampedRotation, x0: State<3>, tol: Tolerances) -> (f64, u64) {
            let mut integ = Integrator::<3, K>::new(p, 0.0, x0, tol);
            let mut worst: f64 = 0.0;
            while integ.time() < 10.0 {
                let seg = integ.step_toward(p, 10.0).unwrap();
                for i in 1..10 {
                    let t = seg.t0 + (seg.t1 - seg.t0) * i as f64 / 10.0;
                    worst = worst.max((seg.eval(t) - p.exact(t, &x0)).norm());
                }
            }
            (worst, integ.stats().steps)
        }
        let (dop853_err, dop853_steps) = run::<8>(&p, x0, tol);
        let (dopri5_err, dopri5_steps) = run::<5>(&p, x0, tol);
        assert!(dop853_err < 1e-10, "DOP853 between steps: {dop853_err:e}");
        assert!(dopri5_err < 1e-10, "DOPRI5 between steps: {dopri5_err:e}");
        assert!(
            dop853_steps * 3 < dopri5_steps,
            "DOP853 {dop853_steps} steps, DOPRI5 {dopri5_steps}"
        );
    }

    #[test]
    fn dop853_stops_jumps_and_rewinds_as_dopri5_does() {
        let x0 = State::<1>::new(1.0);
        let mut integ = Dop853::new(&Growth, 0.0, x0, Tolerances::default());
        integ.advance_to(&Growth, 1.0).unwrap();
        assert_eq!(integ.time(), 1.0);
        let x = *integ.state() * 0.5;
        integ.restart(&Growth, 1.0, x);
        let seg = integ.step_toward(&Growth, 10.0).unwrap();
        let mid = 0.5 * (seg.t0 + seg.t1);
        integ.rewind_to(&Growth, mid);
        assert!((integ.state()[0] - mid.exp() / 2.0).abs() < 1e-10 * mid.exp());
        integ.advance_to(&Growth, 2.0).unwrap();
        let rel = (integ.state()[0] - 2.0_f64.exp() / 2.0).abs() / (2.0_f64.exp() / 2.0);
        assert!(rel < 1e-10, "relative error {rel:e}");
    }

    #[test]
    fn a_dopri5_segment_holds_its_five_coefficients_and_no_more() {
        // The plant process's segment, copied per step and evaluated by the trigger about five
        // times per step: DOP853's eight would widen every copy and evaluation (issue 27).
        let f64s = |n: usize| n * std::mem::size_of::<f64>();
        assert_eq!(std::mem::size_of::<DenseSegment<3>>(), f64s(3 + 5 * 3));
        assert_eq!(std::mem::size_of::<DenseSegment<3, 8>>(), f64s(3 + 8 * 3));
        assert_eq!(Dopri5::<3>::METHOD, Method::Dopri5);
        assert_eq!(Dop853::<3>::METHOD, Method::Dop853);
    }

    #[test]
    fn segments_evaluate_as_contd5_and_contd8() {
        // The generic Horner loop is Hairer's two formulas, operation for operation, bit for bit.
        let p = DampedRotation::new();
        let x0 = State::<3>::new(1.0, 0.0, 0.5);
        let five = Dopri5::new(&p, 0.0, x0, Tolerances::default())
            .step_toward(&p, 10.0)
            .unwrap();
        let eight = Dop853::new(&p, 0.0, x0, Tolerances::default())
            .step_toward(&p, 10.0)
            .unwrap();
        let [r1, r2, r3, r4, r5] = five.coefficients;
        let [c0, c1, c2, c3, c4, c5, c6, c7] = eight.coefficients;
        for i in 0..=10 {
            let s = f64::from(i) / 10.0;
            let t = five.t0 + five.h * s;
            let theta = ((t - five.t0) / five.h).clamp(0.0, 1.0);
            let theta1 = 1.0 - theta;
            let contd5 = r1 + (r2 + (r3 + (r4 + r5 * theta1) * theta) * theta1) * theta;
            assert_eq!(five.eval(t), contd5);
            let t = eight.t0 + eight.h * s;
            let s = ((t - eight.t0) / eight.h).clamp(0.0, 1.0);
            let s1 = 1.0 - s;
            let conpar = c4 + (c5 + (c6 + c7 * s) * s1) * s;
            let contd8 = c0 + (c1 + (c2 + (c3 + conpar * s1) * s) * s1) * s;
            assert_eq!(eight.eval(t), contd8);
        }
    }
}

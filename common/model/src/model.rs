//! The plant abstraction (flow `f`, impulse `g(t_k, x)`, Lyapunov candidate `V`, the assumptions'
//! constants) and the paper's Section V example built on it.

use crate::norms::spectral_norm;
use nalgebra::{Matrix3, SVector};

/// A state vector of dimension `N`.
pub type State<const N: usize> = SVector<f64, N>;

/// Constants of Assumptions II.1 and II.2 on the ball `B(R)`.
///
/// `V` is taken to be the Euclidean norm (so `alpha1 = alpha2 = identity`), as in every example of
/// the paper; `R = f64::INFINITY` means the assumptions hold globally.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantConstants {
    /// `||f(x)|| <= L1 ||x||`.
    pub l1: f64,
    /// `||x + g(x)|| <= L2 ||x||`.
    pub l2: f64,
    /// `D+V <= mu V`.
    pub mu: f64,
    /// Radius of the ball on which the assumptions hold.
    pub radius: f64,
}

impl PlantConstants {
    /// `rho(tau) = L2 + sqrt(tau L1 (e^{2 L1 tau} - 1) / 2)`, the proof's bound (eq. `y+g(x)`) on
    /// `V(y + g(x)) / V(x)` when the impulse lands `tau` after the snapshot.
    pub fn rho(&self, tau: f64) -> f64 {
        // exp_m1 keeps the small-tau limit accurate: rho(0) is exactly L2.
        self.l2 + (tau * self.l1 * (2.0 * self.l1 * tau).exp_m1() / 2.0).sqrt()
    }
}

/// A plant `x' = f(x)` with impulses `x(t_k + tau) = x((t_k + tau)^-) + g(t_k, x(t_k))`.
pub trait Plant<const N: usize> {
    /// Short name for reports.
    fn name(&self) -> &'static str;
    /// The vector field `f`, written into `dx` so the integrator's hot loop allocates nothing.
    fn flow(&self, x: &State<N>, dx: &mut State<N>);
    /// The control `u = g(t_k, x(t_k))` computed at the event time; the actuator adds it later.
    fn impulse(&self, t_event: f64, x: &State<N>) -> State<N>;
    /// The Lyapunov candidate `V`.
    fn lyapunov(&self, x: &State<N>) -> f64 {
        x.norm()
    }
    /// The assumptions' constants.
    fn constants(&self) -> PlantConstants;
}

/// The paper's Section V example: `x' = A x + B h(x)`, `g(t, x) = C(t) x`, `V = ||x||`.
#[derive(Debug, Clone)]
pub struct PaperExample {
    a: Matrix3<f64>,
    b: Matrix3<f64>,
    constants: PlantConstants,
}

impl Default for PaperExample {
    fn default() -> Self {
        Self::new()
    }
}

impl PaperExample {
    /// The example with the paper's matrices and the paper's constants: `L1 = ||A|| + ||B||` is
    /// computed, never typed in (etic's certified, tighter ones are
    /// [`crate::certified_linear`]'s, which the theorems use by default).
    pub fn new() -> Self {
        let a = -Matrix3::identity();
        let b = Matrix3::new(1.25, -3.2, -3.2, -3.2, 1.1, -4.4, -3.2, 4.4, 1.0);
        // The paper's matrices are small constants, so their norms exist; were one not to, NaN
        // would make every condition fail rather than pass.
        let norm = |m: &Matrix3<f64>| spectral_norm(m).unwrap_or(f64::NAN);
        let l1 = norm(&a) + norm(&b);
        let constants = PlantConstants {
            l1,
            // ||I + C(t)|| <= 2/5 for every t: I + C(t) has the single entries -0.4 cos, -0.4 sin.
            l2: 0.4,
            mu: l1,
            radius: f64::INFINITY,
        };
        Self { a, b, constants }
    }

    /// The impulse gain `C(t)`.
    pub fn gain(t: f64) -> Matrix3<f64> {
        use std::f64::consts::PI;
        Matrix3::new(
            -1.0,
            0.0,
            -0.4 * (PI * t).cos(),
            0.0,
            -1.0 - 0.4 * (PI * t).sin(),
            0.0,
            -0.4 * (2.0 * t).sin(),
            0.0,
            -1.0,
        )
    }
}

/// The saturation `q(z) = (|z + 1| - |z - 1|) / 2`, i.e. `z` clamped to `[-1, 1]`.
fn saturate(z: f64) -> f64 {
    z.clamp(-1.0, 1.0)
}

impl Plant<3> for PaperExample {
    fn name(&self) -> &'static str {
        "paper-example"
    }

    fn flow(&self, x: &State<3>, dx: &mut State<3>) {
        let h = x.map(saturate);
        *dx = self.a * x + self.b * h;
    }

    fn impulse(&self, t_event: f64, x: &State<3>) -> State<3> {
        Self::gain(t_event) * x
    }

    fn constants(&self) -> PlantConstants {
        self.constants
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn l1_matches_the_paper() {
        let l1 = PaperExample::new().constants().l1;
        assert!((l1 - 8.0098581551).abs() < 1e-9, "L1 = {l1}");
    }

    #[test]
    fn rho_matches_the_paper_for_both_delays() {
        let c = PaperExample::new().constants();
        assert!((c.rho(0.05) - 0.8958324081).abs() < 1e-9);
        assert!((c.rho(0.04) - 0.7792800935).abs() < 1e-9);
        assert_eq!(c.rho(0.0), 0.4);
    }

    #[test]
    fn gain_keeps_i_plus_c_within_l2() {
        for i in 0..2000 {
            let t = i as f64 * 0.01;
            let m = Matrix3::identity() + PaperExample::gain(t);
            assert!(spectral_norm(&m).unwrap() <= 0.4 + 1e-12, "t = {t}");
        }
    }

    #[test]
    fn flow_is_linear_near_the_origin() {
        let p = PaperExample::new();
        let x = State::<3>::new(0.1, -0.2, 0.3);
        let mut dx = State::<3>::zeros();
        p.flow(&x, &mut dx);
        let expected = (p.a + p.b) * x;
        assert!((dx - expected).norm() < 1e-15);
    }

    #[test]
    fn saturation_is_the_papers_q() {
        for z in [-3.0, -1.0, -0.5, 0.0, 0.7, 1.0, 2.5] {
            let q = ((z + 1.0_f64).abs() - (z - 1.0_f64).abs()) / 2.0;
            assert_eq!(saturate(z), q);
        }
    }
}

//! The description of the linear-with-saturation family `x' = A x + B h(x)`, `dx = C(t) x`: its
//! matrices, the impulse gain's entries, the paper's Section V example as a member, and the error
//! naming a matrix whose constants are not finite. Both the closed-form constants
//! ([`crate::plants`]) and the certified ones ([`crate::certified_linear`]) read it.

use crate::norms::NormError;

/// One entry of the impulse gain `C(t)`: `value + amplitude * sin(omega * t + phase)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GainEntry {
    /// The constant part.
    pub value: f64,
    /// Amplitude of the sinusoid.
    pub amplitude: f64,
    /// Angular frequency [rad per model s].
    pub omega: f64,
    /// Phase [rad]; `pi/2` makes it a cosine.
    pub phase: f64,
}

impl GainEntry {
    /// The entry at time `t`.
    pub fn at(&self, t: f64) -> f64 {
        if self.amplitude == 0.0 {
            self.value
        } else {
            self.value + self.amplitude * (self.omega * t + self.phase).sin()
        }
    }
}

/// `x' = A x + B h(x)`, `dx = C(t) x`, `V = ||x||`, with `h` the saturation `q` or the identity.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearSpec {
    /// The dimension.
    pub dim: usize,
    /// `A`, row-major.
    pub a: Vec<f64>,
    /// `B`, row-major.
    pub b: Vec<f64>,
    /// Whether `h` is the paper's saturation `q(z) = clamp(z, -1, 1)` (else the identity).
    pub saturation: bool,
    /// `C(t)`, row-major.
    pub c: Vec<GainEntry>,
}

impl LinearSpec {
    /// The paper's Section V example as a member of the family: `A = -I`, its `B`, the
    /// saturation, and `C(t)` with the cosine written as a sine of phase `pi/2`.
    pub fn paper() -> Self {
        use std::f64::consts::{FRAC_PI_2, PI};
        let e = |value: f64| GainEntry {
            value,
            ..Default::default()
        };
        let s = |value: f64, amplitude: f64, omega: f64, phase: f64| GainEntry {
            value,
            amplitude,
            omega,
            phase,
        };
        LinearSpec {
            dim: 3,
            a: vec![-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0],
            b: vec![1.25, -3.2, -3.2, -3.2, 1.1, -4.4, -3.2, 4.4, 1.0],
            saturation: true,
            c: vec![
                e(-1.0),
                e(0.0),
                s(0.0, -0.4, PI, FRAC_PI_2),
                e(0.0),
                s(-1.0, -0.4, PI, 0.0),
                e(0.0),
                s(0.0, -0.4, 2.0, 0.0),
                e(0.0),
                e(-1.0),
            ],
        }
    }
}

/// A plant's constants are not finite numbers: which matrix, and why.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("{matrix}: {source}")]
pub struct PlantConstantsError {
    /// The scenario file's key of the matrix (or `a + b`, `c` for sums).
    pub matrix: &'static str,
    /// Why.
    pub source: NormError,
}

//! The constants in a weighted norm `V(x) = ||S x||`, `P = S^T S`: the system is certified in the
//! coordinates `z` with `x = T z`, `T` the computed inverse of `S`, and the constants are carried
//! back to `V` with `delta >= ||S T - I||_2` bounded rigorously (`T` is not exactly `S^-1`):
//!
//! - `||S f(x)|| = ||F(z)|| <= L1' ||z||` and `||z|| <= ||S x|| / (1 - delta)`: `L1 <= L1' / (1 - delta)`.
//! - `S (x + g) = z + G(z) + (S T - I) z`: `L2 <= (L2' + delta) / (1 - delta)`.
//! - `<S x, S f(x)> = <z, F(z)> + <(S T - I) z, F(z)> <= (mu' + delta L1') ||z||^2`, then divided by
//!   `(1 - delta)^2` where that is positive and by `(1 + delta)^2` where negative.
//! - The ball `{x : ||S x|| <= R}` lies in `{z : ||z|| <= R / (1 - delta)}`, where `z` is certified.
//!
//! The lower bounds are carried back the other way (`L1 >= L1'_lower / (1 + delta)`, ...), and the
//! witnesses are given in `x`.

use nalgebra::DMatrix;

use crate::certify::{
    certify_with_progress, Bound, Certificate, CertifyError, CertifyOptions, Progress,
};
use crate::interval::{add_up, Interval};
use crate::matrix::spectral_norm_upper;
use crate::system::System;

/// Why a weight `P` cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WeightError {
    /// `P` has another size than the system.
    #[error("p is {found} entries, expected {n} x {n} for a system of dimension {n}")]
    Size {
        /// The system's dimension.
        n: usize,
        /// Entries given.
        found: usize,
    },
    /// `P` is not symmetric.
    #[error("p is not symmetric: p[{i}][{j}] = {a} but p[{j}][{i}] = {b}")]
    NotSymmetric {
        /// Row (1-based).
        i: usize,
        /// Column (1-based).
        j: usize,
        /// `p[i][j]`.
        a: f64,
        /// `p[j][i]`.
        b: f64,
    },
    /// `P` is not positive definite (its Cholesky factorisation fails).
    #[error("p is not positive definite: V(x) = sqrt(x' P x) must be a norm")]
    NotPositiveDefinite,
    /// The linearisation at the origin is not Hurwitz: no `P` solves the Lyapunov equation.
    #[error("the linearisation J0 = J_f(0, 0) has an eigenvalue with real part {0} >= 0: it is not Hurwitz, so J0' P + P J0 = -I has no positive definite solution; give p explicitly")]
    NotHurwitz(f64),
    /// `S` is so ill-conditioned that its computed inverse is not close to one.
    #[error("p is too ill-conditioned: ||S T - I|| may be {0}, at least 0.5, for its Cholesky factor S and T = S^-1 as computed")]
    IllConditioned(f64),
}

/// The norm `V(x) = ||S x||` with `P = S^T S`, ready to certify with.
#[derive(Debug, Clone, PartialEq)]
pub struct WeightedNorm {
    n: usize,
    p: Vec<f64>,
    s: Vec<f64>,
    t: Vec<f64>,
    delta: f64,
}

impl WeightedNorm {
    /// From `P`, `n x n` row-major, symmetric positive definite.
    pub fn from_p(n: usize, p: &[f64]) -> Result<Self, WeightError> {
        if p.len() != n * n {
            return Err(WeightError::Size { n, found: p.len() });
        }
        for i in 0..n {
            for j in i + 1..n {
                if p[i * n + j] != p[j * n + i] {
                    return Err(WeightError::NotSymmetric {
                        i: i + 1,
                        j: j + 1,
                        a: p[i * n + j],
                        b: p[j * n + i],
                    });
                }
            }
        }
        let chol = DMatrix::from_row_slice(n, n, p)
            .cholesky()
            .ok_or(WeightError::NotPositiveDefinite)?;
        // P = L L^T, so S = L^T gives P = S^T S.
        let s_matrix = chol.l().transpose();
        let t_matrix = s_matrix
            .clone()
            .try_inverse()
            .ok_or(WeightError::NotPositiveDefinite)?;
        let s: Vec<f64> = (0..n * n).map(|k| s_matrix[(k / n, k % n)]).collect();
        let t: Vec<f64> = (0..n * n).map(|k| t_matrix[(k / n, k % n)]).collect();
        let delta = product_minus_identity_norm(n, &s, &t);
        if delta.is_nan() || delta >= 0.5 {
            return Err(WeightError::IllConditioned(delta));
        }
        Ok(WeightedNorm {
            n,
            p: p.to_vec(),
            s,
            t,
            delta,
        })
    }

    /// `P` solving `J0^T P + P J0 = -I` for the linearisation `J0 = J_f(0, 0)` of the system,
    /// where `J0` is Hurwitz.
    pub fn lyapunov(system: &System) -> Result<Self, WeightError> {
        let n = system.dim();
        let mut j0 = vec![0.0; n * n];
        system.jf_evaluator().eval(0.0, &vec![0.0; n], &mut j0);
        let j = DMatrix::from_row_slice(n, n, &j0);
        let largest_real = j
            .complex_eigenvalues()
            .iter()
            .map(|e| e.re)
            .fold(f64::NEG_INFINITY, f64::max);
        if largest_real.is_nan() || largest_real >= 0.0 {
            return Err(WeightError::NotHurwitz(largest_real));
        }
        // vec(J^T P + P J) = (I (x) J^T + J^T (x) I) vec(P) for column-major vec.
        let id = DMatrix::<f64>::identity(n, n);
        let system_matrix = id.kronecker(&j.transpose()) + j.transpose().kronecker(&id);
        let rhs = nalgebra::DVector::from_iterator(
            n * n,
            (0..n * n).map(|k| if k % (n + 1) == 0 { -1.0 } else { 0.0 }),
        );
        let solution = system_matrix
            .lu()
            .solve(&rhs)
            .ok_or(WeightError::NotHurwitz(largest_real))?;
        let p = DMatrix::from_column_slice(n, n, solution.as_slice());
        // Symmetric up to rounding: made exactly so.
        let p: Vec<f64> = (0..n * n)
            .map(|k| 0.5 * (p[(k / n, k % n)] + p[(k % n, k / n)]))
            .collect();
        WeightedNorm::from_p(n, &p)
    }

    /// `P`, row-major: `V(x) = sqrt(x' P x)` (as given, or as solved and made symmetric).
    pub fn weight(&self) -> &[f64] {
        &self.p
    }

    /// The dimension `n`.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// `S`, row-major: `V(x) = ||S x||`.
    pub fn factor(&self) -> &[f64] {
        &self.s
    }

    /// The rigorous bound of `||S T - I||_2` the constants are carried back with.
    pub fn delta(&self) -> f64 {
        self.delta
    }
}

/// `||S T - I||_2`, an upper bound, by interval arithmetic.
fn product_minus_identity_norm(n: usize, s: &[f64], t: &[f64]) -> f64 {
    let mut m = vec![Interval::point(0.0); n * n];
    for i in 0..n {
        for j in 0..n {
            let start = Interval::point(if i == j { -1.0 } else { 0.0 });
            m[i * n + j] = (0..n)
                .try_fold(start, |acc, k| {
                    acc.plus(Interval::point(s[i * n + k]).times(Interval::point(t[k * n + j]))?)
                })
                .unwrap_or(Interval::ENTIRE);
        }
    }
    spectral_norm_upper(n, &m)
}

/// Certifies `L1`, `mu`, `L2` for `V(x) = ||S x||` on the ball `{x : V(x) <= R}`.
pub fn certify_weighted(
    system: &System,
    norm: &WeightedNorm,
    options: &CertifyOptions,
) -> Result<Certificate, CertifyError> {
    certify_weighted_with_progress(system, norm, options, &mut |_| {})
}

/// [`certify_weighted`], calling `progress` as [`crate::certify::certify_with_progress`] does.
pub fn certify_weighted_with_progress(
    system: &System,
    norm: &WeightedNorm,
    options: &CertifyOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Certificate, CertifyError> {
    // Refusals about the origin name the formulas as written, not their combinations in z.
    crate::certify::check_options(options)?;
    crate::certify::check_equilibrium(system, options)?;
    let d = norm.delta;
    let z_system = system.in_coordinates(&norm.s, &norm.t);
    let shrink = 1.0 - d;
    let radius = if options.radius.is_finite() {
        up(options.radius / shrink)
    } else {
        options.radius
    };
    let c = certify_with_progress(
        &z_system,
        &CertifyOptions {
            radius,
            ..options.clone()
        },
        progress,
    )?;
    let in_x = |b: &Bound| -> Vec<f64> {
        (0..norm.n)
            .map(|i| {
                (0..norm.n)
                    .map(|j| norm.t[i * norm.n + j] * b.witness_x[j])
                    .sum()
            })
            .collect()
    };
    let l1_upper = up(c.l1.upper / shrink);
    let l1 = Bound {
        upper: l1_upper,
        lower: down(c.l1.lower / (1.0 + d)),
        witness_x: in_x(&c.l1),
        ..c.l1.clone()
    };
    let l2 = Bound {
        upper: up(add_up(c.l2.upper, d) / shrink),
        lower: down((c.l2.lower - d) / (1.0 + d)).max(0.0),
        witness_x: in_x(&c.l2),
        ..c.l2.clone()
    };
    let mu_numerator = add_up(c.mu.upper, up(d * c.l1.upper));
    let mu_upper = if mu_numerator >= 0.0 {
        up(mu_numerator / (shrink * shrink))
    } else {
        up(mu_numerator / ((1.0 + d) * (1.0 + d)))
    };
    let mu_low_numerator = c.mu.lower - d * c.l1.upper;
    let mu_lower = if mu_low_numerator >= 0.0 {
        mu_low_numerator / ((1.0 + d) * (1.0 + d))
    } else {
        mu_low_numerator / (shrink * shrink)
    };
    let mu = Bound {
        upper: mu_upper,
        lower: down(mu_lower),
        witness_x: in_x(&c.mu),
        ..c.mu.clone()
    };
    Ok(Certificate { l1, mu, l2 })
}

/// Rounded up by a few ulps: the few `f64` operations of the carrying back.
fn up(v: f64) -> f64 {
    v.next_up().next_up().next_up()
}

/// Rounded down by a few ulps.
fn down(v: f64) -> f64 {
    v.next_down().next_down().next_down()
}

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
use crate::interval::{add_down, add_up, mul_up, Interval};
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
    let radius = if options.radius.is_finite() {
        radius_in_z(options.radius, d)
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
    let l1 = Bound {
        upper: l1_upper(c.l1.upper, d),
        lower: l1_lower(c.l1.lower, d),
        witness_x: in_x(&c.l1),
        ..c.l1.clone()
    };
    let l2 = Bound {
        upper: l2_upper(c.l2.upper, d),
        lower: l2_lower(c.l2.lower, d),
        witness_x: in_x(&c.l2),
        ..c.l2.clone()
    };
    let mu = Bound {
        upper: mu_upper(c.mu.upper, c.l1.upper, d),
        lower: mu_lower(c.mu.lower, c.l1.upper, d),
        witness_x: in_x(&c.mu),
        ..c.mu.clone()
    };
    Ok(Certificate { l1, mu, l2 })
}

/// `1 - d` and `1 + d`, enclosed.
fn shrink_and_grow(d: f64) -> (Interval, Interval) {
    let (one, d) = (Interval::point(1.0), Interval::point(d));
    (
        one.minus(d).unwrap_or(Interval::ENTIRE),
        one.plus(d).unwrap_or(Interval::ENTIRE),
    )
}

/// `a / b` rounded up and rounded down (`b` positive).
fn quotient(a: f64, b: Interval) -> Interval {
    Interval::point(a).over(b).unwrap_or(Interval::ENTIRE)
}

/// `R / (1 - d)`, rounded up: the radius in `z` of the ball `V(x) <= R`.
fn radius_in_z(radius: f64, d: f64) -> f64 {
    quotient(radius, shrink_and_grow(d).0).hi
}

/// `L1 <= L1' / (1 - d)`, rounded up.
pub(crate) fn l1_upper(l1: f64, d: f64) -> f64 {
    quotient(l1, shrink_and_grow(d).0).hi
}

fn l1_lower(l1: f64, d: f64) -> f64 {
    quotient(l1, shrink_and_grow(d).1).lo
}

/// `L2 <= (L2' + d) / (1 - d)`, rounded up.
pub(crate) fn l2_upper(l2: f64, d: f64) -> f64 {
    quotient(add_up(l2, d), shrink_and_grow(d).0).hi
}

fn l2_lower(l2: f64, d: f64) -> f64 {
    quotient(add_down(l2, -d), shrink_and_grow(d).1).lo.max(0.0)
}

/// `mu <= (mu' + d L1') / (1 - d)^2` where that is positive, `/ (1 + d)^2` where negative.
pub(crate) fn mu_upper(mu: f64, l1: f64, d: f64) -> f64 {
    over_square_up(add_up(mu, mul_up(d, l1)), d)
}

/// `a / (1 - d)^2` for `a >= 0`, `a / (1 + d)^2` for `a < 0`, rounded up: the larger value
/// over the smaller square where `a` is positive, over the larger where it is negative.
fn over_square_up(a: f64, d: f64) -> f64 {
    let (shrink, grow) = shrink_and_grow(d);
    let base = if a >= 0.0 { shrink } else { grow };
    quotient(a, base.powi(2).unwrap_or(Interval::ENTIRE)).hi
}

fn mu_lower(mu: f64, l1: f64, d: f64) -> f64 {
    let (shrink, grow) = shrink_and_grow(d);
    let numerator = add_down(mu, -mul_up(d, l1));
    let base = if numerator >= 0.0 { grow } else { shrink };
    quotient(numerator, base.powi(2).unwrap_or(Interval::ENTIRE)).lo
}

#[cfg(test)]
mod tests {
    //! The carrying back checked in exact arithmetic: `d`, the bounds and the results are
    //! `f64`, so `result (1 - d)^k >= bound` is a comparison of integers times powers of two.

    use super::*;

    /// `m 2^e` of a finite nonzero `f64`'s magnitude.
    fn parts(v: f64) -> (u128, i32) {
        let bits = v.abs().to_bits();
        let exp = ((bits >> 52) & 0x7ff) as i32;
        let mant = u128::from(bits & ((1u64 << 52) - 1));
        if exp == 0 {
            (mant, -1074)
        } else {
            (mant | 1 << 52, exp - 1075)
        }
    }

    /// A number `hi 2^128 + lo`.
    type Wide = (u128, u128);

    fn mul(a: u128, b: u128) -> Wide {
        let mask = u128::from(u64::MAX);
        let (a1, a0, b1, b0) = (a >> 64, a & mask, b >> 64, b & mask);
        let (p00, p01, p10, p11) = (a0 * b0, a0 * b1, a1 * b0, a1 * b1);
        let mid = (p00 >> 64) + (p01 & mask) + (p10 & mask);
        (
            p11 + (p01 >> 64) + (p10 >> 64) + (mid >> 64),
            (p00 & mask) | (mid << 64),
        )
    }

    fn shl((hi, lo): Wide, s: u32) -> Wide {
        assert!(s < 128 && hi >> (127 - s) >> 1 == 0, "shift {s} overflows");
        if s == 0 {
            (hi, lo)
        } else {
            ((hi << s) | (lo >> (128 - s)), lo << s)
        }
    }

    /// `|v| (1 +- d)^k` against `|b|` exactly, `d = D 2^-62` (`d < 0.5`), `k` 1 or 2.
    fn scaled_cmp(v: f64, d: f64, plus: bool, k: u32, b: f64) -> std::cmp::Ordering {
        let big_d = (d * 2f64.powi(62)) as u128;
        assert_eq!(
            big_d as f64 * 2f64.powi(-62),
            d,
            "d must be a multiple of 2^-62"
        );
        let factor = if plus {
            (1u128 << 62) + big_d
        } else {
            (1u128 << 62) - big_d
        };
        let factor = if k == 2 { factor * factor } else { factor };
        let (mv, ev) = parts(v);
        let (mb, eb) = parts(b);
        // mv 2^ev factor 2^(-62 k)  against  mb 2^eb
        let lhs = mul(mv, factor);
        let shift = ev - 62 * k as i32 - eb;
        if shift >= 0 {
            shl(lhs, shift as u32).cmp(&(0, mb))
        } else {
            lhs.cmp(&shl((0, mb), (-shift) as u32))
        }
    }

    /// xorshift64*, the tests' own randomness.
    fn next(state: &mut u64) -> f64 {
        *state ^= *state >> 12;
        *state ^= *state << 25;
        *state ^= *state >> 27;
        (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Every upper bound carried back is at least its exact value, for `d` over `[0, 0.5)`
    /// (where `1 - d` and its square round the most) and bounds over several binades.
    #[test]
    fn carried_back_upper_bounds_are_at_least_the_exact_ones() {
        let mut state = 0xca11u64;
        for k in 0..400_000 {
            // Half the cases near 0.5, where 1 - d is near 0.5 and rounds relatively the most.
            let spread = if k % 2 == 0 { 0.5 } else { 0.05 };
            let d = ((0.5 - spread * next(&mut state)) * 2f64.powi(62)).floor() * 2f64.powi(-62);
            let value =
                (0.5 + 3.5 * next(&mut state)) * 2f64.powi((next(&mut state) * 20.0) as i32 - 10);
            // L1' / (1 - d): result (1 - d) >= L1'.
            assert!(
                scaled_cmp(l1_upper(value, d), d, false, 1, value).is_ge(),
                "L1 {value} d {d}"
            );
            // mu's numerator / (1 - d)^2 where it is >= 0 (mu_upper's numerator is an upper
            // bound by add_up and mul_up).
            let positive = over_square_up(value, d);
            assert!(
                scaled_cmp(positive, d, false, 2, value).is_ge(),
                "mu {value} d {d}"
            );
            // / (1 + d)^2 where it is < 0: |result| (1 + d)^2 <= |numerator|.
            let negative = over_square_up(-value, d);
            assert!(
                negative >= 0.0 || scaled_cmp(negative, d, true, 2, value).is_le(),
                "mu {} d {d}",
                -value
            );
            assert!(
                scaled_cmp(radius_in_z(value, d), d, false, 1, value).is_ge(),
                "R {value} d {d}"
            );
        }
    }
}

//! Rigorous upper bounds of `||M||_2` and of `lambda_max((M + M^T) / 2)` over every matrix `M` of
//! an interval matrix, row-major `n x n`.
//!
//! An eigen-solver's answer is only an estimate. Each point bound here is an estimate `c` checked
//! by a proof: `c^2 I - C^T C` (or `c I - S`) positive definite, shown by a Cholesky factorisation
//! carried out in interval arithmetic with outward rounding. If every pivot's interval is
//! positive, the exact Cholesky of every symmetric matrix in the interval matrix succeeds, so each
//! is positive definite; the exact `C^T C` is in the interval matrix computed for it. The margin
//! over the estimate starts at 1e-12 relative and grows until the proof goes through; the
//! Frobenius norm (or Gershgorin's discs) is the fallback, sound without a proof.
//!
//! An interval matrix is split as midpoint `C` plus a remainder `|E| <= R` entry-wise; then
//! `||M||_2 <= ||C||_2 + ||R||_2` and, by Weyl, `lambda_max(S) <= lambda_max(S_c) + ||R_s||_2`, with
//! the remainder's norms bounded by `sqrt(||R||_1 ||R||_inf)` (for a symmetric `R`, `||R||_inf`).

use nalgebra::DMatrix;

use crate::interval::{add_up, mul_up, sub_up, Interval};

/// `sup ||M||_2` over `M` in `m`, an upper bound (infinite if an entry is unbounded).
pub fn spectral_norm_upper(n: usize, m: &[Interval]) -> f64 {
    if m.iter().any(|e| !e.is_bounded()) {
        return f64::INFINITY;
    }
    let (c, r) = mid_rad(m);
    add_up(point_norm_upper(n, &c), remainder_norm_upper(n, &r))
}

/// `sup lambda_max((M + M^T) / 2)` over `M` in `m`, an upper bound.
pub fn sym_lambda_max_upper(n: usize, m: &[Interval]) -> f64 {
    if m.iter().any(|e| !e.is_bounded()) {
        return f64::INFINITY;
    }
    let s = symmetric_part(n, m);
    let (c, r) = mid_rad(&s);
    // R is symmetric and non-negative: its norm is its spectral radius, at most its largest row sum.
    let radius = (0..n)
        .map(|i| {
            r[i * n..(i + 1) * n]
                .iter()
                .fold(0.0, |acc, &v| add_up(acc, v))
        })
        .fold(0.0, f64::max);
    add_up(point_lambda_max_upper(n, &c), radius)
}

/// The interval matrix `(M + M^T) / 2`, exactly symmetric.
pub(crate) fn symmetric_part(n: usize, m: &[Interval]) -> Vec<Interval> {
    let half = Interval::point(0.5);
    let mut s = vec![Interval::point(0.0); n * n];
    for i in 0..n {
        for j in i..n {
            let v = m[i * n + j]
                .plus(m[j * n + i])
                .and_then(|v| v.times(half))
                .unwrap_or(Interval::ENTIRE);
            s[i * n + j] = v;
            s[j * n + i] = v;
        }
    }
    s
}

/// Midpoints and radii rounded up: every entry lies in `[c - r, c + r]`.
fn mid_rad(m: &[Interval]) -> (Vec<f64>, Vec<f64>) {
    let c: Vec<f64> = m.iter().map(|e| e.mid()).collect();
    let r = m
        .iter()
        .zip(&c)
        .map(|(e, &c)| sub_up(e.hi, c).max(sub_up(c, e.lo)))
        .collect();
    (c, r)
}

/// `sqrt(||R||_1 ||R||_inf)`, rounded up, for a non-negative `R`.
fn remainder_norm_upper(n: usize, r: &[f64]) -> f64 {
    let row = (0..n)
        .map(|i| (0..n).fold(0.0, |acc, j| add_up(acc, r[i * n + j])))
        .fold(0.0, f64::max);
    let col = (0..n)
        .map(|j| (0..n).fold(0.0, |acc, i| add_up(acc, r[i * n + j])))
        .fold(0.0, f64::max);
    Interval::point(mul_up(row, col))
        .sqrt()
        .map_or(f64::INFINITY, |s| s.hi)
}

/// `||C||_F` rounded up: the fallback.
fn frobenius_upper(c: &[f64]) -> f64 {
    let sum = c.iter().fold(0.0, |acc, &v| add_up(acc, mul_up(v, v)));
    Interval::point(sum).sqrt().map_or(f64::INFINITY, |s| s.hi)
}

const MARGINS: [f64; 5] = [1e-12, 1e-9, 1e-6, 1e-3, 1e-1];

/// `||C||_2` of a point matrix, an upper bound proven by Cholesky.
pub(crate) fn point_norm_upper(n: usize, c: &[f64]) -> f64 {
    let largest = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if largest == 0.0 {
        return 0.0;
    }
    if !(1e-100..=1e100).contains(&largest) {
        return frobenius_upper(c);
    }
    let estimate = point_norm_estimate(n, c);
    if !estimate.is_finite() {
        return frobenius_upper(c);
    }
    let gram = gram(n, c);
    for margin in MARGINS {
        let candidate = estimate * (1.0 + margin) + largest * margin;
        let kappa = Interval::point(candidate)
            .times(Interval::point(candidate))
            .map_or(0.0, |k| k.lo);
        if shifted_is_positive_definite(n, &gram, kappa, -1.0) {
            return candidate;
        }
    }
    frobenius_upper(c)
}

/// `lambda_max(S)` of a symmetric point matrix, an upper bound proven by Cholesky.
pub(crate) fn point_lambda_max_upper(n: usize, s: &[f64]) -> f64 {
    let largest = s.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if largest == 0.0 {
        return 0.0;
    }
    let gershgorin = (0..n)
        .map(|i| {
            (0..n)
                .filter(|&j| j != i)
                .fold(s[i * n + i], |acc, j| add_up(acc, s[i * n + j].abs()))
        })
        .fold(f64::NEG_INFINITY, f64::max);
    if !(1e-100..=1e100).contains(&largest) {
        return gershgorin;
    }
    let estimate = point_lambda_max_estimate(n, s);
    if !estimate.is_finite() {
        return gershgorin;
    }
    let thin: Vec<Interval> = s.iter().map(|&v| Interval::point(v)).collect();
    for margin in MARGINS {
        let candidate = estimate + margin * (estimate.abs() + largest);
        if shifted_is_positive_definite(n, &thin, candidate, -1.0) {
            return candidate.min(gershgorin);
        }
    }
    gershgorin
}

/// The largest singular value by nalgebra's SVD: an estimate, and the point value of a witness.
pub fn point_norm_estimate(n: usize, c: &[f64]) -> f64 {
    DMatrix::from_row_slice(n, n, c).singular_values().max()
}

/// The largest eigenvalue of a symmetric matrix by nalgebra's eigen-solver: an estimate.
pub fn point_lambda_max_estimate(n: usize, s: &[f64]) -> f64 {
    DMatrix::from_row_slice(n, n, s)
        .symmetric_eigenvalues()
        .max()
}

/// `C^T C` in interval arithmetic.
fn gram(n: usize, c: &[f64]) -> Vec<Interval> {
    let mut g = vec![Interval::point(0.0); n * n];
    for i in 0..n {
        for j in i..n {
            let mut acc = Interval::point(0.0);
            for k in 0..n {
                let p = Interval::point(c[k * n + i])
                    .times(Interval::point(c[k * n + j]))
                    .unwrap_or(Interval::ENTIRE);
                acc = acc.plus(p).unwrap_or(Interval::ENTIRE);
            }
            g[i * n + j] = acc;
            g[j * n + i] = acc;
        }
    }
    g
}

/// Whether `kappa I + sign * A` is positive definite for every symmetric `A` in the interval
/// matrix `a`, by interval Cholesky (only the lower triangle is read).
fn shifted_is_positive_definite(n: usize, a: &[Interval], kappa: f64, sign: f64) -> bool {
    let mut l = vec![Interval::point(0.0); n * n];
    let shifted = |i: usize, j: usize| -> Interval {
        let e = if sign < 0.0 {
            a[i * n + j].negated()
        } else {
            a[i * n + j]
        };
        if i == j {
            e.plus(Interval::point(kappa)).unwrap_or(Interval::ENTIRE)
        } else {
            e
        }
    };
    for j in 0..n {
        let mut pivot = shifted(j, j);
        for k in 0..j {
            let sq = l[j * n + k].powi(2).unwrap_or(Interval::ENTIRE);
            pivot = pivot.minus(sq).unwrap_or(Interval::ENTIRE);
        }
        if pivot.lo.is_nan() || pivot.lo <= 0.0 || !pivot.is_bounded() {
            return false;
        }
        let Ok(d) = pivot.sqrt() else { return false };
        l[j * n + j] = d;
        for i in j + 1..n {
            let mut v = shifted(i, j);
            for k in 0..j {
                let p = l[i * n + k].times(l[j * n + k]).unwrap_or(Interval::ENTIRE);
                v = v.minus(p).unwrap_or(Interval::ENTIRE);
            }
            match v.over(d) {
                Ok(q) if q.is_bounded() => l[i * n + j] = q,
                _ => return false,
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn thin(v: &[f64]) -> Vec<Interval> {
        v.iter().map(|&v| Interval::point(v)).collect()
    }

    #[test]
    fn point_bounds_are_tight_and_above() {
        let mut seed = 99u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for n in 1..=8 {
            for _ in 0..50 {
                let c: Vec<f64> = (0..n * n).map(|_| next() * 10.0).collect();
                let exact = point_norm_estimate(n, &c);
                let upper = spectral_norm_upper(n, &thin(&c));
                assert!(
                    upper >= exact && upper <= exact * (1.0 + 1e-8) + 1e-10,
                    "n {n}: {upper} vs {exact}"
                );
                let s = symmetric_part(n, &thin(&c));
                let sc: Vec<f64> = s.iter().map(|e| e.lo).collect();
                let lam = point_lambda_max_estimate(n, &sc);
                let lu = sym_lambda_max_upper(n, &thin(&c));
                assert!(
                    lu >= lam && lu <= lam + 1e-8 * (1.0 + lam.abs()),
                    "n {n}: {lu} vs {lam}"
                );
            }
        }
    }

    /// Diagonal interval matrices of entries below 1e-100, where the point bound is the
    /// Frobenius norm with no margin: the bound must still reach the largest endpoint magnitude
    /// (the exact supremum of the norm on a diagonal matrix), whichever way the midpoint rounds.
    #[test]
    fn tiny_diagonal_interval_matrices_are_covered_exactly() {
        let mut seed = 0x7e57u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for case in 0..20_000 {
            let n = 1 + case % 3;
            let mut m = vec![Interval::point(0.0); n * n];
            let mut sup_norm = 0.0f64;
            let mut sup_lambda = f64::NEG_INFINITY;
            for i in 0..n {
                let sign = if next() < 0.5 { -1.0 } else { 1.0 };
                let lo = sign * (1.0 + next()) * 1e-120;
                let mut hi = lo;
                for _ in 0..1 + (next() * 8.0) as usize {
                    hi = hi.next_up();
                }
                m[i * n + i] = Interval::new(lo, hi);
                sup_norm = sup_norm.max(lo.abs()).max(hi.abs());
                sup_lambda = sup_lambda.max(hi);
            }
            assert!(spectral_norm_upper(n, &m) >= sup_norm, "{m:?}");
            assert!(sym_lambda_max_upper(n, &m) >= sup_lambda, "{m:?}");
        }
    }

    #[test]
    fn interval_matrix_bound_covers_its_members() {
        let m = [
            Interval::new(-1.0, 1.0),
            Interval::point(2.0),
            Interval::point(0.0),
            Interval::new(0.5, 1.5),
        ];
        let upper = spectral_norm_upper(2, &m);
        for a in [-1.0, 1.0] {
            for d in [0.5, 1.5] {
                assert!(point_norm_estimate(2, &[a, 2.0, 0.0, d]) <= upper);
            }
        }
        assert!(sym_lambda_max_upper(2, &m) >= point_lambda_max_estimate(2, &[1.0, 1.0, 1.0, 1.5]));
    }
}

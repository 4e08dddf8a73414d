//! Spectral norms of square matrices and why one may not be a finite number: the leaf that both
//! the paper's example and the run-time plants compute their constants `L1`, `L2` with.

use nalgebra::{DMatrix, Matrix3};

/// Why a matrix norm, or a constant built from norms, is not a finite number.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum NormError {
    /// An entry is NaN or infinite.
    #[error("it has a non-finite entry ({0})")]
    NonFiniteEntry(f64),
    /// Every entry is finite but the norm exceeds the largest `f64`.
    #[error(
        "its spectral norm is not finite (entries up to {largest:e}): it exceeds the largest f64"
    )]
    Overflow {
        /// The largest entry's magnitude.
        largest: f64,
    },
    /// A scalar example's radius makes `R^2` exceed the largest `f64`.
    #[error("{0:e} makes L1 = R^2 exceed the largest f64")]
    RadiusTooLarge(f64),
    /// The eigen-solver returned no finite value (it should not, for finite scaled entries).
    #[error("its spectral norm could not be computed (entries up to {largest:e})")]
    NoResult {
        /// The largest entry's magnitude.
        largest: f64,
    },
}

/// Largest singular value of a square matrix given row-major.
///
/// The matrix is divided by its largest entry's magnitude `s` first, so the Gram matrix `M^T M`
/// is formed from entries in `[-1, 1]`: without that, entries above about 1.3e154 square to
/// infinity and the eigen-solver returns NaN (which a `.max(0.0)` once turned into a norm of 0).
/// The result is `s * sigma` with `sigma` in `[1, dim]`, so it overflows only when the norm itself
/// exceeds the largest `f64`, and that is an error, never a clamped value.
pub fn spectral_norm_of(dim: usize, row_major: &[f64]) -> Result<f64, NormError> {
    if let Some(&v) = row_major.iter().find(|v| !v.is_finite()) {
        return Err(NormError::NonFiniteEntry(v));
    }
    let largest = row_major.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if largest == 0.0 {
        return Ok(0.0);
    }
    // A power of two, so that scaling is exact and a matrix of ordinary size keeps the bits it
    // had before scaling was introduced.
    let scale = power_of_two_at_most(largest);
    // Entries below 1e-100 of the largest change the norm by at most dim * 1e-100 of it (the
    // norm is 1-Lipschitz), nothing at f64 precision, but their subnormal squares make the
    // eigen-solver return NaN (seen with entries spanning 1e-249..1e189): they are dropped.
    let m = DMatrix::from_row_slice(dim, dim, row_major)
        .map(|v| v / scale)
        .map(|v| if v.abs() < NEGLIGIBLE { 0.0 } else { v });
    let gram = m.transpose() * &m;
    let top = gram.symmetric_eigenvalues().max();
    if !top.is_finite() {
        return Err(NormError::NoResult { largest });
    }
    // sigma_max >= the largest |m_ij| (||M e_j|| >= |m_ij|) and sigma_max <= ||M||_F <= dim times
    // it: the solver's rounding may land a hair outside, so the result is held to the interval the
    // mathematics proves (`top` is finite here: this is no NaN being clamped away).
    let peak = largest / scale;
    let sigma = top.max(0.0).sqrt().clamp(peak, dim as f64 * peak);
    let norm = scale * sigma;
    if norm.is_finite() {
        Ok(norm)
    } else {
        Err(NormError::Overflow { largest })
    }
}

/// Scaled entries below this are dropped before the Gram matrix is formed.
const NEGLIGIBLE: f64 = 1e-100;

/// The largest power of two not above `x` (for `x` finite and positive), at least 2^-1022 so
/// that it is a normal number.
fn power_of_two_at_most(x: f64) -> f64 {
    let exponent = ((x.to_bits() >> 52) & 0x7ff).max(1);
    f64::from_bits(exponent << 52)
}

/// `x + y` of two norms, refused as [`NormError::Overflow`] when the sum exceeds `f64`.
pub(crate) fn sum_of_norms(x: f64, y: f64, largest: f64) -> Result<f64, NormError> {
    let sum = x + y;
    if sum.is_finite() {
        Ok(sum)
    } else {
        Err(NormError::Overflow { largest })
    }
}

/// The largest entry's magnitude (0 for an empty or all-zero matrix).
pub(crate) fn largest_entry(m: &[f64]) -> f64 {
    m.iter().fold(0.0f64, |acc, v| acc.max(v.abs()))
}

/// Largest singular value of a 3x3 matrix (see [`spectral_norm_of`]).
pub fn spectral_norm(m: &Matrix3<f64>) -> Result<f64, NormError> {
    // nalgebra stores column-major: the transpose's storage is the row-major order.
    let row_major: Vec<f64> = m.transpose().iter().copied().collect();
    spectral_norm_of(3, &row_major)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plants::MAX_PLANT_DIM;

    /// SplitMix64: a seeded generator small enough to write here, so the property tests need no
    /// dependency and every failure reproduces from its seed.
    struct SplitMix(u64);

    impl SplitMix {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }

        fn below(&mut self, n: u64) -> u64 {
            self.next() % n
        }

        /// A number of random sign and mantissa whose decimal exponent is uniform in
        /// `[lo, hi]`, or zero now and then.
        fn entry(&mut self, lo: i32, hi: i32) -> f64 {
            if self.below(8) == 0 {
                return 0.0;
            }
            let mantissa = 1.0 + (self.next() >> 11) as f64 / (1u64 << 53) as f64 * 9.0;
            let exponent = lo + self.below((hi - lo + 1) as u64) as i32;
            let sign = if self.below(2) == 0 { -1.0 } else { 1.0 };
            sign * mantissa * 10f64.powi(exponent)
        }
    }

    #[test]
    fn every_norm_of_a_random_matrix_is_finite_and_between_its_bounds() {
        let mut rng = SplitMix(0x5eed_e71c);
        // Each matrix draws its exponents from a window somewhere in 1e-300..1e300, so both
        // matrices of one magnitude and matrices whose entries span 600 decades are covered.
        for case in 0..4000 {
            let dim = 1 + rng.below(MAX_PLANT_DIM as u64) as usize;
            let lo = -300 + rng.below(601) as i32;
            let hi = (lo + rng.below(601) as i32).min(300);
            let m: Vec<f64> = (0..dim * dim).map(|_| rng.entry(lo, hi)).collect();
            let largest = largest_entry(&m);
            let norm =
                spectral_norm_of(dim, &m).unwrap_or_else(|e| panic!("case {case}: {e} for {m:?}"));
            assert!(norm.is_finite(), "case {case}: {norm} for {m:?}");
            assert!(norm >= largest, "case {case}: {norm} < {largest} for {m:?}");
            assert!(
                norm <= dim as f64 * largest,
                "case {case}: {norm} > {dim} * {largest} for {m:?}"
            );
        }
    }

    #[test]
    fn norms_of_large_matrices_are_computed_and_only_unrepresentable_ones_refused() {
        // The plant: the Gram matrix of the unscaled entries would be infinite.
        assert_eq!(spectral_norm_of(2, &[1e155, 0.0, 0.0, -1.0]), Ok(1e155));
        let big = spectral_norm_of(2, &[1e300, 1e300, 1e300, 1e300]).unwrap();
        assert!((big / 2e300 - 1.0).abs() < 1e-14, "{big}");
        let tiny = spectral_norm_of(2, &[3e-310, 0.0, 0.0, 1e-320]).unwrap();
        assert!((3e-310..=6e-310).contains(&tiny), "{tiny}");
        assert_eq!(spectral_norm_of(3, &[0.0; 9]), Ok(0.0));
        let max = f64::MAX;
        assert_eq!(
            spectral_norm_of(2, &[max, max, max, max]),
            Err(NormError::Overflow { largest: max })
        );
        assert!(matches!(
            spectral_norm_of(1, &[f64::NAN]),
            Err(NormError::NonFiniteEntry(_))
        ));
    }
}

//! Bracketing root finders: the first crossing of a function inside a bracket (for event location
//! on dense output) and the boundary of a monotone condition (for admissible-delay bounds).

/// Finds `t` in `[lo, hi]` where `phi` changes sign from negative to non-negative, given
/// `phi(lo) < 0 <= phi(hi)`, and returns the smallest such `t` the bracket resolves, taken from
/// the non-negative side so that `phi(t) >= 0` holds for the returned time.
///
/// Illinois-modified regula falsi: superlinear on smooth functions, and each iteration keeps a
/// valid bracket, so it cannot leave it the way a secant or Newton step can.
pub fn first_crossing(mut phi: impl FnMut(f64) -> f64, lo: f64, hi: f64) -> f64 {
    let (f_lo, f_hi) = (phi(lo), phi(hi));
    first_crossing_bracketed(phi, (lo, f_lo), (hi, f_hi))
}

/// [`first_crossing`] of a bracket whose ends' values are known already (the probes that found
/// it), so they are not evaluated again: the same steps and the same root, bit for bit, two
/// evaluations fewer.
pub fn first_crossing_bracketed(
    mut phi: impl FnMut(f64) -> f64,
    (lo, f_lo): (f64, f64),
    (hi, f_hi): (f64, f64),
) -> f64 {
    let (mut a, mut b) = (lo, hi);
    let (mut fa, mut fb) = (f_lo, f_hi);
    debug_assert!(fa < 0.0 && fb >= 0.0);
    let mut side = 0i8;
    for _ in 0..200 {
        if b - a <= 2.0 * f64::EPSILON * a.abs().max(b.abs()).max(f64::MIN_POSITIVE) {
            break;
        }
        let mut c = b - fb * (b - a) / (fb - fa);
        // Falls back to bisection whenever the secant point is not strictly inside the bracket.
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        let fc = phi(c);
        if fc >= 0.0 {
            b = c;
            fb = fc;
            if side == 1 {
                fa *= 0.5;
            }
            side = 1;
        } else {
            a = c;
            fa = fc;
            if side == -1 {
                fb *= 0.5;
            }
            side = -1;
        }
        if fb == 0.0 {
            break;
        }
    }
    b
}

/// The supremum of `{x >= lo : holds(x)}` for a condition that holds on `[lo, x*)` and fails
/// beyond, to the precision of `f64`.
///
/// Returns `None` when the condition fails already at `lo`, and `Some(f64::INFINITY)` when it
/// still holds at `1e12 * scale` (an unbounded set, for practical purposes).
pub fn monotone_boundary(holds: impl Fn(f64) -> bool, lo: f64, scale: f64) -> Option<f64> {
    if !holds(lo) {
        return None;
    }
    let mut good = lo;
    let mut step = scale;
    let mut bad = loop {
        let probe = good + step;
        if !holds(probe) {
            break probe;
        }
        good = probe;
        step *= 2.0;
        if step > 1e12 * scale {
            return Some(f64::INFINITY);
        }
    };
    // From good = 0, halving needs up to ~1075 steps to reach a boundary near the smallest f64
    // (a plant with L1 ~ 1e155 has tau_max ~ 1e-155); the test below ends it at full precision.
    for _ in 0..2200 {
        let mid = 0.5 * (good + bad);
        if mid <= good || mid >= bad {
            break;
        }
        if holds(mid) {
            good = mid;
        } else {
            bad = mid;
        }
    }
    Some(good)
}

#[cfg(test)]
mod tests {
    use super::*;

    // ETM1's probes found the bracket and know its ends' values: given them, the root finder
    // takes the same steps to the same root, two evaluations fewer.
    #[test]
    fn a_bracket_with_known_ends_is_not_evaluated_again() {
        // A function and the bracket of its crossing.
        type Case = (fn(f64) -> f64, f64, f64);
        let cases: [Case; 3] = [
            (|t| t * t - 2.0, 0.0, 2.0),
            (|t| (3.0 * t).exp() - 5.0, 0.0, 1.0),
            (
                |t| (1.0 + t * t).sqrt() - 0.294 * (-0.1 * t).exp() - 0.9,
                0.0,
                1.0,
            ),
        ];
        for (f, lo, hi) in cases {
            let (mut whole, mut known) = (0, 0);
            let plain = first_crossing(
                |t| {
                    whole += 1;
                    f(t)
                },
                lo,
                hi,
            );
            let bracketed = first_crossing_bracketed(
                |t| {
                    known += 1;
                    f(t)
                },
                (lo, f(lo)),
                (hi, f(hi)),
            );
            assert_eq!(plain.to_bits(), bracketed.to_bits());
            assert_eq!(known + 2, whole);
        }
    }

    #[test]
    fn finds_a_smooth_crossing_to_machine_precision() {
        let root = first_crossing(|t| t * t - 2.0, 0.0, 2.0);
        assert!((root - 2f64.sqrt()).abs() < 4.0 * f64::EPSILON);
        assert!(root * root - 2.0 >= 0.0);
    }

    #[test]
    fn returns_the_non_negative_side() {
        for target in [0.1, 0.3333, 0.77, 1.0 - 1e-12] {
            let root = first_crossing(|t| (t - target).powi(3), 0.0, 1.0);
            assert!(root >= target, "{root} < {target}");
            assert!(root - target < 1e-12);
        }
    }

    #[test]
    fn survives_a_flat_then_steep_function() {
        let root = first_crossing(|t| if t < 0.9 { -1e-300 } else { 1.0 }, 0.0, 1.0);
        assert!((root - 0.9).abs() < 1e-12);
    }

    #[test]
    fn monotone_boundary_finds_the_threshold() {
        let b = monotone_boundary(|x| x * x < 3.0, 0.0, 0.01).unwrap();
        assert!((b - 3f64.sqrt()).abs() < 1e-14);
        assert!(b * b < 3.0);
    }

    #[test]
    fn monotone_boundary_finds_a_boundary_far_below_its_scale() {
        let b = monotone_boundary(|x| x < 6e-156, 0.0, 1e-3).unwrap();
        assert!(b > 0.0 && (b / 6e-156 - 1.0).abs() < 1e-14, "{b}");
    }

    #[test]
    fn monotone_boundary_reports_empty_and_unbounded_sets() {
        assert_eq!(monotone_boundary(|x| x < -1.0, 0.0, 1.0), None);
        assert_eq!(monotone_boundary(|_| true, 0.0, 1.0), Some(f64::INFINITY));
    }
}

//! Bracketing root finders: the first crossing of a function inside a bracket (for event location
//! on dense output) and the boundary of a monotone condition (for admissible-delay bounds).

/// Finds `t` in `[lo, hi]` where `phi` changes sign from negative to non-negative, given
/// `phi(lo) < 0 <= phi(hi)`, and returns the smallest such `t` the bracket resolves, taken from
/// the non-negative side so that `phi(t) >= 0` holds for the returned time.
///
/// Anderson-Bjorck-modified regula falsi (see [`first_crossing_bracketed`]): superlinear on
/// smooth functions, and each iteration keeps a valid bracket, so it cannot leave it the way a
/// secant or Newton step can.
pub fn first_crossing(mut phi: impl FnMut(f64) -> f64, lo: f64, hi: f64) -> f64 {
    let (f_lo, f_hi) = (phi(lo), phi(hi));
    first_crossing_bracketed(phi, (lo, f_lo), (hi, f_hi))
}

/// [`first_crossing`] of a bracket whose ends' values are known already (the probes that found
/// it), so they are not evaluated again.
///
/// Each step is the secant through the bracket's ends. When the same end is replaced twice in a
/// row, the other's value is scaled by Anderson and Bjorck's `m = 1 - f(c)/f(b)` (0.5 when that is
/// not positive, Illinois' factor), which pulls the next secant point across the root; and a
/// point closer than the resolution to an end is moved to the resolution, so the last step
/// collapses the bracket instead of creeping along one side.
pub fn first_crossing_bracketed(
    mut phi: impl FnMut(f64) -> f64,
    (lo, f_lo): (f64, f64),
    (hi, f_hi): (f64, f64),
) -> f64 {
    let (mut a, mut b) = (lo, hi);
    let (mut fa, mut fb) = (f_lo, f_hi);
    debug_assert!(fa < 0.0 && fb >= 0.0);
    if fb == 0.0 {
        return b;
    }
    let mut side = 0i8;
    for _ in 0..200 {
        let resolution = 2.0 * f64::EPSILON * a.abs().max(b.abs()).max(f64::MIN_POSITIVE);
        if b - a <= resolution {
            break;
        }
        let mut c = b - fb * (b - a) / (fb - fa);
        // Falls back to bisection whenever the secant point is not strictly inside the bracket.
        if !(c > a && c < b) {
            c = 0.5 * (a + b);
        }
        // At least the resolution away from either end (the bracket is wider than twice it
        // unless it is within two resolutions, where the midpoint does).
        let step = resolution.min(0.5 * (b - a));
        c = c.clamp(a + step, b - step);
        let fc = phi(c);
        if fc >= 0.0 {
            if side == 1 {
                fa *= anderson_bjorck(fc, fb);
            }
            b = c;
            fb = fc;
            side = 1;
        } else {
            if side == -1 {
                fb *= anderson_bjorck(fc, fa);
            }
            a = c;
            fa = fc;
            side = -1;
        }
        if fb == 0.0 {
            break;
        }
    }
    b
}

/// The factor on the kept end's value when the end at `f_replaced` was replaced by `f_new` on the
/// same side twice in a row.
fn anderson_bjorck(f_new: f64, f_replaced: f64) -> f64 {
    let m = 1.0 - f_new / f_replaced;
    if m > 0.0 {
        m
    } else {
        0.5
    }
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

    // Each probe of ETM1's trigger costs an evaluation of the interpolant: the root finder reuses
    // the ends' known values and, on these smooth crossings, needs at most 9 more (Illinois took
    // 11, 12 and 10 beyond the ends; Anderson-Bjorck with the minimum step, 9, 9 and 8).
    #[test]
    fn few_evaluations_locate_a_smooth_crossing() {
        let cases: [(fn(f64) -> f64, f64, f64); 3] = [
            (|t| t * t - 2.0, 0.0, 2.0),
            (|t| (3.0 * t).exp() - 5.0, 0.0, 1.0),
            (
                |t| (1.0 + t * t).sqrt() - 0.294 * (-0.1 * t).exp() - 0.9,
                0.0,
                1.0,
            ),
        ];
        for (f, lo, hi) in cases {
            let mut n = 0;
            let root = first_crossing_bracketed(
                |t| {
                    n += 1;
                    f(t)
                },
                (lo, f(lo)),
                (hi, f(hi)),
            );
            assert!(f(root) >= 0.0);
            assert!(f(root - 4.0 * f64::EPSILON * root) < 0.0, "{root}");
            assert!(n <= 9, "{n} evaluations");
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

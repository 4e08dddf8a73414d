//! The second bound on a finite ball: the Jacobian's supremum on an inner ball, where the
//! mean-value form holds on its own, and the constant's ratio itself on the shell around it, by
//! branch and bound of its interval evaluation on boxes that miss the origin.

use std::collections::BinaryHeap;
use std::time::Instant;

use super::search::{Cell, Search};
use super::{stop_level_of, Bound, CertifyError, CertifyOptions, Quantity};
use crate::interval::{add_down, add_up, mul_down, mul_up, Interval};
use crate::system::{Output, System};

/// On a finite ball, tries the inner balls `B(R/4)` and `B(R/16)` with their shells (see the
/// module's docs) within what is left of the budget, and keeps the smaller bound.
pub(super) fn tighten_on_shell(
    system: &System,
    quantity: Quantity,
    options: &CertifyOptions,
    started: Instant,
    bound: &mut Bound,
) -> Result<(), CertifyError> {
    // A wide inner ball bounds the Jacobian loosely, a narrow one leaves a shell whose ratio is
    // bounded loosely near its inner sphere: two are tried, each with half of what is left.
    for divisor in [4.0, 16.0] {
        let boxes_left = options.max_boxes.saturating_sub(bound.boxes);
        let Some(time_left) = options.max_time.checked_sub(started.elapsed()) else {
            break;
        };
        if boxes_left < 4 || bound.upper <= stop_level_of(bound.lower, options.target_gap) {
            break;
        }
        let budget = CertifyOptions {
            max_boxes: boxes_left / 2,
            max_time: time_left / 2,
            ..options.clone()
        };
        let (upper, boxes) = inner_ball_and_shell(
            system,
            quantity,
            &budget,
            options.radius / divisor,
            bound.lower,
        );
        bound.boxes += boxes;
        if upper < bound.upper {
            bound.upper = upper;
            bound.shell_radius = Some(options.radius / divisor);
            bound.converged = upper <= stop_level_of(bound.lower, options.target_gap);
        }
    }
    Ok(())
}

/// `max(` the Jacobian's bound on `B(r0)`, the ratio's on the shell `)` within `budget`, and the
/// boxes used; infinite where either has no bound.
fn inner_ball_and_shell(
    system: &System,
    quantity: Quantity,
    budget: &CertifyOptions,
    r0: f64,
    lower: f64,
) -> (f64, usize) {
    let phase = CertifyOptions {
        radius: r0,
        max_boxes: budget.max_boxes / 2,
        max_time: budget.max_time / 2,
        samples: budget.samples / 4,
        ..budget.clone()
    };
    let phase_started = Instant::now();
    let mut inner = Search::new(system, quantity, &phase);
    inner.sample();
    inner.climb(true);
    // The inner ball is part of the ball the first search bounded: a fault here comes only from
    // a budget too small to split past it, and then this method is not used.
    if inner.branch_and_bound(phase_started, &mut |_| {}).is_err() {
        return (f64::INFINITY, inner.boxes);
    }
    let mut shell = Shell::new(system, quantity, budget, r0);
    let stop = stop_level_of(lower, budget.target_gap).max(inner.upper);
    let deadline = phase_started + budget.max_time;
    let shell_upper = shell.bound(stop, budget.max_boxes.saturating_sub(inner.boxes), deadline);
    (inner.upper.max(shell_upper), inner.boxes + shell.boxes)
}

/// The branch and bound of the ratio itself on the shell `r0 <= ||x|| <= R`.
struct Shell<'s> {
    quantity: Quantity,
    options: &'s CertifyOptions,
    n: usize,
    inner_radius: f64,
    values: crate::IntervalEvaluator<'s>,
    reads_time: bool,
    boxes: usize,
}

impl<'s> Shell<'s> {
    fn new(
        system: &'s System,
        quantity: Quantity,
        options: &'s CertifyOptions,
        inner_radius: f64,
    ) -> Self {
        let of_g = quantity == Quantity::L2;
        Shell {
            quantity,
            options,
            n: system.dim(),
            inner_radius,
            values: system.interval_evaluator(if of_g { Output::G } else { Output::F }),
            reads_time: system.reads_time(of_g),
            boxes: 0,
        }
    }

    /// The largest ratio bound over boxes covering the shell, splitting until it is at most `stop`
    /// or the budget ends (infinite if some box has no bounded ratio: the caller keeps the other
    /// method's bound).
    fn bound(&mut self, stop: f64, max_boxes: usize, deadline: Instant) -> f64 {
        let n = self.n;
        let r = self.options.radius;
        let mut lo = vec![-r; n];
        let mut hi = vec![r; n];
        lo.push(0.0);
        hi.push(self.options.horizon);
        let first = self.evaluate(lo, hi);
        let mut heap: BinaryHeap<Cell> = first.into_iter().collect();
        while let Some(top) = heap.peek() {
            if top.upper <= stop || self.boxes >= max_boxes || Instant::now() >= deadline {
                break;
            }
            let cell = heap.pop().expect("peeked");
            let axes = if self.reads_time { n + 1 } else { n };
            let extent = |a: usize| {
                if a < n {
                    2.0 * r
                } else {
                    self.options.horizon.max(1e-300)
                }
            };
            let axis = (0..axes)
                .max_by(|&a, &b| {
                    ((cell.hi[a] - cell.lo[a]) / extent(a))
                        .total_cmp(&((cell.hi[b] - cell.lo[b]) / extent(b)))
                })
                .expect("n >= 1");
            let at = 0.5 * cell.lo[axis] + 0.5 * cell.hi[axis];
            if !(at > cell.lo[axis] && at < cell.hi[axis]) {
                heap.push(cell);
                break;
            }
            let (mut left_hi, mut right_lo) = (cell.hi.clone(), cell.lo.clone());
            left_hi[axis] = at;
            right_lo[axis] = at;
            for (l, h) in [(cell.lo.clone(), left_hi), (right_lo, cell.hi.clone())] {
                if let Some(mut child) = self.evaluate(l, h) {
                    child.upper = child.upper.min(cell.upper);
                    heap.push(child);
                }
            }
        }
        heap.peek().map_or(f64::NEG_INFINITY, |c| c.upper)
    }

    /// The box's ratio bound; None for a box outside the ball or inside the inner ball.
    fn evaluate(&mut self, lo: Vec<f64>, hi: Vec<f64>) -> Option<Cell> {
        let n = self.n;
        // Nearest and farthest squared distances from the origin, rounded outward.
        let (mut near, mut far) = (0.0, 0.0);
        for i in 0..n {
            let d = if lo[i] > 0.0 {
                lo[i]
            } else if hi[i] < 0.0 {
                -hi[i]
            } else {
                0.0
            };
            let e = lo[i].abs().max(hi[i].abs());
            near = add_down(near, mul_down(d, d));
            far = add_up(far, mul_up(e, e));
        }
        let r = self.options.radius;
        if near > mul_up(r, r) || far < mul_down(self.inner_radius, self.inner_radius) {
            return None;
        }
        self.boxes += 1;
        let upper = self
            .ratio_upper(&lo, &hi, near, far)
            .unwrap_or(f64::INFINITY);
        Some(Cell {
            lo,
            hi,
            upper: if upper.is_nan() { f64::INFINITY } else { upper },
            fault: None,
        })
    }

    /// An upper bound of the constant's ratio on the box, from interval evaluation of f (or g).
    fn ratio_upper(&mut self, lo: &[f64], hi: &[f64], near: f64, far: f64) -> Option<f64> {
        let n = self.n;
        if near <= 0.0 {
            return None;
        }
        let x: Vec<Interval> = (0..n).map(|i| Interval::new(lo[i], hi[i])).collect();
        let t = Interval::new(lo[n], hi[n]);
        let mut v = [Interval::point(0.0); crate::MAX_DIMENSION];
        self.values.eval(t, &x, &mut v[..n]).ok()?;
        let sum_of_squares = |w: &[Interval]| {
            w.iter()
                .fold(0.0, |acc, e| add_up(acc, mul_up(e.mag(), e.mag())))
        };
        let over_near = |num: f64| {
            Interval::point(num)
                .over(Interval::point(near))
                .ok()
                .map(|q| q.hi)
        };
        match self.quantity {
            Quantity::L1 => Interval::point(over_near(sum_of_squares(&v[..n]))?)
                .sqrt()
                .ok()
                .map(|s| s.hi),
            Quantity::L2 => {
                let jump: Vec<Interval> = x
                    .iter()
                    .zip(&v[..n])
                    .map(|(a, b)| a.plus(*b))
                    .collect::<Result<_, _>>()
                    .ok()?;
                Interval::point(over_near(sum_of_squares(&jump))?)
                    .sqrt()
                    .ok()
                    .map(|s| s.hi)
            }
            Quantity::Mu => {
                let inner = x
                    .iter()
                    .zip(&v[..n])
                    .try_fold(Interval::point(0.0), |acc, (a, b)| acc.plus(a.times(*b)?))
                    .ok()?;
                // <x, f> / |x|^2 <= hi / near where hi >= 0, else hi / far (a negative numerator
                // is largest over the largest denominator).
                let den = if inner.hi >= 0.0 { near } else { far };
                Interval::point(inner.hi)
                    .over(Interval::point(den))
                    .ok()
                    .map(|q| q.hi)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    //! The shell's box bound checked against exact values: on point boxes of integers (whose
    //! squares the `f64` sums round) the exact ratio of a linear system is a fraction of
    //! integers, compared exactly; on boxes of width, against every ratio sampled in the box;
    //! and a box is dropped only where exact arithmetic on its corners says it may be.

    use super::*;
    use crate::certify::ratio_at;

    /// xorshift64*, the tests' own randomness.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            self.0.wrapping_mul(0x2545_f491_4f6c_dd1d)
        }

        fn int(&mut self, below: i64) -> i64 {
            (self.next() >> 1) as i64 % (2 * below + 1) - below
        }

        fn unit(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// `a b` as 256 bits, `(high, low)`.
    fn mul_wide(a: u128, b: u128) -> (u128, u128) {
        let mask = u128::from(u64::MAX);
        let (a1, a0, b1, b0) = (a >> 64, a & mask, b >> 64, b & mask);
        let (p00, p01, p10, p11) = (a0 * b0, a0 * b1, a1 * b0, a1 * b1);
        let mid = (p00 >> 64) + (p01 & mask) + (p10 & mask);
        (
            p11 + (p01 >> 64) + (p10 >> 64) + (mid >> 64),
            (p00 & mask) | (mid << 64),
        )
    }

    /// `a 2^s` as 256 bits (`s < 128`, no overflow beyond).
    fn shl_wide(a: u128, s: u32) -> (u128, u128) {
        if s == 0 {
            (0, a)
        } else {
            (a >> (128 - s), a << s)
        }
    }

    /// A finite `v >= 0` below 2^52 as `m 2^-e` with `e > 0`.
    fn decompose(v: f64) -> (u128, u32) {
        assert!(v >= 0.0 && v < 2f64.powi(52), "{v}");
        let bits = v.to_bits();
        let exp = ((bits >> 52) & 0x7ff) as i32;
        let mant = u128::from(bits & ((1u64 << 52) - 1));
        if exp == 0 {
            (mant, 1074)
        } else {
            (mant | 1 << 52, (1075 - exp) as u32)
        }
    }

    /// `v^power` against `num / den` exactly (`v >= 0`, power 1 or 2).
    fn compare_power(v: f64, power: u32, num: u128, den: u128) -> std::cmp::Ordering {
        if v == 0.0 {
            return 0.cmp(&num);
        }
        let (m, e) = decompose(v);
        let (m, e) = if power == 2 { (m * m, 2 * e) } else { (m, e) };
        // m 2^-e against num / den: m den against num 2^e.
        assert!(e < 128, "{v} too small to compare");
        mul_wide(m, den).cmp(&shl_wide(num, e))
    }

    /// Whether `v^power >= num / den` exactly.
    fn power_at_least(v: f64, power: u32, num: u128, den: u128) -> bool {
        compare_power(v, power, num, den).is_ge()
    }

    fn linear_formulas(a: &[i64], n: usize, minus_identity: bool) -> Vec<String> {
        (0..n)
            .map(|i| {
                (0..n)
                    .map(|j| {
                        let c = a[i * n + j] - i64::from(minus_identity && i == j);
                        format!("{c}*x{}", j + 1)
                    })
                    .collect::<Vec<_>>()
                    .join(" + ")
            })
            .collect()
    }

    fn options(radius: f64) -> CertifyOptions {
        CertifyOptions {
            radius,
            horizon: 0.0,
            ..CertifyOptions::default()
        }
    }

    /// The box bound at a point of integers of a linear system is at least the exact ratio:
    /// the sums of squares of integers up to 2^30 are rounded by `f64`, so each rounding of the
    /// bound (the numerator up, `||x||^2` down, the quotient and the root up) must go the safe
    /// way for this to hold at every point.
    #[test]
    fn point_boxes_bound_the_exact_ratio_of_a_linear_system() {
        let mut rng = Rng(0x5e11);
        for case in 0..800 {
            let n = 1 + case % 8;
            // Half the cases with large coefficients and small x: ||x||^2 is then exact and only
            // the numerator's roundings decide, half the other way round.
            let small_x = case % 16 >= 8;
            let (coefficient, entry) = if small_x {
                (1 << 12, 1 << 24)
            } else {
                (4, 1 << 30)
            };
            let a: Vec<i64> = (0..n * n).map(|_| rng.int(coefficient)).collect();
            let jump_system = System::parse(
                &linear_formulas(&a, n, false),
                &linear_formulas(&a, n, true),
            )
            .unwrap();
            let o = options(1e12);
            for _ in 0..10 {
                let x: Vec<i64> = (0..n).map(|_| rng.int(entry)).collect();
                if x.iter().all(|&v| v == 0) {
                    continue;
                }
                let ax: Vec<i128> = (0..n)
                    .map(|i| (0..n).map(|j| i128::from(a[i * n + j] * x[j])).sum())
                    .collect();
                let norm2: u128 = x
                    .iter()
                    .map(|&v| (i128::from(v) * i128::from(v)) as u128)
                    .sum();
                let f_norm2: u128 = ax.iter().map(|&v| (v * v) as u128).sum();
                let inner: i128 = ax.iter().zip(&x).map(|(&f, &v)| f * i128::from(v)).sum();
                let mut bounds = Vec::new();
                for quantity in [Quantity::L1, Quantity::Mu, Quantity::L2] {
                    let mut shell = Shell::new(&jump_system, quantity, &o, 1.0);
                    let mut lo: Vec<f64> = x.iter().map(|&v| v as f64).collect();
                    lo.push(0.0);
                    let cell = shell.evaluate(lo.clone(), lo).expect("inside the shell");
                    bounds.push(cell.upper);
                }
                let [l1, mu, l2] = [bounds[0], bounds[1], bounds[2]];
                assert!(
                    power_at_least(l1, 2, f_norm2, norm2) && power_at_least(l2, 2, f_norm2, norm2),
                    "A = {a:?}, x = {x:?}: L1 {l1}, L2 {l2} below the exact sqrt({f_norm2} / {norm2})"
                );
                let mu_ok = if inner >= 0 {
                    mu >= 0.0 && power_at_least(mu, 1, inner as u128, norm2)
                } else {
                    // mu >= -|inner| / norm2  <=>  |mu| <= |inner| / norm2 (or mu >= 0)
                    mu >= 0.0 || !power_at_least(-mu, 1, inner.unsigned_abs(), norm2) || {
                        let (m, e) = decompose(-mu);
                        mul_wide(m, norm2) == shl_wide(inner.unsigned_abs(), e)
                    }
                };
                assert!(
                    mu_ok,
                    "A = {a:?}, x = {x:?}: mu {mu} below the exact {inner} / {norm2}"
                );
            }
        }
    }

    /// On boxes of width the bound is at least every ratio found in the box: at its corners,
    /// the middles of its edges and random points, enclosed (the enclosure's lower end is below
    /// the exact ratio). Systems with a negative definite part make `<x, f>` negative on the
    /// whole box, where the bound must divide by the largest `||x||^2`, not the smallest.
    #[test]
    fn boxes_of_width_bound_every_ratio_sampled_in_them() {
        let mut rng = Rng(0xb0c5);
        let mut systems = vec![System::parse(&["-x1", "-2*x2"], &["-x1", "-0.5*x2"]).unwrap()];
        for case in 0..60 {
            let n = 1 + case % 4;
            let a: Vec<i64> = (0..n * n)
                .map(|k| rng.int(3) - if k % (n + 1) == 0 { 4 } else { 0 })
                .collect();
            systems.push(
                System::parse(
                    &linear_formulas(&a, n, false),
                    &linear_formulas(&a, n, true),
                )
                .unwrap(),
            );
        }
        systems.push(
            System::parse(
                &["10*(x2 - x1)", "x1*(28 - x3) - x2", "x1*x2 - 8/3*x3"],
                &["-0.9*x1", "-0.9*x2", "-0.9*x3"],
            )
            .unwrap(),
        );
        let o = options(10.0);
        let mut negative_boxes = 0;
        for system in &systems {
            let n = system.dim();
            for _ in 0..40 {
                // A box of the shell 1 <= |x| <= 10 away from the origin.
                let lo: Vec<f64> = (0..n).map(|_| 1.0 + 4.0 * rng.unit()).collect();
                let sign: Vec<f64> = (0..n)
                    .map(|_| if rng.unit() < 0.5 { -1.0 } else { 1.0 })
                    .collect();
                let width: Vec<f64> = (0..n).map(|_| 2.0 * rng.unit()).collect();
                let (mut a, mut b): (Vec<f64>, Vec<f64>) = (0..n)
                    .map(|i| {
                        let (p, q) = (sign[i] * lo[i], sign[i] * (lo[i] + width[i]));
                        (p.min(q), p.max(q))
                    })
                    .unzip();
                a.push(0.0);
                b.push(0.0);
                for quantity in [Quantity::L1, Quantity::Mu, Quantity::L2] {
                    let mut shell = Shell::new(system, quantity, &o, 1.0);
                    let Some(cell) = shell.evaluate(a.clone(), b.clone()) else {
                        continue;
                    };
                    let mut points: Vec<Vec<f64>> = (0..1usize << n)
                        .map(|c| {
                            (0..n)
                                .map(|i| if c >> i & 1 == 1 { b[i] } else { a[i] })
                                .collect()
                        })
                        .collect();
                    for _ in 0..200 {
                        points.push((0..n).map(|i| a[i] + (b[i] - a[i]) * rng.unit()).collect());
                    }
                    for i in 0..n {
                        let mut p: Vec<f64> = (0..n).map(|k| a[k]).collect();
                        p[i] = 0.5 * (a[i] + b[i]);
                        points.push(p);
                    }
                    let mut highest = f64::NEG_INFINITY;
                    for p in &points {
                        let r = ratio_at(system, quantity, 0.0, p).unwrap().lo;
                        highest = highest.max(r);
                        assert!(
                            r <= cell.upper,
                            "{quantity} {r} at {p:?} above the box bound {} on {a:?}..{b:?} of {:?}",
                            cell.upper,
                            system.f_sources()
                        );
                    }
                    if quantity == Quantity::Mu && highest < 0.0 {
                        negative_boxes += 1;
                    }
                }
            }
        }
        assert!(
            negative_boxes > 100,
            "only {negative_boxes} boxes with <x, f> < 0"
        );
    }

    /// A box is dropped only if exact arithmetic on its corners puts it outside the ball or
    /// strictly inside the inner ball: integer corners whose squared distances the `f64` sums
    /// round, against radii whose squares they round too, placed within a few units of them.
    #[test]
    fn boxes_are_dropped_only_outside_the_shell() {
        let mut rng = Rng(0xd209);
        let system = System::parse(&["-x1", "-x2", "-x3"], &["-x1", "-x2", "-x3"]).unwrap();
        let (mut dropped, mut kept) = (0, 0);
        for _ in 0..20_000 {
            let lo: Vec<i64> = (0..3).map(|_| rng.int(1 << 28)).collect();
            let hi: Vec<i64> = lo.iter().map(|&l| l + rng.int(1 << 27).abs()).collect();
            let near2: u128 = lo
                .iter()
                .zip(&hi)
                .map(|(&l, &h)| {
                    let d = if l > 0 {
                        l
                    } else if h < 0 {
                        -h
                    } else {
                        0
                    };
                    (i128::from(d) * i128::from(d)) as u128
                })
                .sum();
            let far2: u128 = lo
                .iter()
                .zip(&hi)
                .map(|(&l, &h)| {
                    let e = i128::from(l.abs().max(h.abs()));
                    (e * e) as u128
                })
                .sum();
            // Radii at the box's own distances, give or take a few ulps: their squares and the
            // distances (57 bits) are not f64s, so each rounding decides.
            let around = |rng: &mut Rng, v: u128| {
                let mut r = (v as f64).sqrt().max(1.0);
                for _ in 0..rng.int(3).abs() {
                    r = if rng.unit() < 0.5 {
                        r.next_up()
                    } else {
                        r.next_down()
                    };
                }
                r
            };
            // Each box against the outer sphere or the inner one, in turn.
            let against_outer = rng.unit() < 0.5;
            let (r0, r) = if against_outer {
                (1.0, around(&mut rng, near2))
            } else {
                (around(&mut rng, far2), 1e12)
            };
            let o = options(r);
            let mut shell = Shell::new(&system, Quantity::L1, &o, r0);
            let mut l: Vec<f64> = lo.iter().map(|&v| v as f64).collect();
            let mut h: Vec<f64> = hi.iter().map(|&v| v as f64).collect();
            l.push(0.0);
            h.push(0.0);
            let exact_outside = compare_power(r, 2, near2, 1).is_lt();
            let exact_inside = compare_power(r0, 2, far2, 1).is_gt();
            match shell.evaluate(l, h) {
                None => {
                    dropped += 1;
                    assert!(
                        exact_outside || exact_inside,
                        "box {lo:?}..{hi:?} dropped: near^2 {near2}, far^2 {far2}, R {r}, r0 {r0}"
                    );
                }
                Some(_) => kept += 1,
            }
        }
        assert!(
            dropped > 1000 && kept > 1000,
            "{dropped} dropped, {kept} kept"
        );
    }
}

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

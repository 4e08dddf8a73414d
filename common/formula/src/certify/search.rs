//! The branch and bound of the Jacobian's supremum over boxes covering a ball (see the module's
//! docs): sampling and hill climbing for the lower values, boxes bounded by the rigorous norms of
//! their interval Jacobians, split at kinks or along the side the Jacobian changes most.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::Instant;

use super::{
    ratio_enclosure, Bound, CertifyError, CertifyOptions, Progress, Quantity, PROGRESS_INTERVAL,
};
use crate::interval::{add_down, mul_down, mul_up, Interval};
use crate::matrix::{
    point_lambda_max_estimate, point_norm_estimate, spectral_norm_upper, sym_lambda_max_upper,
    symmetric_part,
};
use crate::system::{EvalError, Output, System};

/// A box of `(x, t)`: `n` sides of `x`, then `t`; and its bound.
#[derive(Debug, Clone)]
pub(super) struct Cell {
    pub(super) lo: Vec<f64>,
    pub(super) hi: Vec<f64>,
    pub(super) upper: f64,
    pub(super) fault: Option<EvalError>,
}

impl PartialEq for Cell {
    fn eq(&self, o: &Self) -> bool {
        self.upper.total_cmp(&o.upper) == Ordering::Equal
    }
}
impl Eq for Cell {}
impl PartialOrd for Cell {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Cell {
    fn cmp(&self, o: &Self) -> Ordering {
        self.upper.total_cmp(&o.upper)
    }
}

/// xorshift64*: the sampler's deterministic randomness.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (u, v) = (self.unit().max(1e-300), self.unit());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

/// The state of one constant's certification.
pub(super) struct Search<'s> {
    quantity: Quantity,
    options: &'s CertifyOptions,
    n: usize,
    rng: Rng,
    value: crate::Evaluator,
    jacobian: crate::Evaluator,
    on_boxes: crate::IntervalEvaluator<'s>,
    values_on_boxes: crate::IntervalEvaluator<'s>,
    curvature: crate::IntervalEvaluator<'s>,
    kinks: Vec<Vec<f64>>,
    reads: Vec<bool>,
    best: (f64, Vec<f64>, f64),
    /// The best few points of the ratio seen (by their f64 values), where hill climbing starts.
    starts: Vec<(f64, Vec<f64>, f64)>,
    jacobian_best: f64,
    jacobian_point: (Vec<f64>, f64),
    scale: f64,
    pub(super) upper: f64,
    converged: bool,
    pub(super) boxes: usize,
}

impl<'s> Search<'s> {
    pub(super) fn new(system: &'s System, quantity: Quantity, options: &'s CertifyOptions) -> Self {
        let of_g = quantity == Quantity::L2;
        let n = system.dim();
        Search {
            quantity,
            options,
            n,
            rng: Rng(options.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1),
            value: if of_g {
                system.g_evaluator()
            } else {
                system.f_evaluator()
            },
            jacobian: if of_g {
                system.jg_evaluator()
            } else {
                system.jf_evaluator()
            },
            on_boxes: system.interval_evaluator(if of_g {
                Output::JacobianG
            } else {
                Output::JacobianF
            }),
            values_on_boxes: system.interval_evaluator(if of_g { Output::G } else { Output::F }),
            curvature: system.interval_evaluator(if of_g {
                Output::CurvatureG
            } else {
                Output::CurvatureF
            }),
            kinks: system.kinks(),
            reads: system.jacobian_reads(of_g),
            best: (f64::NEG_INFINITY, vec![0.0; n], 0.0),
            starts: Vec::new(),
            jacobian_best: f64::NEG_INFINITY,
            jacobian_point: (vec![0.0; n], 0.0),
            scale: 0.0,
            upper: f64::INFINITY,
            converged: false,
            boxes: 0,
        }
    }

    /// The constant's ratio at `(t, x)`, `x != 0`.
    fn ratio(&mut self, t: f64, x: &[f64]) -> f64 {
        let mut v = [0.0; crate::MAX_DIMENSION];
        let v = &mut v[..self.n];
        self.value.eval(t, x, v);
        let norm2: f64 = x.iter().map(|a| a * a).sum();
        let r = match self.quantity {
            Quantity::L1 => (v.iter().map(|a| a * a).sum::<f64>() / norm2).sqrt(),
            Quantity::Mu => x.iter().zip(v.iter()).map(|(a, b)| a * b).sum::<f64>() / norm2,
            Quantity::L2 => (x
                .iter()
                .zip(v.iter())
                .map(|(a, b)| (a + b) * (a + b))
                .sum::<f64>()
                / norm2)
                .sqrt(),
        };
        if r.is_finite() && (self.starts.len() < STARTS || r > self.starts[STARTS - 1].0) {
            let at = self.starts.partition_point(|s| s.0 >= r);
            self.starts.insert(at, (r, x.to_vec(), t));
            self.starts.truncate(STARTS);
        }
        if r.is_finite() && r > self.best.0 {
            // The f64 value can overshoot the exact one (near the origin `abs(x1 + 1) - 1`
            // cancels): what is kept as the lower bound is the enclosure's lower end.
            let xs: Vec<Interval> = x.iter().map(|&a| Interval::point(a)).collect();
            let mut vs = [Interval::point(0.0); crate::MAX_DIMENSION];
            let enclosed = self
                .values_on_boxes
                .eval(Interval::point(t), &xs, &mut vs[..self.n])
                .ok();
            let lower = enclosed
                .and_then(|()| ratio_enclosure(self.quantity, x, &vs[..self.n]))
                .map(|e| e.lo);
            if let Some(lower) = lower.filter(|l| *l > self.best.0) {
                self.best = (lower, x.to_vec(), t);
            }
        }
        r
    }

    /// The point value of the supremum bounded (`||J||`, `lambda_max(sym J)`, `||I + J_g||`) and
    /// the matrix, row-major.
    fn jacobian_value(&mut self, t: f64, y: &[f64]) -> (f64, Vec<f64>) {
        let n = self.n;
        let mut j = vec![0.0; n * n];
        self.jacobian.eval(t, y, &mut j);
        if self.quantity == Quantity::L2 {
            for i in 0..n {
                j[i * n + i] += 1.0;
            }
        }
        let v = if j.iter().any(|v| !v.is_finite()) {
            f64::NAN
        } else if self.quantity == Quantity::Mu {
            let s: Vec<f64> = (0..n * n)
                .map(|k| 0.5 * (j[k] + j[(k % n) * n + k / n]))
                .collect();
            point_lambda_max_estimate(n, &s)
        } else {
            point_norm_estimate(n, &j)
        };
        if v.is_finite() {
            if v > self.jacobian_best {
                self.jacobian_best = v;
                self.jacobian_point = (y.to_vec(), t);
            }
            self.scale = self.scale.max(j.iter().fold(0.0f64, |m, e| m.max(e.abs())));
        }
        (v, j)
    }

    /// A random point of the ball (radii spread over decades, since the ratio near the origin is
    /// the linearisation's) and time.
    fn random_point(&mut self) -> (f64, Vec<f64>) {
        let dir: Vec<f64> = (0..self.n).map(|_| self.rng.normal()).collect();
        let len = dir.iter().map(|a| a * a).sum::<f64>().sqrt().max(1e-300);
        let u = self.rng.unit();
        let r = if self.options.radius.is_finite() {
            let rr = self.options.radius;
            if self.rng.unit() < 0.5 {
                rr * u.powf(1.0 / self.n as f64)
            } else {
                rr * 10f64.powf(-6.0 * u)
            }
        } else {
            10f64.powf(7.0 * u - 4.0)
        };
        let t = self.options.horizon * self.rng.unit();
        (t, dir.iter().map(|d| d / len * r).collect())
    }

    /// Random points, and the linearisation's worst directions at a few times.
    pub(super) fn sample(&mut self) {
        for _ in 0..self.options.samples {
            let (t, x) = self.random_point();
            self.ratio(t, &x);
            self.jacobian_value(t, &x);
        }
        let n = self.n;
        let tiny = 1e-6 * self.options.radius.min(1.0);
        for k in 0..=4 {
            let t = self.options.horizon * k as f64 / 4.0;
            let (_, j) = self.jacobian_value(t, &vec![0.0; n]);
            if j.iter().any(|v| !v.is_finite()) {
                continue;
            }
            let m = nalgebra::DMatrix::from_row_slice(n, n, &j);
            let direction: Vec<f64> = if self.quantity == Quantity::Mu {
                let s = (&m + m.transpose()) * 0.5;
                let e = s.symmetric_eigen();
                let top = e.eigenvalues.imax();
                e.eigenvectors.column(top).iter().copied().collect()
            } else {
                let svd = m.svd(false, true);
                let Some(v_t) = svd.v_t else { continue };
                let top = svd.singular_values.imax();
                v_t.row(top).iter().copied().collect()
            };
            for sign in [1.0, -1.0] {
                let x: Vec<f64> = direction.iter().map(|d| sign * tiny * d).collect();
                self.ratio(t, &x);
            }
        }
    }

    /// Hill climbing from the best point found, with shrinking random steps inside the ball: of
    /// the constant's ratio, or (`jacobian`) of the Jacobian's value that the upper bound bounds.
    pub(super) fn climb(&mut self, jacobian: bool) {
        if jacobian {
            let start = (
                self.jacobian_best,
                self.jacobian_point.0.clone(),
                self.jacobian_point.1,
            );
            self.climb_from(true, start);
        } else {
            // From each of the best few points seen, not only the best: the ratio's maxima are
            // often several (the linearisation's near the origin, the nonlinearity's farther out).
            for start in std::mem::take(&mut self.starts) {
                self.climb_from(false, start);
            }
        }
    }

    fn climb_from(&mut self, jacobian: bool, start: (f64, Vec<f64>, f64)) {
        let (mut value, mut x, mut t) = start;
        if !value.is_finite() {
            return;
        }
        let norm = |x: &[f64]| x.iter().map(|a| a * a).sum::<f64>().sqrt();
        let reach = if self.options.radius.is_finite() {
            self.options.radius
        } else {
            10.0
        };
        let mut step = 0.1;
        for _ in 0..2000 {
            // The ratio's steps scale with |x| (it is homogeneous near the origin); the
            // Jacobian's with the ball.
            let scale = if jacobian {
                reach
            } else {
                norm(&x).max(1e-300)
            };
            let mut y: Vec<f64> = x
                .iter()
                .map(|a| a + step * scale * self.rng.normal())
                .collect();
            let ny = norm(&y);
            if ny > self.options.radius {
                y.iter_mut().for_each(|a| *a *= self.options.radius / ny);
            }
            let s = (t + step * self.options.horizon * self.rng.normal())
                .clamp(0.0, self.options.horizon);
            let r = if jacobian {
                self.jacobian_value(s, &y).0
            } else {
                self.ratio(s, &y)
            };
            if r > value {
                (value, x, t) = (r, y, s);
            } else {
                step = (step * 0.995).max(1e-9);
            }
        }
    }

    /// The largest value the B&B may stop at.
    fn stop_level(&self) -> f64 {
        let reference = self.jacobian_best.max(self.best.0);
        let floor = 1e-3 * self.scale.max(1e-300);
        reference + self.options.target_gap * reference.abs().max(floor)
    }

    fn initial_cell(&self) -> Cell {
        let r = self.options.radius;
        let mut lo = vec![-r; self.n];
        let mut hi = vec![r; self.n];
        lo.push(0.0);
        hi.push(self.options.horizon);
        Cell {
            lo,
            hi,
            upper: f64::INFINITY,
            fault: None,
        }
    }

    /// Bounds the supremum on a cell, and samples its centre.
    fn evaluate(&mut self, mut cell: Cell) -> Cell {
        self.boxes += 1;
        let n = self.n;
        let x: Vec<Interval> = (0..n)
            .map(|i| Interval::new(cell.lo[i], cell.hi[i]))
            .collect();
        let t = Interval::new(cell.lo[n], cell.hi[n]);
        let mut j = vec![Interval::point(0.0); n * n];
        // The formulas themselves must have a value on the box too (the mean-value form needs f
        // defined along every segment); the Jacobian's tape usually holds every term whose domain
        // is restricted, but not a term that no x or t enters through a derivative.
        let mut value = [Interval::point(0.0); crate::MAX_DIMENSION];
        let defined = self.values_on_boxes.eval(t, &x, &mut value[..n]);
        match defined.and_then(|()| self.on_boxes.eval(t, &x, &mut j)) {
            Ok(()) => {
                if self.quantity == Quantity::L2 {
                    for i in 0..n {
                        j[i * n + i] = j[i * n + i]
                            .plus(Interval::point(1.0))
                            .unwrap_or(Interval::ENTIRE);
                    }
                }
                cell.upper = match self.quantity {
                    Quantity::Mu => sym_lambda_max_upper(n, &j),
                    _ => spectral_norm_upper(n, &j),
                };
                if cell.upper.is_nan() {
                    cell.upper = f64::INFINITY;
                }
                // Splitting cannot narrow the entries of an unbounded box, nor those a kink
                // across the box makes wide (a `sat(x1 + x2)`, whose kink is not along an axis):
                // where the cheap bound is not yet good enough, the vertices are tried.
                let unbounded = cell.lo.iter().chain(&cell.hi).any(|v| v.is_infinite());
                if (unbounded || self.on_boxes.straddled_kink()) && cell.upper > self.stop_level() {
                    cell.upper = cell.upper.min(vertex_bound(n, self.quantity, &j));
                }
            }
            Err(fault) => {
                cell.upper = f64::INFINITY;
                cell.fault = Some(fault);
            }
        }
        let (tc, y) = self.centre(&cell);
        self.jacobian_value(tc, &y);
        if y.iter().any(|&v| v != 0.0) {
            self.ratio(tc, &y);
        }
        cell
    }

    /// The cell's centre, pulled into the ball.
    fn centre(&self, cell: &Cell) -> (f64, Vec<f64>) {
        let mid = |lo: f64, hi: f64| match (lo.is_finite(), hi.is_finite()) {
            (true, true) => 0.5 * lo + 0.5 * hi,
            (true, false) => lo + 1.0,
            (false, true) => hi - 1.0,
            (false, false) => 0.0,
        };
        let mut y: Vec<f64> = (0..self.n).map(|i| mid(cell.lo[i], cell.hi[i])).collect();
        let norm = y.iter().map(|a| a * a).sum::<f64>().sqrt();
        if norm > self.options.radius {
            y.iter_mut().for_each(|a| *a *= self.options.radius / norm);
        }
        (mid(cell.lo[self.n], cell.hi[self.n]), y)
    }

    /// Whether the cell meets the closed ball (the distance rounded down, so never a false no).
    fn meets_ball(&self, cell: &Cell) -> bool {
        let r = self.options.radius;
        if r.is_infinite() {
            return true;
        }
        let d2 = (0..self.n).fold(0.0, |acc, i| {
            let d = if cell.lo[i] > 0.0 {
                cell.lo[i]
            } else if cell.hi[i] < 0.0 {
                -cell.hi[i]
            } else {
                0.0
            };
            add_down(acc, mul_down(d, d))
        });
        d2 <= mul_up(r, r)
    }

    /// Where to split: at a kink inside a side the Jacobian depends on first, else at the middle
    /// of the side with the largest weight ([`Search::side_weights`]); an unbounded side at 0,
    /// then at its finite end grown fourfold. None when no side is worth splitting.
    fn split_point(&mut self, cell: &Cell) -> Option<(usize, f64)> {
        let weight = self.side_weights(cell);
        let extent = |axis: usize| -> f64 {
            let e = if axis < self.n {
                2.0 * self.options.radius
            } else {
                self.options.horizon
            };
            if e.is_finite() && e > 0.0 {
                e
            } else {
                1.0
            }
        };
        let relevant = |axis: usize| self.reads[axis] && cell.hi[axis] > cell.lo[axis];
        let mut kink: Option<(f64, usize, f64)> = None;
        for axis in (0..=self.n).filter(|&a| relevant(a)) {
            let (lo, hi) = (cell.lo[axis], cell.hi[axis]);
            let width = hi - lo;
            let mid = if width.is_finite() {
                0.5 * (lo + hi)
            } else {
                0.0
            };
            let inside = self.kinks[axis].iter().copied().filter(|&k| {
                let margin = 1e-12 * (1.0 + k.abs());
                k > lo + margin && k < hi - margin
            });
            if let Some(k) = inside.min_by(|a, b| (a - mid).abs().total_cmp(&(b - mid).abs())) {
                let w = width / extent(axis);
                if kink.is_none_or(|(best, _, _)| w > best) {
                    kink = Some((w, axis, k));
                }
            }
        }
        if let Some((_, axis, k)) = kink {
            return Some((axis, k));
        }
        // An unbounded side is split at 0, then its finite end grows fourfold up to FAR: beyond,
        // the rest of the half-line is one box (its bound no longer changes with where it starts).
        let at = |axis: usize| -> Option<f64> {
            let (lo, hi) = (cell.lo[axis], cell.hi[axis]);
            let at = match (lo.is_finite(), hi.is_finite()) {
                (true, true) if hi - lo < 1e-13 * extent(axis) + 1e-300 => return None,
                (true, true) => 0.5 * lo + 0.5 * hi,
                (false, false) => 0.0,
                (true, false) if lo < 0.0 => 0.0,
                (false, true) if hi > 0.0 => 0.0,
                (true, false) if lo < FAR => (4.0 * lo).max(lo + 1.0),
                (false, true) if hi > -FAR => (4.0 * hi).min(hi - 1.0),
                _ => return None,
            };
            (at > lo && at < hi).then_some(at)
        };
        let splittable: Vec<usize> = (0..=self.n)
            .filter(|&a| relevant(a) && at(a).is_some())
            .collect();
        let axis = splittable
            .iter()
            .copied()
            .max_by(|&a, &b| weight[a].total_cmp(&weight[b]))?;
        Some((axis, at(axis)?))
    }

    /// How much each side of the box widens the Jacobian's entries: its width times the sum of
    /// the magnitudes of the entries' derivatives along it, so the box is split where splitting
    /// narrows the bound most.
    /// Where that is not known (an unbounded side, a derivative with no bounded value, or all
    /// zero: a Jacobian that is piecewise constant), the widest side relative to the domain.
    fn side_weights(&mut self, cell: &Cell) -> Vec<f64> {
        let n = self.n;
        let width = |a: usize| cell.hi[a] - cell.lo[a];
        let relative: Vec<f64> = (0..=n)
            .map(|a| {
                let e = if a < n {
                    2.0 * self.options.radius
                } else {
                    self.options.horizon
                };
                width(a) / if e.is_finite() && e > 0.0 { e } else { 1.0 }
            })
            .collect();
        if relative.iter().any(|w| w.is_infinite()) {
            return relative;
        }
        let x: Vec<Interval> = (0..n)
            .map(|i| Interval::new(cell.lo[i], cell.hi[i]))
            .collect();
        let t = Interval::new(cell.lo[n], cell.hi[n]);
        let mut d = vec![Interval::point(0.0); (n + 1) * n * n];
        if self.curvature.eval(t, &x, &mut d).is_err() {
            return relative;
        }
        let weights: Vec<f64> = (0..=n)
            .map(|a| {
                width(a)
                    * d[a * n * n..(a + 1) * n * n]
                        .iter()
                        .map(|e| e.mag())
                        .sum::<f64>()
            })
            .collect();
        if weights.iter().all(|w| w.is_finite()) && weights.iter().any(|&w| w > 0.0) {
            weights
        } else {
            relative
        }
    }

    pub(super) fn branch_and_bound(
        &mut self,
        started: Instant,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<(), CertifyError> {
        let mut reported = started;
        let first = self.evaluate(self.initial_cell());
        let mut heap = BinaryHeap::from([first]);
        let mut finished: Vec<Cell> = Vec::new();
        while let Some(top) = heap.peek() {
            if top.upper <= self.stop_level() {
                break;
            }
            // The clock is read every split: a box costs microseconds, a clock read nanoseconds.
            let out_of_budget =
                self.boxes >= self.options.max_boxes || started.elapsed() >= self.options.max_time;
            if out_of_budget {
                break;
            }
            if reported.elapsed() >= PROGRESS_INTERVAL {
                reported = Instant::now();
                let upper = finished.iter().map(|c| c.upper).fold(top.upper, f64::max);
                progress(&Progress {
                    quantity: self.quantity,
                    boxes: self.boxes,
                    upper,
                    jacobian_lower: self.jacobian_best,
                    elapsed: started.elapsed(),
                });
            }
            let cell = heap.pop().expect("peeked");
            let Some((axis, at)) = self.split_point(&cell) else {
                if let Some(fault) = cell.fault {
                    // A box too small to split that still has no bounded value: a real
                    // singularity, or one too close to tell.
                    return Err(self.domain(fault));
                }
                finished.push(cell);
                continue;
            };
            let parent = cell.upper;
            let (mut left, mut right) = (cell.clone(), cell);
            left.hi[axis] = at;
            right.lo[axis] = at;
            for child in [left, right] {
                if self.meets_ball(&child) {
                    let mut child = self.evaluate(Cell {
                        fault: None,
                        upper: f64::INFINITY,
                        ..child
                    });
                    // The parent's bound holds on the child too: the bound never grows by a split
                    // (the midpoint-radius norm is not monotone under inclusion by itself).
                    if child.upper > parent {
                        child.upper = parent;
                        child.fault = None;
                    }
                    heap.push(child);
                }
            }
        }
        let worst = heap.iter().chain(&finished).max();
        if let Some(fault) = worst.and_then(|c| c.fault.clone()) {
            return Err(self.domain(fault));
        }
        self.upper = worst.map_or(f64::NEG_INFINITY, |c| c.upper);
        self.converged = self.upper <= self.stop_level();
        Ok(())
    }

    fn domain(&self, fault: EvalError) -> CertifyError {
        CertifyError::Domain(fault, self.options.radius, self.options.horizon)
    }

    pub(super) fn bound(self, started: Instant) -> Bound {
        let (lower, witness_x, witness_t) = self.best;
        Bound {
            quantity: self.quantity,
            lower,
            upper: self.upper,
            witness_x,
            witness_t,
            jacobian_lower: self.jacobian_best,
            converged: self.converged,
            boxes: self.boxes,
            shell_radius: None,
            elapsed: started.elapsed(),
        }
    }
}

/// On an unbounded box splitting cannot narrow the entries (a `cos(x1)` stays `[-1, 1]`), but
/// the norm and `lambda_max` are convex in the matrix, so their supremum over an interval matrix
/// is at a vertex: the widest few entries are enumerated at their endpoints (the rest kept as a
/// remainder), which is exact when no more than [`VERTEX_ENTRIES`] entries are wide.
fn vertex_bound(n: usize, quantity: Quantity, m: &[Interval]) -> f64 {
    let m = if quantity == Quantity::Mu {
        symmetric_part(n, m)
    } else {
        m.to_vec()
    };
    if m.iter().any(|e| !e.is_bounded()) {
        return f64::INFINITY;
    }
    // Entries to enumerate: the widest, a symmetric pair counted once.
    let mut wide: Vec<usize> = (0..n * n)
        .filter(|&k| m[k].lo < m[k].hi && (quantity != Quantity::Mu || k % n >= k / n))
        .collect();
    wide.sort_by(|&a, &b| m[b].width().total_cmp(&m[a].width()));
    wide.truncate(VERTEX_ENTRIES);
    let mut worst = f64::NEG_INFINITY;
    for corner in 0..(1u32 << wide.len()) {
        let mut v = m.clone();
        for (bit, &k) in wide.iter().enumerate() {
            let end = if corner >> bit & 1 == 1 {
                m[k].hi
            } else {
                m[k].lo
            };
            v[k] = Interval::point(end);
            if quantity == Quantity::Mu {
                v[(k % n) * n + k / n] = Interval::point(end);
            }
        }
        let b = match quantity {
            Quantity::Mu => sym_lambda_max_upper(n, &v),
            _ => spectral_norm_upper(n, &v),
        };
        worst = worst.max(b);
    }
    worst
}

/// How many of the best points seen the ratio's hill climbing starts from.
const STARTS: usize = 8;

/// Where splitting an unbounded side stops (see [`Search::split_point`]).
const FAR: f64 = 1e6;

/// How many wide entries [`vertex_bound`] enumerates (2^k corners).
const VERTEX_ENTRIES: usize = 4;

#[cfg(test)]
mod tests {
    use super::*;

    /// A box is dropped (not meeting the ball) only where exact arithmetic says so: integer
    /// corners whose squared distance (57 bits) the `f64` sum rounds, against radii within a few
    /// ulps of that distance.
    #[test]
    fn a_box_is_dropped_only_if_it_misses_the_ball() {
        let system = System::parse(&["-x1", "-x2", "-x3"], &["-x1", "-x2", "-x3"]).unwrap();
        let mut state = 0x3e75u64;
        let mut int = |below: i64| {
            state ^= state >> 12;
            state ^= state << 25;
            state ^= state >> 27;
            (state.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 1) as i64 % (2 * below + 1) - below
        };
        let (mut met, mut missed) = (0, 0);
        for _ in 0..100_000 {
            // Mostly boxes away from every axis, so that all three squares are rounded.
            let lo: Vec<i64> = (0..3)
                .map(|_| {
                    let v = int(1 << 28);
                    if int(3) == 0 {
                        v
                    } else {
                        v.signum() * (v.abs() | 1 << 27)
                    }
                })
                .collect();
            let hi: Vec<i64> = lo
                .iter()
                .map(|&l| {
                    if l < 0 {
                        l + int(1 << 26).abs()
                    } else {
                        l + int(1 << 27).abs()
                    }
                })
                .collect();
            let near2: i128 = lo
                .iter()
                .zip(&hi)
                .map(|(&l, &h)| {
                    let d = i128::from(if l > 0 {
                        l
                    } else if h < 0 {
                        -h
                    } else {
                        0
                    });
                    d * d
                })
                .sum();
            let mut r = (near2 as f64).sqrt().max(1.0);
            for _ in 0..int(3).abs() {
                r = if int(1) > 0 {
                    r.next_up()
                } else {
                    r.next_down()
                };
            }
            // r = m 2^-e exactly (e > 0 here): r^2 < near2 <=> floor(m^2 / 2^2e) < near2, near2
            // being an integer.
            let bits = r.to_bits();
            let m = u128::from((bits & ((1u64 << 52) - 1)) | 1 << 52);
            let e = 1075 - ((bits >> 52) & 0x7ff) as u32;
            assert!(e > 0);
            let outside = (m * m).checked_shr(2 * e).unwrap_or(0) < near2 as u128;
            let options = CertifyOptions {
                radius: r,
                horizon: 0.0,
                ..CertifyOptions::default()
            };
            let search = Search::new(&system, Quantity::L1, &options);
            let mut cell = search.initial_cell();
            for i in 0..3 {
                cell.lo[i] = lo[i] as f64;
                cell.hi[i] = hi[i] as f64;
            }
            if search.meets_ball(&cell) {
                met += 1;
            } else {
                missed += 1;
                assert!(outside, "box {lo:?}..{hi:?} dropped: near^2 {near2}, R {r}");
            }
        }
        assert!(met > 1000 && missed > 1000, "{met} met, {missed} missed");
    }
}

//! The certifier: sound upper bounds, and sampled lower bounds with their witnesses, of the
//! theorem's constants for a system written as formulas, on the ball `B(R)` and `t` in `[0, T]`.
//!
//! With `f(t, 0) = 0`, the mean-value form gives `||f(t, x)|| <= sup ||J_f(t, y)||_2 ||x||` and
//! `<x, f(t, x)> <= sup lambda_max((J_f + J_f^T) / 2) ||x||^2` over `y` in the ball (the segment
//! from 0 to `x` stays in it), and `||x + g(t, x)|| <= sup ||I + J_g(t, y)||_2 ||x||` likewise. At
//! the kinks of `sat`, `abs`, `min`, `max` the Jacobian's entries are the intervals of one-sided
//! derivatives, and the bound still holds (`../shared/notes/certify.md`).
//!
//! Each supremum is bounded by branch and bound: boxes covering the ball (boxes that miss it are
//! dropped, the test rounded so that none that meets it is), each bounded by interval evaluation
//! of the Jacobian tape and a rigorous norm of the interval matrix ([`crate::matrix`]); the box
//! with the largest bound is split, at a kink of a formula where one lies inside it (so that on
//! the paper's example every box sees one side of every kink and the bound reaches the vertex
//! value), else at the middle of its widest side. It stops when the largest bound is within the
//! target gap of the largest point value of the same supremum found (then the mean-value bound
//! is as tight as it can be made), or when the budget is spent: the bound is still sound, the gap
//! is reported.
//!
//! On a finite ball the mean-value bound counts a quadratic term's growth twice (Lorenz: the
//! Jacobian's sup is 79, the ratio's about 48), so with what is left of the budget a second bound
//! is tried: the Jacobian's sup on an inner ball `B(r0)` (`r0 = R/4`, then `R/16`), where the
//! mean-value form holds on its own, and the ratio itself on the shell `r0 <= ||x|| <= R`, by branch and bound of its
//! interval evaluation on boxes (which miss the origin, so `||x||` is bounded below there). The
//! constant is at most the larger of the two, and the smaller of the two methods' bounds is kept.
//!
//! The lower bound is of the constant itself (`sup ||f(t, x)|| / ||x||`, ...): random points of
//! the ball, the top singular (or eigen-) vector of the linearisation at the origin, and the
//! boxes' centres, refined by a local search; the best with its witness `x*`, `t*`.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

use crate::graph::Id;
use crate::interval::{add_down, add_up, mul_down, mul_up, Interval};
use crate::matrix::{
    point_lambda_max_estimate, point_norm_estimate, spectral_norm_upper, sym_lambda_max_upper,
    symmetric_part,
};
use crate::system::{EvalError, Output, System};
use crate::tape::Tape;
use crate::Component;

/// Which constant.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Quantity {
    /// `L1 = sup ||f(t, x)|| / ||x||`, bounded by `sup ||J_f||_2`.
    L1,
    /// `mu = sup <x, f(t, x)> / ||x||^2`, bounded by the logarithmic norm of `J_f`.
    Mu,
    /// `L2 = sup ||x + g(t, x)|| / ||x||`, bounded by `sup ||I + J_g||_2`.
    L2,
}

impl std::fmt::Display for Quantity {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        out.write_str(match self {
            Quantity::L1 => "L1",
            Quantity::Mu => "mu",
            Quantity::L2 => "L2",
        })
    }
}

/// Where and how hard to certify.
#[derive(Debug, Clone, PartialEq)]
pub struct CertifyOptions {
    /// `R`, the ball's radius; `f64::INFINITY` for all of `R^n`.
    pub radius: f64,
    /// `T`: `t` ranges over `[0, T]`.
    pub horizon: f64,
    /// Stop when `upper <= (1 + gap) * ` the best point value of the supremum bounded.
    pub target_gap: f64,
    /// At most this many boxes per constant.
    pub max_boxes: usize,
    /// At most this long per constant.
    pub max_time: Duration,
    /// Random points sampled for the lower bound (before the local search).
    pub samples: usize,
    /// The sampling's seed (results are deterministic for a given seed and budget of boxes).
    pub seed: u64,
}

impl Default for CertifyOptions {
    fn default() -> Self {
        CertifyOptions {
            radius: f64::INFINITY,
            horizon: 10.0,
            target_gap: 0.01,
            max_boxes: 2_000_000,
            max_time: Duration::from_secs(10),
            samples: 2000,
            seed: 1,
        }
    }
}

/// One certified constant: `lower <= the constant <= upper`.
#[derive(Debug, Clone, PartialEq)]
pub struct Bound {
    /// Which constant.
    pub quantity: Quantity,
    /// The best value of the constant's ratio found by sampling (a lower bound of it).
    pub lower: f64,
    /// A rigorous upper bound.
    pub upper: f64,
    /// The point `x*` where `lower` was found.
    pub witness_x: Vec<f64>,
    /// The time `t*` where `lower` was found.
    pub witness_t: f64,
    /// The best point value of the Jacobian's supremum that `upper` bounds (`||J_f(t, y)||_2`,
    /// ...): how close the branch and bound came to what the mean-value method can give. Where
    /// the shell gave `upper` ([`Bound::shell_radius`]) it may be below this.
    pub jacobian_lower: f64,
    /// Whether `upper` came within the target gap of `jacobian_lower` (or, where the shell gave
    /// `upper`, of `lower`); else the budget ran out first, or (shell) the inner ball's bound is
    /// what stands in the way.
    pub converged: bool,
    /// Boxes evaluated.
    pub boxes: usize,
    /// Time spent.
    pub elapsed: Duration,
    /// `Some(r0)` where `upper` came from the inner ball `B(r0)` and the shell around it rather
    /// than from the Jacobian on the whole ball (see the module's docs).
    pub shell_radius: Option<f64>,
}

impl Bound {
    /// `upper / lower - 1` (relative to `|lower|`), the gap the certificate leaves.
    pub fn gap(&self) -> f64 {
        (self.upper - self.lower) / self.lower.abs()
    }
}

/// The three constants of a system.
#[derive(Debug, Clone, PartialEq)]
pub struct Certificate {
    /// `L1`.
    pub l1: Bound,
    /// `mu` (as bounded: the theorem needs it positive; the caller keeps `max(mu, small)`).
    pub mu: Bound,
    /// `L2`.
    pub l2: Bound,
}

/// Why a system's constants cannot be certified.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CertifyError {
    /// The radius is not a positive number (or infinity).
    #[error("radius {0} is not a positive number: expected R > 0, or no radius for R = inf")]
    BadRadius(f64),
    /// The horizon is negative or not finite.
    #[error("horizon {0} is not a finite number >= 0")]
    BadHorizon(f64),
    /// The target gap is not positive.
    #[error("target gap {0} is not a positive number")]
    BadGap(f64),
    /// The origin is not an equilibrium: `f(t, 0) != 0` or `g(t, 0) != 0`.
    #[error("{component} = `{formula}` is {value} at x = 0, t = {t}: the origin must be an equilibrium ({which}(t, 0) = 0) for the constants to exist")]
    NotEquilibrium {
        /// The formula.
        component: Component,
        /// Its text.
        formula: String,
        /// Its value there.
        value: f64,
        /// The time.
        t: f64,
        /// `f` or `g`.
        which: &'static str,
    },
    /// `f(t, 0)` or `g(t, 0)` was 0 wherever sampled but could not be proven 0 for every `t`.
    #[error("{component} = `{formula}` could not be proven to be 0 at x = 0 for every t in [0, {horizon}]: the origin must be an equilibrium ({which}(t, 0) = 0); write the formula so that each term vanishes at x = 0 (e.g. as a product with x1)")]
    EquilibriumUnproven {
        /// The formula.
        component: Component,
        /// Its text.
        formula: String,
        /// `f` or `g`.
        which: &'static str,
        /// The horizon `T`.
        horizon: f64,
    },
    /// With `R = inf`, a term whose derivative is unbounded on all of `R^n`.
    #[error("{component}, column {column}: `{expression}` has a derivative in x{variable} that is unbounded on all of R^n: give a finite radius")]
    Unbounded {
        /// The formula.
        component: Component,
        /// The term's first column.
        column: usize,
        /// The term's text.
        expression: String,
        /// The variable (1-based).
        variable: usize,
    },
    /// An expression with no bounded value on part of the ball.
    #[error("{0} (on the ball of radius {1}, t in [0, {2}])")]
    Domain(EvalError, f64, f64),
}

/// How a certification is getting on, reported while it runs (for a command's progress line).
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// The constant being bounded.
    pub quantity: Quantity,
    /// Boxes evaluated so far.
    pub boxes: usize,
    /// The upper bound so far (the largest bound of the boxes not yet split).
    pub upper: f64,
    /// The best point value of the supremum bounded found so far.
    pub jacobian_lower: f64,
    /// Time spent on this constant.
    pub elapsed: Duration,
}

/// How often [`certify_with_progress`] reports.
pub const PROGRESS_INTERVAL: Duration = Duration::from_millis(250);

/// Certifies `L1`, `mu` and `L2`.
pub fn certify(system: &System, options: &CertifyOptions) -> Result<Certificate, CertifyError> {
    certify_with_progress(system, options, &mut |_| {})
}

/// Certifies `L1`, `mu` and `L2`, calling `progress` every [`PROGRESS_INTERVAL`] while a branch
/// and bound runs (a command prints it once a certification has taken more than a second).
pub fn certify_with_progress(
    system: &System,
    options: &CertifyOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Certificate, CertifyError> {
    Ok(Certificate {
        l1: certify_one_with_progress(system, Quantity::L1, options, progress)?,
        mu: certify_one_with_progress(system, Quantity::Mu, options, progress)?,
        l2: certify_one_with_progress(system, Quantity::L2, options, progress)?,
    })
}

/// Certifies one constant.
pub fn certify_one(
    system: &System,
    quantity: Quantity,
    options: &CertifyOptions,
) -> Result<Bound, CertifyError> {
    certify_one_with_progress(system, quantity, options, &mut |_| {})
}

/// Certifies one constant, reporting progress as [`certify_with_progress`] does.
pub fn certify_one_with_progress(
    system: &System,
    quantity: Quantity,
    options: &CertifyOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<Bound, CertifyError> {
    check_options(options)?;
    check_equilibrium(system, options)?;
    let of_g = quantity == Quantity::L2;
    if options.radius.is_infinite() {
        check_globally_bounded(system, of_g, options)?;
    }
    let started = Instant::now();
    // On a finite ball the shell's method may do better than the Jacobian's (see the module's
    // docs): the Jacobian's search gets half the budget, the shell what is left of it.
    let first = if options.radius.is_finite() {
        CertifyOptions {
            max_boxes: options.max_boxes / 2,
            max_time: options.max_time / 2,
            ..options.clone()
        }
    } else {
        options.clone()
    };
    let mut search = Search::new(system, quantity, &first);
    search.sample();
    search.climb(true);
    search.branch_and_bound(started, progress)?;
    search.climb(false);
    let mut bound = search.bound(started);
    if options.radius.is_finite() && bound.upper > stop_level_of(bound.lower, options.target_gap) {
        tighten_on_shell(system, quantity, options, started, &mut bound)?;
    }
    bound.elapsed = started.elapsed();
    Ok(bound)
}

/// The largest upper bound that counts as within the target gap of `lower`.
fn stop_level_of(lower: f64, gap: f64) -> f64 {
    lower + gap * lower.abs()
}

/// The mean-value bound counts a quadratic term's growth twice (its Jacobian grows twice as fast
/// as its secant), so on a finite ball a second bound is tried with what is left of the budget:
/// the Jacobian's supremum on the inner ball `B(R / 4)` (the mean-value form holds there on its
/// own), and on the shell `R / 4 <= ||x|| <= R` the ratio itself, evaluated on boxes in interval
/// arithmetic (a box that misses the origin has `||x||` bounded below). The constant is at most
/// the larger of the two; the bound kept is the smaller of the two methods'.
fn tighten_on_shell(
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

fn check_options(o: &CertifyOptions) -> Result<(), CertifyError> {
    if o.radius.is_nan() || o.radius <= 0.0 {
        return Err(CertifyError::BadRadius(o.radius));
    }
    if !(o.horizon >= 0.0 && o.horizon.is_finite()) {
        return Err(CertifyError::BadHorizon(o.horizon));
    }
    if o.target_gap.is_nan() || o.target_gap <= 0.0 {
        return Err(CertifyError::BadGap(o.target_gap));
    }
    Ok(())
}

/// `f(t, 0) = 0` and `g(t, 0) = 0` for every `t` in `[0, T]`, proven by evaluating them at
/// the origin on the whole interval of `t`: the mean-value bound needs it exactly. A component
/// whose interval is not exactly 0 is sampled at 65 irregular times to name a nonzero value;
/// where none is found it is refused as unproven rather than trusted.
fn check_equilibrium(system: &System, o: &CertifyOptions) -> Result<(), CertifyError> {
    let n = system.dim();
    let origin = vec![Interval::point(0.0); n];
    let times = Interval::new(0.0, o.horizon);
    let mut enclosure = vec![Interval::point(0.0); n];
    for (which, output) in [("f", Output::F), ("g", Output::G)] {
        let proven = system
            .interval_evaluator(output)
            .eval(times, &origin, &mut enclosure)
            .is_ok();
        for i in 0..n {
            if proven && enclosure[i] == Interval::point(0.0) {
                continue;
            }
            let component = if which == "f" {
                Component::F(i + 1)
            } else {
                Component::G(i + 1)
            };
            let sources = if which == "f" {
                system.f_sources()
            } else {
                system.g_sources()
            };
            let formula = sources[i].clone();
            return Err(
                match nonzero_at_origin(system, which == "g", i, o.horizon) {
                    Some((t, value)) => CertifyError::NotEquilibrium {
                        component,
                        formula,
                        value,
                        t,
                        which,
                    },
                    None => CertifyError::EquilibriumUnproven {
                        component,
                        formula,
                        which,
                        horizon: o.horizon,
                    },
                },
            );
        }
    }
    Ok(())
}

/// A time at which component `i` of `f` (or `g`) is not 0 at the origin, and its value there.
fn nonzero_at_origin(system: &System, of_g: bool, i: usize, horizon: f64) -> Option<(f64, f64)> {
    let n = system.dim();
    let mut eval = if of_g {
        system.g_evaluator()
    } else {
        system.f_evaluator()
    };
    let (zero, mut out) = (vec![0.0; n], vec![0.0; n]);
    (0..=64).find_map(|k| {
        // Irregularly spaced, so that no periodic term vanishes at every point checked.
        let s = if k == 0 {
            0.0
        } else {
            ((k as f64 * 0.618_033_988_749_895).fract() + k as f64 / 64.0) / 2.0
        };
        let t = horizon * s.min(1.0);
        eval.eval(t, &zero, &mut out);
        (out[i] != 0.0).then_some((t, out[i]))
    })
}

/// With `R = inf`, every Jacobian entry must be bounded on all of `R^n`: else the term of the
/// formula the unbounded derivative comes from is named (the smallest whose derivative is
/// unbounded while its parts' are bounded, e.g. `x1*x3` in Lorenz).
fn check_globally_bounded(
    system: &System,
    of_g: bool,
    o: &CertifyOptions,
) -> Result<(), CertifyError> {
    let n = system.dim();
    let graph = system.graph();
    let whole = vec![Interval::ENTIRE; n];
    let t = Interval::new(0.0, o.horizon);
    let unbounded = |id: Id| -> bool {
        let tape = Tape::compile(graph, &[id]);
        let mut out = [Interval::point(0.0)];
        let mut regs = Vec::new();
        match System::eval_box(&tape, t, &whole, &mut regs, &mut out) {
            Ok(()) => !out[0].is_bounded(),
            Err(_) => true,
        }
    };
    for &root in system.roots(of_g) {
        for var in 0..n {
            let Some(d) = graph.derivative_of(root, var) else {
                continue;
            };
            if !unbounded(d) {
                continue;
            }
            let mut node = root;
            while let Some(child) = graph
                .children(node)
                .find(|&c| graph.derivative_of(c, var).is_some_and(&unbounded))
            {
                node = child;
            }
            let origin = graph.origin_of(node);
            return Err(CertifyError::Unbounded {
                component: origin.component,
                column: origin.start,
                expression: system.expression_text(origin),
                variable: var + 1,
            });
        }
    }
    Ok(())
}

/// A box of `(x, t)`: `n` sides of `x`, then `t`; and its bound.
#[derive(Debug, Clone)]
struct Cell {
    lo: Vec<f64>,
    hi: Vec<f64>,
    upper: f64,
    fault: Option<EvalError>,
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
struct Search<'s> {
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
    jacobian_best: f64,
    jacobian_point: (Vec<f64>, f64),
    scale: f64,
    upper: f64,
    converged: bool,
    boxes: usize,
}

impl<'s> Search<'s> {
    fn new(system: &'s System, quantity: Quantity, options: &'s CertifyOptions) -> Self {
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
        if r.is_finite() && r > self.best.0 {
            self.best = (r, x.to_vec(), t);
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
    fn sample(&mut self) {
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
    fn climb(&mut self, jacobian: bool) {
        let (mut value, mut x, mut t) = if jacobian {
            (
                self.jacobian_best,
                self.jacobian_point.0.clone(),
                self.jacobian_point.1,
            )
        } else {
            self.best.clone()
        };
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

    fn branch_and_bound(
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

    fn bound(self, started: Instant) -> Bound {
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

/// Where splitting an unbounded side stops (see [`Search::split_point`]).
const FAR: f64 = 1e6;

/// How many wide entries [`vertex_bound`] enumerates (2^k corners).
const VERTEX_ENTRIES: usize = 4;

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
//! of the Jacobian tape and a rigorous norm of the interval matrix (src/matrix.rs); the box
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

use std::time::{Duration, Instant};

use crate::graph::Id;
use crate::interval::Interval;
use crate::system::{EvalError, Output, System};
use crate::tape::Tape;
use crate::Component;

mod search;
mod shell;

use search::Search;
use shell::tighten_on_shell;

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

/// One line: `L1 in [6.398452, 6.454904] (gap 0.88 %, 29 boxes, 0.004 s), lower at x* = [..],
/// t* = 0`, with what did not converge or which method gave the bound said.
impl std::fmt::Display for Bound {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            out,
            "{} in [{:.6}, {:.6}] (gap {:.2} %, {} boxes, {:.3} s",
            self.quantity,
            self.lower,
            self.upper,
            100.0 * self.gap(),
            self.boxes,
            self.elapsed.as_secs_f64()
        )?;
        if let Some(r0) = self.shell_radius {
            write!(out, ", by the ball of radius {r0} and the shell around it")?;
        }
        if !self.converged {
            write!(out, ", target gap not reached")?;
        }
        let x: Vec<String> = self.witness_x.iter().map(|v| format!("{v:.6}")).collect();
        write!(
            out,
            "), lower at x* = [{}], t* = {:.6}",
            x.join(", "),
            self.witness_t
        )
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

/// The constant's ratio at the point `(t, x)`, `x != 0` (`||f|| / ||x||`, `<x, f> / ||x||^2` or
/// `||x + g|| / ||x||`), enclosed with outward rounding: its lower end is a lower bound of the
/// constant even where the plain `f64` ratio is off by cancellation.
pub fn ratio_at(
    system: &System,
    quantity: Quantity,
    t: f64,
    x: &[f64],
) -> Result<Interval, EvalError> {
    let n = system.dim();
    let which = if quantity == Quantity::L2 {
        Output::G
    } else {
        Output::F
    };
    let xs: Vec<Interval> = x.iter().map(|&a| Interval::point(a)).collect();
    let mut v = vec![Interval::point(0.0); n];
    system
        .interval_evaluator(which)
        .eval(Interval::point(t), &xs, &mut v)?;
    Ok(ratio_enclosure(quantity, x, &v).unwrap_or(Interval::ENTIRE))
}

/// The ratio's enclosure from the enclosures `v` of `f(t, x)` (or `g`) at the point `x`.
pub(crate) fn ratio_enclosure(quantity: Quantity, x: &[f64], v: &[Interval]) -> Option<Interval> {
    fn sum(
        mut terms: impl Iterator<Item = Result<Interval, crate::DomainError>>,
    ) -> Result<Interval, crate::DomainError> {
        terms.try_fold(Interval::point(0.0), |acc, e| acc.plus(e?))
    }
    let point = |a: f64| Interval::point(a);
    let norm2 = sum(x.iter().map(|&a| point(a).powi(2))).ok()?;
    let ratio = match quantity {
        Quantity::L1 => sum(v.iter().map(|e| e.powi(2))).and_then(|s| s.over(norm2)?.sqrt()),
        Quantity::Mu => {
            sum(x.iter().zip(v).map(|(&a, e)| point(a).times(*e))).and_then(|s| s.over(norm2))
        }
        Quantity::L2 => sum(x.iter().zip(v).map(|(&a, e)| point(a).plus(*e)?.powi(2)))
            .and_then(|s| s.over(norm2)?.sqrt()),
    };
    ratio.ok()
}

/// The largest upper bound that counts as within the target gap of `lower`.
pub(crate) fn stop_level_of(lower: f64, gap: f64) -> f64 {
    lower + gap * lower.abs()
}

pub(crate) fn check_options(o: &CertifyOptions) -> Result<(), CertifyError> {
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
pub(crate) fn check_equilibrium(system: &System, o: &CertifyOptions) -> Result<(), CertifyError> {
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

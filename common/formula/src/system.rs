//! A system `x' = f(t, x)`, impulse `u = g(t, x)`, of dimension `n`: its formulas parsed into one
//! graph, their Jacobians in `x` derived symbolically, and the four tapes (`f`, `g`, `J_f`,
//! `J_g`) compiled once.

use crate::graph::{Graph, Id, Op, Origin, TIME};
use crate::interval::{DomainError, Interval};
use crate::parse::{parse, FormulaError};
use crate::point::PointProgram;
use crate::tape::{Tape, TapeFault};
use crate::{Component, MAX_DIMENSION};

/// Why a system cannot be built from its formulas.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SystemError {
    /// `f` has no component, or more than [`MAX_DIMENSION`].
    #[error("f has {0} components: expected 1 to {MAX_DIMENSION} (the dimension n of x1..xn)")]
    Dimension(usize),
    /// `g` has another number of components than `f`.
    #[error("g has {g} components but f has {f}: the impulse must have one per state component")]
    Mismatch {
        /// Components of `f`.
        f: usize,
        /// Components of `g`.
        g: usize,
    },
    /// A formula does not parse.
    #[error(transparent)]
    Formula(#[from] FormulaError),
}

/// Where an expression has no bounded value on a box: the expression, where it was written, why.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{component}, column {column}: `{expression}`{}: {reason}", if *.in_derivative { " (in its derivative)" } else { "" })]
pub struct EvalError {
    /// The formula.
    pub component: Component,
    /// The expression's first column, 1-based.
    pub column: usize,
    /// The expression's text.
    pub expression: String,
    /// Why it has no bounded value.
    pub reason: DomainError,
    /// Whether it is the expression's derivative (which the certifier evaluates) that has none:
    /// `log(1 + x1)` is defined where its derivative `1 / (1 + x1)` still divides by 0.
    pub in_derivative: bool,
}

/// A parsed, differentiated and compiled system.
#[derive(Debug, Clone)]
pub struct System {
    n: usize,
    f_sources: Vec<String>,
    g_sources: Vec<String>,
    graph: Graph,
    f: Vec<Id>,
    g: Vec<Id>,
    jf: Vec<Id>,
    jg: Vec<Id>,
    pub(crate) f_tape: Tape,
    pub(crate) g_tape: Tape,
    pub(crate) jf_tape: Tape,
    pub(crate) jg_tape: Tape,
    /// The Jacobians' derivatives in each `x_k` and then `t`, `(n + 1) n^2` entries, axis-major:
    /// how fast each entry changes along each side, to pick the side of a box to split.
    pub(crate) jf_curvature_tape: Tape,
    pub(crate) jg_curvature_tape: Tape,
}

/// Which of a system's tapes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Output {
    /// `f(t, x)`.
    F,
    /// `g(t, x)`.
    G,
    /// `J_f(t, x)`, row-major.
    JacobianF,
    /// `J_g(t, x)`, row-major.
    JacobianG,
    /// The derivatives of `J_f` in `x_1 .. x_n` and `t`: `(n + 1) n^2` entries, axis-major.
    CurvatureF,
    /// The derivatives of `J_g` likewise.
    CurvatureG,
}

/// Evaluates one tape on boxes `t x x` in interval arithmetic with outward rounding: each output
/// holds every value the formula takes on the box, or the error names the expression that has no
/// bounded value there. Its scratch is kept from box to box.
#[derive(Debug, Clone)]
pub struct IntervalEvaluator<'s> {
    system: &'s System,
    tape: &'s Tape,
    regs: Vec<Interval>,
}

impl IntervalEvaluator<'_> {
    /// Writes the outputs' intervals on the box into `out`.
    pub fn eval(
        &mut self,
        t: Interval,
        x: &[Interval],
        out: &mut [Interval],
    ) -> Result<(), EvalError> {
        System::eval_box(self.tape, t, x, &mut self.regs, out).map_err(|f| self.system.fault(f))
    }

    /// Whether the last box evaluated lies across a kink of `abs`, `sat`, `min` or `max` that the
    /// outputs depend on (a slope took the values of both sides).
    pub fn straddled_kink(&self) -> bool {
        self.tape.straddles_kink(&self.regs)
    }

    /// How many values [`IntervalEvaluator::eval`] writes.
    pub fn outputs(&self) -> usize {
        self.tape.outputs()
    }
}

/// Evaluates one tape in points into a caller's buffer, without allocating: it owns its scratch.
#[derive(Debug, Clone)]
pub struct Evaluator {
    program: PointProgram,
    regs: Vec<f64>,
}

impl Evaluator {
    fn new(tape: &Tape, n: usize) -> Self {
        let program = PointProgram::compile(tape, n);
        Evaluator {
            regs: program.scratch(),
            program,
        }
    }

    /// Writes the outputs at `(t, x)` into `out` (`x` and `out` of the system's dimension, or
    /// `n * n` for a Jacobian, row-major).
    #[inline]
    pub fn eval(&mut self, t: f64, x: &[f64], out: &mut [f64]) {
        self.program.eval(t, x, &mut self.regs, out);
    }

    /// How many values [`Evaluator::eval`] writes.
    pub fn outputs(&self) -> usize {
        self.program.outputs()
    }
}

impl System {
    /// Parses `f` and `g` (`n` components each, `1 <= n <=` [`MAX_DIMENSION`]), derives the
    /// Jacobians and compiles the tapes.
    pub fn parse<S: AsRef<str>>(f: &[S], g: &[S]) -> Result<System, SystemError> {
        let n = f.len();
        if !(1..=MAX_DIMENSION).contains(&n) {
            return Err(SystemError::Dimension(n));
        }
        if g.len() != n {
            return Err(SystemError::Mismatch { f: n, g: g.len() });
        }
        let mut graph = Graph::new();
        let mut roots =
            |sources: &[S], component: fn(usize) -> Component| -> Result<Vec<Id>, FormulaError> {
                sources
                    .iter()
                    .enumerate()
                    .map(|(i, s)| parse(&mut graph, s.as_ref(), component(i + 1), n))
                    .collect()
            };
        let f_roots = roots(f, Component::F)?;
        let g_roots = roots(g, Component::G)?;
        let sources = |s: &[S]| s.iter().map(|s| s.as_ref().to_string()).collect();
        Ok(System::from_graph(
            n,
            sources(f),
            sources(g),
            graph,
            f_roots,
            g_roots,
        ))
    }

    /// Differentiates the roots of `f` and `g` in `graph` and compiles the tapes.
    fn from_graph(
        n: usize,
        f_sources: Vec<String>,
        g_sources: Vec<String>,
        mut graph: Graph,
        f_roots: Vec<Id>,
        g_roots: Vec<Id>,
    ) -> System {
        let jacobian = |graph: &mut Graph, rows: &[Id]| -> Vec<Id> {
            rows.iter()
                .flat_map(|&r| (0..n).map(move |j| (r, j)))
                .map(|(r, j)| graph.derivative(r, j))
                .collect()
        };
        let jf = jacobian(&mut graph, &f_roots);
        let jg = jacobian(&mut graph, &g_roots);
        let curvature = |graph: &mut Graph, entries: &[Id]| -> Vec<Id> {
            let axes: Vec<usize> = (0..n).chain([TIME]).collect();
            axes.iter()
                .flat_map(|&k| entries.iter().map(move |&e| (e, k)))
                .map(|(e, k)| graph.derivative(e, k))
                .collect()
        };
        let jf_curvature = curvature(&mut graph, &jf);
        let jg_curvature = curvature(&mut graph, &jg);
        System {
            n,
            f_sources,
            g_sources,
            f_tape: Tape::compile(&graph, &f_roots),
            g_tape: Tape::compile(&graph, &g_roots),
            jf_tape: Tape::compile(&graph, &jf),
            jg_tape: Tape::compile(&graph, &jg),
            jf_curvature_tape: Tape::compile(&graph, &jf_curvature),
            jg_curvature_tape: Tape::compile(&graph, &jg_curvature),
            graph,
            f: f_roots,
            g: g_roots,
            jf,
            jg,
        }
    }

    /// The system in the coordinates `z` with `x = T z`: `z' = S f(t, T z)`, impulse
    /// `S g(t, T z)`, for `n x n` row-major `S` and `T` taken exactly as the `f64` they are (the
    /// caller bounds `||S T - I||`). Each node keeps the origin of the one it replaces, so errors
    /// still name the formulas as written.
    pub(crate) fn in_coordinates(&self, s: &[f64], t: &[f64]) -> System {
        let n = self.n;
        let old = &self.graph;
        let mut g = Graph::new();
        let mut map: Vec<Id> = Vec::with_capacity(old.len());
        for id in 0..old.len() {
            g.origin = old.origin_of(id);
            let m = |c: Id| map[c];
            let new = match old.op(id) {
                Op::Const { bits, exact } => g.constant(f64::from_bits(bits), exact),
                Op::X(i) => {
                    let terms: Vec<Id> = (0..n)
                        .map(|j| {
                            let (c, z) = (g.constant(t[i * n + j], true), g.var(j));
                            g.mul(c, z)
                        })
                        .collect();
                    let zero = g.constant(0.0, true);
                    terms.into_iter().fold(zero, |acc, term| g.add(acc, term))
                }
                Op::T => g.time(),
                Op::Neg(a) => g.neg(m(a)),
                Op::Add(a, b) => g.add(m(a), m(b)),
                Op::Sub(a, b) => g.sub(m(a), m(b)),
                Op::Mul(a, b) => g.mul(m(a), m(b)),
                Op::Div(a, b) => g.div(m(a), m(b)),
                Op::Pow(a, k) => g.pow(m(a), k),
                Op::Call(f, a) => g.call(f, m(a)),
                Op::Min(a, b) => g.min(m(a), m(b)),
                Op::Max(a, b) => g.max(m(a), m(b)),
            };
            map.push(new);
        }
        let mut rows = |roots: &[Id]| -> Vec<Id> {
            (0..n)
                .map(|i| {
                    let zero = g.constant(0.0, true);
                    (0..n).fold(zero, |acc, j| {
                        g.origin = old.origin_of(roots[j]);
                        let c = g.constant(s[i * n + j], true);
                        let term = g.mul(c, map[roots[j]]);
                        g.add(acc, term)
                    })
                })
                .collect()
        };
        let (f_roots, g_roots) = (rows(&self.f), rows(&self.g));
        System::from_graph(
            n,
            self.f_sources.clone(),
            self.g_sources.clone(),
            g,
            f_roots,
            g_roots,
        )
    }

    /// The dimension `n`.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// The formulas of `f` as written.
    pub fn f_sources(&self) -> &[String] {
        &self.f_sources
    }

    /// The formulas of `g` as written.
    pub fn g_sources(&self) -> &[String] {
        &self.g_sources
    }

    /// Evaluates `f(t, x)`.
    pub fn f_evaluator(&self) -> Evaluator {
        Evaluator::new(&self.f_tape, self.n)
    }

    /// Evaluates `g(t, x)`, the impulse.
    pub fn g_evaluator(&self) -> Evaluator {
        Evaluator::new(&self.g_tape, self.n)
    }

    /// Evaluates the Jacobian of `f` in `x`, row-major (`J[i][j] = d f_i / d x_j`).
    pub fn jf_evaluator(&self) -> Evaluator {
        Evaluator::new(&self.jf_tape, self.n)
    }

    /// Evaluates the Jacobian of `g` in `x`, row-major.
    pub fn jg_evaluator(&self) -> Evaluator {
        Evaluator::new(&self.jg_tape, self.n)
    }

    /// Whether any formula of `f` (or of `g`) reads `t`.
    pub fn reads_time(&self, of_g: bool) -> bool {
        let roots = if of_g { &self.g } else { &self.f };
        roots.iter().any(|&r| self.graph.reads(r, None))
    }

    /// For each `x_j`, whether the Jacobian of `f` (or of `g`) depends on it; the last entry is
    /// for `t`.
    pub(crate) fn jacobian_reads(&self, of_g: bool) -> Vec<bool> {
        let entries = if of_g { &self.jg } else { &self.jf };
        (0..self.n)
            .map(Some)
            .chain([None])
            .map(|v| entries.iter().any(|&e| self.graph.reads(e, v)))
            .collect()
    }

    /// Where the kinks of the formulas lie along each axis (`x_j`, then `t` last), as far as a
    /// kink's argument is affine in one variable: the branch and bound splits there first.
    pub(crate) fn kinks(&self) -> Vec<Vec<f64>> {
        let mut out = vec![Vec::new(); self.n + 1];
        for id in 0..self.graph.len() {
            // Each kink as (the affine argument's variable, slope, offset, where it kinks).
            let (arg, levels): (_, &[f64]) = match self.graph.op(id) {
                Op::Call(f, a) if f.has_kinks() => {
                    let sat = matches!(f, crate::graph::Func::Sat | crate::graph::Func::SatSlope);
                    (
                        self.graph.affine_in_one(a),
                        if sat { &[-1.0, 1.0] } else { &[0.0] },
                    )
                }
                // min(a, b) and max(a, b) kink where a - b = 0.
                Op::Min(a, b) | Op::Max(a, b) => {
                    let diff = match (self.graph.affine_in_one(a), self.graph.affine_in_one(b)) {
                        (Some((va, sa, ca)), Some((vb, sb, cb)))
                            if va == vb || va.is_none() || vb.is_none() =>
                        {
                            Some((va.or(vb), sa - sb, ca - cb))
                        }
                        _ => None,
                    };
                    (diff, &[0.0])
                }
                _ => continue,
            };
            if let Some((Some(var), slope, offset)) = arg {
                if slope != 0.0 {
                    let axis = var.unwrap_or(self.n);
                    out[axis].extend(levels.iter().map(|l| (l - offset) / slope));
                }
            }
        }
        for axis in &mut out {
            axis.retain(|v| v.is_finite());
            axis.sort_by(f64::total_cmp);
            axis.dedup();
        }
        out
    }

    /// The error for a fault of an interval evaluation: the expression's text and columns.
    pub(crate) fn eval_error(&self, origin: Origin, reason: DomainError) -> EvalError {
        EvalError {
            component: origin.component,
            column: origin.start,
            expression: self.expression_text(origin),
            reason,
            in_derivative: origin.in_derivative,
        }
    }

    /// The text the origin's columns hold.
    pub(crate) fn expression_text(&self, origin: Origin) -> String {
        let source = match origin.component {
            Component::F(i) => &self.f_sources[i - 1],
            Component::G(i) => &self.g_sources[i - 1],
        };
        source
            .chars()
            .skip(origin.start - 1)
            .take(origin.end.saturating_sub(origin.start))
            .collect()
    }

    pub(crate) fn fault(&self, fault: TapeFault) -> EvalError {
        self.eval_error(fault.origin, fault.reason)
    }

    /// The roots of `f` (or `g`), the Jacobian entries, and the graph, for the certifier's
    /// refusals.
    pub(crate) fn graph(&self) -> &Graph {
        &self.graph
    }

    pub(crate) fn roots(&self, of_g: bool) -> &[Id] {
        if of_g {
            &self.g
        } else {
            &self.f
        }
    }

    /// Evaluates one tape on a box into `out`, with `regs` as scratch (grown as needed, so a
    /// caller that keeps it allocates once).
    pub(crate) fn eval_box(
        tape: &Tape,
        t: Interval,
        x: &[Interval],
        regs: &mut Vec<Interval>,
        out: &mut [Interval],
    ) -> Result<(), TapeFault> {
        regs.resize(tape.registers(), Interval::point(0.0));
        tape.eval_interval(t, x, regs, out)
    }

    /// Evaluates `f`, `g` or a Jacobian on boxes.
    pub fn interval_evaluator(&self, which: Output) -> IntervalEvaluator<'_> {
        let tape = match which {
            Output::F => &self.f_tape,
            Output::G => &self.g_tape,
            Output::JacobianF => &self.jf_tape,
            Output::JacobianG => &self.jg_tape,
            Output::CurvatureF => &self.jf_curvature_tape,
            Output::CurvatureG => &self.jg_curvature_tape,
        };
        IntervalEvaluator {
            system: self,
            tape,
            regs: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::graph::Func;

    /// The graph's value at a point by walking the tree, with no tape: what the tape must match.
    fn direct(graph: &Graph, id: Id, t: f64, x: &[f64]) -> f64 {
        let d = |c| direct(graph, c, t, x);
        match graph.op(id) {
            Op::Const { bits, .. } => f64::from_bits(bits),
            Op::X(i) => x[i],
            Op::T => t,
            Op::Neg(a) => -d(a),
            Op::Add(a, b) => d(a) + d(b),
            Op::Sub(a, b) => d(a) - d(b),
            Op::Mul(a, b) => d(a) * d(b),
            Op::Div(a, b) => d(a) / d(b),
            Op::Pow(a, k) => d(a).powi(k),
            // The first of equal operands (the sign of a zero), NaN where they are unordered.
            Op::Min(a, b) => {
                let (a, b) = (d(a), d(b));
                if a <= b {
                    a
                } else if b < a {
                    b
                } else {
                    f64::NAN
                }
            }
            Op::Max(a, b) => {
                let (a, b) = (d(a), d(b));
                if a >= b {
                    a
                } else if b > a {
                    b
                } else {
                    f64::NAN
                }
            }
            Op::Call(f, a) => {
                let v = d(a);
                match f {
                    Func::Sin => v.sin(),
                    Func::Cos => v.cos(),
                    Func::Tan => v.tan(),
                    Func::Tanh => v.tanh(),
                    Func::Exp => v.exp(),
                    Func::Log => v.ln(),
                    Func::Sqrt => v.sqrt(),
                    Func::Abs => v.abs(),
                    Func::Sat => v.clamp(-1.0, 1.0),
                    // The slopes of a kink have none at NaN.
                    Func::SignOf | Func::SatSlope | Func::Step if v.is_nan() => v,
                    Func::SignOf => {
                        if v >= 0.0 {
                            1.0
                        } else {
                            -1.0
                        }
                    }
                    Func::SatSlope => f64::from(u8::from((-1.0..1.0).contains(&v))),
                    Func::Step => f64::from(u8::from(v >= 0.0)),
                }
            }
        }
    }

    #[test]
    fn tape_matches_direct_evaluation() {
        let f = [
            "10*(x2 - x1) + sin(t)*x3^3 - cos(x1)*x2 / (2 + x3^2)",
            "x1*(28 - x3) - x2 + tanh(x2) - exp(-x1^2) + 1 - log(1 + x3^2)",
            "x1*x2 - 8/3*x3 + sqrt(1 + x1^2) - 1 + abs(x2) - sat(x3) + min(x1, x2, 0) - max(x3, 0)",
        ];
        let g = ["-(0.9 + 0.05*sin(t))*x1", "-x2 ** 2", "tan(x3 / 4)"];
        let s = System::parse(&f, &g).unwrap();
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 11) as f64 / (1u64 << 53) as f64 * 6.0 - 3.0
        };
        let mut evals = [
            s.f_evaluator(),
            s.g_evaluator(),
            s.jf_evaluator(),
            s.jg_evaluator(),
        ];
        let roots = [s.f.clone(), s.g.clone(), s.jf.clone(), s.jg.clone()];
        for _ in 0..500 {
            let (t, x) = (next(), [next(), next(), next()]);
            for (e, r) in evals.iter_mut().zip(&roots) {
                let mut out = vec![0.0; e.outputs()];
                e.eval(t, &x, &mut out);
                for (o, &id) in out.iter().zip(r) {
                    let want = direct(&s.graph, id, t, &x);
                    assert!(
                        o.to_bits() == want.to_bits(),
                        "{o} != {want} at t = {t}, x = {x:?}"
                    );
                }
            }
        }
    }

    /// Xorshift: reproducible random numbers for the tests.
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            self.0
        }

        fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }

        /// Uniform in `[-3, 3)`.
        fn coordinate(&mut self) -> f64 {
            (self.next() >> 11) as f64 / (1u64 << 53) as f64 * 6.0 - 3.0
        }
    }

    /// A random formula in `x1..x3` and `t` of at most `depth` levels: every operator and
    /// function, exact and inexact constants, products of constants with `sat` as the paper's.
    fn random_formula(rng: &mut Rng, depth: u32) -> String {
        const LEAVES: [&str; 14] = [
            "x1", "x2", "x3", "t", "x1", "x2", "x3", "0", "1", "2", "0.1", "1.25", "8/3", "pi",
        ];
        const FUNCS: [&str; 9] = [
            "sin", "cos", "tan", "tanh", "exp", "log", "sqrt", "abs", "sat",
        ];
        if depth == 0 || rng.below(5) == 0 {
            return LEAVES[rng.below(LEAVES.len())].to_string();
        }
        let sub = |rng: &mut Rng| random_formula(rng, depth - 1);
        match rng.below(12) {
            0..=3 => {
                let op = ["+", "-", "*", "/"][rng.below(4)];
                format!("({} {op} {})", sub(rng), sub(rng))
            }
            4 => format!("-{}", sub(rng)),
            5 => format!("({})^{}", sub(rng), [2, 3, -1, -2][rng.below(4)]),
            6 | 7 => format!("{}({})", FUNCS[rng.below(FUNCS.len())], sub(rng)),
            8 => format!("{}*sat({})", ["3.2", "1.1", "-4.4"][rng.below(3)], sub(rng)),
            9 => format!("min({}, {})", sub(rng), sub(rng)),
            10 => format!("max({}, {}, {})", sub(rng), sub(rng), sub(rng)),
            _ => format!("{} - {}*{}", sub(rng), sub(rng), sub(rng)),
        }
    }

    // The point programs (folded, merged, pruned) compute what the graph means, bit for bit
    // (NaN for NaN), on random formulas at random points: f, g and both Jacobians.
    #[test]
    fn point_programs_equal_the_tree_on_random_formulas() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let mut compared = 0;
        for _ in 0..300 {
            let formulas: Vec<String> = (0..6).map(|_| random_formula(&mut rng, 5)).collect();
            let s = System::parse(&formulas[..3], &formulas[3..]).unwrap();
            let mut evals = [
                s.f_evaluator(),
                s.g_evaluator(),
                s.jf_evaluator(),
                s.jg_evaluator(),
            ];
            let roots = [&s.f, &s.g, &s.jf, &s.jg];
            for _ in 0..20 {
                let t = rng.coordinate();
                let x = [rng.coordinate(), rng.coordinate(), rng.coordinate()];
                for (e, r) in evals.iter_mut().zip(roots) {
                    let mut out = vec![0.0; e.outputs()];
                    e.eval(t, &x, &mut out);
                    for (o, &id) in out.iter().zip(r) {
                        let want = direct(&s.graph, id, t, &x);
                        assert!(
                            o.to_bits() == want.to_bits() || (o.is_nan() && want.is_nan()),
                            "{o:e} != {want:e} at t = {t}, x = {x:?}, f = {formulas:?}"
                        );
                        compared += 1;
                    }
                }
            }
        }
        assert_eq!(compared, 300 * 20 * (3 + 3 + 9 + 9));
    }

    // The paper's f, 29 tape instructions, runs as 6: the three sats, then each row one chain
    // of four terms (-x_i as (-1)*x_i; 3.2*sat(x1), used by two rows, taken into both).
    #[test]
    fn the_papers_flow_runs_in_six_instructions() {
        let s = System::parse(
            &[
                "-x1 + 1.25*sat(x1) - 3.2*sat(x2) - 3.2*sat(x3)",
                "-x2 - 3.2*sat(x1) + 1.1*sat(x2) - 4.4*sat(x3)",
                "-x3 - 3.2*sat(x1) + 4.4*sat(x2) + 1.0*sat(x3)",
            ],
            &["-x1", "-x2", "-x3"],
        )
        .unwrap();
        assert_eq!(s.f_tape.registers(), 29);
        assert_eq!(crate::point::PointProgram::compile(&s.f_tape, 3).len(), 6);
    }

    #[test]
    fn jacobian_is_the_derivative() {
        let s = System::parse(
            &[
                "x1*x2 - sin(x3)",
                "exp(x1)/(1 + x2^2)",
                "sqrt(2 + x3) * tanh(x1)",
            ],
            &["-x1", "-x2", "-x3"],
        )
        .unwrap();
        let (mut f, mut j) = (s.f_evaluator(), s.jf_evaluator());
        let x = [0.3, -0.7, 0.4];
        let mut jac = [0.0; 9];
        j.eval(0.0, &x, &mut jac);
        for col in 0..3 {
            let h = 1e-6;
            let (mut up, mut down) = (x, x);
            up[col] += h;
            down[col] -= h;
            let (mut fu, mut fd) = ([0.0; 3], [0.0; 3]);
            f.eval(0.0, &up, &mut fu);
            f.eval(0.0, &down, &mut fd);
            for row in 0..3 {
                let numeric = (fu[row] - fd[row]) / (2.0 * h);
                assert!(
                    (numeric - jac[row * 3 + col]).abs() < 1e-8,
                    "J[{row}][{col}]"
                );
            }
        }
    }

    #[test]
    fn intervals_enclose_points() {
        let s = System::parse(
            &[
                "x1*(28 - x3) - x2/(3 + x1^2)",
                "sat(x2) + abs(x1 - 1) + min(x1, x3)",
                "exp(sin(t) * x3) - cos(x2)",
            ],
            &["-x1", "-x2", "-x3"],
        )
        .unwrap();
        let mut rng = 7u64;
        let mut next = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..300 {
            let lo = [next() * 4.0 - 2.0, next() * 4.0 - 2.0, next() * 4.0 - 2.0];
            let x: Vec<Interval> = lo.iter().map(|&l| Interval::new(l, l + next())).collect();
            let t = Interval::new(0.0, next() * 3.0);
            for (which, mut e) in [
                (Output::F, s.f_evaluator()),
                (Output::JacobianF, s.jf_evaluator()),
            ] {
                let mut boxes = s.interval_evaluator(which);
                let mut out = vec![Interval::point(0.0); boxes.outputs()];
                boxes.eval(t, &x, &mut out).unwrap();
                for _ in 0..20 {
                    let p: Vec<f64> = x.iter().map(|i| i.lo + (i.hi - i.lo) * next()).collect();
                    let tp = t.hi * next();
                    let mut v = vec![0.0; e.outputs()];
                    e.eval(tp, &p, &mut v);
                    for (iv, pv) in out.iter().zip(&v) {
                        assert!(iv.contains(*pv), "{pv} outside {iv:?} at {p:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn kinks_are_found_on_their_axes() {
        let s = System::parse(
            &["sat(x1) + abs(x2 - 2) + max(x1, 0.5)", "-x2"],
            &["-x1", "sat(2*t - 1)"],
        )
        .unwrap();
        let k = s.kinks();
        assert_eq!(k[0], vec![-1.0, 0.5, 1.0]);
        assert_eq!(k[1], vec![2.0]);
        assert_eq!(k[2], vec![0.0, 1.0]);
    }
}

//! The expression graph every formula of a system and all their derivatives live in: nodes in an
//! arena, identical nodes shared (hash-consing, so the Jacobian's entries share their common
//! terms), simplified as they are built, and differentiated symbolically.
//!
//! A node's children always have smaller ids than the node, so the id order is a topological
//! order and a tape is the reachable nodes in id order.
//!
//! Constants carry whether the `f64` is the exact value of what the formula wrote: `1.25` is,
//! `0.1` and `8/3` are not. Only exact constants are folded (`2*3` is the node `6`, `8/3` stays a
//! division), so interval evaluation sees every rounding the point evaluation made and encloses
//! the formula's real value, not only its `f64` one. Transcendental functions are never folded.
//!
//! The kinks: `abs`, `sat`, `min`, `max` differentiate to the piecewise-constant nodes
//! [`Func::SignOf`], [`Func::SatSlope`] and [`Func::Step`], whose interval evaluation gives the
//! one-sided derivatives of every side the box reaches (`sat'` is `[0, 1]` on a box across a
//! kink, `1` on one inside `[-1, 1]` that only ends at it).

use std::collections::HashMap;

use crate::interval::Interval;
use crate::Component;

/// The `var` of [`Graph::derivative`] that differentiates in `t`.
pub(crate) const TIME: usize = usize::MAX;

/// A node's index in the graph.
pub(crate) type Id = usize;

/// Functions of one argument.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Func {
    Sin,
    Cos,
    Tan,
    Tanh,
    Exp,
    Log,
    Sqrt,
    Abs,
    Sat,
    /// The derivative of `abs`: the sign, `[-1, 1]` across 0.
    SignOf,
    /// The derivative of `sat`: 1 inside `[-1, 1]`, 0 outside, `[0, 1]` across a kink.
    SatSlope,
    /// Heaviside's step: 1 above 0, 0 below, `[0, 1]` across 0 (the derivative of `min`, `max`).
    Step,
}

impl Func {
    /// Whether the function has kinks where its derivative jumps.
    pub(crate) fn has_kinks(self) -> bool {
        matches!(
            self,
            Func::Abs | Func::Sat | Func::SignOf | Func::SatSlope | Func::Step
        )
    }
}

/// One node of the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub(crate) enum Op {
    /// A number, by its bits, and whether it is the exact value the formula means.
    Const {
        bits: u64,
        exact: bool,
    },
    /// The state's component `x_{i+1}`.
    X(usize),
    /// Time.
    T,
    Neg(Id),
    Add(Id, Id),
    Sub(Id, Id),
    Mul(Id, Id),
    Div(Id, Id),
    Pow(Id, i32),
    Call(Func, Id),
    Min(Id, Id),
    Max(Id, Id),
}

/// Where in which formula a node was written: for errors that name the expression.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Origin {
    /// The formula.
    pub component: Component,
    /// The first character's column, 1-based.
    pub start: usize,
    /// One past the last character's column.
    pub end: usize,
    /// Whether the node belongs to a derivative of the expression rather than to it.
    pub in_derivative: bool,
}

/// The arena of nodes.
#[derive(Debug, Clone)]
pub(crate) struct Graph {
    nodes: Vec<Op>,
    origins: Vec<Origin>,
    /// Each node's depth: 1 for a leaf, one more than its deepest child.
    depths: Vec<usize>,
    dedup: HashMap<Op, Id>,
    derivatives: HashMap<(Id, usize), Id>,
    /// The origin given to nodes created now.
    pub(crate) origin: Origin,
}

impl Graph {
    pub(crate) fn new() -> Self {
        Graph {
            nodes: Vec::new(),
            origins: Vec::new(),
            depths: Vec::new(),
            dedup: HashMap::new(),
            derivatives: HashMap::new(),
            origin: Origin {
                component: Component::F(1),
                start: 1,
                end: 1,
                in_derivative: false,
            },
        }
    }

    /// The node's depth (1 for a leaf).
    pub(crate) fn depth(&self, id: Id) -> usize {
        self.depths[id]
    }

    pub(crate) fn op(&self, id: Id) -> Op {
        self.nodes[id]
    }

    pub(crate) fn origin_of(&self, id: Id) -> Origin {
        self.origins[id]
    }

    pub(crate) fn len(&self) -> usize {
        self.nodes.len()
    }

    fn push(&mut self, op: Op) -> Id {
        if let Some(&id) = self.dedup.get(&op) {
            return id;
        }
        let id = self.nodes.len();
        self.nodes.push(op);
        self.origins.push(self.origin);
        let depth = 1 + self.children(id).map(|c| self.depths[c]).max().unwrap_or(0);
        self.depths.push(depth);
        self.dedup.insert(op, id);
        id
    }

    /// A constant; `exact` says whether `v` is exactly the number meant.
    pub(crate) fn constant(&mut self, v: f64, exact: bool) -> Id {
        // -0.0 and 0.0 are one number.
        let v = if v == 0.0 { 0.0 } else { v };
        self.push(Op::Const {
            bits: v.to_bits(),
            exact,
        })
    }

    pub(crate) fn var(&mut self, i: usize) -> Id {
        self.push(Op::X(i))
    }

    pub(crate) fn time(&mut self) -> Id {
        self.push(Op::T)
    }

    /// The node's value if it is an exact constant.
    pub(crate) fn exact_const(&self, id: Id) -> Option<f64> {
        match self.nodes[id] {
            Op::Const { bits, exact: true } => Some(f64::from_bits(bits)),
            _ => None,
        }
    }

    fn is(&self, id: Id, v: f64) -> bool {
        self.exact_const(id) == Some(v)
    }

    /// Folds `op` on two exact constants when its result is exact too.
    fn fold(
        &mut self,
        a: Id,
        b: Id,
        op: fn(Interval, Interval) -> Result<Interval, crate::interval::DomainError>,
    ) -> Option<Id> {
        let (x, y) = (self.exact_const(a)?, self.exact_const(b)?);
        let r = op(Interval::point(x), Interval::point(y)).ok()?;
        (r.lo == r.hi).then(|| self.constant(r.lo, true))
    }

    pub(crate) fn neg(&mut self, a: Id) -> Id {
        match self.nodes[a] {
            Op::Const { bits, exact } => self.constant(-f64::from_bits(bits), exact),
            Op::Neg(inner) => inner,
            _ => self.push(Op::Neg(a)),
        }
    }

    pub(crate) fn add(&mut self, a: Id, b: Id) -> Id {
        if self.is(a, 0.0) {
            return b;
        }
        if self.is(b, 0.0) {
            return a;
        }
        if let Some(c) = self.fold(a, b, Interval::plus) {
            return c;
        }
        if let Op::Neg(nb) = self.nodes[b] {
            return self.sub(a, nb);
        }
        self.push(Op::Add(a, b))
    }

    pub(crate) fn sub(&mut self, a: Id, b: Id) -> Id {
        if self.is(b, 0.0) {
            return a;
        }
        if self.is(a, 0.0) {
            return self.neg(b);
        }
        if a == b {
            return self.constant(0.0, true);
        }
        if let Some(c) = self.fold(a, b, Interval::minus) {
            return c;
        }
        self.push(Op::Sub(a, b))
    }

    pub(crate) fn mul(&mut self, a: Id, b: Id) -> Id {
        if self.is(a, 0.0) || self.is(b, 0.0) {
            return self.constant(0.0, true);
        }
        if self.is(a, 1.0) {
            return b;
        }
        if self.is(b, 1.0) {
            return a;
        }
        if self.is(a, -1.0) {
            return self.neg(b);
        }
        if self.is(b, -1.0) {
            return self.neg(a);
        }
        if let Some(c) = self.fold(a, b, Interval::times) {
            return c;
        }
        self.push(Op::Mul(a, b))
    }

    pub(crate) fn div(&mut self, a: Id, b: Id) -> Id {
        if self.is(b, 1.0) {
            return a;
        }
        if let Some(c) = self.fold(a, b, Interval::over) {
            return c;
        }
        self.push(Op::Div(a, b))
    }

    pub(crate) fn pow(&mut self, a: Id, k: i32) -> Id {
        match k {
            0 => return self.constant(1.0, true),
            1 => return a,
            _ => {}
        }
        if let Some(x) = self.exact_const(a) {
            if let Ok(r) = Interval::point(x).powi(k) {
                if r.lo == r.hi {
                    return self.constant(r.lo, true);
                }
            }
        }
        self.push(Op::Pow(a, k))
    }

    pub(crate) fn call(&mut self, f: Func, a: Id) -> Id {
        // Only the piecewise-linear functions fold, and only away from their kinks.
        if let Some(x) = self.exact_const(a) {
            let folded = match f {
                Func::Abs => Some(x.abs()),
                Func::Sat => Some(x.clamp(-1.0, 1.0)),
                Func::SignOf if x != 0.0 => Some(x.signum()),
                Func::SatSlope if x.abs() != 1.0 => Some(if x.abs() < 1.0 { 1.0 } else { 0.0 }),
                Func::Step if x != 0.0 => Some(if x > 0.0 { 1.0 } else { 0.0 }),
                _ => None,
            };
            if let Some(v) = folded {
                return self.constant(v, true);
            }
        }
        self.push(Op::Call(f, a))
    }

    pub(crate) fn min(&mut self, a: Id, b: Id) -> Id {
        if a == b {
            return a;
        }
        self.push(Op::Min(a, b))
    }

    pub(crate) fn max(&mut self, a: Id, b: Id) -> Id {
        if a == b {
            return a;
        }
        self.push(Op::Max(a, b))
    }

    /// `d id / d x_{var+1}` (in `t` for [`TIME`]), built in the graph (memoised). The new nodes keep the origin of the
    /// node they differentiate, so an error in a derivative names the term it came from.
    pub(crate) fn derivative(&mut self, id: Id, var: usize) -> Id {
        if let Some(&d) = self.derivatives.get(&(id, var)) {
            return d;
        }
        let saved = self.origin;
        self.origin = Origin {
            in_derivative: true,
            ..self.origins[id]
        };
        let d = self.derivative_of_op(id, var);
        self.origin = saved;
        self.derivatives.insert((id, var), d);
        d
    }

    /// The derivative already built by [`Graph::derivative`], if any (building a Jacobian
    /// entry builds those of every term below it).
    pub(crate) fn derivative_of(&self, id: Id, var: usize) -> Option<Id> {
        self.derivatives.get(&(id, var)).copied()
    }

    fn derivative_of_op(&mut self, id: Id, var: usize) -> Id {
        let zero = self.constant(0.0, true);
        match self.nodes[id] {
            Op::Const { .. } => zero,
            Op::T => self.constant(if var == TIME { 1.0 } else { 0.0 }, true),
            Op::X(i) => self.constant(if i == var { 1.0 } else { 0.0 }, true),
            Op::Neg(a) => {
                let da = self.derivative(a, var);
                self.neg(da)
            }
            Op::Add(a, b) | Op::Sub(a, b) => {
                let (da, db) = (self.derivative(a, var), self.derivative(b, var));
                if matches!(self.nodes[id], Op::Add(..)) {
                    self.add(da, db)
                } else {
                    self.sub(da, db)
                }
            }
            Op::Mul(a, b) => {
                let (da, db) = (self.derivative(a, var), self.derivative(b, var));
                let (l, r) = (self.mul(da, b), self.mul(a, db));
                self.add(l, r)
            }
            Op::Div(a, b) => {
                // a' / b - a b' / b^2
                let (da, db) = (self.derivative(a, var), self.derivative(b, var));
                let first = self.div(da, b);
                if self.is(db, 0.0) {
                    return first;
                }
                let (num, den) = (self.mul(a, db), self.pow(b, 2));
                let second = self.div(num, den);
                self.sub(first, second)
            }
            Op::Pow(a, k) => {
                let da = self.derivative(a, var);
                if self.is(da, 0.0) {
                    return zero;
                }
                let (c, p) = (self.constant(f64::from(k), true), self.pow(a, k - 1));
                let outer = self.mul(c, p);
                self.mul(outer, da)
            }
            Op::Call(f, a) => {
                let da = self.derivative(a, var);
                if self.is(da, 0.0) {
                    return zero;
                }
                let outer = self.outer_derivative(f, a);
                self.mul(outer, da)
            }
            Op::Min(a, b) | Op::Max(a, b) => {
                // min(a, b)' = b' + H(b - a) (a' - b'); max with H(a - b).
                let (da, db) = (self.derivative(a, var), self.derivative(b, var));
                if da == db {
                    return da;
                }
                let gap = if matches!(self.nodes[id], Op::Min(..)) {
                    self.sub(b, a)
                } else {
                    self.sub(a, b)
                };
                let (h, diff) = (self.call(Func::Step, gap), self.sub(da, db));
                let jump = self.mul(h, diff);
                self.add(db, jump)
            }
        }
    }

    /// `f'(a)` for a function of one argument.
    fn outer_derivative(&mut self, f: Func, a: Id) -> Id {
        let one = self.constant(1.0, true);
        match f {
            Func::Sin => self.call(Func::Cos, a),
            Func::Cos => {
                let s = self.call(Func::Sin, a);
                self.neg(s)
            }
            Func::Tan => {
                let t = self.call(Func::Tan, a);
                let t2 = self.pow(t, 2);
                self.add(one, t2)
            }
            Func::Tanh => {
                let t = self.call(Func::Tanh, a);
                let t2 = self.pow(t, 2);
                self.sub(one, t2)
            }
            Func::Exp => self.call(Func::Exp, a),
            Func::Log => self.div(one, a),
            Func::Sqrt => {
                let (two, s) = (self.constant(2.0, true), self.call(Func::Sqrt, a));
                let den = self.mul(two, s);
                self.div(one, den)
            }
            Func::Abs => self.call(Func::SignOf, a),
            Func::Sat => self.call(Func::SatSlope, a),
            Func::SignOf | Func::SatSlope | Func::Step => self.constant(0.0, true),
        }
    }

    /// Whether the subgraph at `id` reads `x_{var+1}` (`var = None`: reads `t`).
    pub(crate) fn reads(&self, id: Id, var: Option<usize>) -> bool {
        let mut seen = vec![false; id + 1];
        seen[id] = true;
        for n in (0..=id).rev() {
            if !seen[n] {
                continue;
            }
            match self.nodes[n] {
                Op::X(i) if Some(i) == var => return true,
                Op::T if var.is_none() => return true,
                _ => {}
            }
            for c in self.children(n) {
                seen[c] = true;
            }
        }
        false
    }

    /// The node's children.
    pub(crate) fn children(&self, id: Id) -> impl Iterator<Item = Id> {
        let (a, b) = match self.nodes[id] {
            Op::Const { .. } | Op::X(_) | Op::T => (None, None),
            Op::Neg(a) | Op::Pow(a, _) | Op::Call(_, a) => (Some(a), None),
            Op::Add(a, b)
            | Op::Sub(a, b)
            | Op::Mul(a, b)
            | Op::Div(a, b)
            | Op::Min(a, b)
            | Op::Max(a, b) => (Some(a), Some(b)),
        };
        a.into_iter().chain(b)
    }

    /// `id` as `a * x_{i+1} + b` (or `a * t + b` with `i = None`) when it is affine in one
    /// variable with exact constants: where kinks of `sat(x1)`, `abs(x2 - 1)` lie, so that the
    /// branch and bound splits there.
    pub(crate) fn affine_in_one(&self, id: Id) -> Option<(Option<Option<usize>>, f64, f64)> {
        // The variable: None for a constant, Some(None) for t, Some(Some(i)) for x_{i+1}.
        let join = |u: Option<Option<usize>>, v: Option<Option<usize>>| match (u, v) {
            (None, w) | (w, None) => Some(w),
            (Some(p), Some(q)) if p == q => Some(Some(p)),
            _ => None,
        };
        match self.nodes[id] {
            Op::Const { bits, .. } => Some((None, 0.0, f64::from_bits(bits))),
            Op::X(i) => Some((Some(Some(i)), 1.0, 0.0)),
            Op::T => Some((Some(None), 1.0, 0.0)),
            Op::Neg(a) => self.affine_in_one(a).map(|(v, s, c)| (v, -s, -c)),
            Op::Add(a, b) | Op::Sub(a, b) => {
                let (u, s1, c1) = self.affine_in_one(a)?;
                let (w, s2, c2) = self.affine_in_one(b)?;
                let sign = if matches!(self.nodes[id], Op::Add(..)) {
                    1.0
                } else {
                    -1.0
                };
                Some((join(u, w)?, s1 + sign * s2, c1 + sign * c2))
            }
            Op::Mul(a, b) => {
                let (u, s1, c1) = self.affine_in_one(a)?;
                let (w, s2, c2) = self.affine_in_one(b)?;
                match (u, w) {
                    (None, _) => Some((w, c1 * s2, c1 * c2)),
                    (_, None) => Some((u, s1 * c2, c1 * c2)),
                    _ => None,
                }
            }
            Op::Div(a, b) => {
                let (u, s1, c1) = self.affine_in_one(a)?;
                let c = match self.nodes[b] {
                    Op::Const { bits, .. } => f64::from_bits(bits),
                    _ => return None,
                };
                Some((u, s1 / c, c1 / c))
            }
            _ => None,
        }
    }
}

/// Whether a decimal literal (digits with an optional `.` and exponent) is exactly the `f64` it
/// parses to: a decimal `D 10^-j` is a binary fraction only when `5^j` divides `D`. Conservative:
/// a literal too long to decide is taken as inexact (which only widens its interval).
pub(crate) fn literal_is_exact(text: &str) -> bool {
    let (mantissa, exp10) = match text.find(['e', 'E']) {
        Some(p) => match text[p + 1..].parse::<i32>() {
            Ok(e) => (&text[..p], e),
            Err(_) => return false,
        },
        None => (text, 0),
    };
    let (int, frac) = mantissa.split_once('.').unwrap_or((mantissa, ""));
    let digits: String = int.chars().chain(frac.chars()).collect();
    let digits = digits.trim_start_matches('0');
    if digits.is_empty() {
        return true;
    }
    let Ok(d) = digits.parse::<u128>() else {
        return false;
    };
    let j = frac.len() as i64 - i64::from(exp10);
    let limit = 1u128 << 53;
    if j <= 0 {
        let Some(p) = 10u128.checked_pow((-j) as u32) else {
            return false;
        };
        return d.checked_mul(p).is_some_and(|v| v <= limit);
    }
    if j > 55 {
        return false;
    }
    let five = 5u128.pow(j as u32);
    d % five == 0 && d / five <= limit
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_literals() {
        for s in [
            "1",
            "1.25",
            "0.5",
            "100",
            "3e2",
            "2.5e-1",
            "0",
            "0.0",
            "9007199254740992",
        ] {
            assert!(literal_is_exact(s), "{s}");
        }
        for s in [
            "0.1",
            "3.2",
            "1e-3",
            "9007199254740993",
            "2.6666666666666665",
        ] {
            assert!(!literal_is_exact(s), "{s}");
        }
    }

    #[test]
    fn simplifies_and_shares() {
        let mut g = Graph::new();
        let x = g.var(0);
        let two = g.constant(2.0, true);
        let a = g.mul(two, x);
        let b = g.mul(two, x);
        assert_eq!(a, b);
        let d = g.derivative(a, 0);
        assert_eq!(g.exact_const(d), Some(2.0));
        let y = g.var(1);
        let d1 = g.derivative(a, 1);
        assert_eq!(g.exact_const(d1), Some(0.0));
        let s = g.call(Func::Sat, y);
        assert_eq!(g.affine_in_one(s), None);
        let shifted = g.sub(y, two);
        assert_eq!(g.affine_in_one(shifted), Some((Some(Some(1)), 1.0, -2.0)));
    }
}

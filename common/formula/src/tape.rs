//! Tapes: the nodes a set of outputs needs, flattened once into a list of instructions over
//! registers, evaluated on boxes (intervals, with outward rounding, an error naming the expression
//! where no bounded result exists) or, recompiled by [`crate::point`], in points (`f64`, no
//! allocation: the hot path).

use crate::graph::{Func, Graph, Id, Op, Origin};
use crate::interval::{DomainError, Interval};

/// One instruction; operands are register numbers (earlier instructions' results).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Instr {
    /// A constant: its `f64` and the interval that holds the number the formula means.
    Const(f64, Interval),
    X(usize),
    T,
    Neg(usize),
    Add(usize, usize),
    Sub(usize, usize),
    Mul(usize, usize),
    Div(usize, usize),
    Pow(usize, i32),
    Call(Func, usize),
    Min(usize, usize),
    Max(usize, usize),
}

/// A compiled list of outputs of the graph.
#[derive(Debug, Clone)]
pub struct Tape {
    instrs: Vec<Instr>,
    origins: Vec<Origin>,
    outputs: Vec<usize>,
}

/// Where an interval evaluation found no bounded result: the instruction's origin and why.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct TapeFault {
    pub(crate) origin: Origin,
    pub(crate) reason: DomainError,
}

impl Tape {
    /// Flattens the nodes `roots` need, in the graph's (topological) order.
    pub(crate) fn compile(graph: &Graph, roots: &[Id]) -> Tape {
        let mut needed = vec![false; graph.len()];
        for &r in roots {
            needed[r] = true;
        }
        for id in (0..graph.len()).rev() {
            if needed[id] {
                for c in graph.children(id) {
                    needed[c] = true;
                }
            }
        }
        let mut register = vec![usize::MAX; graph.len()];
        let mut instrs = Vec::new();
        let mut origins = Vec::new();
        for id in (0..graph.len()).filter(|&id| needed[id]) {
            let r = |c: Id| register[c];
            let instr = match graph.op(id) {
                Op::Const { bits, exact } => {
                    let v = f64::from_bits(bits);
                    Instr::Const(
                        v,
                        if exact {
                            Interval::point(v)
                        } else {
                            Interval::around(v)
                        },
                    )
                }
                Op::X(i) => Instr::X(i),
                Op::T => Instr::T,
                Op::Neg(a) => Instr::Neg(r(a)),
                Op::Add(a, b) => Instr::Add(r(a), r(b)),
                Op::Sub(a, b) => Instr::Sub(r(a), r(b)),
                Op::Mul(a, b) => Instr::Mul(r(a), r(b)),
                Op::Div(a, b) => Instr::Div(r(a), r(b)),
                Op::Pow(a, k) => Instr::Pow(r(a), k),
                Op::Call(f, a) => Instr::Call(f, r(a)),
                Op::Min(a, b) => Instr::Min(r(a), r(b)),
                Op::Max(a, b) => Instr::Max(r(a), r(b)),
            };
            register[id] = instrs.len();
            instrs.push(instr);
            origins.push(graph.origin_of(id));
        }
        let outputs = roots.iter().map(|&r| register[r]).collect();
        Tape {
            instrs,
            origins,
            outputs,
        }
    }

    /// How many registers an evaluation needs.
    pub fn registers(&self) -> usize {
        self.instrs.len()
    }

    /// How many outputs the tape has.
    pub fn outputs(&self) -> usize {
        self.outputs.len()
    }

    /// Whether, in the registers of the last interval evaluation, a kink's slope took both sides'
    /// values: the box lies across a kink, and splitting may never narrow that entry.
    pub(crate) fn straddles_kink(&self, regs: &[Interval]) -> bool {
        self.instrs.iter().zip(regs).any(|(instr, r)| {
            matches!(
                instr,
                Instr::Call(Func::SignOf | Func::SatSlope | Func::Step, _)
            ) && r.lo < r.hi
        })
    }

    /// The instructions; each writes the register of its index.
    pub(crate) fn instrs(&self) -> &[Instr] {
        &self.instrs
    }

    /// The registers holding the outputs, in order.
    pub(crate) fn output_registers(&self) -> &[usize] {
        &self.outputs
    }

    /// Evaluates on the box `t x x` into `out` (`regs` as scratch): every output's interval holds
    /// every value the formula takes there.
    pub(crate) fn eval_interval(
        &self,
        t: Interval,
        x: &[Interval],
        regs: &mut [Interval],
        out: &mut [Interval],
    ) -> Result<(), TapeFault> {
        for (k, instr) in self.instrs.iter().enumerate() {
            let v = match *instr {
                Instr::Const(_, c) => Ok(c),
                Instr::X(i) => Ok(x[i]),
                Instr::T => Ok(t),
                Instr::Neg(a) => Ok(regs[a].negated()),
                Instr::Add(a, b) => regs[a].plus(regs[b]),
                Instr::Sub(a, b) => regs[a].minus(regs[b]),
                Instr::Mul(a, b) => regs[a].times(regs[b]),
                Instr::Div(a, b) => regs[a].over(regs[b]),
                Instr::Pow(a, k) => regs[a].powi(k),
                Instr::Call(f, a) => call_interval(f, regs[a]),
                Instr::Min(a, b) => Ok(regs[a].min(regs[b])),
                Instr::Max(a, b) => Ok(regs[a].max(regs[b])),
            };
            regs[k] = v.map_err(|reason| TapeFault {
                origin: self.origins[k],
                reason,
            })?;
        }
        for (o, &r) in out.iter_mut().zip(&self.outputs) {
            *o = regs[r];
        }
        Ok(())
    }
}

/// `min` in points: NaN when the two are unordered.
pub(crate) fn min_point(a: f64, b: f64) -> f64 {
    if a <= b {
        a
    } else if b < a {
        b
    } else {
        f64::NAN
    }
}

/// `max` in points, as `-min(-a, -b)`.
pub(crate) fn max_point(a: f64, b: f64) -> f64 {
    -min_point(-a, -b)
}

/// A function of one argument in points.
pub(crate) fn call_point(f: Func, v: f64) -> f64 {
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
        Func::SignOf if v.is_nan() => v,
        Func::SignOf => {
            if v >= 0.0 {
                1.0
            } else {
                -1.0
            }
        }
        Func::SatSlope if v.is_nan() => v,
        Func::SatSlope => {
            if (-1.0..1.0).contains(&v) {
                1.0
            } else {
                0.0
            }
        }
        Func::Step if v.is_nan() => v,
        Func::Step => {
            if v >= 0.0 {
                1.0
            } else {
                0.0
            }
        }
    }
}

/// The one-sided derivatives a kink node takes on a box: `low` is the value below the kink,
/// `high` above it; `below` and `above` whether the box's interval reaches strictly below or
/// above. Both, or neither (a box on the kink itself), give the hull.
fn one_sided(low: f64, high: f64, below: bool, above: bool) -> Interval {
    match (below, above) {
        (true, false) => Interval::point(low),
        (false, true) => Interval::point(high),
        _ => Interval::new(low.min(high), low.max(high)),
    }
}

fn call_interval(f: Func, v: Interval) -> Result<Interval, DomainError> {
    Ok(match f {
        Func::Sin => v.sin(),
        Func::Cos => v.cos(),
        Func::Tan => v.tan()?,
        Func::Tanh => v.tanh(),
        Func::Exp => v.exp(),
        Func::Log => v.log()?,
        Func::Sqrt => v.sqrt()?,
        Func::Abs => v.abs(),
        Func::Sat => v.sat(),
        Func::SignOf => one_sided(-1.0, 1.0, v.lo < 0.0, v.hi > 0.0),
        Func::Step => one_sided(0.0, 1.0, v.lo < 0.0, v.hi > 0.0),
        Func::SatSlope => {
            // Inside (-1, 1) the slope is 1, outside 0.
            let inside = v.hi > -1.0 && v.lo < 1.0;
            let outside = v.lo < -1.0 || v.hi > 1.0;
            one_sided(1.0, 0.0, inside, outside)
        }
    })
}

//! Point programs: a [`Tape`] recompiled for evaluation in `f64` points, the integrator's hot
//! path (the interval evaluation keeps the tape as it is).
//!
//! The register file holds `x`, then `t`, then the constants, written once when the scratch is
//! made, then one register per instruction, each written once. Compiling drops what a point needs
//! no instruction for and merges what one dispatch can do:
//! - constants, and every instruction whose operands are all constants, are folded, by the same
//!   functions the evaluation calls (`8/3` is a division the interval evaluator must see, but its
//!   `f64` is the same every time);
//! - a chain of three or more sums and differences is one instruction, a loop over its terms
//!   `c*y` summed left to right as written: `-3.2*sat(x2)` as `(-3.2)*sat(x2)`, `-x1` as
//!   `(-1)*x1`, a term that is no product as `1*y` (each exactly the `f64` it replaces);
//! - a product feeding a single sum or difference is merged into it: `a + p*q`, `a - p*q`,
//!   `p*q - a`;
//! - a negation feeding a sum becomes a difference (IEEE 754 defines `b - a` as `b + (-a)`), and
//!   `a - (-b)` a sum;
//! - `sat` is a clamp of its own, not a call through the table of functions;
//! - what no output needs once merged (a product every user of which took it in) is dropped.
//!
//! Every product is still rounded, then every sum, as written: no fused multiply-add, whose single
//! rounding would make the point values differ from the tape's (and from what the interval
//! evaluator encloses). Sums and products commute exactly in IEEE 754 arithmetic, signs of zero
//! included, and negating or multiplying by 1 is exact, so every result is the tape's bit for
//! bit; only the payload of a NaN, which Rust leaves unspecified, may differ.

use std::cell::Cell;
use std::collections::HashMap;

use crate::graph::Func;
use crate::tape::{call_point, max_point, min_point, Instr, Tape};

/// A register's index.
type Reg = u32;

/// One instruction; it writes the register after the previous instruction's.
#[derive(Debug, Clone, Copy, PartialEq)]
enum PointOp {
    Neg(Reg),
    Add(Reg, Reg),
    Sub(Reg, Reg),
    Mul(Reg, Reg),
    Div(Reg, Reg),
    /// `p * q + a`, as `(p, q, a)`.
    MulAdd(Reg, Reg, Reg),
    /// `a - p * q`, as `(a, p, q)`.
    SubMul(Reg, Reg, Reg),
    /// `p * q - a`, as `(p, q, a)`.
    MulSub(Reg, Reg, Reg),
    /// A chain of sums `c0*y0 + c1*y1 + ...`, left to right, its terms `(c, y)` (a constant
    /// `c`, a register `y`) the `len` entries of [`PointProgram::terms`] from `start`, as
    /// `(start, len)`.
    Dot(u32, u32),
    Sat(Reg),
    Pow(Reg, i32),
    Call(Func, Reg),
    Min(Reg, Reg),
    Max(Reg, Reg),
}

/// A tape compiled for points.
#[derive(Debug, Clone)]
pub(crate) struct PointProgram {
    /// The register file before an evaluation: zeros for `x` and `t`, then the constants, then
    /// zeros for the instructions' results.
    initial: Vec<f64>,
    /// The dimension `n` of `x`.
    inputs: usize,
    ops: Vec<PointOp>,
    /// The terms of the [`PointOp::Dot`] instructions, one after another.
    terms: Vec<(f64, Reg)>,
    outputs: Vec<Reg>,
}

/// What a tape instruction's value is, once compiled.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Value {
    /// Known when compiling.
    Const(f64),
    /// `x_i` (its register is `i`) or `t` (register `inputs`).
    Input(Reg),
    /// Computed by an instruction, its operands tape indices.
    Op(Instr),
}

impl PointProgram {
    /// Compiles the point evaluation of `tape`, a tape of a system of dimension `n`.
    pub(crate) fn compile(tape: &Tape, n: usize) -> PointProgram {
        let instrs = tape.instrs();
        let inputs = n;
        let values = fold(instrs, inputs);
        let merged: Vec<Option<Merged>> = values
            .iter()
            .map(|v| match *v {
                Value::Op(instr) => Some(merge(instr, &values)),
                _ => None,
            })
            .collect();
        let live = live(&merged, tape.output_registers());
        Emitter::new(inputs, &values).emit(&merged, &live, tape.output_registers())
    }

    /// A register file for [`PointProgram::eval`], the constants in place.
    pub(crate) fn scratch(&self) -> Vec<f64> {
        self.initial.clone()
    }

    /// How many values [`PointProgram::eval`] writes.
    pub(crate) fn outputs(&self) -> usize {
        self.outputs.len()
    }

    /// How many instructions an evaluation runs.
    #[cfg(test)]
    pub(crate) fn len(&self) -> usize {
        self.ops.len()
    }

    /// Evaluates at `(t, x)` into `out`, with `regs` from [`PointProgram::scratch`]: no
    /// allocation. At a kink the derivative nodes take their right-hand value.
    ///
    /// Inlined, so that where the caller's `x` has a length known when compiling (a plant's
    /// state) its copy is a few moves rather than a call of `memcpy`.
    #[inline]
    pub(crate) fn eval(&self, t: f64, x: &[f64], regs: &mut [f64], out: &mut [f64]) {
        if x.len() == self.inputs {
            regs[..x.len()].copy_from_slice(x);
        } else {
            regs[..self.inputs].copy_from_slice(&x[..self.inputs]);
        }
        regs[self.inputs] = t;
        self.run(regs);
        for (o, &reg) in out.iter_mut().zip(&self.outputs) {
            *o = regs[reg as usize];
        }
    }

    /// Runs the instructions on `regs`, inputs in place.
    fn run(&self, regs: &mut [f64]) {
        let first_result = self.initial.len() - self.ops.len();
        // Cells let each instruction write its own register while reading earlier ones, with
        // one bounds check per read and none per write.
        let regs = Cell::from_mut(regs).as_slice_of_cells();
        let r = |i: Reg| regs[i as usize].get();
        for (op, result) in self.ops.iter().zip(&regs[first_result..]) {
            result.set(match *op {
                PointOp::Neg(a) => -r(a),
                PointOp::Add(a, b) => r(a) + r(b),
                PointOp::Sub(a, b) => r(a) - r(b),
                PointOp::Mul(a, b) => r(a) * r(b),
                PointOp::Div(a, b) => r(a) / r(b),
                PointOp::MulAdd(p, q, a) => r(p) * r(q) + r(a),
                PointOp::SubMul(a, p, q) => r(a) - r(p) * r(q),
                PointOp::MulSub(p, q, a) => r(p) * r(q) - r(a),
                PointOp::Dot(start, len) => {
                    let terms = &self.terms[start as usize..][..len as usize];
                    let (&(c, y), rest) = terms.split_first().expect("a chain has terms");
                    rest.iter().fold(c * r(y), |sum, &(c, y)| sum + c * r(y))
                }
                PointOp::Sat(a) => r(a).clamp(-1.0, 1.0),
                PointOp::Pow(a, k) => r(a).powi(k),
                PointOp::Call(f, a) => call_point(f, r(a)),
                PointOp::Min(a, b) => min_point(r(a), r(b)),
                PointOp::Max(a, b) => max_point(r(a), r(b)),
            });
        }
    }
}

/// Each tape instruction's value, constants folded: an instruction of constants only is
/// computed now, by the evaluation's own arithmetic.
fn fold(instrs: &[Instr], inputs: usize) -> Vec<Value> {
    let mut values: Vec<Value> = Vec::with_capacity(instrs.len());
    for &instr in instrs {
        let c = |k: usize| match values[k] {
            Value::Const(v) => Some(v),
            _ => None,
        };
        let c2 = |a, b| Some((c(a)?, c(b)?));
        let folded = match instr {
            Instr::Const(v, _) => Some(v),
            Instr::X(_) | Instr::T => None,
            Instr::Neg(a) => c(a).map(|a| -a),
            Instr::Add(a, b) => c2(a, b).map(|(a, b)| a + b),
            Instr::Sub(a, b) => c2(a, b).map(|(a, b)| a - b),
            Instr::Mul(a, b) => c2(a, b).map(|(a, b)| a * b),
            Instr::Div(a, b) => c2(a, b).map(|(a, b)| a / b),
            Instr::Pow(a, k) => c(a).map(|a| a.powi(k)),
            Instr::Call(Func::Sat, a) => c(a).map(|a| a.clamp(-1.0, 1.0)),
            Instr::Call(f, a) => c(a).map(|a| call_point(f, a)),
            Instr::Min(a, b) => c2(a, b).map(|(a, b)| min_point(a, b)),
            Instr::Max(a, b) => c2(a, b).map(|(a, b)| max_point(a, b)),
        };
        values.push(match (folded, instr) {
            (Some(v), _) => Value::Const(v),
            (None, Instr::X(i)) => Value::Input(i as Reg),
            (None, Instr::T) => Value::Input(inputs as Reg),
            (None, instr) => Value::Op(instr),
        });
    }
    values
}

/// An instruction after merging, its operands tape indices.
#[derive(Debug, Clone, PartialEq)]
enum Merged {
    Neg(usize),
    Add(usize, usize),
    Sub(usize, usize),
    Mul(usize, usize),
    Div(usize, usize),
    MulAdd(usize, usize, usize),
    SubMul(usize, usize, usize),
    MulSub(usize, usize, usize),
    Dot(Vec<(f64, usize)>),
    Sat(usize),
    Pow(usize, i32),
    Call(Func, usize),
    Min(usize, usize),
    Max(usize, usize),
}

impl Merged {
    fn operands(&self) -> Vec<usize> {
        match *self {
            Merged::Neg(a) | Merged::Sat(a) | Merged::Pow(a, _) | Merged::Call(_, a) => vec![a],
            Merged::Add(a, b)
            | Merged::Sub(a, b)
            | Merged::Mul(a, b)
            | Merged::Div(a, b)
            | Merged::Min(a, b)
            | Merged::Max(a, b) => vec![a, b],
            Merged::MulAdd(a, b, c) | Merged::SubMul(a, b, c) | Merged::MulSub(a, b, c) => {
                vec![a, b, c]
            }
            Merged::Dot(ref terms) => terms.iter().map(|&(_, y)| y).collect(),
        }
    }
}

/// The shortest chain of sums made one [`PointOp::Dot`]: a single sum is better merged with its
/// product ([`PointOp::MulAdd`] and its kin), with no loop.
const SHORTEST_CHAIN: usize = 3;

/// `instr` with the products and negations it reads merged into it.
fn merge(instr: Instr, values: &[Value]) -> Merged {
    if matches!(instr, Instr::Add(..) | Instr::Sub(..)) {
        let terms = chain(instr, values);
        if terms.len() >= SHORTEST_CHAIN {
            return Merged::Dot(terms);
        }
    }
    let product = |k: usize| match values[k] {
        Value::Op(Instr::Mul(p, q)) => Some((p, q)),
        _ => None,
    };
    let negation = |k: usize| match values[k] {
        Value::Op(Instr::Neg(a)) => Some(a),
        _ => None,
    };
    match instr {
        Instr::Add(a, b) => match (product(a), product(b), negation(a), negation(b)) {
            // -a + p*q and p*q + -b: the differences p*q - a, p*q - b.
            (_, Some((p, q)), Some(na), _) => Merged::MulSub(p, q, na),
            (Some((p, q)), _, _, Some(nb)) => Merged::MulSub(p, q, nb),
            (_, Some((p, q)), _, _) => Merged::MulAdd(p, q, a),
            (Some((p, q)), _, _, _) => Merged::MulAdd(p, q, b),
            (_, _, Some(na), _) => Merged::Sub(b, na),
            (_, _, _, Some(nb)) => Merged::Sub(a, nb),
            _ => Merged::Add(a, b),
        },
        Instr::Sub(a, b) => match (product(a), product(b), negation(b)) {
            (_, Some((p, q)), _) => Merged::SubMul(a, p, q),
            (Some((p, q)), _, _) => Merged::MulSub(p, q, b),
            (_, _, Some(nb)) => Merged::Add(a, nb),
            _ => Merged::Sub(a, b),
        },
        Instr::Neg(a) => Merged::Neg(a),
        Instr::Mul(a, b) => Merged::Mul(a, b),
        Instr::Div(a, b) => Merged::Div(a, b),
        Instr::Pow(a, k) => Merged::Pow(a, k),
        Instr::Call(Func::Sat, a) => Merged::Sat(a),
        Instr::Call(f, a) => Merged::Call(f, a),
        Instr::Min(a, b) => Merged::Min(a, b),
        Instr::Max(a, b) => Merged::Max(a, b),
        Instr::Const(..) | Instr::X(_) | Instr::T => {
            unreachable!("constants and inputs are values, not instructions")
        }
    }
}

/// The sum or difference `instr` and the sums and differences it continues, as the terms
/// `(c, y)` (a constant, a tape index) of `c0*y0 + c1*y1 + ...` summed left to right, each
/// `c*y` exactly the `f64` the term is: `c*y` itself, `-y` as `(-1)*y`, `a - y` as
/// `a + (-1)*y`, `a - c*y` as `a + (-c)*y`, and any other term, a product of two variables
/// among them, as `1*y` (negating and multiplying by 1 are exact, and `a - y` is `a + (-y)` by
/// IEEE 754's definition). A sum's operands commute, so either may be the chain; a difference
/// continues only its left one.
fn chain(instr: Instr, values: &[Value]) -> Vec<(f64, usize)> {
    let sum = |k: usize| match values[k] {
        Value::Op(i @ (Instr::Add(..) | Instr::Sub(..))) => Some(i),
        _ => None,
    };
    let constant = |k: usize| match values[k] {
        Value::Const(v) => Some(v),
        _ => None,
    };
    // The term of the value `y` added (`minus`: subtracted).
    let term = |y: usize, minus: bool| -> (f64, usize) {
        let sign = if minus { -1.0 } else { 1.0 };
        match values[y] {
            Value::Op(Instr::Mul(p, q)) => match (constant(p), constant(q)) {
                (Some(c), _) => (sign * c, q),
                (None, Some(c)) => (sign * c, p),
                (None, None) => (sign, y),
            },
            Value::Op(Instr::Neg(z)) => (-sign, z),
            _ => (sign, y),
        }
    };
    // Walked from the last term down to the first, then reversed.
    let mut terms = Vec::new();
    let mut at = instr;
    loop {
        let (rest, last, minus) = match at {
            Instr::Add(a, b) if sum(a).is_none() && sum(b).is_some() => (b, a, false),
            Instr::Add(a, b) => (a, b, false),
            Instr::Sub(a, b) => (a, b, true),
            _ => unreachable!("a chain is of sums and differences"),
        };
        terms.push(term(last, minus));
        match sum(rest) {
            Some(next) => at = next,
            None => {
                terms.push(term(rest, false));
                break;
            }
        }
    }
    terms.reverse();
    terms
}

/// Which tape indices the outputs need once merged.
fn live(merged: &[Option<Merged>], outputs: &[usize]) -> Vec<bool> {
    let mut live = vec![false; merged.len()];
    for &o in outputs {
        live[o] = true;
    }
    for k in (0..merged.len()).rev() {
        if let (true, Some(m)) = (live[k], &merged[k]) {
            for operand in m.operands() {
                live[operand] = true;
            }
        }
    }
    live
}

/// Lays out the register file and writes the instructions.
struct Emitter<'v> {
    values: &'v [Value],
    inputs: usize,
    /// Each live tape index's register.
    register: Vec<Reg>,
    /// The constants' registers, by their bits.
    constants: HashMap<u64, Reg>,
    initial: Vec<f64>,
    terms: Vec<(f64, Reg)>,
}

impl<'v> Emitter<'v> {
    fn new(inputs: usize, values: &'v [Value]) -> Self {
        Emitter {
            values,
            inputs,
            register: vec![Reg::MAX; values.len()],
            constants: HashMap::new(),
            initial: vec![0.0; inputs + 1],
            terms: Vec::new(),
        }
    }

    fn constant(&mut self, v: f64) -> Reg {
        let initial = &mut self.initial;
        *self.constants.entry(v.to_bits()).or_insert_with(|| {
            initial.push(v);
            (initial.len() - 1) as Reg
        })
    }

    fn emit(mut self, merged: &[Option<Merged>], live: &[bool], outputs: &[usize]) -> PointProgram {
        // The constants first: the results' registers follow.
        for (k, value) in self.values.iter().enumerate() {
            match *value {
                Value::Input(reg) => self.register[k] = reg,
                Value::Const(v) if live[k] => self.register[k] = self.constant(v),
                _ => {}
            }
        }
        let mut ops = Vec::new();
        let first_result = self.initial.len();
        for (k, m) in merged.iter().enumerate() {
            if let (true, Some(m)) = (live[k], m) {
                let op = self.op(m);
                ops.push(op);
                self.register[k] = (first_result + ops.len() - 1) as Reg;
            }
        }
        let mut initial = self.initial;
        initial.resize(first_result + ops.len(), 0.0);
        PointProgram {
            initial,
            inputs: self.inputs,
            ops,
            terms: self.terms,
            outputs: outputs.iter().map(|&o| self.register[o]).collect(),
        }
    }

    fn op(&mut self, m: &Merged) -> PointOp {
        let r = |k: usize| self.register[k];
        match *m {
            Merged::Neg(a) => PointOp::Neg(r(a)),
            Merged::Add(a, b) => PointOp::Add(r(a), r(b)),
            Merged::Sub(a, b) => PointOp::Sub(r(a), r(b)),
            Merged::Mul(a, b) => PointOp::Mul(r(a), r(b)),
            Merged::Div(a, b) => PointOp::Div(r(a), r(b)),
            Merged::MulAdd(p, q, a) => PointOp::MulAdd(r(p), r(q), r(a)),
            Merged::SubMul(a, p, q) => PointOp::SubMul(r(a), r(p), r(q)),
            Merged::MulSub(p, q, a) => PointOp::MulSub(r(p), r(q), r(a)),
            Merged::Sat(a) => PointOp::Sat(r(a)),
            Merged::Pow(a, k) => PointOp::Pow(r(a), k),
            Merged::Call(f, a) => PointOp::Call(f, r(a)),
            Merged::Min(a, b) => PointOp::Min(r(a), r(b)),
            Merged::Max(a, b) => PointOp::Max(r(a), r(b)),
            Merged::Dot(ref terms) => {
                let start = self.terms.len() as u32;
                for &(c, y) in terms {
                    self.terms.push((c, self.register[y]));
                }
                PointOp::Dot(start, terms.len() as u32)
            }
        }
    }
}

//! Point programs: a [`Tape`] recompiled for evaluation in `f64` points, the integrator's hot
//! path (the interval evaluation keeps the tape as it is).
//!
//! The register file holds `x`, then `t`, then the constants, written once when the scratch is
//! made, then one register per instruction, each written once. Compiling drops what a point needs
//! no instruction for and merges what one dispatch can do:
//! - constants, and every instruction whose operands are all constants, are folded, by the same
//!   functions the evaluation calls (`8/3` is a division the interval evaluator must see, but its
//!   `f64` is the same every time);
//! - a product feeding a sum or a difference is merged into it: `a + p*q`, `a - p*q`, `p*q - a`,
//!   still rounded twice as written (no fused multiply-add, whose single rounding would make the
//!   point values differ from the tape's);
//! - a negation feeding a sum becomes a difference (IEEE 754 defines `b - a` as `b + (-a)`), and
//!   `a - (-b)` a sum;
//! - `sat` is a clamp of its own, not a call through the table of functions;
//! - what no output needs once merged (a product every user of which took it in) is dropped.
//!
//! Sums and products commute exactly in IEEE 754 arithmetic, signs of zero included, so every
//! result is the tape's bit for bit; only the payload of a NaN, which Rust leaves unspecified,
//! may differ.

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
#[derive(Debug, Clone, Copy, PartialEq)]
enum Merged {
    Neg(usize),
    Add(usize, usize),
    Sub(usize, usize),
    Mul(usize, usize),
    Div(usize, usize),
    MulAdd(usize, usize, usize),
    SubMul(usize, usize, usize),
    MulSub(usize, usize, usize),
    Sat(usize),
    Pow(usize, i32),
    Call(Func, usize),
    Min(usize, usize),
    Max(usize, usize),
}

impl Merged {
    fn operands(self) -> impl Iterator<Item = usize> {
        let (a, b, c) = match self {
            Merged::Neg(a) | Merged::Sat(a) | Merged::Pow(a, _) | Merged::Call(_, a) => {
                (Some(a), None, None)
            }
            Merged::Add(a, b)
            | Merged::Sub(a, b)
            | Merged::Mul(a, b)
            | Merged::Div(a, b)
            | Merged::Min(a, b)
            | Merged::Max(a, b) => (Some(a), Some(b), None),
            Merged::MulAdd(a, b, c) | Merged::SubMul(a, b, c) | Merged::MulSub(a, b, c) => {
                (Some(a), Some(b), Some(c))
            }
        };
        a.into_iter().chain(b).chain(c)
    }
}

/// `instr` with the products and negations it reads merged into it.
fn merge(instr: Instr, values: &[Value]) -> Merged {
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

/// Which tape indices the outputs need once merged.
fn live(merged: &[Option<Merged>], outputs: &[usize]) -> Vec<bool> {
    let mut live = vec![false; merged.len()];
    for &o in outputs {
        live[o] = true;
    }
    for k in (0..merged.len()).rev() {
        if let (true, Some(m)) = (live[k], merged[k]) {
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
}

impl<'v> Emitter<'v> {
    fn new(inputs: usize, values: &'v [Value]) -> Self {
        Emitter {
            values,
            inputs,
            register: vec![Reg::MAX; values.len()],
        }
    }

    fn emit(mut self, merged: &[Option<Merged>], live: &[bool], outputs: &[usize]) -> PointProgram {
        let mut initial = vec![0.0; self.inputs + 1];
        let mut constants: HashMap<u64, Reg> = HashMap::new();
        for (k, value) in self.values.iter().enumerate() {
            match *value {
                Value::Input(reg) => self.register[k] = reg,
                Value::Const(v) if live[k] => {
                    self.register[k] = *constants.entry(v.to_bits()).or_insert_with(|| {
                        initial.push(v);
                        (initial.len() - 1) as Reg
                    });
                }
                _ => {}
            }
        }
        let mut ops = Vec::new();
        for (k, m) in merged.iter().enumerate() {
            if let (true, Some(m)) = (live[k], *m) {
                ops.push(self.op(m));
                self.register[k] = (initial.len() + ops.len() - 1) as Reg;
            }
        }
        initial.resize(initial.len() + ops.len(), 0.0);
        PointProgram {
            initial,
            inputs: self.inputs,
            ops,
            outputs: outputs.iter().map(|&o| self.register[o]).collect(),
        }
    }

    fn op(&self, m: Merged) -> PointOp {
        let r = |k: usize| self.register[k];
        match m {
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
        }
    }
}

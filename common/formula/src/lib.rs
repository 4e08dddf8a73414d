//! Plants written as formulas: the language `f = ["10*(x2 - x1)", ...]`, `g = [...]` is parsed
//! once into a shared expression graph, differentiated symbolically, compiled to flat tapes that
//! evaluate in points without allocation (the integrator's hot path) or on boxes in interval
//! arithmetic with outward rounding, and the theorem's constants `L1`, `mu`, `L2` are certified
//! on a ball by branch and bound ([`certify`]).
//!
//! The parser is our own, not a crate's: the certifier needs one tree that evaluates in points,
//! in intervals with outward rounding, and differentiates with one-sided derivative intervals at
//! the kinks of `sat`, `abs`, `min`, `max`. exmex differentiates but gives `abs` a point
//! derivative, has no interval type with directed rounding, and its custom operators cannot be
//! differentiated; bending it to all three would be larger than this parser.
//!
//! # Examples
//!
//! ```
//! use etic_formula::System;
//!
//! let lorenz = System::parse(
//!     &["10*(x2 - x1)", "x1*(28 - x3) - x2", "x1*x2 - 8/3*x3"],
//!     &["-0.9*x1", "-0.9*x2", "-0.9*x3"],
//! )
//! .unwrap();
//! let mut f = lorenz.f_evaluator();
//! let mut dx = [0.0; 3];
//! f.eval(0.0, &[1.0, 2.0, 3.0], &mut dx);
//! assert_eq!(dx, [10.0, 23.0, 2.0 - 8.0]);
//!
//! // The theorem's constants on the ball of radius 50, t in [0, 10].
//! use etic_formula::certify::{certify, CertifyOptions};
//! let options = CertifyOptions { radius: 50.0, horizon: 10.0, ..CertifyOptions::default() };
//! let c = certify(&lorenz, &options).unwrap();
//! assert!(c.l1.lower <= c.l1.upper && c.l2.upper >= 0.1);
//! println!("{}", c.l1); // L1 in [47.2.., 47.6..] (gap 1.00 %, ...), lower at x* = [..], t* = ..
//! ```

pub mod certify;
mod graph;
pub mod interval;
pub mod matrix;
mod parse;
mod point;
mod system;
mod tape;
pub mod weighted;

pub use graph::Origin;
pub use interval::{DomainError, Interval};
pub use parse::{FormulaError, FormulaErrorKind, MAX_DEPTH};
pub use system::{EvalError, Evaluator, IntervalEvaluator, Output, System, SystemError};

/// The largest dimension a system may have: the wire's (`etic_common::ipc::wire::MAX_DIM`, the
/// model's `MAX_PLANT_DIM`), which this crate cannot import, sitting below both.
pub const MAX_DIMENSION: usize = 8;

/// Which formula of a system: the `i`-th component (1-based, as `x1..xn` are) of `f` or of `g`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Component {
    /// `f[i]`, the `i`-th component of the vector field.
    F(usize),
    /// `g[i]`, the `i`-th component of the impulse.
    G(usize),
}

impl std::fmt::Display for Component {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Component::F(i) => write!(out, "f[{i}]"),
            Component::G(i) => write!(out, "g[{i}]"),
        }
    }
}

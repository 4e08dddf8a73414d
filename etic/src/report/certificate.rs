//! The certificate of a plant's constants, as `etic bounds` reports it: each constant's interval
//! `[lower, upper]`, its witness, the boxes (or vertices) and the time it took, and which value the
//! theorem is evaluated with, the Lyapunov function `V` they are for (with its weight `P` and the
//! coordinates `z = S x` it is certified in) and the budget (field names are a stable interface);
//! for a formula plant the branch and bound's, for the built-in linear family and the paper's
//! example the hull's ([`etic_model::certified_linear`]).

use crate::report::num;
use etic_formula::certify::{Bound, Certificate};
use etic_model::formula_plant::{certifies_by_boxes_only, FormulaSpec, Weight, MU_FLOOR};
use etic_model::short_number::short;
use etic_model::PlantConstants;
use serde::Serialize;
use std::fmt::Write as _;

/// The certified constants of a plant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CertificateReport {
    /// How the upper bounds were found: `branch and bound` over boxes of the ball, or `vertices`
    /// of the hull of `A + B D` (the built-in linear family and the paper's example).
    pub method: &'static str,
    /// Whether the theorems use these constants (else `--constants paper` chose the paper's).
    pub used_by_theorems: bool,
    /// `R` of the ball the constants hold on (`null` when infinite: all of `R^n`).
    #[serde(rename = "R")]
    pub radius: f64,
    /// `t` ranges over `[0, horizon]`.
    pub horizon: f64,
    /// The Lyapunov function the constants are for: `||x||` or `sqrt(x' P x)`.
    pub lyapunov: &'static str,
    /// `P` of `V = sqrt(x' P x)`, as rows (`null` for `V = ||x||`).
    #[serde(rename = "P")]
    pub p: Option<Vec<Vec<f64>>>,
    /// `S`, upper triangular with `P = S'S` (the Cholesky factor), as rows: the constants are
    /// certified for the system in the coordinates `z = S x`, where `V = ||z||` (`null` for
    /// `V = ||x||`).
    #[serde(rename = "S")]
    pub s: Option<Vec<Vec<f64>>>,
    /// Where `P` came from: `given`, or `lyapunov` (solved from `J0' P + P J0 = -I`); `null`
    /// for `V = ||x||`.
    pub p_from: Option<&'static str>,
    /// The budget the branch and bound had per constant (`null` for the hull's vertices, which
    /// need none).
    pub budget: Option<BudgetReport>,
    /// `L1 = sup ||f(x)|| / ||x||`.
    #[serde(rename = "L1")]
    pub l1: ConstantReport,
    /// `mu = sup <x, f(x)> / ||x||^2`.
    pub mu: ConstantReport,
    /// `L2 = sup ||x + g(t, x)|| / ||x||`.
    #[serde(rename = "L2")]
    pub l2: ConstantReport,
}

/// The certifier's budget per constant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BudgetReport {
    /// Boxes per constant.
    pub boxes: usize,
    /// Seconds per constant (`null`: boxes only, as in every process of `etic run`).
    pub seconds: Option<f64>,
    /// Whether a constant stopped at the budget before its target gap.
    pub spent: bool,
}

/// One certified constant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConstantReport {
    /// The best value found by sampling and local search: the constant is at least this.
    pub lower: f64,
    /// A rigorous upper bound (interval arithmetic with outward rounding, branch and bound).
    pub upper: f64,
    /// The value the theorem is evaluated with (`upper`; for `mu`, `min(upper, L1)` kept
    /// positive).
    pub used: f64,
    /// `upper / lower - 1`.
    pub gap: f64,
    /// The point `x*` where `lower` was found.
    pub witness_x: Vec<f64>,
    /// The time `t*` where `lower` was found.
    pub witness_t: f64,
    /// Whether the branch and bound met its target gap (else its budget ran out: `upper` is
    /// still a bound).
    pub converged: bool,
    /// Boxes the branch and bound evaluated (vertices, for the hull's bounds).
    pub boxes: usize,
    /// Seconds it took.
    pub seconds: f64,
}

impl ConstantReport {
    fn of(bound: &Bound, used: f64) -> Self {
        Self {
            lower: bound.lower,
            upper: bound.upper,
            used,
            gap: bound.gap(),
            witness_x: bound.witness_x.clone(),
            witness_t: bound.witness_t,
            converged: bound.converged,
            boxes: bound.boxes,
            seconds: bound.elapsed.as_secs_f64(),
        }
    }
}

impl CertificateReport {
    /// The report of `spec`'s certificate.
    pub fn of(spec: &FormulaSpec) -> Self {
        let c = spec.certificate();
        let n = spec.dim();
        let rows = |m: &[f64]| m.chunks(n).map(<[f64]>::to_vec).collect::<Vec<_>>();
        let budget = spec.budget();
        let mut report = Self::of_certificate(
            "branch and bound",
            c,
            spec.constants(),
            true,
            spec.radius(),
            spec.horizon(),
        );
        if spec.p().is_some() {
            report.lyapunov = "sqrt(x' P x)";
        }
        report.p = spec.p().map(rows);
        report.s = spec.factor().map(rows);
        report.p_from = match spec.weight() {
            Weight::Euclidean => None,
            Weight::Given(_) => Some("given"),
            Weight::Lyapunov => Some("lyapunov"),
        };
        report.budget = Some(BudgetReport {
            boxes: budget.boxes,
            seconds: budget
                .time
                .filter(|_| !certifies_by_boxes_only())
                .map(|t| t.as_secs_f64()),
            spent: [&c.l1, &c.mu, &c.l2].iter().any(|b| !b.converged),
        });
        report
    }

    /// The report of the hull's certificate of a built-in linear plant; `used` are the constants
    /// the theorems are evaluated with, which are the paper's when `used_by_theorems` is false.
    pub fn of_hull(
        c: &Certificate,
        used: PlantConstants,
        used_by_theorems: bool,
        horizon: f64,
    ) -> Self {
        Self::of_certificate(
            "vertices",
            c,
            used,
            used_by_theorems,
            f64::INFINITY,
            horizon,
        )
    }

    fn of_certificate(
        method: &'static str,
        c: &Certificate,
        used: PlantConstants,
        used_by_theorems: bool,
        radius: f64,
        horizon: f64,
    ) -> Self {
        Self {
            method,
            used_by_theorems,
            radius,
            horizon,
            lyapunov: "||x||",
            p: None,
            s: None,
            p_from: None,
            budget: None,
            l1: ConstantReport::of(&c.l1, used.l1),
            mu: ConstantReport::of(&c.mu, used.mu),
            l2: ConstantReport::of(&c.l2, used.l2),
        }
    }

    /// The lines `etic bounds` prints for it.
    pub fn text(&self) -> String {
        let mut out = String::new();
        let hull = self.method == "vertices";
        let used = if !self.used_by_theorems {
            "not used: --constants paper"
        } else {
            "the theorem uses the upper bounds"
        };
        if hull {
            let matrices = match self.l1.boxes {
                1 => "its Jacobian A + B (h the identity)".to_string(),
                n => format!("the {n} vertices A + B D of the Jacobian's hull"),
            };
            let _ = writeln!(
                out,
                "  certified for V = {} on R^n by {matrices}, t in [0, {}] ({used}):",
                self.lyapunov,
                short(self.horizon)
            );
        } else if let (Some(p), Some(s)) = (&self.p, &self.s) {
            let _ = writeln!(
                out,
                "  certified for V = sqrt(x' P x) in the coordinates z = S x, where V = ||z||, on \
                 B(R) = {{x : V(x) <= R}}, R = {}, t in [0, {}] ({used}):",
                short(self.radius),
                short(self.horizon)
            );
            let from = match self.p_from {
                Some("lyapunov") => " (solved from J0' P + P J0 = -I)",
                _ => "",
            };
            let _ = writeln!(out, "    P = {}{from}", matrix_text(p));
            let _ = writeln!(
                out,
                "    S = {} (P = S'S, S upper triangular: the Cholesky factor)",
                matrix_text(s)
            );
        } else {
            let _ = writeln!(
                out,
                "  certified for V = {} on B(R), R = {}, t in [0, {}] ({used}):",
                self.lyapunov,
                short(self.radius),
                short(self.horizon)
            );
        }
        for (name, c) in [("L1", &self.l1), ("mu", &self.mu), ("L2", &self.l2)] {
            let cost = if hull {
                format!("{:.3} s", c.seconds)
            } else {
                format!("{} boxes, {:.3} s", c.boxes, c.seconds)
            };
            let x: Vec<String> = c.witness_x.iter().map(|&v| num(v, 4)).collect();
            let _ = writeln!(
                out,
                "    {name:<2} in [{}, {}]  gap {:.2}%  witness x* = ({}), t* = {}  ({cost}{})",
                num(c.lower, 6),
                num(c.upper, 6),
                100.0 * c.gap,
                x.join(", "),
                num(c.witness_t, 4),
                if c.converged { "" } else { ", budget spent" }
            );
        }
        if let Some(budget) = self.budget.as_ref().filter(|b| b.spent) {
            let time = budget
                .seconds
                .map_or(String::new(), |s| format!(" and {} s", short(s)));
            let _ = writeln!(
                out,
                "    budget spent: {} boxes{time} per constant (--certify-budget); the bounds \
                 hold, only looser",
                budget.boxes
            );
        }
        if self.used_by_theorems && self.mu.used != self.mu.upper {
            let _ = writeln!(
                out,
                "    mu used = {}: min(upper, L1), at least {MU_FLOOR:e} (the theorem needs mu > 0)",
                num(self.mu.used, 6)
            );
        }
        out
    }
}

/// `[[a, b], [c, d]]`, each entry to 6 significant digits.
fn matrix_text(rows: &[Vec<f64>]) -> String {
    let rows: Vec<String> = rows
        .iter()
        .map(|r| {
            let cells: Vec<String> = r.iter().map(|&v| num(v, 6)).collect();
            format!("[{}]", cells.join(", "))
        })
        .collect();
    format!("[{}]", rows.join(", "))
}

/// The Lyapunov function of a plant whose `V` is a weighted norm, as `simulate` and `run`
/// report it (left out of their reports for `V = ||x||`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WeightReport {
    /// `sqrt(x' P x)`.
    #[serde(rename = "V")]
    pub v: &'static str,
    /// `P`, as rows.
    #[serde(rename = "P")]
    pub p: Vec<Vec<f64>>,
    /// `S` with `P = S'S` (upper triangular, the Cholesky factor): `V(x) = ||S x||`, and the
    /// constants are certified in the coordinates `z = S x`.
    #[serde(rename = "S")]
    pub s: Vec<Vec<f64>>,
    /// `given`, or `lyapunov` (solved from `J0' P + P J0 = -I`).
    pub p_from: &'static str,
}

impl WeightReport {
    /// The weighted `V` of `plant`, if it has one.
    pub fn of(plant: &etic_model::plants::PlantSpec) -> Option<Self> {
        let etic_model::plants::PlantSpec::Formula(spec) = plant else {
            return None;
        };
        let c = CertificateReport::of(spec);
        Some(Self {
            v: c.lyapunov,
            p: c.p?,
            s: c.s?,
            p_from: c.p_from?,
        })
    }

    /// One line for a report: `V = sqrt(x' P x), P = [..] (...): certified in z = S x`.
    pub fn line(&self) -> String {
        let from = if self.p_from == "lyapunov" {
            " solved from J0' P + P J0 = -I"
        } else {
            ""
        };
        format!(
            "  V = sqrt(x' P x), P = {}{from}: the constants are certified in the coordinates \
             z = S x, S = {} (P = S'S)",
            matrix_text(&self.p),
            matrix_text(&self.s)
        )
    }
}

//! Plants written as formulas: a [`FormulaSpec`] holds the user's `f` and `g`, parsed and
//! compiled once, with the theorem's constants certified by [`etic_formula::certify`] on the ball
//! `B(R)` and `t` in `[0, horizon]` once per process (a scenario validated again reuses them); a
//! [`FormulaPlant`] evaluates the compiled tapes on the integrator's hot path without allocating.
//!
//! The constants are the certificate's rigorous upper bounds: `L1` and `L2` as they are, `mu` as
//! `min(mu, L1)` (`<x, f(x)> <= ||x|| ||f(x)||`) raised to [`MU_FLOOR`] when the logarithmic norm
//! is not positive: any `mu` above the supremum is a valid constant, and the theorems ask for a
//! positive one.

use crate::model::{Plant, PlantConstants, State};
use etic_formula::certify::{
    certify_with_progress, Certificate, CertifyError, CertifyOptions, Progress,
};
use etic_formula::weighted::{certify_weighted_with_progress, WeightError, WeightedNorm};
use etic_formula::{Component, Evaluator, System, SystemError};
use nalgebra::SMatrix;
use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Duration;

/// The smallest `mu` a formula plant is given: the theorems need `mu > 0`, and a plant whose
/// logarithmic norm is at most 0 satisfies `D+V <= mu V` for every positive `mu`.
pub const MU_FLOOR: f64 = 1e-9;

/// Where a certification reports how it is getting on: `Some` every
/// [`etic_formula::certify::PROGRESS_INTERVAL`] while a branch and bound runs, `None` when the
/// certification is over.
pub type ProgressHook = fn(Option<&Progress>);

static PROGRESS_HOOK: OnceLock<ProgressHook> = OnceLock::new();

/// Has every certification of this process report to `hook` (a command's status line; the role
/// processes set none). Only the first call takes effect.
pub fn report_certification_progress(hook: ProgressHook) {
    let _ = PROGRESS_HOOK.set(hook);
}

static BOXES_ONLY: AtomicBool = AtomicBool::new(false);

/// Has every certification of this process stop by its budget of boxes alone, never by its clock:
/// the processes of a run (the launcher of `etic run` and each role) each certify the run's
/// formulas, and only a budget of boxes brings them all to the same constants (a time budget
/// stops each where its own clock says, which on a loaded machine is at different boxes). A time
/// budget given to such a process is refused ([`CertifyBudget::time`]).
pub fn certify_by_boxes_only() {
    BOXES_ONLY.store(true, Ordering::Relaxed);
}

/// Whether [`certify_by_boxes_only`] was called in this process.
pub fn certifies_by_boxes_only() -> bool {
    BOXES_ONLY.load(Ordering::Relaxed)
}

/// The Lyapunov function `V` a formula plant is certified for.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Weight {
    /// `V(x) = ||x||`.
    #[default]
    Euclidean,
    /// `V(x) = sqrt(x' P x)`, `P` given: `n x n` row-major, symmetric positive definite.
    Given(Vec<f64>),
    /// `V(x) = sqrt(x' P x)` with `P` solving `J0' P + P J0 = -I` for the linearisation `J0` of
    /// `f` at the origin (which must be Hurwitz).
    Lyapunov,
}

/// The certifier's budget per constant: at most `boxes` boxes of the branch and bound, and at
/// most `time` of wall time (none: boxes alone).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CertifyBudget {
    /// Boxes per constant.
    pub boxes: usize,
    /// Wall time per constant, if the budget has one.
    pub time: Option<Duration>,
}

/// The default budget: boxes that certify the shipped examples to 1 % or close within seconds,
/// and a time limit that only a system far larger than they are reaches.
pub const DEFAULT_CERTIFY_BUDGET: CertifyBudget = CertifyBudget {
    boxes: 200_000,
    time: Some(Duration::from_secs(20)),
};

/// The most boxes a budget may give a constant: the boxes not yet split are held in memory (a
/// few hundred bytes each), so this bounds what a certification can take to a few GB.
pub const MAX_CERTIFY_BOXES: usize = 10_000_000;

/// The longest time a budget may give a constant [s].
pub const MAX_CERTIFY_SECONDS: u64 = 3600;

impl Default for CertifyBudget {
    fn default() -> Self {
        DEFAULT_CERTIFY_BUDGET
    }
}

/// Why a `--certify-budget` (or `certify_budget`) value is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CertifyBudgetError {
    /// Not a count of boxes, a time or both.
    #[error("{0:?}: expected a number of boxes per constant (e.g. 500000), a time per constant in seconds (e.g. 30s), or both (500000,30s)")]
    Syntax(String),
    /// A count of boxes out of range.
    #[error("{0} boxes: expected 1 to {MAX_CERTIFY_BOXES} boxes per constant (the boxes not yet split are held in memory)")]
    Boxes(String),
    /// A time out of range.
    #[error(
        "{0}: expected a time per constant of more than 0 and at most {MAX_CERTIFY_SECONDS} s"
    )]
    Time(String),
}

impl std::str::FromStr for CertifyBudget {
    type Err = CertifyBudgetError;

    /// `500000` (boxes, the default time), `30s` (time, the default boxes), or `500000,30s`.
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        // Quoted back in an error, so a long hostile value is cut.
        let cut = |t: &str| t.chars().take(40).collect::<String>();
        let syntax = || CertifyBudgetError::Syntax(cut(text));
        let parts: Vec<&str> = text.split(',').map(str::trim).collect();
        if parts.len() > 2 || parts.iter().any(|p| p.is_empty()) {
            return Err(syntax());
        }
        let mut budget = CertifyBudget::default();
        let (mut boxes_given, mut time_given) = (false, false);
        for part in parts {
            if let Some(seconds) = part.strip_suffix('s') {
                let number = seconds.trim();
                let decimal = !number.is_empty()
                    && number.bytes().all(|b| b.is_ascii_digit() || b == b'.')
                    && !time_given;
                let value: f64 = number.parse().ok().filter(|_| decimal).ok_or_else(syntax)?;
                if !(value > 0.0 && value <= MAX_CERTIFY_SECONDS as f64) {
                    return Err(CertifyBudgetError::Time(cut(part)));
                }
                budget.time = Some(Duration::from_secs_f64(value));
                time_given = true;
            } else {
                let digits = part.replace('_', "");
                if boxes_given || digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
                    return Err(syntax());
                }
                let boxes = digits.parse::<usize>().unwrap_or(usize::MAX);
                if boxes == 0 || boxes > MAX_CERTIFY_BOXES {
                    return Err(CertifyBudgetError::Boxes(cut(part)));
                }
                budget.boxes = boxes;
                boxes_given = true;
            }
        }
        Ok(budget)
    }
}

/// In the syntax it reads from, the parts that differ from the default: `500000`, `30s` or
/// `500000,30s` (the default itself as its boxes). A budget without a time (made in code) is
/// written as its boxes, which read back with the default time.
impl std::fmt::Display for CertifyBudget {
    fn fmt(&self, out: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let time = self
            .time
            .filter(|&t| Some(t) != DEFAULT_CERTIFY_BUDGET.time);
        match time {
            Some(time) if self.boxes == DEFAULT_CERTIFY_BUDGET.boxes => {
                write!(out, "{}s", time.as_secs_f64())
            }
            Some(time) => write!(out, "{},{}s", self.boxes, time.as_secs_f64()),
            None => write!(out, "{}", self.boxes),
        }
    }
}

impl CertifyBudget {
    /// The budget in words: `200000 boxes and 20 s per constant`.
    pub fn describe(&self) -> String {
        match self.time {
            Some(time) if !certifies_by_boxes_only() => format!(
                "{} boxes and {} s per constant",
                self.boxes,
                time.as_secs_f64()
            ),
            _ => format!("{} boxes per constant", self.boxes),
        }
    }
}

/// What a formula plant is made of besides its formulas.
#[derive(Debug, Clone, PartialEq)]
pub struct FormulaOptions {
    /// `R` (`f64::INFINITY` for all of `R^n`), of the ball `{x : V(x) <= R}`.
    pub radius: f64,
    /// `t` ranges over `[0, horizon]`.
    pub horizon: f64,
    /// The Lyapunov function.
    pub weight: Weight,
    /// The certifier's budget.
    pub budget: CertifyBudget,
}

/// A plant `x' = f(x)`, impulse `u = g(t, x)`, given as formulas, compiled and certified.
#[derive(Debug, Clone)]
pub struct FormulaSpec {
    radius: f64,
    horizon: f64,
    weight: Weight,
    budget: CertifyBudget,
    compiled: Arc<Compiled>,
}

#[derive(Debug)]
struct Compiled {
    system: System,
    norm: Option<WeightedNorm>,
    certificate: Certificate,
    constants: PlantConstants,
}

/// What a certificate is a function of.
#[derive(Debug, Clone, PartialEq, Eq)]
struct CacheKey {
    f: Vec<String>,
    g: Vec<String>,
    radius: u64,
    horizon: u64,
    /// `None` for `||x||`, `Some(empty)` for the Lyapunov equation's `P`, else `P`'s bits.
    weight: Option<Vec<u64>>,
    boxes: usize,
    /// `None` when the clock does not stop the certification.
    time: Option<Duration>,
}

/// The systems this process certified, most recent last: a scenario validated again (each point
/// of a sweep, each command's second look at its flags) reuses its certificate instead of
/// running the branch and bound again, which takes seconds for a large system.
static CERTIFIED: Mutex<Vec<(CacheKey, Arc<Compiled>)>> = Mutex::new(Vec::new());

/// How many certified systems a process keeps.
const CERTIFIED_KEPT: usize = 8;

fn cached(key: &CacheKey) -> Option<Arc<Compiled>> {
    let certified = CERTIFIED.lock().unwrap_or_else(|e| e.into_inner());
    certified
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, c)| Arc::clone(c))
}

fn remember(key: CacheKey, compiled: &Arc<Compiled>) {
    let mut certified = CERTIFIED.lock().unwrap_or_else(|e| e.into_inner());
    if certified.len() == CERTIFIED_KEPT {
        certified.remove(0);
    }
    certified.push((key, Arc::clone(compiled)));
}

impl Compiled {
    /// [`Compiled::new`] on a thread of [`CERTIFY_STACK`], after refusing a formula longer than
    /// [`MAX_FORMULA_CHARS`].
    fn on_a_deep_stack(
        f: &[String],
        g: &[String],
        options: &FormulaOptions,
    ) -> Result<Self, FormulaPlantError> {
        let components = (f.iter().enumerate().map(|(i, s)| (Component::F(i + 1), s)))
            .chain(g.iter().enumerate().map(|(i, s)| (Component::G(i + 1), s)));
        for (component, formula) in components {
            let chars = formula.chars().count();
            if chars > MAX_FORMULA_CHARS {
                return Err(FormulaPlantError::TooLong { component, chars });
            }
        }
        std::thread::scope(|scope| {
            let worker = std::thread::Builder::new()
                .name("certify".into())
                .stack_size(CERTIFY_STACK)
                .spawn_scoped(scope, || Self::new(f, g, options));
            match worker {
                Ok(worker) => worker
                    .join()
                    .unwrap_or_else(|panic| std::panic::resume_unwind(panic)),
                // No thread to be had (a process at its limit): the caller's stack, which holds
                // every formula a person writes.
                Err(_) => Self::new(f, g, options),
            }
        })
    }

    fn new<S: AsRef<str>>(
        f: &[S],
        g: &[S],
        options: &FormulaOptions,
    ) -> Result<Self, FormulaPlantError> {
        let system = System::parse(f, g)?;
        if system.reads_time(false) {
            let (i, column) = system
                .f_sources()
                .iter()
                .enumerate()
                .find_map(|(i, s)| column_of_t(s).map(|c| (i, c)))
                .unwrap_or((0, 1));
            return Err(FormulaPlantError::FlowReadsTime {
                component: Component::F(i + 1),
                column,
            });
        }
        let norm = match &options.weight {
            Weight::Euclidean => None,
            Weight::Given(p) => Some(WeightedNorm::from_p(system.dim(), p)?),
            Weight::Lyapunov => Some(WeightedNorm::lyapunov(&system)?),
        };
        let hook = PROGRESS_HOOK.get().copied();
        let mut report = |p: &Progress| {
            if let Some(h) = hook {
                h(Some(p));
            }
        };
        let certify_options = certify_options(options);
        let certified = match &norm {
            None => certify_with_progress(&system, &certify_options, &mut report),
            Some(norm) => {
                certify_weighted_with_progress(&system, norm, &certify_options, &mut report)
            }
        };
        if let Some(h) = hook {
            h(None);
        }
        let certificate = certified?;
        let radius = options.radius;
        let l1 = certificate.l1.upper;
        let constants = PlantConstants {
            l1,
            l2: certificate.l2.upper,
            mu: certificate.mu.upper.min(l1).max(MU_FLOOR),
            radius,
        };
        Ok(Self {
            system,
            norm,
            certificate,
            constants,
        })
    }
}

impl PartialEq for FormulaSpec {
    fn eq(&self, other: &Self) -> bool {
        // The certificate is a function of these.
        self.f() == other.f()
            && self.g() == other.g()
            && self.radius.to_bits() == other.radius.to_bits()
            && self.horizon.to_bits() == other.horizon.to_bits()
            && self.weight == other.weight
            && self.budget == other.budget
    }
}

/// Why formulas make no plant.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FormulaPlantError {
    /// The formulas do not parse, or their counts are wrong.
    #[error(transparent)]
    System(#[from] SystemError),
    /// A formula of `f` reads `t`: the paper's `x' = f(x)` is autonomous.
    #[error("{component}, column {column}: `t` in f: the flow x' = f(x) is autonomous (only g, the impulse, may depend on t)")]
    FlowReadsTime {
        /// The formula.
        component: Component,
        /// The column of its first `t`, 1-based.
        column: usize,
    },
    /// The certifier refuses the system.
    #[error(transparent)]
    Certify(#[from] CertifyError),
    /// The weight `P` of `V = sqrt(x' P x)` cannot be used.
    #[error(transparent)]
    Weight(#[from] WeightError),
    /// A formula longer than [`MAX_FORMULA_CHARS`].
    #[error("{component}: the formula has {chars} characters, more than the {MAX_FORMULA_CHARS} a formula may have")]
    TooLong {
        /// The formula.
        component: Component,
        /// Its length in characters.
        chars: usize,
    },
}

/// The longest formula read [characters]. A plant's formula is a few hundred characters (a small
/// neural network's layer a few thousand); the limit bounds the depth of the expression tree
/// that parsing and differentiation walk, so that no file can overflow their stack.
pub const MAX_FORMULA_CHARS: usize = 20_000;

/// The stack of the thread that parses, differentiates and certifies [bytes]: the walks over
/// the tree recurse once per level, and a formula of [`MAX_FORMULA_CHARS`] nested to the full
/// depth (`((((x1))))`, or `x1 + x1 + ...`, whose sum is a left-deep tree) needs several times the
/// 8 MiB of a main thread. Reserved, not committed: pages are used only as deep as it goes.
const CERTIFY_STACK: usize = 256 << 20;

impl FormulaPlantError {
    /// The formula and the column in it (1-based, in characters) the error is at, if at one.
    pub fn place(&self) -> Option<(Component, usize)> {
        match self {
            Self::System(SystemError::Formula(e)) => Some((e.component, e.column)),
            Self::System(_) | Self::Weight(_) => None,
            Self::FlowReadsTime { component, column } => Some((*component, *column)),
            Self::TooLong { component, .. } => Some((*component, 1)),
            Self::Certify(CertifyError::Unbounded {
                component, column, ..
            }) => Some((*component, *column)),
            Self::Certify(CertifyError::Domain(e, ..)) => Some((e.component, e.column)),
            Self::Certify(CertifyError::NotEquilibrium { component, .. }) => Some((*component, 1)),
            Self::Certify(CertifyError::EquilibriumUnproven { component, .. }) => {
                Some((*component, 1))
            }
            Self::Certify(_) => None,
        }
    }

    /// The error's text without the place [`Self::place`] gives (`f[2]: ...`), for a caller
    /// that names the place itself.
    pub fn detail(&self) -> String {
        match self {
            Self::System(SystemError::Formula(e)) => format!("{}: {}", e.component, e.kind),
            Self::FlowReadsTime { component, .. } => format!(
                "{component}: `t` in f: the flow x' = f(x) is autonomous (only g, the impulse, \
                 may depend on t)"
            ),
            Self::Certify(CertifyError::Unbounded {
                component,
                expression,
                variable,
                ..
            }) => format!(
                "{component}: `{expression}` has a derivative in x{variable} that is unbounded \
                 on all of R^n: give a finite radius"
            ),
            Self::Certify(CertifyError::Domain(e, radius, horizon)) => format!(
                "{}: `{}`: {} (on the ball of radius {radius}, t in [0, {horizon}])",
                e.component, e.expression, e.reason
            ),
            other => other.to_string(),
        }
    }
}

/// The first column (1-based, in characters) where `source` names the variable `t`.
fn column_of_t(source: &str) -> Option<usize> {
    let chars: Vec<char> = source.chars().collect();
    let word = |c: char| c.is_alphanumeric() || c == '_';
    let mut i = 0;
    while i < chars.len() {
        if word(chars[i]) {
            let start = i;
            while i < chars.len() && word(chars[i]) {
                i += 1;
            }
            if chars[start..i] == ['t'] {
                return Some(start + 1);
            }
        } else {
            i += 1;
        }
    }
    None
}

impl FormulaSpec {
    /// Parses `f` and `g`, checks that `f` does not read `t`, and certifies the constants on
    /// `B(radius)` (`f64::INFINITY` for all of `R^n`) for `t` in `[0, horizon]`.
    /// `V = ||x||`, with the default budget.
    pub fn new<S: AsRef<str>>(
        f: &[S],
        g: &[S],
        radius: f64,
        horizon: f64,
    ) -> Result<Self, FormulaPlantError> {
        Self::with_options(
            f,
            g,
            &FormulaOptions {
                radius,
                horizon,
                weight: Weight::Euclidean,
                budget: CertifyBudget::default(),
            },
        )
    }

    /// Parses `f` and `g`, checks that `f` does not read `t`, makes the weight's norm and
    /// certifies the constants for `V` on `{x : V(x) <= radius}`, `t` in `[0, horizon]`, within
    /// the budget.
    pub fn with_options<S: AsRef<str>>(
        f: &[S],
        g: &[S],
        options: &FormulaOptions,
    ) -> Result<Self, FormulaPlantError> {
        let key = CacheKey {
            f: f.iter().map(|s| s.as_ref().to_string()).collect(),
            g: g.iter().map(|s| s.as_ref().to_string()).collect(),
            radius: options.radius.to_bits(),
            horizon: options.horizon.to_bits(),
            weight: match &options.weight {
                Weight::Euclidean => None,
                Weight::Lyapunov => Some(Vec::new()),
                Weight::Given(p) => Some(p.iter().map(|v| v.to_bits()).collect()),
            },
            boxes: options.budget.boxes,
            time: effective_time(&options.budget),
        };
        let compiled = match cached(&key) {
            Some(compiled) => compiled,
            None => {
                let compiled = Arc::new(Compiled::on_a_deep_stack(&key.f, &key.g, options)?);
                remember(key, &compiled);
                compiled
            }
        };
        Ok(Self {
            radius: options.radius,
            horizon: options.horizon,
            weight: options.weight.clone(),
            budget: options.budget,
            compiled,
        })
    }

    /// The dimension `n`.
    pub fn dim(&self) -> usize {
        self.compiled.system.dim()
    }

    /// The formulas of `f` as written.
    pub fn f(&self) -> &[String] {
        self.compiled.system.f_sources()
    }

    /// The formulas of `g` as written.
    pub fn g(&self) -> &[String] {
        self.compiled.system.g_sources()
    }

    /// `R` (`f64::INFINITY` for all of `R^n`).
    pub fn radius(&self) -> f64 {
        self.radius
    }

    /// The horizon the certificate covers `t` over.
    pub fn horizon(&self) -> f64 {
        self.horizon
    }

    /// The certificate: each constant's `[lower, upper]`, witness, boxes and time.
    pub fn certificate(&self) -> &Certificate {
        &self.compiled.certificate
    }

    /// The constants the theorems are evaluated with (the certified upper bounds).
    pub fn constants(&self) -> PlantConstants {
        self.compiled.constants
    }

    /// The compiled system.
    pub fn system(&self) -> &System {
        &self.compiled.system
    }

    /// The Lyapunov function as the scenario gives it.
    pub fn weight(&self) -> &Weight {
        &self.weight
    }

    /// The budget the certificate was made within.
    pub fn budget(&self) -> CertifyBudget {
        self.budget
    }

    /// `P` of `V = sqrt(x' P x)`, row-major (as given, or as solved), or `None` for `V = ||x||`.
    pub fn p(&self) -> Option<&[f64]> {
        self.compiled.norm.as_ref().map(WeightedNorm::weight)
    }

    /// `S`, row-major, upper triangular, with `P = S'S`: `V(x) = ||S x||` (`None` for `||x||`).
    pub fn factor(&self) -> Option<&[f64]> {
        self.compiled.norm.as_ref().map(WeightedNorm::factor)
    }

    /// `V(x)`: `||S x||`, or `||x||`.
    pub fn lyapunov(&self, x: &[f64]) -> f64 {
        match self.factor() {
            None => x.iter().map(|v| v * v).sum::<f64>().sqrt(),
            Some(s) => {
                let n = x.len();
                (0..n)
                    .map(|i| (0..n).map(|j| s[i * n + j] * x[j]).sum::<f64>().powi(2))
                    .sum::<f64>()
                    .sqrt()
            }
        }
    }
}

/// The certifier's options for `options`: its budget's boxes, and its time unless this process
/// certifies by boxes only ([`certify_by_boxes_only`]).
fn certify_options(options: &FormulaOptions) -> CertifyOptions {
    CertifyOptions {
        radius: options.radius,
        horizon: options.horizon,
        max_boxes: options.budget.boxes,
        max_time: effective_time(&options.budget).unwrap_or(NO_TIME_LIMIT),
        ..CertifyOptions::default()
    }
}

/// The time limit a certification within `budget` runs under in this process, if any.
fn effective_time(budget: &CertifyBudget) -> Option<Duration> {
    budget.time.filter(|_| !certifies_by_boxes_only())
}

/// The time limit of a budget without one: longer than any certification, short enough that the
/// clock's arithmetic on it cannot overflow.
const NO_TIME_LIMIT: Duration = Duration::from_secs(1 << 32);

/// A [`FormulaSpec`] as a plant of dimension `N`. The tapes' scratch lives in a `RefCell`, since
/// [`Plant::flow`] takes `&self` and the evaluator writes its registers.
#[derive(Debug, Clone)]
pub struct FormulaPlant<const N: usize> {
    f: RefCell<Evaluator>,
    g: RefCell<Evaluator>,
    /// `S` of `V(x) = ||S x||`, `None` for `V = ||x||`.
    factor: Option<SMatrix<f64, N, N>>,
    constants: PlantConstants,
}

impl<const N: usize> FormulaPlant<N> {
    /// The plant of `spec`, whose dimension must be `N`.
    pub fn new(spec: &FormulaSpec) -> Self {
        debug_assert_eq!(spec.dim(), N);
        Self {
            f: RefCell::new(spec.system().f_evaluator()),
            g: RefCell::new(spec.system().g_evaluator()),
            factor: spec.factor().map(SMatrix::from_row_slice),
            constants: spec.constants(),
        }
    }
}

impl<const N: usize> Plant<N> for FormulaPlant<N> {
    fn name(&self) -> &'static str {
        "formula"
    }

    fn flow(&self, x: &State<N>, dx: &mut State<N>) {
        // f does not read t (refused at construction), so any t will do.
        self.f
            .borrow_mut()
            .eval(0.0, x.as_slice(), dx.as_mut_slice());
    }

    fn impulse(&self, t_event: f64, x: &State<N>) -> State<N> {
        let mut u = State::<N>::zeros();
        self.g
            .borrow_mut()
            .eval(t_event, x.as_slice(), u.as_mut_slice());
        u
    }

    fn lyapunov(&self, x: &State<N>) -> f64 {
        match &self.factor {
            None => x.norm(),
            Some(s) => (s * x).norm(),
        }
    }

    fn constants(&self) -> PlantConstants {
        self.constants
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_system_certified_once_is_not_certified_again() {
        let make = |horizon| FormulaSpec::new(&["-x1 + 0.5*sin(x1)"], &["-0.5*x1"], 3.0, horizon);
        let (a, b, other) = (make(2.0).unwrap(), make(2.0).unwrap(), make(4.0).unwrap());
        assert!(Arc::ptr_eq(&a.compiled, &b.compiled));
        assert!(!Arc::ptr_eq(&a.compiled, &other.compiled));
        assert_eq!(a, b);
        assert_ne!(a, other);
    }

    #[test]
    fn a_budget_reads_boxes_time_or_both_and_writes_back_what_differs_from_the_default() {
        let read = |text: &str| text.parse::<CertifyBudget>();
        let secs = |s: u64| Some(Duration::from_secs(s));
        assert_eq!(
            read("500000").unwrap(),
            CertifyBudget {
                boxes: 500_000,
                time: secs(20)
            }
        );
        assert_eq!(
            read("30s").unwrap(),
            CertifyBudget {
                boxes: 200_000,
                time: secs(30)
            }
        );
        assert_eq!(
            read("1_000, 2.5s").unwrap().time,
            Some(Duration::from_millis(2500))
        );
        assert_eq!(read("30s,1000").unwrap().boxes, 1000);
        for text in ["500000", "30s", "1000,2.5s", "200000"] {
            let budget = read(text).unwrap();
            assert_eq!(read(&budget.to_string()).unwrap(), budget, "{text}");
        }
        assert_eq!(read("1000,20s").unwrap().to_string(), "1000");
        for bad in [
            "", "0", "-5", "5x", "1,2", "1s,2s", "s", "-1s", "1e3", "10000001", "3601s", "0s",
        ] {
            assert!(read(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn a_weighted_plants_v_is_the_norm_of_s_x_and_its_key_tells_weights_apart() {
        let f = ["x2", "-4*x1 - x2"];
        let g = ["-0.5*x1", "-0.5*x2"];
        let options = |weight| FormulaOptions {
            radius: f64::INFINITY,
            horizon: 1.0,
            weight,
            budget: CertifyBudget::default(),
        };
        let given =
            FormulaSpec::with_options(&f, &g, &options(Weight::Given(vec![4.0, 1.0, 1.0, 1.0])))
                .unwrap();
        // P = S'S with S = [[2, 0.5], [0, sqrt(0.75)]].
        let s = given.factor().unwrap();
        assert!((s[0] - 2.0).abs() < 1e-15 && (s[1] - 0.5).abs() < 1e-15 && s[2] == 0.0);
        let x = State::<2>::new(0.3, -0.7);
        let quadratic: f64 = 4.0 * 0.09 + 2.0 * 0.3 * -0.7 + 0.49;
        let plant = FormulaPlant::<2>::new(&given);
        assert!((plant.lyapunov(&x) - quadratic.sqrt()).abs() < 1e-15);
        assert_eq!(given.lyapunov(x.as_slice()), plant.lyapunov(&x));
        let solved = FormulaSpec::with_options(&f, &g, &options(Weight::Lyapunov)).unwrap();
        let euclidean = FormulaSpec::new(&f, &g, f64::INFINITY, 1.0).unwrap();
        assert!(!Arc::ptr_eq(&solved.compiled, &euclidean.compiled));
        assert!(!Arc::ptr_eq(&solved.compiled, &given.compiled));
        assert_ne!(solved, euclidean);
        assert_eq!(FormulaPlant::<2>::new(&euclidean).lyapunov(&x), x.norm());
        let p = solved.p().unwrap();
        assert_eq!(p[1], p[2]);
        let e =
            FormulaSpec::with_options(&["x2", "x1"], &g, &options(Weight::Lyapunov)).unwrap_err();
        assert!(
            matches!(e, FormulaPlantError::Weight(WeightError::NotHurwitz(_))),
            "{e}"
        );
    }

    #[test]
    fn the_first_t_is_found_as_a_word() {
        assert_eq!(column_of_t("x1*tanh(t)"), Some(9));
        assert_eq!(column_of_t("tan(x1) + t2"), None);
        assert_eq!(column_of_t("t"), Some(1));
    }

    #[test]
    fn a_flow_that_reads_t_is_refused_at_its_column() {
        let e = FormulaSpec::new(&["-x1 + sin(t)*x1"], &["-x1"], 1.0, 1.0).unwrap_err();
        assert_eq!(e.place(), Some((Component::F(1), 11)));
        assert!(e.detail().starts_with("f[1]: `t` in f"), "{}", e.detail());
    }

    #[test]
    fn a_formula_plant_flows_and_jumps_as_written() {
        let spec = FormulaSpec::new(
            &["x2", "-sin(x1) - 0.5*x2"],
            &["-0.8*x1", "-0.8*x2*(1 + 0.1*sin(t))"],
            2.0,
            5.0,
        )
        .unwrap();
        let plant = FormulaPlant::<2>::new(&spec);
        let x = State::<2>::new(0.3, -0.4);
        let mut dx = State::<2>::zeros();
        plant.flow(&x, &mut dx);
        assert_eq!(dx, State::<2>::new(-0.4, -(0.3f64.sin()) + 0.2));
        let u = plant.impulse(1.0, &x);
        assert_eq!(u[1], -0.8 * -0.4 * (1.0 + 0.1 * 1.0f64.sin()));
        let c = spec.constants();
        let cert = spec.certificate();
        assert_eq!((c.l1, c.l2), (cert.l1.upper, cert.l2.upper));
        assert!(c.mu > 0.0 && c.mu <= c.l1, "{c:?}");
        assert!(cert.l1.lower <= cert.l1.upper);
    }
}

//! Shrinking a counterexample, greedily as property-testing shrinkers do: candidates simpler than
//! the current counterexample are tried in turn (a lower dimension, a constant `C(t)`, numbers
//! rounded to 1 to 3 significant digits, `a` and `x0` simpler, the horizon last), and one is kept
//! when it is still a counterexample of the same kind: parameters inside every condition of its
//! own analysis under the campaign's constants (as [`super::params`] picks them), constants
//! derived for the smaller plant as the campaign derives a row's (the linear family's closed-form
//! bounds, etic's certifier for a formula plant, the planted bug's factor included), the same
//! promises broken, the same class, and the same verdict of `etic simulate` on its file
//! ([`FileVerdict`]). At most [`MAX_CANDIDATES`] candidates are judged per
//! counterexample, each one simulation (recorded, for the certificate's check) and, for the
//! classes other than `certificate`, one more at the tight tolerances: so the shrinker's cost is
//! bounded, and it is deterministic (no clock), as shards need.

use super::draw;
use super::params::{trigger_stream, Constants};
use super::promises::{self, Broken, Class, Promise, Witness};
use super::rng::SplitMix64;
use crate::closed_loop::simulate::StopReason;
use crate::report::simulation::simulate_without_comparison;
use crate::report::SimulationReport;
use etic_model::plants::{FormulaSpec, GainEntry, LinearSpec, PlantSpec};
use etic_model::theory::Analysis;
use etic_spec::scenario::{Scenario, MIN_LINE_HEIGHT};
use serde::{Deserialize, Serialize};

/// Most candidates judged per counterexample (the horizon's cut, the last, included).
pub const MAX_CANDIDATES: usize = 200;

/// Significant digits the numbers are rounded to, fewest first.
const DIGITS: [usize; 3] = [1, 2, 3];

/// A counterexample: the scenario, its analysis under the campaign's constants, the promises it
/// breaks and its class.
#[derive(Debug, Clone)]
pub struct Counterexample {
    /// The scenario.
    pub scenario: Scenario,
    /// Its analysis under the campaign's constants.
    pub analysis: Analysis,
    /// The promises the scenario's run breaks.
    pub broken: Vec<Broken>,
    /// Its class.
    pub class: Class,
    /// For class `certificate`: where a sampled ratio exceeds its constant.
    pub witness: Option<Witness>,
    /// What `etic simulate --scenario` says of its file.
    pub file_verdict: FileVerdict,
}

/// What `etic simulate --scenario` says of a counterexample's file under the file's own
/// constants (which a planted bug's weakened ones are not), but for the stability verdict, which
/// a shorter horizon may leave open: a shrunk file keeps it, so that its run fails (or passes)
/// `etic simulate` for the same reasons.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FileVerdict {
    /// Every condition of the theorem holds, and no delay reached `tau_max`.
    pub admissible: bool,
    /// No Zeno behaviour.
    pub zeno_free: bool,
    /// The envelope held.
    pub envelope_ok: bool,
}

impl FileVerdict {
    /// The verdict of `r`.
    pub fn of(r: &SimulationReport) -> Self {
        Self {
            admissible: r.verdict.admissible,
            zeno_free: r.verdict.zeno_free,
            envelope_ok: r.verdict.envelope_ok,
        }
    }
}

/// What the shrinker made of a counterexample, as a row of the report holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShrinkSummary {
    /// The dimension of the file's plant.
    pub dim: usize,
    /// The promises the file's scenario breaks (the same as the row's, with its own figures).
    pub broken: Vec<Broken>,
    /// What was shrunk, from what to what, in the order it was done (empty: nothing).
    pub steps: Vec<String>,
    /// Candidates judged (at most [`MAX_CANDIDATES`]).
    pub candidates: usize,
}

/// The shrunk counterexample and what was done.
#[derive(Debug, Clone)]
pub struct Shrunk {
    /// The counterexample the file holds.
    pub counterexample: Counterexample,
    /// What was shrunk.
    pub summary: ShrinkSummary,
}

impl Shrunk {
    /// The lines the counterexample's file opens with, after its class.
    pub fn header(&self) -> Vec<String> {
        let s = &self.summary;
        let mut lines = vec![format!(
            "# shrunk: {} of at most {MAX_CANDIDATES} candidates judged, each kept only while it \
             broke the same promises in the same class, inside the theorem's conditions",
            s.candidates
        )];
        if s.steps.is_empty() {
            lines.push(
                "# shrunk: nothing (no simpler candidate was still such a counterexample)".into(),
            );
        }
        lines.extend(s.steps.iter().map(|step| format!("# shrunk: {step}")));
        lines
    }
}

/// Shrinks `found` (of system `system` of the campaign `seed`), judging candidates under
/// `constants`.
pub fn shrink(found: Counterexample, constants: Constants, (seed, system): (u64, u64)) -> Shrunk {
    let original_horizon = found.scenario.horizon;
    let original_dim = found.scenario.plant.dim();
    let mut s = Shrinker {
        current: found,
        constants,
        seed,
        system,
        tried: 0,
        steps: Vec::new(),
    };
    s.work_on_a_prefix();
    s.lower_dimension(original_dim);
    s.constant_c();
    for group in PLANT_GROUPS.into_iter().chain(PARAMETER_GROUPS) {
        if group == Group::X0 {
            s.x0_on_an_axis();
        }
        s.round(group);
    }
    let cut = s.cut_horizon();
    let horizon = s.current.scenario.horizon;
    if horizon < original_horizon {
        let why = if cut {
            "just past the break, which it still shows"
        } else {
            "twice the break"
        };
        s.steps
            .push(format!("horizon {original_horizon} -> {horizon} ({why})"));
    }
    Shrunk {
        summary: ShrinkSummary {
            dim: s.current.scenario.plant.dim(),
            broken: s.current.broken.clone(),
            steps: s.steps,
            candidates: s.tried,
        },
        counterexample: s.current,
    }
}

struct Shrinker {
    current: Counterexample,
    constants: Constants,
    seed: u64,
    system: u64,
    tried: usize,
    steps: Vec<String>,
}

impl Shrinker {
    /// Candidates left for the steps before the horizon's cut.
    fn budget_left(&self) -> bool {
        self.tried + 1 < MAX_CANDIDATES
    }

    /// Judges `candidate` and keeps it when it is still a counterexample of the same kind.
    fn try_keep(&mut self, candidate: Option<Scenario>) -> bool {
        if self.tried >= MAX_CANDIDATES {
            return false;
        }
        // A candidate the certifier refused counts: it cost a certification.
        let Some(candidate) = candidate else {
            self.tried += 1;
            return false;
        };
        if candidate == self.current.scenario {
            return false;
        }
        self.tried += 1;
        let mut rng =
            SplitMix64::for_system(self.seed, self.system, trigger_stream(candidate.trigger));
        match judge(candidate, &self.current, self.constants, &mut rng) {
            Some(kept) => {
                self.current = kept;
                true
            }
            None => false,
        }
    }

    /// A counterexample of promises that a prefix of the run shows (the envelope, the gaps) is
    /// shrunk over twice its latest break rather than the whole horizon: the loop's steps do not
    /// depend on the horizon before it, so the prefix is the same run, and cheaper. The horizon's
    /// own cut comes last.
    fn work_on_a_prefix(&mut self) {
        if let Some(latest) = prefix_break(&self.current.broken) {
            let horizon = 2.0 * latest + 1e-6;
            if horizon < self.current.scenario.horizon {
                self.try_keep(Some(Scenario {
                    horizon,
                    ..self.current.scenario.clone()
                }));
            }
        }
    }

    /// The smallest dimension that still breaks: the leading blocks of `A`, `B`, `C(t)`, or the
    /// first components of `f` and `g` with the dropped variables set to 0; `x0`'s first
    /// components scaled to the norm `x0` had; then, for a linear plant, any one coordinate at a
    /// time ([`Self::drop_coordinates`]).
    fn lower_dimension(&mut self, original: usize) {
        for k in 1..self.current.scenario.plant.dim() {
            if !self.budget_left() {
                return;
            }
            let candidate = lower(&self.current.scenario, k);
            if self.try_keep(candidate) {
                let first = if k == 1 {
                    "first component".to_string()
                } else {
                    format!("first {k} components")
                };
                let dropped = if k + 1 == original {
                    format!("x{original}")
                } else {
                    format!("x{} to x{original}", k + 1)
                };
                let how = match self.current.scenario.plant {
                    PlantSpec::Formula(_) => format!("f's and g's {first}, {dropped} set to 0"),
                    _ => format!("the leading {k}x{k} blocks of A, B and C(t)"),
                };
                self.steps.push(format!(
                    "dim {original} -> {k} ({how}; x0's {first}, scaled to x0's norm)"
                ));
                break;
            }
        }
        self.drop_coordinates();
    }

    /// A linear plant's coordinates dropped one at a time, any of them (the leading blocks are
    /// only some of the principal ones), the last first, while a smaller one still breaks.
    fn drop_coordinates(&mut self) {
        // The leading blocks nest: without its last coordinate, the plant is one tried already.
        let mut last_tried = true;
        'smaller: while let PlantSpec::Linear(l) = &self.current.scenario.plant {
            let n = l.dim;
            let untried = if last_tried { n.saturating_sub(1) } else { n };
            for j in (0..untried).rev().filter(|_| n > 1) {
                if !self.budget_left() {
                    return;
                }
                if self.try_keep(without_coordinate(&self.current.scenario, j)) {
                    self.steps.push(format!(
                        "dim {n} -> {} (coordinate {} dropped: its row and column of A, B and \
                         C(t), its component of x0, x0 scaled to its norm)",
                        n - 1,
                        j + 1
                    ));
                    last_tried = false;
                    continue 'smaller;
                }
            }
            return;
        }
    }

    /// `C(t)` without its sinusoids, all at once, else one entry's at a time.
    fn constant_c(&mut self) {
        let PlantSpec::Linear(l) = &self.current.scenario.plant else {
            return;
        };
        let varying: Vec<usize> = (0..l.c.len())
            .filter(|&k| l.c[k].amplitude != 0.0)
            .collect();
        if varying.is_empty() {
            return;
        }
        let n = l.dim;
        if self.try_keep(without_sinusoids(&self.current.scenario, &varying)) {
            self.steps.push(format!(
                "C(t) constant ({} sinusoid{} dropped)",
                varying.len(),
                if varying.len() == 1 { "" } else { "s" }
            ));
            return;
        }
        if varying.len() == 1 {
            return;
        }
        for k in varying {
            if !self.budget_left() {
                return;
            }
            if self.try_keep(without_sinusoids(&self.current.scenario, &[k])) {
                self.steps.push(format!(
                    "C(t): the sinusoid of entry ({}, {}) dropped",
                    k / n + 1,
                    k % n + 1
                ));
            }
        }
    }

    /// The numbers of `group` rounded, all at once to 1, 2, then 3 significant digits (the first
    /// kept ends it), else each number alone the same way.
    fn round(&mut self, group: Group) {
        let before = group.numbers(&self.current.scenario);
        if before.is_empty() {
            return;
        }
        for digits in DIGITS {
            if !self.budget_left() {
                return;
            }
            let rounded: Vec<f64> = before.iter().map(|&v| significant(v, digits)).collect();
            if self.try_numbers(group, &rounded) {
                let step = if before.len() == 1 {
                    group.changed(0, &self.current.scenario, before[0], rounded[0])
                } else {
                    format!(
                        "{} to {digits} significant digit{}",
                        group.name(),
                        if digits == 1 { "" } else { "s" }
                    )
                };
                self.steps.push(step);
                return;
            }
            if before.len() == 1 && self.try_toward_zero(group, 0, digits) {
                return;
            }
        }
        if before.len() == 1 {
            return;
        }
        let steps_before = self.steps.len();
        for k in 0..before.len() {
            for digits in DIGITS {
                if !self.budget_left() {
                    return;
                }
                let mut numbers = group.numbers(&self.current.scenario);
                let was = numbers[k];
                numbers[k] = significant(was, digits);
                if self.try_numbers(group, &numbers) {
                    let step = group.changed(k, &self.current.scenario, was, numbers[k]);
                    self.steps.push(step);
                    break;
                }
                if self.try_toward_zero(group, k, digits) {
                    break;
                }
            }
        }
        // Many numbers kept one by one make one step; the file shows them.
        let kept = self.steps.len() - steps_before;
        if kept > 3 {
            self.steps.truncate(steps_before);
            self.steps.push(format!(
                "{}: {kept} of {} numbers rounded one by one to 1 to 3 significant digits",
                group.name(),
                before.len()
            ));
        }
    }

    /// Number `k` of `group` rounded toward 0 (so that a delay or a state near its bound stays
    /// inside it), when that differs from rounding to the nearest.
    fn try_toward_zero(&mut self, group: Group, k: usize, digits: usize) -> bool {
        let mut numbers = group.numbers(&self.current.scenario);
        let was = numbers[k];
        let truncated = toward_zero(was, digits);
        if truncated == significant(was, digits) || !self.budget_left() {
            return false;
        }
        numbers[k] = truncated;
        if !self.try_numbers(group, &numbers) {
            return false;
        }
        let step = group.changed(k, &self.current.scenario, was, truncated);
        self.steps.push(step);
        true
    }

    fn try_numbers(&mut self, group: Group, numbers: &[f64]) -> bool {
        if numbers == group.numbers(&self.current.scenario) || !self.budget_left() {
            return false;
        }
        let candidate = group.with_numbers(&self.current.scenario, numbers);
        self.try_keep(candidate)
    }

    /// `x0` moved onto the axis of its largest component, its norm kept.
    fn x0_on_an_axis(&mut self) {
        let x0 = &self.current.scenario.x0;
        let norm = euclidean(x0);
        let Some(axis) = (0..x0.len()).max_by(|&i, &j| x0[i].abs().total_cmp(&x0[j].abs())) else {
            return;
        };
        if !self.budget_left() || x0.iter().filter(|v| **v != 0.0).count() <= 1 {
            return;
        }
        let mut on_axis = vec![0.0; x0.len()];
        on_axis[axis] = norm.copysign(x0[axis]);
        let candidate = Scenario {
            x0: on_axis,
            ..self.current.scenario.clone()
        };
        if self.try_keep(Some(candidate)) {
            self.steps
                .push(format!("x0 onto axis {} (its norm kept)", axis + 1));
        }
    }

    /// The horizon cut to just past the latest first break, when a prefix shows every promise
    /// broken.
    fn cut_horizon(&mut self) -> bool {
        let Some(latest) = prefix_break(&self.current.broken) else {
            return false;
        };
        let horizon = latest * (1.0 + 1e-6) + 1e-6;
        horizon < self.current.scenario.horizon
            && self.try_keep(Some(Scenario {
                horizon,
                ..self.current.scenario.clone()
            }))
    }
}

/// The latest first break of `broken`, when a prefix of the run shows each of them (the
/// envelope, the inter-event bound; not the convergence, which needs the whole run).
fn prefix_break(broken: &[Broken]) -> Option<f64> {
    let prefix = |b: &Broken| matches!(b.promise, Promise::Envelope | Promise::InterEvent);
    if broken.is_empty() || !broken.iter().all(prefix) {
        return None;
    }
    (broken.iter().map(|b| b.at)).try_fold(0.0f64, |m, at| at.map(|t| m.max(t)))
}

/// `candidate` as a counterexample like `like` (inside the conditions, the same promises broken,
/// the same class), or `None`.
fn judge(
    candidate: Scenario,
    like: &Counterexample,
    constants: Constants,
    rng: &mut SplitMix64,
) -> Option<Counterexample> {
    // The horizon `etic simulate` allows a file (a larger b or smaller a lowers it).
    let readable =
        candidate.horizon <= (candidate.line.a / MIN_LINE_HEIGHT).ln() / candidate.line.b;
    let analysis = constants.analysis(&candidate);
    let inside = readable
        && analysis.l2 < 1.0
        && analysis.admissible
        && (analysis.tau_max).is_some_and(|m| m.is_finite() && candidate.tau < m);
    if !inside {
        return None;
    }
    let (r, recorded) = simulate_without_comparison(&candidate, true);
    if let StopReason::IntegratorFailed { .. } = r.stop {
        return None;
    }
    let broken = promises::broken_promises(&analysis, &r);
    let kinds = |b: &[Broken]| b.iter().map(|b| b.promise).collect::<Vec<_>>();
    if kinds(&broken) != kinds(&like.broken) || FileVerdict::of(&r) != like.file_verdict {
        return None;
    }
    let (class, witness) =
        promises::classify_run(&candidate, &analysis, &broken, &recorded.trajectory, rng);
    (class == like.class).then_some(Counterexample {
        scenario: candidate,
        analysis,
        broken,
        class,
        witness,
        file_verdict: FileVerdict::of(&r),
    })
}

fn euclidean(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// `v` rounded to `digits` significant digits (0 and non-finite values as they are).
fn significant(v: f64, digits: usize) -> f64 {
    if v == 0.0 || !v.is_finite() {
        return v;
    }
    format!("{v:.*e}", digits - 1).parse().unwrap_or(v)
}

/// `v` cut to `digits` significant digits toward 0.
fn toward_zero(v: f64, digits: usize) -> f64 {
    let nearest = significant(v, digits);
    if nearest.abs() <= v.abs() {
        return nearest;
    }
    let exponent = v.abs().log10().floor() as i32 - (digits as i32 - 1);
    let unit = 10f64.powi(exponent);
    significant((v / unit).trunc() * unit, digits)
}

/// `s` in dimension `k`: the leading blocks of a linear plant, the first `k` components of a
/// formula plant with the others' variables set to 0 (certified again), `x0`'s first `k`
/// components at `x0`'s norm; `None` where that is not possible.
fn lower(s: &Scenario, k: usize) -> Option<Scenario> {
    let first: Vec<usize> = (0..k).collect();
    let plant = match &s.plant {
        PlantSpec::Linear(l) => PlantSpec::Linear(principal_block(l, &first)),
        PlantSpec::Formula(f) => PlantSpec::Formula(first_components(f, k)?),
        _ => return None,
    };
    Some(Scenario {
        plant,
        x0: x0_restricted(&s.x0, &first),
        ..s.clone()
    })
}

/// A linear `s` without coordinate `j`: row and column `j` of `A`, `B`, `C(t)` and component `j`
/// of `x0` dropped (`x0` at its norm); `None` for another plant.
fn without_coordinate(s: &Scenario, j: usize) -> Option<Scenario> {
    let PlantSpec::Linear(l) = &s.plant else {
        return None;
    };
    let keep: Vec<usize> = (0..l.dim).filter(|&i| i != j).collect();
    Some(Scenario {
        plant: PlantSpec::Linear(principal_block(l, &keep)),
        x0: x0_restricted(&s.x0, &keep),
        ..s.clone()
    })
}

/// The components `keep` of `x0`, scaled to `x0`'s norm (along the first axis when they are 0).
fn x0_restricted(x0: &[f64], keep: &[usize]) -> Vec<f64> {
    let norm = euclidean(x0);
    let kept: Vec<f64> = keep.iter().map(|&i| x0[i]).collect();
    let kept_norm = euclidean(&kept);
    if kept_norm > 0.0 {
        kept.iter().map(|v| v * norm / kept_norm).collect()
    } else {
        let mut e1 = vec![0.0; keep.len()];
        e1[0] = norm;
        e1
    }
}

/// The principal block of rows and columns `keep` of a linear plant.
fn principal_block(l: &LinearSpec, keep: &[usize]) -> LinearSpec {
    let (n, k) = (l.dim, keep.len());
    let index = |e: usize| keep[e / k] * n + keep[e % k];
    LinearSpec {
        dim: k,
        a: (0..k * k).map(|e| l.a[index(e)]).collect(),
        b: (0..k * k).map(|e| l.b[index(e)]).collect(),
        saturation: l.saturation,
        c: (0..k * k).map(|e| l.c[index(e)]).collect(),
    }
}

fn without_sinusoids(s: &Scenario, entries: &[usize]) -> Option<Scenario> {
    let PlantSpec::Linear(l) = &s.plant else {
        return None;
    };
    let mut l = l.clone();
    for &k in entries {
        l.c[k] = GainEntry {
            value: l.c[k].value,
            amplitude: 0.0,
            omega: 0.0,
            phase: 0.0,
        };
    }
    Some(Scenario {
        plant: PlantSpec::Linear(l),
        ..s.clone()
    })
}

/// A component of a formula plant as the campaign draws it ([`draw`]): a sum of
/// `coefficient*monomial` terms.
type Terms = Vec<(f64, String)>;

/// The terms of `formula`, written as [`draw`] writes them; `None` for any other formula (a
/// user's), which the shrinker then leaves as it is.
fn terms(formula: &str) -> Option<Terms> {
    let mut out = Vec::new();
    let mut sign = 1.0;
    for (k, token) in formula.split(' ').enumerate() {
        if k % 2 == 1 {
            sign = match token {
                "+" => 1.0,
                "-" => -1.0,
                _ => return None,
            };
            continue;
        }
        let (c, monomial) = token.split_once('*')?;
        let c: f64 = c.parse().ok()?;
        variables(monomial)?;
        out.push((sign * c, monomial.to_string()));
    }
    Some(out)
}

/// The variables (1-based) of one of the campaign's monomials (`x1`, `x1*x2`, `x1^3`,
/// `sat(x1)`, `sin(x1)`, `tanh(x1)`), each a product of functions of one variable that vanish at
/// 0, so the monomial is 0 when any of its variables is: `None` for another form.
fn variables(monomial: &str) -> Option<Vec<usize>> {
    let variable = |s: &str| {
        (s.strip_prefix('x')?.parse::<usize>().ok()).filter(|&j| j >= 1 && !s.starts_with("x0"))
    };
    let inner = ["sat(", "sin(", "tanh("]
        .iter()
        .find_map(|f| monomial.strip_prefix(f))
        .and_then(|rest| rest.strip_suffix(')'));
    if let Some(inner) = inner {
        return Some(vec![variable(inner)?]);
    }
    if let Some((base, power)) = monomial.split_once('^') {
        power.parse::<u32>().ok().filter(|&p| p >= 1)?;
        return Some(vec![variable(base)?]);
    }
    monomial.split('*').map(variable).collect()
}

/// The terms of `formula` without those of a variable past `k`.
fn restricted(formula: &str, k: usize) -> Option<Terms> {
    let kept = terms(formula)?
        .into_iter()
        .filter(|(_, m)| variables(m).is_some_and(|v| v.iter().all(|&j| j <= k)))
        .collect();
    Some(kept)
}

/// The formula plant's first `k` components with the variables past `k` set to 0, certified as
/// the campaign certifies a drawn one; `None` when its formulas are not the campaign's or the
/// certifier refuses the result.
fn first_components(f: &FormulaSpec, k: usize) -> Option<FormulaSpec> {
    let restrict = |formulas: &[String]| -> Option<Vec<String>> {
        (formulas[..k].iter())
            .map(|c| restricted(c, k).map(|t| draw::sum_of(&t)))
            .collect()
    };
    let (fs, gs) = (restrict(f.f())?, restrict(f.g())?);
    FormulaSpec::new(&fs, &gs, f.radius(), f.horizon()).ok()
}

/// Numbers of a scenario the shrinker rounds, group by group.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Group {
    A,
    B,
    CValue,
    CSinusoid,
    FCoefficient,
    GCoefficient,
    Radius,
    LineA,
    LineB,
    Tau,
    Delta,
    X0,
}

/// The plant's groups, rounded first.
const PLANT_GROUPS: [Group; 7] = [
    Group::A,
    Group::B,
    Group::CValue,
    Group::CSinusoid,
    Group::FCoefficient,
    Group::GCoefficient,
    Group::Radius,
];

/// The trigger's and the initial state's, rounded after the plant's.
const PARAMETER_GROUPS: [Group; 5] = [
    Group::LineA,
    Group::LineB,
    Group::Tau,
    Group::Delta,
    Group::X0,
];

impl Group {
    fn name(self) -> &'static str {
        match self {
            Self::A => "A",
            Self::B => "B",
            Self::CValue => "C(t)'s constant part",
            Self::CSinusoid => "C(t)'s sinusoids (amplitude, omega, phase)",
            Self::FCoefficient => "f's coefficients",
            Self::GCoefficient => "g's coefficients",
            Self::Radius => "R",
            Self::LineA => "a",
            Self::LineB => "b",
            Self::Tau => "tau",
            Self::Delta => "delta",
            Self::X0 => "x0",
        }
    }

    /// The step that changed number `k` of the group from `was` to `now`.
    fn changed(self, k: usize, s: &Scenario, was: f64, now: f64) -> String {
        let note = if self == Self::LineA {
            " (x0 scaled with it)"
        } else {
            ""
        };
        format!("{} {was} -> {now}{note}", self.element(s, k))
    }

    /// The name of number `k` of the group.
    fn element(self, s: &Scenario, k: usize) -> String {
        let n = s.plant.dim();
        match self {
            Self::A | Self::B | Self::CValue => {
                let m = match self {
                    Self::A => "A",
                    Self::B => "B",
                    _ => "C",
                };
                format!("{m}({}, {})", k / n + 1, k % n + 1)
            }
            Self::X0 => format!("x0({})", k + 1),
            Self::CSinusoid => {
                let part = ["amplitude", "omega", "phase"][k % 3];
                format!("the {part} of C(t)'s sinusoid {}", k / 3 + 1)
            }
            Self::FCoefficient | Self::GCoefficient => {
                format!("{} coefficient {}", &self.name()[..1], k + 1)
            }
            _ => self.name().to_string(),
        }
    }

    fn numbers(self, s: &Scenario) -> Vec<f64> {
        match (self, &s.plant) {
            (Self::A, PlantSpec::Linear(l)) => l.a.clone(),
            (Self::B, PlantSpec::Linear(l)) => l.b.clone(),
            (Self::CValue, PlantSpec::Linear(l)) => l.c.iter().map(|e| e.value).collect(),
            (Self::CSinusoid, PlantSpec::Linear(l)) => (l.c.iter())
                .filter(|e| e.amplitude != 0.0)
                .flat_map(|e| [e.amplitude, e.omega, e.phase])
                .collect(),
            (Self::FCoefficient, PlantSpec::Formula(f)) => coefficients(f.f()),
            (Self::GCoefficient, PlantSpec::Formula(f)) => coefficients(f.g()),
            (Self::Radius, PlantSpec::Formula(f)) if f.radius().is_finite() => vec![f.radius()],
            (Self::LineA, _) => vec![s.line.a],
            (Self::LineB, _) => vec![s.line.b],
            (Self::Tau, _) => vec![s.tau],
            (Self::Delta, _) => s.delta.into_iter().collect(),
            (Self::X0, _) => s.x0.clone(),
            _ => Vec::new(),
        }
    }

    /// `s` with the group's numbers replaced by `v` (a formula plant certified again); `None`
    /// where the certifier refuses it.
    fn with_numbers(self, s: &Scenario, v: &[f64]) -> Option<Scenario> {
        let mut out = s.clone();
        match (self, &mut out.plant) {
            (Self::A, PlantSpec::Linear(l)) => l.a = v.to_vec(),
            (Self::B, PlantSpec::Linear(l)) => l.b = v.to_vec(),
            (Self::CValue, PlantSpec::Linear(l)) => {
                (l.c.iter_mut()).zip(v).for_each(|(e, &x)| e.value = x);
            }
            (Self::CSinusoid, PlantSpec::Linear(l)) => {
                let varying = l.c.iter_mut().filter(|e| e.amplitude != 0.0);
                for (e, x) in varying.zip(v.chunks(3)) {
                    (e.amplitude, e.omega, e.phase) = (x[0], x[1], x[2]);
                }
            }
            (Self::FCoefficient | Self::GCoefficient | Self::Radius, PlantSpec::Formula(f)) => {
                let (mut fs, mut gs, mut radius) = (f.f().to_vec(), f.g().to_vec(), f.radius());
                match self {
                    Self::FCoefficient => fs = with_coefficients(&fs, v)?,
                    Self::GCoefficient => gs = with_coefficients(&gs, v)?,
                    _ => radius = v[0],
                }
                let horizon = f.horizon();
                *f = FormulaSpec::new(&fs, &gs, radius, horizon).ok()?;
            }
            (Self::LineA, _) => {
                let k = v[0] / s.line.a;
                out.line.a = v[0];
                out.x0.iter_mut().for_each(|x| *x *= k);
            }
            (Self::LineB, _) => out.line.b = v[0],
            (Self::Tau, _) => out.tau = v[0],
            (Self::Delta, _) => out.delta = v.first().copied(),
            (Self::X0, _) => out.x0 = v.to_vec(),
            _ => return None,
        }
        Some(out)
    }
}

/// The coefficients of the terms of every component, in order (none for a formula that is not
/// the campaign's).
fn coefficients(formulas: &[String]) -> Vec<f64> {
    let all: Option<Vec<Terms>> = formulas.iter().map(|c| terms(c)).collect();
    all.map_or_else(Vec::new, |all| {
        all.into_iter().flatten().map(|(c, _)| c).collect()
    })
}

fn with_coefficients(formulas: &[String], v: &[f64]) -> Option<Vec<String>> {
    let mut next = v.iter();
    formulas
        .iter()
        .map(|c| {
            let t: Option<Terms> = terms(c)?
                .into_iter()
                .map(|(_, m)| next.next().map(|&c| (c, m)))
                .collect();
            t.map(|t| draw::sum_of(&t))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_round_to_significant_digits_and_toward_zero() {
        assert_eq!(significant(0.43217, 1), 0.4);
        assert_eq!(significant(-1.2561, 2), -1.3);
        assert_eq!(significant(0.0, 1), 0.0);
        assert_eq!(toward_zero(0.999, 1), 0.9);
        assert_eq!(toward_zero(-0.18961, 2), -0.18);
        assert_eq!(toward_zero(0.12, 1), 0.1);
    }

    #[test]
    fn dropped_variables_take_their_terms_with_them() {
        let f = "0.5*x1 - 0.25*x2 + 0.1*x2*x3 - 0.3*x3^3 + 0.2*sat(x3)";
        assert_eq!(
            restricted(f, 2).map(|t| draw::sum_of(&t)).as_deref(),
            Some("0.5*x1 - 0.25*x2")
        );
        assert_eq!(coefficients(&[f.to_string()]), [0.5, -0.25, 0.1, -0.3, 0.2]);
        let rounded = with_coefficients(&["-1.234*x1 + 0.5*tanh(x1)".into()], &[-1.0, 0.5]);
        assert_eq!(rounded.unwrap(), ["-1*x1 + 0.5*tanh(x1)"]);
        // A formula the campaign did not write is left alone.
        assert_eq!(terms("x1*exp(x2)"), None);
        assert_eq!(terms("0.5*x1 * x2"), None);
    }

    #[test]
    fn a_formula_plant_loses_its_last_components_and_is_certified_again() {
        let f = ["-1*x1 + 0.5*x2", "0.3*x1*x2 - 2*x2"];
        let g = ["-0.5*x1", "-0.5*x2 + 0.1*x1^2"];
        let spec = FormulaSpec::new(&f, &g, 1.0, 10.0).unwrap();
        let one = first_components(&spec, 1).unwrap();
        assert_eq!(
            (one.f(), one.g()),
            (&["-1*x1".to_string()][..], &["-0.5*x1".to_string()][..])
        );
        assert_eq!((one.radius(), one.horizon()), (1.0, 10.0));
        let c = one.constants();
        assert!(
            (1.0..1.01).contains(&c.l1) && (0.5..0.51).contains(&c.l2),
            "{c:?}"
        );
    }

    #[test]
    fn principal_blocks_of_a_linear_plant() {
        let entry = |value| GainEntry {
            value,
            amplitude: 0.0,
            omega: 0.0,
            phase: 0.0,
        };
        let l = LinearSpec {
            dim: 3,
            a: (1..=9).map(f64::from).collect(),
            b: (11..=19).map(f64::from).collect(),
            saturation: true,
            c: (21..=29).map(|v| entry(f64::from(v))).collect(),
        };
        let two = principal_block(&l, &[0, 1]);
        assert_eq!(
            (two.a, two.b),
            (vec![1.0, 2.0, 4.0, 5.0], vec![11.0, 12.0, 14.0, 15.0])
        );
        assert_eq!(two.c[3].value, 25.0);
        let outer = principal_block(&l, &[0, 2]);
        assert_eq!(outer.a, [1.0, 3.0, 7.0, 9.0]);
        assert_eq!(x0_restricted(&[3.0, 4.0, 0.0], &[1, 2]), [5.0, 0.0]);
        assert_eq!(x0_restricted(&[3.0, 0.0, 0.0], &[1, 2]), [3.0, 0.0]);
    }
}

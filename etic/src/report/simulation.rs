//! The reports of `etic bounds` and `etic simulate`: the JSON documents (field names are a stable
//! interface) and the short human summaries.

use crate::closed_loop::simulate::{
    run_loop, EnvelopePeak, EventRecord, LoopConfig, LoopOutcome, StopReason,
};
use crate::report::certificate::{CertificateReport, WeightReport};
use etic_model::certified_linear;
use etic_model::decay::{DecayRate, DecayVerdict};
use etic_model::plants::{ConstantSet, LinearSpec, PlantSpec};
use etic_model::short_number::{short, SIGNIFICANT_DIGITS};
use etic_model::theory::{Analysis, TriggerKind};
use etic_model::PlantConstants;
use etic_spec::faults::{FaultPlan, FaultRecord};
use etic_spec::scenario::Scenario;
use serde::Serialize;
use std::fmt::Write as _;

/// Gaps between events may fall short of the bound by this much (relative) before the run counts as
/// not Zeno-free: grid times and event times carry rounding in their last bits.
pub(crate) const GAP_TOLERANCE: f64 = 1e-9;

/// The scenario's parameters as reported: the run spec's `[trigger]` and `[simulation]` tables.
pub use etic_spec::run_spec::Params;

/// The report of `etic bounds`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BoundsReport {
    /// Trigger name.
    pub trigger: &'static str,
    /// Plant name.
    pub plant: &'static str,
    /// The parameters.
    pub params: Params,
    /// Constants and conditions.
    pub bounds: Analysis,
    /// Both sets of constants and which one the theorems use.
    pub constants: ConstantSets,
    /// For a plant written as formulas, the built-in linear family and the paper's example: each
    /// constant's certified interval, witness and cost.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub certificate: Option<CertificateReport>,
}

/// The two sets of constants of a plant: etic's certified ones and the paper's closed forms.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConstantSets {
    /// The set the theorems use: `certified` (default) or `paper` (`--constants paper`).
    pub used: &'static str,
    /// etic's certified upper bounds.
    pub certified: ConstantSetReport,
    /// The paper's closed forms (`null` for a formula plant, which has none). For the cubic and
    /// power-impulse examples they are the certified ones: the closed forms are exact.
    pub paper: Option<ConstantSetReport>,
}

/// One set of constants, and the delay bound it gives.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ConstantSetReport {
    /// `L1`.
    #[serde(rename = "L1")]
    pub l1: f64,
    /// `mu`.
    pub mu: f64,
    /// `L2`.
    #[serde(rename = "L2")]
    pub l2: f64,
    /// `tau_max` of the scenario's trigger with these constants (`null` if none is admissible).
    pub tau_max: Option<f64>,
}

impl ConstantSetReport {
    fn of(s: &Scenario, c: PlantConstants) -> Self {
        Self {
            l1: c.l1,
            mu: c.mu,
            l2: c.l2,
            tau_max: etic_model::theory::analyse(&c, &s.run_parameters()).tau_max,
        }
    }
}

impl ConstantSets {
    /// Both sets of `s`'s plant.
    pub fn of(s: &Scenario) -> Self {
        Self {
            used: s.constants.as_str(),
            certified: ConstantSetReport::of(s, s.plant.constants()),
            paper: s
                .plant
                .paper_constants()
                .map(|c| ConstantSetReport::of(s, c)),
        }
    }
}

/// The certificate of `s`'s plant, for the plants etic certifies.
fn certificate_of(s: &Scenario) -> Option<CertificateReport> {
    let spec = match &s.plant {
        PlantSpec::Formula(spec) => return Some(CertificateReport::of(spec)),
        PlantSpec::Paper => LinearSpec::paper(),
        PlantSpec::Linear(spec) => spec.clone(),
        PlantSpec::Cubic { .. } | PlantSpec::PowerImpulse { .. } => return None,
    };
    let c = certified_linear::certificate(&spec, s.horizon).ok()?;
    Some(CertificateReport::of_hull(
        &c,
        s.plant_constants(),
        s.constants == ConstantSet::Certified,
        s.horizon,
    ))
}

/// Builds the bounds report of a scenario.
pub fn bounds_report(s: &Scenario) -> BoundsReport {
    BoundsReport {
        trigger: s.trigger.as_str(),
        plant: s.plant.name(),
        params: Params::of(s),
        bounds: s.analysis(),
        constants: ConstantSets::of(s),
        certificate: certificate_of(s),
    }
}

/// The time-triggered loop run over the same horizon and delay, for the paper's comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimeTriggeredComparison {
    /// Its period, `T*` at this delay.
    pub period: f64,
    /// Impulses its schedule fires over the horizon (`t_k = k T*`, `t_k + tau <= horizon`): the
    /// count the paper's comparison is about.
    pub scheduled_impulses: u64,
    /// Impulses the simulated time-triggered loop actually applied before it stopped.
    pub impulses: u64,
    /// Model time the simulated loop reached.
    pub final_time: f64,
    /// `V` at the end.
    pub final_norm: f64,
    /// Whether it reached the horizon with `V` peaking lower in the second half than in the first.
    pub stable: bool,
}

/// Event-triggered against time-triggered impulse counts.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    /// Impulses of this run.
    pub event_triggered_impulses: u64,
    /// The time-triggered loop at `T*`.
    pub time_triggered: TimeTriggeredComparison,
}

/// Work counters of the run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stats {
    /// Accepted integrator steps.
    pub steps: u64,
    /// Rejected integrator steps.
    pub rejected: u64,
    /// Evaluations of `f`.
    pub f_evals: u64,
    /// State samples the trigger examined.
    pub trigger_samples: u64,
    /// Most snapshots pending in the actuator at once.
    pub max_pending: usize,
    /// Impulses the trigger gave up on (none within twice the admissible delay of its event).
    pub missed_impulses: u64,
}

/// The faults of a run: what was asked for and what was done.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultReport {
    /// The plan, per channel (`null` for a channel without faults).
    pub plan: FaultPlan,
    /// Every fault injected, in order.
    pub log: Vec<FaultRecord>,
    /// Across hosts, the channels whose faults the bridge of the sending host injected on the
    /// network hop (those that cross; the others' were the sending role's). Left out when none.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub on_network_hop: Vec<etic_spec::faults::Channel>,
}

/// Did the theorem's guarantee hold?
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Verdict {
    /// Every condition of the theorem holds for the parameters, and every realised delay stayed
    /// below `tau_max`.
    pub admissible: bool,
    /// Impulses whose realised delay reached `tau_max` (only faults make it differ from `tau`),
    /// plus impulses lost (the trigger gave up on them).
    pub violations: u64,
    /// Every gap between events respects the inter-event bound.
    pub zeno_free: bool,
    /// `V(x(t)) < a e^{-bt} * envelope_factor` at every checked point.
    pub envelope_ok: bool,
    /// The run reached the horizon and `V` peaked lower in its second half than in its first.
    pub stable: bool,
    /// What the decay fit of `log V` over the second half says (`decay`): `decays`, `grows`
    /// (also when the run diverged or stopped early), or `undecided` (the horizon is too short
    /// to separate decay from drift).
    pub stability: DecayVerdict,
    /// All of the above but `stability`.
    pub guarantee_held: bool,
}

/// The report of `etic simulate`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimulationReport {
    /// Trigger name.
    pub trigger: &'static str,
    /// Plant name.
    pub plant: &'static str,
    /// The parameters.
    pub params: Params,
    /// Constants and conditions.
    pub bounds: Analysis,
    /// The Lyapunov function `V = sqrt(x' P x)` of a formula plant with a weight (left out for
    /// `V = ||x||`): every `V` of the report is it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lyapunov: Option<WeightReport>,
    /// Every event.
    pub events: Vec<EventRecord>,
    /// Impulses applied.
    pub impulses: u64,
    /// `V` at the end.
    pub final_norm: f64,
    /// Model time reached.
    pub final_time: f64,
    /// Largest `V` over the first and the second half of the horizon.
    pub half_peaks: [f64; 2],
    /// The decay rate of `log V` fitted over the second half, with its uncertainty (the
    /// stability evidence); `null` when the run stopped before the second half began.
    pub decay: Option<DecayRate>,
    /// Smallest gap between events (`null` with fewer than two events).
    pub min_inter_event: Option<f64>,
    /// The envelope check.
    pub envelope: EnvelopePeak,
    /// Against the time-triggered loop (`null` when this run is the time-triggered loop, when
    /// `rho(tau) >= 1` leaves no `T*`, or when `T*` is so short that its schedule exceeds the
    /// most events a run may hold).
    pub comparison: Option<Comparison>,
    /// Work counters.
    pub stats: Stats,
    /// Why the run stopped.
    pub stop: StopReason,
    /// Injected faults (`null` without `--fault`).
    pub faults: Option<FaultReport>,
    /// With `--detection hermite|linear`: how the trigger saw the flow and what it cost against
    /// the exact detection (`null` with the dense output).
    pub detection: Option<DetectionReport>,
    /// The verdict.
    pub verdict: Verdict,
}

/// How the trigger saw the flow when it had only samples, and what that cost.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectionReport {
    /// `hermite` or `linear`.
    pub interpolation: etic_model::Interpolation,
    /// The longest step between samples [model s] (`null`: the integrator's own steps).
    pub sample_interval: Option<f64>,
    /// Event by event, against the dense output.
    #[serde(flatten)]
    pub cost: crate::closed_loop::simulate::DetectionCost,
    /// `max_late / (tau_max - tau)`: the share of the slack late detection used.
    pub slack_used: Option<f64>,
    /// `tau + max_late < tau_max`: every impulse still came within the admissible delay of its
    /// true event (part of the guarantee).
    pub within_slack: bool,
}

impl SimulationReport {
    /// Exit status by the command-line conventions: 0 when the guarantee held, 1 otherwise.
    pub fn exit_code(&self) -> u8 {
        if self.verdict.guarantee_held {
            0
        } else {
            1
        }
    }
}

/// The loop configuration for a scenario.
pub fn loop_config(s: &Scenario, analysis: &Analysis, record_trajectory: bool) -> LoopConfig {
    LoopConfig {
        trigger: s.trigger,
        line: s.line,
        tau: s.tau,
        delta: s.delta.unwrap_or(0.0),
        period: s.period.unwrap_or(0.0),
        horizon: s.horizon,
        tolerances: s.tolerances,
        method: s.method,
        envelope_factor: analysis.envelope_factor,
        record_trajectory,
        faults: FaultPlan::default(),
        impulse_deadline: etic_trigger::Trigger::default_impulse_deadline(s.tau, analysis.tau_max),
        max_events: crate::closed_loop::simulate::MAX_EVENTS,
        max_trajectory_points: crate::closed_loop::simulate::MAX_TRAJECTORY_POINTS,
        max_steps: u64::MAX,
        sampling: crate::closed_loop::simulate::Sampling::DENSE,
    }
}

/// The paper's comparison: the time-triggered loop at `T*` over the same horizon and delay, counted
/// (its schedule) and simulated. `None` for a time-triggered run, or when `rho(tau) >= 1` leaves no
/// `T*`.
pub fn time_triggered_comparison(
    s: &Scenario,
    analysis: &Analysis,
    event_triggered_impulses: u64,
) -> Option<Comparison> {
    let t_star = analysis.time_triggered.t_star;
    if s.trigger == TriggerKind::Tt || !t_star.is_finite() || t_star <= 0.0 {
        return None;
    }
    // A plant with a huge L1 has a tiny T*: its schedule would be more impulses than a run may
    // hold, so the comparison is left out rather than run out of memory.
    if s.horizon / t_star > etic_spec::scenario::MAX_EVENTS {
        return None;
    }
    let tt_cfg = LoopConfig {
        trigger: TriggerKind::Tt,
        period: t_star,
        ..loop_config(s, analysis, false)
    };
    let tt = etic_model::with_plant!(&s.plant, |plant, N| {
        run_loop::<_, N>(plant, s.x0_state::<N>(), &tt_cfg)
    });
    let scheduled = if s.horizon >= s.tau {
        ((s.horizon - s.tau) / t_star).floor() as u64
    } else {
        0
    };
    Some(Comparison {
        event_triggered_impulses,
        time_triggered: TimeTriggeredComparison {
            period: t_star,
            scheduled_impulses: scheduled,
            impulses: tt.impulses,
            final_time: tt.final_time,
            final_norm: tt.final_norm,
            stable: tt.stable(),
        },
    })
}

/// Runs the scenario in one process and builds its report; also returns the raw outcome (which
/// carries the trajectory when `record_trajectory` is set).
pub fn simulate_scenario(s: &Scenario, record_trajectory: bool) -> (SimulationReport, LoopOutcome) {
    simulate_with_faults(s, record_trajectory, &FaultPlan::default())
}

/// As [`simulate_scenario`], with message faults injected in virtual time.
pub fn simulate_with_faults(
    s: &Scenario,
    record_trajectory: bool,
    faults: &FaultPlan,
) -> (SimulationReport, LoopOutcome) {
    simulate_observed(s, record_trajectory, faults, &mut |_| {})
}

/// As [`simulate_with_faults`], calling `progress` with the model time reached as it goes.
pub fn simulate_observed(
    s: &Scenario,
    record_trajectory: bool,
    faults: &FaultPlan,
    progress: &mut dyn FnMut(f64),
) -> (SimulationReport, LoopOutcome) {
    simulate_scheduled(
        s,
        record_trajectory,
        faults,
        (
            &crate::closed_loop::simulate::DelaySchedule::Nominal,
            crate::closed_loop::simulate::Sampling::DENSE,
        ),
        progress,
    )
}

/// As [`simulate_scenario`], without the paper's comparison (`comparison` is `None`): the
/// time-triggered run at `T*` is a second simulation, as long as the first or, with a short `T*`,
/// far longer, which a check of the event-triggered run's promises (`etic campaign`) does not read.
pub fn simulate_without_comparison(
    s: &Scenario,
    record_trajectory: bool,
) -> (SimulationReport, LoopOutcome) {
    let nominal = (
        &crate::closed_loop::simulate::DelaySchedule::Nominal,
        crate::closed_loop::simulate::Sampling::DENSE,
    );
    simulate_compared(
        s,
        record_trajectory,
        &FaultPlan::default(),
        nominal,
        &mut |_| {},
        false,
    )
}

/// As [`simulate_observed`], each impulse due when `schedule` says (a real run's delays).
pub fn simulate_scheduled(
    s: &Scenario,
    record_trajectory: bool,
    faults: &FaultPlan,
    schedule: (
        &crate::closed_loop::simulate::DelaySchedule,
        crate::closed_loop::simulate::Sampling,
    ),
    progress: &mut dyn FnMut(f64),
) -> (SimulationReport, LoopOutcome) {
    simulate_compared(s, record_trajectory, faults, schedule, progress, true)
}

/// [`simulate_scheduled`], the time-triggered comparison run only when `compare` is set.
fn simulate_compared(
    s: &Scenario,
    record_trajectory: bool,
    faults: &FaultPlan,
    (schedule, sampling): (
        &crate::closed_loop::simulate::DelaySchedule,
        crate::closed_loop::simulate::Sampling,
    ),
    progress: &mut dyn FnMut(f64),
    compare: bool,
) -> (SimulationReport, LoopOutcome) {
    let analysis = s.analysis();
    let cfg = LoopConfig {
        faults: *faults,
        sampling,
        ..loop_config(s, &analysis, record_trajectory)
    };
    let outcome = etic_model::with_plant!(&s.plant, |plant, N| {
        crate::closed_loop::simulate::run_loop_scheduled::<_, N>(
            plant,
            s.x0_state::<N>(),
            &cfg,
            schedule,
            progress,
        )
    });

    let comparison = compare
        .then(|| time_triggered_comparison(s, &analysis, outcome.impulses))
        .flatten();

    let zeno_free = outcome
        .min_inter_event
        .is_none_or(|g| g >= analysis.inter_event_bound * (1.0 - GAP_TOLERANCE))
        && !matches!(outcome.stop, StopReason::Zeno { .. });
    let envelope_ok = outcome.envelope_ok(analysis.envelope_factor);
    let stable = outcome.stable();
    let stability = outcome.stability();
    let violations = outcome
        .events
        .iter()
        .filter_map(|e| e.real_delay)
        .filter(|&d| analysis.tau_max.is_none_or(|m| d >= m))
        .count() as u64;
    // A lost impulse breaks the theorem's premise (every event gets its impulse): it counts too.
    let violations = violations + outcome.missed_impulses;
    let detection = outcome.detection_cost.map(|cost| {
        let slack = analysis.tau_max.map(|m| m - s.tau);
        DetectionReport {
            interpolation: sampling.interpolation,
            sample_interval: sampling.interval.is_finite().then_some(sampling.interval),
            cost,
            slack_used: slack.filter(|&sl| sl > 0.0).map(|sl| cost.max_late / sl),
            within_slack: analysis.tau_max.is_none_or(|m| s.tau + cost.max_late < m),
        }
    });
    let detection_ok = detection.as_ref().is_none_or(|d| d.within_slack);
    let admissible = analysis.admissible && violations == 0 && detection_ok;
    let verdict = Verdict {
        admissible,
        violations,
        zeno_free,
        envelope_ok,
        stable,
        stability,
        guarantee_held: admissible && zeno_free && envelope_ok && stable,
    };
    let report = SimulationReport {
        trigger: s.trigger.as_str(),
        plant: s.plant.name(),
        params: Params::of(s),
        lyapunov: WeightReport::of(&s.plant),
        bounds: analysis,
        events: outcome.events.clone(),
        impulses: outcome.impulses,
        final_norm: outcome.final_norm,
        final_time: outcome.final_time,
        half_peaks: outcome.half_peaks,
        decay: outcome.decay,
        min_inter_event: outcome.min_inter_event,
        envelope: outcome.envelope,
        comparison,
        stats: Stats {
            steps: outcome.integrator.steps,
            rejected: outcome.integrator.rejected,
            f_evals: outcome.integrator.f_evals,
            trigger_samples: outcome.trigger_samples,
            max_pending: outcome.max_pending,
            missed_impulses: outcome.missed_impulses,
        },
        stop: outcome.stop.clone(),
        faults: (!faults.is_empty()).then(|| FaultReport {
            plan: *faults,
            log: outcome.faults.clone(),
            on_network_hop: Vec::new(),
        }),
        detection,
        verdict,
    };
    (report, outcome)
}

pub(crate) fn yes_no(ok: bool, yes: &str, no: &str) -> String {
    if ok {
        yes.to_string()
    } else {
        no.to_string()
    }
}

pub(crate) fn theorem_name(trigger: TriggerKind) -> &'static str {
    match trigger {
        TriggerKind::Etm1 => "Theorem 1",
        TriggerKind::Etm2 => "Theorem 2",
        TriggerKind::Etm3 => "Theorem 2 with Remark 3",
        TriggerKind::Tt => "time-triggered (KZ-EB:2021)",
    }
}

pub(crate) fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "none".to_string(), |v| num(v, 6))
}

/// `v` with `digits` decimals (fewer where it has so many integer digits that it would pass
/// [`SIGNIFICANT_DIGITS`]), or in scientific notation where fixed decimals would print a
/// hundred-digit integer (L1 of a plant with entries of 1e155) or hide a non-zero value as 0
/// (its tau_max of 1e-155).
pub(crate) fn num(v: f64, digits: usize) -> String {
    let tiny = 10f64.powi(2 - digits as i32);
    if v.is_finite() && v != 0.0 && (v.abs() >= 1e9 || v.abs() < tiny) {
        return format!("{v:.digits$e}");
    }
    let integer_digits = if v.is_finite() && v.abs() >= 1.0 {
        v.abs().log10().floor() as usize + 1
    } else {
        1
    };
    let decimals = digits.min(SIGNIFICANT_DIGITS.saturating_sub(integer_digits));
    format!("{v:.decimals$}")
}

/// The human text of `etic bounds`.
pub fn bounds_text(s: &Scenario, r: &BoundsReport) -> String {
    let b = &r.bounds;
    let mut out = String::new();
    let _ = writeln!(out, "etic bounds: {}", Params::of(s).summary());
    if let Some(c) = &r.certificate {
        out.push_str(&c.text());
    }
    out.push_str(&constant_sets_text(&r.constants));
    let _ = writeln!(
        out,
        "  L1 = {}  L2 = {}  mu = {}  R = {}",
        num(b.l1, 10),
        short(b.l2),
        num(b.mu, 10),
        short(b.radius)
    );
    let _ = writeln!(
        out,
        "  rho(tau) = {}  eps1 = {}  eps2 = {}",
        num(b.rho, 10),
        short(b.eps1),
        num(b.eps2, 10)
    );
    let _ = writeln!(
        out,
        "  Gamma = {}  inter-event bound = {}  envelope factor = {}",
        fmt_opt(b.gamma),
        num(b.inter_event_bound, 10),
        num(b.envelope_factor, 6)
    );
    let _ = writeln!(out, "  tau_max = {}", fmt_opt(b.tau_max));
    let tt = &b.time_triggered;
    let _ = writeln!(
        out,
        "  time-triggered at tau = {}: sigma = {}  T* = {}",
        short(tt.tau),
        num(tt.sigma, 10),
        num(tt.t_star, 10)
    );
    let _ = writeln!(out, "  {} conditions:", theorem_name(s.trigger));
    for c in &b.conditions {
        let _ = writeln!(
            out,
            "    [{}] {:<18} {}: {} {} {}  (margin {:+.3e})",
            if c.holds { "ok" } else { "FAIL" },
            c.name,
            c.statement,
            num(c.lhs, 6),
            if c.strict { "<" } else { "<=" },
            num(c.rhs, 6),
            c.margin
        );
    }
    for note in &b.notes {
        let _ = writeln!(out, "  note: {note}");
    }
    let _ = writeln!(
        out,
        "  verdict: {}",
        yes_no(b.admissible, "admissible", "NOT admissible")
    );
    out
}

/// The two sets side by side, for a plant that has two different ones (the built-in linear
/// family and the paper's example); nothing for the others.
fn constant_sets_text(c: &ConstantSets) -> String {
    let Some(paper) = c.paper.as_ref().filter(|p| **p != c.certified) else {
        return String::new();
    };
    let mut out = String::new();
    out.push_str(if c.used == "paper" {
        "  constants (the theorems use the paper's, --constants paper; the certified ones are the default):\n"
    } else {
        "  constants (the theorems use the certified ones; --constants paper for the paper's):\n"
    });
    for (name, set) in [("certified", &c.certified), ("paper", paper)] {
        let _ = writeln!(
            out,
            "    {name:<9}  L1 = {}  mu = {}  L2 = {}  tau_max = {}",
            num(set.l1, 10),
            num(set.mu, 10),
            short(set.l2),
            fmt_opt(set.tau_max)
        );
    }
    out
}

/// The human text of `etic simulate`.
pub fn simulation_text(s: &Scenario, r: &SimulationReport) -> String {
    let b = &r.bounds;
    let v = &r.verdict;
    let mut out = String::new();
    let _ = writeln!(out, "etic simulate: {}", Params::of(s).summary());
    if let Some(w) = &r.lyapunov {
        let _ = writeln!(out, "{}", w.line());
    }
    let _ = writeln!(
        out,
        "  {}: rho = {}, Gamma = {}, tau_max = {}: {}",
        theorem_name(s.trigger),
        num(b.rho, 4),
        fmt_opt(b.gamma),
        fmt_opt(b.tau_max),
        yes_no(v.admissible, "admissible", "NOT admissible")
    );
    for c in b.conditions.iter().filter(|c| !c.holds) {
        let _ = writeln!(
            out,
            "    fails {}: {} ({} vs {})",
            c.name,
            c.statement,
            num(c.lhs, 6),
            num(c.rhs, 6)
        );
    }
    let _ = writeln!(out, "  events {}, impulses {}", r.events.len(), r.impulses);
    if let Some(c) = &r.comparison {
        let tt = &c.time_triggered;
        let _ = writeln!(
            out,
            "  time-triggered at T* = {:.6} schedules {} impulses over the same horizon ({:.1}x more)",
            tt.period,
            tt.scheduled_impulses,
            tt.scheduled_impulses as f64 / (r.impulses.max(1)) as f64
        );
        let _ = writeln!(
            out,
            "    simulated with the same delay it {} ({} impulses applied, V = {:.3e} at t = {:.4})",
            yes_no(tt.stable, "stays stable", "does NOT stay stable"),
            tt.impulses,
            tt.final_norm,
            tt.final_time
        );
    }
    let _ = writeln!(
        out,
        "  min inter-event {} against bound {:.6}: {}",
        fmt_opt(r.min_inter_event),
        b.inter_event_bound,
        yes_no(v.zeno_free, "Zeno-free", "bound VIOLATED")
    );
    let _ = writeln!(
        out,
        "  peak V / line {:.4} at t = {:.4} against envelope factor {:.4}: {}",
        r.envelope.ratio,
        r.envelope.t,
        b.envelope_factor,
        yes_no(v.envelope_ok, "envelope held", "envelope VIOLATED")
    );
    let _ = writeln!(
        out,
        "  final V = {:.6e} at t = {:.4} (line {:.6e}); peak V {:.4e} in the first half, {:.4e} in the second: {}",
        r.final_norm,
        r.final_time,
        s.line.at(r.final_time),
        r.half_peaks[0],
        r.half_peaks[1],
        yes_no(v.stable, "stable", "NOT stable")
    );
    if let Some(d) = &r.detection {
        let _ =
            writeln!(
            out,
            "  detection from samples ({}, {}): {} events checked against the dense output, {} \
             late by up to {:.3e} s ({} of the slack), {} early by up to {:.3e} s, {} spurious; \
             V missed the line by up to {:.2e} of it: {}",
            d.interpolation.as_str(),
            d.sample_interval
                .map_or("the integrator's steps".into(), |i| format!("samples {i} s apart")),
            d.cost.events,
            d.cost.late_events,
            d.cost.max_late,
            d.slack_used.map_or("-".into(), |u| format!("{u:.2e}")),
            d.cost.events - d.cost.late_events - d.cost.spurious_events,
            d.cost.max_early,
            d.cost.spurious_events,
            d.cost.max_line_miss,
            yes_no(d.within_slack, "within the slack", "PAST the slack")
        );
    }
    if r.stop != StopReason::Horizon {
        let _ = writeln!(out, "  stopped early: {}", r.stop);
    }
    for note in &b.notes {
        let _ = writeln!(out, "  note: {note}");
    }
    let _ = writeln!(
        out,
        "  verdict: {}",
        yes_no(v.guarantee_held, "guarantee held", "guarantee NOT held")
    );
    out
}

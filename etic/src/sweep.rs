//! `etic sweep`: one scenario parameter stepped over an even grid, every point simulated in one
//! process (in parallel over the cores), and where the loop stays stable set beside where the
//! theorem's conditions hold.

use crate::closed_loop::simulate::StopReason;
use crate::report::{fmt_opt, theorem_name, Params};
use clap::ValueEnum;
use etic_model::short_number::short;
use etic_model::theory::TriggerKind;
use etic_spec::scenario::{Scenario, ScenarioArgs, ScenarioError};
use serde::Serialize;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;

/// Most points one sweep takes: every point is a whole simulation, and the grid is validated in
/// full before the first one runs.
pub const MAX_STEPS: usize = 10_000;

/// `--param` values: the scenario parameters a sweep can step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SweepParam {
    /// The actuation delay.
    Tau,
    /// The sampling period of etm2 and etm3.
    Delta,
    /// The height of the threshold line.
    A,
    /// The decay rate of the threshold line.
    B,
}

impl SweepParam {
    /// The parameter's name, as in its flag.
    pub fn name(self) -> &'static str {
        match self {
            Self::Tau => "tau",
            Self::Delta => "delta",
            Self::A => "a",
            Self::B => "b",
        }
    }

    /// Its unit, as the scenario flags document it.
    pub fn unit(self) -> &'static str {
        match self {
            Self::Tau | Self::Delta => "model s",
            Self::A => "units of V",
            Self::B => "1/model s",
        }
    }

    /// An axis or column label: name and unit.
    pub fn label(self) -> String {
        format!("{} [{}]", self.name(), self.unit())
    }

    fn set(self, args: &mut ScenarioArgs, value: f64) {
        match self {
            Self::Tau => args.tau = Some(value),
            Self::Delta => args.delta = Some(value),
            Self::A => args.a = Some(value),
            Self::B => args.b = Some(value),
        }
    }
}

/// The sweep flags as typed: which parameter, over which range, in how many points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SweepSpec {
    /// The swept parameter.
    pub param: SweepParam,
    /// First value.
    pub from: f64,
    /// Last value.
    pub to: f64,
    /// Number of points, both ends included.
    pub steps: usize,
}

/// Why a sweep was refused before it ran.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepError {
    /// The scenario flags themselves are invalid.
    #[error(transparent)]
    Base(ScenarioError),
    /// `--from` or `--to` is not a finite number.
    #[error("--{flag} must be a finite number, got {}", short(*.value))]
    NotFinite {
        /// The flag, without dashes.
        flag: &'static str,
        /// The value given.
        value: f64,
    },
    /// `--steps` is out of range.
    #[error("--steps must be between 2 and {MAX_STEPS} (both ends are points), got {steps}")]
    Steps {
        /// The value given.
        steps: usize,
    },
    /// `--from` and `--to` are the same, so there is nothing to sweep.
    #[error("--to must differ from --from, got {} for both", short(*.value))]
    EmptyRange {
        /// The value given for both.
        value: f64,
    },
    /// A value of the grid is not valid for the scenario; `reason` is the scenario's own message.
    #[error("--param {param} at {} (point {index} of {steps}): {reason}", short(*.value))]
    Point {
        /// The swept parameter.
        param: &'static str,
        /// The value at that point.
        value: f64,
        /// 1-based index of the point.
        index: usize,
        /// Points in the sweep.
        steps: usize,
        /// Why the scenario refused it.
        reason: ScenarioError,
    },
}

/// Why a validated sweep did not produce every point.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SweepRunError {
    /// A worker stopped (it panicked) before this point's result came back.
    #[error(
        "the simulation at --param {param} {} did not finish: its worker thread failed",
        short(*.value)
    )]
    PointLost {
        /// The swept parameter.
        param: &'static str,
        /// The value at that point.
        value: f64,
    },
}

/// `steps` evenly spaced values from `from` to `to`, both ends exactly as given.
pub fn grid(from: f64, to: f64, steps: usize) -> Vec<f64> {
    let last = steps.saturating_sub(1).max(1);
    let step = (to - from) / last as f64;
    // Inner values are rounded to a millionth of the step, so they print as the decimals meant
    // (0.275, not 0.27499999999999997) while staying a whole step apart.
    let decimals = (6.0 - step.abs().log10().floor()).clamp(0.0, 300.0) as usize;
    (0..steps)
        .map(|i| match i {
            0 => from,
            i if i == last => to,
            i => {
                let v = from + step * i as f64;
                format!("{v:.decimals$}").parse().unwrap_or(v)
            }
        })
        .collect()
}

/// A validated sweep: the base scenario and one validated scenario per grid value.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPlan {
    /// The flags.
    pub spec: SweepSpec,
    /// The scenario flags as given (the swept parameter is replaced at each point).
    pub base: Scenario,
    /// Each value with its scenario, in grid order.
    pub points: Vec<(f64, Scenario)>,
    /// Whether the time-triggered period is the default `T*`, which follows `tau` and `b`.
    period_is_default: bool,
    /// Message faults injected at every point (virtual time, as in `etic simulate`).
    pub faults: etic_spec::faults::FaultPlan,
}

impl SweepPlan {
    /// Checks the sweep flags, then builds each point's scenario through the scenario's own
    /// validation, so a value it would refuse on the command line is refused here with its words.
    pub fn new(args: &ScenarioArgs, spec: SweepSpec) -> Result<Self, SweepError> {
        if !(2..=MAX_STEPS).contains(&spec.steps) {
            return Err(SweepError::Steps { steps: spec.steps });
        }
        for (flag, value) in [("from", spec.from), ("to", spec.to)] {
            if !value.is_finite() {
                return Err(SweepError::NotFinite { flag, value });
            }
        }
        if spec.from == spec.to {
            return Err(SweepError::EmptyRange { value: spec.from });
        }
        let base = args.validate().map_err(SweepError::Base)?;
        let points = grid(spec.from, spec.to, spec.steps)
            .into_iter()
            .enumerate()
            .map(|(i, value)| {
                let mut point = args.clone();
                spec.param.set(&mut point, value);
                point
                    .validate()
                    .map(|s| (value, s))
                    .map_err(|reason| SweepError::Point {
                        param: spec.param.name(),
                        value,
                        index: i + 1,
                        steps: spec.steps,
                        reason,
                    })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            spec,
            base,
            points,
            period_is_default: args.period.is_none(),
            faults: etic_spec::faults::FaultPlan::default(),
        })
    }

    /// The scenario without the swept parameter, for headings and titles.
    pub fn fixed_text(&self) -> String {
        let s = &self.base;
        let param = self.spec.param;
        let mut parts = vec![s.trigger.as_str().to_string()];
        if param != SweepParam::A {
            parts.push(format!("a = {}", s.line.a));
        }
        if param != SweepParam::B {
            parts.push(format!("b = {}", s.line.b));
        }
        if param != SweepParam::Tau {
            parts.push(format!("tau = {}", s.tau));
        }
        if let Some(d) = s.delta.filter(|_| param != SweepParam::Delta) {
            parts.push(format!("delta = {d}"));
        }
        if let Some(p) = s.period {
            if self.period_is_default {
                parts.push("period = T*".to_string());
            } else {
                parts.push(format!("period = {p}"));
            }
        }
        parts.push(format!("horizon = {}", s.horizon));
        parts.join(", ")
    }
}

/// What one point of the sweep did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepPoint {
    /// The swept parameter's value.
    pub value: f64,
    /// Impulses applied.
    pub impulses: u64,
    /// Smallest gap between events (`null` with fewer than two events).
    pub min_inter_event: Option<f64>,
    /// The theorem's inter-event bound at this point (`Gamma`, with Remarks 2 and 3); negative
    /// where the delay is so long that the theorem promises nothing.
    pub inter_event_bound: f64,
    /// `min_inter_event / inter_event_bound` (`null` without a gap or without a positive bound).
    pub gap_ratio: Option<f64>,
    /// Every gap respected the bound.
    pub zeno_free: bool,
    /// The run reached the horizon with `V` peaking lower in the second half than in the first.
    pub stable: bool,
    /// Every condition of the theorem holds for this point's parameters.
    pub admissible: bool,
    /// The admissible delay for this point's other parameters.
    pub tau_max: Option<f64>,
    /// The verdict of `etic simulate` at this point.
    pub guarantee_held: bool,
    /// `V` at the end.
    pub final_norm: f64,
    /// Model time reached.
    pub final_time: f64,
    /// Why the run stopped.
    pub stop: StopReason,
}

impl SweepPoint {
    fn of(value: f64, r: &crate::report::SimulationReport) -> Self {
        let bound = r.bounds.inter_event_bound;
        Self {
            value,
            impulses: r.impulses,
            min_inter_event: r.min_inter_event,
            inter_event_bound: bound,
            gap_ratio: r
                .min_inter_event
                .filter(|_| bound > 0.0)
                .map(|gap| gap / bound),
            zeno_free: r.verdict.zeno_free,
            stable: r.verdict.stable,
            admissible: r.bounds.admissible,
            tau_max: r.bounds.tau_max,
            guarantee_held: r.verdict.guarantee_held,
            final_norm: r.final_norm,
            final_time: r.final_time,
            stop: r.stop.clone(),
        }
    }
}

/// The theorem's bound on the swept axis.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisBound {
    /// Which bound.
    pub name: &'static str,
    /// The theorem it comes from.
    pub theorem: &'static str,
    /// Its value for the base scenario (`null` when no value of the parameter is admissible).
    pub value: Option<f64>,
}

/// The report of `etic sweep`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SweepReport {
    /// Trigger name.
    pub trigger: &'static str,
    /// The swept parameter.
    pub param: SweepParam,
    /// Its unit.
    pub unit: &'static str,
    /// First value.
    pub from: f64,
    /// Last value.
    pub to: f64,
    /// Number of points.
    pub steps: usize,
    /// The scenario flags as given; the swept parameter is replaced at each point.
    pub base: Params,
    /// The theorem's bound on this axis where it has one: `tau_max` for `tau` (which does not
    /// depend on `tau` itself); `null` for the others, whose points carry `admissible` instead.
    pub theorem_bound: Option<AxisBound>,
    /// The first swept value, in grid order, at which the loop is not stable (`null` if none).
    pub empirical_boundary: Option<f64>,
    /// Every point, in grid order.
    pub points: Vec<SweepPoint>,
}

/// Worker threads for a sweep: one per core.
pub fn default_workers() -> usize {
    std::thread::available_parallelism().map_or(1, std::num::NonZero::get)
}

/// Runs every point of the plan on `workers` threads and reports them in grid order;
/// `on_done(k)` is called on the calling thread after the k-th point finishes.
pub fn run(
    plan: &SweepPlan,
    workers: usize,
    on_done: &mut dyn FnMut(usize),
) -> Result<SweepReport, SweepRunError> {
    let n = plan.points.len();
    let next = AtomicUsize::new(0);
    let mut slots: Vec<Option<SweepPoint>> = vec![None; n];
    std::thread::scope(|scope| {
        let (tx, rx) = mpsc::channel::<(usize, SweepPoint)>();
        let handles: Vec<_> = (0..workers.clamp(1, n.max(1)))
            .map(|_| {
                let tx = tx.clone();
                let next = &next;
                scope.spawn(move || loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some((value, scenario)) = plan.points.get(i) else {
                        break;
                    };
                    let (report, _) =
                        crate::report::simulate_with_faults(scenario, false, &plan.faults);
                    if tx.send((i, SweepPoint::of(*value, &report))).is_err() {
                        break;
                    }
                })
            })
            .collect();
        // The loop below ends once every worker has dropped its sender.
        drop(tx);
        for (done, (i, point)) in rx.iter().enumerate() {
            slots[i] = Some(point);
            on_done(done + 1);
        }
        for handle in handles {
            // A worker that panicked shows up below as a point without a result.
            let _ = handle.join();
        }
    });
    let points = slots
        .into_iter()
        .zip(&plan.points)
        .map(|(slot, (value, _))| {
            slot.ok_or(SweepRunError::PointLost {
                param: plan.spec.param.name(),
                value: *value,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(report_of(plan, points))
}

fn report_of(plan: &SweepPlan, points: Vec<SweepPoint>) -> SweepReport {
    let base = &plan.base;
    let theorem_bound = (plan.spec.param == SweepParam::Tau).then(|| AxisBound {
        name: "tau_max",
        theorem: theorem_name(base.trigger),
        value: base.analysis().tau_max,
    });
    SweepReport {
        trigger: base.trigger.as_str(),
        param: plan.spec.param,
        unit: plan.spec.param.unit(),
        from: plan.spec.from,
        to: plan.spec.to,
        steps: plan.spec.steps,
        base: Params::of(base),
        theorem_bound,
        empirical_boundary: points.iter().find(|p| !p.stable).map(|p| p.value),
        points,
    }
}

fn mark(ok: bool, yes: &'static str, no: &'static str) -> &'static str {
    if ok {
        yes
    } else {
        no
    }
}

/// The human text of `etic sweep`: a heading, one table row per point, the boundaries.
pub fn sweep_text(plan: &SweepPlan, r: &SweepReport) -> String {
    let mut out = String::new();
    write_heading(&mut out, plan, r);
    write_table(&mut out, plan, r);
    write_summary(&mut out, plan, r);
    out
}

/// What is swept and what is fixed, and the theorem's bound on the swept value when it has one.
fn write_heading(out: &mut String, plan: &SweepPlan, r: &SweepReport) {
    let name = plan.spec.param.name();
    let _ = writeln!(
        out,
        "etic sweep: {name} from {} to {} in {} points; {}",
        r.from,
        r.to,
        r.steps,
        plan.fixed_text()
    );
    match &r.theorem_bound {
        Some(b) => {
            let _ = writeln!(
                out,
                "  {}: {} = {} (the guarantee covers {name} below it)",
                b.theorem,
                b.name,
                fmt_opt(b.value)
            );
        }
        None => {
            let _ = writeln!(
                out,
                "  {}: its conditions are checked at each point (column \"theorem\")",
                theorem_name(plan.base.trigger)
            );
        }
    }
}

/// One row per point: the value, the inter-event gap against its bound and the verdicts.
fn write_table(out: &mut String, plan: &SweepPlan, r: &SweepReport) {
    let label = plan.spec.param.label();
    let width = label.len().max(10);
    let _ = writeln!(
        out,
        "  {label:>width$}  impulses   min gap     bound  gap/bound  stable  theorem  guarantee    final V"
    );
    for p in &r.points {
        let ratio = p
            .gap_ratio
            .map_or_else(|| "-".to_string(), |g| format!("{g:.2}"));
        let _ = writeln!(
            out,
            "  {:>width$.6}  {:>8}  {:>8}  {:>8.5}  {:>9}  {:<6}  {:<7}  {:<9}  {:>9.3e}{}",
            p.value,
            p.impulses,
            p.min_inter_event
                .map_or_else(|| "-".to_string(), |g| format!("{g:.5}")),
            p.inter_event_bound,
            ratio,
            mark(p.stable, "yes", "NO"),
            mark(p.admissible, "holds", "fails"),
            mark(p.guarantee_held, "held", "not held"),
            p.final_norm,
            if p.stop == StopReason::Horizon {
                String::new()
            } else {
                format!("  (stopped at t = {:.4})", p.final_time)
            }
        );
    }
}

/// The empirical boundary (the first point not stable), the counts of each verdict, and a note
/// when every point has its own default period.
fn write_summary(out: &mut String, plan: &SweepPlan, r: &SweepReport) {
    let name = plan.spec.param.name();
    let stable = r.points.iter().filter(|p| p.stable).count();
    let admissible = r.points.iter().filter(|p| p.admissible).count();
    let held = r.points.iter().filter(|p| p.guarantee_held).count();
    match r.empirical_boundary {
        Some(v) => {
            let versus = match r.theorem_bound.as_ref().and_then(|b| b.value) {
                Some(m) if m > 0.0 => format!(" ({:.2}x tau_max)", v / m),
                _ => String::new(),
            };
            let _ = writeln!(
                out,
                "  empirical boundary: first not stable at {name} = {v}{versus}"
            );
        }
        None => {
            let _ = writeln!(out, "  empirical boundary: none, stable at every point");
        }
    }
    let _ = writeln!(
        out,
        "  {} points: {stable} stable, {admissible} inside the theorem's conditions, {held} with the guarantee held",
        r.points.len()
    );
    if plan.base.trigger == TriggerKind::Tt && plan.period_is_default {
        let _ = writeln!(
            out,
            "  note: the period is the default T* = ln(1/rho(tau))/(L1 + b) at each point, so each \
             point has its own tau_max (points[].tau_max in --json); the one above is the base \
             scenario's"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::simulate_scenario;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrapper {
        #[command(flatten)]
        scenario: ScenarioArgs,
    }

    fn args(flags: &[&str]) -> ScenarioArgs {
        let mut argv = vec!["etic"];
        argv.extend_from_slice(flags);
        Wrapper::try_parse_from(argv).unwrap().scenario
    }

    fn spec(param: SweepParam, from: f64, to: f64, steps: usize) -> SweepSpec {
        SweepSpec {
            param,
            from,
            to,
            steps,
        }
    }

    #[test]
    fn the_grid_is_even_and_hits_both_ends_exactly() {
        let g = grid(0.01, 0.3, 8);
        assert_eq!(g.len(), 8);
        assert_eq!((g[0], g[7]), (0.01, 0.3));
        let step = (0.3 - 0.01) / 7.0;
        for w in g.windows(2) {
            assert!((w[1] - w[0] - step).abs() < 1e-6 * step, "{g:?}");
        }
        assert_eq!(grid(1.0, -1.0, 3), vec![1.0, 0.0, -1.0]);
        assert_eq!(grid(0.0, 1.0, 2), vec![0.0, 1.0]);
        // Inner values are the decimals a user would write.
        assert_eq!(grid(0.2, 0.4, 3), vec![0.2, 0.3, 0.4]);
        assert_eq!(grid(0.0, 0.6, 25)[11], 0.275);
        assert_eq!(
            grid(0.005, 0.2, 6),
            vec![0.005, 0.044, 0.083, 0.122, 0.161, 0.2]
        );
        // A narrow range keeps its points apart, and odd ends stay as typed.
        let g = grid(1.0, 1.0 + 1e-9, 11);
        assert!(g.windows(2).all(|w| w[1] > w[0]), "{g:?}");
        assert_eq!(grid(0.0123456789, 1.0, 3)[0], 0.0123456789);
    }

    #[test]
    fn each_point_gets_its_value_through_the_scenario_validation() {
        let plan = SweepPlan::new(
            &args(&["--trigger", "etm2"]),
            spec(SweepParam::Delta, 0.01, 0.02, 3),
        )
        .unwrap();
        let deltas: Vec<_> = plan.points.iter().map(|(_, s)| s.delta).collect();
        assert_eq!(deltas, vec![Some(0.01), Some(0.015), Some(0.02)]);
        assert!(plan.points.iter().all(|(_, s)| s.tau == 0.04));
        let plan = SweepPlan::new(&args(&[]), spec(SweepParam::B, 0.1, 0.2, 2)).unwrap();
        assert_eq!(plan.points[1].1.line.b, 0.2);
        assert_eq!(plan.points[1].1.line.a, 0.294);
        assert_eq!(
            plan.fixed_text(),
            "etm1, a = 0.294, tau = 0.05, horizon = 10"
        );
    }

    #[test]
    fn bad_input_is_refused_in_one_line_naming_the_value() {
        let cases: &[(&[&str], SweepSpec, &str)] = &[
            (
                &[],
                spec(SweepParam::Tau, -0.1, 0.3, 5),
                "--param tau at -0.1 (point 1 of 5): --tau must be a non-negative finite number, got -0.1",
            ),
            (
                &[],
                spec(SweepParam::Delta, 0.01, 0.02, 3),
                "--param delta at 0.01 (point 1 of 3): --delta does not apply to --trigger etm1",
            ),
            (
                &[],
                spec(SweepParam::A, 0.3, 0.0, 4),
                "--param a at 0 (point 4 of 4): --a must be a positive finite number, got 0",
            ),
            (
                &[],
                spec(SweepParam::Tau, 0.01, 0.3, 1),
                "--steps must be between 2 and 10000 (both ends are points), got 1",
            ),
            (
                &[],
                spec(SweepParam::Tau, 0.01, 0.3, 100_000),
                "--steps must be between 2",
            ),
            (
                &[],
                spec(SweepParam::Tau, f64::NAN, 0.3, 4),
                "--from must be a finite number, got NaN",
            ),
            (
                &[],
                spec(SweepParam::Tau, 0.0, f64::INFINITY, 4),
                "--to must be a finite number, got inf",
            ),
            (
                &[],
                spec(SweepParam::B, 0.2, 0.2, 4),
                "--to must differ from --from, got 0.2 for both",
            ),
            (
                &["--horizon", "-1"],
                spec(SweepParam::Tau, 0.0, 0.1, 4),
                "--horizon must be a positive finite number, got -1",
            ),
            (
                &["--trigger", "tt"],
                spec(SweepParam::Tau, 0.05, 0.5, 2),
                "--param tau at 0.5 (point 2 of 2): --trigger tt needs --period",
            ),
        ];
        for (flags, spec, expected) in cases {
            let err = SweepPlan::new(&args(flags), *spec).unwrap_err().to_string();
            assert!(err.starts_with(expected), "{flags:?} {spec:?}: {err}");
            assert!(!err.contains('\n'), "{err}");
        }
    }

    #[test]
    fn parallel_results_equal_serial_results_in_order() {
        let plan = SweepPlan::new(
            &args(&["--horizon", "2"]),
            spec(SweepParam::Tau, 0.01, 0.4, 6),
        )
        .unwrap();
        let mut calls = Vec::new();
        let serial = run(&plan, 1, &mut |k| calls.push(k)).unwrap();
        assert_eq!(calls, vec![1, 2, 3, 4, 5, 6]);
        let parallel = run(&plan, 3, &mut |_| {}).unwrap();
        assert_eq!(serial, parallel);
        let values: Vec<f64> = serial.points.iter().map(|p| p.value).collect();
        assert_eq!(values, grid(0.01, 0.4, 6));
        // Each point is exactly what `etic simulate` reports for that scenario.
        for (p, (_, s)) in serial.points.iter().zip(&plan.points) {
            let (r, _) = simulate_scenario(s, false);
            assert_eq!(*p, SweepPoint::of(p.value, &r));
        }
        // More workers than points is fine.
        assert_eq!(run(&plan, 64, &mut |_| {}).unwrap(), serial);
    }

    #[test]
    fn a_tau_sweep_reports_tau_max_and_the_first_unstable_value() {
        let plan = SweepPlan::new(
            &args(&["--horizon", "5"]),
            spec(SweepParam::Tau, 0.01, 0.3, 4),
        )
        .unwrap();
        let r = run(&plan, 2, &mut |_| {}).unwrap();
        let bound = r.theorem_bound.as_ref().unwrap();
        assert_eq!((bound.name, bound.theorem), ("tau_max", "Theorem 1"));
        let tau_max = bound.value.unwrap();
        // The certified constants' bound (the paper's would be 0.0578).
        assert!(tau_max > 0.0715 && tau_max < 0.072, "{tau_max}");
        assert!(r.points[0].stable && r.points[0].admissible && r.points[0].guarantee_held);
        for p in &r.points {
            assert_eq!(p.admissible, p.value < tau_max, "{p:?}");
        }
        assert_eq!(
            r.empirical_boundary,
            r.points.iter().find(|p| !p.stable).map(|p| p.value)
        );
        let text = sweep_text(&plan, &r);
        assert!(text.contains("tau_max = 0.0716"), "{text}");
        assert_eq!(text.lines().count(), 2 + 1 + 4 + 2, "{text}");

        let plan = SweepPlan::new(
            &args(&["--horizon", "1"]),
            spec(SweepParam::A, 0.25, 0.3, 2),
        )
        .unwrap();
        let r = run(&plan, 2, &mut |_| {}).unwrap();
        assert_eq!(r.theorem_bound, None);
        // V(x0) = 0.245 < a at both points.
        assert!(r.points.iter().all(|p| p.admissible), "{:?}", r.points);
    }
}

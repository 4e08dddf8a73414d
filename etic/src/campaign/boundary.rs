//! How conservative the theorem is on one checked row: the empirical boundary, the smallest total
//! delay `tau` at which the decay fit no longer finds the loop converging, found by bisection in
//! virtual time with every other parameter of the row's scenario fixed, over the row's `tau_max`.
//!
//! Each delay is judged by the campaign's decay verdict ([`promises::stability`]: growth over a
//! window of few impulses is undecided) on one run at the longest horizon the campaign's
//! extension reaches ([`promises::judged`]: eight times the base, or where the line reaches its
//! floor), not at the first horizon that finds decay: past the boundary a saturated loop falls
//! from its first overshoot onto a bounded oscillation, and over a short window that fall looks
//! like decay (the paper's example under ETM1 at horizon 10: judged's early verdicts put its
//! boundary about three times too far). Decay also needs the peak of `V` to have come down as
//! the fitted rate says ([`PEAK_FALL`]). The delay is set exactly: the scenario's `tau`, so the
//! trigger's impulse deadline (twice the larger of `tau` and `tau_max`) moves with it and never
//! cuts an impulse short.
//!
//! The lower bracket is the row's own `tau`, where the theorem promised convergence, judged first
//! by the same judge. The upper one is the first of `tau_max`, `2 tau_max`, ...
//! [`CAP_FACTOR`]` tau_max` at which the loop is not found converging; a row converging at all of
//! them is *censored*: its boundary is at least the cap, reported so and not dropped. Then the
//! bracket is halved until it is [`PRECISION`] of its upper end wide.
//!
//! A delay the fit leaves undecided at the longest horizon counts as *not converging*, as in
//! `etic bench faults`: a saturated plant past its boundary settles on a bounded oscillation whose
//! `log V` has no trend, which the fit never calls growth, yet the loop has stopped converging.
//! The points judged undecided are counted in the result, so a reader sees which boundaries rest
//! on them; and a boundary below `tau_max` where no delay below `tau_max` was judged not
//! converging but by undecided verdicts is no finding about the theorem (the fit could not tell,
//! at delays the theorem admits): it is flagged ([`Boundary::undecided_below_tau_max`]) and kept
//! out of the ratios, the text report counting it apart. A judged run also stops at [`STEP_BUDGET`] integrator steps
//! (undecided too): past the boundary a polynomial plant can grow into a region where its flow
//! needs ever smaller steps without yet reaching the divergence limit, and one such run would hold
//! up the whole campaign. For the same reason a row not found converging at its own `tau` (the campaign's run
//! undecided, or the longest horizon's run undecided: an open-loop stable plant whose flow meets
//! the line only late, with too few impulses in the window) gets no boundary, since the bracket
//! has no lower end: the text report counts such rows.

use super::promises;
use super::report::{CampaignReport, Row, Stability, Status};
use crate::closed_loop::simulate::{LoopConfig, LoopOutcome, StopReason};
use etic_model::decay::{DecayVerdict, CONCLUSIVE_CYCLES};
use etic_model::theory::TriggerKind;
use etic_spec::scenario::{Scenario, ScenarioArgs, TriggerArg, MIN_LINE_HEIGHT};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// The largest delay tried, in units of `tau_max`: a row still converging there is censored.
pub const CAP_FACTOR: f64 = 64.0;

/// The bisection stops when the bracket is this share of its upper end wide: the boundary the
/// judge finds moves by about as much with the horizon (the fit's resolution, near a boundary
/// where the rate of `log V` crosses 0), so a finer bracket would measure the fit, not the loop;
/// and each halving costs a whole run.
pub const PRECISION: f64 = 0.02;

/// A converging run's peak of `V` falls from the first half to the second by at least this share
/// (in log) of what the fitted rate says (`e^{rate H/2}` over the half-horizon between them). The
/// decay fit alone, over a bounded oscillation past the boundary, now and then finds a small
/// negative rate whose 95 % interval misses 0 while both halves peak at the same `V` (the paper's
/// example under ETM1 at 8 `tau_max`); a loop that converges comes down as its rate says, however
/// slowly.
pub const PEAK_FALL: f64 = 0.5;

/// The most integrator steps one judged run takes: several times what the costliest converging
/// run of `etic campaign --systems 2000 --seed 1 --boundary` takes, so it stops only runs gone
/// far past the boundary; counted in steps, not seconds, so every machine and shard judges alike.
pub const STEP_BUDGET: u64 = 2_000_000;

/// The empirical boundary of one row.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Boundary {
    /// The smallest total delay found not converging [model s]; for a censored row, the largest
    /// delay tried (`CAP_FACTOR tau_max`), a lower bound.
    pub tau: f64,
    /// The largest delay found converging [model s]: the boundary lies in `(lower, tau]` (for a
    /// censored row, `lower == tau`).
    pub lower: f64,
    /// `tau / tau_max`: above 1 where the theorem is conservative.
    pub ratio: f64,
    /// Every delay tried up to the cap converged: `tau` is a lower bound.
    pub censored: bool,
    /// Delays judged (one run each, at the campaign's longest horizon).
    pub simulations: u32,
    /// How many of those the fit left undecided (counted as not converging), runs stopped at
    /// [`STEP_BUDGET`] included.
    pub undecided: u32,
    /// How many of those stopped at [`STEP_BUDGET`] steps.
    #[serde(default)]
    pub out_of_steps: u32,
    /// `tau` is below the row's `tau_max`, yet no delay below `tau_max` was judged not converging
    /// but by undecided verdicts: the ratio is no finding, and is left out of the spread and the
    /// figure. (Near any boundary the rate of `log V` crosses 0, so the delays closest to it are
    /// often undecided; a boundary below `tau_max` counts once a delay below `tau_max` grew.)
    #[serde(default)]
    pub undecided_below_tau_max: bool,
}

impl Boundary {
    /// The ratio counts: it is not an undecided one below `tau_max`.
    pub fn measured(&self) -> bool {
        !self.undecided_below_tau_max
    }
}

/// The boundary of the scenario `s` (a checked row's) over `tau_max`, or `None` when the loop is
/// not found converging at its own `s.tau` by the same judge (the bracket has no lower end).
pub fn find(s: &Scenario, tau_max: f64) -> Option<Boundary> {
    let longest = ((s.line.a / MIN_LINE_HEIGHT).ln() / s.line.b)
        .min(s.horizon * f64::from(1u32 << promises::MAX_HORIZON_DOUBLINGS));
    let mut judge = Judge {
        s: Scenario {
            horizon: longest.max(s.horizon),
            ..s.clone()
        },
        simulations: 0,
        undecided: 0,
        out_of_steps: 0,
        tau_max,
        grew_below_tau_max: false,
    };
    if !judge.converges_at(s.tau) {
        return None;
    }
    let (mut lower, upper) = bracket(&mut judge, s.tau, tau_max);
    let Some(mut upper) = upper else {
        return Some(judge.result(lower, lower, true));
    };
    while upper - lower > PRECISION * upper {
        let mid = 0.5 * (lower + upper);
        if judge.converges_at(mid) {
            lower = mid;
        } else {
            upper = mid;
        }
    }
    Some(judge.result(upper, lower, false))
}

/// From `tau` (converging), the last of `tau_max`, `2 tau_max`, ... up to the cap that converges
/// and the first that does not (`None`: every one converged).
fn bracket(judge: &mut Judge, tau: f64, tau_max: f64) -> (f64, Option<f64>) {
    let mut lower = tau;
    let mut factor = 1.0;
    while factor <= CAP_FACTOR {
        let at = tau_max * factor;
        if at > lower {
            if !judge.converges_at(at) {
                return (lower, Some(at));
            }
            lower = at;
        }
        factor *= 2.0;
    }
    (lower, None)
}

/// The paper's example (Section V, `etic bench faults`' scenario) under one trigger, its
/// boundary found the same way: one point to set beside the campaign's rows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PaperPoint {
    /// The trigger.
    pub trigger: TriggerKind,
    /// The example's delay [model s].
    pub tau: f64,
    /// Its `tau_max` [model s].
    pub tau_max: f64,
    /// Its boundary.
    pub boundary: Boundary,
}

/// The paper's example under `trigger` at the campaign's base `horizon`, or `None` when the
/// theorem gives it no `tau_max`.
pub fn paper_point(trigger: TriggerKind, horizon: f64) -> Option<PaperPoint> {
    let arg = match trigger {
        TriggerKind::Etm1 => TriggerArg::Etm1,
        TriggerKind::Etm2 => TriggerArg::Etm2,
        TriggerKind::Etm3 => TriggerArg::Etm3,
        TriggerKind::Tt => return None,
    };
    let s = ScenarioArgs {
        trigger: Some(arg),
        horizon: Some(horizon),
        ..ScenarioArgs::default()
    }
    .validate()
    .ok()?;
    let tau_max = s
        .analysis()
        .tau_max
        .filter(|m| m.is_finite() && *m > s.tau)?;
    Some(PaperPoint {
        trigger,
        tau: s.tau,
        tau_max,
        boundary: find(&s, tau_max)?,
    })
}

/// The paper's example under each trigger of a campaign run with `--boundary`, found by the
/// unsharded run and by shard 0 only (a merge takes it from there); empty otherwise.
pub fn paper_example(spec: &super::CampaignSpec) -> Vec<PaperPoint> {
    let d = &spec.definition;
    if !d.boundary || spec.shard.is_some_and(|s| s.index != 0) {
        return Vec::new();
    }
    (d.triggers.iter())
        .filter_map(|&t| paper_point(t, d.horizon))
        .collect()
}

/// A quantile of the ratios: a value, or a censored row's lower bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quantile {
    /// The ratio (for a censored row, the cap).
    pub ratio: f64,
    /// It is a censored row's: the boundary is at least this.
    pub censored: bool,
}

impl std::fmt::Display for Quantile {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.censored {
            write!(f, ">= {}", self.ratio.round())
        } else {
            write!(f, "{:.2}", self.ratio)
        }
    }
}

/// Quartiles and extremes of the ratios of one trigger's rows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// Rows with a boundary.
    pub rows: usize,
    /// Smallest ratio.
    pub min: Quantile,
    /// First quartile.
    pub q1: Quantile,
    /// Median.
    pub median: Quantile,
    /// Third quartile.
    pub q3: Quantile,
    /// Rows censored (their ratio a lower bound, counted at the cap).
    pub censored: usize,
    /// Rows whose ratio is below 1: not converging at a delay the theorem admits.
    pub below_one: usize,
}

/// The spread of the ratios of `trigger`'s rows (`None` when none has a boundary). A censored
/// ratio is a lower bound at the cap, above every decided one, so the quantiles stay right as long
/// as they fall below the censored share.
pub fn spread(r: &CampaignReport, trigger: TriggerKind) -> Option<Spread> {
    let bounds: Vec<&Boundary> = (r.rows.iter())
        .filter(|row| row.trigger == trigger)
        .filter_map(|row| row.boundary.as_ref())
        .filter(|b| b.measured())
        .collect();
    // A censored row's true ratio lies above every decided one: it sorts last.
    let mut ratios: Vec<Quantile> = (bounds.iter())
        .map(|b| Quantile {
            ratio: b.ratio,
            censored: b.censored,
        })
        .collect();
    ratios.sort_by(|x, y| {
        (x.censored, x.ratio)
            .partial_cmp(&(y.censored, y.ratio))
            .unwrap()
    });
    let at = |q: f64| ratios[((ratios.len() - 1) as f64 * q).round() as usize];
    (!ratios.is_empty()).then(|| Spread {
        rows: ratios.len(),
        min: ratios[0],
        q1: at(0.25),
        median: at(0.5),
        q3: at(0.75),
        censored: bounds.iter().filter(|b| b.censored).count(),
        below_one: ratios.iter().filter(|v| v.ratio < 1.0).count(),
    })
}

/// The text report's lines: per trigger the spread of `boundary / tau_max`, then the paper's
/// example measured the same way.
pub fn text(r: &CampaignReport) -> String {
    let mut out = String::new();
    for &trigger in &r.definition.triggers {
        if let Some(line) = trigger_line(r, trigger) {
            let _ = writeln!(out, "  boundary/tau_max {}: {line}", trigger.as_str());
        }
    }
    for p in &r.paper_example {
        let b = &p.boundary;
        let _ = writeln!(
            out,
            "  the paper's example, {}: boundary {:.4} = {:.2}x tau_max {:.4} (tau {}){}",
            p.trigger.as_str(),
            b.tau,
            b.ratio,
            p.tau_max,
            p.tau,
            if b.censored { ", censored" } else { "" }
        );
    }
    out
}

/// The spread of `trigger`'s ratios and what was left out of it (`None` when no row has a
/// boundary and none was left out).
fn trigger_line(r: &CampaignReport, trigger: TriggerKind) -> Option<String> {
    let checked =
        || (r.rows.iter()).filter(|row| row.trigger == trigger && row.status == Status::Checked);
    let unmeasured = checked().filter(|row| row.boundary.is_none()).count();
    let undecided = (checked().filter_map(|row| row.boundary.as_ref()))
        .filter(|b| !b.measured())
        .count();
    let spread = spread(r, trigger);
    let mut line = match spread {
        Some(s) => format!(
            "median {}, quartiles {} to {}, min {}, {} of {} censored at {CAP_FACTOR}x",
            s.median, s.q1, s.q3, s.min, s.censored, s.rows
        ),
        None if undecided > 0 => "no ratio measured".to_string(),
        None => return None,
    };
    let below = spread.map_or(0, |s| s.below_one);
    if below > 0 {
        let _ = write!(
            line,
            ", {below} BELOW 1 (not converging at a delay the theorem admits)"
        );
    }
    if unmeasured > 0 {
        let _ = write!(
            line,
            "; {unmeasured} checked not found converging at their own tau: none"
        );
    }
    if undecided > 0 {
        let _ = write!(
            line,
            "; {undecided} undecided below tau_max (the fit could not tell): no ratio"
        );
    }
    Some(line)
}

/// The boundary of a checked row whose own run the campaign found decaying (`None` for any other,
/// and when [`find`] does not find it converging at its own delay: nothing was promised, or
/// convergence was not shown where it was).
pub fn of_row(row: &Row, s: &Scenario) -> Option<Boundary> {
    let params = row.params.as_ref()?;
    let decays = (row.verdicts.as_ref()).is_some_and(|v| v.stability == Stability::Decays);
    (row.status == Status::Checked && decays)
        .then(|| find(s, params.tau_max))
        .flatten()
}

/// [`promises::stability`] of the loop's outcome: the loop alone is run, without the report's
/// time-triggered comparison (a second run as long, which the verdict does not use).
fn stability(o: &LoopOutcome) -> DecayVerdict {
    let few_cycles = o.decay.is_some_and(|d| d.cycles < CONCLUSIVE_CYCLES);
    match o.stability() {
        DecayVerdict::Grows if o.stop == StopReason::Horizon && few_cycles => {
            DecayVerdict::Undecided
        }
        v => v,
    }
}

/// Runs the scenario at one delay after another, counting.
struct Judge {
    s: Scenario,
    simulations: u32,
    undecided: u32,
    out_of_steps: u32,
    tau_max: f64,
    /// A delay below `tau_max` was judged not converging by a decided verdict (growth, or decay
    /// without the fall of the peak it implies), not for want of one.
    grew_below_tau_max: bool,
}

impl Judge {
    /// Whether the loop converges at total delay `tau`: the campaign's decay verdict is decay
    /// (divergence, a run stopped early and a failed integration are growth; undecided is
    /// counted), and the peak of `V` fell from the first half to the second as that rate says
    /// ([`PEAK_FALL`]).
    fn converges_at(&mut self, tau: f64) -> bool {
        self.s.tau = tau;
        let cfg = LoopConfig {
            max_steps: STEP_BUDGET,
            ..crate::report::loop_config(&self.s, &self.s.analysis(), false)
        };
        let r = etic_model::with_plant!(&self.s.plant, |plant, N| {
            crate::closed_loop::simulate::run_loop::<_, N>(plant, self.s.x0_state::<N>(), &cfg)
        });
        self.simulations += 1;
        let verdict = stability(&r);
        let undecided = verdict == DecayVerdict::Undecided;
        self.undecided += u32::from(undecided);
        self.out_of_steps += u32::from(matches!(r.stop, StopReason::StepBudget { .. }));
        let [first, second] = r.half_peaks;
        let fall = r
            .decay
            .map_or(1.0, |d| (d.rate * self.s.horizon / 2.0).exp());
        let converges = verdict == DecayVerdict::Decays && second <= first * fall.powf(PEAK_FALL);
        self.grew_below_tau_max |= !converges && !undecided && tau < self.tau_max;
        converges
    }

    fn result(&self, tau: f64, lower: f64, censored: bool) -> Boundary {
        Boundary {
            tau,
            lower,
            ratio: tau / self.tau_max,
            censored,
            simulations: self.simulations,
            undecided: self.undecided,
            out_of_steps: self.out_of_steps,
            undecided_below_tau_max: tau < self.tau_max && !self.grew_below_tau_max,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::draw::Family;
    use crate::campaign::report::{Definition, Timing};

    fn row(system: u64, ratio: f64, undecided_below_tau_max: bool) -> Row {
        Row {
            status: Status::Checked,
            boundary: Some(Boundary {
                tau: ratio,
                lower: ratio * 0.99,
                ratio,
                censored: false,
                simulations: 8,
                undecided: 3,
                out_of_steps: 0,
                undecided_below_tau_max,
            }),
            ..Row::unchecked(system, Family::Linear, 1, TriggerKind::Etm1)
        }
    }

    fn report(rows: Vec<Row>) -> CampaignReport {
        let definition = Definition {
            seed: 1,
            systems: rows.len() as u64,
            families: vec![Family::Linear],
            triggers: vec![TriggerKind::Etm1],
            horizon: 20.0,
            dims: None,
            certify_boxes: 1,
            planted_bug_l1_factor: None,
            boundary: true,
        };
        let timing = Timing {
            wall_seconds: 1.0,
            systems_per_second: 1.0,
            jobs: 1,
            worker_seconds: Default::default(),
        };
        CampaignReport::new(definition, None, rows, timing)
    }

    #[test]
    fn a_boundary_below_tau_max_on_undecided_delays_only_is_counted_apart_not_below_one() {
        let r = report(vec![
            row(0, 2.0, false),
            row(1, 0.3, true),
            row(2, 4.0, false),
        ]);
        let s = spread(&r, TriggerKind::Etm1).unwrap();
        assert_eq!((s.rows, s.below_one, s.min.ratio), (2, 0, 2.0));
        let lines = text(&r);
        assert!(!lines.contains("BELOW"), "{lines}");
        assert!(
            lines.contains("; 1 undecided below tau_max (the fit could not tell): no ratio"),
            "{lines}"
        );
        let decided = report(vec![row(0, 2.0, false), row(1, 0.3, false)]);
        assert!(text(&decided).contains("min 0.30, 0 of 2 censored at 64x, 1 BELOW 1"));
        let only = report(vec![row(0, 0.3, true)]);
        assert!(
            text(&only).starts_with("  boundary/tau_max etm1: no ratio measured; 1 undecided"),
            "{}",
            text(&only)
        );
    }
}

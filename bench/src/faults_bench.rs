//! `etic-bench faults`: a campaign of injected impulse delays (0 to 3x the slack) and drop rates
//! over the one-process loop in virtual time, and the empirical stability boundary (the smallest
//! extra delay that destabilises the loop) beside the theorem's `tau_max`.
//!
//! Stability is the decay fit's ([`etic_model::decay`]): the rate of `log V`'s envelope over the
//! run's second half, with its 95 % interval. A run the fit cannot decide is run again with a
//! longer horizon, up to 2^[`MAX_HORIZON_DOUBLINGS`] times the scenario's, so that a slow drift is
//! not called stable for ending on a low point; one still undecided then counts as not converging.

use anyhow::Result;
use etic::report::simulate_with_faults;
use etic_model::decay::{DecayRate, DecayVerdict, CONCLUSIVE_CYCLES};
use etic_spec::faults::{FaultPlan, FaultSpec};
use etic_spec::scenario::{Scenario, ScenarioArgs, MIN_LINE_HEIGHT};
use serde::Serialize;

/// How many times an undecided run's horizon is doubled before it counts as not converging.
pub const MAX_HORIZON_DOUBLINGS: u32 = 3;

/// Bisection steps after the scan: they shrink its quarter-unit bracket 4096-fold, past the four
/// decimals the boundary is printed with.
const BISECTION_STEPS: u32 = 12;

/// Flags of `etic-bench faults`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Seeds per row (the row reports the worst).
    #[arg(long, allow_hyphen_values = true, default_value_t = 3)]
    seeds: u64,
    /// Print one JSON document instead of text.
    #[arg(long)]
    json: bool,
    /// Write the campaign's figure into DIR (faults.svg and faults.png): final V against the
    /// total impulse delay, up to past the empirical boundary, with tau_max marked.
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<std::path::PathBuf>,
}

#[derive(Debug, Serialize)]
struct Row {
    extra_delay: f64,
    drop: f64,
    /// Worst over the seeds.
    violations: u64,
    impulses: u64,
    final_norm: f64,
    /// Every seed's run decays (the fit's verdict).
    stable: bool,
    /// The worst seed's verdict: `grows` over `undecided` over `decays`.
    stability: DecayVerdict,
    /// The worst seed's fit (the largest rate), `null` when a run stopped before its second half.
    decay: Option<DecayRate>,
    /// The longest horizon a seed needed for a verdict [model s].
    horizon: f64,
}

#[derive(Debug, Serialize)]
struct Report {
    /// CPUs the campaign's one thread was seen on (start and end).
    ran_on: etic_common::ipc::clock::CpusSeen,
    tau: f64,
    tau_max: Option<f64>,
    slack: Option<f64>,
    rows: Vec<Row>,
    /// Smallest extra impulse delay (model s) at which the loop no longer converges.
    empirical_boundary_extra_delay: Option<f64>,
    /// `tau + empirical boundary`: the largest delay the example tolerates in practice.
    empirical_tau: Option<f64>,
    /// The row at the boundary: why the loop is not judged converging there.
    boundary_row: Option<Row>,
}

/// How bad a verdict is, for the worst of the seeds.
fn badness(v: DecayVerdict) -> u8 {
    match v {
        DecayVerdict::Decays => 0,
        DecayVerdict::Undecided => 1,
        DecayVerdict::Grows => 2,
    }
}

/// Runs `s` under `plan`, doubling the horizon while the decay fit is undecided: at once as often
/// as the first run's rate of impulses says the second half needs to hold
/// [`CONCLUSIVE_CYCLES`] of them, then once at a time.
fn judged(s: &Scenario, plan: &FaultPlan) -> (etic::report::SimulationReport, DecayVerdict, f64) {
    let longest = ((s.line.a / MIN_LINE_HEIGHT).ln() / s.line.b)
        .min(s.horizon * f64::from(1u32 << MAX_HORIZON_DOUBLINGS));
    let mut run = s.clone();
    loop {
        let (r, outcome) = simulate_with_faults(&run, false, plan);
        let verdict = outcome.stability();
        if verdict != DecayVerdict::Undecided || run.horizon >= longest {
            return (r, verdict, run.horizon);
        }
        // The second half's share of the impulses per model s seen so far, with a quarter to spare.
        let needed = 2.5 * CONCLUSIVE_CYCLES as f64 * run.horizon / r.impulses.max(1) as f64;
        let mut longer = run.horizon * 2.0;
        while longer < needed && longer < longest {
            longer *= 2.0;
        }
        run.horizon = longer.min(longest);
    }
}

fn row(s: &Scenario, extra: f64, drop: f64, seeds: u64) -> Row {
    let mut worst = Row {
        extra_delay: extra,
        drop,
        violations: 0,
        impulses: 0,
        final_norm: 0.0,
        stable: true,
        stability: DecayVerdict::Decays,
        decay: None,
        horizon: s.horizon,
    };
    for seed in 1..=seeds {
        let plan = FaultPlan {
            impulse: Some(FaultSpec {
                delay: extra,
                drop,
                seed,
                ..FaultSpec::default()
            }),
            ..FaultPlan::default()
        };
        let (r, verdict, horizon) = judged(s, &plan);
        worst.violations = worst.violations.max(r.verdict.violations);
        worst.impulses = worst.impulses.max(r.impulses);
        worst.final_norm = worst.final_norm.max(r.final_norm);
        worst.horizon = worst.horizon.max(horizon);
        if badness(verdict) > badness(worst.stability) {
            worst.stability = verdict;
        }
        if worst
            .decay
            .is_none_or(|d| r.decay.is_some_and(|n| n.rate > d.rate))
        {
            worst.decay = r.decay;
        }
    }
    worst.stable = worst.stability == DecayVerdict::Decays;
    worst
}

/// Runs the campaign and prints its figures.
pub fn run(args: &Args) -> Result<()> {
    let s = args
        .scenario
        .validate()
        .map_err(|e| crate::BadInput(e.to_string()))?;
    if args.seeds == 0 {
        return Err(
            crate::BadInput("--seeds 0: each row needs at least 1 seed to run".into()).into(),
        );
    }
    let mut ran_on = etic_common::ipc::clock::CpusSeen::default();
    ran_on.sample();
    if let Some(dir) = &args.plot_dir {
        crate::check_plot_dir(dir)?;
    }
    let (nominal, _) = simulate_with_faults(&s, false, &FaultPlan::default());
    let tau_max = nominal.bounds.tau_max;
    let slack = tau_max.map(|m| m - s.tau).filter(|v| *v > 0.0);
    let campaign = Campaign {
        s: &s,
        seeds: args.seeds,
        unit: slack.unwrap_or(s.tau.max(0.01)),
    };
    let rows = campaign.table()?;
    let boundary = campaign.boundary()?;
    stop_if_requested()?;
    ran_on.sample();
    let report = Report {
        ran_on,
        tau: s.tau,
        tau_max,
        slack,
        rows,
        empirical_boundary_extra_delay: boundary,
        empirical_tau: boundary.map(|b| s.tau + b),
        boundary_row: boundary.map(|b| row(&s, b, 0.0, args.seeds)),
    };
    if let Some(dir) = &args.plot_dir {
        campaign.write_figure(dir, &report)?;
    }
    if args.json {
        outln!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print_text(&s, args.seeds, &report);
    Ok(())
}

/// `Stopped` once a stop was requested (Ctrl-C), so a long campaign ends between rows.
fn stop_if_requested() -> Result<()> {
    if etic_common::ipc::signals::stop_requested() {
        return Err(crate::stop::Stopped.into());
    }
    Ok(())
}

/// One scenario's campaign: rows of `seeds` seeds each, delays in steps of a quarter `unit` (the
/// slack when the theorem gives one).
struct Campaign<'a> {
    s: &'a Scenario,
    seeds: u64,
    unit: f64,
}

impl Campaign<'_> {
    /// The row `i` quarter units of extra delay in, without drops.
    fn delayed(&self, i: u64) -> Row {
        row(self.s, self.unit * i as f64 / 4.0, 0.0, self.seeds)
    }

    fn stable_at(&self, extra: f64) -> bool {
        row(self.s, extra, 0.0, self.seeds).stable
    }

    /// The table: extra delays 0 to 3 units, then drop rates without extra delay.
    fn table(&self) -> Result<Vec<Row>> {
        let mut rows = Vec::new();
        for i in 0..=12 {
            stop_if_requested()?;
            rows.push(self.delayed(i));
        }
        for drop in [0.05, 0.1, 0.2, 0.3] {
            stop_if_requested()?;
            rows.push(row(self.s, 0.0, drop, self.seeds));
        }
        Ok(rows)
    }

    /// The smallest extra delay that is not stable: a scan up to 50 units, then bisection between
    /// the last stable and the first unstable delay (cut short, not failed, by a stop request).
    fn boundary(&self) -> Result<Option<f64>> {
        let mut lo = 0.0;
        let mut hi = None;
        for i in 1..=200 {
            stop_if_requested()?;
            let extra = self.unit * i as f64 / 4.0;
            if !self.stable_at(extra) {
                hi = Some(extra);
                break;
            }
            lo = extra;
        }
        Ok(hi.map(|mut hi| {
            for _ in 0..BISECTION_STEPS {
                if etic_common::ipc::signals::stop_requested() {
                    break;
                }
                let mid = 0.5 * (lo + hi);
                if self.stable_at(mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            hi
        }))
    }

    /// Writes final V against the total delay into `dir`, past the table's 3 units to a quarter
    /// unit beyond the boundary.
    fn write_figure(&self, dir: &std::path::Path, report: &Report) -> Result<()> {
        let s = self.s;
        let last = report
            .empirical_boundary_extra_delay
            .map_or(12, |b| ((b / self.unit) * 4.0).ceil() as u64 + 1)
            .max(12);
        let points: Vec<etic::figures::faults_plot::CampaignPoint> = (0..=last)
            .map(|i| {
                let r = self.delayed(i);
                etic::figures::faults_plot::CampaignPoint {
                    total_delay: s.tau + r.extra_delay,
                    final_norm: r.final_norm,
                    stable: r.stable,
                }
            })
            .collect();
        let title = format!(
            "injected impulse delay: {}, tau = {}, horizon = {}",
            s.trigger.as_str(),
            s.tau,
            s.horizon
        );
        let svg = etic::figures::faults_plot::FaultCampaignFigure {
            title: &title,
            points: &points,
            tau: s.tau,
            tau_max: report.tau_max,
            boundary: report.empirical_tau,
        }
        .to_svg();
        crate::write_figure(&mut etic::figures::FigureWriter::new(), dir, "faults", &svg)
    }
}

fn print_text(s: &Scenario, seeds: u64, report: &Report) {
    outln!(
        "{} in virtual time, tau = {}, tau_max = {}, slack = {} (worst of {} seeds per row; ran \
         on CPU {})",
        s.trigger.as_str(),
        s.tau,
        report.tau_max.map_or("-".into(), |v| format!("{v:.6}")),
        report.slack.map_or("-".into(), |v| format!("{v:.6}")),
        seeds,
        report.ran_on
    );
    outln!(
        "{:>12} {:>6} {:>10} {:>9} {:>12} {:>20} {:>8} {:>10}",
        "extra delay",
        "drop",
        "violations",
        "impulses",
        "final norm",
        "log V rate (95 %)",
        "horizon",
        "stability"
    );
    for r in &report.rows {
        let rate = r
            .decay
            .map_or("-".into(), |d| format!("{:.4} +- {:.4}", d.rate, d.margin));
        outln!(
            "{:>12.6} {:>6.2} {:>10} {:>9} {:>12.4e} {:>20} {:>8} {:>10}",
            r.extra_delay,
            r.drop,
            r.violations,
            r.impulses,
            r.final_norm,
            rate,
            r.horizon,
            r.stability.as_str()
        );
    }
    let why = report.boundary_row.as_ref().map_or(String::new(), |r| {
        let rate = r.decay.map_or("no fit".into(), |d| {
            format!("log V's rate {:.4} +- {:.4}", d.rate, d.margin)
        });
        format!(
            "; there {rate} over {} model s: {}",
            r.horizon,
            r.stability.as_str()
        )
    });
    match (report.empirical_boundary_extra_delay, report.tau_max) {
        (Some(b), Some(m)) => outln!(
            "empirical boundary: the loop stops converging at an extra delay of {:.4} (total delay \
             {:.4}), {:.1}x the theorem's tau_max = {:.4}{why}",
            b,
            s.tau + b,
            (s.tau + b) / m,
            m
        ),
        (Some(b), None) => outln!("empirical boundary: extra delay {b:.4}"),
        _ => outln!("the loop stayed stable up to 50x the slack"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn delayed_by(extra: f64) -> FaultPlan {
        FaultPlan {
            impulse: Some(FaultSpec {
                delay: extra,
                seed: 1,
                ..FaultSpec::default()
            }),
            ..FaultPlan::default()
        }
    }

    #[test]
    fn a_run_too_short_to_decide_is_run_longer_until_it_decays() {
        let s = ScenarioArgs::default().validate().unwrap();
        let (_, alone) = simulate_with_faults(&s, false, &FaultPlan::default());
        assert_eq!(alone.stability(), DecayVerdict::Undecided);
        let (r, verdict, horizon) = judged(&s, &FaultPlan::default());
        assert_eq!(verdict, DecayVerdict::Decays);
        assert!(
            horizon > s.horizon && horizon <= 8.0 * s.horizon,
            "{horizon}"
        );
        let rate = r.decay.unwrap();
        // The envelope follows the threshold line, a e^{-0.1 t}.
        assert!((rate.rate + 0.1).abs() < 0.02, "{rate:?}");
    }

    #[test]
    fn a_delay_far_past_the_boundary_grows() {
        let s = ScenarioArgs::default().validate().unwrap();
        let (_, verdict, _) = judged(&s, &delayed_by(0.5));
        assert_eq!(verdict, DecayVerdict::Grows);
        assert!(!row(&s, 0.5, 0.0, 1).stable);
    }
}

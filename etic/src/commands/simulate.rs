//! `etic simulate`: the closed loop in one process in virtual time, its report, figures and CSV.

use super::*;
use crate::closed_loop::simulate::LoopOutcome;
use crate::report::SimulationReport;
use etic_spec::faults::FaultPlan;
use etic_spec::scenario::Scenario;

/// Flags of `etic simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// Print the JSON report on stdout instead of the summary.
    #[arg(long)]
    json: bool,
    /// Write the paper's figure (||x(t)|| against the threshold line) to this file: SVG or PNG,
    /// by its extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    plot: Option<PathBuf>,
    /// Write the figures into DIR (created if missing), each as SVG and PNG: trajectory (the
    /// paper's figure) and components (every state component x_i(t), impulses marked).
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<PathBuf>,
    /// Write the recorded trajectory to this CSV file: header t,x1,..,xN,V,threshold, one row per
    /// recorded point (two at each impulse time, before and after the jump).
    #[arg(long, value_name = "FILE.csv")]
    csv: Option<PathBuf>,
    /// No progress bar on stderr (it is drawn only when stderr is a terminal).
    #[arg(long, short)]
    quiet: bool,
    /// Inject message faults in virtual time, repeatable: CHANNEL:SPEC with CHANNEL state,
    /// snapshot or impulse and SPEC a comma list of delay=D, jitter=D [model s], drop=P, dup=P,
    /// reorder=P (not on state) and seed=N; e.g. --fault impulse:delay=0.005,jitter=0.002,seed=7.
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
    /// Apply the realised delays of a real run (a recording, `etic run --record FILE.mcap`) to
    /// this scenario instead of tau: event k's impulse is the recorded event k's real delay after
    /// it (none where that run lost it); events past the recording's get them again from the
    /// first (`--beyond cycle`) or its last one (`--beyond hold`).
    #[arg(long, value_name = "FILE.mcap")]
    delays_from: Option<PathBuf>,
    /// With --delays-from: what events past the recording's get.
    #[arg(long, value_enum, default_value = "cycle", requires = "delays_from")]
    beyond: BeyondArg,
    /// How the trigger sees the flow: the integrator's dense output (dense), or only samples at
    /// each step's ends, as from a plant that sends no interpolant: cubic Hermite through the
    /// samples and f(x) at them (hermite), or straight lines (linear). The report's `detection`
    /// says what it cost against the dense output, event by event.
    #[arg(long, value_enum, default_value = "dense")]
    detection: DetectionArg,
    /// The longest step between samples [model s], as a plant sampling at a fixed step sends
    /// them, or etic's plant at `--sample-interval` in the real loop (default: the integrator's
    /// own steps).
    #[arg(long, allow_hyphen_values = true, value_name = "SECONDS")]
    sample_interval: Option<f64>,
}

/// `--detection`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum DetectionArg {
    Dense,
    Hermite,
    Linear,
}

/// The sampling `--detection` and `--sample-interval` ask for.
fn sampling(args: &SimulateArgs) -> Result<crate::closed_loop::simulate::Sampling, CliError> {
    use etic_model::Interpolation;
    let interpolation = match args.detection {
        DetectionArg::Dense => Interpolation::Dense,
        DetectionArg::Hermite => Interpolation::Hermite,
        DetectionArg::Linear => Interpolation::Linear,
    };
    let interval = match args.sample_interval {
        None => f64::INFINITY,
        Some(i) if i.is_finite() && i > 0.0 => i,
        Some(i) => {
            return Err(CliError::Usage(format!(
                "--sample-interval must be a positive number of model seconds, got {i}"
            )))
        }
    };
    Ok(crate::closed_loop::simulate::Sampling {
        interpolation,
        interval,
    })
}

/// `--beyond`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum BeyondArg {
    /// The recorded delays again from the first.
    Cycle,
    /// The last recorded delay for ever.
    Hold,
}

/// The schedule `--delays-from` asks for (the nominal one without it).
fn delay_schedule(
    args: &SimulateArgs,
) -> Result<crate::closed_loop::simulate::DelaySchedule, CliError> {
    use crate::closed_loop::simulate::{Beyond, DelaySchedule};
    let Some(path) = &args.delays_from else {
        return Ok(DelaySchedule::Nominal);
    };
    let recorded = etic_record::read::RecordedRun::read(path)?;
    let real = crate::replay::RealRun::of(&recorded)
        .filter(|r| !r.events.is_empty())
        .ok_or_else(|| {
            CliError::BadRecording(format!(
                "--delays-from {}: the recording holds no events with their delays (a run \
                 killed before it ended, or one without events)",
                path.display()
            ))
        })?;
    real.check_events().map_err(|detail| {
        CliError::BadRecording(format!("--delays-from {}: {detail}", path.display()))
    })?;
    // By event number.
    let last = real.events.iter().map(|e| e.k).max().unwrap_or(0) as usize;
    let mut delays = vec![None; last];
    for e in real.events.iter().filter(|e| e.k >= 1) {
        delays[(e.k - 1) as usize] = e.t_impulse.map(|t| t - e.t_event);
    }
    Ok(DelaySchedule::Delays {
        delays,
        beyond: match args.beyond {
            BeyondArg::Cycle => Beyond::Cycle,
            BeyondArg::Hold => Beyond::Hold,
        },
    })
}

/// Runs `etic simulate`.
pub(super) fn run(args: &SimulateArgs) -> Result<u8, CliError> {
    let ResolvedRun {
        scenario, faults, ..
    } = resolve_all(
        &args.scenario,
        &args.fault,
        &RunArgs::default(),
        &Default::default(),
    )?;
    check_outputs(args)?;
    let schedule = delay_schedule(args)?;
    let sampling = sampling(args)?;
    let record = args.plot.is_some() || args.csv.is_some() || args.plot_dir.is_some();
    let (report, outcome) = simulate_with_progress(
        &scenario,
        record,
        &faults,
        (&schedule, sampling),
        args.quiet,
    );
    if let Some(t) = outcome.trajectory_truncated_at {
        etic_common::eprintln_whole!(
            "etic: warning: the trajectory's recording stopped at t = {t} after {} \
             points, the most a run records; the figures and the CSV end there (a \
             shorter --horizon records all of it)",
            crate::closed_loop::simulate::MAX_TRAJECTORY_POINTS
        );
    }
    let figures = write_figures(args, &scenario, &report, &outcome)?;
    if let Some(path) = &args.csv {
        let csv = crate::report::trajectory_csv::trajectory_csv(
            &outcome.trajectory,
            scenario.plant.dim(),
            scenario.line,
        );
        write_atomically(path, csv.as_bytes())?;
    }
    if args.json {
        print_json(&report)?;
    } else {
        let mut text = simulation_text(&scenario, &report);
        if let Some(line) = figures.summary_line() {
            text.push_str(&format!("{line}\n"));
        }
        if let Some(path) = &args.csv {
            text.push_str(&format!("  trajectory: {}\n", path.display()));
        }
        emit(&text)?;
    }
    Ok(report.exit_code())
}

/// Refuses `--plot`, `--csv` and `--plot-dir` paths that cannot be written, before the run.
fn check_outputs(args: &SimulateArgs) -> Result<(), CliError> {
    if let Some(path) = &args.plot {
        check_output_path("plot", path, FIGURE_EXTENSIONS)?;
    }
    if let Some(path) = &args.csv {
        check_output_path("csv", path, &["csv"])?;
    }
    if let Some(dir) = &args.plot_dir {
        check_plot_dir(dir)?;
    }
    Ok(())
}

/// The simulation, with a progress bar of model time on stderr unless `quiet`.
fn simulate_with_progress(
    scenario: &Scenario,
    record: bool,
    faults: &FaultPlan,
    schedule: (
        &crate::closed_loop::simulate::DelaySchedule,
        crate::closed_loop::simulate::Sampling,
    ),
    quiet: bool,
) -> (SimulationReport, LoopOutcome) {
    let mut status = crate::progress::StatusLine::new(quiet);
    let horizon = scenario.horizon;
    let simulated = crate::report::simulation::simulate_scheduled(
        scenario,
        record,
        faults,
        schedule,
        &mut |t| {
            status.update(|| {
                format!(
                    "{} t {t:.1}/{horizon} model s",
                    crate::progress::bar(t, horizon, 20)
                )
            })
        },
    );
    status.finish();
    simulated
}

/// Writes `--plot` and `--plot-dir`'s figures; the writer knows what it wrote for the summary.
fn write_figures(
    args: &SimulateArgs,
    scenario: &Scenario,
    report: &SimulationReport,
    outcome: &LoopOutcome,
) -> Result<FigureWriter, CliError> {
    let title = crate::report::Params::of(scenario).summary();
    let trajectory = || {
        TrajectoryFigure {
            title: &title,
            trajectory: &outcome.trajectory,
            events: &report.events,
            line: scenario.line,
            horizon: scenario.horizon,
        }
        .to_svg()
    };
    let mut figures = FigureWriter::new();
    if let Some(path) = &args.plot {
        figures.write(path, &trajectory())?;
    }
    if let Some(dir) = &args.plot_dir {
        figures.write_both(dir, "trajectory", &trajectory())?;
        let components = crate::figures::components_plot::ComponentsFigure {
            title: &title,
            trajectory: &outcome.trajectory,
            events: &report.events,
            horizon: scenario.horizon,
        }
        .to_svg();
        figures.write_both(dir, "components", &components)?;
    }
    Ok(figures)
}

//! `etic sweep`: one parameter stepped over a grid, every point simulated.

use super::*;

/// Flags of `etic sweep`.
#[derive(Debug, Args)]
pub struct SweepArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    /// The parameter to step; it replaces the scenario flag of the same name.
    #[arg(long, value_enum)]
    param: crate::sweep::SweepParam,
    /// First value of the grid.
    #[arg(long, allow_hyphen_values = true)]
    from: f64,
    /// Last value of the grid (included).
    #[arg(long, allow_hyphen_values = true)]
    to: f64,
    /// Number of evenly spaced values, both ends included (2 to 10000).
    #[arg(long, allow_hyphen_values = true)]
    steps: usize,
    /// Print one JSON document on stdout instead of the table.
    #[arg(long)]
    json: bool,
    /// Write the stability map (impulses against the parameter, stable or not, inside the
    /// theorem's conditions or not) to this file: SVG or PNG, by its extension.
    #[arg(long, value_name = "FILE.svg|FILE.png")]
    plot: Option<PathBuf>,
    /// Write the stability map into DIR (created if missing) as stability.svg and stability.png.
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<PathBuf>,
    /// Message faults injected at every point, repeatable: CHANNEL:SPEC as for `etic simulate`
    /// (a scenario file's [faults] tables apply too, under these).
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
    /// No progress line on stderr (it is shown only when stderr is a terminal).
    #[arg(long, short)]
    quiet: bool,
}

/// Runs `etic sweep`.
pub(super) fn run(args: &SweepArgs) -> Result<u8, CliError> {
    use crate::sweep::{SweepPlan, SweepSpec};
    let plan = SweepPlan::new(
        &args.scenario,
        SweepSpec {
            param: args.param,
            from: args.from,
            to: args.to,
            steps: args.steps,
        },
    )?;
    let mut plan = plan;
    plan.faults = resolve_all(
        &args.scenario,
        &args.fault,
        &RunArgs::default(),
        &Default::default(),
    )?
    .faults;
    if let Some(path) = &args.plot {
        check_output_path("plot", path, FIGURE_EXTENSIONS)?;
    }
    if let Some(dir) = &args.plot_dir {
        check_plot_dir(dir)?;
    }
    let n = plan.points.len();
    let mut status = crate::progress::StatusLine::new(args.quiet);
    let text = |done: usize| {
        format!(
            "{} {done}/{n} points",
            crate::progress::bar(done as f64, n as f64, 20)
        )
    };
    status.update(|| text(0));
    let report = crate::sweep::run(&plan, crate::sweep::default_workers(), &mut |done| {
        status.update(|| text(done));
    })?;
    status.finish();
    let mut figures = FigureWriter::new();
    if args.plot.is_some() || args.plot_dir.is_some() {
        let title = format!("{} swept: {}", args.param.name(), plan.fixed_text());
        let svg = crate::figures::sweep_plot::SweepFigure {
            title: &title,
            axis_label: &args.param.label(),
            report: &report,
        }
        .to_svg();
        if let Some(path) = &args.plot {
            figures.write(path, &svg)?;
        }
        if let Some(dir) = &args.plot_dir {
            figures.write_both(dir, "stability", &svg)?;
        }
    }
    if args.json {
        print_json(&report)?;
    } else {
        let mut text = crate::sweep::sweep_text(&plan, &report);
        if let Some(line) = figures.summary_line() {
            text.push_str(&format!("{line}\n"));
        }
        emit(&text)?;
    }
    // Unstable or inadmissible points are findings of the exploration, not failures.
    Ok(0)
}

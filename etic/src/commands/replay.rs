//! `etic replay`: a recording re-simulated in virtual time with the event times and delays it
//! really had, and compared with what the real loop did (the sim-vs-real certificate).

use super::*;
use crate::replay::{replay, RealRun, ReplayReport, ToleranceRule, TOLERANCE_FACTOR};
use etic_record::read::RecordedRun;
use etic_spec::run_spec::RunSpec;

/// Flags of `etic replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The recording, made by `etic run --record FILE.mcap`.
    #[arg(value_name = "FILE.mcap")]
    file: PathBuf,
    /// Print the certificate as one JSON document on stdout instead of the summary.
    #[arg(long)]
    json: bool,
    /// Write the replay's figure into DIR (created if missing), as SVG and PNG: `||x||` of the
    /// real run and of the replay overlaid, and their difference against the tolerance.
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<PathBuf>,
}

/// Runs `etic replay`.
pub(super) fn run(args: &ReplayArgs) -> Result<u8, CliError> {
    if let Some(dir) = &args.plot_dir {
        check_plot_dir(dir)?;
    }
    let recorded = RecordedRun::read(&args.file)?;
    let run = resolve_recorded_spec(&args.file, &recorded)?;
    let real = RealRun::of(&recorded).ok_or_else(|| {
        CliError::BadRecording(format!(
            "{}: the recording holds no event records: its run did not end (killed?), and a \
             replay needs the events a run writes when it ends",
            args.file.display()
        ))
    })?;
    refuse_a_spec_unlike_its_summary(&args.file, &recorded, &run)?;
    let outcome = replay(&run.scenario, &real).map_err(|detail| {
        CliError::BadRecording(format!(
            "{}: cannot be replayed: {detail}",
            args.file.display()
        ))
    })?;
    let report = ReplayReport {
        recording: args.file.display().to_string(),
        run_id: recorded.metadata.get("run_id").cloned().unwrap_or_default(),
        summary: recorded
            .metadata
            .get("summary")
            .cloned()
            .unwrap_or_default(),
        tolerance: ToleranceRule {
            factor: TOLERANCE_FACTOR,
            rtol: run.scenario.tolerances.rtol,
            atol: run.scenario.tolerances.atol,
            rule: "each component within factor * (atol * a e^{-bt} / a + rtol * max_i |x_i|)",
        },
        outcome,
    };
    let mut figures = FigureWriter::new();
    if let Some(dir) = &args.plot_dir {
        let svg = crate::figures::replay_plot::ReplayFigure::of(&report).to_svg();
        figures.write_both(dir, "replay", &svg)?;
    }
    if args.json {
        print_json(&report)?;
    } else {
        let mut text = replay_text(&report);
        if let Some(line) = figures.summary_line() {
            text.push_str(&format!("{line}\n"));
        }
        emit(&text)?;
    }
    Ok(if report.outcome.agree { 0 } else { 1 })
}

/// The recorded run's spec, loaded as `--spec` loads a file (it is written to a private
/// directory first).
fn resolve_recorded_spec(file: &Path, recorded: &RecordedRun) -> Result<ResolvedRun, CliError> {
    let bad = |detail: String| {
        CliError::BadRecording(format!(
            "{}: its run.toml does not load: {detail}",
            file.display()
        ))
    };
    let dir = tempfile::Builder::new()
        .prefix("etic-replay-")
        .tempdir()
        .map_err(|e| bad(e.to_string()))?;
    let path = dir.path().join("run.toml");
    std::fs::write(&path, &recorded.spec_toml).map_err(|e| bad(e.to_string()))?;
    let path = path.display().to_string();
    ResolvedRun::from_flags(&["--spec", &path]).map_err(|e| bad(e.to_string()))
}

/// The recording's run.toml against the summary line its metadata has of the run: a spec
/// changed after the run (its `tau`, `a`, `x0`, ...) no longer says what ran.
fn refuse_a_spec_unlike_its_summary(
    file: &Path,
    recorded: &RecordedRun,
    run: &ResolvedRun,
) -> Result<(), CliError> {
    // The spec alone: what processes agree on needs no iceoryx2 root to be read back.
    let of_spec = RunSpec::of(
        &run.scenario,
        &run.settings,
        &run.faults,
        &run.process_faults,
    )
    .summary();
    match recorded.metadata.get("summary") {
        Some(summary) if *summary != of_spec => Err(CliError::BadRecording(format!(
            "{}: its run.toml says `{of_spec}` but the recording's metadata says the run was \
             `{summary}`: the spec was changed after the run",
            file.display()
        ))),
        _ => Ok(()),
    }
}

fn replay_text(report: &ReplayReport) -> String {
    let o = &report.outcome;
    let mut text = format!(
        "replay of {} ({})\n  {}\n",
        report.recording, report.run_id, report.summary
    );
    text.push_str(&format!(
        "  events: {} real, {} replayed at their times; V/line there {:.9} to {:.9}\n",
        o.events[0], o.events[1], o.event_norm_over_line[0], o.event_norm_over_line[1]
    ));
    for (name, worst) in [
        ("x(t_k) snapshotted", &o.event_states),
        ("u_k recorded", &o.controls),
        ("state after each jump", &o.jumps),
        ("every sample", &o.samples),
    ] {
        text.push_str(&format!(
            "  {name}: {} compared, max difference {:.3e} ({:.2e} of the tolerance)\n",
            worst.compared, worst.max_difference, worst.max_over_tolerance
        ));
    }
    let components: Vec<String> = o
        .max_component_difference
        .iter()
        .map(|d| format!("{d:.3e}"))
        .collect();
    text.push_str(&format!(
        "  trajectory: max |Δ||x||| {:.3e}, per component [{}]\n",
        o.max_norm_difference,
        components.join(", ")
    ));
    text.push_str(&format!(
        "  tolerance: {} with factor {}, rtol {}, atol {}\n",
        report.tolerance.rule,
        report.tolerance.factor,
        report.tolerance.rtol,
        report.tolerance.atol
    ));
    match &o.first_disagreement {
        None => text.push_str("  verdict: real and replay agree within tolerance\n"),
        Some(d) => text.push_str(&format!("  verdict: they part at {d}\n")),
    }
    text
}

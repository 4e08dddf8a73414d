//! `etic run`: the real loop launched as three processes, its report and figures.

use super::*;
use etic_spec::process_faults::{FaultProcess, ProcessAction};
use etic_spec::settings::HostSide;

/// Wall seconds a killed process is given to start again and rejoin before the run ends.
const KILL_REJOIN_WALL_S: f64 = crate::launch::RESTART_REJOIN_WALL_S;

/// Flags of `etic run`.
#[derive(Debug, Args)]
pub struct RunCommandArgs {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    run: RunArgs,
    /// Print the merged JSON report on stdout instead of the summary.
    #[arg(long)]
    json: bool,
    /// Also write the merged JSON report to this file.
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// Write every histogram as HdrHistogram percentile-distribution text (.hgrm) into DIR.
    #[arg(long, value_name = "DIR")]
    histograms: Option<PathBuf>,
    /// Write the run's figures into DIR (created if missing), each as SVG and PNG:
    /// real-delay (histogram of every impulse's real delay against tau and tau_max) and latency
    /// (per-hop latency percentiles from the report's summaries).
    #[arg(long, value_name = "DIR")]
    plot_dir: Option<PathBuf>,
    /// Record the run to FILE.mcap: every message of the state, snapshot and impulse channels,
    /// the run's events and faults, its spec and report (JSON with a JSON Schema per channel;
    /// Foxglove and PlotJuggler open it). The loop never waits for the recorder: what it could
    /// not take is counted in the report's `recording`.
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// Message faults, repeatable: CHANNEL:SPEC as for `etic simulate`; each process injects
    /// those of the channel it sends on, delays measured on the model clock.
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
    #[command(flatten)]
    process_faults: etic_spec::process_faults::ProcessFaultArgs,
    /// Run this command as the plant in place of etic's: a process of your own that speaks the
    /// wire protocol (docs/wire.md), e.g. "python3 examples/python/plant.py". It runs as
    /// `/bin/sh -c 'exec COMMAND'` and finds the run's wire card at the path in $ETIC_WIRE; the
    /// report's plant figures are then the trigger's reading of its samples.
    #[arg(long, value_name = "COMMAND")]
    plant_cmd: Option<String>,
    /// With --hosts: let the bridges meet on plain TCP on a port of 127.0.0.1, which every local
    /// user can reach (only the run's link secret keeps them out), in place of a Unix socket in
    /// the run's private directory: to measure the loop across a TCP stack.
    #[arg(long)]
    insecure_tcp: bool,
    /// No live status line on stderr (it is shown only when stderr is a terminal).
    #[arg(long, short)]
    quiet: bool,
}

/// Runs `etic run`.
pub(super) fn run(args: RunCommandArgs) -> Result<u8, CliError> {
    // Before the scenario is certified: the launcher's constants must be its children's.
    etic_model::formula_plant::certify_by_boxes_only();
    let run = resolve_all(&args.scenario, &args.fault, &args.run, &args.process_faults)?;
    run.settings
        .check_servable(&run.scenario, run.sample_interval_given)?;
    let (scenario, settings, process_faults) = (&run.scenario, &run.settings, &run.process_faults);
    refuse_a_method_the_plant_does_not_step_with(scenario)?;
    refuse_process_faults_the_layout_cannot_take(process_faults, settings)?;
    refuse_process_faults_that_cannot_end_well(process_faults, scenario, settings)?;
    if settings.realtime {
        if let Some(why) = etic_common::ipc::clock::realtime_refusal() {
            return Err(CliError::Usage(format!("--realtime: {why}")));
        }
    }
    if let Some(command) = &args.plant_cmd {
        refuse_what_a_foreign_plant_cannot_do(command, &run.faults, process_faults, settings)?;
    }
    if settings.hosts {
        refuse_what_two_hosts_cannot_do(&args)?;
    } else if args.insecure_tcp {
        return Err(CliError::Usage(
            "--insecure-tcp without --hosts: it chooses the bridges' link, and only a run across \
             hosts has bridges; add --hosts or leave it out"
                .into(),
        ));
    }
    let bridge_link = if args.insecure_tcp {
        etic_common::eprintln_whole!(
            "etic: warning: --insecure-tcp: the bridges meet on plain TCP on 127.0.0.1, which \
             every local user can connect to and read; only the run's link secret keeps them out"
        );
        crate::launch::BridgeLink::InsecureTcp
    } else {
        if settings.hosts {
            // Before anything of the run is made (the iceoryx2 root in TMPDIR among them).
            let socket = crate::run_dir::path_in_a_run_dir(crate::launch::BRIDGE_SOCKET)
                .map_err(crate::launch::LaunchError::from)?;
            crate::launch::refuse_a_socket_path_too_long(&socket)?;
        }
        crate::launch::BridgeLink::UnixSocket
    };
    if let Some(path) = &args.report {
        check_output_path("report", path, &["json"])?;
    }
    if let Some(dir) = &args.histograms {
        check_output_dir("histograms", dir)?;
    }
    if let Some(dir) = &args.plot_dir {
        check_plot_dir(dir)?;
    }
    if let Some(path) = &args.record {
        check_output_path("record", path, &["mcap"])?;
    }
    etic_common::ipc::signals::install_stop_handler();
    etic_common::ipc::run::quiet_transport_logs();
    let ctx = RunContext::of(run)?;
    let mut status = crate::progress::StatusLine::new(args.quiet);
    let (horizon, tau, tau_max) = (
        ctx.scenario.horizon,
        ctx.scenario.tau,
        ctx.scenario.analysis().tau_max,
    );
    let (launched, recording) = crate::launch::launch_recorded(
        &ctx,
        args.histograms.as_deref(),
        args.record.as_deref(),
        args.plant_cmd.as_deref(),
        bridge_link,
        &mut |s| status.update(|| crate::progress::run_status(s, horizon, tau, tau_max)),
    )?;
    status.finish();
    for child in &launched.children {
        for line in child.stderr.lines() {
            etic_common::eprintln_whole!("  [{}] {line}", child.role.as_str());
        }
        if child.output_dropped.stdout > 0 {
            etic_common::eprintln_whole!(
                "  [{}] ({} bytes of its stdout dropped: etic keeps its report and the last {} \
                 KiB)",
                child.role.as_str(),
                child.output_dropped.stdout,
                crate::child_output::TAIL_LIMIT / 1024
            );
        }
    }
    for crash in &launched.replica_crashes {
        etic_common::eprintln_whole!(
            "etic: {}; {}",
            crash.message,
            crate::report::run::crash_sequel(crash)
        );
    }
    for bridge in launched.network.iter().flat_map(|n| &n.bridges) {
        for line in bridge.stderr.lines() {
            etic_common::eprintln_whole!("  [{}] {line}", bridge.name);
        }
    }
    let mut report = crate::report::run::merge(&ctx, &launched);
    // A recording that fails costs the recording, not the run's report: it is said, and the run
    // exits as a machine failure.
    let recording_failed = recording
        .map(|r| finish_recording(r, &launched, &mut report))
        .and_then(Result::err);
    write_report(&args, &ctx, &report)?;
    if let Some(e) = recording_failed {
        etic_common::eprintln_whole!("etic: {e}");
        return Ok(report.exit_code().max(3));
    }
    Ok(report.exit_code())
}

/// Writes the run's records (events, faults, process faults) into the recording, says what it
/// holds in the report, attaches the report and puts the file in place.
fn finish_recording(
    mut recording: etic_record::Recording,
    launched: &crate::launch::LaunchOutcome,
    report: &mut crate::report::run::RunReport,
) -> Result<(), CliError> {
    use etic_record::json::{EVENT_TOPIC, FAULT_TOPIC, PROCESS_FAULT_TOPIC};
    let wall_of = |t: f64| launched.clock.map_or(0, |c| c.wall_ns_at(t));
    let mut records: Vec<(&'static str, f64, serde_json::Value)> = Vec::new();
    for event in &report.events {
        records.push((EVENT_TOPIC, event.event.t_event, json_of(event)));
    }
    for fault in report.faults.iter().flat_map(|f| &f.log) {
        records.push((FAULT_TOPIC, fault.t, json_of(fault)));
    }
    for fault in report.process_faults.iter().flat_map(|f| &f.log) {
        records.push((PROCESS_FAULT_TOPIC, fault.fault.at, json_of(fault)));
    }
    for (topic, t, mut record) in records {
        if let Some(fields) = record.as_object_mut() {
            fields.insert("t".into(), t.into());
        }
        recording.write_record(topic, wall_of(t), &record)?;
    }
    let mut counts = recording.counts();
    counts.tap_drops = crate::report::run::observer_drops(launched);
    report.recording = Some(counts);
    let json = serde_json::to_string_pretty(report).unwrap_or_default();
    recording.finish(json.as_bytes())?;
    Ok(())
}

fn json_of(value: &impl serde::Serialize) -> serde_json::Value {
    serde_json::to_value(value).unwrap_or_default()
}

/// Refuses the process faults that can only end the run as a failure: a pause longer than the
/// stall timeout, after which the peers give up on the process paused, and a kill too close to
/// the horizon for the restarted process to rejoin.
/// The plant process steps with DOPRI5: its samples carry DOPRI5's five dense-output
/// coefficients (docs/wire.md), and its step sizes set when samples are published.
fn refuse_a_method_the_plant_does_not_step_with(
    scenario: &etic_spec::scenario::Scenario,
) -> Result<(), CliError> {
    if scenario.method == etic_model::Method::Dopri5 {
        return Ok(());
    }
    Err(CliError::Usage(format!(
        "--method {}: the real plant process steps with dopri5 (its samples carry DOPRI5's dense \
         output); {} is for the one-process simulation, `etic simulate --method {}`",
        scenario.method, scenario.method, scenario.method
    )))
}

fn refuse_process_faults_that_cannot_end_well(
    process_faults: &etic_spec::process_faults::ProcessFaultPlan,
    scenario: &etic_spec::scenario::Scenario,
    settings: &RunSettings,
) -> Result<(), CliError> {
    for f in &process_faults.faults {
        // A killed process needs a moment of wall time to start again and rejoin; one killed in
        // the run's last moment would miss the end of the run and hang its peers.
        let rejoin = KILL_REJOIN_WALL_S * settings.speed;
        if f.action == etic_spec::process_faults::ProcessAction::Kill
            && f.at + rejoin >= scenario.horizon
        {
            return Err(CliError::BadProcessFault(format!(
                "{f}: too close to the horizon {}: a restarted process needs about \
                 {KILL_REJOIN_WALL_S} s of wall time ({rejoin} model s at speed {}) to rejoin \
                 before the run ends",
                scenario.horizon, settings.speed
            )));
        }
        if let etic_spec::process_faults::ProcessAction::Pause { duration } = f.action {
            let wall = duration / settings.speed;
            let stall = settings.stall_timeout_ns as f64 / 1e9;
            if wall >= stall {
                use etic_model::short_number::short;
                return Err(CliError::BadProcessFault(format!(
                    "{f}: {} model s is {} s of wall time at speed {}, not shorter than the \
                     stall timeout ({stall} s) after which the peers give up; raise \
                     --stall-timeout or shorten the pause",
                    short(duration),
                    short(wall),
                    short(settings.speed)
                )));
            }
        }
    }
    Ok(())
}

/// Refuses what a run with `--plant-cmd` cannot carry out: an empty command, replicas (the
/// plant's figures come from one trigger's reading of its samples), kills of the plant (a
/// restarted process resumes from its journal, which a plant of the user's own does not keep)
/// and of the trigger (its restarted life would have read only the rest of the samples), and
/// faults on the state channel (etic's plant injects them as it sends). A killed actuator is
/// restarted as in any run.
fn refuse_what_a_foreign_plant_cannot_do(
    command: &str,
    faults: &etic_spec::faults::FaultPlan,
    process_faults: &etic_spec::process_faults::ProcessFaultPlan,
    settings: &RunSettings,
) -> Result<(), CliError> {
    if faults.state.is_some() {
        return Err(CliError::Usage(
            "--plant-cmd with a fault on the state channel: etic's plant injects those as it \
             sends, a plant of your own does not; expected faults on snapshot or impulse only"
                .into(),
        ));
    }
    if command.trim().is_empty() {
        return Err(CliError::Usage(
            "--plant-cmd: the command is empty; expected the command that runs your plant, e.g. \
             \"python3 examples/python/plant.py\""
                .into(),
        ));
    }
    if let Some(operator) = crate::shell_line::unreached_operator(command) {
        return Err(CliError::Usage(format!(
            "--plant-cmd {command:?}: nothing after its {operator} would run (etic runs `exec \
             COMMAND`, so the shell becomes its first command); expected one command, helpers \
             started before it with `&`, or a script whose last line `exec`s the plant"
        )));
    }
    if let Some(program) = missing_program(command) {
        return Err(CliError::Usage(format!(
            "--plant-cmd {command:?}: no executable {program:?}{}; expected the command that \
             runs your plant, e.g. \"python3 examples/python/plant.py\"",
            if program.contains('/') {
                ""
            } else {
                " on PATH"
            }
        )));
    }
    if settings.replicas > 1 || settings.plant_replicas > 1 {
        let flag = if settings.replicas > 1 {
            format!("--replicas {}", settings.replicas)
        } else {
            format!("--plant-replicas {}", settings.plant_replicas)
        };
        return Err(CliError::Usage(format!(
            "--plant-cmd with {flag}: a plant of your own runs alone, with one trigger and one \
             actuator (expected no replicas)"
        )));
    }
    if let Some(kill) = process_faults.faults.iter().find(|f| {
        f.action == ProcessAction::Kill
            && f.process != FaultProcess::Role(etic_spec::role::Role::Actuator)
    }) {
        return Err(CliError::Usage(format!(
            "--plant-cmd with {kill}: etic restarts a killed process from its journal, which a \
             plant of your own does not keep, and the trigger's reading of its samples would \
             start again with a restarted trigger; expected a kill of the actuator, a --pause, \
             or no process fault"
        )));
    }
    Ok(())
}

/// Refuses what a run of two hosts (`--hosts`) does not carry out yet: a recording (the recorder
/// joins one iceoryx2 domain, and such a run has two) and a plant of the user's own.
fn refuse_what_two_hosts_cannot_do(args: &RunCommandArgs) -> Result<(), CliError> {
    let refused = if args.record.is_some() {
        Some(("--record", "the recorder joins one host's channels"))
    } else if args.plant_cmd.is_some() {
        Some(("--plant-cmd", "a plant of your own is found on one host"))
    } else {
        None
    };
    match refused {
        Some((what, why)) => Err(refused_across_hosts(what, why)),
        None => Ok(()),
    }
}

fn refused_across_hosts(what: &str, why: &str) -> CliError {
    CliError::Usage(format!(
        "{what} with --hosts: not carried across hosts yet ({why}); leave out one of the two"
    ))
}

/// Process faults the run's layout has no process for, or cannot carry: a bridge's without
/// `--hosts`; across hosts, a role's (a bridge ends the run when a process it stands in for
/// leaves, so a killed process's restart would not be waited for), or a kill of the control
/// host's bridge (the samples sent while it is down would reach no trigger; a plant's bridge
/// started again reads them again from the state channel's history). Checked before the faults'
/// timing, so the refusal names what cannot be, and by `etic scenario show` too: what it prints
/// must load back to a run.
pub(super) fn refuse_process_faults_the_layout_cannot_take(
    process_faults: &etic_spec::process_faults::ProcessFaultPlan,
    settings: &etic_spec::settings::RunSettings,
) -> Result<(), CliError> {
    if !settings.hosts {
        return match process_faults
            .faults
            .iter()
            .find(|f| f.process.role().is_none())
        {
            Some(f) => Err(CliError::Usage(format!(
                "{f} without --hosts: a run on one host has no bridge; add --hosts, or name \
                 plant, trigger or actuator"
            ))),
            None => Ok(()),
        };
    }
    let refused = if let Some(f) = process_faults
        .faults
        .iter()
        .find(|f| f.process.role().is_some())
    {
        Some((
            f.to_string(),
            "a bridge ends the run when a process it stands in for leaves; a fault on a \
             bridge, --kill bridge.plant@T or --pause bridge.plant@T:D or bridge.control@T:D, \
             is",
        ))
    } else {
        process_faults
            .faults
            .iter()
            .find(|f| {
                f.process == FaultProcess::Bridge(HostSide::Control)
                    && f.action == ProcessAction::Kill
            })
            .map(|f| {
                (
                    f.to_string(),
                    "the samples sent while the control host's bridge is down would reach no \
                     trigger; --pause bridge.control@T:D or --kill bridge.plant@T is",
                )
            })
    };
    match refused {
        Some((what, why)) => Err(refused_across_hosts(&what, why)),
        None => Ok(()),
    }
}

/// The program of a plant command (its first word after `NAME=value` assignments) when it is
/// plainly missing: a path that is not an executable file, or a name on no directory of `PATH`.
/// Words as the shell splits them, quotes removed (`shell-words`); a line it cannot split
/// (an open quote) and a word the shell would expand first (`$`, a glob, a substitution) are left
/// to the shell to resolve.
fn missing_program(command: &str) -> Option<String> {
    use crate::launch::is_executable;
    let words = shell_words::split(command).ok()?;
    let program = words
        .into_iter()
        .find(|w| !crate::launch::is_assignment(w) && w != "exec")?;
    if program.contains(|c: char| "$`\\*?[~(){}<>|;&".contains(c)) {
        return None;
    }
    let found = if program.contains('/') {
        is_executable(Path::new(&program))
    } else {
        // Without PATH the shell searches a default of its own: left to it. An empty entry is
        // the working directory, to the shell as here.
        let path = std::env::var_os("PATH")?;
        std::env::split_paths(&path)
            .map(|d| {
                if d.as_os_str().is_empty() {
                    ".".into()
                } else {
                    d
                }
            })
            .any(|d| is_executable(&d.join(&program)))
    };
    (!found).then_some(program)
}

/// Writes the report where the flags ask (file, figures) and prints it, as JSON or as text.
fn write_report(
    args: &RunCommandArgs,
    ctx: &RunContext,
    report: &crate::report::run::RunReport,
) -> Result<(), CliError> {
    let json = serde_json::to_string_pretty(report).unwrap_or_default();
    if let Some(path) = &args.report {
        write_atomically(path, format!("{json}\n").as_bytes())?;
    }
    let mut figures = FigureWriter::new();
    if let Some(dir) = &args.plot_dir {
        write_run_figures(&mut figures, dir, ctx, report)?;
    }
    if args.json {
        emit(&format!("{json}\n"))?;
    } else {
        let mut text = crate::report::run::run_text(ctx, report);
        if let Some(line) = figures.summary_line() {
            text.push_str(&format!("{line}\n"));
        }
        emit(&text)?;
    }
    Ok(())
}

/// The figures of a real-loop run: its report has no trajectory (the plant does not send one
/// back), so these are the real delays and the per-hop latencies.
fn write_run_figures(
    figures: &mut FigureWriter,
    dir: &Path,
    ctx: &RunContext,
    report: &crate::report::run::RunReport,
) -> Result<(), CliError> {
    use crate::figures::run_plot::{real_delays, LatencyFigure, RealDelayFigure};
    let delays = real_delays(report);
    let title = format!(
        "real delay of each impulse: {}, tau = {}, speed {}",
        report.trigger, ctx.scenario.tau, ctx.settings.speed
    );
    let svg = RealDelayFigure::of(&title, report, &delays).to_svg();
    figures.write_both(dir, "real-delay", &svg)?;
    let title = format!(
        "one-way latency per hop: run {} at speed {}",
        ctx.settings.run_id, ctx.settings.speed
    );
    let hops = LatencyFigure::hops_of(report);
    let svg = LatencyFigure {
        title: &title,
        hops: &hops,
    }
    .to_svg();
    Ok(figures.write_both(dir, "latency", &svg)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The program is the shell's first word after the assignments, quotes removed; a line the
    /// shell expands or cannot split is the shell's to judge.
    #[test]
    fn a_missing_program_is_found_in_the_words_the_shell_would_split() {
        let missing = |command: &str| missing_program(command);
        assert_eq!(
            missing("'./no such plant' --fast").as_deref(),
            Some("./no such plant")
        );
        assert_eq!(
            missing("A='1 2' exec /nonexistent/plant").as_deref(),
            Some("/nonexistent/plant")
        );
        assert_eq!(missing("/bin/sh -c 'exit 0'"), None);
        for left_to_the_shell in ["$HOME/plant", "./plant*", "'./open quote", "`which p`"] {
            assert_eq!(missing(left_to_the_shell), None, "{left_to_the_shell}");
        }
    }
}

//! The `main` of the three role binaries, written once: the command line, validation into the
//! run's context, where the process runs (CPU pinning), and the report printed at the end.

use crate::error::{with_causes, RoleError};
use crate::lifecycle::RoleRun;
use crate::report::{write_histograms, ProcessReport, ProcessStatus};
use clap::Parser;
use etic_common::ipc::run::{quiet_transport_logs, HostTag, RunArgs, RunContext, WaitStrategy};
use etic_common::ipc::{clock, journal, ports, signals};
use etic_spec::resolve::{ResolvedRun, RunFlags};
use etic_spec::role::Role;
use etic_spec::scenario::ScenarioArgs;
use std::path::PathBuf;
use std::process::ExitCode;

/// Command line of the `plant`, `trigger` and `actuator` binaries.
#[derive(Debug, Parser)]
pub struct RoleCli {
    #[command(flatten)]
    scenario: ScenarioArgs,
    #[command(flatten)]
    run: RunArgs,
    /// Print the process report as one JSON document on stdout when the run ends.
    #[arg(long)]
    json: bool,
    /// Write each histogram as HdrHistogram percentile-distribution text (`.hgrm`) into DIR.
    #[arg(long, value_name = "DIR")]
    histograms: Option<PathBuf>,
    /// Message faults, repeatable: CHANNEL:SPEC (see `etic simulate --help`); each process
    /// injects those of the channel it sends on. Every process of a run must be given the same
    /// (`etic run` hands its children one run spec, `--spec FILE`, that holds them all).
    #[arg(long, value_name = "CHANNEL:SPEC")]
    fault: Vec<String>,
    /// Append one JSON line per event to FILE, written so that it survives a SIGKILL (`etic run`
    /// gives each process one, and restarts a killed process with --resume).
    #[arg(long, value_name = "FILE")]
    journal: Option<PathBuf>,
    /// Go on from the journal of this role's killed predecessor instead of starting the run: the
    /// plant from the state after its last impulse, on the run's clock; the trigger with its event
    /// count and the impulse it was waiting for.
    #[arg(long, requires = "journal")]
    resume: bool,
    /// Which replica of the trigger or the actuator this process is, from 0, below the run's
    /// --replicas (`etic run` gives each its own).
    #[arg(long, default_value_t = 0)]
    replica: u32,
    /// Record the run's channels (every process's messages, not only this one's) to FILE.mcap,
    /// with this process's report attached; give it to one process of a run started by hand
    /// (`etic run --record` records from the launcher).
    #[arg(long, value_name = "FILE.mcap")]
    record: Option<PathBuf>,
    /// The host this process stands on when one machine plays several: the processes given one
    /// tag meet in their own iceoryx2 domain and see no other's shared memory, as on separate
    /// machines, and a bridge carries the channels between them (1 to 8 lowercase letters and
    /// digits) [default: none, the machine is the host].
    #[arg(long, value_name = "TAG", value_parser = |t: &str| HostTag::new(t))]
    host: Option<HostTag>,
}

/// The body of a role binary: parses flags, validates, places the process, runs `body` and prints
/// the report. `body` returns the report, the histograms, and the error that ended the run early,
/// if any (what [`crate::lifecycle::run_role`] returns).
pub fn role_main<P, F>(role: Role, body: F) -> ExitCode
where
    P: serde::Serialize,
    F: FnOnce(&RunContext) -> RoleRun<P>,
{
    let cli = match RoleCli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return refuse_flags(role, &e),
    };
    // Every process of a run certifies a formula plant by boxes alone, so all reach the same
    // constants (a time budget is refused).
    etic_model::formula_plant::certify_by_boxes_only();
    let mut ctx = match validate(&cli, role) {
        Ok(run) => match RunContext::of(run) {
            Ok(ctx) => ctx.on_host(cli.host.clone()),
            Err(e) => {
                etic_common::eprintln_whole!("{}: {e}", role.as_str());
                return ExitCode::from(e.exit_code());
            }
        },
        Err(e) => {
            etic_common::eprintln_whole!("{}: {}", role.as_str(), with_causes(&e));
            return ExitCode::from(e.exit_code());
        }
    };
    if let Some(dir) = cli
        .histograms
        .as_ref()
        .filter(|d| d.exists() && !d.is_dir())
    {
        etic_common::eprintln_whole!(
            "{}: --histograms {}: exists and is not a directory",
            role.as_str(),
            dir.display()
        );
        return ExitCode::from(2);
    }
    install_signal_and_log_handlers();
    ctx.journal = cli.journal.clone().map(|path| journal::JournalTarget {
        path,
        resume: cli.resume,
    });
    ctx.replica = cli.replica;
    // Before the process is pinned: the recorder's threads keep the CPUs the process was given,
    // and do not take the pinned role's.
    let mut recording = match cli.record.as_ref().map(|path| start_recording(path, &ctx)) {
        Some(Err(e)) => {
            etic_common::eprintln_whole!("{}: {e}", role.as_str());
            return ExitCode::from(if e.is_bad_input() { 2 } else { 3 });
        }
        Some(Ok(recording)) => Some(recording),
        None => None,
    };
    place_process(role, &ctx);
    let scheduling = clock::scheduling_of_this_thread();
    let (mut report, histograms, error) = body(&ctx);
    report.scheduling = Some(scheduling);
    report.certified = crate::report::CertifiedConstants::of(&ctx.scenario.plant);
    let recorded = recording.as_mut().map(etic_record::Recording::stop);
    report.stop_signal = signals::stop_signal();
    // The last process of a run to leave takes the run's domain segment with it.
    ports::remove_domain_if_unused::<iceoryx2::prelude::ipc::Service>(&ctx);
    report.add_histograms(&histograms);
    report.cpu_seconds = Some(clock::process_cpu_seconds());
    let failure_code = settle_error(role, &mut report, error.as_ref());
    let mut code = failure_code;
    if let Some(dir) = &cli.histograms {
        if let Err(e) = write_histograms(dir, &ctx.process_name(role), &histograms) {
            etic_common::eprintln_whole!(
                "{}: writing histograms to {}: {e}",
                role.as_str(),
                dir.display()
            );
            code = code.max(3);
        }
    }
    if let Some(recording) = recording {
        let counts = recording.counts();
        let json = serde_json::to_string_pretty(&report).unwrap_or_default();
        match recorded
            .unwrap_or(Ok(()))
            .and_then(|()| recording.finish(json.as_bytes()))
        {
            Ok(path) => etic_common::eprintln_whole!(
                "{}: recorded {} messages to {} ({} the recorder's queue dropped)",
                role.as_str(),
                counts.messages.values().sum::<u64>(),
                path.display(),
                counts.queue_drops
            ),
            Err(e) => {
                etic_common::eprintln_whole!("{}: {e}", role.as_str());
                code = code.max(3);
            }
        }
    }
    print_report(&cli, role, &report, failure_code == 0);
    ExitCode::from(code)
}

fn start_recording(
    path: &std::path::Path,
    ctx: &RunContext,
) -> Result<etic_record::Recording, etic_record::RecordError> {
    let spec = ctx.spec().to_toml();
    etic_record::Recording::start::<iceoryx2::prelude::ipc::Service>(path, ctx, &spec, None)
}

/// Help and version are printed (exit 0); any other flag error is one line, exit 2.
fn refuse_flags(role: Role, e: &clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
        let _ = e.print();
        return ExitCode::SUCCESS;
    }
    let message = etic_common::causes::clap_one_line(&e.render().to_string());
    etic_common::eprintln_whole!("{}: {message}", role.as_str());
    ExitCode::from(2)
}

/// The run the flags (and the run spec they name) describe, with the launcher's pre-run checks.
fn validate(cli: &RoleCli, role: Role) -> Result<ResolvedRun, RoleError> {
    let run = ResolvedRun::resolve(RunFlags {
        scenario: &cli.scenario,
        run: &cli.run,
        faults: &cli.fault,
        kills: &[],
        pauses: &[],
    })?;
    // The three processes of a run meet by its id: a fixed default would be a name another user
    // could guess and block (see `RunId::fresh`), and a fresh one per process would meet no peer.
    if !run.run_id_given {
        return Err(RoleError::NoRunId);
    }
    // A role started by hand gets the launcher's pre-run checks too: a speed or sample interval
    // the loop cannot serve is refused here, not found out after a stall.
    run.settings
        .check_servable(&run.scenario, run.sample_interval_given)?;
    if run.settings.realtime {
        if let Some(why) = clock::realtime_refusal() {
            return Err(RoleError::RealtimeRefused(why));
        }
    }
    let replicas = run.settings.replicas_of(role);
    if cli.replica >= replicas {
        return Err(RoleError::NoSuchReplica {
            replica: cli.replica,
            replicas,
        });
    }
    Ok(run)
}

fn install_signal_and_log_handlers() {
    signals::install_stop_handler();
    quiet_transport_logs();
    clock::tighten_timer_slack();
}

/// Where the process runs, and how it is scheduled. The plant and the actuator both spin around
/// each impulse. On one core the one that wakes second waits out the other's scheduler slice (fire
/// errors of milliseconds at speed 100: docs/real-loop.md, "Wait strategies"), so the actuator gets
/// a core of its own and the plant shares the other with the trigger, which only blocks; both
/// spinners get the scheduler's favour. With replicas, replica `i` of the trigger and of the
/// actuator runs on CPU `i`, so that a stall of one CPU leaves the other's pair on time; the plant
/// stays on CPU 0, and its shadow (`--plant-replicas 2`) runs on CPU 1. Blocking waits need none of
/// it, but for the replicas' spread.
///
/// The favour goes to the actuators and to a plant without a shadow, which spins around impulses
/// with one actuator (with two it does not, but favoured it took less CPU for the same
/// violations). A plant and its shadow never spin (see `PlantLoop::run`), and each shares its
/// CPU with a trigger and an actuator: favoured, their every wake took the CPU from the trigger
/// in the middle of a detection, and at speed 300 most impulses came late (`etic-bench loop
/// --speeds 300 --replicas 2,2/1`, with and without: docs/benchmarks.md).
fn place_process(role: Role, ctx: &RunContext) {
    let blocking = ctx.settings.wait == WaitStrategy::Block;
    // Replicas are spread over the CPUs whatever the wait: their point is that one CPU's stall
    // leaves the other's pair running. A blocking plant without a shadow may run anywhere.
    if blocking
        && ctx.settings.replicas_of(role) == 1
        && (role == Role::Plant || ctx.settings.replicas == 1)
    {
        return;
    }
    let index = match role {
        _ if ctx.settings.replicas_of(role) > 1 => ctx.replica as usize,
        Role::Plant => 0,
        Role::Actuator => 1,
        Role::Trigger => 0,
    };
    // One allowed CPU: nothing to spread over, and the process runs where it may.
    if clock::allowed_cpus().len() >= 2 {
        if let Err(e) = clock::pin_to_cpu(index) {
            etic_common::eprintln_whole!("{}: running unpinned: {e}", role.as_str());
        }
    }
    if is_favoured(role, ctx) {
        clock::favour_this_process();
    }
    // Checked before the run began (`validate`); a refusal now would be another process's
    // doing, and the report's `scheduling` says what the role got.
    if ctx.settings.realtime {
        if let Err(e) = clock::make_this_thread_realtime() {
            etic_common::eprintln_whole!("{}: running without SCHED_FIFO: {e}", role.as_str());
        }
    }
}

/// Whether `role` gets the scheduler's favour (see `place_process`).
fn is_favoured(role: Role, ctx: &RunContext) -> bool {
    if ctx.settings.wait == WaitStrategy::Block {
        return false;
    }
    match role {
        Role::Actuator => true,
        Role::Plant => ctx.settings.replicas_of(Role::Plant) == 1,
        Role::Trigger => false,
    }
}

/// Puts the error that ended the run into the report and says it on stderr; the exit code.
fn settle_error<P>(role: Role, report: &mut ProcessReport<P>, error: Option<&RoleError>) -> u8 {
    let Some(e) = error else {
        return 0;
    };
    // An error the stop caused is no error (`run_role` judged it when it came).
    let message = with_causes(e);
    etic_common::eprintln_whole!("{}: {message}", role.as_str());
    report.status = ProcessStatus::Failed { message };
    e.exit_code()
}

/// The report as one JSON line on stdout (`--json`), or a summary line on stderr after a run
/// that went well (after a failure, the error's line has said it all).
fn print_report<P: serde::Serialize>(
    cli: &RoleCli,
    role: Role,
    report: &ProcessReport<P>,
    went_well: bool,
) {
    if cli.json {
        // A launcher that died (its children are then stopped by their death signal) has closed
        // the pipe: the report has no reader left, and that is no reason to panic.
        use std::io::Write;
        let json = serde_json::to_string(report).unwrap_or_else(|_| "{}".to_string());
        let _ = writeln!(std::io::stdout(), "{json}");
    } else if went_well {
        etic_common::eprintln_whole!(
            "{} (pid {}): {:?}; {}",
            role.as_str(),
            report.pid,
            report.status,
            latency_line(&report.latency)
        );
    }
}

fn latency_line(
    latency: &std::collections::BTreeMap<String, etic_common::ipc::latency::LatencySummary>,
) -> String {
    latency
        .iter()
        .map(|(k, s)| format!("{k} p50 {} p99 {} max {}", s.p50, s.p99, s.max))
        .collect::<Vec<_>>()
        .join("; ")
}

//! `etic run`: launches plant, trigger and actuator as child processes (with `--hosts`, in two
//! host domains with a bridge on each), watches them, carries out the scheduled process faults
//! (kill and restart, pause and continue), reaps them and cleans what a dead one left in shared
//! memory. Here the launch itself; in parts: where the binaries are ([`binaries`]), one child's
//! life ([`child`]), the supervision of all of them ([`supervisor`]), the journals followed
//! ([`journals`]), the bridges and a plant command's shell line, the cleanup that knows
//! iceoryx2's file layout ([`cleanup`]), and what the launcher saw ([`outcome`]), from which
//! the run report is built.

mod binaries;
mod bridges;
mod child;
mod cleanup;
mod error;
mod journals;
mod outcome;
mod plant_command;
mod supervisor;

pub use binaries::{find_binary, is_executable, role_binary, BRIDGE_BINARY};
pub use bridges::{refuse_a_socket_path_too_long, BridgeLink, BRIDGE_SOCKET};
pub use child::die_with_parent;
pub use cleanup::clean_run_resources;
pub use error::LaunchError;
pub(crate) use journals::JournalWatch;
pub use journals::{JournalAccounting, LiveStatus};
pub use outcome::{
    BridgeOutcome, ChildOutcome, ChildReport, LaunchOutcome, NetworkOutcome, OutputDropped,
    ProcessFaultRecord,
};
pub use plant_command::{is_assignment, REPORT_ENV, WIRE_CARD_ENV};
pub use supervisor::standby::{ReplicaCrash, RESTART_REJOIN_WALL_S};

use bridges::BridgeLaunch;
use etic_common::ipc::bridge_report::HostSide;
use etic_common::ipc::clock::monotonic_ns;
use etic_common::ipc::run::RunContext;
use etic_spec::role::Role;
use iceoryx2::prelude::*;
use plant_command::PlantCommand;
use std::path::Path;
use supervisor::Supervisor;

/// The domain of each host of a run of two hosts, then the run's own (the launcher's); the
/// run's own alone otherwise.
pub fn run_domains(ctx: &RunContext) -> Vec<RunContext> {
    let mut domains = Vec::new();
    if ctx.settings.hosts {
        for side in HostSide::BOTH {
            let tag = etic_common::ipc::run::HostTag::new(side.as_str()).expect("a valid tag");
            domains.push(ctx.clone().on_host(Some(tag)));
        }
    }
    domains.push(ctx.clone());
    domains
}

/// Launches the three roles for `ctx`, carries out `process_faults`, waits for them and reaps
/// them.
///
/// The children share the launcher's process group, so a Ctrl-C at the terminal reaches all of
/// them; a SIGINT or SIGTERM sent to the launcher alone is forwarded.
///
/// `on_status` is called about every 100 ms with what the loop has done so far.
pub fn launch(
    ctx: &RunContext,
    histograms: Option<&Path>,
    on_status: &mut dyn FnMut(&LiveStatus),
) -> Result<LaunchOutcome, LaunchError> {
    Ok(launch_recorded(
        ctx,
        histograms,
        None,
        None,
        BridgeLink::UnixSocket,
        on_status,
    )?
    .0)
}

/// As [`launch`], recording the run's messages to `record` (an MCAP file) when given: the
/// recording joins the channels before the roles start, and is handed back stopped, for the
/// caller to add the run's records and report and finish. With `plant_command`, that command
/// runs the plant in place of etic's (see [`PlantCommand`]). Across hosts the bridges meet on
/// `bridge_link`.
pub fn launch_recorded(
    ctx: &RunContext,
    histograms: Option<&Path>,
    record: Option<&Path>,
    plant_command: Option<&str>,
    bridge_link: BridgeLink,
    on_status: &mut dyn FnMut(&LiveStatus),
) -> Result<(LaunchOutcome, Option<etic_record::Recording>), LaunchError> {
    let process_faults = &ctx.process_faults;
    // First what the user can fix by what they typed (TMPDIR, a run id in use), and before any
    // iceoryx2 resource exists.
    let journals = crate::run_dir::RunDir::create(&ctx.settings.run_id)?;
    // What runs of any id left when their processes were killed (a launcher's recorder, a
    // benchmark) goes before this run makes anything.
    etic_common::ipc::dead_runs::sweep_dead_runs(&ctx.config);
    let binaries = Role::ALL
        .iter()
        .filter(|&&r| r != Role::Plant || plant_command.is_none())
        .map(|&r| role_binary(r).map(|p| (r, p)))
        .collect::<Result<Vec<_>, _>>()?;
    let run_flags = run_flags(ctx, &journals)?;
    let args = role_args(&run_flags, histograms);
    let bridges = if ctx.settings.hosts {
        Some(BridgeLaunch::prepare(&run_flags, &journals, bridge_link)?)
    } else {
        None
    };
    let foreign_plant = plant_command
        .map(|command| PlantCommand::prepare(command, ctx, &journals))
        .transpose()?;
    let cpu_before = self_cpu_seconds();
    // After the run directory: its lock says the run id is this run's alone, so the recording
    // joins no other run's channels.
    let mut recording = match record {
        Some(path) => Some(etic_record::Recording::start::<ipc::Service>(
            path,
            ctx,
            &ctx.spec().to_toml(),
            Some(journals.path().join(etic_record::recording::STATUS_FILE)),
        )?),
        None => None,
    };
    // Every child, restarts included, is spawned from here, on the thread that called `launch`,
    // which lives as long as the loop runs: the children's death signal follows that thread.
    let mut supervisor = match Supervisor::spawn_roles(
        ctx,
        &journals,
        binaries,
        args,
        process_faults,
        foreign_plant,
        bridges,
    ) {
        Ok(supervisor) => supervisor,
        Err(e) => {
            if let Some(recording) = recording {
                recording.abandon();
                // The recorder made the run's first iceoryx2 resources: nothing of them stays.
                clean_run_resources(ctx);
            }
            return Err(e);
        }
    };
    while supervisor.poll_children() {
        let now = monotonic_ns();
        supervisor.follow_journals(now, on_status);
        supervisor.apply_due_process_faults(now);
        supervisor.resume_paused(now);
        supervisor.forward_stop_request(now);
        supervisor.check_overall_deadline(now);
        supervisor.stop_all_after_failure(now);
        supervisor.kill_after_grace(now);
        std::thread::sleep(supervisor.tick());
    }
    // Before the run's shared memory is cleaned: the recorder's ports are the last of the run.
    let stopped = recording.as_mut().map(etic_record::Recording::stop);
    let mut outcome = supervisor.collect();
    drop(journals);
    if let Some(Err(e)) = stopped {
        outcome
            .failure
            .get_or_insert(format!("the recording failed: {e}"));
    }
    outcome.launcher_cpu_seconds = self_cpu_seconds() - cpu_before;
    outcome.plant_command = plant_command.map(str::to_string);
    Ok((outcome, recording))
}

fn self_cpu_seconds() -> f64 {
    etic_common::ipc::clock::process_cpu_seconds()
}

/// The flags that name the run, which every role and bridge gets: its spec, one file that holds
/// all of it (scenario, settings, faults), and its id.
fn run_flags(
    ctx: &RunContext,
    journals: &crate::run_dir::RunDir,
) -> Result<Vec<String>, LaunchError> {
    let spec_file = journals
        .write_file("run.toml", ctx.spec().to_toml().as_bytes())
        .map_err(|source| LaunchError::JournalDir {
            path: journals.path().join("run.toml").display().to_string(),
            source,
        })?;
    // The run id is in the spec too; on the command line as well, it lets `ps` and `pgrep`
    // tell which run a process belongs to.
    Ok(vec![
        "--spec".to_string(),
        spec_file.display().to_string(),
        "--run-id".into(),
        ctx.settings.run_id.to_string(),
    ])
}

/// The flags every role gets: the run's, and where its report and histograms go.
fn role_args(run_flags: &[String], histograms: Option<&Path>) -> Vec<String> {
    let mut args = run_flags.to_vec();
    args.push("--json".into());
    if let Some(dir) = histograms {
        args.extend(["--histograms".into(), dir.display().to_string()]);
    }
    args
}

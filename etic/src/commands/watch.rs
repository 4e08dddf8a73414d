//! `etic watch`: a running loop seen from another terminal, read-only. Without a run id it lists
//! the live runs; with one it attaches an observer (the loop never waits for it) and shows the
//! last seconds of the run, refreshed, until the run ends.
//!
//! A plain refreshing view rather than a terminal-UI crate: a dozen figures need no widgets, the
//! same text serves a terminal (redrawn in place) and a log (a block per refresh), and a UI crate
//! would be the largest dependency of the workspace for it.

use super::*;
use crate::watch::{render, WatchLine, WatchStats, Watcher};
use etic_common::ipc::clock::monotonic_ns;
use iceoryx2::prelude::ipc;
use serde::Serialize;
use std::io::IsTerminal;

/// Flags of `etic watch`.
#[derive(Debug, Args)]
pub struct WatchArgs {
    /// The run to watch (its `--run-id`); without it, the live runs are listed.
    #[arg(value_name = "RUN-ID")]
    run_id: Option<String>,
    /// JSON lines on stdout: one document per refresh (and per listing), for scripts.
    #[arg(long)]
    json: bool,
    /// Seconds between two refreshes.
    #[arg(
        long,
        allow_hyphen_values = true,
        default_value_t = 1.0,
        value_name = "S"
    )]
    interval: f64,
    /// The last seconds the rates and latencies are taken over.
    #[arg(
        long,
        allow_hyphen_values = true,
        default_value_t = 5.0,
        value_name = "S"
    )]
    window: f64,
}

/// A live run as `etic watch` lists it.
#[derive(Debug, Serialize)]
struct ListedRun {
    run_id: String,
    launcher_pid: u32,
    processes: Vec<Process>,
    summary: String,
}

/// One process of a live run.
#[derive(Debug, Serialize)]
struct Process {
    name: String,
    pid: u32,
}

/// Runs `etic watch`.
pub(super) fn run(args: &WatchArgs) -> Result<u8, CliError> {
    for (flag, value) in [("--interval", args.interval), ("--window", args.window)] {
        if !(value.is_finite() && (0.01..=3600.0).contains(&value)) {
            return Err(CliError::BadWatch(format!(
                "{flag} {}: expected seconds between 0.01 and 3600",
                etic_model::short_number::short(value)
            )));
        }
    }
    etic_common::ipc::run::quiet_transport_logs();
    etic_common::ipc::signals::install_stop_handler();
    match &args.run_id {
        None => list(args),
        Some(id) => watch(args, id),
    }
}

/// The run's context: from the spec its launcher wrote when it has one, else from the id alone
/// (a run started by hand: its channels, not its parameters).
fn context_of(
    id: &str,
    live: Option<&crate::run_dir::LiveRun>,
) -> Result<(RunContext, Option<f64>, Option<PathBuf>), CliError> {
    let bad = |detail: String| CliError::BadWatch(format!("run id {id}: {detail}"));
    let dir = live.map(|r| r.dir.clone());
    let spec = dir
        .as_ref()
        .map(|d| d.join("run.toml"))
        .filter(|p| p.is_file());
    let resolved = match &spec {
        Some(path) => {
            let path = path.display().to_string();
            ResolvedRun::from_flags(&["--spec", &path, "--run-id", id])
        }
        None => ResolvedRun::from_flags(&["--run-id", id]),
    }
    .map_err(|e| bad(e.to_string()))?;
    let tau_max = spec
        .is_some()
        .then(|| resolved.scenario.analysis().tau_max)
        .flatten();
    Ok((RunContext::of(resolved)?, tau_max, dir))
}

/// The live run's processes, by the nodes of its channels: `(name, pid)`.
fn processes_of(ctx: &RunContext) -> Vec<(String, u32)> {
    let mut found = Vec::new();
    let _ = iceoryx2::node::Node::<ipc::Service>::list(&ctx.config, |state| {
        if let iceoryx2::node::NodeState::Alive(view) = &state {
            use iceoryx2::node::NodeView;
            let name = view
                .details()
                .as_ref()
                .map(|d| d.name().to_string())
                .unwrap_or_default();
            let pid = view
                .id()
                .pid::<ipc::Service>()
                .map_or(0, |p| p.value() as u32);
            let prefix = format!("etic-{}-", ctx.settings.run_id);
            if let Some(process) = name.strip_prefix(&prefix) {
                found.push((process.to_string(), pid));
            }
        }
        iceoryx2::prelude::CallbackProgression::Continue
    });
    found.sort();
    found
}

fn list(args: &WatchArgs) -> Result<u8, CliError> {
    let mut runs = Vec::new();
    for live in crate::run_dir::live_runs() {
        let Ok((ctx, _, _)) = context_of(&live.id, Some(&live)) else {
            continue;
        };
        runs.push(ListedRun {
            summary: ctx.spec().summary(),
            processes: processes_of(&ctx)
                .into_iter()
                .map(|(name, pid)| Process { name, pid })
                .collect(),
            run_id: live.id,
            launcher_pid: live.pid,
        });
    }
    if args.json {
        print_json(&serde_json::json!({ "runs": runs }))?;
        return Ok(0);
    }
    let mut text = String::new();
    if runs.is_empty() {
        text.push_str(
            "no live etic run of this user (etic watch RUN-ID attaches to one started by hand)\n",
        );
    }
    for r in &runs {
        let processes: Vec<String> = r
            .processes
            .iter()
            .map(|p| format!("{} {}", p.name, p.pid))
            .collect();
        text.push_str(&format!(
            "{}  launcher {}  {}\n  {}\n",
            r.run_id,
            r.launcher_pid,
            processes.join(", "),
            r.summary
        ));
    }
    emit(&text)?;
    Ok(0)
}

fn watch(args: &WatchArgs, id: &str) -> Result<u8, CliError> {
    let live = crate::run_dir::live_runs().into_iter().find(|r| r.id == id);
    let (ctx, tau_max, dir) = context_of(id, live.as_ref())?;
    // Looked for before a node is made: a node would leave the id's shared memory behind.
    let exists = |channel| etic_common::ipc::tap::channel_exists::<ipc::Service>(&ctx, channel);
    if !exists(etic_common::ipc::run::STATE_CHANNEL) {
        return Err(CliError::BadWatch(format!(
            "run id {id}: no running run has that id (`etic watch` lists the live runs)"
        )));
    }
    // The roles make the channels one after the other: a watcher that comes between waits.
    let start = monotonic_ns();
    let channels = [
        etic_common::ipc::run::SNAPSHOT_CHANNEL,
        etic_common::ipc::run::IMPULSE_CHANNEL,
    ];
    while !channels.iter().all(|c| exists(c)) {
        if monotonic_ns() - start > 5_000_000_000 {
            return Err(CliError::WatchFailed(format!(
                "run {id} has its state channel but not its snapshot and impulse channels after 5 s"
            )));
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let watched = attach_within(&ctx, start, 5_000_000_000)
        .map_err(|e| {
            CliError::WatchFailed(format!(
                "attaching to run {id}: {}",
                etic_common::causes::with_causes(&e)
            ))
        })
        .and_then(|watcher| {
            // Follows on CPU time the loop leaves, as the recorder does; attached first at the
            // normal class (three ports opened once), or on a busy machine an idle-class
            // watcher gets its first slice only after a short run has ended and finds its
            // channels gone.
            etic_common::ipc::clock::defer_this_thread();
            follow(args, (&ctx, tau_max, dir.as_deref()), &watcher)
        });
    // The watcher may be the run's last process to leave: it takes the run's domain with it.
    etic_common::ipc::ports::remove_domain_if_unused::<ipc::Service>(&ctx);
    watched
}

/// Attaches to the run's channels, tried again until `limit_ns` after `start_ns`: a channel
/// that a role is still creating is seen to exist before it can be opened (`DoesNotExist` on
/// open), which a watcher started with the run meets on a loaded machine.
fn attach_within(
    ctx: &RunContext,
    start_ns: u64,
    limit_ns: u64,
) -> Result<Watcher<ipc::Service>, etic_common::ipc::ports::ConnectError> {
    loop {
        match Watcher::<ipc::Service>::attach(ctx) {
            Ok(watcher) => return Ok(watcher),
            Err(_) if monotonic_ns() - start_ns < limit_ns => {
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            Err(e) => return Err(e),
        }
    }
}

/// Shows the watched run, refreshed, until it ends or the watcher is interrupted.
fn follow(
    args: &WatchArgs,
    (ctx, tau_max, dir): (&RunContext, Option<f64>, Option<&Path>),
    watcher: &Watcher<ipc::Service>,
) -> Result<u8, CliError> {
    // The recorder's status, when the run is recorded: its launcher's run directory holds it.
    let status = dir.map(|d| d.join(etic_record::recording::STATUS_FILE));
    let recorder = || {
        let text = std::fs::read(status.as_ref()?).ok()?;
        serde_json::from_slice::<etic_record::recording::RecorderStatus>(&text).ok()
    };
    let id = ctx.settings.run_id.to_string();
    let id = id.as_str();
    let summary = watcher
        .summary()
        .map(str::to_string)
        .unwrap_or_else(|| ctx.spec().summary());
    let terminal = !args.json && std::io::stdout().is_terminal();
    let interval_ns = (args.interval * 1e9) as u64;
    let drain = etic_record::recording::drain_period(ctx);
    let mut stats = WatchStats::new(id, tau_max, (args.window * 1e9) as u64, monotonic_ns());
    let mut next_line = monotonic_ns() + interval_ns;
    let mut drawn = (0, None);
    // A run `etic run` launched keeps journals in its directory: the totals from its start.
    let mut journals = dir.map(|d| crate::launch::JournalWatch::new(d, &ctx.settings));
    // A recorded run's channels exist before its roles do (the recorder makes them): the run
    // is gone only once a process of it was seen and none is left.
    let mut seen_a_process = false;
    loop {
        watcher
            .drain(&mut stats)
            .map_err(|e| CliError::WatchFailed(etic_common::causes::with_causes(&e)))?;
        let now = monotonic_ns();
        let interrupted = etic_common::ipc::signals::stop_requested();
        if now >= next_line || stats.ended() || interrupted {
            let running = !processes_of(ctx).is_empty();
            // A sample counts as a process seen: a watcher attached late on a loaded machine
            // may first look after the run's processes are gone, and would wait for ever.
            seen_a_process |= running || stats.heard_from_the_run();
            if !stats.ended() && seen_a_process && !running {
                stats.run_gone();
            }
            let mut line = stats.line(now);
            line.recorder = recorder();
            if let Some(journals) = journals.as_mut() {
                journals.poll();
                // A plant of the user's own keeps no journal of the impulses it applied.
                if journals.plant_journals() {
                    line.count_from_run_start(journals.status());
                }
            }
            drawn = show(&line, &summary, args.json, terminal, drawn)?;
            if line.ended || interrupted {
                return Ok(0);
            }
            next_line = now + interval_ns;
        }
        std::thread::sleep(drain.min(std::time::Duration::from_nanos(interval_ns)));
    }
}

/// Prints one refresh; on a terminal it redraws the previous one in place. `drawn` is the rows
/// the last refresh drew and the width it fitted them to; a terminal whose width changed since
/// has re-wrapped those rows, so it is cleared instead.
fn show(
    line: &WatchLine,
    summary: &str,
    json: bool,
    terminal: bool,
    drawn: (usize, Option<usize>),
) -> Result<(usize, Option<usize>), CliError> {
    if json {
        let text = serde_json::to_string(line).unwrap_or_default();
        emit(&format!("{text}\n"))?;
        return Ok((0, None));
    }
    let width = terminal.then(terminal_width);
    let text = render(line, summary, width);
    let redraw = match drawn {
        (0, _) => String::new(),
        _ if !terminal => String::new(),
        (rows, w) if w == width => format!("\x1b[{rows}A\x1b[J"),
        _ => "\x1b[H\x1b[2J".to_string(),
    };
    emit(&format!("{redraw}{text}"))?;
    Ok((text.lines().count(), width))
}

/// The columns of the terminal on stdout: its window size, else `$COLUMNS`, else 80.
fn terminal_width() -> usize {
    // SAFETY: TIOCGWINSZ fills the winsize we own; on error it is left zeroed.
    let columns = unsafe {
        let mut size: libc::winsize = std::mem::zeroed();
        libc::ioctl(libc::STDOUT_FILENO, libc::TIOCGWINSZ, &mut size);
        size.ws_col as usize
    };
    if columns > 0 {
        return columns;
    }
    std::env::var("COLUMNS")
        .ok()
        .and_then(|c| c.trim().parse().ok())
        .filter(|&c: &usize| c > 0)
        .unwrap_or(80)
}

//! What a run leaves in shared memory and under iceoryx2's root when its processes die: dead
//! nodes removed through iceoryx2's API, and what only its file layout shows (nodes half made,
//! files no node holds any more) removed by name, in each of the run's domains.

use super::run_domains;
use etic_common::ipc::dead_runs::LiveHoldings;
use etic_common::ipc::run::{resource_prefix, RunContext};
use iceoryx2::prelude::*;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// Removes the ports and nodes that dead processes of the run left behind, in each of its
/// domains; returns how many.
pub(super) fn clean_dead_nodes(ctx: &RunContext) -> u64 {
    let mut cleaned = 0;
    for domain in run_domains(ctx) {
        let _ = Node::<ipc::Service>::list(&domain.config, |state| {
            if let NodeState::Dead(view) = state {
                if view.try_remove_stale_resources().is_ok() {
                    cleaned += 1;
                }
            }
            CallbackProgression::Continue
        });
    }
    cleaned
}

/// The run's files under `dir` and its subdirectories down to `depth` levels, by name prefix.
fn files_with_prefix(dir: &Path, prefix: &str, depth: u32, found: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.flatten() {
        let path = entry.path();
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        if is_dir && depth > 0 {
            files_with_prefix(&path, prefix, depth - 1, found);
        } else if entry.file_name().to_string_lossy().starts_with(prefix) {
            found.push(path);
        }
    }
}

/// The run's files in /dev/shm and under iceoryx2's root directory (node details and service
/// descriptions, `ROOT/{nodes/ID,services}/PREFIX*` in the user's private root).
fn run_files(ctx: &RunContext) -> Vec<PathBuf> {
    let prefix = resource_prefix(&ctx.settings.run_id);
    let mut found = Vec::new();
    files_with_prefix(Path::new("/dev/shm"), &prefix, 0, &mut found);
    let root = Path::new(ctx.config.global.root_path().as_str()).to_path_buf();
    files_with_prefix(&root, &prefix, 2, &mut found);
    found
}

/// Removes what nodes that died while being created left: iceoryx2 writes a node's details
/// (`nodes/ID/PREFIXnode.details`) before its monitoring token (`nodes/PREFIXID.node_monitor*`),
/// so a process killed in between (a `--kill` that lands on a process just restarted) leaves
/// details that no node list shows, or a dead node whose half-written details send
/// `try_remove_stale_resources` to iceoryx2's global configuration instead of the run's, where it
/// finds nothing to remove. Such a node never opened a port, so its files are all there is. Only
/// safe once no process of the run is left: a node being created looks the same.
fn remove_half_made_nodes(ctx: &RunContext) -> u64 {
    let (mut keep, mut stale) = (HashSet::new(), HashSet::new());
    let _ = Node::<ipc::Service>::list(&ctx.config, |state| {
        let id = state.node_id().value().to_string();
        // A dead node with readable details was cleaned above, or holds ports that iceoryx2's
        // own cleanup must remove from their services: left alone.
        match &state {
            NodeState::Dead(view) if iceoryx2::node::NodeView::details(view).is_none() => {
                stale.insert(id)
            }
            NodeState::Undefined(_) => stale.insert(id),
            _ => keep.insert(id),
        };
        CallbackProgression::Continue
    });
    let prefix = resource_prefix(&ctx.settings.run_id);
    let node_dir = PathBuf::from(ctx.config.global.node_dir().as_str());
    let ours = |f: &Path| {
        f.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with(&prefix))
    };
    let files_in = |dir: &Path| -> Vec<PathBuf> {
        std::fs::read_dir(dir)
            .map(|d| d.flatten().map(|e| e.path()).collect())
            .unwrap_or_default()
    };
    // Details without a token: a directory of the run's files that no listed node owns.
    for entry in std::fs::read_dir(&node_dir).into_iter().flatten().flatten() {
        let id = entry.file_name().to_string_lossy().into_owned();
        let files = files_in(&entry.path());
        let is_dir = entry.file_type().is_ok_and(|t| t.is_dir());
        if is_dir && !keep.contains(&id) && !files.is_empty() && files.iter().all(|f| ours(f)) {
            stale.insert(id);
        }
    }
    let mut removed = 0;
    for id in &stale {
        let token = format!("{prefix}{id}.");
        let mut gone = false;
        for f in files_in(&node_dir) {
            if f.file_name()
                .is_some_and(|n| n.to_string_lossy().starts_with(&token))
            {
                gone |= std::fs::remove_file(&f).is_ok();
            }
        }
        let dir = node_dir.join(id);
        let files = files_in(&dir);
        // Another run's node, or something not iceoryx2's: not ours to touch.
        if files.iter().all(|f| ours(f)) {
            for f in &files {
                let _ = std::fs::remove_file(f);
            }
            gone |= std::fs::remove_dir(&dir).is_ok();
        }
        removed += u64::from(gone);
    }
    removed
}

/// Removes the run's files once no node of the run is left, dead or alive: what a process killed
/// while it shut down left. The death signal makes a role shut down when its launcher dies, and a
/// SIGKILL that lands while it drops a listener leaves the listener's `.event_mgmt` segment after
/// the port has left its service, so no dead node's cleanup knows of it any more.
fn remove_orphans(ctx: &RunContext) {
    let mut nodes = 0;
    let listed = Node::<ipc::Service>::list(&ctx.config, |_| {
        nodes += 1;
        CallbackProgression::Continue
    });
    if listed.is_ok() && nodes == 0 {
        for file in run_files(ctx) {
            let _ = std::fs::remove_file(file);
        }
    }
}

/// Removes what dead nodes of the run left behind and lists the run's files still present, in
/// /dev/shm and under iceoryx2's root, but those a live node holds (a watcher still attached).
/// Called once every process of the run has been reaped.
pub fn clean_run_resources(ctx: &RunContext) -> (u64, Vec<String>) {
    let mut cleaned = clean_dead_nodes(ctx);
    for domain in run_domains(ctx) {
        cleaned += remove_half_made_nodes(&domain);
        remove_orphans(&domain);
        etic_common::ipc::ports::remove_domain_if_unused::<ipc::Service>(&domain);
    }
    // A watcher still attached holds what it opened: not the run's.
    let held: Vec<LiveHoldings> = run_domains(ctx)
        .iter()
        .map(|d| LiveHoldings::of(&d.config))
        .collect();
    let leftovers = run_files(ctx)
        .iter()
        .filter(|f| !held.iter().any(|h| h.holds(f)))
        .map(|p| p.display().to_string())
        .collect();
    (cleaned, leftovers)
}

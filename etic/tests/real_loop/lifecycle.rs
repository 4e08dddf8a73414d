//! The launcher's children live and die with it, whatever kills what, nothing of a run is left in
//! /dev/shm or under iceoryx2's root, and the report names the process a signal from outside the
//! run ended or stopped, with the accounting its journals hold.

use super::{
    assert_exit_is_the_verdict, etic_run, journal_of, journal_records, json, pid_of, shm_leftovers,
    unique_id, wait_for_pid, wait_for_records, wait_until_mid_run, wait_with_timeout,
};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

const ROLES: [&str; 3] = ["plant", "trigger", "actuator"];

/// Files of run `id` under iceoryx2's root (node details, service descriptions, tokens).
fn iceoryx2_leftovers(id: &str) -> Vec<String> {
    fn walk(dir: &Path, prefix: &str, found: &mut Vec<String>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                walk(&e.path(), prefix, found);
            } else if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(e.path().display().to_string());
            }
        }
    }
    let root = etic_common::ipc::run::iceoryx2_root().expect("a private iceoryx2 root");
    let mut found = Vec::new();
    walk(root, &format!("iox2_etic_{id}_"), &mut found);
    found
}

/// Whether `pid` has ended: gone from /proc, or a zombie waiting for whoever adopted it.
fn is_gone(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| state == "Z" || state == "X"),
    }
}

/// Waits until every pid in `pids` has ended; fails naming the survivors after `limit`.
pub(super) fn wait_until_gone(pids: &[(&str, i32)], limit: Duration) {
    let start = Instant::now();
    loop {
        let alive: Vec<_> = pids.iter().filter(|(_, p)| !is_gone(*p)).collect();
        if alive.is_empty() {
            return;
        }
        if start.elapsed() > limit {
            for (_, pid) in &alive {
                // SAFETY: cleaning up after a failed test; these are processes this test started.
                unsafe { libc::kill(*pid, libc::SIGKILL) };
            }
            panic!("still running {limit:?} after their launcher died: {alive:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Whether `pid` ends within `limit`.
pub(super) fn wait_until_gone_or(pid: i32, limit: Duration) -> bool {
    let start = Instant::now();
    while !is_gone(pid) {
        if start.elapsed() > limit {
            return false;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    true
}

pub(super) fn role_pids(id: &str) -> Vec<(&'static str, i32)> {
    ROLES.iter().map(|&r| (r, wait_for_pid(r, id))).collect()
}

/// A short run with `id` after a dead one: it cleans what the dead run left, and nothing of
/// either is left after it.
pub(super) fn next_run_leaves_nothing(id: &str) {
    let out = wait_with_timeout(
        etic_run(&[
            "--speed",
            "5",
            "--horizon",
            "1",
            "--json",
            "--run-id",
            id,
            "--wait",
            "block",
        ]),
        Duration::from_secs(60),
    );
    let r = json(&out);
    assert!(
        r["resources"]["leftover_resources"]
            .as_array()
            .unwrap()
            .is_empty(),
        "{}",
        r["resources"]
    );
    assert!(shm_leftovers(id).is_empty(), "{:?}", shm_leftovers(id));
    assert!(
        iceoryx2_leftovers(id).is_empty(),
        "{:?}",
        iceoryx2_leftovers(id)
    );
}

// SIGKILL of `etic run` cannot be caught: its children die with it (the death signal armed in
// each before exec), and the next run of the id finds nothing of them.
#[test]
fn a_sigkilled_launcher_takes_its_processes_with_it() {
    let id = unique_id("lkill");
    let mut launcher = etic_run(&["--speed", "1", "--horizon", "60", "--run-id", &id]);
    let pids = role_pids(&id);
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    wait_until_gone(&pids, Duration::from_secs(10));
    next_run_leaves_nothing(&id);
}

// SIGHUP (the terminal or ssh session went away) stops the run like SIGTERM: torn down,
// cleaned, reported, and the exit code says which signal (128 + 1).
#[test]
fn a_hung_up_launcher_stops_cleans_and_exits_129() {
    let id = unique_id("lhup");
    let launcher = etic_run(&["--speed", "1", "--horizon", "60", "--json", "--run-id", &id]);
    let pids = role_pids(&id);
    // SAFETY: signalling our own child.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGHUP) };
    let out = wait_with_timeout(launcher, Duration::from_secs(30));
    assert_eq!(
        out.status.code(),
        Some(129),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = json(&out);
    assert_eq!(r["stop"]["kind"], "interrupted", "{}", r["stop"]);
    assert_eq!(r["stop"]["signal"], libc::SIGHUP);
    wait_until_gone(&pids, Duration::from_secs(10));
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    assert!(
        iceoryx2_leftovers(&id).is_empty(),
        "{:?}",
        iceoryx2_leftovers(&id)
    );
}

// SIGTERM to the launcher: the same clean stop, exit 128 + 15.
#[test]
fn a_sigtermed_launcher_stops_cleans_and_exits_143() {
    let id = unique_id("lterml");
    let launcher = etic_run(&["--speed", "1", "--horizon", "60", "--json", "--run-id", &id]);
    let pids = role_pids(&id);
    // SAFETY: signalling our own child.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGTERM) };
    let out = wait_with_timeout(launcher, Duration::from_secs(30));
    assert_eq!(
        out.status.code(),
        Some(143),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(json(&out)["stop"]["signal"], libc::SIGTERM);
    wait_until_gone(&pids, Duration::from_secs(10));
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// A role that catches SIGTERM ends its part cleanly, as it does when the launcher asks; sent by
// someone else it is a process failure of the run, named, with the signal.
#[test]
fn a_child_sigtermed_from_outside_is_a_named_process_failure() {
    let r = super::run_and_signal(
        "lterm",
        &["--speed", "1", "--horizon", "30"],
        "trigger",
        libc::SIGTERM,
    );
    let message = r["stop"]["message"].as_str().unwrap_or_default();
    assert!(
        message.starts_with("the trigger process") && message.contains("signal 15 (SIGTERM)"),
        "{message}"
    );
    assert!(message.contains("at model t = "), "{message}");
    let trigger = r["processes"]
        .as_array()
        .unwrap()
        .iter()
        .find(|p| p["role"] == "trigger")
        .unwrap();
    assert_eq!(trigger["stop_signal"], libc::SIGTERM, "{trigger}");
}

// A stopped trigger hangs the loop; the peer that gives up on the silence reports it, but the
// run names the process that stopped answering.
#[test]
fn a_stopped_trigger_is_named_not_the_peer_that_noticed() {
    let id = unique_id("lstop");
    let launcher = etic_run(&[
        "--json",
        "--run-id",
        &id,
        "--speed",
        "1",
        "--horizon",
        "60",
        "--stall-timeout",
        "1",
    ]);
    let pids = role_pids(&id);
    let trigger = pids[1].1;
    // Stopped in mid-run, so the peers are waiting on its messages, not still setting up.
    wait_until_mid_run(&id);
    // SAFETY: signalling a child of our own launcher.
    unsafe { libc::kill(trigger, libc::SIGSTOP) };
    let out = wait_with_timeout(launcher, Duration::from_secs(40));
    // Whatever the verdict, the stopped process must not outlive the test.
    if !is_gone(trigger) {
        // SAFETY: as above.
        unsafe {
            libc::kill(trigger, libc::SIGKILL);
            libc::kill(trigger, libc::SIGCONT);
        }
    }
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r = json(&out);
    let message = r["stop"]["message"].as_str().unwrap_or_default();
    assert!(
        message.starts_with("the trigger process") && message.contains("stopped answering"),
        "{message}"
    );
    wait_until_gone(&pids, Duration::from_secs(10));
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

/// Starts a run, waits until the plant has applied `impulses` impulses, SIGKILLs `role` (not a
/// scheduled `--kill`: it is not restarted) and returns the report.
fn kill_after_impulses(tag: &str, role: &str, impulses: usize) -> Value {
    let id = unique_id(tag);
    let launcher = etic_run(&["--speed", "2", "--horizon", "30", "--json", "--run-id", &id]);
    let plant_journal = journal_of(wait_for_pid("plant", &id));
    wait_for_records(&plant_journal, "applied", impulses);
    let victim = pid_of(role, &id).expect("the role is running");
    let trigger_journal = journal_of(wait_for_pid("trigger", &id));
    // SAFETY: signalling a child of our own launcher.
    unsafe { libc::kill(victim, libc::SIGKILL) };
    // What the journals held at the kill: the report must account for at least that much (the
    // launcher removes them once the run is torn down, so they are read at once).
    let count = |path: &Path, kind: &str| journal_records(path, kind).len() as u64;
    let journalled = (
        count(&trigger_journal, "event"),
        count(&plant_journal, "applied"),
    );
    let out = wait_with_timeout(launcher, Duration::from_secs(40));
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    let r = json(&out);
    let (events, applied) = journalled;
    assert!(
        r["events"].as_array().unwrap().len() as u64 >= events,
        "{events} events journalled: {}",
        r["events"]
    );
    assert!(
        r["impulses"].as_u64().unwrap() >= applied,
        "{applied} impulses journalled: {}",
        r["impulses"]
    );
    r
}

/// Every applied impulse belongs to a listed event, which shows as applied (on time or late).
fn assert_accounting_matches_impulses(r: &Value, at_least: u64) {
    let events = r["events"].as_array().unwrap();
    let impulses = r["impulses"].as_u64().unwrap();
    assert!(impulses >= at_least, "{impulses} impulses");
    let applied = events
        .iter()
        .filter(|e| matches!(e["outcome"].as_str(), Some("on_time" | "late")))
        .count() as u64;
    assert_eq!(applied, impulses, "{}", r["events"]);
    assert!(
        events
            .iter()
            .all(|e| e["t_impulse"].is_null() || e["outcome"] != "pending"),
        "{}",
        r["events"]
    );
    for (i, e) in events.iter().enumerate() {
        assert_eq!(e["k"], i as u64 + 1, "{}", r["events"]);
    }
    let a = &r["accounting"];
    assert_eq!(a["events"], events.len() as u64);
    assert_eq!(
        a["on_time"].as_u64().unwrap() + a["late"].as_u64().unwrap(),
        impulses
    );
}

// A trigger SIGKILLed before its report: its events come back from its journal.
#[test]
fn a_sigkilled_trigger_keeps_its_events_in_the_report() {
    let r = kill_after_impulses("ljtrig", "trigger", 2);
    assert_accounting_matches_impulses(&r, 2);
    let message = r["stop"]["message"].as_str().unwrap_or_default();
    assert!(
        message.starts_with("the trigger process") && message.contains("SIGKILL"),
        "{message}"
    );
}

// A plant SIGKILLed before its report: the impulses it applied come back from its journal, so
// their events are applied, not pending.
#[test]
fn a_sigkilled_plant_keeps_its_impulses_in_the_report() {
    let r = kill_after_impulses("ljplant", "plant", 2);
    assert_accounting_matches_impulses(&r, 2);
    let message = r["stop"]["message"].as_str().unwrap_or_default();
    assert!(
        message.starts_with("the plant process") && message.contains("SIGKILL"),
        "{message}"
    );
}

// Kills that land on a process still starting (each restart killed again 10 ms later) leave
// node details that no node list shows; the launcher finds and removes them.
#[test]
fn rapid_kills_leave_nothing_under_iceoryx2s_root() {
    let id = unique_id("lrapid");
    let out = wait_with_timeout(
        etic_run(&[
            "--speed",
            "1",
            "--horizon",
            "2.5",
            "--json",
            "--run-id",
            &id,
            "--kill",
            "plant@1",
            "--kill",
            "plant@1.01",
            "--kill",
            "plant@1.02",
        ]),
        Duration::from_secs(60),
    );
    let r = json(&out);
    assert!(
        r["resources"]["leftover_resources"]
            .as_array()
            .unwrap()
            .is_empty(),
        "{}",
        r["resources"]
    );
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    assert!(
        iceoryx2_leftovers(&id).is_empty(),
        "{:?}",
        iceoryx2_leftovers(&id)
    );
}

/// The names of the live iceoryx2 nodes of run `id`.
fn live_nodes(id: &str) -> Vec<String> {
    use iceoryx2::node::{Node, NodeState, NodeView};
    use iceoryx2::prelude::{ipc, CallbackProgression};
    let mut names = Vec::new();
    // A failed listing (a node being made or removed meanwhile) lists none: the caller polls.
    let _ = Node::<ipc::Service>::list(&super::context_of(id).config, |state| {
        if let NodeState::Alive(view) = state {
            names.extend(view.details().as_ref().map(|d| d.name().to_string()));
        }
        CallbackProgression::Continue
    });
    names.retain(|n| n.contains(id));
    names
}

/// Whether run `id` has reached `stage` of its setup, each seen from outside the run.
fn setup_reached(stage: &str, id: &str) -> bool {
    let node_of = |role: &str| format!("etic-{id}-{role}");
    match stage {
        "the plant process exists" => pid_of("plant", id).is_some(),
        "the three processes exist" => ROLES.iter().all(|r| pid_of(r, id).is_some()),
        "the plant's node exists" => live_nodes(id).contains(&node_of("plant")),
        "the plant's state service exists" => super::state_service_exists(&super::context_of(id)),
        "the three nodes exist" => {
            let nodes = live_nodes(id);
            ROLES.iter().all(|r| nodes.contains(&node_of(r)))
        }
        "the plant has fixed the run's clock" => pid_of("plant", id)
            .is_some_and(|pid| !journal_records(&journal_of(pid), "start").is_empty()),
        _ => unreachable!("no setup stage {stage}"),
    }
}

// Ctrl-C while the processes are still setting up: a line or two on stderr, never iceoryx2's
// debug dump of its configuration, and exit 130. Each round interrupts at a later stage of the
// setup (not after a fixed delay, which a busy machine stretches past the setup or shrinks to
// nothing).
#[test]
fn an_early_interrupt_says_one_line() {
    for (round, stage) in [
        "the plant process exists",
        "the three processes exist",
        "the plant's node exists",
        "the plant's state service exists",
        "the three nodes exist",
        "the plant has fixed the run's clock",
    ]
    .into_iter()
    .enumerate()
    {
        let id = unique_id(&format!("lint{round}_"));
        let launcher = etic_run(&["--speed", "1", "--horizon", "30", "--run-id", &id]);
        let plant = wait_for_pid("plant", &id);
        let start = Instant::now();
        while !setup_reached(stage, &id) {
            assert!(start.elapsed() < Duration::from_secs(20), "never: {stage}");
            std::thread::sleep(Duration::from_millis(2));
        }
        let when = format!("once {stage}");
        // SAFETY: signalling our own child.
        unsafe { libc::kill(launcher.id() as i32, libc::SIGINT) };
        let out = wait_with_timeout(launcher, Duration::from_secs(30));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(130), "{when}: {stderr}");
        let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
        assert!(lines.len() <= 1, "{when}: {stderr}");
        // Neither iceoryx2's `{:?}` of a node or configuration nor of an error enum.
        assert!(
            !stderr.contains(" { ") && !stderr.contains("Error(") && stderr.len() < 300,
            "{when}: {stderr}"
        );
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("interrupted by SIGINT"), "{stdout}");
        wait_until_gone(&[("plant", plant)], Duration::from_secs(10));
        assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    }
}

/// Waits until every file of run `id` under iceoryx2's root and in /dev/shm was last changed at
/// least `age` ago (what the next run waits for before it takes files no node owns for a dead
/// run's); fails after `limit`.
fn wait_until_files_are_older_than(id: &str, age: Duration, limit: Duration) {
    let start = Instant::now();
    loop {
        let files: Vec<PathBuf> = iceoryx2_leftovers(id)
            .into_iter()
            .map(PathBuf::from)
            .chain(
                shm_leftovers(id)
                    .iter()
                    .map(|n| Path::new("/dev/shm").join(n)),
            )
            .collect();
        let young = files.iter().any(|f| {
            std::fs::metadata(f)
                .and_then(|m| m.modified())
                .is_ok_and(|t| t.elapsed().unwrap_or_default() < age)
        });
        if !young {
            return;
        }
        assert!(
            start.elapsed() < limit,
            "files of {id} still changing: {files:?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// A short run of its own id, which must end well.
fn a_short_run(tag: &str) {
    let id = unique_id(tag);
    let out = wait_with_timeout(
        etic_run(&["--horizon", "0.3", "--json", "--run-id", &id]),
        Duration::from_secs(60),
    );
    assert!(
        out.status.code() != Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_exit_is_the_verdict(out.status.code(), &super::json(&out));
}

// Every process of a recorded run SIGKILLed at once (the launcher with its recorder, and the
// roles before they could act on their death signal) leaves its nodes dead in shared memory; a
// later run of another id removes them (issue 24, item 10: only a run of the same id did), then,
// once nothing of them has changed for a while, what no node owns (the domain's node counter).
#[test]
fn the_next_run_of_any_id_removes_what_a_killed_run_left() {
    let id = unique_id("lsweep");
    let dir = tempfile::Builder::new()
        .prefix("etic-lsweep-")
        .tempdir()
        .unwrap();
    let record = dir.path().join("run.mcap");
    let mut launcher = etic_run(&[
        "--speed",
        "1",
        "--horizon",
        "60",
        "--run-id",
        &id,
        "--record",
        record.to_str().unwrap(),
    ]);
    let pids = role_pids(&id);
    wait_until_mid_run(&id);
    // SAFETY: signalling the launcher this test started and its children.
    unsafe { libc::kill(launcher.id() as i32, libc::SIGSTOP) };
    for (_, pid) in &pids {
        // SAFETY: as above.
        unsafe { libc::kill(*pid, libc::SIGKILL) };
    }
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    wait_until_gone(&pids, Duration::from_secs(10));
    // Its dead nodes are there now, unless a run of another test, in parallel, has already
    // removed them as this test's next run is to.
    a_short_run("lsweepb");
    // The dead nodes are gone; at most the domain's counter segment, which iceoryx2 never
    // removes, waits for its files to be quiet.
    assert!(
        iceoryx2_leftovers(&id).is_empty(),
        "{:?}",
        iceoryx2_leftovers(&id)
    );
    let counter_only = shm_leftovers(&id)
        .iter()
        .all(|f| f.ends_with(".global_mgmt"));
    assert!(counter_only, "{:?}", shm_leftovers(&id));
    wait_until_files_are_older_than(
        &id,
        etic_common::ipc::dead_runs::QUIET_FOR,
        Duration::from_secs(60),
    );
    a_short_run("lsweepc");
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

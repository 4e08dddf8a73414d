//! The real loop: `etic run` and the three role binaries over ipc::Service, and the same loop over
//! local::Service in one process. Every wait is guarded by a timeout so a hang fails fast.

use etic_common::ipc::run::{RunArgs, RunContext, WaitStrategy, STATE_CHANNEL};
use etic_spec::scenario::{Scenario, ScenarioArgs};
use serde_json::Value;
use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn bin_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_etic"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn role_bin(name: &str) -> PathBuf {
    let path = bin_dir().join(name);
    assert!(
        path.is_file(),
        "{} is missing: run the tests with `cargo test --workspace`",
        path.display()
    );
    path
}

/// The Python interpreter of the tests that run Python (the mcap reader, the Python plant):
/// `ETIC_TEST_PYTHON`, which `./test.sh` sets to the virtual environment it makes with the
/// tests' packages; else that environment (`TARGET/py`) when a run of `./test.sh` left it; else
/// `python3`, for a Python that has the packages of etic/tests/support/requirements.txt itself.
fn python() -> PathBuf {
    if let Some(path) = std::env::var_os("ETIC_TEST_PYTHON").filter(|p| !p.is_empty()) {
        return PathBuf::from(path);
    }
    let made = bin_dir()
        .parent()
        .map(|target| target.join("py/bin/python3"));
    made.filter(|p| p.is_file())
        .unwrap_or_else(|| PathBuf::from("python3"))
}

fn unique_id(tag: &str) -> String {
    format!("t{tag}{}", std::process::id())
}

/// Waits for a child with a deadline; kills it (and fails) if it does not finish.
fn wait_with_timeout(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    loop {
        if child.try_wait().unwrap().is_some() {
            return child.wait_with_output().unwrap();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "timed out after {limit:?}; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn etic_run(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_etic"))
        .arg("run")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn shm_leftovers(run_id: &str) -> Vec<String> {
    let prefix = format!("iox2_etic_{run_id}_");
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

/// The context of run `id` with the default scenario, for cleaning up after a killed run.
fn context_of(id: &str) -> RunContext {
    context_with(&["--run-id", id])
}

/// The context the scenario and run flags `args` describe, as a role binary would build it.
fn context_with(args: &[&str]) -> RunContext {
    use clap::Parser;
    #[derive(Parser)]
    struct Flags {
        #[command(flatten)]
        scenario: ScenarioArgs,
        #[command(flatten)]
        run: RunArgs,
    }
    let flags = Flags::parse_from(std::iter::once("test").chain(args.iter().copied()));
    let scenario: Scenario = flags.scenario.validate().unwrap();
    let settings = flags.run.validate(&scenario).unwrap();
    RunContext::new(scenario, settings).unwrap()
}

/// The private run directories of run `id` in $TMPDIR: those whose `run.lock` names it.
fn run_dirs_of(id: &str) -> Vec<PathBuf> {
    std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("etic-"))
        .map(|e| e.path())
        .filter(|p| {
            std::fs::read_to_string(p.join("run.lock"))
                .is_ok_and(|lock| lock.lines().nth(1) == Some(id))
        })
        .collect()
}

/// The speed of the tests that assert a timing verdict (no impulse late, every event on time).
/// The wall slack is `(tau_max - tau) / speed`: at speed 1 it is 21.6 ms (7.8 ms with the paper's
/// constants), within reach of the stalls this 2-core machine shows with two CPU hogs beside the
/// suite (an impulse 19 ms late was measured; scheduler slices among the hogs and the run's own
/// processes), while at 0.25 it is 86 ms (31 ms), and every model-time window of these tests (a snapshot held, a restart, a pause) is four times
/// wider in wall time. Slower beats a test-binary lock: the hogs are outside the binary.
const VERDICT_SPEED: &str = "0.25";

fn json(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON document ({e}); stderr: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

// The three real binaries over shared memory: a short run, checked end to end. The verdict is
// asserted, so at VERDICT_SPEED (86 ms of wall slack).
#[test]
fn etic_run_launches_three_processes_and_the_guarantee_holds() {
    for name in ["plant", "trigger", "actuator"] {
        role_bin(name);
    }
    let id = unique_id("ok");
    let child = etic_run(&[
        "--speed",
        VERDICT_SPEED,
        "--horizon",
        "2.5",
        "--json",
        "--run-id",
        &id,
        "--wait",
        "block",
    ]);
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "stderr: {stderr}");
    assert!(
        !stderr.contains("WARN") && !stderr.contains("config"),
        "{stderr}"
    );
    let r = json(&out);
    let pids: std::collections::BTreeSet<u64> = r["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["pid"].as_u64().unwrap())
        .collect();
    assert_eq!(pids.len(), 3, "{}", r["processes"]);
    assert!(!pids.contains(&(std::process::id() as u64)));
    // Each process reports its own CPU time, and together they are what the launcher counted
    // of its children (getrusage rounds each to the microsecond; the launcher's figure also
    // holds what each process did after its report).
    let own: Vec<f64> = r["processes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p["cpu_seconds"].as_f64().unwrap())
        .collect();
    assert!(own.iter().all(|&s| s > 0.0), "{own:?}");
    let children = r["resources"]["cpu_seconds"].as_f64().unwrap();
    assert!(
        own.iter().sum::<f64>() <= children + 1e-3,
        "{own:?} {children}"
    );
    // One sample per step, the steps far from the line in groups of several, none past the wall
    // cap (20 ms) by more than its last step.
    let pacing = &r["pacing"];
    let (samples, groups) = (pacing["samples"].as_u64(), pacing["groups"].as_u64());
    assert!(
        groups.is_some_and(|g| g > 0 && Some(g) < samples),
        "{pacing}"
    );
    let longest = pacing["longest_group_steps"].as_u64().unwrap();
    assert!((2..=64).contains(&longest), "{pacing}");
    let step_wall =
        pacing["sample_interval"].as_f64().unwrap() / r["params"]["speed"].as_f64().unwrap();
    let longest_wall = pacing["longest_group_wall_s"].as_f64().unwrap();
    assert!(longest_wall <= 0.02 + step_wall + 1e-9, "{pacing}");
    assert!(pacing["rule"].as_str().unwrap().contains("mu"), "{pacing}");
    // At VERDICT_SPEED the default 0.005 model s lies far above the wall floor.
    let reason = pacing["sample_interval_reason"].as_str().unwrap();
    assert!(reason.starts_with("the default: the finest"), "{pacing}");
    let events = r["events"].as_array().unwrap();
    assert!(events.len() >= 2, "{} events", events.len());
    // An event too close to the horizon has no impulse (null delay).
    let delays: Vec<f64> = events
        .iter()
        .filter_map(|e| e["real_delay"].as_f64())
        .collect();
    assert!(
        delays.len() >= 2 && delays.iter().all(|&d| d >= 0.05),
        "{delays:?}"
    );
    for hop in ["state", "snapshot", "impulse", "fire_error"] {
        assert!(
            r["latency"][hop]["count"].as_u64().unwrap() > 0,
            "{hop} empty"
        );
        assert!(r["latency"][hop]["max"].as_u64().unwrap() > 0, "{hop} zero");
    }
    // What the trigger reads of the plant in its samples (the report of a plant of the user's
    // own) is what the plant itself reports: the same real delays, to the last digit.
    assert_eq!(
        r["histograms"]["trigger.plant_real_delay"], r["histograms"]["plant.real_delay"],
        "{}",
        r["histograms"]
    );
    let v = &r["verdict"];
    assert_eq!(v["stable"], Value::Bool(true));
    assert_eq!(v["admissible"], Value::Bool(true), "{v}");
    assert_eq!(v["violations"], 0);
    assert!(v["slack"].as_f64().unwrap() > 0.0);
    assert!(r["real_delay"]["max"].as_f64().unwrap() < v["tau_max"].as_f64().unwrap());
    assert!(r["resources"]["leftover_resources"]
        .as_array()
        .unwrap()
        .is_empty());
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// A process started with another scenario is refused with a clear error.
#[test]
fn a_process_with_a_different_scenario_is_refused() {
    let id = unique_id("mismatch");
    let plant = Command::new(role_bin("plant"))
        .args(["--run-id", &id, "--speed", "1", "--horizon", "5"])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    // The trigger must find the run the plant made: it joins once the plant's state service
    // exists (had it come first, it would make the run and the plant would be the one refused).
    wait_for_state_service(&context_with(&[
        "--run-id",
        &id,
        "--speed",
        "1",
        "--horizon",
        "5",
    ]));
    let trigger = Command::new(role_bin("trigger"))
        .args([
            "--run-id",
            &id,
            "--speed",
            "1",
            "--horizon",
            "5",
            "--a",
            "0.3",
        ])
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let out = wait_with_timeout(trigger, Duration::from_secs(20));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("refused to join run"), "{stderr}");
    assert!(
        stderr.contains("a = 0.294") && stderr.contains("a = 0.3,"),
        "{stderr}"
    );
    // SAFETY: signalling our own child.
    unsafe { libc::kill(plant.id() as i32, libc::SIGINT) };
    let out = wait_with_timeout(plant, Duration::from_secs(20));
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

fn pid_of(role: &str, run_id: &str) -> Option<i32> {
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let args: Vec<String> = cmdline
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let is_role = args
            .first()
            .is_some_and(|a| a.ends_with(&format!("/{role}")));
        if is_role && args.iter().any(|a| a == run_id) {
            return Some(pid);
        }
    }
    None
}

fn wait_for_pid(role: &str, run_id: &str) -> i32 {
    let start = Instant::now();
    loop {
        if let Some(pid) = pid_of(role, run_id) {
            return pid;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no {role} process"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Whether the run of `ctx` has its state service: the plant made its node and opened the
/// channel, so a process that joins now joins the plant's run.
fn state_service_exists(ctx: &RunContext) -> bool {
    // An error is a service still being made: not yet.
    etic_common::ipc::tap::channel_exists::<iceoryx2::prelude::ipc::Service>(ctx, STATE_CHANNEL)
}

/// Waits until the run of `ctx` has its state service (see [`state_service_exists`]).
fn wait_for_state_service(ctx: &RunContext) {
    let start = Instant::now();
    while !state_service_exists(ctx) {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "no state service of run {}",
            ctx.settings.run_id
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The journal a role of the launcher writes, from its command line.
fn journal_of(pid: i32) -> PathBuf {
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap();
    let args: Vec<String> = cmdline
        .split(|&b| b == 0)
        .map(|a| String::from_utf8_lossy(a).into_owned())
        .collect();
    let i = args.iter().position(|a| a == "--journal").unwrap();
    PathBuf::from(&args[i + 1])
}

/// The records of `kind` the journal at `path` holds now (none if it does not exist yet).
fn journal_records(path: &std::path::Path, kind: &str) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|r| r["kind"] == kind)
        .collect()
}

/// Waits until the journal at `path` holds `count` records of `kind`, and returns them.
fn wait_for_records(path: &std::path::Path, kind: &str, count: usize) -> Vec<Value> {
    let start = Instant::now();
    loop {
        let records = journal_records(path, kind);
        if records.len() >= count {
            return records;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "{}: fewer than {count} {kind} records: {records:?}",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits until run `id` is in mid-run: its trigger has journalled an event, so the plant has
/// fixed the clock and published, and the trigger has received and acted on its samples.
fn wait_until_mid_run(id: &str) {
    wait_for_records(&journal_of(wait_for_pid("trigger", id)), "event", 1);
}

/// Starts `etic run` with `args`, sends `signal` to its `role` child once the run is in mid-run
/// (see [`wait_until_mid_run`]), and returns the report once the launcher has torn the run down
/// (exit 3), checking /dev/shm is clean.
fn run_and_signal(tag: &str, args: &[&str], role: &str, signal: i32) -> Value {
    let id = unique_id(tag);
    let mut all = vec!["--json", "--run-id", &id];
    all.extend_from_slice(args);
    let child = etic_run(&all);
    let pid = wait_for_pid(role, &id);
    wait_until_mid_run(&id);
    // SAFETY: signalling a child of our own launcher.
    unsafe { libc::kill(pid, signal) };
    let out = wait_with_timeout(child, Duration::from_secs(40));
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    json(&out)
}

// A process that dies is noticed, the run ends naming it, and nothing is left in shared memory.
#[test]
fn a_killed_process_is_named_and_its_resources_are_cleaned() {
    let r = run_and_signal(
        "kill",
        &["--speed", "1", "--horizon", "30"],
        "trigger",
        libc::SIGKILL,
    );
    let message = r["stop"]["message"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert!(message.contains("trigger"), "{message}");
    assert!(r["resources"]["leftover_resources"]
        .as_array()
        .unwrap()
        .is_empty());
}

// A process that hangs (SIGSTOP) is noticed by its peer, named, and the run is torn down.
#[test]
fn a_hung_process_is_noticed_and_named() {
    let r = run_and_signal(
        "hang",
        &["--speed", "1", "--horizon", "60", "--stall-timeout", "1"],
        "plant",
        libc::SIGSTOP,
    );
    let message = r["stop"]["message"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert!(
        message.contains("plant") && message.contains("hung or stopped"),
        "{message}"
    );
}

// Ctrl-C (SIGINT to the launcher) stops all three and still writes the report of what ran.
#[test]
fn interrupt_stops_cleanly_and_writes_the_report() {
    let id = unique_id("int");
    let dir = tempfile::Builder::new()
        .prefix("etic-int-")
        .tempdir()
        .unwrap()
        .keep();
    let report = dir.join("run.json");
    let hist = dir.join("hist");
    let child = etic_run(&[
        "--speed",
        "2",
        "--horizon",
        "60",
        "--run-id",
        &id,
        "--report",
        report.to_str().unwrap(),
        "--histograms",
        hist.to_str().unwrap(),
    ]);
    // Interrupted once the loop has gone round (the plant applied the first impulse), so the
    // report has samples, an event and an impulse to show.
    let applied = wait_for_records(&journal_of(wait_for_pid("plant", &id)), "applied", 1);
    let applied_at = applied[0]["impulse"]["t_apply"].as_f64().unwrap();
    // SAFETY: signalling our own child.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let out = wait_with_timeout(child, Duration::from_secs(30));
    assert_eq!(
        out.status.code(),
        Some(130),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    assert_eq!(r["stop"]["kind"], "interrupted");
    assert!(
        r["final_time"].as_f64().unwrap() >= applied_at,
        "{} before the impulse applied at {applied_at}",
        r["final_time"]
    );
    assert!(r["impulses"].as_u64().unwrap() >= 1, "{}", r["impulses"]);
    assert!(r["latency"]["state"]["count"].as_u64().unwrap() > 10);
    let hgrm = std::fs::read_to_string(hist.join("trigger-state.hgrm")).unwrap();
    assert!(hgrm.contains("Percentile") && hgrm.contains("#[Max"));
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    std::fs::remove_dir_all(&dir).unwrap();
}

// Two runs with different ids at the same time do not interfere.
#[test]
fn concurrent_runs_with_different_ids_do_not_interfere() {
    let ids = [unique_id("a"), unique_id("b")];
    let children: Vec<Child> = ids
        .iter()
        .map(|id| {
            etic_run(&[
                "--speed",
                "4",
                "--horizon",
                "2",
                "--json",
                "--run-id",
                id,
                "--wait",
                "block",
            ])
        })
        .collect();
    for (child, id) in children.into_iter().zip(&ids) {
        let out = wait_with_timeout(child, Duration::from_secs(60));
        let r = json(&out);
        assert_eq!(r["stop"]["kind"], "horizon", "{id}: {}", r["stop"]);
        assert_eq!(r["params"]["run_id"], id.as_str());
        assert!(!r["events"].as_array().unwrap().is_empty());
        assert!(shm_leftovers(id).is_empty());
    }
}

// The same loop over local::Service: three threads of this test process.
#[test]
fn the_loop_runs_over_local_service_in_one_process() {
    use iceoryx2::prelude::local;

    let id = unique_id("local");
    let ctx = context_with(&[
        "--speed",
        VERDICT_SPEED,
        "--horizon",
        "2.5",
        "--run-id",
        &id,
        "--wait",
        "block",
    ]);
    assert_eq!(ctx.settings.wait, WaitStrategy::Block);
    let (c1, c2, c3) = (ctx.clone(), ctx.clone(), ctx.clone());
    let actuator =
        std::thread::spawn(move || etic_actuator::process::run_actuator::<local::Service>(&c3).0);
    let trigger =
        std::thread::spawn(move || etic_trigger::process::run_trigger::<local::Service>(&c2).0);
    let (plant_report, plant_histograms, plant_error) =
        etic_plant::process::run_plant::<local::Service>(&c1);
    assert!(plant_error.is_none(), "{plant_error:?}");
    let deadline = Instant::now() + Duration::from_secs(30);
    while !(trigger.is_finished() && actuator.is_finished()) {
        assert!(Instant::now() < deadline, "the local loop hung");
        std::thread::sleep(Duration::from_millis(10));
    }
    let trigger_report = trigger.join().unwrap();
    let actuator_report = actuator.join().unwrap();
    let plant = plant_report.part.unwrap();
    let events = trigger_report.part.clone().unwrap().events;
    assert!(
        events.len() >= 2,
        "{events:?}\n{:?}\n{plant:?}\n{actuator_report:?}",
        trigger_report
    );
    assert_eq!(plant.impulses.len(), events.len());
    assert!(
        plant
            .impulses
            .iter()
            .all(|i| i.real_delay >= 0.05 && i.real_delay < 0.0578),
        "{:?}",
        plant.impulses
    );
    assert!(plant.half_peaks[1] < plant.half_peaks[0]);
    assert_eq!(actuator_report.part.unwrap().fired, events.len() as u64);
    let impulse_hop = plant_histograms
        .iter()
        .find(|(n, _, _)| *n == "impulse")
        .unwrap();
    assert!(!impulse_hop.1.is_empty());
    // The loop over local::Service lives in this process alone: it made nothing in /dev/shm,
    // and each role dropped its node when it returned (the three are named after the run).
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    let mut nodes_left = Vec::new();
    iceoryx2::node::Node::<local::Service>::list(&ctx.config, |state| {
        use iceoryx2::node::{NodeState, NodeView};
        let name = match &state {
            NodeState::Alive(view) => view.details().as_ref().map(|d| d.name().to_string()),
            NodeState::Dead(view) => view.details().as_ref().map(|d| d.name().to_string()),
            other => Some(format!("{other:?}")),
        };
        nodes_left.extend(name.filter(|n| n.contains(&id)));
        iceoryx2::prelude::CallbackProgression::Continue
    })
    .unwrap();
    assert!(nodes_left.is_empty(), "{nodes_left:?}");
}

// Message faults in the real loop: an extra impulse delay below the slack keeps the guarantee,
// one far above it makes every impulse a violation; each injected fault is logged.
#[test]
fn injected_delays_in_the_real_loop_move_the_verdict_across_the_slack() {
    let run = |tag: &str, fault: &str| {
        let id = unique_id(tag);
        let child = etic_run(&[
            "--speed",
            VERDICT_SPEED,
            "--horizon",
            "2.5",
            "--json",
            "--run-id",
            &id,
            "--wait",
            "block",
            "--fault",
            fault,
        ]);
        let out = wait_with_timeout(child, Duration::from_secs(60));
        assert!(shm_leftovers(&id).is_empty());
        (out.status.code(), json(&out))
    };
    // tau_max - tau = 0.0216 model s; 0.002 leaves 19.6 ms of model slack, 78 ms of wall time at
    // VERDICT_SPEED: a margin above the stalls of a loaded 2-core machine.
    let (code, r) = run("fok", "impulse:delay=0.002");
    assert_eq!(code, Some(0), "{}", r["verdict"]);
    assert_eq!(r["verdict"]["violations"], 0);
    let log = r["faults"]["log"].as_array().unwrap();
    assert!(!log.is_empty() && log.iter().all(|f| f["channel"] == "impulse"));
    let (code, r) = run("fbad", "impulse:delay=0.03");
    assert_eq!(code, Some(1));
    let impulses = r["impulses"].as_u64().unwrap();
    assert!(impulses >= 2);
    assert_eq!(r["verdict"]["violations"].as_u64().unwrap(), impulses);
    assert!(r["real_delay"]["min"].as_f64().unwrap() >= 0.08);
}

/// `etic run` with process faults, at [`VERDICT_SPEED`] over 2.5 model s (each asserts the
/// outcome of every event); returns exit code and report, after checking that neither shared
/// memory nor the journal directory is left behind.
fn run_with_process_faults(tag: &str, faults: &[&str]) -> (Option<i32>, Value) {
    let id = unique_id(tag);
    let mut args = vec![
        "--speed",
        VERDICT_SPEED,
        "--horizon",
        "2.5",
        "--json",
        "--run-id",
        &id,
    ];
    args.extend_from_slice(faults);
    let out = wait_with_timeout(etic_run(&args), Duration::from_secs(60));
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    assert!(
        run_dirs_of(&id).is_empty(),
        "{:?} left behind",
        run_dirs_of(&id)
    );
    (out.status.code(), json(&out))
}

fn outcomes(r: &Value) -> Vec<(u64, f64, String)> {
    r["events"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["k"].as_u64().unwrap(),
                e["t_event"].as_f64().unwrap(),
                e["outcome"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

// The paper's ETM1 events in this window: t = 0.338 (impulse at 0.388) and t = 1.88-1.90; the
// faults below fall well clear of both.
#[test]
fn killed_processes_are_restarted_and_the_guarantee_still_holds_but_for_a_slow_restart() {
    let (code, r) = run_with_process_faults(
        "pkill",
        &[
            "--kill",
            "actuator@1.0",
            "--kill",
            "trigger@1.3",
            "--kill",
            "plant@1.6",
        ],
    );
    // On an idle machine every event is on time (exit 0). Beside CPU hogs a restart can take
    // longer than the 0.28 model s (1.1 s of wall time) from the last kill to the event at 1.88
    // (measured: restarts of 0.5-1 s wall): that event's snapshot is then published late, a
    // violation the report names as a late snapshot. Nothing else may go wrong.
    let late = r["verdict"]["violations_with_late_snapshot"]
        .as_u64()
        .unwrap();
    assert_eq!(r["verdict"]["violations"], late, "{}", r["verdict"]);
    assert!(late <= 1, "{}", r["verdict"]);
    let expected_code = if late == 0 { 0 } else { 1 };
    assert_eq!(code, Some(expected_code), "{}\n{}", r["verdict"], r["stop"]);
    let processes = r["processes"].as_array().unwrap();
    assert_eq!(processes.len(), 6);
    for role in ["plant", "trigger", "actuator"] {
        let lives: Vec<&Value> = processes.iter().filter(|p| p["role"] == role).collect();
        assert_eq!(lives.len(), 2, "{role}");
        assert_eq!(lives[0]["killed_by_fault"], true);
        assert_eq!(lives[0]["signal"], 9);
        assert_eq!(lives[1]["life"], 1);
        assert_eq!(lives[1]["exit_code"], 0);
    }
    for f in r["process_faults"]["log"].as_array().unwrap() {
        let (at, done, back) = (
            f["at"].as_f64().unwrap(),
            f["done_at"].as_f64().unwrap(),
            f["back_at"].as_f64().unwrap(),
        );
        // Carried out at its time, or as soon as the launcher runs again: beside two CPU hogs
        // and the rest of the suite, a kill due at 1.6 went out at 1.669 (the launcher waiting
        // 276 ms of wall time for a CPU), so the bound is 0.25 model s (1 s of wall time).
        assert!(done >= at && done < at + 0.25, "{f}");
        assert!(back >= done && back < done + 1.0, "{f}");
    }
    // Every event numbered once, in order, across the trigger's two lives, every one applied,
    // and on time but for the late snapshot above.
    let events = outcomes(&r);
    assert!(events.len() >= 2, "{events:?}");
    for (i, (k, _, outcome)) in events.iter().enumerate() {
        assert_eq!(*k, i as u64 + 1);
        assert!(outcome != "lost" && outcome != "pending", "{events:?}");
    }
    assert_eq!(
        r["accounting"]["on_time"],
        events.len() as u64 - late,
        "{events:?}"
    );
    // The restarted trigger saw from its first sample that the impulse it had waited for was
    // applied long ago: no false give-up.
    assert_eq!(r["accounting"]["re_armed"], 0);
    // The restarted plant integrated on to the horizon.
    assert_eq!(r["final_time"], 2.5);
    assert_eq!(r["impulses"], events.len() as u64);
}

#[test]
fn a_killed_actuator_loses_its_snapshot_and_the_trigger_re_arms() {
    // The first event's snapshot is held from t = 0.342 until its fire time 0.388.
    let (code, r) = run_with_process_faults("pkilla", &["--kill", "actuator@0.365"]);
    assert_eq!(
        code,
        Some(1),
        "a lost impulse is a violation: {}",
        r["verdict"]
    );
    let events = outcomes(&r);
    assert_eq!(events[0].2, "lost", "{events:?}");
    // Every snapshot sent while no actuator listens is lost: the first one, and on a busy
    // machine those of the events before the restarted actuator has its ports open (measured
    // beside two CPU hogs: up to 4 more, the restart taking 0.5-1 s of wall time), and the first
    // impulses of a process still coming up may be late. What holds on any machine: the lost
    // events are the first ones, the trigger re-armed after each, the restarted actuator fires
    // every later impulse, and the loop ends on time.
    let lost = events.iter().take_while(|e| e.2 == "lost").count();
    assert!(
        events.len() > lost,
        "the restarted actuator never fired: {events:?}"
    );
    // (The last event may be pending: its impulse is due past the 2.5 s horizon.)
    let due: Vec<_> = events[lost..]
        .iter()
        .filter(|e| !(e.2 == "pending" && e.1 + 0.05 > 2.5))
        .collect();
    assert!(
        due.iter().all(|e| e.2 == "on_time" || e.2 == "late"),
        "{events:?}"
    );
    assert_eq!(
        due.last().map(|e| e.2.as_str()),
        Some("on_time"),
        "{events:?}"
    );
    let late = due.iter().filter(|e| e.2 == "late").count();
    assert_eq!(r["accounting"]["lost"], lost as u64);
    assert!(r["accounting"]["re_armed"].as_u64().unwrap() >= lost as u64);
    assert_eq!(r["verdict"]["violations"], (lost + late) as u64);
    assert_eq!(r["final_time"], 2.5);
}

#[test]
fn a_paused_actuator_fires_late_and_the_delay_is_reported() {
    let (code, r) = run_with_process_faults("ppause", &["--pause", "actuator@0.36:0.2"]);
    assert_eq!(code, Some(1), "{}", r["verdict"]);
    let first = &r["events"][0];
    assert_eq!(first["outcome"], "late");
    let delay = first["real_delay"].as_f64().unwrap();
    assert!((0.15..0.4).contains(&delay), "delay {delay}");
    assert_eq!(r["accounting"]["lost"], 0);
    let log = &r["process_faults"]["log"][0];
    let paused_for = log["back_at"].as_f64().unwrap() - log["done_at"].as_f64().unwrap();
    assert!((0.19..0.3).contains(&paused_for), "{log}");
}

// An impulse fired after the horizon lands after the run's end: its event is pending, never
// applied at the horizon with a real delay below tau. The plant is paused across the end of the
// run (0.35 to 0.45, the horizon 0.36), so it reads the first impulse (fired at 0.388) only
// after its last step; it was applied at 0.36, a delay of 0.022, and counted on time (found by
// a speed-10 run across hosts whose last event came within tau of the horizon).
#[test]
fn an_impulse_fired_after_the_horizon_is_pending_not_applied() {
    let id = unique_id("pastend");
    let args = [
        "--horizon",
        "0.36",
        "--pause",
        "plant@0.35:0.1",
        "--json",
        "--run-id",
        &id,
    ];
    let out = wait_with_timeout(etic_run(&args), Duration::from_secs(60));
    let r = json(&out);
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    let first = &r["events"][0];
    assert!(
        (0.3..0.36).contains(&first["t_event"].as_f64().unwrap()),
        "{first}"
    );
    assert_eq!(first["outcome"], "pending", "{first}");
    assert_eq!(first["real_delay"], Value::Null, "{first}");
    assert_eq!(r["impulses"], 0, "{}", r["accounting"]);
    assert_eq!(r["accounting"]["pending"], 1, "{}", r["accounting"]);
}

// Hot standby (issue 11): every fault below hits one replica while its peer carries the loop.
// actuator.0 sleeps through the first event (0.338, fired at 0.388); trigger.1 is killed and
// restarted before the second event (1.88-1.90), which it then detects alone, trigger.0 being
// paused across it; actuator.0 is killed and restarted in between. Every fault starts at least
// 0.18 model s (0.7 s of wall time) before the event it must cover: a launcher starved by CPU
// hogs carried a fault out 0.069 model s late.
#[test]
fn replicas_carry_the_loop_through_a_killed_or_paused_replica() {
    let (code, r) = run_with_process_faults(
        "prepl",
        &[
            "--replicas",
            "2",
            // The trigger and actuator replicas alone (the plant's shadow has a test of its own).
            "--plant-replicas",
            "1",
            "--pause",
            "actuator.0@0.2:0.4",
            "--kill",
            "trigger.1@1.0",
            "--kill",
            "actuator.0@1.2",
            "--pause",
            "trigger.0@1.7:0.4",
        ],
    );
    assert_eq!(code, Some(0), "{}\n{}", r["verdict"], r["stop"]);
    assert_eq!(r["verdict"]["violations"], 0, "{}", r["verdict"]);
    let events = r["events"].as_array().unwrap();
    assert!(events.len() >= 2, "{events:?}");
    for (i, e) in events.iter().enumerate() {
        // Numbered once each, across both triggers and trigger.1's two lives.
        assert_eq!(e["k"], i as u64 + 1, "{events:?}");
        assert_eq!(e["outcome"], "on_time", "{e}");
    }
    assert_eq!(r["accounting"]["lost"], 0);
    assert_eq!(r["accounting"]["re_armed"], 0);
    // The survivors carried the faulted events.
    assert_eq!(events[0]["actuator_replica"], 1, "{}", events[0]);
    let second = events
        .iter()
        .find(|e| (1.7..2.1).contains(&e["t_event"].as_f64().unwrap()))
        .expect("an event while trigger.0 is paused");
    assert_eq!(second["trigger_replica"], 1, "{second}");
    // trigger.0 published its copy once it ran again, or not at all.
    if let Some(trailed) = second["trigger_trailed_by"].as_f64() {
        assert!(trailed > 0.05, "{second}");
    }
    let processes = r["processes"].as_array().unwrap();
    let lives = |name: &str| processes.iter().filter(|p| p["name"] == name).count();
    assert_eq!(
        [lives("plant"), lives("trigger.0"), lives("trigger.1")],
        [1, 1, 2]
    );
    assert_eq!([lives("actuator.0"), lives("actuator.1")], [2, 1]);
    assert_eq!(r["final_time"], 2.5);
    assert_eq!(r["impulses"], events.len() as u64);
    // Each replica's histograms, by name.
    for key in ["trigger.1.state", "actuator.1.fire_error", "plant.impulse"] {
        assert!(r["histograms"][key]["count"].as_u64().unwrap() > 0, "{key}");
    }
}

/// The pid of replica `replica` of `role` in run `id`, once it runs with a pid other than
/// `not` (a replica started again).
fn wait_for_replica(role: &str, replica: u32, id: &str, not: Option<i32>) -> i32 {
    let start = Instant::now();
    loop {
        let found = std::fs::read_dir("/proc").unwrap().flatten().find_map(|e| {
            let pid = e.file_name().to_string_lossy().parse::<i32>().ok()?;
            let cmdline = std::fs::read(e.path().join("cmdline")).ok()?;
            let args: Vec<String> = cmdline
                .split(|&b| b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            let ours = args.first()?.ends_with(&format!("/{role}"))
                && args.iter().any(|a| a == id)
                && args
                    .windows(2)
                    .any(|w| w[0] == "--replica" && w[1] == replica.to_string());
            (ours && Some(pid) != not).then_some(pid)
        });
        if let Some(pid) = found {
            return pid;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "no {role}.{replica} process"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

// Hot standby against a crash from outside (issue 24, item 11): trigger.1 SIGKILLed by someone
// else after the first event (0.338) and, once it is back, actuator.0 likewise, both well before
// the second event (1.88-1.90). Each peer carries the loop; the launcher names each crash (which
// process, signal, model time), starts the replica again as after a `--kill`, and the run is
// judged on its impulses. Before, the first crash ended the run with exit 3.
#[test]
fn an_external_crash_of_a_replica_is_survived_and_reported() {
    let id = unique_id("xcrash");
    let args = [
        "--replicas",
        "2",
        "--plant-replicas",
        "1",
        "--speed",
        VERDICT_SPEED,
        "--horizon",
        "2.5",
        "--json",
        "--run-id",
        &id,
    ];
    let child = etic_run(&args);
    let trigger = wait_for_replica("trigger", 1, &id, None);
    wait_for_records(&journal_of(trigger), "event", 1);
    // SAFETY: signalling a process of the run this test started.
    unsafe { libc::kill(trigger, libc::SIGKILL) };
    wait_for_replica("trigger", 1, &id, Some(trigger));
    let actuator = wait_for_replica("actuator", 0, &id, None);
    // SAFETY: as above.
    unsafe { libc::kill(actuator, libc::SIGKILL) };
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let r = json(&out);
    assert_eq!(out.status.code(), Some(0), "{}\n{stderr}", r["stop"]);
    assert_eq!(r["stop"]["kind"], "horizon", "{}", r["stop"]);
    assert_eq!(r["verdict"]["violations"], 0, "{}", r["verdict"]);
    let events = r["events"].as_array().unwrap();
    assert!(events.len() >= 2, "{events:?}");
    for (i, e) in events.iter().enumerate() {
        assert_eq!(e["k"], i as u64 + 1, "{events:?}");
        assert_eq!(e["outcome"], "on_time", "{e}");
    }
    let crashes = r["replica_crashes"].as_array().unwrap();
    assert_eq!(crashes.len(), 2, "{crashes:?}");
    for (crash, (name, pid)) in crashes
        .iter()
        .zip([("trigger.1", trigger), ("actuator.0", actuator)])
    {
        assert_eq!(crash["process"], name, "{crash}");
        assert_eq!(crash["pid"], pid, "{crash}");
        assert_eq!(crash["signal"], libc::SIGKILL, "{crash}");
        let at = crash["at"].as_f64().unwrap();
        assert!((0.3..1.88).contains(&at), "{crash}");
        assert!(crash["new_pid"].as_u64().is_some(), "{crash}");
        assert!(crash["back_at"].as_f64().unwrap() >= at, "{crash}");
    }
    let text = stderr.to_string();
    assert!(
        text.contains(&format!(
            "the trigger.1 process (pid {trigger}) was killed by signal 9 (SIGKILL)"
        )),
        "{text}"
    );
    let processes = r["processes"].as_array().unwrap();
    let lives = |name: &str| processes.iter().filter(|p| p["name"] == name).count();
    assert_eq!([lives("trigger.0"), lives("trigger.1")], [1, 2]);
    assert_eq!([lives("actuator.0"), lives("actuator.1")], [2, 1]);
    assert_eq!(r["final_time"], 2.5);
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    assert!(run_dirs_of(&id).is_empty(), "{:?}", run_dirs_of(&id));
}

// The primary plant, plant.0, SIGKILLed from outside once the first impulse is applied (0.388;
// the next event is at 1.88) while its shadow runs (--replicas 2): started again from its
// journal as after a `--kill plant@T`, the run goes on to its horizon and is judged on its
// impulses. A restart can make the next event's snapshot late on a loaded machine, as
// killed_processes_are_restarted_... allows; nothing else may go wrong. (Killed between an event
// and its impulse, the impulse is lost with it: the shadow applies none, and the verdict says
// so, exit 1.)
#[test]
fn an_external_crash_of_the_primary_plant_is_survived_beside_its_shadow() {
    let id = unique_id("xplant");
    let args = [
        "--replicas",
        "2",
        "--speed",
        VERDICT_SPEED,
        "--horizon",
        "2.5",
        "--json",
        "--run-id",
        &id,
    ];
    let child = etic_run(&args);
    let plant = wait_for_replica("plant", 0, &id, None);
    wait_for_records(&journal_of(plant), "applied", 1);
    // SAFETY: signalling a process of the run this test started.
    unsafe { libc::kill(plant, libc::SIGKILL) };
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    let r = json(&out);
    assert_eq!(r["stop"]["kind"], "horizon", "{}\n{stderr}", r["stop"]);
    let late = r["verdict"]["violations_with_late_snapshot"]
        .as_u64()
        .unwrap();
    assert_eq!(r["verdict"]["violations"], late, "{}", r["verdict"]);
    assert!(late <= 1, "{}", r["verdict"]);
    assert_eq!(out.status.code(), Some(if late == 0 { 0 } else { 1 }));
    let crash = &r["replica_crashes"][0];
    assert_eq!(crash["process"], "plant.0", "{crash}");
    assert_eq!(crash["signal"], libc::SIGKILL, "{crash}");
    assert!(crash["new_pid"].as_u64().is_some(), "{crash}");
    assert_eq!(r["accounting"]["lost"], 0, "{}", r["accounting"]);
    let processes = r["processes"].as_array().unwrap();
    let lives = |name: &str| processes.iter().filter(|p| p["name"] == name).count();
    assert_eq!([lives("plant.0"), lives("plant.1")], [2, 1]);
    assert_eq!(r["final_time"], 2.5);
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// The plant's shadow (issue 11): plant.0 is paused across the second event (1.88-1.90), which
// the triggers then find in the shadow's samples; its impulse waits in plant.0's queue and is
// applied at the instant it was fired once plant.0 runs again (before the trigger's deadline for
// it, 2 tau_max = 0.116 after the event). The shadow itself is killed and restarted before that,
// and goes on from the plant's next sample.
#[test]
fn the_plants_shadow_carries_an_event_while_the_plant_is_paused() {
    let (code, r) = run_with_process_faults(
        "pshadow",
        &[
            "--replicas",
            "2",
            "--kill",
            "plant.1@0.8",
            "--pause",
            "plant.0@1.7:0.25",
        ],
    );
    assert_eq!(code, Some(0), "{}\n{}", r["verdict"], r["stop"]);
    assert_eq!(r["verdict"]["violations"], 0, "{}", r["verdict"]);
    let events = r["events"].as_array().unwrap();
    assert!(events.len() >= 2, "{events:?}");
    for e in events {
        assert_eq!(e["outcome"], "on_time", "{e}");
        // Every impulse was computed from the state at its event: it brings V down (a
        // trigger that saw the state before an earlier jump would compute one that does not).
        let (before, after) = (
            e["norm_before_impulse"].as_f64().unwrap(),
            e["norm_after_impulse"].as_f64().unwrap(),
        );
        assert!(after < before, "{e}");
    }
    let second = events
        .iter()
        .find(|e| (1.7..2.1).contains(&e["t_event"].as_f64().unwrap()))
        .expect("an event while plant.0 is paused");
    assert_eq!(second["plant_replica"], 1, "{second}");
    let shadow = &r["plant_shadow"];
    // The two plants took the same steps: every later copy equalled the first.
    assert_eq!(shadow["differing_copies"], 0, "{shadow}");
    assert!(shadow["events_revealed"].as_u64().unwrap() >= 1, "{shadow}");
    assert!(shadow["samples_first"].as_u64().unwrap() > 0, "{shadow}");
    // Its second life followed the plant from a sample, and after the impulse again.
    assert!(shadow["follows"].as_u64().unwrap() >= 2, "{shadow}");
    assert!(shadow["holds"].as_u64().unwrap() >= 1, "{shadow}");
    let processes = r["processes"].as_array().unwrap();
    let lives = |name: &str| processes.iter().filter(|p| p["name"] == name).count();
    assert_eq!([lives("plant.0"), lives("plant.1")], [1, 2]);
    assert_eq!(r["final_time"], 2.5);
    assert_eq!(r["impulses"], events.len() as u64);
    assert!(
        r["histograms"]["plant.1.publish_lag"]["count"]
            .as_u64()
            .unwrap()
            > 0
    );
}

#[test]
fn bad_process_faults_are_refused_before_anything_starts() {
    for (args, expected) in [
        (["--kill", "motor@1"], "unknown process \"motor\""),
        (["--kill", "plant@20"], "[0, 10)"),
        (["--pause", "trigger@1"], "ROLE@T:D"),
        (["--pause", "trigger@1:-2"], "positive"),
        (["--kill", "actuator@9.95"], "too close to the horizon 10"),
        (["--kill", "trigger.1@1"], "but the run has 1 replica"),
        (
            ["--kill", "plant.1@1"],
            "replica(s) of the plant (--plant-replicas)",
        ),
        (
            ["--plant-replicas", "2"],
            "--plant-replicas 2: expected 1 to 1",
        ),
        (
            ["--pause", "plant@1:5"],
            "not shorter than the stall timeout",
        ),
    ] {
        let id = unique_id("pbad");
        let mut all = vec!["--run-id", id.as_str()];
        all.extend_from_slice(&args);
        let out = wait_with_timeout(etic_run(&all), Duration::from_secs(20));
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(expected), "{stderr}");
        assert!(out.stdout.is_empty());
        assert!(shm_leftovers(&id).is_empty());
    }
}

#[test]
fn a_users_plant_from_a_scenario_file_runs_in_the_real_loop() {
    let id = unique_id("user");
    let file = format!("{}/../examples/linear-2d.toml", env!("CARGO_MANIFEST_DIR"));
    let child = etic_run(&[
        "--scenario",
        &file,
        "--speed",
        "10",
        "--horizon",
        "6",
        "--json",
        "--run-id",
        &id,
    ]);
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let r = json(&out);
    // The subject is the user's plant in the loop, not the verdict at speed 10 (78 us of wall
    // slack): a loaded machine may make an impulse late (exit 1), and the report says which.
    assert_exit_is_the_verdict(out.status.code(), &r);
    assert_eq!(r["plant"], "linear");
    assert!(r["impulses"].as_u64().unwrap() >= 1);
    assert_eq!(r["params"]["x0"].as_array().unwrap().len(), 2);
    assert!(shm_leftovers(&id).is_empty());
}

// The paper's example written as formulas in the real loop, each role process evaluating the
// formulas and certifying the constants itself: at tau = 0.065, past the paper's tau_max = 0.0578
// and below the certified 0.0716, the guarantee holds. At VERDICT_SPEED: 26 ms of wall slack.
#[test]
fn a_plant_written_as_formulas_holds_the_guarantee_past_the_papers_tau_max() {
    let id = unique_id("formula");
    let file = format!(
        "{}/../examples/paper-formula.toml",
        env!("CARGO_MANIFEST_DIR")
    );
    let child = etic_run(&[
        "--scenario",
        &file,
        "--tau",
        "0.065",
        "--speed",
        VERDICT_SPEED,
        "--horizon",
        "2",
        "--json",
        "--run-id",
        &id,
    ]);
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let r = json(&out);
    let v = &r["verdict"];
    assert_eq!(out.status.code(), Some(0), "{v}");
    assert_eq!(r["plant"], "formula");
    assert!(v["tau_max"].as_f64().unwrap() >= 0.0715, "{v}");
    assert_eq!(
        (v["admissible"].as_bool(), v["violations"].as_u64()),
        (Some(true), Some(0)),
        "{v}"
    );
    assert!(r["impulses"].as_u64().unwrap() >= 1);
    assert!(shm_leftovers(&id).is_empty());
}

// The built-in paper's example in the real loop at tau = 0.065: every role process resolves the
// run spec's `[plant] constants` (certified by default) and evaluates the theorem with etic's
// certified constants, so the guarantee holds where the paper's tau_max = 0.0578 would refuse
// the delay; with `--constants paper` the same run is outside the theorem (exit 1). At
// VERDICT_SPEED: 26 ms of wall slack.
#[test]
fn the_built_in_example_holds_the_guarantee_past_the_papers_tau_max() {
    let run = |tag: &str, extra: &[&str]| {
        let id = unique_id(tag);
        let mut args = vec![
            "--tau",
            "0.065",
            "--speed",
            VERDICT_SPEED,
            "--horizon",
            "2",
            "--json",
            "--run-id",
            &id,
        ];
        args.extend_from_slice(extra);
        let out = wait_with_timeout(etic_run(&args), Duration::from_secs(60));
        assert!(shm_leftovers(&id).is_empty());
        (out.status.code(), json(&out))
    };
    let (code, r) = run("certified", &[]);
    let v = &r["verdict"];
    assert_eq!(code, Some(0), "{v}");
    assert_eq!(r["plant"], "paper-example");
    assert!(v["tau_max"].as_f64().unwrap() >= 0.0715, "{v}");
    assert_eq!(
        (v["admissible"].as_bool(), v["violations"].as_u64()),
        (Some(true), Some(0)),
        "{v}"
    );
    let (code, r) = run("paper", &["--constants", "paper"]);
    let v = &r["verdict"];
    assert_eq!(code, Some(1), "{v}");
    assert!(
        (v["tau_max"].as_f64().unwrap() - 0.057818).abs() < 1e-6,
        "{v}"
    );
    assert_eq!(v["admissible"], false, "{v}");
}

// Every process of a run certifies the formula plant itself: with a budget of boxes small enough
// to stop Lorenz's branch and bound early, the launcher, the plant, the trigger and the actuator
// all report the same constants, spent on the same boxes. (Each process's report reaches the
// launcher as JSON text, read back without float round-tripping: equal to a few ulps.)
#[test]
fn a_certify_budget_reaches_every_process_of_a_run() {
    let id = unique_id("budget");
    let file = format!("{}/../examples/lorenz.toml", env!("CARGO_MANIFEST_DIR"));
    let child = etic_run(&[
        "--scenario",
        &file,
        "--certify-budget",
        "300",
        "--speed",
        "10",
        "--horizon",
        "1",
        "--json",
        "--run-id",
        &id,
    ]);
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let r = json(&out);
    // The subject is the constants, not the verdict (tau_max falls with the budget); the
    // verdict's accounting holds whatever the timing.
    assert_exit_is_the_verdict(out.status.code(), &r);
    let b = &r["bounds"];
    let processes = r["processes"].as_array().unwrap();
    assert_eq!(processes.len(), 3, "{processes:?}");
    let close = |a: &serde_json::Value, b: &serde_json::Value| {
        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
        (a - b).abs() <= 4.0 * f64::EPSILON * a.abs()
    };
    let mut boxes = Vec::new();
    for p in processes {
        let c = &p["certified"];
        for constant in ["L1", "mu", "L2"] {
            assert!(
                close(&c[constant], &b[constant]),
                "{}: {c} against {b}",
                p["name"]
            );
        }
        boxes.push(c["boxes"].clone());
    }
    assert!(boxes.windows(2).all(|w| w[0] == w[1]), "{boxes:?}");
    assert!(boxes[0][0].as_u64().unwrap() <= 301, "{boxes:?}");
    // A smaller budget than the default's: a looser L1 than the default certifies (32.07).
    assert!(b["L1"].as_f64().unwrap() > 33.0, "{b}");
    assert!(shm_leftovers(&id).is_empty());
}

// The trigger process's V is the plant's: in the real loop the oscillator's first event is where
// sqrt(x' P x) crosses the line, the instant `simulate` finds (0.26296), not where ||x|| does
// (0.21410), and the run's report names its V with P.
#[test]
fn the_real_loops_v_is_the_weighted_norm_of_the_plant() {
    let id = unique_id("weighted");
    let file = format!("{}/../examples/oscillator.toml", env!("CARGO_MANIFEST_DIR"));
    let child = etic_run(&[
        "--scenario",
        &file,
        "--speed",
        "10",
        "--horizon",
        "1",
        "--json",
        "--run-id",
        &id,
    ]);
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let r = json(&out);
    assert_exit_is_the_verdict(out.status.code(), &r);
    assert_eq!(r["lyapunov"]["V"], "sqrt(x' P x)", "{}", r["lyapunov"]);
    let simulated = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["simulate", "--scenario", &file, "--horizon", "1", "--json"])
        .output()
        .unwrap();
    let s = json(&simulated);
    let first = |report: &Value| report["events"][0]["t_event"].as_f64().unwrap();
    assert!(
        (first(&r) - first(&s)).abs() < 1e-6,
        "real {} against simulated {}",
        first(&r),
        first(&s)
    );
    assert!((first(&s) - 0.26296).abs() < 1e-4, "{}", first(&s));
    assert!(shm_leftovers(&id).is_empty());
}

// --plot-dir on the real loop: the real-delay histogram and the per-hop latency figure, each as
// SVG and PNG, and nothing left in shared memory.
#[test]
fn etic_run_writes_its_figures_into_plot_dir() {
    let id = unique_id("figs");
    let dir = tempfile::Builder::new()
        .prefix("etic-figs-")
        .tempdir()
        .unwrap()
        .keep();
    let figures = dir.join("figures");
    let child = etic_run(&[
        "--speed",
        "10",
        "--horizon",
        "2",
        "--run-id",
        &id,
        "--plot-dir",
        figures.to_str().unwrap(),
    ]);
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let stdout = String::from_utf8_lossy(&out.stdout);
    // The subject is the figures; the verdict at speed 10 may go either way on a loaded
    // machine, and the exit code says what the text's verdict line says.
    let held = if stdout.contains("guarantee NOT held") {
        false
    } else {
        assert!(stdout.contains("guarantee held"), "{stdout}");
        true
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(if held { 0 } else { 1 }),
        "{stdout}\n{stderr}"
    );
    assert!(stdout.contains("figures: "), "{stdout}");
    let mut names: Vec<String> = std::fs::read_dir(&figures)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "latency.png",
            "latency.svg",
            "real-delay.png",
            "real-delay.svg"
        ]
    );
    for name in &names {
        let bytes = std::fs::read(figures.join(name)).unwrap();
        assert!(bytes.len() > 1000, "{name}: {} bytes", bytes.len());
        if name.ends_with(".png") {
            assert_eq!(
                etic::figures::png::png_size(&bytes),
                Some((1000, 640)),
                "{name}"
            );
        }
    }
    let delay = std::fs::read_to_string(figures.join("real-delay.svg")).unwrap();
    assert!(delay.contains(">tau</text>") && delay.contains(">tau_max</text>"));
    let latency = std::fs::read_to_string(figures.join("latency.svg")).unwrap();
    for hop in ["state:", "snapshot:", "impulse:", "fire error:"] {
        assert!(latency.contains(hop), "{hop}");
    }
    assert!(!latency.contains("not measured"), "every hop measured");
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    std::fs::remove_dir_all(&dir).unwrap();
}

// Children die with the launcher, nothing is left behind, and the report names who a signal hit.
#[path = "real_loop/lifecycle.rs"]
mod lifecycle;

#[path = "support/second_user.rs"]
mod second_user;

#[path = "../../common/tests-shared/verdict.rs"]
mod verdict;
use verdict::assert_exit_is_the_verdict;

// A shared host: the private run directory, outputs another user cannot redirect, one live run
// per id, a killed launcher's directory removed by the next run, binaries found on PATH.
#[path = "real_loop/files.rs"]
mod files;

// iceoryx2's root: private to the run's user, and refused when another user holds it.
#[path = "real_loop/ipc_root.rs"]
mod ipc_root;

// --record: the MCAP file read back by the Python mcap package, and bad recording paths refused.
#[path = "real_loop/recording.rs"]
mod recording;

// A plant of the user's own, in Python, in the real loop.
#[path = "real_loop/foreign_plant.rs"]
mod foreign_plant;

// Peers that send what no process of the protocol may, refused at once naming the field.
#[path = "real_loop/hostile_peers.rs"]
mod hostile_peers;

// The trigger's check of a plant of the user's own against its declared f.
#[path = "real_loop/plant_drift.rs"]
mod plant_drift;

// The Python the tests above run is a virtual environment of the project's own with the tests'
// packages, not the system's Python (which Debian 12 and Ubuntu 23.04 on refuse to pip into);
// made by ./test.sh from ETIC_PYTHON when that is set (CI: Debian's /usr/bin/python3).
#[test]
fn the_tests_python_is_the_projects_own_environment_with_their_packages() {
    let check = "import sys, importlib.metadata as m, mcap, numpy, iceoryx2\n\
                 assert sys.prefix != sys.base_prefix, 'not a virtual environment: ' + sys.prefix\n\
                 print(sys._base_executable)\n\
                 print(m.version('iceoryx2'))";
    let out = Command::new(python()).args(["-c", check]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "{}: {stderr} (./test.sh makes the tests' environment)",
        python().display()
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let mut lines = stdout.lines();
    let made_from = std::fs::canonicalize(lines.next().unwrap()).unwrap();
    assert_eq!(lines.next(), Some("0.10.0"), "etic's iceoryx2 release");
    let Some(base) = std::env::var_os("ETIC_PYTHON").filter(|b| !b.is_empty()) else {
        return;
    };
    // The interpreter itself, not a launcher of it (pyenv's shims are shell scripts).
    let base = Command::new(base)
        .args(["-c", "import sys; print(sys.executable)"])
        .output()
        .unwrap();
    let base = String::from_utf8_lossy(&base.stdout).trim().to_string();
    assert_eq!(
        made_from,
        std::fs::canonicalize(&base).unwrap(),
        "made from ETIC_PYTHON"
    );
}

// `--realtime` runs every role under SCHED_FIFO and keeps the guarantee; each process says how
// it was scheduled, and a run without it says the fair scheduler.
#[test]
fn realtime_runs_every_role_under_fifo_and_the_guarantee_holds() {
    if let Some(why) = etic_common::ipc::clock::realtime_refusal() {
        // The refusal itself is what the next test checks, as a user without the privilege.
        eprintln!("skipped: this test process may not use SCHED_FIFO: {why}");
        return;
    }
    for realtime in [true, false] {
        let id = unique_id(if realtime { "rt" } else { "nort" });
        let mut args = vec!["--speed", VERDICT_SPEED, "--horizon", "1", "--json"];
        args.extend(["--run-id", &id]);
        if realtime {
            args.push("--realtime");
        }
        let out = wait_with_timeout(etic_run(&args), Duration::from_secs(60));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "stderr: {stderr}");
        let r = json(&out);
        assert_eq!(r["params"]["realtime"].as_bool(), realtime.then_some(true));
        let scheduling: Vec<&str> = r["processes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|p| p["scheduling"].as_str().unwrap())
            .collect();
        assert_eq!(scheduling.len(), 3);
        for s in &scheduling {
            if realtime {
                assert_eq!(*s, "fifo 10", "{scheduling:?}");
            } else {
                assert!(s.starts_with("normal nice"), "{scheduling:?}");
            }
        }
        assert_eq!(
            r["verdict"]["guarantee_held"],
            Value::Bool(true),
            "{}",
            r["verdict"]
        );
        assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    }
}

// A user who may not use SCHED_FIFO (no CAP_SYS_NICE, an rtprio limit of 0) asking for
// `--realtime` gets one line naming what is missing, exit 2, and nothing is started; so does
// `--realtime` with a wait that never blocks, for anyone.
#[test]
fn realtime_without_the_privilege_or_with_spinning_is_refused_before_anything_starts() {
    let id = unique_id("rtspin");
    let out = wait_with_timeout(
        etic_run(&["--realtime", "--wait", "spin", "--run-id", &id]),
        Duration::from_secs(30),
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("--wait spin") && stderr.contains("hybrid"),
        "{stderr}"
    );
    assert!(run_dirs_of(&id).is_empty() && shm_leftovers(&id).is_empty());

    // SAFETY: geteuid cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        eprintln!("skipped the unprivileged half: not root, so no other user can be run as");
        return;
    }
    let id = unique_id("rtnopriv");
    let unprivileged = Command::new("setpriv")
        .args(["--reuid=65534", "--regid=65534", "--clear-groups", "--"])
        .arg(env!("CARGO_BIN_EXE_etic"))
        .args(["run", "--realtime", "--horizon", "1", "--run-id", &id])
        .env("TMPDIR", std::env::temp_dir())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn();
    let Ok(child) = unprivileged else {
        eprintln!("skipped the unprivileged half: no setpriv to run as another user");
        return;
    };
    let out = wait_with_timeout(child, Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("--realtime")
            && stderr.contains("CAP_SYS_NICE")
            && stderr.contains("ulimit -r"),
        "{stderr}"
    );
    assert!(run_dirs_of(&id).is_empty() && shm_leftovers(&id).is_empty());
}

// The three binaries started by hand on one host of several that this machine plays (`--host`):
// they meet in that host's domain, every file of which carries the host's tag after the run's
// prefix, and run the loop to its end; the run's own domain (no host) never holds its channels.
#[test]
fn the_binaries_of_one_host_meet_in_its_own_domain() {
    let id = unique_id("host");
    let flags = ["--run-id", &id, "--speed", "10", "--horizon", "1"];
    let host = etic_common::ipc::run::HostTag::new("a").unwrap();
    let spawn = |role: &str| {
        Command::new(role_bin(role))
            .args(flags)
            .args(["--host", "a", "--json"])
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let plant = spawn("plant");
    let on_host = context_with(&flags).on_host(Some(host));
    wait_for_state_service(&on_host);
    assert!(!state_service_exists(&context_with(&flags)));
    let files = shm_leftovers(&id);
    let host_prefix = format!("iox2_etic_{id}_ha_");
    assert!(
        !files.is_empty() && files.iter().all(|f| f.starts_with(&host_prefix)),
        "{files:?}"
    );
    let (trigger, actuator) = (spawn("trigger"), spawn("actuator"));
    for (role, child) in [
        ("plant", plant),
        ("trigger", trigger),
        ("actuator", actuator),
    ] {
        let out = wait_with_timeout(child, Duration::from_secs(60));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{role}: {stderr}");
        assert_eq!(json(&out)["status"]["kind"], "completed", "{role}");
    }
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

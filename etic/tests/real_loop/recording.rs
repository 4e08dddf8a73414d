//! `etic run --record`: the recording read back by an independent reader (the Python `mcap`
//! package) holds every message the loop's receivers counted, and a recording asked for where it
//! cannot be made is refused before anything starts.

use super::assert_exit_is_the_verdict;
use super::lifecycle::{next_run_leaves_nothing, role_pids, wait_until_gone};
use super::{etic_run, json, python, shm_leftovers, unique_id, wait_with_timeout};
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

/// What `support/read_mcap.py` finds in `file` (`args` before it: `--stream`).
fn read_with_python(args: &[&str], file: &Path) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/read_mcap.py");
    let out = Command::new(python())
        .arg(&script)
        .args(args)
        .arg(file)
        .output()
        .expect("the tests' Python runs (./test.sh makes it, with the mcap package)");
    assert!(
        out.status.success(),
        "the Python mcap reader failed on {}: {}",
        file.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `etic run --json` of `horizon` model s at `speed` with run id `id` and `extra` flags, recorded
/// to `file`; its output once it completed (a loaded machine may make an impulse late: exit 1).
fn recorded_run(
    id: &str,
    speed: &str,
    horizon: &str,
    file: &Path,
    extra: &[&str],
) -> std::process::Output {
    let mut args = vec![
        "--speed",
        speed,
        "--horizon",
        horizon,
        "--run-id",
        id,
        "--json",
    ];
    args.extend_from_slice(extra);
    args.extend_from_slice(&["--record", file.to_str().unwrap()]);
    let out = wait_with_timeout(etic_run(&args), Duration::from_secs(60));
    // The subject is the recording: the verdict may go either way on a loaded machine, and the
    // report accounts for it.
    assert!(out.status.code() != Some(3), "{out:?}");
    assert_exit_is_the_verdict(out.status.code(), &json(&out));
    out
}

#[test]
fn a_recorded_run_reads_back_in_pythons_mcap_reader_with_the_reports_counts() {
    let id = unique_id("rec");
    let dir = tempfile::Builder::new()
        .prefix("etic-rec-")
        .tempdir()
        .unwrap();
    let file = dir.path().join("run.mcap");
    let out = recorded_run(&id, "10", "8", &file, &["--fault", "snapshot:delay=0.001"]);
    let report = json(&out);
    let recording = &report["recording"];
    let read = read_with_python(&[], &file);
    // What the file holds is what the writer says it wrote, topic by topic...
    assert_eq!(read["topics"], recording["messages"], "{recording}");
    // ... and what the loop's own receivers counted: every sample the trigger took, every
    // snapshot of an event, every impulse the plant applied, but for what the recorder missed
    // and counted (the whole suite on two cores can starve it; alone it misses nothing).
    let drops =
        recording["queue_drops"].as_u64().unwrap() + recording["tap_drops"].as_u64().unwrap();
    let holds = |what: &str, recorded: &Value, sent: &Value| {
        let (recorded, sent) = (recorded.as_u64().unwrap(), sent.as_u64().unwrap());
        assert!(
            recorded <= sent && sent <= recorded + drops,
            "{what}: {recorded} recorded of {sent} sent, {drops} dropped"
        );
    };
    holds(
        "samples",
        &read["topics"]["/state"],
        &report["histograms"]["trigger.state"]["count"],
    );
    let events = report["events"].as_array().unwrap().len() as u64;
    assert!(events > 5, "{events} events");
    holds("snapshots", &read["snapshots"], &events.into());
    // An impulse fired just before the horizon may be recorded yet land after the run's end,
    // unapplied, its event pending (d576959): between the applied and those plus the pending.
    let pending = report["accounting"]["pending"].as_u64().unwrap();
    let applied = report["impulses"].as_u64().unwrap();
    let recorded = read["impulses"].as_u64().unwrap();
    assert!(
        applied <= recorded + drops && recorded <= applied + pending,
        "impulses: {recorded} recorded, {applied} applied, {pending} pending, {drops} dropped"
    );
    assert!(read["final_samples"].as_u64().unwrap() <= 1);
    // The run's records are written whole when it ends.
    assert_eq!(read["topics"]["/events"], events);
    assert_eq!(
        read["topics"]["/faults"],
        report["faults"]["log"].as_array().unwrap().len() as u64
    );
    for topic in ["/state", "/snapshot", "/impulse", "/events", "/faults"] {
        assert_eq!(
            read["encodings"][topic],
            serde_json::json!(["json", "jsonschema"]),
            "{topic}"
        );
    }
    assert_eq!(read["metadata"]["etic"]["format"], "1");
    assert_eq!(read["metadata"]["etic"]["run_id"], id.as_str());
    assert_eq!(
        read["attachments"],
        serde_json::json!(["report.json", "run.toml"])
    );
    // Nothing but the recording beside it: the partial file was renamed into place.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names, ["run.mcap"]);
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

#[test]
fn a_recording_that_cannot_be_made_is_refused_in_one_line_before_the_run() {
    let dir = tempfile::Builder::new()
        .prefix("etic-rec-bad-")
        .tempdir()
        .unwrap();
    let missing = dir.path().join("no-such-dir/run.mcap");
    let not_mcap = dir.path().join("run.json");
    for (path, expected) in [
        (&missing, "does not exist"),
        (&not_mcap, "expected a file name ending in .mcap"),
        (
            &dir.path().to_path_buf(),
            "expected a file name ending in .mcap",
        ),
    ] {
        let id = unique_id("recbad");
        let out = wait_with_timeout(
            etic_run(&["--run-id", &id, "--record", path.to_str().unwrap()]),
            Duration::from_secs(30),
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(expected), "{stderr}");
        assert!(stderr.contains("--record"), "{stderr}");
        assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    }
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

// SIGKILL cannot be caught: the launcher dies with the recording unfinished. What it wrote up to
// its last closed chunk reads back in a reader that streams the file, as a viewer does.
#[test]
fn a_killed_launcher_leaves_a_partial_recording_that_reads_up_to_its_last_chunk() {
    let id = unique_id("reckill");
    let dir = tempfile::Builder::new()
        .prefix("etic-rec-kill-")
        .tempdir()
        .unwrap();
    let file = dir.path().join("run.mcap");
    let mut launcher = etic_run(&[
        "--speed",
        "1",
        "--horizon",
        "60",
        "--run-id",
        &id,
        "--record",
        file.to_str().unwrap(),
    ]);
    let pids = role_pids(&id);
    let partial_with_chunks = || {
        std::fs::read_dir(dir.path())
            .ok()?
            .flatten()
            .map(|e| e.path())
            .find(|p| p.to_string_lossy().ends_with(".partial"))
            .filter(|p| std::fs::metadata(p).is_ok_and(|m| m.len() > 64 * 1024))
    };
    let start = Instant::now();
    let partial = loop {
        if let Some(p) = partial_with_chunks() {
            break p;
        }
        if start.elapsed() > Duration::from_secs(30) {
            let _ = launcher.kill();
            panic!("no chunk of the recording written after 30 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    wait_until_gone(&pids, Duration::from_secs(10));
    assert!(!file.exists(), "only a finished recording takes its name");
    let read = read_with_python(&["--stream"], &partial);
    let samples = read["topics"]["/state"].as_u64().unwrap_or(0);
    assert!(samples > 50, "{read}");
    assert_eq!(read["metadata"]["etic"]["run_id"], id.as_str());
    next_run_leaves_nothing(&id);
}

/// `etic replay` on `file`, its exit code and its JSON report.
fn etic_replay(file: &Path) -> (Option<i32>, Value, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["replay", "--json"])
        .arg(file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    let report = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (out.status.code(), report, stderr)
}

/// `support/doctor_mcap.py SOURCE TARGET ARGS`.
fn doctor(source: &Path, target: &Path, args: &[&str]) -> Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/doctor_mcap.py");
    let out = Command::new(python())
        .arg(script)
        .arg(source)
        .arg(target)
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

// The sim-vs-real certificate: a real run replayed in virtual time with the delays it had agrees
// with it event by event, jump by jump and sample by sample; the same recording with one
// snapshot's state changed does not, and the replay names that event; files that are not whole
// recordings of this etic are refused in one line.
#[test]
fn a_replayed_recording_agrees_and_a_doctored_one_is_caught_at_its_event() {
    let id = unique_id("replay");
    let dir = tempfile::Builder::new()
        .prefix("etic-replay-")
        .tempdir()
        .unwrap();
    let file = dir.path().join("run.mcap");
    let out = recorded_run(&id, "10", "8", &file, &[]);
    let run = json(&out);
    let events = run["events"].as_array().unwrap().len() as u64;
    let (code, replay, stderr) = etic_replay(&file);
    assert_eq!(code, Some(0), "{replay}\n{stderr}");
    assert_eq!(replay["agree"], true);
    assert_eq!(replay["events"], serde_json::json!([events, events]));
    // Every snapshot, jump and sample compared, but for what the recorder missed (the whole
    // suite on two cores can starve it; it then counts each).
    let recording = &run["recording"];
    let missed: u64 = ["queue_drops", "tap_drops", "samples_missing"]
        .iter()
        .map(|k| recording[*k].as_u64().unwrap())
        .sum();
    let compared = |what: &str| replay[what]["compared"].as_u64().unwrap();
    let impulses = run["impulses"].as_u64().unwrap();
    if missed == 0 {
        assert_eq!(compared("event_states"), events);
        assert_eq!(compared("jumps"), impulses);
    } else {
        assert!(compared("event_states") <= events && compared("jumps") <= impulses);
    }
    assert!(
        compared("event_states") > 0 && compared("jumps") > 0,
        "{replay}"
    );
    assert!(compared("samples") > 1000, "{replay}");
    assert!(replay["samples"]["max_over_tolerance"].as_f64().unwrap() <= 1.0);
    assert_eq!(replay["first_disagreement"], Value::Null);

    let doctored = dir.path().join("doctored.mcap");
    let changed = doctor(&file, &doctored, &["--snapshot-x", "3", "1e-4"]);
    assert_eq!(changed["doctored"], 1, "{changed}");
    let doctored_event = changed["k"].as_u64().unwrap();
    let (code, replay, stderr) = etic_replay(&doctored);
    assert_eq!(code, Some(1), "{replay}\n{stderr}");
    assert_eq!(replay["agree"], false);
    let first = &replay["first_disagreement"];
    assert_eq!(first["what"], "event", "{first}");
    assert_eq!(first["number"], doctored_event, "{first}");

    let other_version = dir.path().join("other-version.mcap");
    doctor(&file, &other_version, &["--format", "0"]);
    let truncated = dir.path().join("truncated.mcap");
    let bytes = std::fs::read(&file).unwrap();
    std::fs::write(&truncated, &bytes[..bytes.len() / 2]).unwrap();
    let not_mcap = dir.path().join("report.mcap");
    std::fs::write(&not_mcap, serde_json::to_vec(&run).unwrap()).unwrap();
    let missing = dir.path().join("missing.mcap");
    for (path, expected) in [
        (&other_version, "format 0"),
        (&truncated, "truncated"),
        (&not_mcap, "not an MCAP file"),
        (&missing, "No such file"),
    ] {
        let (code, report, stderr) = etic_replay(path);
        assert_eq!(code, Some(2), "{}: {stderr}", path.display());
        assert_eq!(report, Value::Null, "nothing on stdout");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(expected), "{stderr}");
    }
}

// What-if from a real run: this machine's realised delays, by event number, applied to the
// simulated loop; past the recording's events they cycle, or the last one holds.
#[test]
fn simulate_applies_a_recorded_runs_delays_by_event_number() {
    let id = unique_id("whatif");
    let dir = tempfile::Builder::new()
        .prefix("etic-whatif-")
        .tempdir()
        .unwrap();
    let file = dir.path().join("run.mcap");
    let out = recorded_run(&id, "10", "6", &file, &[]);
    // Two delays already tell cycling from holding; the count of events is the real loop's
    // (CI once saw 2 in 4 model s where the simulation has 5, on a host stalling its CPUs).
    let real: Vec<f64> = json(&out)["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|e| e["real_delay"].as_f64())
        .collect();
    assert!(real.len() >= 2, "{real:?}");
    let simulate = |beyond: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_etic"))
            .args(["simulate", "--horizon", "20", "--json", "--beyond", beyond])
            .arg("--delays-from")
            .arg(&file)
            .output()
            .unwrap();
        // The recorded delays decide the verdict: its exit code is the report's.
        let report: Value = serde_json::from_slice(&out.stdout).unwrap();
        let held = report["verdict"]["guarantee_held"].as_bool();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            held.map(|h| if h { 0 } else { 1 }),
            "{stderr}"
        );
        let delays: Vec<f64> = report["events"]
            .as_array()
            .unwrap()
            .iter()
            .filter_map(|e| e["real_delay"].as_f64())
            .collect();
        delays
    };
    let close = |a: f64, b: f64| (a - b).abs() < 1e-9;
    let cycled = simulate("cycle");
    assert!(cycled.len() > real.len(), "{cycled:?}");
    for (i, d) in cycled.iter().enumerate() {
        assert!(
            close(*d, real[i % real.len()]),
            "event {}: {d} against {real:?}",
            i + 1
        );
    }
    let held = simulate("hold");
    for (i, d) in held.iter().enumerate() {
        let expected = real[i.min(real.len() - 1)];
        assert!(
            close(*d, expected),
            "event {}: {d} against {expected}",
            i + 1
        );
    }
    let bad = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["simulate", "--delays-from"])
        .arg(dir.path().join("none.mcap"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    assert_eq!(
        String::from_utf8_lossy(&bad.stderr).trim().lines().count(),
        1
    );
}

// `etic watch` from another terminal: the live run is listed with its processes, the watcher
// follows it in JSON lines and exits 0 with the run's end; a run id no run has is refused.
#[test]
fn a_watcher_lists_and_follows_a_live_run_to_its_end() {
    let id = unique_id("watch");
    let dir = tempfile::Builder::new()
        .prefix("etic-watch-")
        .tempdir()
        .unwrap();
    let file = dir.path().join("watched.mcap");
    let launcher = etic_run(&[
        "--speed",
        "1",
        "--horizon",
        "4",
        "--run-id",
        &id,
        "--json",
        "--record",
        file.to_str().unwrap(),
    ]);
    super::wait_for_state_service(&super::context_of(&id));
    let etic = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_etic"))
            .arg("watch")
            .args(args)
            .output()
            .unwrap()
    };
    let listed = etic(&["--json"]);
    assert_eq!(listed.status.code(), Some(0));
    let listed: Value = serde_json::from_slice(&listed.stdout).unwrap();
    let ours = listed["runs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["run_id"] == id.as_str())
        .unwrap_or_else(|| panic!("{id} not in {listed}"))
        .clone();
    assert!(
        ours["summary"].as_str().unwrap().contains("horizon = 4"),
        "{ours}"
    );
    let watched = etic(&[&id, "--json", "--interval", "0.5"]);
    let out = wait_with_timeout(launcher, Duration::from_secs(60));
    assert!(out.status.code() != Some(3), "{out:?}");
    let run = json(&out);
    assert_exit_is_the_verdict(out.status.code(), &run);
    assert_eq!(
        watched.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&watched.stderr)
    );
    let lines: Vec<Value> = String::from_utf8_lossy(&watched.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert!(lines.len() >= 2, "{lines:?}");
    let last = lines.last().unwrap();
    assert_eq!(last["ended"], true, "{last}");
    // At the horizon, unless the watcher missed the plant's final sample (then it saw the run
    // go); every sample it missed is counted.
    let model_time = last["model_time"].as_f64().unwrap();
    if last["missed_samples"] == 0 {
        assert!((model_time - 4.0).abs() < 1e-9, "{last}");
    } else {
        assert!(model_time > 0.0 && model_time <= 4.0 + 1e-9, "{last}");
    }
    // The watcher joined a moment after the start: it may have missed the first events.
    let events = run["events"].as_array().unwrap().len() as u64;
    let seen = last["events"].as_u64().unwrap();
    assert!(seen >= 1 && seen <= events, "{seen} of {events}");
    assert!(last["tau_max"].as_f64().unwrap() > 0.05);
    // The recorder's status, as its last chunk before the watcher's last view left it.
    let lines_with_recorder = lines.iter().filter(|l| l["recorder"].is_object()).count();
    assert!(lines_with_recorder >= 1, "{lines:?}");
    let recorder = &lines
        .iter()
        .rev()
        .find(|l| l["recorder"].is_object())
        .unwrap()["recorder"];
    assert!(recorder["messages"].as_u64().unwrap() > 0, "{recorder}");
    let refused = etic(&["no-such-run"]);
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("no-such-run"), "{stderr}");
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// A watcher still attached when the run ends (stopped here, so that it is) holds the files it
// opened: they are not the run's leftovers (issue 24, item 10: 20 of them were listed), and they
// go with the watcher.
#[test]
fn a_watchers_files_are_not_the_runs_leftovers() {
    use std::io::BufRead;
    let id = unique_id("watchleft");
    let launcher = etic_run(&["--speed", "1", "--horizon", "3", "--run-id", &id, "--json"]);
    super::wait_for_state_service(&super::context_of(&id));
    let mut watcher = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["watch", &id, "--json", "--interval", "0.2"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut lines = std::io::BufReader::new(watcher.stdout.take().unwrap()).lines();
    // Attached once it printed a line (it exits at once if it cannot attach).
    let first = lines.next().and_then(Result::ok);
    assert!(first.is_some(), "the watcher printed nothing");
    let pid = watcher.id() as libc::pid_t;
    // SAFETY: signalling the watcher this test started.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    let out = wait_with_timeout(launcher, Duration::from_secs(60));
    let held = shm_leftovers(&id);
    // SAFETY: as above.
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let rest = std::thread::spawn(move || lines.count());
    let r = json(&out);
    assert!(
        r["resources"]["leftover_resources"]
            .as_array()
            .unwrap()
            .is_empty(),
        "{}",
        r["resources"]
    );
    assert!(
        !held.is_empty(),
        "the watcher held nothing: the test shows nothing"
    );
    let start = Instant::now();
    while watcher.try_wait().unwrap().is_none() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the watcher did not end"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    rest.join().unwrap();
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// `etic watch` attached late (after the run's second event) counts the run's totals from its
// start, as the run's report does: the events, the impulses and the largest real delay the
// run had before the watcher came, read from the roles' journals, not only what its taps saw.
#[test]
fn a_watcher_attached_late_counts_the_runs_totals_from_its_start() {
    let id = unique_id("watchlate");
    let launcher = etic_run(&["--speed", "2", "--horizon", "8", "--run-id", &id, "--json"]);
    let trigger = super::journal_of(super::wait_for_pid("trigger", &id));
    super::wait_for_records(&trigger, "event", 2);
    let watched = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["watch", &id, "--json", "--interval", "0.5"])
        .output()
        .unwrap();
    let out = wait_with_timeout(launcher, Duration::from_secs(60));
    assert!(out.status.code() != Some(3), "{out:?}");
    let run = json(&out);
    assert_exit_is_the_verdict(out.status.code(), &run);
    let stderr = String::from_utf8_lossy(&watched.stderr);
    assert_eq!(watched.status.code(), Some(0), "{stderr}");
    let text = String::from_utf8_lossy(&watched.stdout);
    let last: Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert_eq!(last["ended"], true, "{last}");
    assert_eq!(last["counted_from"], "run_start", "{last}");
    let events = run["events"].as_array().unwrap().len() as u64;
    assert!(events >= 3, "{run}");
    assert_eq!(last["events"].as_u64(), Some(events), "{last}");
    assert_eq!(last["impulses"], run["impulses"], "{last}");
    assert_eq!(last["max_real_delay"], run["real_delay"]["max"], "{last}");
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// A run started by hand records too: --record given to one of the three binaries records every
// process's messages, with that process's report attached.
#[test]
fn a_role_started_by_hand_records_the_whole_loop() {
    let id = unique_id("handrec");
    let dir = tempfile::Builder::new()
        .prefix("etic-handrec-")
        .tempdir()
        .unwrap();
    let file = dir.path().join("by-hand.mcap");
    let flags = ["--run-id", id.as_str(), "--speed", "10", "--horizon", "3"];
    let start = |role: &str, extra: &[&str]| {
        Command::new(super::role_bin(role))
            .args(flags)
            .args(extra)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let plant = start("plant", &["--record", file.to_str().unwrap()]);
    let trigger = start("trigger", &[]);
    let actuator = start("actuator", &[]);
    for (role, child) in [
        ("plant", plant),
        ("trigger", trigger),
        ("actuator", actuator),
    ] {
        let out = wait_with_timeout(child, Duration::from_secs(60));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{role}: {stderr}");
        if role == "plant" {
            assert!(stderr.contains("recorded"), "{stderr}");
        }
    }
    let read = read_with_python(&[], &file);
    assert!(read["topics"]["/state"].as_u64().unwrap() > 100, "{read}");
    assert!(read["snapshots"].as_u64().unwrap() >= 1, "{read}");
    assert!(read["impulses"].as_u64().unwrap() >= 1, "{read}");
    assert!(read["final_samples"].as_u64().unwrap() <= 1, "{read}");
    assert_eq!(
        read["attachments"],
        serde_json::json!(["report.json", "run.toml"])
    );
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

/// A change to each message's JSON, by topic and number on it (`None` drops it).
type MessageChange<'a> = &'a dyn Fn(&str, u64, Value) -> Option<Value>;

/// A change to the run.toml attachment's text.
type SpecChange<'a> = &'a dyn Fn(String) -> String;

/// How [`rewrite`] changes a recording: each message's JSON by its topic (`None` drops it), and
/// the run.toml attachment's text (with `summary`, the metadata's summary line too).
struct Doctoring<'a> {
    message: MessageChange<'a>,
    spec: SpecChange<'a>,
    summary: bool,
    compression: Option<mcap::Compression>,
}

impl Default for Doctoring<'_> {
    fn default() -> Self {
        Self {
            message: &|_, _, v| Some(v),
            spec: &|s| s,
            summary: false,
            compression: None,
        }
    }
}

/// `source` (a recording of this etic) rewritten to `target` by the mcap crate's writer, with
/// `doctoring` applied; messages are numbered per topic from 0, as the reader's errors number
/// them.
fn rewrite(source: &Path, target: &Path, doctoring: &Doctoring<'_>) {
    use mcap::records::Record;
    use std::collections::HashMap;
    let bytes = std::fs::read(source).unwrap();
    let out = std::io::BufWriter::new(std::fs::File::create(target).unwrap());
    let mut writer = mcap::WriteOptions::new()
        .compression(doctoring.compression)
        .chunk_size(Some(1 << 16))
        .create(out)
        .unwrap();
    let (mut schemas, mut channels) = (HashMap::new(), HashMap::new());
    let mut topics: HashMap<u16, String> = HashMap::new();
    let mut counts: HashMap<String, u64> = HashMap::new();
    for record in mcap::read::ChunkFlattener::new(&bytes).unwrap() {
        match record.unwrap() {
            Record::Schema { header, data } => {
                let id = writer
                    .add_schema(&header.name, &header.encoding, &data)
                    .unwrap();
                schemas.insert(header.id, id);
            }
            Record::Channel(c) => {
                let schema = schemas.get(&c.schema_id).copied().unwrap_or(0);
                let id = writer
                    .add_channel(schema, &c.topic, &c.message_encoding, &c.metadata)
                    .unwrap();
                channels.insert(c.id, id);
                topics.insert(c.id, c.topic);
            }
            Record::Message { header, data } => {
                let topic = &topics[&header.channel_id];
                let index = counts.entry(topic.clone()).or_default();
                let value: Value = serde_json::from_slice(&data).unwrap();
                let kept = (doctoring.message)(topic, *index, value);
                *index += 1;
                let Some(value) = kept else { continue };
                let header = mcap::records::MessageHeader {
                    channel_id: channels[&header.channel_id],
                    ..header
                };
                let data = serde_json::to_vec(&value).unwrap();
                writer.write_to_known_channel(&header, &data).unwrap();
            }
            Record::Metadata(mut m) => {
                if let Some(line) = m.metadata.get_mut("summary").filter(|_| doctoring.summary) {
                    *line = (doctoring.spec)(line.clone());
                }
                writer.write_metadata(&m).unwrap()
            }
            Record::Attachment { header, data, .. } => {
                let data = if header.name == "run.toml" {
                    (doctoring.spec)(String::from_utf8(data.into_owned()).unwrap()).into_bytes()
                } else {
                    data.into_owned()
                };
                let attachment = mcap::Attachment {
                    log_time: header.log_time,
                    create_time: header.create_time,
                    name: header.name,
                    media_type: header.media_type,
                    data: std::borrow::Cow::Owned(data),
                };
                writer.attach(&attachment).unwrap();
            }
            _ => {}
        }
    }
    writer.finish().unwrap();
}

/// A run of 6 model s at 10x recorded into `dir`, and its replay's verdict (it must agree).
fn recorded_and_replayed(tag: &str, dir: &Path) -> std::path::PathBuf {
    let file = dir.join("run.mcap");
    recorded_run(&unique_id(tag), "10", "6", &file, &[]);
    let (code, replay, stderr) = etic_replay(&file);
    assert_eq!(code, Some(0), "{replay}\n{stderr}");
    file
}

// Doctored content never agrees: a recording with every /state message removed compared nothing
// and "agreed" (exit 0); a sample of 200 000 components under a 3-D spec made a 2.6 MB line; an
// impulse's u, an event's k, a sample at t = -5 and the spec's tau changed all agreed. Each is
// now refused in one short line (exit 2), or disagrees (exit 1) where the loop computed it.
#[test]
fn doctored_recordings_are_refused_or_disagree_never_agree() {
    let dir = tempfile::Builder::new()
        .prefix("etic-doctored-")
        .tempdir()
        .unwrap();
    let file = recorded_and_replayed("doctor", dir.path());
    let on = |topic: &'static str, change: &'static dyn Fn(u64, &mut Value) -> bool| {
        move |t: &str, i: u64, mut v: Value| {
            if t == topic {
                return change(i, &mut v).then_some(v);
            }
            Some(v)
        }
    };
    let no_states = on("/state", &|_, _| false);
    let wide = on("/state", &|i, v| {
        if i == 10 {
            v["x"] = Value::from(vec![0.5; 200_000]);
        }
        true
    });
    let before_zero = on("/state", &|i, v| {
        if i == 10 {
            v["t"] = Value::from(-5.0);
        }
        true
    });
    let renumbered = on("/events", &|_, v| {
        if v["k"] == 2 {
            v["k"] = Value::from(7);
        }
        true
    });
    let huge_u = on("/impulse", &|_, v| {
        if v["k"] == 2 && v["announce"] == false {
            v["u"][0] = Value::from(1e308);
        }
        true
    });
    let refused: [(&str, MessageChange<'_>, &str); 4] = [
        (
            "no-states",
            &no_states,
            "holds no state samples of the plant",
        ),
        (
            "wide",
            &wide,
            "message 10 on /state has vectors of 200000 components, but the recorded spec's \
             plant has 3",
        ),
        ("before-zero", &before_zero, "is at t = -5"),
        (
            "renumbered",
            &renumbered,
            "is event 3, expected each of 1 to",
        ),
    ];
    for (name, message, expected) in refused {
        let target = dir.path().join(format!("{name}.mcap"));
        let doctoring = Doctoring {
            message,
            ..Doctoring::default()
        };
        rewrite(&file, &target, &doctoring);
        let (code, report, stderr) = etic_replay(&target);
        assert_eq!(code, Some(2), "{name}: {report}\n{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{name}: {stderr}");
        assert!(stderr.len() < 400, "{name}: {} bytes", stderr.len());
        assert!(stderr.contains(expected), "{name}: {stderr}");
    }
    // The spec changed alone no longer says what its summary line says; changed with it, its
    // tau is not the delay every snapshot and impulse was due at.
    let changes: [(&str, SpecChange<'_>, bool, &str); 2] = [
        (
            "a",
            &|s| s.replace("a = 0.294", "a = 0.3"),
            false,
            "the spec was changed after the run",
        ),
        (
            "tau",
            &|s| s.replace("tau = 0.05", "tau = 0.04"),
            true,
            "0.05 after it, but the recorded spec's tau is 0.04",
        ),
    ];
    for (name, change, summary, expected) in changes {
        let target = dir.path().join(format!("spec-{name}.mcap"));
        let doctoring = Doctoring {
            spec: change,
            summary,
            ..Doctoring::default()
        };
        rewrite(&file, &target, &doctoring);
        let (code, _, stderr) = etic_replay(&target);
        assert_eq!(code, Some(2), "{name}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{name}: {stderr}");
        assert!(stderr.contains(expected), "{name}: {stderr}");
    }
    let pushed = dir.path().join("huge-u.mcap");
    let doctoring = Doctoring {
        message: &huge_u,
        ..Doctoring::default()
    };
    rewrite(&file, &pushed, &doctoring);
    let (code, replay, stderr) = etic_replay(&pushed);
    assert_eq!(code, Some(1), "{replay}\n{stderr}");
    let first = &replay["first_disagreement"];
    assert_eq!(first["what"], "control", "{first}");
    assert_eq!(first["number"], 2, "{first}");
    // `--delays-from` numbers its delays by event: a number near 2^64 was a vector that long.
    let far = on("/events", &|_, v| {
        if v["k"] == 2 {
            v["k"] = Value::from(u64::MAX);
        }
        true
    });
    let far_file = dir.path().join("far.mcap");
    let doctoring = Doctoring {
        message: &far,
        ..Doctoring::default()
    };
    rewrite(&file, &far_file, &doctoring);
    let out = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["simulate", "--horizon", "5", "--delays-from"])
        .arg(&far_file)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("skip or repeat a number"), "{stderr}");
}

// Other writers compress chunks by default (zstd, lz4), which etic refused as "not readable": a
// real recording rewritten so replays as the original does. A digit of a state sample changed
// in the file after it was written is refused naming its chunk (its CRC), not replayed.
#[test]
fn compressed_recordings_replay_and_a_changed_chunk_is_refused() {
    let dir = tempfile::Builder::new()
        .prefix("etic-compressed-")
        .tempdir()
        .unwrap();
    let file = recorded_and_replayed("zstd", dir.path());
    let (_, plain, _) = etic_replay(&file);
    for (name, compression) in [
        ("zstd", mcap::Compression::Zstd),
        ("lz4", mcap::Compression::Lz4),
    ] {
        let target = dir.path().join(format!("{name}.mcap"));
        let doctoring = Doctoring {
            compression: Some(compression),
            ..Doctoring::default()
        };
        rewrite(&file, &target, &doctoring);
        let (code, replay, stderr) = etic_replay(&target);
        assert_eq!(code, Some(0), "{name}: {replay}\n{stderr}");
        for field in ["events", "samples", "jumps", "controls", "event_states"] {
            assert_eq!(replay[field], plain[field], "{name}: {field}");
        }
    }
    let mut bytes = std::fs::read(&file).unwrap();
    let samples: Vec<usize> = bytes
        .windows(5)
        .enumerate()
        .filter(|(_, w)| w == b"\"x\":[")
        .map(|(i, _)| i)
        .collect();
    let middle = samples[samples.len() / 2];
    let digit = middle
        + bytes[middle..]
            .iter()
            .position(|b| (b'1'..=b'9').contains(b))
            .unwrap();
    bytes[digit] = if bytes[digit] == b'9' {
        b'1'
    } else {
        bytes[digit] + 1
    };
    let changed = dir.path().join("changed.mcap");
    std::fs::write(&changed, &bytes).unwrap();
    let (code, report, stderr) = etic_replay(&changed);
    assert_eq!(code, Some(2), "{report}\n{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("chunk ") && stderr.contains("CRC is 0x"),
        "{stderr}"
    );
}

/// The messages per topic in the whole chunks of `file` (cut short anywhere), as the mcap
/// crate's reader finds them: what any reader of a partial recording gets.
fn messages_in_whole_chunks(file: &Path) -> std::collections::BTreeMap<String, u64> {
    use mcap::records::Record;
    let bytes = std::fs::read(file).unwrap();
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let mut topics = std::collections::HashMap::new();
    let mut counts = std::collections::BTreeMap::new();
    for record in mcap::read::LinearReader::new_with_options(&bytes, options).unwrap() {
        let Ok(Record::Chunk { header, data }) = record else {
            if record.is_err() {
                break;
            }
            continue;
        };
        for inner in mcap::read::ChunkReader::new(header, &data).unwrap() {
            match inner.unwrap() {
                Record::Channel(c) => {
                    topics.insert(c.id, c.topic);
                }
                Record::Message { header, .. } => {
                    *counts
                        .entry(topics[&header.channel_id].clone())
                        .or_default() += 1;
                }
                _ => {}
            }
        }
    }
    counts
}

/// The one `.partial` file in `dir`, if there is one.
fn partial_in(dir: &Path) -> Option<std::path::PathBuf> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.to_string_lossy().ends_with(".partial"))
}

// A final rename that failed (here: a directory put where the recording goes, during the run)
// deleted the recording with its temporary name. The finished file is kept under its partial
// name, named in the error, and replays.
#[test]
fn a_failed_final_rename_keeps_the_recording_and_names_it() {
    let id = unique_id("rename");
    let dir = tempfile::Builder::new()
        .prefix("etic-rename-")
        .tempdir()
        .unwrap();
    let file = dir.path().join("run.mcap");
    let file_arg = file.to_str().unwrap().to_string();
    let args = [
        "--speed",
        "10",
        "--horizon",
        "8",
        "--run-id",
        &id,
        "--quiet",
        "--record",
        &file_arg,
    ];
    let child = etic_run(&args);
    let deadline = Instant::now() + Duration::from_secs(30);
    while partial_in(dir.path()).is_none() {
        assert!(Instant::now() < deadline, "no partial file appeared");
        std::thread::sleep(Duration::from_millis(5));
    }
    std::fs::create_dir(&file).unwrap();
    std::fs::write(file.join("occupied"), b"").unwrap();
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    let partial = partial_in(dir.path()).expect("the partial file is kept");
    let line = stderr.lines().last().unwrap();
    assert!(
        line.contains(&format!(
            "the recording is complete in {} but could not be renamed to {}",
            partial.display(),
            file.display()
        )),
        "{stderr}"
    );
    let (code, replay, stderr) = etic_replay(&partial);
    assert_eq!(code, Some(0), "{replay}\n{stderr}");
    next_run_leaves_nothing(&id);
}

/// A tmpfs of `size` mounted on a private directory, unmounted when dropped; `Err` says why
/// none could be mounted (not root, no mount namespace rights).
struct SmallDisk {
    dir: tempfile::TempDir,
}

impl SmallDisk {
    fn mount(size: &str) -> Result<Self, String> {
        let dir = tempfile::Builder::new()
            .prefix("etic-full-")
            .tempdir()
            .unwrap();
        let out = Command::new("mount")
            .args([
                "-t",
                "tmpfs",
                "-o",
                &format!("size={size},mode=0700"),
                "tmpfs",
            ])
            .arg(dir.path())
            .output()
            .map_err(|e| format!("mount: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "mount -t tmpfs failed: {}",
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
        Ok(Self { dir })
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.dir.path()).status();
    }
}

// A disk that fills while recording: the error names the full disk, the partial file stays and
// reads up to its last whole chunk, and the report's `recording` says exactly what that holds.
#[test]
fn a_full_disk_while_recording_keeps_the_partial_and_says_what_it_holds() {
    let disk = match SmallDisk::mount("512k") {
        Ok(disk) => disk,
        Err(reason) => {
            eprintln!("skipped: {reason}");
            return;
        }
    };
    let id = unique_id("diskfull");
    let file = disk.dir.path().join("run.mcap");
    let args = [
        "--speed",
        "10",
        "--horizon",
        "20",
        "--run-id",
        &id,
        "--json",
        "--record",
        file.to_str().unwrap(),
    ];
    let out = wait_with_timeout(etic_run(&args), Duration::from_secs(90));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    let dir = disk.dir.path().display().to_string();
    let last = stderr.lines().last().unwrap();
    assert!(
        last.contains(&format!("the disk holding {dir} is full")),
        "{stderr}"
    );
    let report = json(&out);
    let recording = &report["recording"];
    let partial = std::path::PathBuf::from(recording["file"].as_str().unwrap());
    assert_eq!(
        partial_in(disk.dir.path()).as_ref(),
        Some(&partial),
        "{recording}"
    );
    assert!(last.contains(&partial.display().to_string()), "{stderr}");
    assert!(
        recording["failure"].as_str().unwrap().contains("is full"),
        "{recording}"
    );
    let on_disk = messages_in_whole_chunks(&partial);
    assert!(
        on_disk.get("/state").copied().unwrap_or(0) > 0,
        "{on_disk:?}"
    );
    let said: std::collections::BTreeMap<String, u64> =
        serde_json::from_value(recording["messages"].clone()).unwrap();
    assert_eq!(said, on_disk, "{recording}");
    assert!(!file.exists());
    next_run_leaves_nothing(&id);
}

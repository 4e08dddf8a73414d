//! `etic run --hosts`: the whole loop launched across two host domains of one machine, bridged
//! over Zenoh on 127.0.0.1 by two `etic-bridge` processes the launcher starts, and its report:
//! the clocks' offset and uncertainty, each network hop, a verdict that certifies a delay only by
//! more than the clock uncertainty, and a bridge that dies named.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

mod support;
#[path = "../../common/tests-shared/verdict.rs"]
mod verdict;
use support::{
    check_the_network_and_the_classes, etic, main_binary, private_dir, report_of, run_across_hosts,
    shm_files, spawn, wait_with_timeout,
};

/// At speed 0.25 the wall slack is 31 ms: a margin for the two network hops of these debug
/// builds (p50 about 1.4 ms each, p99 10-13 ms, against 0.2-0.8 ms in a release build), the
/// clock uncertainty (about 0.05 ms, and 100 ppm of drift: 1 ms over the run) and the host's
/// stalls of a CPU (up to 20-35 ms, rarely) while the rest of the suite runs on two cores.
/// Speeds 1 and 10 (7.8 and 0.78 ms) are the benchmark's (`etic bench loop --transport
/// shm,zenoh`, release builds). (A shorter tau would widen the slack but not the envelope,
/// which is the nominal tau's: a delay well past tau breaks it.)
#[test]
fn etic_run_hosts_keeps_the_guarantee_across_the_bridge() {
    let run_id = format!("thosts{}", std::process::id());
    let histograms = private_dir("hosts-histograms");
    let (out, report) = run_across_hosts(
        &run_id,
        &[
            "--speed",
            "0.25",
            "--horizon",
            "2.5",
            "--histograms",
            histograms.to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(0), "{stderr}\n{}", report["stop"]);
    // The roles on both hosts write their histograms (the bridges take no --histograms).
    for name in [
        "plant-real_delay.hgrm",
        "trigger-state.hgrm",
        "actuator-fire_error.hgrm",
    ] {
        assert!(histograms.join(name).is_file(), "no {name}: {stderr}");
    }
    std::fs::remove_dir_all(&histograms).unwrap();
    assert_eq!(report["params"]["hosts"], true);
    check_the_network_and_the_classes(&report, &run_id);
    // 10 s of wall time: the offset narrowed again during the run, so the uncertainty of the
    // later impulses is the refreshed one, not the first exchange's grown by 1 ms of drift.
    let clock = &report["network"]["clock"];
    assert!(clock["refreshed"].as_array().unwrap().len() >= 2, "{clock}");
    let largest = report["verdict"]["clock_uncertainty"].as_f64().unwrap();
    let first = clock["uncertainty_ns"].as_f64().unwrap() * 1e-9 * 0.25;
    let drifted = first + 100e-6 * 10.0 * 0.25;
    assert!(largest < drifted, "{largest} against {drifted}: {clock}");
    let accounting = &report["accounting"];
    assert!(accounting["on_time"].as_u64().unwrap() >= 2, "{accounting}");
    for zero in ["late", "uncertain", "lost"] {
        assert_eq!(accounting[zero], 0, "{accounting}");
    }
    assert_eq!(report["verdict"]["guarantee_held"], true);
}

/// The two other splits, at speed 0.25 as above: the plant and the actuator on one host, the
/// trigger alone on the other (the samples go out and the snapshots come back); the plant and
/// the trigger on one, the actuator alone on the other (the snapshots go out and the impulses
/// come back). Each carries its own channels, keeps the guarantee and leaves nothing behind.
#[test]
fn every_split_carries_the_channels_between_its_hosts_and_keeps_the_guarantee() {
    for split in ["plant-actuator", "plant-trigger"] {
        let run_id = format!("thsplit{}{}", &split[6..7], std::process::id());
        let (out, report) = run_across_hosts(
            &run_id,
            &["--split", split, "--speed", "0.25", "--horizon", "2"],
        );
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(
            out.status.code(),
            Some(0),
            "{split}: {stderr}\n{}",
            report["stop"]
        );
        assert_eq!(report["network"]["split"], split);
        assert_eq!(report["params"]["split"], split, "{}", report["params"]);
        check_the_network_and_the_classes(&report, &run_id);
        let accounting = &report["accounting"];
        assert!(accounting["on_time"].as_u64().unwrap() >= 2, "{accounting}");
        for zero in ["late", "uncertain", "lost"] {
            assert_eq!(accounting[zero], 0, "{split}: {accounting}");
        }
    }
}

/// With the actuator beside the plant, the network's latency comes out of tau (50 ms of wall
/// time at speed 1) and only the actuator's local hop out of the slack (7.8 ms): at speed 1
/// the loop across hosts keeps the guarantee in these debug builds (network hops p50 0.4-1.1
/// ms, p99 2-6 ms here), as the plant split does only at lower speeds.
#[test]
fn with_the_actuator_beside_the_plant_the_guarantee_holds_at_speed_1() {
    let run_id = format!("thspeed1{}", std::process::id());
    let (out, report) = run_across_hosts(
        &run_id,
        &[
            "--split",
            "plant-actuator",
            "--speed",
            "1",
            "--horizon",
            "6",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stderr}\n{}\n{}\n{}",
        report["verdict"],
        report["accounting"],
        report["network"]
    );
    check_the_network_and_the_classes(&report, &run_id);
    assert_eq!(report["verdict"]["guarantee_held"], true);
    assert!(report["accounting"]["on_time"].as_u64().unwrap() >= 5);
}

/// Replicas across hosts with the plant alone on its host: two triggers and two actuators on
/// the control host, each bridge carrying the first copy of every message and leaving the later
/// one home, and no shadow (it would hold from snapshots that cross the network only tau before
/// their impulses). At speed 1, in these debug builds, alongside the suite's other loops: the
/// guarantee holds.
#[test]
fn replicas_of_the_trigger_and_the_actuator_cross_with_the_plant_alone_on_its_host() {
    let run_id = format!("threpl{}", std::process::id());
    let (out, report) = run_across_hosts(
        &run_id,
        &["--replicas", "2", "--speed", "1", "--horizon", "4"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stderr}\n{}\n{}",
        report["verdict"],
        report["accounting"]
    );
    assert_eq!(report["params"]["replicas"], 2);
    assert_eq!(report["params"]["plant_replicas"], 1);
    assert_eq!(report["plant_shadow"], Value::Null);
    check_the_network_and_the_classes(&report, &run_id);
    let events = report["accounting"]["events"].as_u64().unwrap();
    assert!(events >= 4, "{}", report["accounting"]);
    // Both actuators fired every impulse; the second copy of each stayed on the control host.
    let bridges = report["network"]["bridges"].as_array().unwrap();
    assert_eq!(bridges[0]["later_copies"], 0, "{bridges:?}");
    assert!(
        bridges[1]["later_copies"].as_u64().unwrap() >= events,
        "{bridges:?}"
    );
    assert_eq!(report["network"]["impulses"][0], report["impulses"]);
}

/// At speed 10 the wall slack is 0.78 ms, of which the clock uncertainty takes 0.05-0.15 ms: a
/// release build's two hops fit at p50 (0.2-0.4 ms each) but a debug build's do not (1.4 ms),
/// and a stall of the host's past the rest makes an impulse late. So this test holds the loop
/// to closing over the bridge with every impulse classed by its delay; `etic-bench loop
/// --transport zenoh` measures how often a release build keeps the guarantee.
#[test]
fn etic_run_hosts_closes_the_loop_at_speed_10_and_classes_every_impulse() {
    let run_id = format!("thosts10x{}", std::process::id());
    // 30 s of wall time: past the 26 s in which a Zenoh queue nobody reads (the ready notices
    // every 100 ms) once filled and blocked every channel's messages.
    let (out, report) = run_across_hosts(&run_id, &["--speed", "10", "--horizon", "300"]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    // 0: the guarantee held; 1: an impulse was late or uncertain, as the report accounts.
    // Never a failure.
    assert!(out.status.code() != Some(3), "{stderr}\n{}", report["stop"]);
    verdict::assert_exit_is_the_verdict(out.status.code(), &report);
    assert_eq!(report["stop"]["kind"], "horizon", "{}", report["stop"]);
    check_the_network_and_the_classes(&report, &run_id);
    // The samples cross to the trigger's host: each step goes out alone, none held in a group
    // (the samples also count the jumps' and the last, which are no group).
    let pacing = &report["pacing"];
    assert_eq!(pacing["longest_group_steps"], 1, "{pacing}");
    assert!(
        pacing["rule"].as_str().unwrap().contains("alone"),
        "{pacing}"
    );
    // Every event accounted for, most with their impulse back across the bridge (in a debug
    // build on a loaded host many of them late, and one late past the trigger's deadline is
    // counted lost).
    let a = &report["accounting"];
    let n = |k: &str| a[k].as_u64().unwrap();
    // (1 to 2 events a model second: where each impulse lands changes the ones after.)
    assert!(n("events") >= 150, "{a}");
    assert_eq!(
        n("on_time") + n("uncertain") + n("late") + n("lost") + n("pending"),
        n("events"),
        "{a}"
    );
    // Lost are those whose impulse never came back across: a few in a debug build, never the
    // rest of the run.
    assert!(n("lost") * 20 <= n("events"), "{a}");
    assert!(
        report["impulses"].as_u64().unwrap() * 10 >= n("events") * 9,
        "{a}"
    );
}

/// The plant's pid in run `run_id` and its journal, once the plant runs.
fn wait_for_plant_journal(run_id: &str) -> PathBuf {
    let start = Instant::now();
    loop {
        if let Some(args) = process_args("plant", run_id, None) {
            let i = args.iter().position(|a| a == "--journal").unwrap();
            return PathBuf::from(&args[i + 1]);
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no plant process"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The arguments of the process of `binary` in run `run_id` (with `word` among them, if given),
/// and its pid first.
fn process_args(binary: &str, run_id: &str, word: Option<&str>) -> Option<Vec<String>> {
    for entry in std::fs::read_dir("/proc").ok()?.flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let mut args: Vec<String> = cmdline
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        let is_it = args
            .first()
            .is_some_and(|a| a.ends_with(&format!("/{binary}")));
        if is_it
            && args.iter().any(|a| a == run_id)
            && word.is_none_or(|w| args.iter().any(|a| a == w))
        {
            args.insert(0, pid.to_string());
            return Some(args);
        }
    }
    None
}

/// How many impulses the journal at `path` holds as applied.
fn applied_in(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|r| r["kind"] == "applied")
        .count()
}

/// Runs across hosts until an impulse has crossed both ways, then sends `signal` to the bridge
/// of host `side` (`plant` or `control`); the run's end, its report and the bridge's pid.
fn signal_a_bridge_mid_run(tag: &str, side: &str, signal: i32) -> (Output, Value, i32) {
    let run_id = format!("th{tag}{}", std::process::id());
    let run = spawn(etic(&[
        "run",
        "--hosts",
        "--json",
        "--run-id",
        &run_id,
        "--speed",
        "1",
        "--horizon",
        "60",
    ]));
    let journal = wait_for_plant_journal(&run_id);
    let start = Instant::now();
    while applied_in(&journal) == 0 {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no impulse crossed"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let bridge = process_args("etic-bridge", &run_id, Some(side)).expect("the bridge");
    let pid: i32 = bridge[0].parse().unwrap();
    // SAFETY: signalling a process of our own run.
    unsafe { libc::kill(pid, signal) };
    let out = wait_with_timeout(run, Duration::from_secs(60));
    let report = report_of(&out);
    assert_eq!(
        report["resources"]["leftover_resources"],
        Value::Array(vec![])
    );
    assert!(shm_files(&run_id).is_empty(), "{:?}", shm_files(&run_id));
    assert!(process_args("etic-bridge", &run_id, None).is_none());
    (out, report, pid)
}

// The plant's bridge SIGKILLed once an impulse has crossed both ways: the run fails naming it
// (exit 3), every process ends, and nothing is left in shared memory. The control host's bridge
// stopped by a SIGTERM from outside the run: it leaves cleanly (exit 143), and the run fails
// naming the signal as one etic did not send.
#[test]
fn a_bridge_killed_mid_run_is_named_and_nothing_is_left_behind() {
    let (out, report, pid) = signal_a_bridge_mid_run("kill", "plant", libc::SIGKILL);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    let message = report["stop"]["message"].as_str().unwrap_or_default();
    assert!(
        message.contains(&format!(
            "the bridge.plant process (pid {pid}) was killed by signal 9"
        )),
        "{}",
        report["stop"]
    );
    assert_eq!(report["network"]["bridges"][0]["signal"], 9);

    let (out, report, pid) = signal_a_bridge_mid_run("term", "control", libc::SIGTERM);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    let message = report["stop"]["message"].as_str().unwrap_or_default();
    assert!(
        message.contains(&format!(
            "the bridge.control process (pid {pid}) was stopped by signal 15 (SIGTERM)"
        )) && message.contains("which etic did not send"),
        "{}",
        report["stop"]
    );
    let control = report["network"]["bridges"]
        .as_array()
        .unwrap()
        .iter()
        .find(|b| b["name"] == "bridge.control")
        .unwrap();
    assert_eq!(control["exit_code"], 143, "{control}");
}

/// `--kill bridge.plant@T` under `etic run --hosts`: the launcher kills the plant's bridge
/// between two events and starts it again; the new one takes the run up (the control host's
/// bridge says its processes are there every 100 ms, and the state channel's history fills the
/// samples of the gap, those carried before dropped as repeated). At speed 0.25 no impulse is
/// due in the gap: every event on time, exit 0, the drop in the report.
#[test]
fn a_bridge_killed_by_a_fault_is_started_again_and_the_run_goes_on() {
    let run_id = format!("thfkill{}", std::process::id());
    let (out, report) = run_across_hosts(
        &run_id,
        &[
            "--speed",
            "0.25",
            "--horizon",
            "2.5",
            "--kill",
            "bridge.plant@1.0",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stderr}\n{}\n{}",
        report["stop"],
        report["accounting"]
    );
    let log = &report["process_faults"]["log"][0];
    assert_eq!(log["role"], "bridge.plant", "{log}");
    assert_eq!(log["kind"], "kill", "{log}");
    assert!(
        log["new_pid"].as_u64().is_some() && log["back_at"].as_f64().is_some(),
        "{log}"
    );
    let bridges = report["network"]["bridges"].as_array().unwrap();
    let lives: Vec<(&str, u64, bool)> = bridges
        .iter()
        .map(|b| {
            (
                b["name"].as_str().unwrap(),
                b["life"].as_u64().unwrap(),
                b["killed_by_fault"].as_bool().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        lives,
        [
            ("bridge.plant", 0, true),
            ("bridge.control", 0, false),
            ("bridge.plant", 1, false)
        ],
        "{bridges:?}"
    );
    assert_eq!(bridges[0]["signal"], 9, "{bridges:?}");
    assert_eq!(bridges[0]["pid"], log["pid"], "{bridges:?}");
    assert_eq!(bridges[2]["exit_code"], 0, "{bridges:?}");
    // The control host's bridge saw the link drop at the kill and come back.
    let downs = report["network"]["link_downs"].as_array().unwrap();
    assert!(!downs.is_empty(), "{}", report["network"]);
    let killed_at = log["done_at"].as_f64().unwrap();
    assert!(
        downs
            .iter()
            .any(|d| (d["from"].as_f64().unwrap() - killed_at).abs() < 0.2
                && d["to"].as_f64().is_some()),
        "{downs:?} against the kill at {killed_at}"
    );
    let a = &report["accounting"];
    assert!(a["events"].as_u64().unwrap() >= 2, "{a}");
    assert_eq!(a["on_time"], a["events"], "{a}");
    assert_eq!(report["verdict"]["guarantee_held"], true);
    assert_eq!(
        report["resources"]["leftover_resources"],
        Value::Array(vec![])
    );
    assert!(shm_files(&run_id).is_empty(), "{:?}", shm_files(&run_id));
}

/// `--pause bridge.control@T:D` over the first impulse's fire time (t_1 + tau = 0.388): the
/// control host's bridge, stopped for 0.07 model s, holds the impulse until it continues, and
/// it reaches the plant past tau_max (0.0716; back at 0.43, a real delay of at least 0.092): the
/// verdict flips (exit 1), the loop goes on.
/// (The plant applies a late impulse at the time it has integrated to, which trails the wall
/// clock by up to a step: before the pause's end, but long past the fire instant.)
#[test]
fn a_paused_bridge_holds_the_impulse_past_the_slack() {
    let run_id = format!("thfpause{}", std::process::id());
    let (out, report) = run_across_hosts(
        &run_id,
        &[
            "--speed",
            "0.25",
            "--horizon",
            "1",
            "--pause",
            "bridge.control@0.36:0.07",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{stderr}\n{}\n{}",
        report["stop"],
        report["accounting"]
    );
    let log = &report["process_faults"]["log"][0];
    assert_eq!(
        (log["role"].as_str(), log["kind"].as_str()),
        (Some("bridge.control"), Some("pause")),
        "{log}"
    );
    assert!(log["back_at"].as_f64().unwrap() >= 0.43 - 1e-3, "{log}");
    let first = &report["events"][0];
    assert_eq!(first["outcome"], "late", "{first}");
    let delay = first["real_delay"].as_f64().unwrap();
    assert!(
        delay >= report["verdict"]["tau_max"].as_f64().unwrap(),
        "{first}"
    );
    for b in report["network"]["bridges"].as_array().unwrap() {
        assert_eq!(b["exit_code"], 0, "{b}");
    }
    assert_eq!(report["stop"]["kind"], "horizon", "{}", report["stop"]);
    assert!(shm_files(&run_id).is_empty(), "{:?}", shm_files(&run_id));
}

/// Every impulse delayed 30 ms of model time on the network hop (the impulse crosses, so the
/// control host's bridge injects the fault, not the actuator), past the slack of 21.6 ms (at
/// speed 1), arrives late: the verdict flips to violated (exit 1).
#[test]
fn injected_delay_past_the_slack_across_the_bridge_flips_the_verdict() {
    let run_id = format!("thdelay{}", std::process::id());
    let (out, report) = run_across_hosts(
        &run_id,
        &[
            "--speed",
            "1",
            "--horizon",
            "2",
            "--fault",
            "impulse:delay=0.03",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let verdict = &report["verdict"];
    assert_eq!(verdict["guarantee_held"], false);
    let late = report["accounting"]["late"].as_u64().unwrap();
    assert!(
        late >= 1 && verdict["violations"].as_u64().unwrap() >= late,
        "{verdict}"
    );
    assert_eq!(
        report["accounting"]["on_time"], 0,
        "{}",
        report["accounting"]
    );
    let faults = &report["faults"];
    assert_eq!(
        faults["on_network_hop"],
        serde_json::json!(["impulse"]),
        "{faults}"
    );
    let log = faults["log"].as_array().unwrap();
    assert!(log.len() as u64 >= late, "{faults}");
    for f in log {
        assert_eq!(f["decision"]["extra_delay"], 0.03, "{f}");
    }
    assert!(shm_files(&run_id).is_empty(), "{:?}", shm_files(&run_id));
}

/// With the actuator beside the plant the snapshots cross instead, and the actuator holds each
/// to `t_k + tau`: 10 ms of model time more on the network hop (20 % of tau) still lands every
/// impulse on time, where 30 ms on the impulses breaks the guarantee (above).
#[test]
fn a_delayed_snapshot_on_the_network_hop_comes_out_of_tau_with_the_actuator_beside_the_plant() {
    let run_id = format!("thsnapdelay{}", std::process::id());
    let (out, report) = run_across_hosts(
        &run_id,
        &[
            "--split",
            "plant-actuator",
            "--speed",
            "0.5",
            "--horizon",
            "2",
            "--fault",
            "snapshot:delay=0.01",
        ],
    );
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stderr}\n{}\n{}",
        report["verdict"],
        report["accounting"]
    );
    let faults = &report["faults"];
    assert_eq!(
        faults["on_network_hop"],
        serde_json::json!(["snapshot"]),
        "{faults}"
    );
    let delayed = faults["log"].as_array().unwrap().len() as u64;
    assert!(delayed >= 1, "{faults}");
    let accounting = &report["accounting"];
    assert_eq!(accounting["on_time"], accounting["events"], "{accounting}");
    assert!(shm_files(&run_id).is_empty(), "{:?}", shm_files(&run_id));
}

/// What `--hosts` does not carry yet is refused in one line with exit 2, before any process
/// starts (and by `etic scenario show`, whose file must load back to a run); so is a run of two
/// hosts without the bridge built.
#[test]
fn what_two_hosts_cannot_do_is_refused_in_one_line() {
    for (args, expected) in [
        (&["--record", "x.mcap"][..], "--record with --hosts"),
        (
            &["--kill", "trigger@0.5"][..],
            "with --hosts: not carried across hosts yet",
        ),
        (
            &["--replicas", "2", "--plant-replicas", "2"][..],
            "--plant-replicas 2 with --hosts and the plant alone on its host",
        ),
        (
            &["--kill", "bridge.control@0.5"][..],
            "--kill bridge.control@0.5 with --hosts: not carried across hosts yet",
        ),
    ] {
        let mut all = vec!["run", "--hosts", "--horizon", "1"];
        all.extend_from_slice(args);
        let out = etic(&all).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{args:?}: {stderr}");
        if args[0] == "--kill" {
            all[0] = "scenario";
            all.insert(1, "show");
            let out = etic(&all).output().unwrap();
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
            assert!(stderr.contains(expected), "{args:?}: {stderr}");
            assert!(out.stdout.is_empty(), "{args:?}");
        }
    }
    // A run directory too deep for the bridges' Unix socket (a socket's path holds 107
    // bytes) is named, with what to do, before any process starts; nothing is left in it.
    let deep = private_dir("hosts-deep").join("d".repeat(100));
    std::fs::create_dir(&deep).unwrap();
    let out = etic(&["run", "--hosts", "--horizon", "1"])
        .env("TMPDIR", &deep)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("is longer than a Unix socket's 107 bytes: set TMPDIR to a shorter")
            && stderr.trim().lines().count() == 1,
        "{stderr}"
    );
    assert_eq!(std::fs::read_dir(&deep).unwrap().count(), 0, "left behind");
    std::fs::remove_dir_all(deep.parent().unwrap()).unwrap();
    // The bridges' link is chosen only for a run that has bridges.
    let out = etic(&["run", "--insecure-tcp", "--horizon", "1"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--insecure-tcp without --hosts") && stderr.trim().lines().count() == 1,
        "{stderr}"
    );
    // The fault's process is refused before its time: at speed 10 a kill at 1 of a horizon of
    // 2 is also too close to the horizon for a restart, which is not what is wrong with it.
    let out = etic(&[
        "run",
        "--hosts",
        "--speed",
        "10",
        "--horizon",
        "2",
        "--kill",
        "bridge.control@1",
    ])
    .output()
    .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("not carried across hosts yet"), "{stderr}");
    // A bridge is a process of a run across hosts only.
    for command in [&["run"][..], &["scenario", "show"]] {
        let mut all = command.to_vec();
        all.extend(["--horizon", "1", "--kill", "bridge.plant@0.5"]);
        let out = etic(&all).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(
            stderr.contains("--kill bridge.plant@0.5 without --hosts")
                && stderr.contains("add --hosts"),
            "{stderr}"
        );
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    }
    // The main workspace's binaries alone, without the bridge, and nothing on PATH.
    let dir = private_dir("hosts-test");
    for name in ["etic", "plant", "trigger", "actuator"] {
        std::fs::copy(main_binary(name), dir.join(name)).unwrap();
    }
    let run_id = format!("thnobridge{}", std::process::id());
    let out = Command::new(dir.join("etic"))
        .args(["run", "--hosts", "--horizon", "1", "--run-id", &run_id])
        .env("PATH", "")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("--hosts needs the etic-bridge binary")
            && stderr.contains("--manifest-path bridge/Cargo.toml"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
    assert!(shm_files(&run_id).is_empty(), "{:?}", shm_files(&run_id));
}

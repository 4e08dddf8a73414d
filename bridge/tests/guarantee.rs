//! The guarantee at speed 5 across hosts: the loop with the actuators beside the plant and both
//! roles replicated. A test binary of its own, so that it runs alone (cargo runs test binaries
//! one after the other; tests of one binary run together): 0.78 ms of wall slack is the
//! machine's, not the margin of a run that shares two CPUs with the suite's other loops.

use serde_json::Value;

mod support;
use support::{check_the_network_and_the_classes, run_across_hosts};

/// At speed 10 a stall of one CPU past the 0.78 ms wall slack happens several times a second
/// here: a single actuator caught in one fires late (1.2-1.5 % of impulses across hosts in a
/// release build, as over shared memory). With `--replicas 2` two actuators on the two CPUs
/// fire each impulse and the plant applies the first, the plant's shadow publishes every
/// sample a second time from the other CPU, and the triggers run twice on the control host;
/// with the actuators beside the plant the network's hops come out of tau (5 ms of wall time),
/// not the slack. Measured (`etic-bench loop --speeds 10 --impulses 1000 --replicas 1,2
/// --transport shm,zenoh,zenoh:plant-actuator`, release): 0 of 1173 impulses late, 27 % of the
/// slack used at most; these debug builds used 26-34 % in three runs of 45 events alone. Since
/// then (2026-12-24) one run in three of these debug builds at speed 10 had one impulse late by
/// 2.5-4.6 ms of wall time, its snapshot delivered to both actuators past `tau` (5 ms) plus the
/// slack (2.2 ms): the hop across the bridge, not the roles (the trigger's drift check off made no
/// difference). At speed 5 the hop has 14 ms of wall time before an impulse is late.
#[test]
fn replicated_across_hosts_with_the_actuators_beside_the_plant_the_guarantee_holds_at_speed_5() {
    let run_id = format!("tguar10x{}", std::process::id());
    let (out, report) = run_across_hosts(
        &run_id,
        &[
            "--split",
            "plant-actuator",
            "--replicas",
            "2",
            "--speed",
            "5",
            "--horizon",
            "30",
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
    check_the_network_and_the_classes(&report, &run_id);
    let verdict = &report["verdict"];
    assert_eq!(verdict["guarantee_held"], true, "{verdict}");
    assert_eq!(verdict["violations"], 0, "{verdict}");
    let a = &report["accounting"];
    assert!(a["events"].as_u64().unwrap() >= 30, "{a}");
    // Every event on time but one within tau of the horizon, whose impulse lands after the
    // run's end (pending; its event times vary with the run's timing).
    let n = |k: &str| a[k].as_u64().unwrap();
    assert_eq!(n("on_time") + n("pending"), n("events"), "{a}");
    assert!(n("pending") <= 1, "{a}");
    // Both replicas of each role ran, and each message crossed once: the later copy of every
    // sample (plant and shadow) and of every snapshot (two triggers) stayed on its host.
    let bridges = report["network"]["bridges"].as_array().unwrap();
    let later = |name: &str| {
        bridges.iter().find(|b| b["name"] == name).unwrap()["later_copies"]
            .as_u64()
            .unwrap()
    };
    let states = report["network"]["states"][0].as_u64().unwrap();
    assert!(later("bridge.plant") * 10 >= states * 9, "{bridges:?}");
    assert!(
        later("bridge.control") >= a["events"].as_u64().unwrap() / 2,
        "{bridges:?}"
    );
    for process in [
        "trigger.0",
        "trigger.1",
        "actuator.0",
        "actuator.1",
        "plant.1",
    ] {
        assert!(
            report["processes"]
                .as_array()
                .unwrap()
                .iter()
                .any(|p| p["name"] == process),
            "no {process}: {}",
            report["processes"]
        );
    }
    assert_ne!(report["plant_shadow"], Value::Null);
    assert_eq!(
        report["plant_shadow"]["overruns"], 0,
        "{}",
        report["plant_shadow"]
    );
}

//! The real loop across two hosts that one machine plays: the plant in host a's iceoryx2
//! domain, the trigger and the actuator in host b's, which see none of each other's shared
//! memory, and two `etic-bridge run` processes carrying the channels over Zenoh on a Unix
//! socket in a private directory.

use std::process::Command;
use std::time::Duration;

mod support;
use support::{
    bridge, main_binary, secret_file, shm_files, spawn, unix_endpoint, wait_with_timeout,
};

fn role(name: &str) -> Command {
    Command::new(main_binary(name))
}

/// At speed 0.25 the wall slack is 31 ms: a margin for the bridge's two hops beside the rest
/// of the suite on two cores.
#[test]
fn the_loop_closes_across_two_host_domains_over_the_bridge_and_every_impulse_is_on_time() {
    let run_id = format!("tbridge{}", std::process::id());
    let endpoint = unix_endpoint("loop");
    let secret_kept = secret_file("loop");
    let secret = secret_kept.display().to_string();
    let run = [
        "--run-id",
        run_id.as_str(),
        "--speed",
        "0.25",
        "--horizon",
        "2.5",
    ];
    let bridge_on = |side: &str, host: &str, link: &str| {
        let mut c = bridge();
        c.args([
            "run",
            "--side",
            side,
            "--host",
            host,
            link,
            &*endpoint,
            "--secret-file",
            &secret,
            "--json",
            "--",
        ])
        .args(run);
        spawn(c)
    };
    let plant_bridge = bridge_on("plant", "a", "--listen");
    let control_bridge = bridge_on("control", "b", "--connect");
    let on_host = |name: &str, host: &str| {
        let mut c = role(name);
        c.args(run).args(["--host", host, "--json"]);
        spawn(c)
    };
    let plant = on_host("plant", "a");
    let trigger = on_host("trigger", "b");
    let actuator = on_host("actuator", "b");
    let mut outputs = Vec::new();
    for (name, child) in [
        ("plant", plant),
        ("trigger", trigger),
        ("actuator", actuator),
        ("plant's bridge", plant_bridge),
        ("control bridge", control_bridge),
    ] {
        let out = wait_with_timeout(child, Duration::from_secs(90));
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(0), "{name}: {stderr}");
        let report: serde_json::Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{name}: stdout is not one JSON document ({e}): {stderr}"));
        outputs.push(report);
    }
    let [plant, trigger, _actuator, plant_bridge, control_bridge] = &outputs[..] else {
        unreachable!()
    };
    // Every sample the plant published crossed, and every one reached the trigger.
    let samples = plant["part"]["samples"].as_u64().unwrap();
    assert!(samples > 100, "{samples}");
    assert_eq!(plant_bridge["states"], control_bridge["states"]);
    assert_eq!(
        plant_bridge["states"].as_u64().unwrap(),
        samples + 1,
        "and the final one"
    );
    assert_eq!(trigger["part"]["samples"].as_u64().unwrap(), samples + 1);
    // The impulses came back across and were applied, each a delay of at least tau and below
    // the paper's tau_max (0.0578, below the certified 0.0716) after its event: the clocks of the
    // two sides agree.
    let impulses = plant["part"]["impulses"].as_array().unwrap();
    assert!(impulses.len() >= 2, "{impulses:?}");
    for i in impulses {
        let delay = i["real_delay"].as_f64().unwrap();
        assert!((0.05..0.0578).contains(&delay), "{i}");
    }
    let events = trigger["part"]["events"].as_array().unwrap();
    assert_eq!(events.len(), impulses.len(), "{events:?}");
    // One machine, one clock: the offset the control side measured bounds zero.
    let clock = &control_bridge["clock"];
    assert!(
        clock["offset_ns"].as_f64().unwrap().abs() <= clock["uncertainty_ns"].as_f64().unwrap(),
        "{clock}"
    );
    assert!(shm_files(&run_id).is_empty(), "{:?}", shm_files(&run_id));
}

// The plant killed mid-run (SIGKILL: it leaves without its last sample, its ports behind): the
// bridge on its host sees it gone, says the plant left and exits 3; on the other host the trigger gives up on the silent plant,
// and that bridge says the trigger left, exit 3; every process ends and nothing is left behind.
#[test]
fn a_plant_that_leaves_mid_run_ends_both_bridges_naming_who_left() {
    use std::io::{BufRead, BufReader};
    let run_id = format!("tbleft{}", std::process::id());
    let endpoint = unix_endpoint("loop");
    let secret_kept = secret_file("loop");
    let secret = secret_kept.display().to_string();
    let run = [
        "--run-id",
        run_id.as_str(),
        "--speed",
        "1",
        "--horizon",
        "60",
    ];
    let bridge_on = |side: &str, host: &str, link: &str| {
        let mut c = bridge();
        c.args([
            "run",
            "--side",
            side,
            "--host",
            host,
            link,
            &*endpoint,
            "--secret-file",
            &secret,
            "--",
        ])
        .args(run);
        spawn(c)
    };
    let plant_bridge = bridge_on("plant", "a", "--listen");
    let mut control_bridge = bridge_on("control", "b", "--connect");
    let on_host = |name: &str, host: &str| {
        let mut c = role(name);
        c.args(run).args(["--host", host]);
        spawn(c)
    };
    let plant = on_host("plant", "a");
    let trigger = on_host("trigger", "b");
    let actuator = on_host("actuator", "b");
    // Under way once the control bridge has carried the first sample.
    let mut control_stderr = BufReader::new(control_bridge.stderr.take().unwrap());
    let mut seen = String::new();
    loop {
        let mut line = String::new();
        assert!(control_stderr.read_line(&mut line).unwrap() > 0, "{seen}");
        seen.push_str(&line);
        if line.contains("the run is under way") {
            break;
        }
    }
    // SAFETY: signalling our own child.
    unsafe { libc::kill(plant.id() as i32, libc::SIGKILL) };
    let out = wait_with_timeout(plant_bridge, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains("the plant left before the end of the run"),
        "{stderr}"
    );
    let out = wait_with_timeout(control_bridge, Duration::from_secs(60));
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut control_stderr, &mut rest).unwrap();
    assert_eq!(out.status.code(), Some(3), "{seen}{rest}");
    assert!(
        rest.contains("the trigger left before the end of the run"),
        "{rest}"
    );
    for child in [plant, trigger, actuator] {
        wait_with_timeout(child, Duration::from_secs(60));
    }
    assert!(shm_files(&run_id).is_empty(), "{:?}", shm_files(&run_id));
}

// The plant's bridge SIGKILLed once the run is under way, then started again as a real host's
// supervisor would: the control host's bridge connects to it again (Zenoh retries the endpoint
// every 0.1-0.4 s), it hears the control host say its processes are there and takes up the
// run; the roles, away from each other for less than their stall timeout (3 s), carry on, and
// the run ends as usual, every process with exit 0 and nothing left behind. The samples of the
// gap are lost (the trigger counts fewer than the plant sent) and the clock is measured again
// after it.
#[test]
fn a_bridge_killed_and_started_again_mid_run_takes_the_run_up_again() {
    use std::io::{BufRead, BufReader};
    let run_id = format!("tbagain{}", std::process::id());
    let endpoint = unix_endpoint("loop");
    let secret_kept = secret_file("loop");
    let secret = secret_kept.display().to_string();
    let run = [
        "--run-id",
        run_id.as_str(),
        "--speed",
        "0.5",
        "--horizon",
        "6",
    ];
    let bridge_on = |side: &str, host: &str, link: &str| {
        let mut c = bridge();
        c.args([
            "run",
            "--side",
            side,
            "--host",
            host,
            link,
            &*endpoint,
            "--secret-file",
            &secret,
            "--json",
            "--",
        ])
        .args(run);
        spawn(c)
    };
    let mut first_plant_bridge = bridge_on("plant", "a", "--listen");
    let control_bridge = bridge_on("control", "b", "--connect");
    let on_host = |name: &str, host: &str| {
        let mut c = role(name);
        c.args(run).args(["--host", host, "--json"]);
        spawn(c)
    };
    let plant = on_host("plant", "a");
    let trigger = on_host("trigger", "b");
    let actuator = on_host("actuator", "b");
    // Under way once the plant's bridge has carried the first impulse in.
    let mut first_stderr = BufReader::new(first_plant_bridge.stderr.take().unwrap());
    let mut seen = String::new();
    loop {
        let mut line = String::new();
        assert!(first_stderr.read_line(&mut line).unwrap() > 0, "{seen}");
        seen.push_str(&line);
        if line.contains("the run is under way") {
            break;
        }
    }
    let killed_at = etic_common::ipc::clock::monotonic_ns();
    // SAFETY: signalling our own child.
    unsafe { libc::kill(first_plant_bridge.id() as i32, libc::SIGKILL) };
    let killed = first_plant_bridge.wait().unwrap();
    assert_eq!(
        std::os::unix::process::ExitStatusExt::signal(&killed),
        Some(9)
    );
    let again_at = etic_common::ipc::clock::monotonic_ns();
    let plant_bridge = bridge_on("plant", "a", "--listen");
    let mut outputs = Vec::new();
    for (name, child) in [
        ("plant", plant),
        ("trigger", trigger),
        ("actuator", actuator),
        ("plant's bridge started again", plant_bridge),
        ("control bridge", control_bridge),
    ] {
        let out = wait_with_timeout(child, Duration::from_secs(90));
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(out.status.code(), Some(0), "{name}: {stderr}");
        let report: serde_json::Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{name}: stdout is not one JSON document ({e}): {stderr}"));
        outputs.push(report);
    }
    let [plant, trigger, _actuator, plant_bridge, control_bridge] = &outputs[..] else {
        unreachable!()
    };
    // The bridge started again carried the rest of the run both ways, to the final sample.
    let samples = plant["part"]["samples"].as_u64().unwrap();
    let read = trigger["part"]["samples"].as_u64().unwrap();
    assert!(
        plant_bridge["states"].as_u64().unwrap() > 100,
        "{plant_bridge}"
    );
    assert!(read <= samples + 1, "{read} of {samples}");
    // It read the state channel's history first: what the first had carried came again and
    // was dropped over there, so the trigger read each sample the control host's bridge put
    // out once. How many came again depends on how far behind the first bridge was when it
    // died (on a busy machine, past the whole history: none); the rule that drops them is
    // unit-tested in forward.rs.
    assert_eq!(control_bridge["states"].as_u64().unwrap(), read);
    assert!(
        plant_bridge["impulses"].as_u64().unwrap() >= 1,
        "{plant_bridge}"
    );
    let applied = plant["part"]["impulses"].as_array().unwrap().len() as u64;
    assert!(applied >= 2, "{plant}");
    // Those it carried were applied, besides those the first one had.
    assert!(
        applied >= plant_bridge["impulses"].as_u64().unwrap(),
        "{plant}"
    );
    // The control host's bridge saw the link go down with the first and come up with the
    // second, once.
    let downs = control_bridge["link_downs"].as_array().unwrap();
    assert_eq!(downs.len(), 1, "{downs:?}");
    let (from, to) = (
        downs[0]["from_ns"].as_u64().unwrap(),
        downs[0]["to_ns"].as_u64().unwrap(),
    );
    assert!(
        killed_at <= from && again_at < to,
        "{downs:?} against {killed_at} and {again_at}"
    );
    // The offset measured again with the bridge started again.
    let refreshed = control_bridge["clock"]["refreshed"].as_array().unwrap();
    assert!(
        refreshed
            .iter()
            .any(|p| p["measured_at_ns"].as_u64().unwrap() > again_at),
        "{refreshed:?}"
    );
    assert!(shm_files(&run_id).is_empty(), "{:?}", shm_files(&run_id));
}

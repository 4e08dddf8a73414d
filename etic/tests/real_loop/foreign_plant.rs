//! A plant written outside etic in the real loop: the paper's example in Python
//! (examples/python/plant.py, iceoryx2's Python package), joining etic's trigger and actuator
//! binaries by the run's wire card (docs/wire.md).

use super::assert_exit_is_the_verdict;
use super::lifecycle::{next_run_leaves_nothing, wait_until_gone};
use super::{etic_run, json, python, role_bin, shm_leftovers, unique_id, wait_with_timeout};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::Duration;

fn python_plant() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/python/plant.py")
}

/// The run's wire card for `flags`, written into `dir`.
fn wire_card(flags: &[&str], dir: &std::path::Path) -> std::path::PathBuf {
    let out = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["scenario", "wire"])
        .args(flags)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = dir.join("card.json");
    std::fs::write(&path, &out.stdout).unwrap();
    path
}

#[test]
fn the_python_plant_closes_the_loop_with_the_real_trigger_and_actuator() {
    let id = unique_id("pyplant");
    let dir = tempfile::Builder::new()
        .prefix("etic-pyplant-")
        .tempdir()
        .unwrap();
    let flags = ["--run-id", id.as_str(), "--horizon", "8"];
    let card = wire_card(&flags, dir.path());
    let start = |role: &str| {
        Command::new(role_bin(role))
            .args(flags)
            .arg("--json")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let trigger = start("trigger");
    let actuator = start("actuator");
    let plant = Command::new(python())
        .arg(python_plant())
        .args(["--wire", card.to_str().unwrap(), "--json"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut reports = Vec::new();
    for (name, child) in [
        ("plant", plant),
        ("trigger", trigger),
        ("actuator", actuator),
    ] {
        let out = wait_with_timeout(child, Duration::from_secs(60));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{name}: {stderr}");
        let report: Value = serde_json::from_slice(&out.stdout)
            .unwrap_or_else(|e| panic!("{name}'s report: {e}: {stderr}"));
        reports.push(report);
    }
    let (plant, trigger, actuator) = (
        &reports[0]["part"],
        &reports[1]["part"],
        &reports[2]["part"],
    );
    // Its report has the shape of etic's processes', with the histograms etic's plant keeps.
    for hop in ["impulse", "fire_error", "publish_lag", "real_delay"] {
        assert!(
            reports[0]["latency"][hop]["count"].as_u64().unwrap() > 0,
            "{hop}: {}",
            reports[0]
        );
    }
    // The trigger saw bare samples with f(x) and located events on the Hermite interpolant.
    assert_eq!(trigger["interpolation"], "hermite", "{trigger}");
    let events = trigger["events"].as_array().unwrap().len() as u64;
    // The paper's example fires about 1.5 times a model second.
    assert!(events >= 6, "{events} events");
    // Every event's impulse fired, but one due past the horizon.
    let fired = actuator["fired"].as_u64().unwrap();
    assert_eq!(
        fired + actuator["unfired"].as_u64().unwrap(),
        events,
        "{actuator}"
    );
    // Every impulse the actuator fired the Python plant applied, each before the trigger's
    // deadline for a missed one (twice tau_max after its event), never before it was fired. Not
    // within tau_max itself: that is a timing verdict with 7.8 ms of wall slack at speed 1, which
    // an interpreter beside a loaded machine's other work misses now and then (seen 41 ms late).
    assert_eq!(plant["impulses"].as_u64(), Some(fired), "{plant}");
    // Never before the actuator fired it, at t_k + tau.
    let (min_delay, max_delay) = (
        plant["min_real_delay"].as_f64().unwrap(),
        plant["max_real_delay"].as_f64().unwrap(),
    );
    assert!(
        min_delay >= 0.05 && max_delay < 2.0 * 0.057_8,
        "real delays {min_delay} to {max_delay}"
    );
    assert!(plant["final_norm"].as_f64().unwrap() < 0.294 * (-0.1_f64 * 8.0).exp() * 2.0);
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

#[test]
fn a_wire_card_of_another_protocol_version_is_refused_naming_both() {
    let dir = tempfile::Builder::new()
        .prefix("etic-pyver-")
        .tempdir()
        .unwrap();
    let id = unique_id("pyver");
    let card = wire_card(&["--run-id", &id], dir.path());
    let mut value: Value = serde_json::from_str(&std::fs::read_to_string(&card).unwrap()).unwrap();
    value["protocol"] = 1.into();
    std::fs::write(&card, value.to_string()).unwrap();
    let out = Command::new(python())
        .arg(python_plant())
        .args(["--wire", card.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains("speaks etic wire protocol 1, this module speaks 3"),
        "{stderr}"
    );
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

/// Waits for the bad plant to end (told to by SIGTERM when `terminate`), cleanly, and checks that
/// nothing of run `id` is left in shared memory.
fn end_bad_plant(plant: std::process::Child, id: &str, terminate: bool) {
    if terminate {
        // SAFETY: kill on a child of this process, not yet reaped.
        unsafe {
            libc::kill(plant.id() as i32, libc::SIGTERM);
        }
    }
    let plant = wait_with_timeout(plant, Duration::from_secs(30));
    assert_eq!(
        plant.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&plant.stderr)
    );
    assert!(shm_leftovers(id).is_empty(), "{:?}", shm_leftovers(id));
}

/// Runs etic's trigger and actuator beside tests/support/bad_plant.py misbehaving as `mode`;
/// the trigger's exit code and stderr, once every process is gone.
fn beside_a_bad_plant(mode: &str) -> (Option<i32>, String) {
    let id = unique_id(&format!("bad{mode}"));
    let dir = tempfile::Builder::new()
        .prefix("etic-badplant-")
        .tempdir()
        .unwrap();
    let flags = [
        "--run-id",
        id.as_str(),
        "--horizon",
        "5",
        "--stall-timeout",
        "1",
    ];
    let card = wire_card(&flags, dir.path());
    let start = |role: &str| {
        Command::new(role_bin(role))
            .args(flags)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let trigger = start("trigger");
    let actuator = start("actuator");
    let plant = Command::new(python())
        .arg(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/bad_plant.py"))
        .args([card.to_str().unwrap(), mode])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_with_timeout(trigger, Duration::from_secs(30));
    // The actuator ends after the trigger: a trigger that failed sends no end marker, so the
    // actuator gives up on it after the stall timeout, a failure too.
    wait_with_timeout(actuator, Duration::from_secs(30));
    // The bad plant goes once its peers are gone, or, silent, when it is told to.
    end_bad_plant(plant, &id, mode == "silence");
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_plant_that_sends_nan_is_refused_by_name() {
    let (code, stderr) = beside_a_bad_plant("nan");
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        stderr.contains("the plant broke the wire protocol: sample 5 is not finite"),
        "{stderr}"
    );
}

#[test]
fn a_plant_whose_time_goes_back_is_refused_by_name() {
    let (code, stderr) = beside_a_bad_plant("backwards");
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        stderr.contains("the plant broke the wire protocol: sample 5 goes back in time"),
        "{stderr}"
    );
}

#[test]
fn a_plant_that_falls_silent_is_named() {
    let (code, stderr) = beside_a_bad_plant("silence");
    assert_eq!(code, Some(3), "{stderr}");
    assert!(
        stderr.contains("no state sample from the plant"),
        "{stderr}"
    );
}

/// The command that runs the Python plant, from any working directory.
fn python_plant_command() -> String {
    let quoted =
        |p: std::path::PathBuf| format!("'{}'", p.display().to_string().replace('\'', "'\\''"));
    format!("{} {}", quoted(python()), quoted(python_plant()))
}

/// `etic run --json --run-id ID --plant-cmd COMMAND` with `flags`, once it has ended.
fn run_with_plant_cmd(id: &str, command: &str, flags: &[&str]) -> std::process::Output {
    let mut args = vec!["--run-id", id, "--json", "--plant-cmd", command];
    args.extend_from_slice(flags);
    wait_with_timeout(etic_run(&args), Duration::from_secs(60))
}

/// The same with a variable assignment first, which the shell keeps before its `exec`.
fn python_plant_command_with_an_assignment() -> String {
    format!("PYTHONDONTWRITEBYTECODE=1 {}", python_plant_command())
}

#[test]
fn etic_run_launches_the_python_plant_in_place_of_its_own() {
    let id = unique_id("pycmd");
    let command = python_plant_command_with_an_assignment();
    // At speed 0.5 the wall slack is 15.6 ms: this test is about the protocol, and at speed 1
    // (7.8 ms) a host that stalls a CPU for up to 20-35 ms now and then failed it in the suite.
    let out = run_with_plant_cmd(&id, &command, &["--horizon", "6", "--speed", "0.5"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let r = json(&out);
    assert_eq!(r["plant_command"], command.as_str());
    // etic knows nothing of how a plant of the user's own paces its samples.
    assert!(r.get("pacing").is_none(), "{}", r["pacing"]);
    assert_eq!(r["detection"], "hermite");
    assert_eq!(r["processes"].as_array().unwrap().len(), 3);
    // The plant's figures, read by the trigger in the Python plant's samples: every impulse of
    // an event in time applied, none before its event's t_k + tau (a plant that applied an
    // impulse before the actuator fired it would show here), each within tau_max.
    let events = r["events"].as_array().unwrap();
    assert!(events.len() >= 4, "{} events", events.len());
    let accounting = &r["accounting"];
    assert_eq!(
        r["impulses"].as_u64().unwrap() + accounting["pending"].as_u64().unwrap(),
        events.len() as u64,
        "{accounting}"
    );
    let delays: Vec<f64> = events
        .iter()
        .filter_map(|e| e["real_delay"].as_f64())
        .collect();
    assert!(
        delays.iter().all(|d| (0.05..0.057_8).contains(d)),
        "{delays:?}"
    );
    assert_eq!(r["final_time"], 6.0);
    let v = &r["verdict"];
    assert_eq!(v["guarantee_held"], true, "{v}");
    // Measured in the Python plant, from the report it printed (ETIC_REPORT=json), and read by
    // the trigger in its samples: the same real delays both ways.
    let histograms = r["histograms"].as_object().unwrap();
    assert_eq!(
        histograms["trigger.plant_real_delay"]["count"].as_u64(),
        r["impulses"].as_u64()
    );
    assert_eq!(
        histograms["plant.real_delay"]["count"].as_u64(),
        r["impulses"].as_u64()
    );
    for hop in ["impulse", "applied_fire_error", "publish_lag"] {
        assert!(
            r["latency"][hop]["count"].as_u64().unwrap() > 0,
            "{hop}: {}",
            r["latency"]
        );
    }
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

/// The launcher's children, from /proc (a plant of `--plant-cmd` carries no run id on its
/// command line to be found by).
fn children_of(parent: u32) -> Vec<(String, i32)> {
    let mut children = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
            continue;
        };
        let Some((name, rest)) = stat.split_once(" (").and_then(|(_, r)| r.rsplit_once(')')) else {
            continue;
        };
        let ppid = rest.split_whitespace().nth(1).and_then(|p| p.parse().ok());
        if ppid == Some(parent) {
            children.push((name.to_string(), pid));
        }
    }
    children
}

// The plant command is exec'ed by the shell: the Python plant is the launcher's own child, and
// dies with it as the roles do.
#[test]
fn a_sigkilled_launcher_takes_the_plant_of_its_command_with_it() {
    let id = unique_id("pykill");
    let command = python_plant_command();
    let mut launcher = etic_run(&["--run-id", &id, "--horizon", "60", "--plant-cmd", &command]);
    let start = std::time::Instant::now();
    let children = loop {
        let children = children_of(launcher.id());
        let names: Vec<&str> = children.iter().map(|(n, _)| n.as_str()).collect();
        if ["python3", "trigger", "actuator"]
            .iter()
            .all(|n| names.contains(n))
        {
            break children;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the launcher's children: {children:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(children.len(), 3, "no shell in between: {children:?}");
    launcher.kill().unwrap();
    launcher.wait().unwrap();
    let pids: Vec<(&str, i32)> = children.iter().map(|(n, p)| (n.as_str(), *p)).collect();
    wait_until_gone(&pids, Duration::from_secs(10));
    next_run_leaves_nothing(&id);
}

// A plant whose state payload has a field too many (560 bytes where the protocol's sample has
// 552), opening the state service first: the trigger refuses to join, naming both.
#[test]
fn a_plant_whose_sample_is_another_size_is_refused_naming_both() {
    let id = unique_id("pywide");
    let dir = tempfile::Builder::new()
        .prefix("etic-pywide-")
        .tempdir()
        .unwrap();
    let flags = ["--run-id", id.as_str(), "--horizon", "5"];
    let card = wire_card(&flags, dir.path());
    let mut plant = Command::new(python())
        .arg(std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/support/bad_plant.py"))
        .args([card.to_str().unwrap(), "wide"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // It says when its services exist.
    let mut ready = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(plant.stdout.as_mut().unwrap()),
        &mut ready,
    )
    .unwrap();
    assert_eq!(ready.trim(), "open", "{ready}");
    let trigger = Command::new(role_bin("trigger"))
        .args(flags)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_with_timeout(trigger, Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains(
            "carries etic::StateSample of 560 bytes, this process's payload is etic::StateSample \
             of 552 bytes"
        ),
        "{stderr}"
    );
    end_bad_plant(plant, &id, true);
}

#[test]
fn what_a_plant_of_the_users_own_cannot_do_is_refused_before_anything_starts() {
    let plant = python_plant_command();
    for (args, expected) in [
        (
            vec!["--plant-cmd", " "],
            "--plant-cmd: the command is empty",
        ),
        (
            vec!["--plant-cmd", "no-such-plant-etic --fast"],
            "no executable \"no-such-plant-etic\" on PATH",
        ),
        (
            vec!["--plant-cmd", "FOO=1 ./no/such/plant.py"],
            "no executable \"./no/such/plant.py\";",
        ),
        (
            vec!["--plant-cmd", "true; python3 plant.py"],
            "--plant-cmd \"true; python3 plant.py\": nothing after its ; would run",
        ),
        (
            vec!["--plant-cmd", &plant, "--replicas", "2"],
            "--plant-cmd with --replicas 2: a plant of your own runs alone",
        ),
        (
            vec!["--plant-cmd", &plant, "--fault", "state:drop=0.1,seed=3"],
            "--plant-cmd with a fault on the state channel",
        ),
        (
            vec!["--plant-cmd", &plant, "--kill", "trigger@1"],
            "--plant-cmd with --kill trigger@1: etic restarts a killed process from its journal",
        ),
        (
            vec!["--plant-cmd", &plant, "--kill", "plant@1"],
            "expected a kill of the actuator, a --pause, or no process fault",
        ),
    ] {
        let id = unique_id("pycmdbad");
        let mut all = vec!["--run-id", id.as_str()];
        all.extend_from_slice(&args);
        let out = wait_with_timeout(etic_run(&all), Duration::from_secs(20));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(expected), "{stderr}");
        assert!(out.stdout.is_empty());
        assert!(shm_leftovers(&id).is_empty());
    }
}

// A plant command that exits at once, with code 0 or not, ends the run at once naming the command
// and its exit status: with `true` the trigger used to wait 18 s for a first sample.
#[test]
fn a_plant_command_that_exits_at_once_ends_the_run_at_once_naming_it() {
    for (command, said) in [
        (
            "true",
            "exited with code 0 before the run's clock started: a plant exits only once",
        ),
        (
            "sh -c 'exit 3'",
            "exited with code 3 before the run's clock started",
        ),
    ] {
        let id = unique_id("pyquits");
        let started = std::time::Instant::now();
        let out = run_with_plant_cmd(&id, command, &["--horizon", "3"]);
        let took = started.elapsed();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{command}: {stderr}");
        let stop = &json(&out)["stop"];
        let message = stop["message"].as_str().unwrap_or_default();
        let named = format!("the plant command {command:?} (pid ");
        assert!(
            message.starts_with(&named) && message.contains(said),
            "{stop}"
        );
        // Its peers are stopped at once, not left to give up on it.
        assert!(took < Duration::from_secs(10), "{command}: took {took:?}");
        assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    }
}

// Any program that speaks the protocol is a plant for --plant-cmd: etic's own plant binary, given
// the spec that lies beside the wire card, is one. The trigger's reading of its samples and its
// own report then agree to the last digit.
#[test]
fn any_program_of_the_protocol_runs_by_plant_cmd_etics_own_plant_included() {
    let id = unique_id("ownplant");
    let command = format!(
        "{} --spec \"${{ETIC_WIRE%/wire.json}}/run.toml\" --json",
        role_bin("plant").display()
    );
    // Speed 0.5: 15.6 ms of wall slack. At speed 2 (3.9 ms) and at speed 1 (7.8 ms) the whole
    // suite on two cores of a host that stalls a CPU for up to 20-35 ms failed it, each once.
    let out = run_with_plant_cmd(&id, &command, &["--speed", "0.5", "--horizon", "4"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let r = json(&out);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stderr}\n{}\n{}",
        r["verdict"],
        r["accounting"]
    );
    assert_eq!(r["plant_command"], command.as_str());
    assert_eq!(r["detection"], "dense");
    assert_eq!(r["verdict"]["guarantee_held"], true, "{}", r["verdict"]);
    assert!(r["impulses"].as_u64().unwrap() >= 3, "{}", r["impulses"]);
    let histograms = &r["histograms"];
    assert_eq!(
        histograms["trigger.plant_real_delay"], histograms["plant.real_delay"],
        "{histograms}"
    );
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// A killed actuator is restarted beside a plant of the user's own as beside etic's: the Python
// plant rides through the moment it has no impulse sender, and the run completes.
#[test]
fn a_killed_actuator_is_restarted_beside_the_python_plant() {
    let id = unique_id("pykillact");
    let command = python_plant_command();
    let out = run_with_plant_cmd(&id, &command, &["--horizon", "5", "--kill", "actuator@2"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Exit 1 if the killed actuator's buffered snapshot was lost (a violation, named), never 3.
    assert!(out.status.code() != Some(3), "{stderr}");
    let r = json(&out);
    assert_exit_is_the_verdict(out.status.code(), &r);
    let kill = &r["process_faults"]["log"][0];
    assert!(
        kill["done_at"].is_number() && kill["back_at"].is_number(),
        "{kill}"
    );
    let processes = r["processes"].as_array().unwrap();
    let actuators = processes.iter().filter(|p| p["role"] == "actuator").count();
    assert_eq!(actuators, 2, "two lives: {processes:?}");
    let plant = processes.iter().find(|p| p["role"] == "plant").unwrap();
    assert_eq!(plant["exit_code"], 0, "{plant}");
    assert_eq!(r["final_time"], 5.0);
    let a = &r["accounting"];
    assert_eq!(
        a["on_time"].as_u64().unwrap()
            + a["late"].as_u64().unwrap()
            + a["lost"].as_u64().unwrap()
            + a["pending"].as_u64().unwrap(),
        a["events"].as_u64().unwrap(),
        "{a}"
    );
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// A plant command that leaves a process of its own behind (`helper &`) hands it the plant's
// pipes: the launcher reads them for a second after the plant exited, not until the helper
// ends (it waited out a 30 s helper before); and the helper, in the plant command's process
// group, is ended with it (issue 24: it ran on for its 60 s).
#[test]
fn a_helper_the_plant_command_leaves_running_does_not_hold_the_run_up() {
    let id = unique_id("helper");
    let dir = tempfile::Builder::new()
        .prefix("etic-helper-")
        .tempdir()
        .unwrap();
    let pid_file = dir.path().join("helper.pid");
    let command = format!(
        "sh -c 'echo $$ > {}; exec sleep 60' & exec {} --spec \"${{ETIC_WIRE%/wire.json}}/run.toml\" --json",
        pid_file.display(),
        role_bin("plant").display()
    );
    let started = std::time::Instant::now();
    let out = run_with_plant_cmd(&id, &command, &["--speed", "2", "--horizon", "2"]);
    let took = started.elapsed();
    let helper: i32 = std::fs::read_to_string(&pid_file)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let gone = super::lifecycle::wait_until_gone_or(helper, Duration::from_secs(10));
    if !gone {
        // SAFETY: kill(2) of the helper this test's command started.
        unsafe { libc::kill(helper, libc::SIGKILL) };
    }
    assert!(gone, "the plant command's helper outlived the run");
    let stderr = String::from_utf8_lossy(&out.stderr);
    // 1 s of model time at speed 2 and a second's grace per pipe, against the helper's 60 s.
    assert!(took < Duration::from_secs(30), "{took:?}: {stderr}");
    // The run itself is judged as any other (a late impulse is exit 1, never a failure), and
    // the plant's report was read before the grace ran out.
    assert!(out.status.code() != Some(3), "{stderr}");
    let r = json(&out);
    assert_exit_is_the_verdict(out.status.code(), &r);
    assert_eq!(r["stop"]["kind"], "horizon", "{}", r["stop"]);
    assert!(r["impulses"].as_u64().unwrap() >= 1, "{}", r["impulses"]);
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

/// Waits for `child` as [`wait_with_timeout`] does, and returns with its output the largest
/// resident set, in KiB, of it and each process it waited for (`ru_maxrss` of wait4).
fn wait_with_max_rss(
    mut child: std::process::Child,
    limit: Duration,
) -> (std::process::Output, i64) {
    use std::io::Read;
    let read_on = |mut pipe: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            let _ = pipe.read_to_end(&mut bytes);
            bytes
        })
    };
    let stdout = read_on(Box::new(child.stdout.take().unwrap()));
    let stderr = read_on(Box::new(child.stderr.take().unwrap()));
    let pid = child.id() as libc::pid_t;
    let deadline = std::time::Instant::now() + limit;
    let (status, usage) = loop {
        let mut status = 0;
        // SAFETY: wait4 on our own child, writing into the zeroed struct we own.
        let (reaped, usage) = unsafe {
            let mut usage: libc::rusage = std::mem::zeroed();
            let reaped = libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage);
            (reaped, usage)
        };
        if reaped == pid {
            break (status, usage);
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            panic!("timed out after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    use std::os::unix::process::ExitStatusExt;
    let output = std::process::Output {
        status: std::process::ExitStatus::from_raw(status),
        stdout: stdout.join().unwrap(),
        stderr: stderr.join().unwrap(),
    };
    (output, usage.ru_maxrss)
}

// A plant command whose helper floods the plant's stdout (`yes`) for the first 2 s of a run of
// 3: the launcher keeps the end of the stream and the plant's report, at no cost in memory, and
// the run ends at its time (`yes garbage` grew the launcher to 10.3 GB in 36 s, and a 0.2 s run
// took 39 s; issue 24, item 3). The flood stops before the report because a report longer than
// the pipe's atomic write (4 KiB) and a helper writing at once interleave in the pipe, which no
// reader can undo; a flood after the report is child_output's unit test.
#[test]
fn a_helper_flooding_the_plants_stdout_costs_no_memory_and_keeps_its_report() {
    let id = unique_id("flood");
    let command = format!(
        "timeout 2 yes garbage & exec {} --spec \"${{ETIC_WIRE%/wire.json}}/run.toml\" --json",
        role_bin("plant").display()
    );
    let args = [
        "--run-id",
        &id,
        "--json",
        "--plant-cmd",
        &command,
        "--speed",
        "1",
        "--horizon",
        "3",
    ];
    let started = std::time::Instant::now();
    let (out, max_rss_kib) = wait_with_max_rss(etic_run(&args), Duration::from_secs(120));
    let took = started.elapsed();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // 3 s of model time at speed 1 and a second's grace per pipe.
    assert!(took < Duration::from_secs(30), "{took:?}: {stderr}");
    // A launcher that held the flood grew by 60-200 MB a second (as fast as `yes` wrote on this
    // 2-core machine) and copied it once more into text at the end; the largest process of the
    // run (the launcher or a role's debug binary) is about 18 MB.
    assert!(max_rss_kib < 64 * 1024, "{max_rss_kib} KiB: {stderr}");
    assert!(out.status.code() != Some(3), "{stderr}");
    let r = json(&out);
    assert_exit_is_the_verdict(out.status.code(), &r);
    assert_eq!(r["stop"]["kind"], "horizon", "{}", r["stop"]);
    let plant = &r["processes"][0];
    assert_eq!(plant["role"], "plant", "{plant}");
    // The flood was dropped, and said to be.
    assert!(
        plant["output_dropped"]["stdout"].as_u64().unwrap() > 1 << 20,
        "{plant}"
    );
    assert!(stderr.contains("bytes of its stdout dropped"), "{stderr}");
    // The plant's report was read through the flood: its own histograms are the run's.
    assert_eq!(plant["status"]["kind"], "completed", "{plant}");
    assert!(
        r["histograms"]["plant.impulse"]["count"].as_u64().unwrap() >= 1,
        "{}",
        r["histograms"]
    );
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

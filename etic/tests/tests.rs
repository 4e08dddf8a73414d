//! Integration tests: launch the real `etic` binary and check what a user sees (stdout, stderr,
//! exit codes, files written).

use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};

fn etic(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(args)
        .output()
        .expect("the etic binary runs")
}

fn json_of(out: &Output) -> Value {
    let text = String::from_utf8(out.stdout.clone()).expect("utf-8 stdout");
    serde_json::from_str(&text)
        .unwrap_or_else(|e| panic!("stdout is not one JSON document: {e}\n{text}"))
}

fn close(v: &Value, expected: f64, tol: f64) -> bool {
    v.as_f64().is_some_and(|x| (x - expected).abs() <= tol)
}

fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("etic-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

// Bad input: one line on stderr naming the value, exit 2, nothing on stdout, no panic.
#[test]
fn bad_input_gets_one_line_and_exit_2() {
    let cases: &[&[&str]] = &[
        &["simulate", "--a", "nan"],
        &["simulate", "--a", "-0.3"],
        &["simulate", "--b", "inf"],
        &["simulate", "--tau", "-1"],
        &["simulate", "--trigger", "etm2", "--delta", "0"],
        &["simulate", "--trigger", "tt", "--period", "NaN"],
        &["simulate", "--horizon", "0"],
        &["simulate", "--rtol", "-1e-9"],
        &["simulate", "--atol", "0"],
        &["simulate", "--x0", "1,2"],
        &["simulate", "--x0", "1,2,inf"],
        &["simulate", "--x0", "a,b,c"],
        &["simulate", "--a", "abc"],
        &["simulate", "--trigger", "etm9"],
        &["bounds", "--tau", "nan", "--json"],
        &["simulate", "--no-such-flag"],
    ];
    for args in cases {
        let out = etic(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?} printed on stdout");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(stderr.starts_with("etic: "), "{args:?}: {stderr}");
    }
    let out = etic(&["simulate", "--x0", "0.1,0.2"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--x0") && stderr.contains("3 components"),
        "{stderr}"
    );
}

// The paper's numbers, from the JSON of `etic bounds`.
#[test]
fn bounds_reproduce_the_paper() {
    let out = etic(&["bounds", "--json"]);
    assert_eq!(out.status.code(), Some(0));
    let r = json_of(&out);
    let b = &r["bounds"];
    assert!(close(&b["L1"], 8.010, 5e-4), "{}", b["L1"]);
    assert!(close(&b["rho"], 0.896, 5e-4));
    assert!(close(&b["gamma"], 0.063, 5e-4));
    assert!(close(&b["time_triggered"]["sigma"], 0.110, 5e-4));
    assert!(close(&b["time_triggered"]["t_star"], 0.014, 5e-4));
    assert!(b["tau_max"].as_f64().unwrap() > 0.05);
    assert_eq!(b["admissible"], Value::Bool(true));

    let r = json_of(&etic(&["bounds", "--trigger", "etm2", "--json"]));
    assert!(close(&r["bounds"]["rho"], 0.779, 5e-4));
    assert!(close(&r["bounds"]["gamma"], 0.055, 5e-4));
    let notes = r["bounds"]["notes"].as_array().unwrap();
    assert!(notes
        .iter()
        .any(|n| n.as_str().unwrap().contains("e^{mu delta}")));
}

// The simulate report: required fields, stability, and fewer impulses than time-triggered.
#[test]
fn simulate_report_has_the_stable_fields_and_the_paper_holds() {
    for trigger in ["etm1", "etm2", "etm3"] {
        let out = etic(&["simulate", "--trigger", trigger, "--json"]);
        assert_eq!(out.status.code(), Some(0), "{trigger}");
        let r = json_of(&out);
        assert_eq!(r["trigger"], trigger);
        for key in ["a", "b", "tau", "delta", "period", "horizon", "x0"] {
            assert!(r["params"].get(key).is_some(), "params.{key}");
        }
        for key in ["L1", "L2", "mu", "rho", "gamma", "tau_max"] {
            assert!(r["bounds"].get(key).is_some(), "bounds.{key}");
        }
        let events = r["events"].as_array().unwrap();
        assert!(events.len() >= 5, "{trigger}: {} events", events.len());
        for key in [
            "k",
            "t_event",
            "t_impulse",
            "norm_at_event",
            "norm_after_impulse",
        ] {
            assert!(events[0].get(key).is_some(), "events[0].{key}");
        }
        for key in ["admissible", "zeno_free", "envelope_ok"] {
            assert_eq!(
                r["verdict"][key],
                Value::Bool(true),
                "{trigger} verdict.{key}"
            );
        }
        assert_eq!(r["verdict"]["stable"], Value::Bool(true));
        assert!(r["min_inter_event"].as_f64().unwrap() >= r["bounds"]["gamma"].as_f64().unwrap());
        let impulses = r["impulses"].as_u64().unwrap();
        let scheduled = r["comparison"]["time_triggered"]["scheduled_impulses"]
            .as_u64()
            .unwrap();
        assert!(
            scheduled > 10 * impulses,
            "{trigger}: {scheduled} vs {impulses}"
        );
        assert!(r["final_norm"].as_f64().unwrap() < 0.245);
    }
}

// Same inputs, byte-identical JSON.
#[test]
fn json_is_byte_identical_across_runs() {
    let args = ["simulate", "--json", "--horizon", "20"];
    let a = etic(&args);
    let b = etic(&args);
    assert_eq!(a.status.code(), Some(0));
    assert!(!a.stdout.is_empty());
    assert_eq!(a.stdout, b.stdout);
}

// A delay past tau_max is allowed, flagged, and exits 1.
#[test]
fn inadmissible_delay_runs_and_exits_1() {
    let out = etic(&["simulate", "--tau", "0.1", "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let r = json_of(&out);
    assert_eq!(r["verdict"]["admissible"], Value::Bool(false));
    let failing: Vec<&str> = r["bounds"]["conditions"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["holds"] == Value::Bool(false))
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert!(failing.contains(&"tau_below_eps2"), "{failing:?}");

    let out = etic(&["simulate", "--a", "0.2", "--json"]);
    assert_eq!(out.status.code(), Some(1), "V(x0) >= a is flagged");
    let out = etic(&["bounds", "--tau", "0.1"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stdout).contains("FAIL"));
}

// --plot writes the figure atomically and checks its path before running.
#[test]
fn plot_is_written_and_bad_paths_leave_nothing() {
    let dir = scratch_dir("plot");
    let path = dir.join("etm1.svg");
    let out = etic(&["simulate", "--json", "--plot", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(0));
    json_of(&out);
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("</svg>"));
    assert!(svg.matches("<line").count() > 10);
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names.len(), 1, "{names:?}");

    let missing = dir.join("no/such/dir/x.svg");
    let out = etic(&["simulate", "--plot", missing.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("does not exist"));
    let out = etic(&["simulate", "--plot", dir.join("x.png").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!dir.join("x.png").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

// Help documents the exit codes.
#[test]
fn help_documents_exit_codes() {
    let out = etic(&["simulate", "--help"]);
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("Exit codes"), "{text}");
    assert!(text.contains("--tau"));
}

// Message faults in virtual time: below the slack the guarantee holds, above it violations are
// counted; the same seed replays the same run.
#[test]
fn faults_in_simulate_move_the_verdict_across_the_slack() {
    // tau_max - tau = 0.0078 model s for the paper's ETM1.
    let below = etic(&["simulate", "--json", "--fault", "impulse:delay=0.004"]);
    assert_eq!(below.status.code(), Some(0));
    let r = json_of(&below);
    assert_eq!(r["verdict"]["violations"], 0);
    let log = r["faults"]["log"].as_array().unwrap();
    assert_eq!(log.len() as u64, r["impulses"].as_u64().unwrap());
    assert!(log.iter().all(|f| f["channel"] == "impulse"));
    let delays: Vec<f64> = r["events"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|e| e["real_delay"].as_f64())
        .collect();
    assert!(
        delays.iter().all(|d| (d - 0.054).abs() < 1e-9),
        "{delays:?}"
    );

    let above = etic(&["simulate", "--json", "--fault", "impulse:delay=0.02"]);
    assert_eq!(above.status.code(), Some(1));
    let r = json_of(&above);
    assert!(r["verdict"]["violations"].as_u64().unwrap() > 5);
    assert_eq!(r["verdict"]["admissible"], Value::Bool(false));

    let args = [
        "simulate",
        "--json",
        "--fault",
        "impulse:jitter=0.01,drop=0.05,seed=11",
        "--fault",
        "state:drop=0.1,seed=3",
    ];
    let a = etic(&args);
    let b = etic(&args);
    assert_eq!(a.stdout, b.stdout, "a seeded faulty run replays exactly");
    let other = etic(&[
        "simulate",
        "--json",
        "--fault",
        "impulse:jitter=0.01,drop=0.05,seed=12",
        "--fault",
        "state:drop=0.1,seed=3",
    ]);
    assert_ne!(a.stdout, other.stdout);

    // A lost impulse: the trigger gives up on it at the deadline, re-arms, and the loop recovers;
    // the loss counts as a violation of the theorem's premise.
    let lossy = etic(&["simulate", "--json", "--fault", "impulse:drop=0.3,seed=3"]);
    assert_eq!(lossy.status.code(), Some(1));
    let r = json_of(&lossy);
    let missed = r["stats"]["missed_impulses"].as_u64().unwrap();
    assert!(missed >= 1);
    assert!(r["verdict"]["violations"].as_u64().unwrap() >= missed);
    assert_eq!(r["verdict"]["stable"], Value::Bool(true));
    assert!(r["events"]
        .as_array()
        .unwrap()
        .iter()
        .any(|e| e["t_impulse"].is_null()));

    let bad = etic(&["simulate", "--fault", "impulse:drop=2"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("probability in [0, 1]"));
}

fn example(name: &str) -> String {
    format!("{}/../examples/{name}", env!("CARGO_MANIFEST_DIR"))
}

// Scenario files: the examples reproduce the flags they stand for, flags override them, and what
// `etic scenario show` prints loads back to the same scenario.
#[test]
fn scenario_files_stand_for_their_flags_and_show_round_trips() {
    for (file, trigger) in [
        ("etm1.toml", "etm1"),
        ("etm2.toml", "etm2"),
        ("etm3.toml", "etm3"),
    ] {
        let from_file = etic(&["simulate", "--json", "--scenario", &example(file)]);
        let from_flags = etic(&["simulate", "--json", "--trigger", trigger]);
        assert_eq!(from_file.status.code(), Some(0), "{file}");
        assert_eq!(from_file.stdout, from_flags.stdout, "{file}");
    }
    let out = etic(&[
        "scenario",
        "show",
        "--scenario",
        &example("etm2.toml"),
        "--tau",
        "0.03",
    ]);
    assert_eq!(out.status.code(), Some(0));
    let shown = String::from_utf8(out.stdout).unwrap();
    assert!(
        shown.contains("kind = \"etm2\"") && shown.contains("tau = 0.03"),
        "{shown}"
    );
    let dir = scratch_dir("show");
    let saved = dir.join("shown.toml");
    std::fs::write(&saved, &shown).unwrap();
    let again = etic(&["scenario", "show", "--scenario", saved.to_str().unwrap()]);
    assert_eq!(String::from_utf8(again.stdout).unwrap(), shown);
    let json = json_of(&etic(&[
        "scenario",
        "show",
        "--json",
        "--scenario",
        &example("faults.toml"),
    ]));
    assert_eq!(json["run"]["speed"], 10.0);
    assert_eq!(json["faults"]["impulse"]["seed"], 7);
    assert_eq!(json["faults"]["snapshot"]["drop"], 0.1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_bad_scenario_file_names_file_line_and_column() {
    let dir = scratch_dir("badfile");
    for (text, expected) in [
        (
            "[trigger]\ntau = 0.05\nspeed = 3.0\n",
            ":3:1: unknown field `speed`",
        ),
        ("[simulation]\nhorizon = \"ten\"\n", ":2:11: "),
        (
            "[run]\nspeed = -2.0\n",
            ":2:9: speed must be a positive finite number, got -2",
        ),
        (
            "[run]\nwait = \"sleepy\"\n",
            ":2:8: unknown wait strategy \"sleepy\"",
        ),
        ("[faults.impulse]\ndrop = 1.5\n", ":1:1: [faults.impulse]: "),
    ] {
        let path = dir.join("bad.toml");
        std::fs::write(&path, text).unwrap();
        for command in [
            &["simulate"][..],
            &["scenario", "show"],
            &["run", "--horizon", "1"],
        ] {
            let mut args = command.to_vec();
            args.extend(["--scenario", path.to_str().unwrap()]);
            let out = etic(&args);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{command:?} {text:?}: {stderr}");
            assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
            assert!(
                stderr.contains(&format!("bad.toml{expected}")),
                "{command:?}: {stderr}"
            );
            assert!(out.stdout.is_empty());
        }
    }
    let out = etic(&["simulate", "--scenario", "/nonexistent/s.toml"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--scenario /nonexistent/s.toml: "));
    std::fs::remove_dir_all(&dir).unwrap();
}

// User-defined plants: the paper's example typed in as a linear plant gives the paper's constants
// and events; the remark's scalar examples show the R-conditions.
#[test]
fn the_paper_typed_in_as_a_linear_plant_reproduces_the_paper() {
    let linear = json_of(&etic(&[
        "simulate",
        "--json",
        "--scenario",
        &example("paper-as-linear.toml"),
    ]));
    let paper = json_of(&etic(&["simulate", "--json"]));
    assert_eq!(linear["plant"], "linear");
    assert!(close(&linear["bounds"]["L1"], 8.0098581551, 1e-9));
    assert!(close(&linear["bounds"]["L2"], 0.4, 1e-6));
    assert_eq!(linear["impulses"], paper["impulses"]);
    for k in 0..5 {
        let (a, b) = (
            &linear["events"][k]["t_event"],
            &paper["events"][k]["t_event"],
        );
        assert!(close(a, b.as_f64().unwrap(), 1e-9), "event {k}: {a} vs {b}");
    }
}

#[test]
fn the_remarks_scalar_examples_show_the_r_conditions() {
    let bounds = |file: &str, radius: &str| {
        let dir = scratch_dir(&format!("remark-{radius}"));
        let text = std::fs::read_to_string(example(file))
            .unwrap()
            .replace("radius = 0.5", &format!("radius = {radius}"));
        let path = dir.join("s.toml");
        std::fs::write(&path, text).unwrap();
        let b = json_of(&etic(&[
            "bounds",
            "--json",
            "--scenario",
            path.to_str().unwrap(),
        ]));
        std::fs::remove_dir_all(&dir).unwrap();
        b["bounds"].clone()
    };
    let small = bounds("cubic.toml", "0.5");
    let large = bounds("cubic.toml", "2.0");
    // eps1 = ln(R/a)/R^2 and inequality1's bound R/a are finite and move with R.
    assert!(
        close(&small["eps1"], (0.5f64 / 0.1).ln() / 0.25, 1e-12),
        "{}",
        small["eps1"]
    );
    assert!(close(&large["eps1"], (2.0f64 / 0.1).ln() / 4.0, 1e-12));
    let rhs = |b: &Value, name: &str| {
        b["conditions"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["name"] == name)
            .unwrap()["rhs"]
            .as_f64()
            .unwrap()
    };
    assert_eq!(rhs(&small, "inequality1"), 5.0);
    assert_eq!(rhs(&large, "inequality1"), 20.0);
    assert!(small["notes"][0].as_str().unwrap().contains("L2 = 1 + R^2"));
    let power = json_of(&etic(&[
        "bounds",
        "--json",
        "--scenario",
        &example("power-impulse.toml"),
    ]));
    assert!(close(&power["bounds"]["L2"], 3.0, 1e-12));
    assert!(power["bounds"]["eps1"].as_f64().unwrap().is_finite());
}

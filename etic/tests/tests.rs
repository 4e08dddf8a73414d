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
    // A private directory of random name (mode 0700), never a guessable path in /tmp; the test
    // removes it when it is done.
    tempfile::Builder::new()
        .prefix(&format!("etic-test-{name}-"))
        .tempdir()
        .unwrap()
        .keep()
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
        &["simulate", "--fault", "impulse:delay=0.1,delay=0.2"],
        &["simulate", "--fault", "impulse:"],
        &["simulate", "--rtol", "1"],
        &["simulate", "--horizon", "1e6"],
        &["simulate", "--trigger", "tt", "--period", "1e-9"],
        &["bounds", "--scenario", "/dev/zero"],
        &["run", "--horizon", "1e12", "--quiet"],
        &["run", "--speed", "1e-12", "--quiet"],
        &["run", "--sample-interval", "1e-12", "--quiet"],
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

// The paper's numbers, from the JSON of `etic bounds` with the paper's constants.
#[test]
fn bounds_reproduce_the_paper() {
    let out = etic(&["bounds", "--json", "--constants", "paper"]);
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

    let r = json_of(&etic(&[
        "bounds",
        "--trigger",
        "etm2",
        "--json",
        "--constants",
        "paper",
    ]));
    assert!(close(&r["bounds"]["rho"], 0.779, 5e-4));
    assert!(close(&r["bounds"]["gamma"], 0.055, 5e-4));
    let notes = r["bounds"]["notes"].as_array().unwrap();
    assert!(notes
        .iter()
        .any(|n| n.as_str().unwrap().contains("e^{mu delta}")));
}

// By default the theorems use etic's certified constants, tighter than the paper's: the hull of
// A + B D gives L1 <= 6.46 and tau_max >= 0.0715 where the paper's give 8.0099 and 0.0578, and
// the report carries both sets, the certificate and which set is used.
#[test]
fn bounds_certify_the_paper_tighter_than_the_paper_by_default() {
    let r = json_of(&etic(&["bounds", "--json"]));
    let b = &r["bounds"];
    assert!(b["L1"].as_f64().unwrap() <= 6.46, "{}", b["L1"]);
    assert!(close(&b["L1"], 6.4549036, 1e-6), "{}", b["L1"]);
    assert!(close(&b["mu"], 4.677, 1e-3), "{}", b["mu"]);
    assert!(b["tau_max"].as_f64().unwrap() >= 0.0715, "{}", b["tau_max"]);
    let c = &r["constants"];
    assert_eq!(c["used"], "certified");
    assert_eq!(c["certified"]["L1"], b["L1"]);
    assert!(close(&c["paper"]["L1"], 8.0098581551, 1e-9), "{c}");
    assert!(close(&c["paper"]["tau_max"], 0.057818, 1e-6), "{c}");
    let l1 = &r["certificate"]["L1"];
    assert_eq!(r["certificate"]["method"], "vertices");
    assert!(
        l1["lower"].as_f64().unwrap() > 6.398 && l1["upper"] == b["L1"],
        "{l1}"
    );
    let paper = json_of(&etic(&["bounds", "--json", "--constants", "paper"]));
    assert_eq!(paper["constants"]["used"], "paper");
    assert_eq!(paper["constants"]["certified"], r["constants"]["certified"]);
    assert_eq!(paper["certificate"]["used_by_theorems"], false);
    // The same numbers for the paper's example typed in as a linear plant.
    let linear = json_of(&etic(&[
        "bounds",
        "--json",
        "--scenario",
        &example("paper-as-linear.toml"),
    ]));
    assert_eq!(linear["constants"], r["constants"]);
    // The run spec and the wire card say which set a run's processes use.
    let card = |extra: &[&str]| {
        let mut args = vec!["scenario", "wire", "--run-id", "constants1"];
        args.extend_from_slice(extra);
        json_of(&etic(&args))["plant"]["constants"].clone()
    };
    assert_eq!(card(&[]), "certified");
    assert_eq!(card(&["--constants", "paper"]), "paper");
    let shown = etic(&["scenario", "show", "--constants", "paper"]);
    assert!(String::from_utf8_lossy(&shown.stdout).contains("constants = \"paper\"\n"));
}

// At tau = 0.065, between the two tau_max, the paper's example holds the guarantee with etic's
// constants (exit 0); with the paper's the delay is outside the theorem (exit 1).
#[test]
fn simulate_holds_the_guarantee_past_the_papers_tau_max() {
    let certified = etic(&["simulate", "--json", "--tau", "0.065"]);
    assert_eq!(certified.status.code(), Some(0));
    let r = json_of(&certified);
    assert_eq!(r["verdict"]["admissible"], true);
    assert_eq!(r["verdict"]["guarantee_held"], true);
    let paper = etic(&[
        "simulate",
        "--json",
        "--tau",
        "0.065",
        "--constants",
        "paper",
    ]);
    assert_eq!(paper.status.code(), Some(1));
    assert_eq!(json_of(&paper)["verdict"]["admissible"], false);
    // A formula plant has no closed form to fall back on: refused, in one line.
    let formula = etic(&[
        "bounds",
        "--scenario",
        &example("paper-formula.toml"),
        "--constants",
        "paper",
    ]);
    assert_eq!(formula.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&formula.stderr);
    assert!(
        stderr.starts_with("etic: --constants paper: a formula plant has only certified")
            && stderr.lines().count() == 1,
        "{stderr}"
    );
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
    let out = etic(&["simulate", "--plot", dir.join("x.pdf").to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!dir.join("x.pdf").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Width and height of a PNG file, after checking its signature.
fn png_size_of(path: &std::path::Path) -> (u32, u32) {
    let png = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert_eq!(
        png[..8],
        etic::figures::png::PNG_SIGNATURE,
        "{}",
        path.display()
    );
    etic::figures::png::png_size(&png).unwrap()
}

fn names_in(dir: &std::path::Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

// Figures as PNG: a .png path gets our SVG rasterised at twice its size; any other extension is
// bad input, named with the accepted ones.
#[test]
fn plot_to_png_is_the_svg_at_twice_its_size() {
    let dir = scratch_dir("png");
    let path = dir.join("etm1.png");
    let out = etic(&["simulate", "--plot", path.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    // This machine has fonts: no warning that text is missing.
    assert!(stderr.is_empty(), "{stderr}");
    assert!(String::from_utf8_lossy(&out.stdout).contains(&format!("figure: {}", path.display())));
    // The paper's figure is 720 x 420.
    assert_eq!(png_size_of(&path), (1440, 840));
    assert_eq!(names_in(&dir), ["etm1.png"]);

    for bad in ["x.pdf", "x.SVG", "x"] {
        let path = dir.join(bad);
        let out = etic(&["simulate", "--plot", path.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{bad}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains(&path.display().to_string())
                && stderr.contains("expected a file name ending in .svg or .png"),
            "{stderr}"
        );
        assert!(out.stdout.is_empty());
    }
    assert_eq!(names_in(&dir), ["etm1.png"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

// --plot-dir: every figure of the command as SVG and PNG in a directory it creates; a path that
// is a file is bad input, refused before any work.
#[test]
fn plot_dir_holds_every_figure_in_both_formats() {
    let dir = scratch_dir("plot-dir");
    let figures = dir.join("new/figures");
    let out = etic(&[
        "simulate",
        "--trigger",
        "etm2",
        "--plot-dir",
        figures.to_str().unwrap(),
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        names_in(&figures),
        [
            "components.png",
            "components.svg",
            "trajectory.png",
            "trajectory.svg"
        ]
    );
    for name in names_in(&figures) {
        assert!(
            std::fs::metadata(figures.join(&name)).unwrap().len() > 1000,
            "{name}"
        );
    }
    assert_eq!(png_size_of(&figures.join("trajectory.png")), (1440, 840));
    assert_eq!(png_size_of(&figures.join("components.png")), (1000, 640));
    let svg = std::fs::read_to_string(figures.join("components.svg")).unwrap();
    for text in [
        ">x1<",
        ">x2<",
        ">x3<",
        "impulse at t_k + tau",
        "model time t [s]",
    ] {
        assert!(svg.contains(text), "{text}");
    }
    assert!(String::from_utf8_lossy(&out.stdout).contains("figures: "));
    // Running again overwrites in place, leaving no temporary files.
    let out = etic(&[
        "simulate",
        "--json",
        "--plot-dir",
        figures.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    json_of(&out);
    assert_eq!(names_in(&figures).len(), 4);

    let file = dir.join("a-file");
    std::fs::write(&file, "x").unwrap();
    for command in [
        &["simulate"][..],
        &[
            "sweep", "--param", "tau", "--from", "0.01", "--to", "0.05", "--steps", "2",
        ],
        &["run"],
    ] {
        let mut args = command.to_vec();
        args.extend(["--plot-dir", file.to_str().unwrap()]);
        let out = etic(&args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains("--plot-dir") && stderr.contains("exists and is not a directory"),
            "{stderr}"
        );
        assert!(out.stdout.is_empty());
    }
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "x");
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
    // tau_max - tau = 0.0216 model s for the paper's ETM1 (certified constants).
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

    let above = etic(&["simulate", "--json", "--fault", "impulse:delay=0.025"]);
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
        (
            "[faults.impulse]\ndrop = 1.5\n",
            ":2:8: [faults.impulse]: drop=1.5",
        ),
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
    assert_eq!(linear["bounds"]["L1"], paper["bounds"]["L1"]);
    let typed_in_paper = json_of(&etic(&[
        "bounds",
        "--json",
        "--constants",
        "paper",
        "--scenario",
        &example("paper-as-linear.toml"),
    ]));
    assert!(close(&typed_in_paper["bounds"]["L1"], 8.0098581551, 1e-9));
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

// --csv writes the recorded trajectory: the header, one row per point (two at each impulse), V the
// norm of the state, the threshold the line; bad paths leave nothing.
#[test]
fn csv_holds_the_recorded_trajectory() {
    let dir = scratch_dir("csv");
    let path = dir.join("etm1.csv");
    let out = etic(&[
        "simulate",
        "--json",
        "--horizon",
        "5",
        "--csv",
        path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let r = json_of(&out);
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some("t,x1,x2,x3,V,threshold"));
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|f| f.parse().unwrap()).collect())
        .collect();
    assert!(rows.iter().all(|row| row.len() == 6));
    assert_eq!(rows[0][..4], [0.0, 0.1, 0.2, -0.1]);
    assert_eq!(rows[0][5], 0.294);
    let last = rows.last().unwrap();
    assert_eq!(last[0], r["final_time"].as_f64().unwrap());
    assert_eq!(last[4], r["final_norm"].as_f64().unwrap());
    // Every accepted step contributes its points, every impulse one more at the same time.
    let steps = r["stats"]["steps"].as_u64().unwrap() as usize;
    assert!(rows.len() > steps, "{} rows, {steps} steps", rows.len());
    let same_time = rows.windows(2).filter(|w| w[0][0] == w[1][0]).count();
    assert_eq!(same_time as u64, r["impulses"].as_u64().unwrap());
    assert!(rows.windows(2).all(|w| w[0][0] <= w[1][0]));
    for row in &rows {
        let norm = (row[1] * row[1] + row[2] * row[2] + row[3] * row[3]).sqrt();
        assert!((norm - row[4]).abs() < 1e-15, "{row:?}");
        assert!(
            (0.294 * (-0.1 * row[0]).exp() - row[5]).abs() < 1e-15,
            "{row:?}"
        );
    }

    for bad in [dir.join("x.txt"), dir.join("no/such/dir/x.csv")] {
        let out = etic(&["simulate", "--csv", bad.to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2));
        assert!(out.stdout.is_empty());
        assert!(String::from_utf8_lossy(&out.stderr).starts_with("etic: --csv "));
    }
    let names: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("etm1.csv")]);
    std::fs::remove_dir_all(&dir).unwrap();
}

// `etic sweep`: a parameter stepped over a grid, each point simulated, set against the theorem.
mod sweep {
    use super::*;

    const TAU_SWEEP: [&str; 11] = [
        "sweep",
        "--param",
        "tau",
        "--from",
        "0.01",
        "--to",
        "0.3",
        "--steps",
        "8",
        "--horizon",
        "5",
    ];

    #[test]
    fn a_tau_sweep_is_stable_at_low_delays_and_marks_tau_max() {
        let mut args = TAU_SWEEP.to_vec();
        args.push("--json");
        let out = etic(&args);
        assert_eq!(out.status.code(), Some(0));
        assert!(
            out.stderr.is_empty(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let r = json_of(&out);
        assert_eq!(
            (r["param"].as_str(), r["steps"].as_u64()),
            (Some("tau"), Some(8))
        );
        assert_eq!(r["theorem_bound"]["name"], "tau_max");
        let tau_max = r["theorem_bound"]["value"].as_f64().unwrap();
        assert!(
            close(&r["theorem_bound"]["value"], 0.071615, 1e-6),
            "{tau_max}"
        );
        let points = r["points"].as_array().unwrap();
        assert_eq!(points.len(), 8);
        assert!(close(&points[0]["value"], 0.01, 0.0) && close(&points[7]["value"], 0.3, 0.0));
        for p in points {
            let value = p["value"].as_f64().unwrap();
            for key in [
                "impulses",
                "min_inter_event",
                "inter_event_bound",
                "final_norm",
            ] {
                assert!(p.get(key).is_some(), "points[].{key}");
            }
            assert_eq!(p["admissible"], Value::Bool(value < tau_max), "{p}");
            if value < tau_max {
                // Inside the theorem's conditions the guarantee holds: stable, gaps above Gamma.
                assert_eq!(p["stable"], Value::Bool(true), "{p}");
                assert_eq!(p["guarantee_held"], Value::Bool(true), "{p}");
                assert!(p["gap_ratio"].as_f64().unwrap() >= 1.0, "{p}");
            }
        }
        let first_unstable = points
            .iter()
            .find(|p| p["stable"] == Value::Bool(false))
            .map(|p| p["value"].clone())
            .unwrap_or(Value::Null);
        assert_eq!(r["empirical_boundary"], first_unstable);
    }

    #[test]
    fn the_table_and_the_map() {
        let dir = scratch_dir("sweep-plot");
        let path = dir.join("tau.svg");
        let mut args = TAU_SWEEP.to_vec();
        args.extend(["--plot", path.to_str().unwrap()]);
        let out = etic(&args);
        assert_eq!(out.status.code(), Some(0));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("tau_max = 0.071615"), "{text}");
        assert!(
            text.contains("tau [model s]") && text.contains("empirical boundary"),
            "{text}"
        );
        assert_eq!(
            text.lines().filter(|l| l.contains("held")).count(),
            8 + 1,
            "{text}"
        );
        let svg = std::fs::read_to_string(&path).unwrap();
        assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
        assert!(svg.contains("tau_max (Theorem)") && svg.contains("tau [model s]"));
        // Eight points and the legend's three markers.
        assert_eq!(svg.matches("<circle").count(), 11);
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn bad_input_gets_one_line_exit_2_and_writes_nothing() {
        let dir = scratch_dir("sweep-bad");
        let svg = dir.join("x.svg");
        let svg = svg.to_str().unwrap();
        let cases: &[(&[&str], &str)] = &[
            (
                &[
                    "--param", "gamma", "--from", "0", "--to", "1", "--steps", "3",
                ],
                "'gamma'",
            ),
            (
                &["--param", "tau", "--from", "0", "--to", "1", "--steps", "1"],
                "--steps must be between 2",
            ),
            (
                &[
                    "--param", "tau", "--from", "nan", "--to", "1", "--steps", "3",
                ],
                "--from must be a finite number, got NaN",
            ),
            (
                &[
                    "--param", "tau", "--from", "0", "--to", "inf", "--steps", "3",
                ],
                "--to must be a finite number, got inf",
            ),
            (
                &[
                    "--param", "tau", "--from", "-0.1", "--to", "0.3", "--steps", "3",
                ],
                "--tau must be a non-negative finite number, got -0.1",
            ),
            (
                &[
                    "--param", "delta", "--from", "0.01", "--to", "0.02", "--steps", "3",
                ],
                "--delta does not apply to --trigger etm1",
            ),
            (
                &[
                    "--param", "b", "--from", "0.2", "--to", "-1", "--steps", "3",
                ],
                "--param b at -0.4 (point 2 of 3): --b must be a positive finite number, got -0.4",
            ),
            (&["--param", "tau", "--from", "0", "--to", "1"], "--steps"),
            (
                &[
                    "--param",
                    "tau",
                    "--from",
                    "0",
                    "--to",
                    "1",
                    "--steps",
                    "3",
                    "--plot",
                    "/no/such/dir/x.svg",
                ],
                "does not exist",
            ),
        ];
        for (flags, expected) in cases {
            let mut args = vec!["sweep"];
            args.extend_from_slice(flags);
            if !flags.contains(&"--plot") {
                args.extend(["--plot", svg]);
            }
            let out = etic(&args);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
            assert!(out.stdout.is_empty(), "{args:?} printed on stdout");
            assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
            assert!(
                stderr.starts_with("etic: ") && stderr.contains(expected),
                "{args:?}: {stderr}"
            );
        }
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn plot_dir_holds_the_map_in_both_formats_and_plot_takes_png() {
        let dir = scratch_dir("sweep-plot-dir");
        let figures = dir.join("figs");
        let png = dir.join("map.png");
        let out = etic(&[
            "sweep",
            "--param",
            "tau",
            "--from",
            "0.01",
            "--to",
            "0.08",
            "--steps",
            "4",
            "--horizon",
            "3",
            "--plot-dir",
            figures.to_str().unwrap(),
            "--plot",
            png.to_str().unwrap(),
        ]);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert_eq!(names_in(&figures), ["stability.png", "stability.svg"]);
        // The map is 500 x 320.
        assert_eq!(png_size_of(&figures.join("stability.png")), (1000, 640));
        assert_eq!(png_size_of(&png), (1000, 640));
        let svg = std::fs::read_to_string(figures.join("stability.svg")).unwrap();
        assert!(svg.contains("tau [model s]") && svg.contains("tau_max (Theorem)"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn help_says_an_unstable_point_is_not_a_failure() {
        let out = etic(&["sweep", "--help"]);
        assert_eq!(out.status.code(), Some(0));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("Exit codes: 0 every point ran"), "{text}");
        assert!(
            text.contains("not a failure") && text.contains("--param"),
            "{text}"
        );
    }
}

#[test]
fn csv_has_a_column_per_state_component_of_the_plant() {
    let dir = scratch_dir("csv2d");
    let path = dir.join("t.csv");
    let out = etic(&[
        "simulate",
        "--scenario",
        &example("linear-2d.toml"),
        "--csv",
        path.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(0));
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.starts_with("t,x1,x2,V,threshold\n"), "{}", &text[..40]);
    assert!(text.lines().skip(1).all(|l| l.split(',').count() == 5));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_sweep_injects_the_faults_it_is_given_at_every_point() {
    let sweep = |extra: &[&str]| {
        let mut args = vec![
            "sweep", "--param", "tau", "--from", "0.03", "--to", "0.05", "--steps", "2", "--json",
        ];
        args.extend_from_slice(extra);
        json_of(&etic(&args))
    };
    // With the paper's constants: etic's certified mu (4.677, against the paper's mu = L1) makes
    // the envelope so much tighter that a 20 ms late impulse overshoots it at every tau.
    let clean = sweep(&["--constants", "paper"]);
    let delayed = sweep(&["--fault", "impulse:delay=0.02", "--constants", "paper"]);
    // tau = 0.05 plus 0.02 is past the paper's tau_max = 0.0578: the guarantee goes at that point
    // only.
    assert_eq!(clean["points"][1]["guarantee_held"], true);
    assert_eq!(delayed["points"][1]["guarantee_held"], false);
    assert_eq!(delayed["points"][0]["guarantee_held"], true);
}

// The certificate never lies: constants never clamped, bad input refused before the run.
#[path = "tests/validation.rs"]
mod validation;

// Plants written as formulas: certified constants, the same events as the built-in plant, the
// refusals at their file, line and column.
#[path = "tests/formula.rs"]
mod formula;

// `etic campaign`: random systems, every promise checked, shards merged, a planted bug caught.
#[path = "tests/campaign.rs"]
mod campaign;

// `etic campaign --boundary`: empirical delay boundaries, their merge and their figure.
#[path = "tests/campaign_boundary.rs"]
mod campaign_boundary;

#[path = "support/second_user.rs"]
mod second_user;

// Files in shared places: no symlink another user planted is followed, nothing is left behind.
#[path = "tests/files.rs"]
mod files;

// The README's second command is the test command, CI runs that same command, and neither
// installs into the system's Python, which Debian 12 and Ubuntu 23.04 on refuse (PEP 668).
#[test]
fn the_readmes_test_command_is_the_one_ci_runs_and_pips_into_no_system_python() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let read = |name: &str| std::fs::read_to_string(root.join(name)).unwrap();
    let readme = read("README.md");
    let first_block = readme
        .split("```console\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .unwrap();
    let second = first_block.lines().nth(1).unwrap();
    let command = second
        .trim_start_matches("$ ")
        .split('#')
        .next()
        .unwrap()
        .trim();
    assert_eq!(command, "./test.sh", "{first_block}");
    let ci = read(".ci/run");
    let runs =
        |line: &str| !line.trim_start().starts_with('#') && line.trim_end().ends_with(command);
    assert!(ci.lines().any(runs), "CI runs {command}");
    for (name, text) in [
        ("README's commands", first_block),
        (".ci/run", &ci),
        ("test.sh", &read("test.sh")),
    ] {
        let system_pip = text
            .lines()
            .filter(|l| !l.trim_start().starts_with('#'))
            .filter(|l| l.contains("pip install") && !l.contains("\"$venv/bin/python3\" -m pip"))
            .collect::<Vec<_>>();
        assert!(system_pip.is_empty(), "{name}: {system_pip:?}");
    }
}

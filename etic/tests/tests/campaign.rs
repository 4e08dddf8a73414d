//! `etic campaign`, through the binary: the same seed draws the same rows whatever the threads
//! (progress going to a log as plain lines), three shards run as separate processes merge into the unsharded report, a planted bug (the
//! test hook scaling L1 by 0.5) is caught as counterexamples of class "certificate" whose files,
//! shrunk, `etic simulate --scenario` reproduces, a shrunk counterexample of the tolerance stays
//! one, shards run through GNU parallel merge into the unsharded report, and bad input is refused
//! in one line with exit 2.

use super::{json_of, scratch_dir};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

const HOOK: &str = "ETIC_TEST_HOOK_CAMPAIGN_WEAKEN_L1";

fn campaign(dir: &Path, args: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_etic"));
    command
        .current_dir(dir)
        .arg("campaign")
        .args(args)
        .env_remove(HOOK);
    command
}

fn output(mut command: Command) -> Output {
    command.output().expect("the etic binary runs")
}

/// The report without its wall-clock figures, which differ run to run.
fn without_timing(mut report: Value) -> Value {
    report.as_object_mut().unwrap().remove("timing");
    report
}

fn ok_json(out: &Output) -> Value {
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    json_of(out)
}

// Seed 4's first six systems are three linear and three formula plants of dimensions 1 to 3,
// cheap to certify (a 4-D polynomial plant takes seconds in a debug build); horizon 3 keeps the
// runs short (the decay fit leaves many undecided, which these tests do not look at).
const SMALL: [&str; 6] = ["--systems", "6", "--seed", "4", "--horizon", "3"];

#[test]
fn the_same_seed_draws_the_same_rows_on_any_number_of_threads() {
    let dir = scratch_dir("campaign-seed");
    let run = |jobs: &str, progress: &str| {
        let mut args = SMALL.to_vec();
        args.extend(["--json", "--jobs", jobs, progress]);
        let out = output(campaign(&dir, &args));
        (
            without_timing(ok_json(&out)),
            String::from_utf8(out.stderr).unwrap(),
        )
    };
    // stderr is a pipe here, as in a batch job's log: plain progress lines, or none when quiet.
    let (one, log) = run("1", "--progress-every=0.001");
    let (two, quiet) = run("2", "--quiet");
    assert_eq!(one, two);
    assert_eq!(quiet, "");
    assert!(!log.is_empty() && !log.contains('\r'), "{log:?}");
    for line in log.lines() {
        assert!(
            line.contains("/6 systems,") && line.contains("counterexamples, ETA"),
            "{line}"
        );
    }
    let rows = one["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 6 * 3);
    let families: Vec<&str> = rows.iter().map(|r| r["family"].as_str().unwrap()).collect();
    assert!(
        families.contains(&"linear") && families.contains(&"formula"),
        "{families:?}"
    );
    assert!(
        one["total"]["checked"].as_u64().unwrap() > 0,
        "{}",
        one["total"]
    );
    for row in rows.iter().filter(|r| r["status"] == "checked") {
        let p = &row["params"];
        let share = p["tau_share"].as_f64().unwrap();
        assert!((0.1..0.95).contains(&share), "{row}");
        assert!(p["x0_share"].as_f64().unwrap() < 1.0, "{row}");
        assert!(p["tau"].as_f64().unwrap() < p["tau_max"].as_f64().unwrap());
    }
    // A trigger's rows do not depend on which other triggers run.
    let mut args = SMALL.to_vec();
    args.extend(["--json", "--trigger", "etm2"]);
    let etm2 = ok_json(&output(campaign(&dir, &args)));
    let alone: Vec<&Value> = etm2["rows"].as_array().unwrap().iter().collect();
    let among: Vec<&Value> = rows.iter().filter(|r| r["trigger"] == "etm2").collect();
    assert_eq!(alone, among);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn three_shards_run_apart_merge_into_the_unsharded_report() {
    let dir = scratch_dir("campaign-shards");
    let mut args = SMALL.to_vec();
    args.push("--json");
    // The shards run as three processes at once, as a scheduler would start them.
    let shards: Vec<std::process::Child> = (0..3)
        .map(|i| {
            let shard = format!("{i}/3");
            let mut command = campaign(&dir, &args);
            command
                .args(["--shard", &shard, "--jobs", "1"])
                .stdout(std::fs::File::create(dir.join(format!("shard-{i}.json"))).unwrap());
            command.spawn().unwrap()
        })
        .collect();
    let whole = without_timing(ok_json(&output(campaign(&dir, &args))));
    for mut shard in shards {
        assert!(shard.wait().unwrap().success());
    }
    let part: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("shard-1.json")).unwrap()).unwrap();
    assert_eq!(part["shard"]["index"], 1);
    let systems: Vec<u64> = (part["rows"].as_array().unwrap().iter())
        .map(|r| r["system"].as_u64().unwrap())
        .collect();
    assert_eq!(systems, [1, 1, 1, 4, 4, 4]);
    let mut command = Command::new(env!("CARGO_BIN_EXE_etic"));
    command
        .current_dir(&dir)
        .args(["campaign", "merge", "--json", "."]);
    let merged = without_timing(ok_json(&output(command)));
    assert_eq!(merged, whole);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// GNU parallel, or a failure saying to install it.
fn gnu_parallel() -> Command {
    let version = Command::new("parallel")
        .arg("--version")
        .stdin(std::process::Stdio::null())
        .output();
    let gnu = version
        .as_ref()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).starts_with("GNU parallel"));
    assert!(
        gnu,
        "GNU parallel is not installed (or `parallel` is another program, such as moreutils'): \
         this test runs the campaign's shards through it; install Debian's package `parallel` \
         (`sudo apt-get install parallel`, as .ci/run does)"
    );
    Command::new("parallel")
}

#[test]
fn shards_run_through_gnu_parallel_merge_into_the_unsharded_report() {
    let dir = scratch_dir("campaign-parallel");
    let bin = Path::new(env!("CARGO_BIN_EXE_etic")).parent().unwrap();
    let path = std::env::join_paths(std::iter::once(bin.to_path_buf()).chain(
        std::env::split_paths(&std::env::var_os("PATH").unwrap_or_default()),
    ))
    .unwrap();
    let mut parallel = gnu_parallel();
    // As a user would write it: `etic` on PATH, the shell's redirection per job. `--will-cite`:
    // no citation notice to answer; HOME and --tmpdir in the scratch directory: GNU parallel
    // writes nothing outside it; no `-S`: every job on this machine.
    parallel
        .current_dir(&dir)
        .env("PATH", path)
        .env("HOME", &dir)
        .env_remove(HOOK)
        .stdin(std::process::Stdio::null())
        .args(["--will-cite", "--halt", "never", "--jobs", "4", "--tmpdir"])
        .arg(&dir)
        .args(["etic", "campaign"])
        .args(SMALL)
        .args(["--jobs", "1", "--quiet", "--json", "--shard", "{}/4"])
        .args([">", "shard-{}.json", ":::", "0", "1", "2", "3"]);
    let out = output(parallel);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let shards: Vec<String> = (0..4).map(|i| format!("shard-{i}.json")).collect();
    for (i, shard) in shards.iter().enumerate() {
        let text = std::fs::read_to_string(dir.join(shard)).unwrap();
        let report: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(report["shard"]["index"], i, "{shard}");
    }
    let mut merge = Command::new(env!("CARGO_BIN_EXE_etic"));
    merge
        .current_dir(&dir)
        .args(["campaign", "merge", "--json"])
        .args(&shards);
    let merged = without_timing(ok_json(&output(merge)));
    let mut args = SMALL.to_vec();
    args.push("--json");
    let whole = without_timing(ok_json(&output(campaign(&dir, &args))));
    assert_eq!(merged["rows"], whole["rows"]);
    assert_eq!(merged["counts"], whole["counts"]);
    assert_eq!(merged, whole);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_planted_bug_is_caught_and_its_counterexample_reproduces() {
    let dir = scratch_dir("campaign-bug");
    let args = [
        "--systems",
        "30",
        "--seed",
        "1",
        "--family",
        "linear",
        "--trigger",
        "etm1",
        "--json",
        "--out",
        "found",
    ];
    let mut command = campaign(&dir, &args);
    command.env(HOOK, "0.5");
    let out = output(command);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains(HOOK), "the hook says it is on: {stderr}");
    let r = json_of(&out);
    assert_eq!(r["planted_bug_l1_factor"], 0.5);
    assert!(
        r["total"]["counterexamples"]["certificate"]
            .as_u64()
            .unwrap()
            > 0,
        "{}",
        r["total"]
    );
    let found = dir.join("found");
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(&found).unwrap().permissions().mode();
    assert_eq!(mode & 0o777, 0o700);
    let rows: Vec<&Value> = (r["rows"].as_array().unwrap().iter())
        .filter(|row| row["class"] == "certificate")
        .collect();
    for row in &rows {
        let witness = &row["witness"];
        assert!(
            witness["value"].as_f64() > witness["bound"].as_f64(),
            "{row}"
        );
    }
    // Each counterexample's file (shrunk), run by `etic simulate`, breaks the promises the row
    // names: the same envelope ratio over the same bound, the same short gap as the shrunk
    // counterexample the row describes, in the dimension it gives.
    let promises = |broken: &Value| -> Vec<Value> {
        (broken.as_array().unwrap().iter())
            .map(|b| b["promise"].clone())
            .collect()
    };
    for row in &rows {
        let shrunk = &row["shrunk"];
        assert_eq!(
            promises(&shrunk["broken"]),
            promises(&row["broken"]),
            "{row}"
        );
        assert!(shrunk["candidates"].as_u64().unwrap() <= 200, "{row}");
        let file = found.join(row["file"].as_str().unwrap());
        let mut simulate = Command::new(env!("CARGO_BIN_EXE_etic"));
        simulate.current_dir(&dir).args([
            "simulate",
            "--json",
            "--scenario",
            file.to_str().unwrap(),
        ]);
        let sim = output(simulate);
        // The envelope's factor and the decay do not depend on L1, so `etic simulate`, with the
        // true constants, fails the file too; the inter-event bound the planted bug raised is
        // the true one's double, which the true one need not break.
        let guaranteed =
            |b: &Value| matches!(b["promise"].as_str(), Some("envelope" | "convergence"));
        if shrunk["broken"].as_array().unwrap().iter().any(guaranteed) {
            assert_eq!(sim.status.code(), Some(1), "{row}");
        }
        let s = json_of(&sim);
        assert_eq!(s["params"]["horizon"], row["file_horizon"]);
        assert_eq!(
            s["params"]["x0"].as_array().unwrap().len() as u64,
            shrunk["dim"]
        );
        for broken in shrunk["broken"].as_array().unwrap() {
            let (measured, bound) = (&broken["measured"], broken["bound"].as_f64());
            match broken["promise"].as_str().unwrap() {
                "envelope" => {
                    assert_eq!(s["envelope"]["ratio"], *measured, "{row}");
                    assert!(s["envelope"]["ratio"].as_f64() > bound, "{row}");
                }
                "inter_event" => {
                    assert!(s["min_inter_event"].as_f64() < bound, "{row}");
                }
                "convergence" => assert_eq!(s["verdict"]["stability"], "grows"),
                other => panic!("{other}: {row}"),
            }
        }
    }
    // A counterexample that only the envelope or the gaps break is cut to just past its break;
    // one is shrunk to a lower dimension, its file saying from what to what.
    assert!(
        rows.iter()
            .any(|r| r["file_horizon"].as_f64() < r["verdicts"]["horizon"].as_f64()),
        "no horizon cut"
    );
    let envelope = |r: &Value| {
        (r["shrunk"]["broken"].as_array().unwrap().iter()).any(|b| b["promise"] == "envelope")
    };
    let lower = rows
        .iter()
        .find(|r| r["shrunk"]["dim"].as_u64() < r["dim"].as_u64() && envelope(r))
        .expect("a counterexample of the envelope shrunk to a lower dimension");
    let text = std::fs::read_to_string(found.join(lower["file"].as_str().unwrap())).unwrap();
    let from_to = format!("dim {} -> {}", lower["dim"], lower["shrunk"]["dim"]);
    assert!(
        text.lines()
            .any(|l| l.starts_with("# shrunk: ") && l.contains(&from_to)),
        "{text}"
    );
    let rounded = |r: &Value| {
        (r["shrunk"]["steps"].as_array().unwrap().iter())
            .any(|s| s.as_str().unwrap().contains("significant digit"))
    };
    assert!(rows.iter().any(|r| rounded(r)), "no magnitude rounded");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_tolerance_counterexample_is_still_one_when_shrunk() {
    // Seed 4's system 1 is a 1-D linear plant whose envelope is met with equality: the
    // integrator's error at rtol 1e-10 breaks it, rtol 1e-13 does not (class "tolerance").
    let dir = scratch_dir("campaign-tolerance");
    let args = [
        "--systems",
        "2",
        "--seed",
        "4",
        "--horizon",
        "3",
        "--trigger",
        "etm1",
        "--json",
    ];
    let r = ok_json(&output(campaign(&dir, &args)));
    let row = (r["rows"].as_array().unwrap().iter())
        .find(|row| row["system"] == 1)
        .unwrap();
    assert_eq!(row["class"], "tolerance", "{row}");
    let shrunk = &row["shrunk"];
    assert!(!shrunk["steps"].as_array().unwrap().is_empty(), "{row}");
    let file = dir.join("campaign").join(row["file"].as_str().unwrap());
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(text.contains("\n# class: tolerance"), "{text}");
    let simulate = |tight: bool| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_etic"));
        command.current_dir(&dir).args([
            "simulate",
            "--json",
            "--scenario",
            file.to_str().unwrap(),
        ]);
        if tight {
            command.args(["--rtol", "1e-13", "--atol", "1e-15"]);
        }
        json_of(&output(command))
    };
    let (loose, tight) = (simulate(false), simulate(true));
    let factor = loose["bounds"]["envelope_factor"].as_f64().unwrap();
    assert_eq!(loose["envelope"]["ratio"], shrunk["broken"][0]["measured"]);
    assert!(
        loose["envelope"]["ratio"].as_f64().unwrap() > factor,
        "{loose}"
    );
    assert!(
        tight["envelope"]["ratio"].as_f64().unwrap() <= factor,
        "{tight}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn dims_restrict_the_draw_and_name_the_campaign() {
    let dir = scratch_dir("campaign-dims");
    let args = [
        "--systems",
        "8",
        "--seed",
        "4",
        "--horizon",
        "2",
        "--trigger",
        "etm1",
        "--dims",
        "2",
        "--json",
    ];
    let report = ok_json(&output(campaign(&dir, &args)));
    assert_eq!(report["dims"], serde_json::json!({"min": 2, "max": 2}));
    let rows = report["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 8);
    assert!(rows.iter().all(|r| r["dim"] == 2), "{rows:?}");
    let split = &report["timing"]["worker_seconds"];
    assert!(split["certification"].as_f64().unwrap() > 0.0, "{split}");
    assert!(split["simulation"].as_f64().unwrap() > 0.0, "{split}");
    // The whole range draws the systems a campaign without --dims draws.
    let run = |extra: &[&str]| {
        let mut args = vec![
            "--systems",
            "4",
            "--seed",
            "4",
            "--horizon",
            "2",
            "--trigger",
            "etm1",
            "--family",
            "linear",
            "--json",
        ];
        args.extend(extra);
        without_timing(ok_json(&output(campaign(&dir, &args))))
    };
    let (mut all, none) = (run(&["--dims", "1-8"]), run(&[]));
    all.as_object_mut().unwrap().remove("dims");
    assert_eq!(all, none);
    // A merge refuses shards of other dimensions.
    for dims in ["2", "3"] {
        let mut args = vec!["--systems", "2", "--family", "linear", "--trigger", "etm1"];
        args.extend(["--horizon", "2", "--shard", "0/2", "--json", "--dims", dims]);
        let out = output(campaign(&dir, &args));
        std::fs::write(dir.join(format!("dims-{dims}.json")), &out.stdout).unwrap();
    }
    let mut merge = Command::new(env!("CARGO_BIN_EXE_etic"));
    merge
        .current_dir(&dir)
        .args(["campaign", "merge", "dims-2.json", "dims-3.json"]);
    let out = output(merge);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("dims differs: 3 against 2"), "{stderr}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_is_refused_in_one_line_with_exit_2_and_nothing_written() {
    let dir = scratch_dir("campaign-bad");
    let cases: &[(&[&str], &str)] = &[
        (&["--systems", "0"], "--systems must be between 1"),
        (&["--shard", "3/2"], "--shard 3/2: expected I/N"),
        (&["--shard", "1"], "--shard 1: expected I/N"),
        (&["--family", "nope"], "nope"),
        (&["--trigger", "tt"], "tt"),
        (&["--jobs", "0"], "--jobs must be at least 1"),
        (&["--horizon", "nan"], "--horizon must be a positive number"),
        (&["--out", "/proc/version/x"], "--out /proc/version/x"),
        (&["--dims", "0"], "--dims 0: expected D or LO-HI"),
        (&["--dims", "3-2"], "--dims 3-2: expected D or LO-HI"),
        (&["--dims", "9"], "--dims 9: expected D or LO-HI"),
        (&["--dims", "x"], "--dims x: expected D or LO-HI"),
        (
            &["--dims", "5-8"],
            "--dims 5-8: the formula family has no plant",
        ),
        (
            &["--certify-budget", "0"],
            "--certify-budget must be between 1",
        ),
        (&["--certify-budget", "20s"], "20s"),
        (
            &["--progress-every", "0"],
            "--progress-every must be a number of seconds above 0",
        ),
        (&["--progress-every", "-1"], "got -1"),
    ];
    for (flags, expected) in cases {
        let mut args = flags.to_vec();
        if !flags.contains(&"--out") {
            args.extend(["--out", "out"]);
        }
        let out = output(campaign(&dir, &args));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(out.stdout.is_empty(), "{args:?}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(
            stderr.starts_with("etic: ") && stderr.contains(expected),
            "{args:?}: {stderr}"
        );
    }
    let mut bad_hook = campaign(&dir, &["--systems", "1"]);
    bad_hook.env(HOOK, "2");
    let out = output(bad_hook);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("(0, 1]"));
    // Shards of two campaigns do not merge.
    for seed in ["1", "2"] {
        let args = [
            "--systems",
            "2",
            "--seed",
            seed,
            "--shard",
            "0/2",
            "--family",
            "linear",
            "--trigger",
            "etm1",
            "--horizon",
            "5",
            "--json",
        ];
        let out = output(campaign(&dir, &args));
        std::fs::write(dir.join(format!("seed-{seed}.json")), &out.stdout).unwrap();
    }
    let merge = |files: &[&str]| {
        let mut command = Command::new(env!("CARGO_BIN_EXE_etic"));
        command
            .current_dir(&dir)
            .args(["campaign", "merge"])
            .args(files);
        output(command)
    };
    for (files, expected) in [
        (
            &["seed-1.json", "seed-2.json"][..],
            "seed differs: 2 against 1",
        ),
        (&["seed-1.json"], "shard 1/2 is missing"),
        (&["seed-1.json", "seed-1.json"], "is shard 0/2 again"),
        (&["nothing.json"], "nothing.json"),
    ] {
        let out = merge(files);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{files:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(expected), "{files:?}: {stderr}");
        assert!(out.stdout.is_empty());
    }
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["seed-1.json", "seed-2.json"]);
    std::fs::remove_dir_all(&dir).unwrap();
}

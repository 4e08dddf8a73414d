//! `etic campaign --boundary`, through the binary: a one-dimensional linear loop's boundary is the
//! delay its flow and impulse give in closed form, the paper's example's bracket is what `etic
//! simulate` finds at its two ends, shards with boundaries merge into the unsharded
//! report bit for bit with no checked row's boundary below its `tau_max`, the figure is written
//! as a well-formed SVG (and PNG) with its bars, and a merge asked for a figure of shards without
//! boundaries is refused in one line; and a planted bug (L1 halved) shows as a boundary below
//! `tau_max`, stated in the report.

use super::{json_of, scratch_dir};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Output};

fn etic(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_etic"))
        .current_dir(dir)
        .args(args)
        .env_remove("ETIC_TEST_HOOK_CAMPAIGN_WEAKEN_L1")
        .output()
        .expect("the etic binary runs")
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

fn without_timing(mut report: Value) -> Value {
    report.as_object_mut().unwrap().remove("timing");
    report
}

fn number(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

// Seed 4's system 1 is x' = (A + B) x in one dimension (no saturation, mu = A + B > 0) with the
// constant impulse map g(x) = C x, C = -0.733 (so L2 = |1 + C| = 1 + C). The impulse is computed
// from the state at the event and applied tau later: x+ = e^(mu tau) x_k + C x_k. While V after an
// impulse is below the line the loop follows the line down; above it the next event comes at once
// and every cycle scales x by e^(mu tau) + C = e^(mu tau) - (1 - L2). So the loop converges for
// every tau below tau* = ln(2 - L2) / mu and diverges past it: the boundary is tau*.
#[test]
fn a_one_dimensional_loop_has_the_boundary_its_flow_and_impulse_give() {
    let dir = scratch_dir("boundary-1d");
    let out = etic(
        &dir,
        &[
            "campaign",
            "--systems",
            "2",
            "--seed",
            "4",
            "--shard",
            "1/2",
            "--family",
            "linear",
            "--trigger",
            "etm1",
            "--horizon",
            "10",
            "--boundary",
            "--json",
        ],
    );
    let report: Value = json_of(&out);
    let row = &report["rows"][0];
    assert_eq!(
        (row["system"].as_u64(), row["dim"].as_u64()),
        (Some(1), Some(1)),
        "{row}"
    );
    let c = &row["constants"];
    let (l2, mu) = (number(&c["L2"]), number(&c["mu"]));
    assert!(
        mu > 0.0 && l2 < 1.0 && (number(&c["L1"]) - mu).abs() < 1e-9,
        "{c}"
    );
    let expected = (2.0 - l2).ln() / mu;
    let b = &row["boundary"];
    assert_eq!(b["censored"], false, "{row}");
    let (tau, lower) = (number(&b["tau"]), number(&b["lower"]));
    assert!(
        lower < tau && tau - lower <= 0.02 * tau * (1.0 + 1e-12),
        "{b}"
    );
    // A converging run must halve its peak over the second half: just under tau* the loop
    // converges too slowly for that, so the boundary may come a little early, never late.
    assert!(
        tau > 0.95 * expected && lower < 1.005 * expected,
        "boundary {b} against tau* = {expected}"
    );
    let tau_max = number(&row["params"]["tau_max"]);
    assert!((number(&b["ratio"]) - tau / tau_max).abs() < 1e-12, "{b}");
    assert!(b["simulations"].as_u64().unwrap() >= 6, "{b}");
    std::fs::remove_dir_all(&dir).unwrap();
}

const RUN: [&str; 9] = [
    "campaign",
    "--systems",
    "4",
    "--seed",
    "4",
    "--family",
    "linear",
    "--horizon",
    "5",
];

#[test]
fn shards_with_boundaries_merge_into_the_unsharded_report_and_plot() {
    let dir = scratch_dir("boundary-merge");
    let with = |extra: &[&str]| {
        let mut args = RUN.to_vec();
        args.extend(["--boundary", "--json", "--jobs", "1"]);
        args.extend(extra);
        args.iter().map(|s| s.to_string()).collect::<Vec<_>>()
    };
    for i in 0..2 {
        let shard = format!("{i}/2");
        let args = with(&["--shard", &shard]);
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let out = etic(&dir, &args);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        std::fs::write(dir.join(format!("shard-{i}.json")), &out.stdout).unwrap();
    }
    let args = with(&[]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let whole = without_timing(ok_json(&etic(&dir, &args)));
    let merged = etic(
        &dir,
        &[
            "campaign",
            "merge",
            "shard-0.json",
            "shard-1.json",
            "--json",
            "--plot",
            "m.svg",
        ],
    );
    assert_eq!(without_timing(ok_json(&merged)), whole);

    let rows = whole["rows"].as_array().unwrap();
    let measured: Vec<&Value> = rows.iter().filter(|r| !r["boundary"].is_null()).collect();
    assert!(measured.len() >= 4, "{whole}");
    for row in &measured {
        assert_eq!(row["status"], "checked");
        assert_eq!(row["verdicts"]["stability"], "decays", "{row}");
        // Below 1 would be a loop not converging at a delay the theorem admits: a finding.
        assert!(number(&row["boundary"]["ratio"]) >= 1.0, "{row}");
    }
    let paper = whole["paper_example"].as_array().unwrap();
    assert_eq!(paper.len(), 3, "{whole}");
    for p in paper {
        assert!(number(&p["boundary"]["ratio"]) > 1.0, "{p}");
    }

    let svg = std::fs::read_to_string(dir.join("m.svg")).unwrap();
    assert!(resvg::usvg::Tree::from_str(&svg, &resvg::usvg::Options::default()).is_ok());
    let bars = svg.matches(r#"class="bar""#).count() + svg.matches(r#"class="censored""#).count();
    assert!(bars >= 3, "{svg}");
    assert!(
        svg.contains(">tau_max<") && svg.contains(">paper "),
        "{svg}"
    );
    // Each trigger and family a panel: three triggers, one family.
    assert_eq!(svg.matches("<g transform=").count(), 3);
    let png = etic(
        &dir,
        &[
            "campaign",
            "merge",
            "shard-0.json",
            "shard-1.json",
            "--plot",
            "m.png",
        ],
    );
    assert_eq!(
        png.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&png.stderr)
    );
    let text = String::from_utf8(png.stdout).unwrap();
    assert!(text.contains("  boundary/tau_max etm1: median "), "{text}");
    assert!(
        text.contains("  the paper's example, etm1: boundary "),
        "{text}"
    );
    assert!(text.contains("figure: m.png"), "{text}");
    let bytes = std::fs::read(dir.join("m.png")).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_figure_of_shards_without_boundaries_is_refused_in_one_line() {
    let dir = scratch_dir("boundary-refused");
    for i in 0..2 {
        let shard = format!("{i}/2");
        let args = [
            "campaign",
            "--systems",
            "2",
            "--seed",
            "4",
            "--family",
            "linear",
            "--horizon",
            "3",
            "--trigger",
            "etm1",
            "--json",
            "--shard",
            &shard,
        ];
        let out = etic(&dir, &args);
        std::fs::write(dir.join(format!("s-{i}.json")), &out.stdout).unwrap();
    }
    let out = etic(
        &dir,
        &[
            "campaign", "merge", "s-0.json", "s-1.json", "--plot", "x.svg",
        ],
    );
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("--boundary"), "{stderr}");
    assert!(!dir.join("x.svg").exists());
    let bad = etic(&dir, &["campaign", "--systems", "1", "--plot", "x.txt"]);
    assert_eq!(bad.status.code(), Some(2));
    assert_eq!(String::from_utf8_lossy(&bad.stderr).lines().count(), 1);
    std::fs::remove_dir_all(&dir).unwrap();
}

// The paper's example, measured by the campaign (ETM1, horizon 10: each delay run over 80 model
// s), and its bracket checked by `etic simulate` at the same exact delays: the documented rule
// (the fit decays and the peak fell at least halfway, in log, to what the rate says) holds at
// the lower end and fails at the upper one.
#[test]
fn the_paper_examples_bracket_is_what_etic_simulate_finds_at_its_ends() {
    let dir = scratch_dir("boundary-paper");
    let args = [
        "campaign",
        "--systems",
        "1",
        "--seed",
        "4",
        "--family",
        "linear",
        "--trigger",
        "etm1",
        "--horizon",
        "10",
        "--boundary",
        "--json",
    ];
    let report = json_of(&etic(&dir, &args));
    let paper = &report["paper_example"][0];
    assert_eq!(paper["trigger"], "etm1", "{report}");
    let b = &paper["boundary"];
    assert_eq!(b["censored"], false, "{b}");
    let converges = |tau: f64| {
        let tau = format!("{tau:?}");
        let out = etic(
            &dir,
            &["simulate", "--tau", &tau, "--horizon", "80", "--json"],
        );
        let r = json_of(&out);
        let decay = &r["decay"];
        let fall = (number(&decay["rate"]) * 40.0).exp();
        let peaks = &r["half_peaks"];
        decay["verdict"] == "decays" && number(&peaks[1]) <= number(&peaks[0]) * fall.sqrt()
    };
    assert!(converges(number(&b["lower"])), "{b}");
    assert!(!converges(number(&b["tau"])), "{b}");
    assert!(number(&b["ratio"]) > 1.0, "{b}");
    std::fs::remove_dir_all(&dir).unwrap();
}

// The ratio's check has teeth: with L1 halved by the test hook, tau_max is too large, and seed
// 1's system 1 (the planted bug's first counterexample) stops converging below it; the report
// says so in capitals rather than hiding it.
#[test]
fn a_planted_bug_puts_a_boundary_below_tau_max_and_the_report_says_so() {
    let dir = scratch_dir("boundary-planted");
    let out = Command::new(env!("CARGO_BIN_EXE_etic"))
        .current_dir(&dir)
        .args([
            "campaign",
            "--systems",
            "2",
            "--seed",
            "1",
            "--shard",
            "1/2",
            "--family",
            "linear",
            "--trigger",
            "etm1",
            "--horizon",
            "10",
            "--out",
            "planted",
            "--boundary",
        ])
        .env("ETIC_TEST_HOOK_CAMPAIGN_WEAKEN_L1", "0.5")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1), "a certificate counterexample");
    let text = String::from_utf8(out.stdout).unwrap();
    assert!(
        text.contains("  boundary/tau_max etm1: median 0.")
            && text.contains("1 BELOW 1 (not converging at a delay the theorem admits)"),
        "{text}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

//! The trigger's drift check in the real loop: a plant of the user's own (`--plant-cmd`) that
//! runs the system the spec declares passes it, one that runs another `f` is named and the run
//! exits 1, whether the spec declares formulas or a built-in model.

use super::assert_exit_is_the_verdict;
use super::{etic_run, json, python, role_bin, shm_leftovers, unique_id, wait_with_timeout};
use serde_json::Value;
use std::time::Duration;

fn repo(path: &str) -> String {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(path)
        .display()
        .to_string()
}

/// The command of the Python plant of the paper's example with `B[0][0] = b11` (the paper's is
/// 1.25; etic/tests/support/paper_plant_with.py).
fn python_plant_with(b11: &str) -> String {
    let quoted = |p: String| format!("'{}'", p.replace('\'', "'\\''"));
    format!(
        "{} {} {b11}",
        quoted(python().display().to_string()),
        quoted(repo("etic/tests/support/paper_plant_with.py"))
    )
}

/// `etic run --run-id ID --plant-cmd COMMAND` with `flags` at speed 2 over 3 model seconds
/// (1.5 s of wall time, about 600 samples), once it has ended.
fn run(id: &str, command: &str, flags: &[&str]) -> std::process::Output {
    let mut args = vec![
        "--run-id",
        id,
        "--plant-cmd",
        command,
        "--speed",
        "2",
        "--horizon",
        "3",
    ];
    args.extend_from_slice(flags);
    let out = wait_with_timeout(etic_run(&args), Duration::from_secs(90));
    assert!(shm_leftovers(id).is_empty(), "{:?}", shm_leftovers(id));
    out
}

/// A run whose plant followed its declaration: no drift, most intervals checked; the exit code
/// is otherwise the timing verdict's (a loaded machine may make an impulse late).
fn assert_follows(out: &std::process::Output) -> Value {
    let stderr = String::from_utf8_lossy(&out.stderr);
    let r = json(out);
    let drift = &r["plant_drift"];
    assert_eq!(drift["first"], Value::Null, "{drift}");
    let checked = drift["checked"].as_u64().unwrap();
    assert!(checked >= 300, "{drift}");
    // Off alone now and then, where a fixed-step plant steps across sat's kink (which the state
    // reaches only when impulses come late on a loaded machine), never in a run.
    assert!(
        drift["drifting"].as_u64().unwrap() * 10 < checked,
        "{drift}"
    );
    assert_eq!(r["verdict"]["follows_declared_f"], true);
    // 1 only for the timing verdict's parts (late impulses, the envelope), not this test's;
    // whichever, the report accounts for it.
    assert!(out.status.code() != Some(3), "{:?}: {stderr}", out.status);
    assert_exit_is_the_verdict(out.status.code(), &r);
    r
}

#[test]
fn a_python_plant_that_runs_the_declared_formulas_passes_the_drift_check() {
    let id = unique_id("drifteq");
    let scenario = repo("examples/paper-formula.toml");
    let out = run(
        &id,
        &python_plant_with("1.25"),
        &["--scenario", &scenario, "--json"],
    );
    let r = assert_follows(&out);
    assert_eq!(r["detection"], "hermite");
    eprintln!("python plant, formulas: {}", r["plant_drift"]);
}

#[test]
fn etics_own_plant_run_as_a_plant_command_passes_the_drift_check() {
    let id = unique_id("driftown");
    let scenario = repo("examples/paper-formula.toml");
    let command = format!(
        "{} --spec \"${{ETIC_WIRE%/wire.json}}/run.toml\" --json",
        role_bin("plant").display()
    );
    let out = run(&id, &command, &["--scenario", &scenario, "--json"]);
    let r = assert_follows(&out);
    assert_eq!(r["detection"], "dense");
    eprintln!("etic's plant, formulas: {}", r["plant_drift"]);
}

#[test]
fn a_plant_that_runs_another_f_than_its_declared_formulas_is_named_and_exits_1() {
    let id = unique_id("driftne");
    let scenario = repo("examples/paper-formula.toml");
    let out = run(
        &id,
        &python_plant_with("1.35"),
        &["--scenario", &scenario, "--json"],
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    let r = json(&out);
    assert_eq!(r["verdict"]["follows_declared_f"], false);
    assert_eq!(r["verdict"]["guarantee_held"], false);
    let first = &r["plant_drift"]["first"];
    // Named at its first interval of flow: 5 ms in, with x1, whose flow the changed entry of B
    // drives, among the components.
    let t = first["t"].as_f64().unwrap();
    assert!(t > 0.0 && t <= 0.005 + 1e-12, "{first}");
    assert!(
        first["components"].as_array().unwrap().contains(&1.into()),
        "{first}"
    );
    let (deviation, tolerance) = (
        first["deviation"].as_f64().unwrap(),
        first["tolerance"].as_f64().unwrap(),
    );
    // The change of 0.1 moves x1 by about 0.1 * 0.1 * 0.005 = 5e-5 per step, against a
    // tolerance of 100 (rtol |x| + atol) = 2.4e-9.
    assert!(deviation > 1e3 * tolerance, "{first}");
    let drift = &r["plant_drift"];
    assert!(
        drift["drifting"].as_u64().unwrap() * 2 > drift["checked"].as_u64().unwrap(),
        "every interval drifts: {drift}"
    );
}

#[test]
fn a_plant_claiming_the_built_in_paper_model_that_runs_another_f_is_named() {
    let id = unique_id("driftpap");
    let out = run(&id, &python_plant_with("1.35"), &[]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = text
        .lines()
        .find(|l| {
            l.contains(
                "the plant drifts from its declared f at t = 0.005: |predicted - received| = ",
            )
        })
        .unwrap_or_else(|| panic!("{text}"));
    assert!(
        line.contains("the certificate does not apply to it")
            && line.contains(" intervals drifted)"),
        "{line}"
    );
    assert!(text.contains("verdict: guarantee NOT held"), "{text}");
}

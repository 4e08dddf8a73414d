//! Bad flags of `etic-bench`: refused before any work, in one line naming the value, exit 2.

use std::process::Command;

/// Runs `etic-bench` with `args` and asserts the refusal convention: exit 2, one line on stderr
/// containing every one of `expected`, nothing on stdout; returns the line.
fn assert_refused(args: &[&str], expected: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_etic-bench"))
        .args(args)
        .output()
        .expect("etic-bench runs");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(
        out.stdout.is_empty(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    for e in expected {
        assert!(stderr.contains(e), "{args:?}: {e:?} not in {stderr}");
    }
    stderr
}

// sim-speed holds its flags to `etic simulate`'s checks: a horizon where V underflows (and the
// loop would stop at the event cap), an rtol out of range, SciPy's flags alike.
#[test]
fn sim_speed_refuses_what_simulate_refuses() {
    assert_refused(
        &["sim-speed", "--horizon", "1e308"],
        &["--horizon 1e308:", "expected at most"],
    );
    assert_refused(&["sim-speed", "--horizon", "100000"], &["--horizon 100000"]);
    assert_refused(&["sim-speed", "--rtol", "5"], &["--rtol 5"]);
    assert_refused(
        &["sim-speed", "--no-scipy", "--scipy-rtol", "5"],
        &["SciPy", "--rtol 5"],
    );
}

// A negative value is named as such, in one line, not taken for a flag by clap.
#[test]
fn negative_values_are_named() {
    assert_refused(&["loop", "--speeds", "-1"], &["--speeds", "\"-1\""]);
    assert_refused(&["jitter", "--speeds", "-1,10"], &["--speeds", "-1,10"]);
    assert_refused(&["observers", "--speeds", "-10"], &["--speeds", "-10"]);
    assert_refused(&["results", "--speeds", "-1"], &["--speeds", "-1"]);
    assert_refused(&["jitter", "--seconds", "-1"], &["--seconds", "-1"]);
    assert_refused(&["sim-speed", "--repeat", "-1"], &["--repeat", "-1"]);
    assert_refused(
        &["loop", "--probe-seconds", "-1"],
        &["--probe-seconds", "-1"],
    );
}

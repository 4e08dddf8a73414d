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

// The campaign's throughput bench checks its flags as `etic campaign` does, before any work.
#[test]
fn campaign_refuses_bad_flags_before_any_work() {
    assert_refused(
        &["campaign", "--dims", "9"],
        &["--dims 9: expected D or LO-HI"],
    );
    assert_refused(
        &["campaign", "--family", "formula", "--dims", "5-8"],
        &["--dims 5-8", "formula family"],
    );
    assert_refused(&["campaign", "--systems", "0"], &["--systems must be"]);
    assert_refused(&["campaign", "--trigger", "tt"], &["--trigger \"tt\""]);
    assert_refused(&["campaign", "--jobs", "0"], &["--jobs must be at least 1"]);
    assert_refused(&["campaign", "--horizon", "-1"], &["--horizon", "-1"]);
    assert_refused(
        &["campaign", "--certify-budget", "0"],
        &["--certify-budget"],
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

// A build to compare with must be there: refused before any run starts.
#[test]
fn a_missing_build_to_compare_with_is_refused() {
    let dir = std::env::temp_dir().join(format!("etic-no-build-{}", std::process::id()));
    let shown = dir.display().to_string();
    assert_refused(
        &["loop", "--speeds", "10", "--compare", &shown],
        &["--compare", &shown, "no etic-bench there"],
    );
}

/// `etic-bench args` with stdout `stdout`.
fn bench_with_stdout(args: &[&str], stdout: std::process::Stdio) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_etic-bench"))
        .args(args)
        .stdout(stdout)
        .stderr(std::process::Stdio::piped())
        .output()
        .expect("etic-bench runs")
}

// etic's one stdout policy: a full stdout is one line and exit 3 (was println!'s panic, exit
// 101 with a backtrace), one opened read-only exit 2 (was exit 0, the figures dropped), a reader
// gone a quiet exit 0 with the verdict (was death by SIGPIPE).
#[test]
fn stdout_fails_as_in_etic() {
    let args = [
        "sim-speed",
        "--no-scipy",
        "--horizon",
        "1",
        "--repeat",
        "1",
        "--json",
    ];
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = bench_with_stdout(&args, full.into());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.ends_with(
            "etic-bench: writing the report to stdout: No space left on device (os error 28)\n"
        ),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    let read_only = std::fs::File::open("/dev/null").unwrap();
    let out = bench_with_stdout(&args, read_only.into());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("stdout is not open for writing"),
        "{stderr}"
    );
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = bench_with_stdout(&args, writer.into());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    assert!(stderr.is_empty(), "{stderr}");
}

//! The certificate never lies and bad input fails before the run: every value that can be
//! checked up front is refused with one line and exit 2, the constants are never clamped into
//! a verdict, and the reports survive a reader that goes away.

use super::{etic, json_of, scratch_dir};
use std::io::Read as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Runs etic, killing it (and failing) if it is not done within `limit`: a refusal must come at
/// once, not after a run, a blocked read or a memory blow-up.
fn etic_within(args: &[&str], limit: Duration) -> std::process::Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the etic binary runs");
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "{args:?} still running after {limit:?}; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.wait_with_output().unwrap()
}

/// Asserts the refusal convention: exit 2, one line on stderr starting `etic: ` and containing
/// every one of `expected`, nothing on stdout.
fn assert_refused(args: &[&str], expected: &[&str]) -> String {
    let out = etic_within(args, Duration::from_secs(20));
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert!(out.stdout.is_empty(), "{args:?} printed on stdout");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    assert!(stderr.starts_with("etic: "), "{args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    for e in expected {
        assert!(stderr.contains(e), "{args:?}: {e:?} not in {stderr}");
    }
    stderr
}

fn write_scenario(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

// A plant with a huge entry: its norm is computed (scaled), never NaN clamped to 0, so no
// certificate is issued; a plant whose norm exceeds f64 is refused at the matrix, exit 2.
#[test]
fn an_exploding_plant_gets_no_certificate() {
    let dir = scratch_dir("valid-explode");
    let huge = write_scenario(
        &dir,
        "huge.toml",
        "[plant]\nmodel = \"linear\"\na = [[1e155, 0.0], [0.0, -1.0]]\nc = [[-1.0, 0.0], [0.0, -1.0]]\n\
         [simulation]\nx0 = [0.1, 0.1]\n",
    );
    let out = etic(&["bounds", "--scenario", &huge, "--json"]);
    assert_eq!(out.status.code(), Some(1), "{:?}", out);
    let r = json_of(&out);
    let l1 = r["bounds"]["L1"].as_f64().unwrap();
    assert!((l1 / 1e155 - 1.0).abs() < 1e-12, "L1 = {l1}");
    assert_eq!(r["bounds"]["admissible"], false);
    // tau_max is where rho(tau) = L2 + ~tau L1 reaches 1: about 1e-155, found, not 0.
    let tau_max = r["bounds"]["tau_max"].as_f64().unwrap();
    assert!(tau_max > 0.0 && tau_max < 1e-150, "tau_max = {tau_max}");

    let max = write_scenario(
        &dir,
        "max.toml",
        "[plant]\nmodel = \"linear\"\na = [[1.7e308, 1.7e308], [1.7e308, 1.7e308]]\n\
         saturation = true\nc = [[-1.0, 0.0], [0.0, -1.0]]\n[simulation]\nx0 = [0.1, 0.1]\n",
    );
    for command in ["bounds", "simulate"] {
        assert_refused(
            &[command, "--scenario", &max],
            &[
                "max.toml:3:5: a: its spectral norm is not finite",
                "1.7e308",
            ],
        );
    }
    let sum = write_scenario(
        &dir,
        "sum.toml",
        "[plant]\nmodel = \"linear\"\na = [[1.7e308]]\nb = [[1.7e308]]\nc = [[-1.0]]\n\
         [simulation]\nx0 = [0.1]\n",
    );
    assert_refused(
        &["bounds", "--scenario", &sum],
        &["sum.toml:3:5: a + b: it has a non-finite entry (inf)"],
    );
    let cubic = write_scenario(
        &dir,
        "cubic.toml",
        "[plant]\nmodel = \"cubic\"\nradius = 1e200\n[simulation]\nx0 = [0.1]\n",
    );
    assert_refused(
        &["bounds", "--scenario", &cubic],
        &["cubic.toml:3:10: radius: ", "R^2"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

// The equilibrium is stable, and with tau = 0 a ratio equal to its bound within rounding holds.
#[test]
fn no_false_alarm_at_the_equilibrium_or_with_zero_delay() {
    let out = etic(&["simulate", "--x0", "0,0,0", "--json"]);
    let r = json_of(&out);
    assert_eq!(r["verdict"]["stable"], true, "{}", r["verdict"]);
    assert_eq!(out.status.code(), Some(0), "{}", r["verdict"]);
    assert_eq!(r["final_norm"], 0.0);

    let out = etic(&["simulate", "--tau", "0", "--json"]);
    let r = json_of(&out);
    assert_eq!(r["verdict"]["envelope_ok"], true, "{}", r["envelope"]);
    assert_eq!(out.status.code(), Some(0), "{}", r["verdict"]);
    let out = etic(&["simulate", "--tau", "0"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(!text.contains("VIOLATED"), "{text}");
}

// Values that cannot serve a run are refused before it, naming the value and the range.
#[test]
fn values_a_run_cannot_serve_are_refused_before_it() {
    assert_refused(
        &["simulate", "--rtol", "1"],
        &["--rtol 1: expected", "0.1]"],
    );
    assert_refused(&["simulate", "--rtol", "1e-20"], &["--rtol 1e-20"]);
    assert_refused(
        &["simulate", "--horizon", "1e6"],
        &[
            "--horizon 1000000: expected at most 3.211",
            "threshold line",
        ],
    );
    assert_refused(
        &["simulate", "--trigger", "tt", "--period", "1e-9"],
        &["the time-triggered period 1e-9 over horizon 10 schedules 1e10 impulses; at most 1e6"],
    );
    assert_refused(
        &["simulate", "--trigger", "etm2", "--delta", "1e-12"],
        &["--delta 1e-12: the sampling period 1e-12", "at most 1e9"],
    );
    // The real loop's limits are checked before any process starts: these come back at once.
    let id = format!("tvalid{}", std::process::id());
    for (args, expected) in [
        // (a slow threshold line, so that the horizon itself is not refused first)
        (
            vec!["run", "--b", "1e-12", "--horizon", "1e12"],
            "--speed 1: the horizon 1e12 at speed 1 lasts 1.000e12 s of wall time",
        ),
        (
            vec!["run", "--horizon", "1e12"],
            "--horizon 1e12: expected at most",
        ),
        (
            vec!["run", "--speed", "1e-12"],
            "lasts 1.000e13 s of wall time",
        ),
        (
            vec!["run", "--speed", "1e9"],
            "--speed 1000000000: expected a speed in (0, 1e4]",
        ),
        (
            vec!["run", "--sample-interval", "1e-12"],
            "--sample-interval 1e-12: expected at least 1e-6 model s",
        ),
        (
            vec!["run", "--sample-interval", "10"],
            "--sample-interval 10: expected at most",
        ),
        (
            vec!["run", "--fault", "impulse:delay=1e6"],
            "no message on the impulse channel",
        ),
    ] {
        let mut all = args.clone();
        all.extend(["--run-id", &id, "--quiet"]);
        assert_refused(&all, &[expected]);
    }
    assert!(
        !std::fs::read_dir("/dev/shm")
            .unwrap()
            .filter_map(|e| e.ok())
            .any(|e| e.file_name().to_string_lossy().contains(&id)),
        "a refused run left shared memory"
    );
}

// The longest horizon accepted runs to its end with the guarantee held: the decayed absolute
// tolerance has a floor and V of the decayed state is still computable (a 1e6 horizon once
// failed at t = 7454 when atol reached 0, and V read 0 near t = 6889).
#[test]
fn the_longest_horizon_accepted_keeps_its_guarantee() {
    let out = etic(&["simulate", "--horizon", "3211", "--json"]);
    let r = json_of(&out);
    assert_eq!(r["stop"]["kind"], "horizon", "{}", r["stop"]);
    assert_eq!(r["verdict"]["guarantee_held"], true, "{}", r["verdict"]);
    assert_eq!(out.status.code(), Some(0));
}

// A delay fault that holds impulses past the horizon: the real loop ends at its horizon and
// reports the lost impulses (exit 1, as `simulate` does), instead of waiting for their release.
#[test]
fn impulses_held_past_the_horizon_do_not_hang_the_real_loop() {
    let id = format!("tvalidj{}", std::process::id());
    let args = [
        "--speed",
        "10",
        "--fault",
        "impulse:jitter=1e3,seed=3",
        "--quiet",
    ];
    let sim = etic(&["simulate", args[2], args[3], "--quiet"]);
    assert_eq!(sim.status.code(), Some(1));
    let mut all = vec!["run", "--run-id", &id];
    all.extend(args);
    let out = etic_within(&all, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
}

// Output paths that cannot be written are refused before the run, and nothing is created.
#[test]
fn unwritable_output_paths_are_refused_before_the_run() {
    let dir = scratch_dir("valid-paths");
    let id = format!("tvalidp{}", std::process::id());
    let missing = dir.join("no-such-dir").join("r.json");
    let missing = missing.to_str().unwrap();
    let a_dir = dir.join("d.json");
    std::fs::create_dir(&a_dir).unwrap();
    let a_file = dir.join("file");
    std::fs::write(&a_file, "x").unwrap();
    let a_file = a_file.to_str().unwrap();
    let under_file = format!("{a_file}/r.json");
    let read_only = "/proc/r.json";
    for (flag, path, expected) in [
        ("--report", missing, "directory"),
        ("--report", a_dir.to_str().unwrap(), "is a directory"),
        ("--report", under_file.as_str(), "directory"),
        ("--report", read_only, "directory /proc is not writable"),
        ("--histograms", a_file, "exists and is not a directory"),
        (
            "--histograms",
            "/proc/etic-hist",
            "directory /proc is not writable",
        ),
    ] {
        assert_refused(
            &["run", "--run-id", &id, "--quiet", flag, path],
            &[&format!("{flag} {path}: {expected}")],
        );
    }
    assert!(!Path::new(missing).exists());
    let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
    assert_eq!(left.len(), 2, "{left:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

// What a run may schedule or read is capped before it starts: no memory blow-up, no blocked
// read, no four-megabyte error line.
#[test]
fn unbounded_inputs_are_refused_at_once() {
    assert_refused(
        &["bounds", "--scenario", "/dev/zero"],
        &["--scenario /dev/zero: is not a regular file (it is a character device)"],
    );
    let dir = scratch_dir("valid-unbounded");
    let fifo = dir.join("fifo.toml");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    assert_refused(
        &["bounds", "--scenario", fifo.to_str().unwrap()],
        &["is not a regular file (it is a FIFO)"],
    );
    let big = dir.join("big.toml");
    std::fs::write(&big, vec![b'#'; (1 << 20) + 1]).unwrap();
    assert_refused(
        &["bounds", "--scenario", big.to_str().unwrap()],
        &["is 1048577 bytes, more than the 1048576 bytes"],
    );
    // As long as one argument may be (128 KiB), and in a file as long as a scenario may be.
    let x0 = vec!["1"; 60_000].join(",");
    let stderr = assert_refused(
        &["simulate", "--x0", &x0],
        &["--x0 must have 3 components", "got 60000", "(119999 bytes)"],
    );
    assert!(stderr.len() < 300, "{} bytes: {stderr}", stderr.len());
    let long = dir.join("long.toml");
    let entries = vec!["1.0"; 250_000].join(",");
    std::fs::write(&long, format!("[simulation]\nx0 = [{entries}]\n")).unwrap();
    let stderr = assert_refused(
        &["simulate", "--scenario", long.to_str().unwrap()],
        &["long.toml:2:6: x0 must have 3 components", "got 250000"],
    );
    assert!(stderr.len() < 400, "{} bytes: {stderr}", stderr.len());
    let spec = format!("impulse:delay={}", "9".repeat(100_000));
    let stderr = assert_refused(&["simulate", "--fault", &spec], &["--fault"]);
    assert!(stderr.len() < 400, "{} bytes: {stderr}", stderr.len());
    let kill = format!("{}@1", "x".repeat(100_000));
    let stderr = assert_refused(&["run", "--kill", &kill, "--quiet"], &["(100002 bytes)"]);
    assert!(stderr.len() < 400, "{} bytes: {stderr}", stderr.len());
    assert_refused(
        &["run", "--pause", "actuator@1:1e300", "--quiet"],
        &["--pause actuator@1:1e300: 1e300 model s is 1e300 s of wall time"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

// A recording is read as a scenario file is: `etic replay /dev/zero` never returned, a FIFO
// blocked, and a record whose length is 2^64-1 panicked inside the mcap crate (exit 101); each is
// refused in one line, exit 2, by `replay` and by `simulate --delays-from`.
#[test]
fn hostile_recordings_are_refused_at_once() {
    let dir = scratch_dir("valid-recordings");
    let fifo = dir.join("fifo.mcap");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: a valid NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    // The magic, then a header record claiming 2^64-1 bytes, then the closing magic.
    let overlong = dir.join("overlong.mcap");
    let mut bytes = b"\x89MCAP0\r\n\x01".to_vec();
    bytes.extend_from_slice(&u64::MAX.to_le_bytes());
    bytes.extend_from_slice(&[0; 16]);
    bytes.extend_from_slice(b"\x89MCAP0\r\n");
    std::fs::write(&overlong, bytes).unwrap();
    let not_mcap = dir.join("big.mcap");
    std::fs::write(&not_mcap, b"not a recording").unwrap();
    std::fs::File::options()
        .write(true)
        .open(&not_mcap)
        .unwrap()
        .set_len(3 << 30)
        .unwrap();
    for (file, expected) in [
        ("/dev/zero", "not a regular file (it is a character device)"),
        (fifo.to_str().unwrap(), "not a regular file (it is a FIFO)"),
        (
            overlong.to_str().unwrap(),
            "the record at byte 8 (opcode 0x01) claims 18446744073709551615 bytes",
        ),
        (not_mcap.to_str().unwrap(), "not an MCAP file"),
    ] {
        assert_refused(&["replay", file], &[file, expected]);
        assert_refused(&["simulate", "--delays-from", file], &[file, expected]);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `etic args` with its stdout set by `stdout` (`None`: closed before it starts).
fn etic_with_stdout(args: &[&str], stdout: Option<std::fs::File>) -> std::process::Output {
    let mut command = Command::new(env!("CARGO_BIN_EXE_etic"));
    command.args(args).stderr(Stdio::piped());
    match stdout {
        Some(file) => {
            command.stdout(file);
        }
        None => {
            use std::os::unix::process::CommandExt;
            // SAFETY: close is async-signal-safe; fd 1 of the child only.
            unsafe {
                command.pre_exec(|| {
                    libc::close(1);
                    Ok(())
                });
            }
        }
    }
    command.output().unwrap()
}

// One policy for stdout in every command: a stdout opened read-only is the user's doing (one
// line, exit 2, was exit 0 with the report dropped); a stdout closed before the start (`>&-`)
// is /dev/null to Rust's runtime, so the report is discarded and the verdict stands; a full one
// is one line, exit 3.
#[test]
fn a_stdout_not_open_for_writing_is_one_line_and_exit_2() {
    for args in [
        &["bounds"][..],
        &["simulate", "--json", "--horizon", "1"],
        &["scenario", "show"],
    ] {
        let read_only = std::fs::File::open("/dev/null").unwrap();
        let out = etic_with_stdout(args, Some(read_only));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(
            stderr.starts_with("etic: stdout is not open for writing"),
            "{stderr}"
        );
        let closed = etic_with_stdout(args, None);
        let stderr = String::from_utf8_lossy(&closed.stderr);
        assert_eq!(closed.status.code(), Some(0), "{args:?}: {stderr}");
        assert!(stderr.is_empty(), "{args:?}: {stderr}");
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let out = etic_with_stdout(args, Some(full));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(3), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
    }
}

// A reader that goes away ends the command quietly with its verdict; a full disk is one line,
// exit 3.
#[test]
fn a_closed_pipe_ends_quietly_and_a_full_stdout_is_one_line() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["simulate", "--json", "--horizon", "200", "--quiet"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Read a few bytes, as `head -c 10` does, then close the pipe.
    let mut stdout = child.stdout.take().unwrap();
    let mut first = [0u8; 10];
    stdout.read_exact(&mut first).unwrap();
    drop(stdout);
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.is_empty(), "{stderr}");
    assert_eq!(out.status.code(), Some(0), "{stderr}");

    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["bounds"])
        .stdout(full)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("etic: writing the report to stdout: "),
        "{stderr}"
    );
}

// A negative value is named as such, in one line, not taken by clap for a flag of its own.
#[test]
fn negative_values_are_named() {
    assert_refused(
        &["watch", "some-run", "--interval", "-1"],
        &["--interval -1"],
    );
    assert_refused(&["watch", "some-run", "--window", "-5"], &["--window -5"]);
    assert_refused(
        &["simulate", "--sample-interval", "-1"],
        &["--sample-interval", "-1"],
    );
}

// An initial state whose V = ||x0|| overflows f64 is refused before any run (simulate exited 1
// after a run at V = inf, run exited 3), naming the value.
#[test]
fn an_initial_state_of_infinite_norm_is_refused() {
    let expected = ["--x0 1e200,0,0", "V(x0)", "inf", "below 1.3e154"];
    assert_refused(&["simulate", "--x0", "1e200,0,0"], &expected);
    assert_refused(&["run", "--x0", "1e200,0,0", "--quiet"], &expected);
    assert_refused(&["bounds", "--x0", "1e200,0,0"], &expected);
    // In a file, at its line.
    let dir = scratch_dir("x0norm");
    let file = write_scenario(&dir, "big.toml", "[simulation]\nx0 = [1e200, 0.0, 0.0]\n");
    assert_refused(&["simulate", "--scenario", &file], &["big.toml:2", "V(x0)"]);
    let _ = std::fs::remove_dir_all(&dir);
}

// The real plant steps with DOPRI5 (its samples carry DOPRI5's dense output): `etic run`
// refuses DOP853 before starting anything, while `etic simulate` runs it; an unknown method is
// named.
#[test]
fn the_real_loop_refuses_dop853_and_simulate_runs_it() {
    assert_refused(
        &["run", "--method", "dop853", "--quiet"],
        &[
            "--method dop853",
            "steps with dopri5",
            "etic simulate --method dop853",
        ],
    );
    let dir = scratch_dir("method");
    let file = write_scenario(&dir, "m.toml", "[simulation]\nmethod = \"dop853\"\n");
    assert_refused(
        &["run", "--scenario", &file, "--quiet"],
        &["--method dop853"],
    );
    assert_refused(
        &[
            "simulate",
            "--scenario",
            &write_scenario(&dir, "x.toml", "[simulation]\nmethod = \"rk4\"\n"),
        ],
        &["x.toml:2", "unknown integration method \"rk4\""],
    );
    let out = etic_within(
        &["simulate", "--method", "dop853", "--json"],
        Duration::from_secs(60),
    );
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["params"]["method"], "dop853");
    assert_eq!(report["impulses"], 13);
    let _ = std::fs::remove_dir_all(&dir);
}

/// The longest run of consecutive digits in `text`.
fn longest_digit_run(text: &str) -> usize {
    text.split(|c: char| !c.is_ascii_digit())
        .map(str::len)
        .max()
        .unwrap_or(0)
}

// Numbers are shown with at most 12 significant digits, in exponent form where they are long:
// `--horizon 1e308` printed 309 digits, L2 of a plant with C = 1e200 201, scenario show a tau
// of 1e-300 as 300 zeros. JSON keeps every value whole.
#[test]
fn numbers_are_shown_short() {
    let refused = assert_refused(&["simulate", "--horizon", "1e308"], &["--horizon 1e308:"]);
    assert!(longest_digit_run(&refused) <= 12, "{refused}");
    let dir = scratch_dir("shortnum");
    let plant = write_scenario(
        &dir,
        "huge-gain.toml",
        "[plant]\nmodel = \"linear\"\na = [[0.5, 1.0], [-1.0, 0.2]]\nb = [[0.0, 0.0], [0.0, 0.0]]\n\
         c = [[1e200, 0.0], [0.0, -0.8]]\n\n[simulation]\nx0 = [0.3, -0.2]\n",
    );
    let bounds = etic(&["bounds", "--scenario", &plant]);
    let text = String::from_utf8_lossy(&bounds.stdout);
    assert!(text.contains("L2 = 1e200"), "{text}");
    assert!(longest_digit_run(&text) <= 12, "{text}");
    let simulated = etic(&["simulate", "--scenario", &plant, "--horizon", "1"]);
    let text = String::from_utf8_lossy(&simulated.stdout);
    assert!(text.contains("rho = 1.0000e200"), "{text}");
    assert!(longest_digit_run(&text) <= 12, "{text}");
    let shown = etic(&[
        "scenario",
        "show",
        "--tau",
        "1e-300",
        "--horizon",
        "123.456789012345678",
    ]);
    let text = String::from_utf8_lossy(&shown.stdout);
    assert_eq!(shown.status.code(), Some(0), "{text}");
    assert!(text.contains("tau = 1e-300\n"), "{text}");
    assert!(longest_digit_run(&text) <= 17, "{text}");
    let json = json_of(&etic(&[
        "scenario",
        "show",
        "--json",
        "--horizon",
        "123.456789012345678",
    ]));
    assert_eq!(json["simulation"]["horizon"], 123.45678901234568);
    let _ = std::fs::remove_dir_all(&dir);
}

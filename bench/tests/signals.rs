//! SIGINT and SIGTERM during a benchmark: the real `etic-bench` (and the `etic bench` wrapper)
//! stops promptly, removes the shared memory and iceoryx2 files it made, and exits 130 or 143.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn bench_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_etic-bench"))
}

/// A prefix no other test, run or user has: the test's pid, a tag and the clock's low bits.
fn unique_prefix(tag: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos();
    format!("t{tag}{}x{nanos:x}", std::process::id())
}

/// Every file under /dev/shm and this user's iceoryx2 root whose name contains `prefix`.
fn files_of(prefix: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let path = e.path();
            if e.file_name().to_string_lossy().contains(prefix) {
                found.push(path.clone());
            }
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                walk(&path, prefix, found);
            }
        }
    }
    let mut found = Vec::new();
    walk(Path::new("/dev/shm"), prefix, &mut found);
    let root = etic_common::ipc::run::iceoryx2_root().expect("a private iceoryx2 root");
    walk(root, prefix, &mut found);
    found
}

/// Pids of the processes whose command line mentions `prefix` (the roles carry `--run-id`).
fn processes_of(prefix: &str) -> Vec<u32> {
    let Ok(entries) = std::fs::read_dir("/proc") else {
        return Vec::new();
    };
    entries
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<u32>().ok())
        .filter(|pid| {
            std::fs::read(format!("/proc/{pid}/cmdline"))
                .is_ok_and(|c| String::from_utf8_lossy(&c).contains(prefix))
        })
        .collect()
}

/// Waits until `ready()` holds, failing (and killing `child`) after `limit`.
fn wait_for(child: &mut Child, limit: Duration, what: &str, ready: impl Fn() -> bool) {
    let start = Instant::now();
    while !ready() {
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the benchmark ended ({status}) before {what}");
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} did not happen within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Sends `signal` and waits for the exit, killing the child after `limit`: (exit code, time).
fn stop_with(child: &mut Child, signal: i32, limit: Duration) -> (Option<i32>, Duration, String) {
    // SAFETY: kill on our own child's pid.
    unsafe {
        libc::kill(child.id() as libc::pid_t, signal);
    }
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                use std::io::Read as _;
                let _ = e.read_to_string(&mut err);
            }
            return (status.code(), start.elapsed(), err);
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("still running {limit:?} after signal {signal}");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn spawn(bin: &Path, args: &[&str]) -> Child {
    Command::new(bin)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The latency bench spinning inside iceoryx2 (its files exist, so it is past set-up), then a
/// signal: it leaves within the deadline, exit 128 + signal, nothing of its prefix left.
fn latency_stops_on(bin: &Path, pre: &[&str], signal: i32, code: i32, tag: &str) {
    let prefix = unique_prefix(tag);
    let mut args: Vec<&str> = pre.to_vec();
    args.extend([
        "latency",
        "--transport",
        "iceoryx2,spin",
        "--round-trips",
        "100000000",
        "--run-id-prefix",
        &prefix,
    ]);
    let mut child = spawn(bin, &args);
    wait_for(
        &mut child,
        Duration::from_secs(60),
        "the bench's iceoryx2 files appearing",
        || !files_of(&prefix).is_empty(),
    );
    // The generous deadline is for a loaded machine; the stop itself is checked every 1024 polls.
    let (got, took, err) = stop_with(&mut child, signal, Duration::from_secs(10));
    assert_eq!(got, Some(code), "exit after {took:?}; stderr: {err}");
    let left = files_of(&prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn sigint_stops_the_latency_bench_clean_with_130() {
    latency_stops_on(&bench_bin(), &[], libc::SIGINT, 130, "li");
}

#[test]
fn sigterm_stops_the_latency_bench_clean_with_143() {
    latency_stops_on(&bench_bin(), &[], libc::SIGTERM, 143, "lt");
}

/// `etic bench` execs the bench: the pid the user holds is the bench itself, so a signal to it
/// can never leave a bench running behind a dead wrapper.
#[test]
fn the_etic_wrapper_is_the_bench_and_a_signal_to_it_stops_the_bench() {
    let etic = bench_bin().with_file_name("etic");
    if !etic.is_file() {
        println!(
            "skipped: {} is not built (run `cargo test --workspace`)",
            etic.display()
        );
        return;
    }
    latency_stops_on(&etic, &["bench"], libc::SIGINT, 130, "w");
}

/// `bench loop` with its three role processes running: SIGINT reaches the launcher, which stops
/// and reaps the roles; nothing of the run is left and the bench exits 130.
#[test]
fn sigint_stops_the_loop_bench_and_its_roles_clean_with_130() {
    let prefix = unique_prefix("lp");
    let mut child = spawn(
        &bench_bin(),
        &[
            "loop",
            "--speeds",
            "1",
            "--impulses",
            "2000",
            "--run-id-prefix",
            &prefix,
        ],
    );
    // Running: the three roles exist and have made the run's files.
    wait_for(
        &mut child,
        Duration::from_secs(60),
        "the three roles running with their iceoryx2 files",
        || processes_of(&format!("{prefix}s0")).len() >= 3 && !files_of(&prefix).is_empty(),
    );
    let (got, took, err) = stop_with(&mut child, libc::SIGINT, Duration::from_secs(20));
    assert_eq!(got, Some(130), "exit after {took:?}; stderr: {err}");
    // The roles are the launcher's children, reaped before it returned: their files went with
    // them (give iceoryx2's last unlinks of a just-dead node no time at all).
    let left = files_of(&prefix);
    assert!(left.is_empty(), "left behind: {left:?}");
    let alive = processes_of(&format!("{prefix}s0"));
    assert!(alive.is_empty(), "roles still running: {alive:?}");
}

// SIGKILL cannot be caught: the bench's nodes are left dead in shared memory, and the next
// bench, of another prefix, removes them (issue 24, item 10: only a run of the same id did). The
// domain's node counter, which iceoryx2 never removes, goes once nothing of it changed for a
// while (the_next_run_of_any_id_removes_what_a_killed_run_left in etic's real_loop waits that
// out).
#[test]
fn the_next_latency_bench_removes_what_a_sigkilled_one_left() {
    let prefix = unique_prefix("lk");
    let args = |prefix: &str, trips: &'static str| {
        [
            "latency",
            "--transport",
            "iceoryx2",
            "--round-trips",
            trips,
            "--run-id-prefix",
            prefix,
        ]
        .map(str::to_string)
    };
    let mut child = Command::new(bench_bin())
        .args(args(&prefix, "100000000"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    wait_for(
        &mut child,
        Duration::from_secs(60),
        "the bench's two nodes connected",
        || {
            files_of(&prefix)
                .iter()
                .any(|f| f.to_string_lossy().ends_with(".connection"))
        },
    );
    child.kill().unwrap();
    child.wait().unwrap();
    // Its dead nodes are there now, unless a bench of another test, in parallel, has already
    // removed them as this test's next bench is to. Ten round trips: the next bench is here to
    // clean up, and a thousand, spinning beside the suite's other spinners on two CPUs, once took
    // minutes.
    let next = Command::new(bench_bin())
        .args(args(&unique_prefix("ln"), "10"))
        .output()
        .unwrap();
    assert_eq!(
        next.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&next.stderr)
    );
    let left: Vec<PathBuf> = files_of(&prefix)
        .into_iter()
        .filter(|f| !f.to_string_lossy().ends_with(".global_mgmt"))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}

/// Stops `child` (SIGSTOP) and continues it at once (SIGCONT): the gap its spinning threads
/// see is the stop's, not the machine's.
fn stop_and_continue(child: &Child) {
    // SAFETY: kill on our own child's pid.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGSTOP);
        libc::kill(child.id() as libc::pid_t, libc::SIGCONT);
    }
}

/// The output of `child` once it exits, failing after `limit`.
fn output_within(child: Child, limit: Duration) -> std::process::Output {
    let pid = child.id();
    let (done, wait) = std::sync::mpsc::channel();
    std::thread::spawn(move || done.send(child.wait_with_output()));
    wait.recv_timeout(limit)
        .unwrap_or_else(|_| {
            // SAFETY: kill on our own child's pid.
            unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
            panic!("still running after {limit:?}")
        })
        .unwrap()
}

// `jitter` stopped and continued while it probes: the stop would read as a stall of the
// machine (1209 % of the time inside stalls was seen), so the probe is named invalid, exit 3.
#[test]
fn a_stopped_jitter_probe_is_named_not_a_figure() {
    let mut child = spawn(
        &bench_bin(),
        &["jitter", "--seconds", "2", "--speeds", "10"],
    );
    let mut stderr = std::io::BufReader::new(child.stderr.take().unwrap());
    let mut first = String::new();
    std::io::BufRead::read_line(&mut stderr, &mut first).unwrap();
    assert!(first.starts_with("spinning on"), "{first}");
    stop_and_continue(&child);
    let out = output_within(child, Duration::from_secs(60));
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut rest).unwrap();
    assert_eq!(out.status.code(), Some(3), "{rest}");
    assert!(rest.contains("stopped (SIGSTOP or Ctrl-Z)"), "{rest}");
    assert!(rest.contains("gives no figure"), "{rest}");
}

// `loop` stopped and continued while a speed runs: its row has no machine figure, and says why.
#[test]
fn a_stopped_loop_bench_names_its_probe_invalid() {
    let prefix = unique_prefix("ls");
    let mut child = Command::new(bench_bin())
        .args([
            "loop",
            "--speeds",
            "10",
            "--impulses",
            "20",
            "--probe-seconds",
            "0.5",
        ])
        .args(["--json", "--run-id-prefix", &prefix])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for(
        &mut child,
        Duration::from_secs(60),
        "the three roles running",
        || processes_of(&format!("{prefix}s0")).len() >= 3,
    );
    stop_and_continue(&child);
    let out = output_within(child, Duration::from_secs(120));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let row = &report["rows"][0];
    assert!(
        row["machine_probe_invalid"]
            .as_str()
            .is_some_and(|w| w.contains("stopped")),
        "{row}"
    );
    assert!(
        row["machine_share_inside_stalls_longer_than_slack"].is_null(),
        "{row}"
    );
    assert!(row["amplification_vs_single_cpu"].is_null(), "{row}");
}

#[test]
fn zero_counts_are_refused_naming_the_value() {
    for (args, value) in [
        (&["latency", "--round-trips", "0"][..], "--round-trips 0"),
        (&["faults", "--seeds", "0"][..], "--seeds 0"),
        (&["sim-speed", "--repeat", "0"][..], "--repeat 0"),
    ] {
        let out = Command::new(bench_bin()).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(value), "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?}");
    }
}

#[test]
fn the_same_cpu_twice_is_refused_for_spinning_transports() {
    let out = Command::new(bench_bin())
        .args(["latency", "--cpu", "1,1"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("--cpu \"1,1\""), "{err}");
}

#[test]
fn zero_rounds_and_a_missing_reference_benchmark_are_refused_in_one_line() {
    for (args, expected) in [
        (
            &["latency", "--rounds", "0"][..],
            "--rounds 0: expected 1 to 1000",
        ),
        (
            &["latency", "--iceoryx2-benchmark", "/nonexistent/benchmark"][..],
            "--iceoryx2-benchmark /nonexistent/benchmark: not an executable file",
        ),
    ] {
        let out = Command::new(bench_bin()).args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(expected), "{args:?}: {err}");
    }
}

// A reader that stops reading (`| head`) ends the benchmark quietly: by SIGPIPE, as any Unix
// filter, never with a panic and a backtrace.
#[test]
fn a_closed_stdout_ends_the_bench_quietly() {
    use std::os::unix::process::ExitStatusExt as _;
    let mut child = Command::new(bench_bin())
        .args([
            "sim-speed",
            "--repeat",
            "3",
            "--horizon",
            "10",
            "--no-scipy",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        out.status.signal() == Some(libc::SIGPIPE) || out.status.code() == Some(0),
        "{:?}: {stderr}",
        out.status
    );
}

//! What the bridge's integration tests share: the binaries, a free port, a deadline on a child,
//! the run's files in /dev/shm, a run across hosts and what every such run must show.

// Each test binary uses its own part of it.
#![allow(dead_code)]

use serde_json::Value;
use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// The `etic-bridge` binary under test.
pub fn bridge() -> Command {
    Command::new(env!("CARGO_BIN_EXE_etic-bridge"))
}

/// A port nobody listens on now (the kernel's choice for an ephemeral bind, released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Runs `etic-bridge ARGS`, which must refuse them as bad input: exit 2, one line on stderr
/// (returned), nothing on stdout, and no source location of a crate in the line.
pub fn refused_in_one_line(args: &[&str]) -> String {
    let child = bridge()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let out = wait_with_timeout(child, Duration::from_secs(30));
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{args:?}: {stderr}");
    assert!(out.stdout.is_empty(), "{args:?}");
    assert!(!stderr.contains(".rs:"), "a source location: {stderr}");
    stderr
}

/// Waits for a child with a deadline; kills it (and fails) if it does not finish. Its stdout
/// and stderr are read as they come (a report of 200 KB would otherwise fill the pipe and block
/// the child until the deadline).
pub fn wait_with_timeout(mut child: Child, limit: Duration) -> Output {
    fn drain(
        pipe: Option<impl std::io::Read + Send + 'static>,
    ) -> std::thread::JoinHandle<Vec<u8>> {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut pipe) = pipe {
                let _ = pipe.read_to_end(&mut bytes);
            }
            bytes
        })
    }
    let (stdout, stderr) = (drain(child.stdout.take()), drain(child.stderr.take()));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "timed out; stderr: {}",
                String::from_utf8_lossy(&stderr.join().unwrap())
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Output {
        status,
        stdout: stdout.join().unwrap(),
        stderr: stderr.join().unwrap(),
    }
}

/// A directory of random name and mode 0700 in the temporary directory (mkdtemp), its name
/// beginning `etic-NAME-`.
pub fn private_dir(name: &str) -> PathBuf {
    let template = std::env::temp_dir().join(format!("etic-{name}-XXXXXX"));
    let mut bytes = std::ffi::CString::new(template.as_os_str().as_encoded_bytes())
        .unwrap()
        .into_bytes_with_nul();
    // SAFETY: a writable, NUL-terminated template that mkdtemp fills in place.
    let made = unsafe { libc::mkdtemp(bytes.as_mut_ptr().cast()) };
    assert!(
        !made.is_null(),
        "mkdtemp: {}",
        std::io::Error::last_os_error()
    );
    bytes.pop();
    PathBuf::from(String::from_utf8(bytes).unwrap())
}

/// A value that lives in a private directory of the test's (mode 0700), removed with it when
/// the value goes: bind it for as long as a process may use it.
pub struct Kept<T> {
    value: T,
    _dir: tempfile::TempDir,
}

impl<T> std::ops::Deref for Kept<T> {
    type Target = T;
    fn deref(&self) -> &T {
        &self.value
    }
}

/// A private directory of the test's, removed when it goes.
fn kept_dir(tag: &str) -> tempfile::TempDir {
    use std::os::unix::fs::PermissionsExt;
    let private = std::fs::Permissions::from_mode(0o700);
    let dir = tempfile::Builder::new()
        .prefix(&format!("etic-{tag}-"))
        .permissions(private.clone())
        .tempdir()
        .unwrap();
    std::fs::set_permissions(dir.path(), private).unwrap();
    dir
}

/// A fresh link secret, made by `etic-bridge secret` in a private directory of its own.
pub fn secret_file(tag: &str) -> Kept<PathBuf> {
    let dir = kept_dir(&format!("{tag}-secret"));
    let path = dir.path().join("link.secret");
    let out = bridge().arg("secret").arg(&path).output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Kept {
        value: path,
        _dir: dir,
    }
}

/// The flags that give a bridge the link secret at `path`.
pub fn secret_flags(path: &std::path::Path) -> Vec<String> {
    vec!["--secret-file".into(), path.display().to_string()]
}

/// A Unix socket's endpoint in a private directory of its own, where only this user reaches it.
pub fn unix_endpoint(tag: &str) -> Kept<String> {
    let dir = kept_dir(&format!("{tag}-link"));
    Kept {
        value: format!(
            "unixsock-stream/{}",
            dir.path().join("bridge.sock").display()
        ),
        _dir: dir,
    }
}

/// The flags that give a bridge a fresh link secret and allow plain TCP: the tests' links on
/// 127.0.0.1 whose protocol is what they test.
pub fn tcp_trust(tag: &str) -> Kept<Vec<String>> {
    let secret = secret_file(tag);
    let mut flags = secret_flags(&secret);
    flags.push("--insecure-tcp".into());
    Kept {
        value: flags,
        _dir: secret._dir,
    }
}

/// `etic-bridge clock-serve` for `run_id` on a free port of 127.0.0.1 over `protocol` (`tcp`
/// or `tls`, with `extra` flags: the link secret's among them), once it says it is up; and its
/// endpoint.
pub fn clock_server(run_id: &str, protocol: &str, extra: &[String]) -> (Child, String) {
    use std::io::BufRead;
    let endpoint = format!("{protocol}/127.0.0.1:{}", free_port());
    let mut server = bridge()
        .args(["clock-serve", "--run-id", run_id, "--listen", &endpoint])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    let mut reader = std::io::BufReader::new(server.stderr.as_mut().unwrap());
    // Past the warning of a plain TCP link.
    while line.is_empty() || line.contains("warning: --insecure-tcp") {
        line.clear();
        reader.read_line(&mut line).unwrap();
    }
    assert!(line.contains("answering the clock probes"), "{line}");
    (server, endpoint)
}

/// A binary of the main workspace (`etic`, `plant`, ...), built in the same target directory as
/// the bridge (CI builds both there; `cargo build --workspace` at the root builds them).
pub fn main_binary(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_BIN_EXE_etic-bridge"))
        .parent()
        .unwrap()
        .to_path_buf();
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: build the main workspace into the same target directory first (cargo \
         build --workspace)",
        path.display()
    );
    path
}

/// Starts `command` with its stdout and stderr piped.
pub fn spawn(mut command: Command) -> Child {
    command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The files of run `run_id` in /dev/shm, every host domain's included.
pub fn shm_files(run_id: &str) -> Vec<String> {
    let prefix = format!("iox2_etic_{run_id}_");
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

/// `etic run --hosts --json --run-id RUN_ID` with `flags`, once it has ended: its output, and
/// its report (stdout being exactly one JSON document).
pub fn run_across_hosts(run_id: &str, flags: &[&str]) -> (Output, Value) {
    let mut args = vec!["run", "--hosts", "--json", "--run-id", run_id];
    args.extend_from_slice(flags);
    let out = wait_with_timeout(spawn(etic(&args)), Duration::from_secs(120));
    let report = report_of(&out);
    (out, report)
}

pub fn etic(args: &[&str]) -> Command {
    let mut c = Command::new(main_binary("etic"));
    c.args(args);
    c
}

/// The run's JSON report and exit code, stdout being exactly one JSON document.
pub fn report_of(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not one JSON document ({e}): {}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// What every run across hosts must show, whatever its timing: the network section with both
/// bridges, a clock exchange that bounds the one machine's zero offset, every impulse classed as
/// its delay and the clock uncertainty say, and nothing left in shared memory.
pub fn check_the_network_and_the_classes(report: &Value, run_id: &str) {
    let network = &report["network"];
    assert_eq!(network["transport"], "zenoh", "{network}");
    // A Unix socket in the run's private directory, or plain TCP on 127.0.0.1 when asked for.
    let endpoint = network["endpoint"].as_str().unwrap();
    assert!(
        endpoint.starts_with("unixsock-stream//") && endpoint.ends_with("/bridge.sock")
            || endpoint.starts_with("tcp/127.0.0.1:"),
        "{network}"
    );
    let bridges = network["bridges"].as_array().unwrap();
    let names: Vec<&str> = bridges
        .iter()
        .map(|b| b["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["bridge.plant", "bridge.control"]);
    for b in bridges {
        assert_eq!(b["exit_code"], 0, "{b}");
    }
    // One machine, one clock: the offset measured bounds zero, to well under a millisecond.
    let clock = &network["clock"];
    let (offset, uncertainty) = (
        clock["offset_ns"].as_f64().unwrap(),
        clock["uncertainty_ns"].as_f64().unwrap(),
    );
    assert!(offset.abs() <= uncertainty, "{clock}");
    assert!(uncertainty < 1e6, "{clock}");
    assert!(clock["round_trips"].as_u64().unwrap() >= 100, "{clock}");
    // Every message of a channel that crosses, the sending host's bridge sent and the other
    // carried in; the channels between roles of one host stay off the network.
    let split = network["split"].as_str().unwrap();
    let crossing: &[&str] = match split {
        "plant" => &["states", "impulses"],
        "plant-actuator" => &["states", "snapshots"],
        "plant-trigger" => &["snapshots", "impulses"],
        other => panic!("split {other}"),
    };
    for channel in ["states", "snapshots", "impulses"] {
        let hop = format!("{}_hop_ns", channel.trim_end_matches('s'));
        if crossing.contains(&channel) {
            assert_eq!(network[channel][0], network[channel][1], "{network}");
            assert!(network[channel][0].as_u64().unwrap() > 1, "{network}");
            assert!(network[&hop]["count"].as_u64().unwrap() > 0, "{network}");
        } else {
            assert_eq!(
                network[channel],
                serde_json::json!([null, null]),
                "{network}"
            );
            assert_eq!(network[&hop], Value::Null, "{network}");
        }
    }
    if crossing.contains(&"states") {
        assert!(network["states"][0].as_u64().unwrap() > 100, "{network}");
    }
    // The offset measured again about every second of the run, each measurement consistent
    // with the ones before.
    assert_eq!(clock["inconsistent"], 0, "{clock}");
    // The link stayed up from the first message to the bridges' leaving.
    assert_eq!(network["link_downs"], serde_json::json!([]), "{network}");
    let verdict = &report["verdict"];
    assert_eq!(verdict["link_downs"], 0, "{verdict}");
    let tau = report["params"]["tau"].as_f64().unwrap();
    let tau_max = verdict["tau_max"].as_f64().unwrap();
    // With the actuator beside the plant an impulse is fired and applied on one clock: no real
    // delay is uncertain for the offset.
    if !crossing.contains(&"impulses") {
        assert_eq!(verdict["clock_uncertainty"], Value::Null, "{verdict}");
        for e in report["events"].as_array().unwrap() {
            assert_eq!(e.get("clock_uncertainty"), None, "{e}");
            if let Some(delay) = e["real_delay"].as_f64() {
                assert!(delay >= tau - 1e-9, "{e}");
            }
        }
        assert_eq!(report["accounting"]["uncertain"], 0);
    } else {
        // Each applied impulse is on time only if it is by more than its clock uncertainty,
        // never above the verdict's (the largest), and never below tau by more than it (the
        // fire instant is carried onto the plant's clock over the offset as measured).
        let largest = verdict["clock_uncertainty"].as_f64().unwrap();
        assert!(largest > 0.0 && largest < tau_max - tau, "{verdict}");
        for e in report["events"].as_array().unwrap() {
            let Some(delay) = e["real_delay"].as_f64() else {
                continue;
            };
            let doubt = e["clock_uncertainty"].as_f64().unwrap();
            assert!(doubt > 0.0 && doubt <= largest, "{e}");
            assert!(delay >= tau - doubt - 1e-9, "{e}");
            match e["outcome"].as_str().unwrap() {
                "on_time" => assert!(delay < tau_max, "{e}"),
                "uncertain" => {
                    assert!(delay < tau_max && delay + doubt >= tau_max - 1e-12, "{e}")
                }
                "late" => assert!(delay >= tau_max, "{e}"),
                other => panic!("an applied impulse counted {other}: {e}"),
            }
        }
    }
    assert_eq!(
        report["resources"]["leftover_resources"],
        Value::Array(vec![])
    );
    assert!(shm_files(run_id).is_empty(), "{:?}", shm_files(run_id));
}

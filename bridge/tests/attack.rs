//! Who may drive the plant: a second local user (uid 65534) who reads a run's endpoint and id
//! from `ps`, as anyone may, and starts a control host's bridge of its own against root's
//! `etic run --hosts`, with a trigger's spec of its own (`--tau 0.001`), gets no link and
//! nothing of the run, and root's run keeps its guarantee; and a bridge with the run's secret but
//! another spec is refused naming both specs.

use serde_json::Value;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

mod support;
use support::{
    bridge, check_the_network_and_the_classes, etic, report_of, secret_file, spawn, unix_endpoint,
    wait_with_timeout, Kept,
};

/// The second user's uid (and gid): `nobody`.
const SECOND_USER: u32 = 65534;

/// Whether this test can act as a second user (it must run as root to become one).
fn second_user_available() -> bool {
    // SAFETY: geteuid cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    if !root {
        eprintln!("skipped: not running as root, so no second user can be acted as");
    }
    root
}

/// `command` run as the second user: its groups dropped, then its gid and uid.
fn as_second_user(mut command: Command) -> Command {
    // SAFETY: between fork and exec the closure makes async-signal-safe system calls only.
    unsafe {
        command.pre_exec(|| {
            if libc::setgroups(0, std::ptr::null()) != 0
                || libc::setresgid(SECOND_USER, SECOND_USER, SECOND_USER) != 0
                || libc::setresuid(SECOND_USER, SECOND_USER, SECOND_USER) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
    command
}

/// The errno of `connect(2)` to the Unix socket at `path` as the second user (0 had it
/// connected), from a forked child that drops to that user.
fn second_user_connects_to(path: &Path) -> i32 {
    let bytes = path.as_os_str().as_encoded_bytes();
    // SAFETY: a zeroed sockaddr_un is a valid value; the path fits (checked below).
    let mut address: libc::sockaddr_un = unsafe { std::mem::zeroed() };
    address.sun_family = libc::AF_UNIX as libc::sa_family_t;
    assert!(bytes.len() < address.sun_path.len());
    for (to, from) in address.sun_path.iter_mut().zip(bytes) {
        *to = *from as libc::c_char;
    }
    // SAFETY: the child makes system calls on memory prepared before the fork only (no
    // allocation, no lock), as is required after forking a threaded process, then _exits.
    let pid = unsafe { libc::fork() };
    assert!(pid >= 0, "fork: {}", std::io::Error::last_os_error());
    if pid == 0 {
        unsafe {
            if libc::setgroups(0, std::ptr::null()) != 0
                || libc::setresgid(SECOND_USER, SECOND_USER, SECOND_USER) != 0
                || libc::setresuid(SECOND_USER, SECOND_USER, SECOND_USER) != 0
            {
                libc::_exit(200);
            }
            let socket = libc::socket(libc::AF_UNIX, libc::SOCK_STREAM, 0);
            if socket < 0 {
                libc::_exit(201);
            }
            let connected = libc::connect(
                socket,
                (&raw const address).cast(),
                std::mem::size_of::<libc::sockaddr_un>() as libc::socklen_t,
            );
            let errno = if connected == 0 {
                0
            } else {
                *libc::__errno_location()
            };
            libc::_exit(errno.min(199));
        }
    }
    let mut status = 0;
    // SAFETY: waiting for the child forked above.
    unsafe { libc::waitpid(pid, &mut status, 0) };
    let code = libc::WEXITSTATUS(status);
    assert!(
        code < 200,
        "the second user's child failed to start ({code})"
    );
    code
}

/// The arguments of the plant's bridge of run `run_id`, read from /proc as `ps` shows them to
/// every user, once it runs.
fn plant_bridge_args(run_id: &str) -> Vec<String> {
    let start = Instant::now();
    loop {
        for entry in std::fs::read_dir("/proc").unwrap().flatten() {
            let Ok(cmdline) = std::fs::read(entry.path().join("cmdline")) else {
                continue;
            };
            let args: Vec<String> = cmdline
                .split(|&b| b == 0)
                .map(|a| String::from_utf8_lossy(a).into_owned())
                .collect();
            let bridge = args.first().is_some_and(|a| a.ends_with("/etic-bridge"));
            if bridge && args.iter().any(|a| a == run_id) && args.iter().any(|a| a == "--listen") {
                return args;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no plant's bridge"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn value_of<'a>(args: &'a [String], flag: &str) -> &'a str {
    let at = args.iter().position(|a| a == flag).unwrap();
    &args[at + 1]
}

/// A link secret of the second user's own: a file of its own, mode 0600, in a directory of its
/// own.
fn second_users_secret() -> Kept<PathBuf> {
    let path = secret_file("attacker");
    let owned = |p: &Path| {
        let c = std::ffi::CString::new(p.as_os_str().as_encoded_bytes()).unwrap();
        // SAFETY: chown of a path this test made.
        assert_eq!(
            unsafe { libc::chown(c.as_ptr(), SECOND_USER, SECOND_USER) },
            0
        );
    };
    owned(path.parent().unwrap());
    owned(&path);
    path
}

/// The attacker's control host's bridge against `endpoint` of run `run_id`, as the second user,
/// with its own secret (kept until it has ended) and its own trigger's spec.
fn attackers_bridge(endpoint: &str, run_id: &str, extra: &[&str]) -> (Child, Kept<PathBuf>) {
    use std::os::fd::AsRawFd;
    let secret = second_users_secret();
    // Run by its open file, which the second user may execute wherever the build lies (a
    // checkout in a private directory it could not search).
    let binary = std::fs::File::open(env!("CARGO_BIN_EXE_etic-bridge")).unwrap();
    let mut command = Command::new(format!("/proc/self/fd/{}", binary.as_raw_fd()));
    command
        .args(["run", "--side", "control", "--host", "attacker"])
        .args(["--connect", endpoint])
        .arg("--secret-file")
        .arg(&*secret)
        .args(extra)
        .args(["--json", "--", "--run-id", run_id, "--tau", "0.001"])
        .current_dir("/");
    let child = spawn(as_second_user(command));
    drop(binary);
    (child, secret)
}

/// Root's `etic run --hosts` of `run_id` (with `extra` flags): 16 s of wall time, past the
/// attacker's 10 s of trying, at speed 0.25, whose wall slack (31 ms) holds while the rest of
/// the suite runs on two cores (as in hosts.rs).
fn roots_run(run_id: &str, extra: &[&str]) -> Child {
    let mut args = vec![
        "run",
        "--hosts",
        "--json",
        "--run-id",
        run_id,
        "--speed",
        "0.25",
        "--horizon",
        "4",
    ];
    args.extend_from_slice(extra);
    spawn(etic(&args))
}

/// What the attacker's bridge must show: no link, so no report (nothing of the state stream
/// reached it), exit 3.
fn check_the_attacker_got_nothing(out: &Output, endpoint: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert!(
        stderr.contains(&format!("no link: {endpoint} gave none within 10 s")),
        "{stderr}"
    );
    assert!(!stderr.contains("the first message crossed"), "{stderr}");
    assert!(out.stdout.is_empty(), "a report: nothing may have crossed");
}

/// Root's run, once ended: exit 0 with its guarantee, every sample the plant sent carried to
/// root's own trigger, and the link never down.
fn check_roots_run_held(out: &Output, run_id: &str) {
    let report: Value = report_of(out);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stderr}\n{}\n{}\n{}",
        report["stop"],
        report["verdict"],
        report["accounting"]
    );
    assert_eq!(report["verdict"]["guarantee_held"], true, "{stderr}");
    // Root's tau, not the attacker's: every impulse came from root's actuator.
    assert_eq!(report["params"]["tau"], 0.05);
    check_the_network_and_the_classes(&report, run_id);
}

/// (a) On one machine: the plant's bridge listens on a Unix socket in the run's private
/// directory, which the second user cannot even connect to (permission denied), nor read the
/// secret beside it; its own bridge gets no link.
#[test]
fn a_second_user_cannot_reach_the_plant_of_roots_run_on_its_unix_socket() {
    if !second_user_available() {
        return;
    }
    let run_id = format!("tattunix{}", std::process::id());
    let run = roots_run(&run_id, &[]);
    let args = plant_bridge_args(&run_id);
    let endpoint = value_of(&args, "--listen").to_string();
    let socket = PathBuf::from(endpoint.strip_prefix("unixsock-stream/").unwrap());
    let start = Instant::now();
    while !socket.exists() {
        assert!(start.elapsed() < Duration::from_secs(30), "no socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(second_user_connects_to(&socket), libc::EACCES);
    let (attacker, _its_secret) = attackers_bridge(&endpoint, &run_id, &[]);
    let attacked = wait_with_timeout(attacker, Duration::from_secs(60));
    check_the_attacker_got_nothing(&attacked, &endpoint);
    let out = wait_with_timeout(run, Duration::from_secs(120));
    check_roots_run_held(&out, &run_id);
}

/// (a) Over plain TCP on 127.0.0.1, asked for (`--insecure-tcp`): any local user can connect,
/// and the second user's bridge, without the run's secret, is refused at the link's own
/// authentication: it gets no session, so nothing of the state stream reaches it.
#[test]
fn over_insecure_tcp_a_second_users_bridge_without_the_secret_is_refused() {
    if !second_user_available() {
        return;
    }
    let run_id = format!("tatttcp{}", std::process::id());
    let run = roots_run(&run_id, &["--insecure-tcp"]);
    let args = plant_bridge_args(&run_id);
    let endpoint = value_of(&args, "--listen").to_string();
    assert!(endpoint.starts_with("tcp/127.0.0.1:"), "{endpoint}");
    let (attacker, _its_secret) = attackers_bridge(&endpoint, &run_id, &["--insecure-tcp"]);
    let attacked = wait_with_timeout(attacker, Duration::from_secs(60));
    check_the_attacker_got_nothing(&attacked, &endpoint);
    let out = wait_with_timeout(run, Duration::from_secs(120));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("etic: warning: --insecure-tcp: the bridges meet on plain TCP"),
        "{stderr}"
    );
    check_roots_run_held(&out, &run_id);
}

/// (b) A bridge with the run's secret but another spec (another tau): both bridges refuse the
/// other before anything is carried, each naming both specs' summaries, exit 2.
#[test]
fn a_bridge_with_the_secret_but_another_spec_is_refused_naming_both() {
    let run_id = format!("tattspec{}", std::process::id());
    let endpoint = unix_endpoint("attspec");
    let secret = secret_file("attspec");
    let bridge_on = |side: &str, link: &str, tau: &str| {
        let mut c = bridge();
        c.args(["run", "--side", side, "--host", side, link, &endpoint])
            .arg("--secret-file")
            .arg(&*secret)
            .args(["--json", "--", "--run-id", &run_id, "--tau", tau]);
        spawn(c)
    };
    let plant = bridge_on("plant", "--listen", "0.05");
    let control = bridge_on("control", "--connect", "0.001");
    for (name, child) in [("plant's bridge", plant), ("control bridge", control)] {
        let out = wait_with_timeout(child, Duration::from_secs(60));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
        assert!(
            stderr.contains("refused the other host's bridge: its run spec (etm1:")
                && stderr.contains("tau = 0.05,")
                && stderr.contains("tau = 0.001,")
                && stderr.contains("(one --spec FILE)"),
            "{name}: {stderr}"
        );
        assert!(!stderr.contains("the first message crossed"), "{stderr}");
        assert!(out.stdout.is_empty(), "{name}: no report");
    }
}

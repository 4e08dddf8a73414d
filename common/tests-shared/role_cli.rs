//! The command-line checks every role binary must pass; each role crate's `tests/cli.rs` runs
//! them on its own binary (cargo names a binary's path only to its own crate's tests).

use std::process::Command;

/// Bad input is refused with one line naming the binary, exit code 2 and nothing on stdout.
pub fn bad_input_is_refused_with_exit_2(bin: &str, role: &str) {
    // Each case carries a run id, so the value under test is what is refused, not the missing id.
    let id = format!("tcli{}", std::process::id());
    for args in [
        &[][..],
        &["--speed", "0"],
        &["--speed", "nan"],
        &["--speed", "1e-12"],
        &["--sample-interval", "1e-12"],
        &["--tau", "-1"],
        &["--x0", "1,2"],
        &["--sample-interval", "-0.1"],
        &["--resume"],
        &["--stall-timeout", "1e11"],
        &["--scenario", "/nonexistent/s.toml"],
    ] {
        let with_id = ["--run-id", id.as_str()];
        let id_args: &[&str] = if args.is_empty() { &[] } else { &with_id };
        let out = Command::new(bin).args(id_args).args(args).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.starts_with(&format!("{role}: ")), "{stderr}");
        assert!(out.stdout.is_empty());
    }
    let out = Command::new(bin)
        .args(["--run-id", "no/slashes"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// `--help` names the run flags.
pub fn help_names_the_run_flags(bin: &str) {
    let out = Command::new(bin).arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0));
    for flag in ["--run-id", "--speed", "--wait", "--json", "--trigger"] {
        assert!(text.contains(flag), "{flag} missing from --help");
    }
}

/// Started alone by hand (with `args` beside its run id), the role gives up on the peers it
/// waited for after the join timeout (15 s, the same for every role), naming them in the same
/// words, with exit 3 and nothing left in /dev/shm. Guarded by a watchdog well past the join timeout: a role that waits for ever
/// fails here instead of hanging the suite.
pub fn alone_gives_up_naming_what_it_waited_for(
    bin: &str,
    role: &str,
    args: &[&str],
    waited_for: &str,
) {
    let id = format!("talone{role}{}{}", args.len(), std::process::id());
    let mut child = Command::new(bin)
        .args(["--run-id", id.as_str(), "--horizon", "1"])
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let watchdog = std::time::Instant::now() + std::time::Duration::from_secs(45);
    while child.try_wait().unwrap().is_none() {
        if std::time::Instant::now() > watchdog {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "{role} alone still waits after 45 s: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    let said = format!("{role}: the {waited_for} did not join within 15 s");
    assert!(stderr.lines().any(|l| l == said), "{stderr}");
    let prefix = format!("iox2_etic_{id}_");
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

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

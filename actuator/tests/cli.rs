//! The `actuator` binary's command line: bad input is refused with one line and exit code 2.

use std::process::Command;

#[test]
fn bad_input_is_refused_with_exit_2() {
    for args in [
        &["--speed", "0"][..],
        &["--speed", "nan"],
        &["--run-id", "no/slashes"],
        &["--tau", "-1"],
        &["--x0", "1,2"],
        &["--sample-interval", "-0.1"],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_actuator"))
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.starts_with("actuator: "), "{stderr}");
        assert!(out.stdout.is_empty());
    }
}

#[test]
fn help_names_the_run_flags() {
    let out = Command::new(env!("CARGO_BIN_EXE_actuator"))
        .arg("--help")
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(0));
    for flag in ["--run-id", "--speed", "--wait", "--json", "--trigger"] {
        assert!(text.contains(flag), "{flag} missing from --help");
    }
}

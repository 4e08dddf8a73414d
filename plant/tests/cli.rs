//! The `plant` binary's command line (the checks are shared by the three role binaries).

#[path = "../../common/tests-shared/role_cli.rs"]
mod role_cli;

#[test]
fn bad_input_is_refused_with_exit_2() {
    role_cli::bad_input_is_refused_with_exit_2(env!("CARGO_BIN_EXE_plant"), "plant");
}

#[test]
fn help_names_the_run_flags() {
    role_cli::help_names_the_run_flags(env!("CARGO_BIN_EXE_plant"));
}

#[test]
fn resuming_from_a_journal_without_a_start_is_refused() {
    // An empty journal, created exclusively under a random name.
    let journal = tempfile::NamedTempFile::new().unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_plant"))
        .args([
            "--run-id",
            &format!("tresume{}", std::process::id()),
            "--resume",
            "--journal",
        ])
        .arg(journal.path())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("cannot resume"), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
}

#[test]
fn alone_gives_up_naming_what_it_waited_for() {
    role_cli::alone_gives_up_naming_what_it_waited_for(
        env!("CARGO_BIN_EXE_plant"),
        "plant",
        &[],
        "trigger and actuator",
    );
}

#[test]
fn the_shadow_alone_gives_up_on_the_plant_as_every_role_does() {
    role_cli::alone_gives_up_naming_what_it_waited_for(
        env!("CARGO_BIN_EXE_plant"),
        "plant",
        &["--replicas", "2", "--replica", "1"],
        "plant",
    );
}

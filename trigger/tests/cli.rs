//! The `trigger` binary's command line (the checks are shared by the three role binaries).

#[path = "../../common/tests-shared/role_cli.rs"]
mod role_cli;

#[test]
fn bad_input_is_refused_with_exit_2() {
    role_cli::bad_input_is_refused_with_exit_2(env!("CARGO_BIN_EXE_trigger"), "trigger");
}

#[test]
fn help_names_the_run_flags() {
    role_cli::help_names_the_run_flags(env!("CARGO_BIN_EXE_trigger"));
}

#[test]
fn alone_gives_up_naming_what_it_waited_for() {
    role_cli::alone_gives_up_naming_what_it_waited_for(
        env!("CARGO_BIN_EXE_trigger"),
        "trigger",
        &[],
        "plant and actuator",
    );
}

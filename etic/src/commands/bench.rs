//! `etic bench`: hands the rest of the command line to the `etic-bench` binary.

use super::*;

/// Runs `etic bench ARGS`: replaces this process with `etic-bench ARGS`.
pub(super) fn run(args: &[String]) -> Result<u8, CliError> {
    let path = crate::launch::find_binary("etic-bench")?;
    // The bench replaces this process (same pid, same signals, same exit code): a wrapper left
    // waiting could be killed alone and leave the bench running.
    use std::os::unix::process::CommandExt as _;
    let source = std::process::Command::new(&path).args(args).exec();
    Err(CliError::Launch(crate::launch::LaunchError::Spawn {
        role: "etic-bench",
        source,
    }))
}

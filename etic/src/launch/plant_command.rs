//! A plant of the user's own in place of etic's (`etic run --plant-cmd`): the shell line that
//! runs it as the launcher's own child, and the wire card it finds the run by. The line is the
//! user's as written, `exec` put in after its leading assignments by hand: `shell-words` would
//! give the words unquoted, and joined again they would be quoted anew, so that a `$VAR` of the
//! user's no longer expanded.

use super::error::LaunchError;
use etic_common::ipc::run::RunContext;
use std::path::PathBuf;

/// A plant of the user's own in place of etic's (`etic run --plant-cmd`): any process that speaks
/// the wire protocol (docs/wire.md). It is run by `/bin/sh -c 'exec COMMAND'`, so the shell's
/// quoting and variables apply and the plant is the launcher's child itself, which dies with it
/// as the roles do; it finds the run's wire card at the path in `ETIC_WIRE`.
pub(super) struct PlantCommand {
    /// The command as the user gave it.
    pub(super) command: String,
    /// `-c`, `exec COMMAND`.
    pub(super) args: Vec<String>,
    /// The run's wire card, in the run's directory.
    pub(super) wire_card: PathBuf,
}

/// The environment variable a plant of the user's own finds the run's wire card in.
pub const WIRE_CARD_ENV: &str = "ETIC_WIRE";
/// Set to `json` for a plant of the user's own: it may print its report, in the shape of etic's
/// processes' (`etic_role::ProcessReport`), on stdout, where the launcher takes its histograms.
pub const REPORT_ENV: &str = "ETIC_REPORT";

impl PlantCommand {
    pub(super) fn prepare(
        command: &str,
        ctx: &RunContext,
        journals: &crate::run_dir::RunDir,
    ) -> Result<Self, LaunchError> {
        let card = etic_common::ipc::wire_card::WireCard::of(ctx);
        let json = serde_json::to_string_pretty(&card).unwrap_or_default();
        let wire_card = journals
            .write_file("wire.json", json.as_bytes())
            .map_err(|source| LaunchError::JournalDir {
                path: journals.path().join("wire.json").display().to_string(),
                source,
            })?;
        Ok(Self {
            command: command.to_string(),
            args: vec!["-c".into(), exec_line(command)],
            wire_card,
        })
    }
}

/// Whether `word` is a shell variable assignment, `NAME=value`, with nothing the shell would
/// expand in its name.
pub fn is_assignment(word: &str) -> bool {
    word.split_once('=').is_some_and(|(name, _)| {
        name.chars().next().is_some_and(|c| !c.is_ascii_digit())
            && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
    })
}

/// The shell line that runs `command` as the shell's own process: `exec` after its leading
/// `NAME=value` words (`exec NAME=value prog` would look for a program named `NAME=value`), and
/// none added to a command that begins with its own.
fn exec_line(command: &str) -> String {
    let mut rest = command.trim_start();
    let mut assignments = String::new();
    while let Some(word) = rest.split_whitespace().next() {
        let plain = !word.contains(|c: char| "'\"\\$`".contains(c));
        if !(plain && is_assignment(word)) {
            break;
        }
        assignments.push_str(word);
        assignments.push(' ');
        rest = rest[word.len()..].trim_start();
    }
    if rest.split_whitespace().next() == Some("exec") {
        format!("{assignments}{rest}")
    } else {
        format!("{assignments}exec {rest}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plant_command_is_execed_after_its_assignments() {
        assert_eq!(exec_line("python3 plant.py"), "exec python3 plant.py");
        assert_eq!(
            exec_line("  A=1 B_2=x  python3 'my plant.py'"),
            "A=1 B_2=x exec python3 'my plant.py'"
        );
        assert_eq!(exec_line("exec ./plant --fast"), "exec ./plant --fast");
        assert_eq!(exec_line("X=1 exec ./plant"), "X=1 exec ./plant");
        // Not assignments: a quoted value, a name with a dash, an option.
        assert_eq!(exec_line("A='1 2' p"), "exec A='1 2' p");
        assert_eq!(exec_line("A-B=1 p"), "exec A-B=1 p");
        assert!(!is_assignment("--flag=1") && !is_assignment("=1") && !is_assignment("1A=2"));
    }
}

//! The `etic` binary: parses the command line and maps the library's outcome to an exit code.

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match etic::commands::Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                let _ = e.print();
                return ExitCode::from(2);
            }
            let message = etic_common::causes::clap_one_line(&e.render().to_string());
            etic_common::eprintln_whole!("etic: {message}");
            return ExitCode::from(2);
        }
    };
    match etic::commands::run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            etic_common::eprintln_whole!("etic: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

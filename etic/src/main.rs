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
            // One line: clap's first line names the flag and the value; the usage block is noise.
            // A missing argument is named on the indented lines after it, so those join it.
            let text = e.render().to_string();
            let mut lines = text.lines();
            let first = lines.next().unwrap_or("invalid arguments");
            let named: Vec<&str> = lines
                .take_while(|l| l.starts_with("  "))
                .map(str::trim)
                .collect();
            let first = first.trim_start_matches("error: ");
            if named.is_empty() {
                eprintln!("etic: {first}");
            } else {
                eprintln!("etic: {first} {}", named.join(", "));
            }
            return ExitCode::from(2);
        }
    };
    match etic::commands::run(cli) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("etic: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

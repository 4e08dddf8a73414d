//! `etic-bench`: benchmarks that print figures. Each subcommand measures side by side in one run
//! and prints medians and ratios; none of them asserts a time.

mod sim_speed;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Benchmarks of etic.
#[derive(Debug, Parser)]
#[command(name = "etic-bench", version)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Speed of the one-process simulation: model seconds of the paper's ETM1 loop per wall
    /// millisecond, beside SciPy's DOP853 driving the same events when python3 has SciPy.
    SimSpeed(sim_speed::Args),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    let result = match cli.command {
        Command::SimSpeed(args) => sim_speed::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("etic-bench: {e:#}");
            ExitCode::from(3)
        }
    }
}

//! `etic-codecheck`: the command line over the checks of `etic_codecheck`.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(about = "The codebase's own checks on Rust as syn parses it")]
struct Cli {
    #[command(subcommand)]
    check: Check,
}

#[derive(Subcommand)]
enum Check {
    /// Fails when a crate's top-level modules import each other in a cycle.
    Cycles {
        /// Each a crate's src directory (with lib.rs, else main.rs).
        #[arg(required = true)]
        src: Vec<PathBuf>,
    },
    /// Fails when a production function is longer than --max lines.
    FnLengths {
        /// The longest function accepted, in lines from `fn` to its closing brace.
        #[arg(long, default_value_t = 80)]
        max: usize,
        /// Each a crate's src directory (with lib.rs, else main.rs).
        #[arg(required = true)]
        src: Vec<PathBuf>,
    },
    /// Fails when a manifest's copies of the main workspace's pins say or lock otherwise.
    Pins {
        /// The main workspace's Cargo.toml.
        main: PathBuf,
        /// The other workspace's Cargo.toml (its Cargo.lock beside it).
        other: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let outcome = match cli.check {
        Check::Cycles { src } => etic_codecheck::report_cycles(&src).map_err(|e| e.to_string()),
        Check::FnLengths { max, src } => {
            etic_codecheck::report_fn_lengths(&src, max).map_err(|e| e.to_string())
        }
        Check::Pins { main, other } => {
            etic_codecheck::report_pins(&main, &other).map_err(|e| e.to_string())
        }
    };
    match outcome {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("etic-codecheck: {e}");
            ExitCode::from(2)
        }
    }
}

//! `etic-bench`: benchmarks that print figures. Each subcommand measures side by side in one run
//! and prints medians and ratios; none of them asserts a time.

/// Adds a line to the figures the benchmark prints at its end ([`print_figures`]): what
/// `println!` would print, without its panic when stdout fails.
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::add_figures(&format!($($arg)*))
    };
}

mod campaign_bench;
mod compare;
mod faults_bench;
mod frontier;
mod jitter;
mod latency;
mod loop_bench;
mod observers;
mod results;
mod sim_speed;
mod stalls;
mod stop;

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
    /// One-way latency side by side: the shared-memory floor, bare iceoryx2, etic's port layer with
    /// each wait strategy, and a Unix-domain socket.
    Latency(latency::Args),
    /// The real three-process loop at several speeds until N impulses each: violations, real
    /// delay against tau_max, latency tails, CPU, and the highest speed without violations.
    Loop(loop_bench::Args),
    /// The machine's own scheduling noise, side by side on every CPU: stalls of a spinning thread
    /// and lateness of absolute sleeps, and per loop speed the share of time inside stalls longer
    /// than the wall slack (what no wait strategy can beat).
    Jitter(jitter::Args),
    /// The real loop without an observer, recorded (`--record`) and watched (`etic watch`),
    /// alternated: whether observing changes its timing.
    Observers(observers::Args),
    /// Every benchmark in turn, written to bench/RESULTS.md with the date, the machine, the
    /// commands and the figures, and the seconds it took (long: the loop at speed 1 alone runs
    /// 1000 impulses in real time).
    Results(results::Args),
    /// Throughput of `etic campaign` on the paper-sized case (3-D systems, 100 model s, constants
    /// certified), one family at a time: systems per second, the projected time of 10 000 systems
    /// and where the time goes.
    Campaign(campaign_bench::Args),
    /// A campaign of injected impulse delays and drop rates in virtual time, and the empirical
    /// stability boundary beside the theorem's tau_max.
    Faults(faults_bench::Args),
}

/// Checks `--plot-dir` before any work (creating it); a file in its place is bad input.
pub fn check_plot_dir(dir: &std::path::Path) -> anyhow::Result<()> {
    etic::output_paths::check_plot_dir(dir).map_err(|e| BadInput(e.to_string()).into())
}

/// The median of `values` (the mean of the middle two for an even count; 0 for none).
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    match v.len() {
        0 => 0.0,
        n if n % 2 == 1 => v[n / 2],
        n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
    }
}

/// `--speeds` as the loop, jitter and results benchmarks take it: a comma-separated list of
/// positive loop speeds; anything else is bad input.
pub fn parse_speeds(text: &str) -> anyhow::Result<Vec<f64>> {
    let speeds: Vec<f64> = text
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| BadInput(format!("--speeds must be positive numbers, got {text:?}")))?;
    if speeds.is_empty() || speeds.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
        return Err(BadInput(format!("--speeds must be positive numbers, got {text:?}")).into());
    }
    Ok(speeds)
}

/// Writes `svg` into `dir` as NAME.svg and NAME.png.
pub fn write_figure(
    figures: &mut etic::figures::FigureWriter,
    dir: &std::path::Path,
    name: &str,
    svg: &str,
) -> anyhow::Result<()> {
    figures
        .write_both(dir, name, svg)
        .map_err(|e| anyhow::anyhow!("{e}"))
}

/// The figures for stdout, gathered as the benchmark runs: a benchmark prints its figures only
/// after it has cleaned up.
static FIGURES: std::sync::Mutex<String> = std::sync::Mutex::new(String::new());

/// Adds `line` and a newline to the figures (see [`outln!`]).
pub fn add_figures(line: &str) {
    let mut figures = FIGURES
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    figures.push_str(line);
    figures.push('\n');
}

/// Writes the figures to stdout under etic's one policy (`etic_common::report_out`): a reader
/// gone (`| head`) is a quiet end, a stdout not open for writing exit 2, a failed write exit 3.
fn print_figures() -> Result<(), etic_common::report_out::StdoutError> {
    let figures = std::mem::take(&mut *FIGURES.lock().unwrap_or_else(|p| p.into_inner()));
    if figures.is_empty() {
        return Ok(());
    }
    etic_common::report_out::write_report(&figures)
}

/// A flag value the benchmark cannot use: exit code 2, as for every etic command.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

fn main() -> ExitCode {
    // Before any thread exists or pins itself: the CPUs the process may use, and the handler
    // every spawned thread shares.
    let _ = etic_common::ipc::clock::allowed_cpus();
    stop::install();
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) if !e.use_stderr() => {
            let _ = e.print();
            return ExitCode::SUCCESS;
        }
        Err(e) if e.kind() == clap::error::ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
            let _ = e.print();
            return ExitCode::from(2);
        }
        // In one line naming the value, as etic says its own.
        Err(e) => {
            let message = etic_common::causes::clap_one_line(&e.render().to_string());
            etic_common::eprintln_whole!("etic-bench: {message}");
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::SimSpeed(args) => sim_speed::run(&args),
        Command::Latency(args) => latency::run(&args),
        Command::Loop(args) => loop_bench::run(&args),
        Command::Observers(args) => observers::run(&args),
        Command::Faults(args) => faults_bench::run(&args),
        Command::Campaign(args) => campaign_bench::run(&args),
        Command::Jitter(args) => jitter::run(&args),
        Command::Results(args) => results::run(&args),
    };
    // A stopped benchmark has cleaned up on its way out; it exits as an interrupted command.
    if let Some(code) = stop::exit_code() {
        etic_common::eprintln_whole!("etic-bench: stopped by a signal");
        return ExitCode::from(code);
    }
    if let Err(e) = print_figures() {
        etic_common::eprintln_whole!("etic-bench: {e}");
        return ExitCode::from(e.exit_code());
    }
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            etic_common::eprintln_whole!("etic-bench: {e:#}");
            let root = e.downcast_ref::<etic_common::ipc::run::PrivateRootError>();
            ExitCode::from(if e.downcast_ref::<BadInput>().is_some() {
                2
            } else {
                root.map_or(3, |e| e.exit_code())
            })
        }
    }
}

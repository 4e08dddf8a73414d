//! The etic command's library: the one-process closed loop in virtual time ([`closed_loop`]),
//! the launcher of the real loop ([`launch`], [`run_dir`], [`progress`]), the reports
//! ([`report`]), the figures ([`figures`]), the output checks ([`output_paths`]) and the command
//! line over them ([`commands`]). `main.rs` only parses flags and maps outcomes to exit codes.

pub mod closed_loop;
pub mod commands;
pub mod figures;
pub mod launch;
pub mod output_paths;
pub mod progress;
pub mod report;
pub mod run_dir;

// Earlier paths of the moved modules, so callers outside this crate keep compiling.
pub use closed_loop::{simulate, sweep};
pub use commands as cli;
pub use figures::{components_plot, faults_plot, frame as figure, plot, png, run_plot, sweep_plot};
pub use report::{run as run_report, trajectory_csv};

//! The etic command's library: scenario validation, the one-process simulation in virtual time,
//! reports and figures. `main.rs` only parses flags and maps outcomes to exit codes.

pub mod cli;
pub mod components_plot;
pub mod faults_plot;
pub mod figure;
pub mod launch;
pub mod plot;
pub mod png;
pub mod progress;
pub mod report;
pub mod run_dir;
pub mod run_plot;
pub mod run_report;
pub mod simulate;
pub mod sweep;
pub mod sweep_plot;
pub mod trajectory_csv;

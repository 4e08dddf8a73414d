//! The etic command's library: the one-process closed loop in virtual time ([`closed_loop`]),
//! the theorems checked on random systems ([`campaign`]),
//! the launcher of the real loop ([`launch`], [`child_output`], [`run_dir`], [`progress`]), the
//! reports ([`report`]), the parameter sweep over simulated reports ([`sweep`]), the replay of a
//! recording ([`replay`]), the view of a running loop ([`watch`]), the figures
//! ([`figures`]), the output checks ([`output_paths`]), what the shell makes of a plant command
//! ([`shell_line`]) and the command line over them ([`commands`]). `main.rs` only parses flags and maps outcomes to exit codes.

pub mod campaign;
pub mod child_output;
pub mod closed_loop;
pub mod commands;
pub mod figures;
pub mod launch;
pub mod output_paths;
pub mod progress;
pub mod replay;
pub mod report;
pub mod run_dir;
pub mod shell_line;
pub mod sweep;
pub mod watch;

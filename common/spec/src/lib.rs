//! The description of an etic run, above the mathematics and below the transport: the scenario
//! (plant, trigger, tolerances) and its files, the run settings (`--run-id`, `--speed`, `--wait`,
//! ...), message faults and process faults, and the exclusive writer of output files. It may use
//! the model, clap, serde and toml; it knows nothing of iceoryx2 (the compiler holds it to that).
//!
//! Inside, each module uses only those before it in this order (no cycles; `etic-codecheck cycles`
//! checks): the leaves `quote`, `role`, `file_error`, `output_file`; the fault plans `faults`,
//! `process_faults`; the one description `run_spec` (types only); the file `scenario_file`; the
//! validation `scenario`, `settings`; and `resolve`, where file and flags meet.

pub mod faults;
pub mod file_error;
pub mod output_file;
pub mod process_faults;
pub mod quote;
pub mod resolve;
pub mod role;
pub mod run_spec;
pub mod scenario;
pub mod scenario_file;
pub mod settings;

// The model's modules under the paths this crate's code names them by.
pub(crate) use etic_model::{plants, theory, Method, State, Tolerances};

//! The description of an etic run, above the mathematics and below the transport: the scenario
//! (plant, trigger, tolerances) and its files, the run settings (`--run-id`, `--speed`, `--wait`,
//! ...), message faults and process faults, and the exclusive writer of output files. It may use
//! the model, clap, serde and toml; it knows nothing of iceoryx2 (the compiler holds it to that).

pub mod faults;
pub mod output_file;
pub mod process_faults;
pub mod run_spec;
pub mod scenario;
pub mod scenario_file;
pub mod settings;

// The model's modules under the paths this crate's code names them by.
pub(crate) use etic_model::{plants, theory, State, Tolerances};

//! What every etic process shares above the mathematics: the description of a run (scenario,
//! scenario files, message and process faults) and the transport (`ipc`: wire types, ports,
//! clocks, journals). The mathematics is the `etic-model` crate, re-exported here.

pub mod causes;
pub mod ipc;

// The mathematics lives in its own crate, below this one; re-exported so every path into it
// (`etic_common::model::..`) reads as before.
pub use etic_model::{integrator, model, plants, roots, theory, with_plant};
// So is the description of a run.
pub use etic_spec::{faults, output_file, process_faults, run_spec, scenario, scenario_file};

pub use integrator::{DenseSegment, Dopri5, Tolerances};
pub use model::{PaperExample, Plant, PlantConstants, State};
pub use theory::{ThresholdLine, TriggerKind};

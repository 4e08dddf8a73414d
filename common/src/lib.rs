//! Shared foundation of etic: the plant model, the integrator with dense output, the theorems'
//! bounds and the model clock, used by every role and by the one-process simulation.

pub mod clock;
pub mod faults;
pub mod integrator;
pub mod ipc;
pub mod model;
pub mod output_file;
pub mod plants;
pub mod process_faults;
pub mod roots;
pub mod scenario;
pub mod scenario_file;
pub mod theory;

pub use integrator::{DenseSegment, Dopri5, Tolerances};
pub use model::{PaperExample, Plant, PlantConstants, State};
pub use theory::{ThresholdLine, TriggerKind};

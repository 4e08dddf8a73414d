//! etic's pure mathematics: the plant model `x' = f(x)` with its impulses, the plants a run can
//! name, the Dormand-Prince integrator with dense output, root finding, and the bounds the
//! paper's theorems give. No transport, no command line, no I/O: every other layer builds on this
//! one and the compiler keeps it so (its only dependencies are nalgebra, serde, thiserror and
//! etic-formula, the formulas' own pure mathematics).

pub mod certified_linear;
pub mod decay;
pub mod formula_plant;
pub mod integrator;
pub mod linear_spec;
pub mod model;
pub mod norms;
pub mod plants;
pub mod roots;
pub mod sampled;
pub mod short_number;
pub mod theory;

pub use integrator::{DenseSegment, Dop853, Dopri5, Integrator, Method, Tolerances};
pub use model::{PaperExample, Plant, PlantConstants, State};
pub use sampled::{Interpolation, SamplePoint};
pub use theory::{ThresholdLine, TriggerKind};

//! What etic reports: the simulate and bounds reports ([`simulation`]), the real run's report
//! merged from its three processes ([`run`]), the certificate of a plant written as formulas
//! ([`certificate`]), and the trajectory as CSV.

pub mod certificate;
pub mod run;
pub mod simulation;
pub mod trajectory_csv;

// The simulate report's types are what most callers want: at the module's top, as before.
pub use simulation::*;

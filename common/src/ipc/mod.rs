//! The transport side shared by the three processes: wire types, the model clock, the port layer
//! over iceoryx2, latency histograms, journals, run settings and stop signals. The life of a role's
//! process is the `etic-role` crate, above this one.

pub mod bridge_report;
pub mod clock;
pub mod clock_offset;
pub mod dead_runs;
pub mod host_stamps;
pub mod journal;
pub mod latency;
pub mod ports;
pub mod root;
pub mod run;
pub mod signals;
pub mod tap;
pub mod wire;
pub mod wire_card;
pub mod wire_check;

//! The transport side shared by the three processes: wire types, the model clock, the port layer
//! over iceoryx2, latency histograms, run settings, stop signals, and the life every role process
//! shares.

pub mod clock;
pub mod journal;
pub mod latency;
pub mod ports;
pub mod process;
pub mod role;
pub mod run;
pub mod signals;
pub mod wire;

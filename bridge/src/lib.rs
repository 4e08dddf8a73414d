//! etic's bridge between hosts over Zenoh: the link (one Zenoh session on one explicit endpoint,
//! no scouting, opened only with the run's secret), the handshake by which the two bridges prove
//! they belong to one run, and the clock exchange that puts the hosts of a run on one model
//! clock. The forwarding of the run's three channels builds on these.

pub mod clock_sync;
pub mod forward;
pub mod handshake;
pub mod link;
pub mod secret_mac;

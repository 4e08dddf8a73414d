//! etic's bridge between hosts over Zenoh: the link (one Zenoh session on explicit TCP
//! endpoints, no scouting) and the clock exchange that puts the hosts of a run on one model
//! clock. The forwarding of the run's three channels builds on these.

pub mod clock_sync;
pub mod forward;
pub mod link;

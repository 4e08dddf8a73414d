//! The closed loop in one process, in virtual time: plant, trigger and actuator composed with the
//! exact delay `tau` and the channels' faults ([`simulate`]), and a parameter stepped over a grid
//! with every point simulated in parallel ([`sweep`]).

pub mod simulate;
pub mod sweep;

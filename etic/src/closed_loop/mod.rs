//! The closed loop in one process, in virtual time: plant, trigger and actuator composed with the
//! exact delay `tau` and the channels' faults ([`simulate`]). The reports ([`crate::report`]) and
//! the parameter sweep ([`crate::sweep`]) are built on it, never the other way round.

pub mod simulate;

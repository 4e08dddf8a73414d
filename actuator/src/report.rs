//! The actuator's part of its process report: what only the actuator knows of a run.

use serde::{Deserialize, Serialize};

/// The actuator's part of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuatorPart {
    /// Impulses sent.
    pub fired: u64,
    /// Snapshots still pending when the run ended (due after the horizon).
    pub unfired: u64,
    /// Most snapshots pending at once.
    pub max_pending: usize,
    /// Snapshots that arrived after their fire time.
    pub arrived_late: u64,
    /// With replicas: the other trigger's copies of snapshots already held, dropped.
    #[serde(default)]
    pub duplicate_snapshots: u64,
    /// Fire times the actuator's wait woke up after (the wake-up later than the spin lead); the
    /// rest of a fire error's tail is the CPU taken away while spinning.
    #[serde(default)]
    pub woke_past_fire_time: u64,
    /// Messages an observer (a recorder, a watcher) missed, its queue full: dropped for it alone.
    #[serde(default)]
    pub observer_drops: u64,
}

//! The trigger's part of its process report: what only the trigger knows of a run.

use etic_common::ipc::journal::DetectedEvent;
use serde::{Deserialize, Serialize};

/// The trigger's part of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TriggerPart {
    /// Every event.
    pub events: Vec<DetectedEvent>,
    /// State samples received.
    pub samples: u64,
    /// Samples the trigger rule examined (grid points or interpolant evaluations).
    pub rule_samples: u64,
    /// Impulses the trigger gave up on (none applied within its deadline).
    #[serde(default)]
    pub missed_impulses: u64,
    /// With replicas: times a sample showed an impulse of an event this replica never numbered
    /// (it had lost samples while stalled) and it took the plant's numbering.
    #[serde(default)]
    pub caught_up: u64,
    /// With replicas: snapshots discarded for an actuator replica whose queue was full.
    #[serde(default)]
    pub snapshots_discarded: u64,
    /// Messages an observer (a recorder, a watcher) missed, its queue full: dropped for it alone.
    #[serde(default)]
    pub observer_drops: u64,
    /// With plant replicas: later copies of samples already taken, dropped.
    #[serde(default)]
    pub duplicate_samples: u64,
    /// With plant replicas: samples dropped because a newer one had been taken (the other
    /// plant's copy of a later step read first; see the trigger's `first_copy`).
    #[serde(default)]
    pub stale_samples: u64,
    /// With plant replicas: samples whose first copy came from the shadow (`plant.1`).
    #[serde(default)]
    pub shadow_samples: u64,
    /// With plant replicas: later copies that differed from the first copy of their sample (in
    /// the step or the state; the two plants take the same steps, so never expected).
    #[serde(default)]
    pub differing_copies: u64,
    /// How the trigger saw the flow: the plant's dense output, or an interpolant it built from
    /// bare samples (the least exact of any sample; `null` before the first).
    #[serde(default)]
    pub interpolation: Option<etic_model::Interpolation>,
    /// The plant as its samples showed it: what stands for the plant's own report when the plant
    /// is a process of the user's own.
    #[serde(default)]
    pub plant_seen: crate::plant_seen::PlantSeen,
    /// The samples checked against the plant's declared `f`: how many, and the first that
    /// drifted from it (see [`crate::drift`]).
    #[serde(default)]
    pub drift: crate::drift::DriftReport,
}

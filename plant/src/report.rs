//! The plant's part of its process report: what only the plant knows of a run.

use etic_common::ipc::journal::AppliedImpulse;
use serde::{Deserialize, Serialize};

/// The plant's part of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantPart {
    /// Every impulse applied.
    pub impulses: Vec<AppliedImpulse>,
    /// `V` at the end.
    pub final_norm: f64,
    /// Model time reached.
    pub final_time: f64,
    /// `max V/(a e^{-bt})` over step ends and impulses, and where.
    pub envelope_ratio: f64,
    /// Where the envelope ratio peaked.
    pub envelope_t: f64,
    /// Largest `V` in the first and second half of the horizon.
    pub half_peaks: [f64; 2],
    /// Samples published.
    pub samples: u64,
    /// Integrator steps.
    pub steps: u64,
    /// Whether `V` diverged (the run stops).
    pub diverged: bool,
    /// Largest lag of the plant behind the model clock when publishing [model s].
    pub max_lag: f64,
    /// With replicas: later copies of impulses already applied, dropped.
    #[serde(default)]
    pub duplicate_impulses: u64,
    /// With replicas: samples discarded for a trigger replica whose queue was full.
    #[serde(default)]
    pub samples_discarded: u64,
}

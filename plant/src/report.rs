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
    /// Groups of steps published together at the last one's due (`crate::group`).
    #[serde(default)]
    pub groups: u64,
    /// The most steps in one group.
    #[serde(default)]
    pub longest_group: u64,
    /// The model time the longest group (by model time) covered [model s].
    #[serde(default)]
    pub longest_group_span: f64,
    /// Whether `V` diverged (the run stops).
    pub diverged: bool,
    /// Largest lag of the plant behind the model clock when publishing [model s].
    pub max_lag: f64,
    /// With replicas: later copies of impulses already applied, dropped.
    #[serde(default)]
    pub duplicate_impulses: u64,
    /// With replicas: samples discarded for a receiver whose queue was full.
    #[serde(default)]
    pub samples_discarded: u64,
    /// Messages an observer (a recorder, a watcher) missed, its queue full: dropped for it alone.
    #[serde(default)]
    pub observer_drops: u64,
    /// The shadow's counts (`plant.1` of `--plant-replicas 2`; absent for the plant itself).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shadow: Option<ShadowCounts>,
}

/// What the plant's shadow did besides publishing samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ShadowCounts {
    /// Times it went on from a sample of the plant (its start and once per impulse).
    pub follows: u64,
    /// Events it held for, publishing nothing until the plant's sample showed the impulse.
    pub holds: u64,
    /// Impulses the plant applied before the shadow saw their event: samples it had published
    /// past the impulse were not the plant's (counted, never expected on a loop on time).
    pub overruns: u64,
}

impl PlantPart {
    /// Counts one group of steps integrated together.
    pub(crate) fn count_group<const N: usize>(&mut self, group: &[crate::group::Step<N>]) {
        let (Some(first), Some(last)) = (group.first(), group.last()) else {
            return;
        };
        self.groups += 1;
        self.longest_group = self.longest_group.max(group.len() as u64);
        let span = last.segment.t1 - first.segment.t0;
        self.longest_group_span = self.longest_group_span.max(span);
    }

    /// A part with nothing in it yet.
    pub fn empty() -> Self {
        PlantPart {
            impulses: Vec::new(),
            final_norm: 0.0,
            final_time: 0.0,
            envelope_ratio: f64::NEG_INFINITY,
            envelope_t: 0.0,
            half_peaks: [0.0; 2],
            samples: 0,
            steps: 0,
            groups: 0,
            longest_group: 0,
            longest_group_span: 0.0,
            diverged: false,
            max_lag: f64::NEG_INFINITY,
            duplicate_impulses: 0,
            samples_discarded: 0,
            observer_drops: 0,
            shadow: None,
        }
    }
}

//! The latency of each hop from the processes' histograms, replicas' pooled from above.

use super::sections::Latency;
use crate::launch::LaunchOutcome;
use etic_common::ipc::latency::LatencySummary;
use etic_spec::role::Role;

/// Every latency histogram the processes reported, keyed `process.name` (`trigger.state`, with
/// replicas `trigger.1.state`).
pub(super) fn histograms(
    launched: &LaunchOutcome,
) -> std::collections::BTreeMap<String, LatencySummary> {
    let mut histograms = std::collections::BTreeMap::new();
    for c in &launched.children {
        if let Some(r) = &c.report {
            for (name, summary) in &r.latency {
                histograms.insert(format!("{}.{name}", c.name), *summary);
            }
        }
    }
    histograms
}

impl Latency {
    /// The latency of each hop, from the histograms of the processes that measure it; with
    /// replicas, both replicas' figures together (see [`upper_bound`]).
    pub(super) fn of(
        histograms: &std::collections::BTreeMap<String, LatencySummary>,
        settings: &etic_common::ipc::run::RunSettings,
    ) -> Self {
        let hist = |role: Role, name: &str| {
            let per_replica: Vec<LatencySummary> = (0..settings.replicas_of(role))
                .filter_map(|i| {
                    let process = settings.process_name(role, i);
                    histograms.get(&format!("{process}.{name}")).copied()
                })
                .collect();
            upper_bound(&per_replica)
        };
        Self {
            state: hist(Role::Trigger, "state"),
            snapshot: hist(Role::Actuator, "snapshot"),
            impulse: hist(Role::Plant, "impulse"),
            fire_error: hist(Role::Actuator, "fire_error"),
            applied_fire_error: hist(Role::Plant, "fire_error"),
            detection_lag: hist(Role::Trigger, "detection_lag"),
            // A plant of the user's own reports none: the trigger's reading of its samples.
            publish_lag: hist(Role::Plant, "publish_lag")
                .or_else(|| hist(Role::Trigger, "plant_publish_lag")),
        }
    }
}

/// Replicas' summaries of one hop as one: counts added, and each quantile the larger of the
/// replicas' (a quantile of the pooled values lies between the replicas' own, so this bounds it
/// from above; the summaries keep no histogram to pool exactly). One summary is itself.
pub(super) fn upper_bound(summaries: &[LatencySummary]) -> Option<LatencySummary> {
    summaries.iter().copied().reduce(|a, b| LatencySummary {
        count: a.count + b.count,
        p50: a.p50.max(b.p50),
        p90: a.p90.max(b.p90),
        p99: a.p99.max(b.p99),
        p999: a.p999.max(b.p999),
        p9999: a.p9999.max(b.p9999),
        max: a.max.max(b.max),
        min: a.min.min(b.min),
    })
}

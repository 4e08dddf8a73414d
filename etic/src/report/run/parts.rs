//! What the plant and the trigger did over all their lives, from their reports or, where the
//! last life died before printing one, from their journals.

use crate::launch::LaunchOutcome;
use etic_common::ipc::journal::AppliedImpulse;
use etic_plant::report::PlantPart;
use etic_spec::role::Role;
use etic_trigger::report::TriggerPart;

/// What the plant and the trigger did over all their lives, from their reports or, where the
/// last life died before printing one, from their journals.
pub(super) struct Parts {
    pub(super) plant: Option<PlantPart>,
    pub(super) trigger: Option<TriggerPart>,
    /// The impulses the plant applied.
    pub(super) applied: Vec<AppliedImpulse>,
    /// Model time the plant stopped (0 if it never started the clock).
    pub(super) final_time: f64,
    /// The run's plant replicas.
    pub(super) plant_replicas: u32,
}

impl Parts {
    pub(super) fn of(
        launched: &LaunchOutcome,
        settings: &etic_common::ipc::run::RunSettings,
    ) -> Self {
        let replicas = settings.replicas;
        // A restarted process takes over its predecessors' journal, so its report covers all
        // lives.
        // The plant's shadow (replica 1) applies no impulse: the plant's figures are replica 0's.
        let report_of = |role: Role| {
            launched
                .children
                .iter()
                .rev()
                .find(|c| c.role == role && c.replica == 0 && c.report.is_some())
                .and_then(|c| c.report.as_ref())
        };
        // A role whose last life died before printing its report (killed by a signal, not
        // restarted) left its accounting only in its journal, which every life writes line by
        // line.
        let reported = |role: Role| {
            launched
                .children
                .iter()
                .rev()
                .find(|c| c.role == role && c.replica == 0)
                .is_some_and(|c| c.report.is_some())
        };
        let journal = &launched.journal;
        // A part that is not its role's shape (a binary of another build) counts as none.
        let part_of = |role: Role| {
            report_of(role)
                .and_then(|r| r.part.clone())
                .filter(|_| reported(role))
        };
        let plant: Option<PlantPart> =
            part_of(Role::Plant).and_then(|p| serde_json::from_value(p).ok());
        let trigger_part =
            || part_of(Role::Trigger).and_then(|p| serde_json::from_value::<TriggerPart>(p).ok());
        // A plant of the user's own prints no report etic reads: what the trigger saw in its
        // samples stands for it.
        let plant = match &launched.plant_command {
            Some(_) => trigger_part()
                .map(|t| t.plant_seen)
                .filter(|seen| seen.samples > 0)
                .map(plant_part_of),
            None => plant,
        };
        let from_journal = || {
            (!journal.events.is_empty()).then(|| TriggerPart {
                events: journal.events.clone(),
                missed_impulses: journal.missed,
                ..TriggerPart::default()
            })
        };
        // Replicas publish copies of the same events: their journals, merged by event number,
        // hold each once, as first published.
        let trigger = if replicas > 1 {
            from_journal().map(|mut t| {
                t.events.sort_by_key(|e| e.k);
                t
            })
        } else {
            trigger_part().or_else(from_journal)
        };
        let applied = plant
            .as_ref()
            .map_or_else(|| journal.applied.clone(), |p| p.impulses.clone());
        // Where the plant died, an impulse is lost only if its deadline passed while the plant
        // ran.
        let final_time = plant
            .as_ref()
            .map(|p| p.final_time)
            .or(journal.plant_ended_at)
            .unwrap_or(0.0);
        Self {
            plant,
            trigger,
            applied,
            final_time,
            plant_replicas: settings.plant_replicas,
        }
    }
}

/// The plant's part as the trigger saw it in the samples.
pub(super) fn plant_part_of(seen: etic_trigger::plant_seen::PlantSeen) -> PlantPart {
    PlantPart {
        impulses: seen.impulses,
        final_norm: seen.final_norm,
        final_time: seen.final_time,
        envelope_ratio: seen.envelope_ratio,
        envelope_t: seen.envelope_t,
        half_peaks: seen.half_peaks,
        samples: seen.samples,
        steps: seen.samples,
        diverged: seen.diverged,
        max_lag: seen.max_lag,
        ..PlantPart::empty()
    }
}

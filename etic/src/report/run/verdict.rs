//! Why the run stopped and the verdict against the theorem.

use super::events::min_inter_event;
use super::sections::{Accounting, RunEvent, RunStop, RunVerdict};
use crate::launch::LaunchOutcome;
use crate::report::GAP_TOLERANCE;
use etic_model::theory::{decayed, within_bound, Analysis};
use etic_plant::report::PlantPart;
use etic_spec::scenario::Scenario;

/// Why the run ended: interrupted, failed (naming the process), diverged, or at its horizon.
pub(super) fn run_stop(launched: &LaunchOutcome, plant: Option<&PlantPart>) -> RunStop {
    if launched.interrupted {
        RunStop::Interrupted {
            signal: launched.stop_signal,
        }
    } else if let Some(f) = &launched.failure {
        RunStop::Failed { message: f.clone() }
    } else if plant.is_some_and(|p| p.diverged) {
        RunStop::Diverged
    } else {
        RunStop::Horizon
    }
}

/// The verdict against the theorem: its premise (every impulse within `tau_max`) and what it
/// promises (no Zeno, the envelope, decay), for a run that completed.
pub(super) fn verdict(
    s: &Scenario,
    analysis: &Analysis,
    (plant, drift): (
        Option<&PlantPart>,
        Option<&etic_trigger::drift::DriftReport>,
    ),
    events: &[RunEvent],
    accounting: &Accounting,
    stop: &RunStop,
    (max_delay, clock_uncertainty): (Option<f64>, Option<f64>),
) -> RunVerdict {
    // A lost impulse breaks the theorem's premise as much as a late one: both count.
    let violations = accounting.late + accounting.lost;
    let violations_with_late_snapshot = match analysis.tau_max {
        Some(tm) => events
            .iter()
            .filter(|e| {
                e.event.real_delay.is_some_and(|d| d >= tm)
                    && e.t_snapshot > e.event.t_event + s.tau
            })
            .count() as u64,
        None => 0,
    };
    let completed = *stop == RunStop::Horizon;
    let stable =
        completed && plant.is_some_and(|p| decayed(p.half_peaks) && p.final_time >= s.horizon);
    let envelope_ok =
        plant.is_some_and(|p| within_bound(p.envelope_ratio, analysis.envelope_factor));
    let zeno_free = min_inter_event(events)
        .is_none_or(|g| g >= analysis.inter_event_bound * (1.0 - GAP_TOLERANCE));
    let admissible = analysis.admissible && violations == 0 && accounting.uncertain == 0 && stable;
    let follows_declared_f = drift.is_none_or(|d| d.first.is_none());
    RunVerdict {
        admissible,
        violations,
        violations_with_late_snapshot,
        tau_max: analysis.tau_max,
        max_delay,
        slack: analysis.tau_max.zip(max_delay).map(|(t, m)| t - m),
        clock_uncertainty,
        uncertain: accounting.uncertain,
        link_downs: None,
        zeno_free,
        envelope_ok,
        stable,
        completed,
        follows_declared_f,
        guarantee_held: admissible && zeno_free && envelope_ok && completed && follows_declared_f,
    }
}

#[cfg(test)]
mod tests {
    use super::super::events::accounting;
    use super::super::events::tests::one_of_each;
    use super::*;

    /// The plant of a run that decayed to the horizon within the envelope.
    fn settled(s: &Scenario) -> PlantPart {
        PlantPart {
            final_time: s.horizon,
            half_peaks: [1.0, 0.5],
            envelope_ratio: 0.5,
            ..PlantPart::empty()
        }
    }

    #[test]
    fn a_late_or_lost_impulse_is_a_violation_and_the_guarantee_does_not_hold() {
        let (s, analysis, events) = one_of_each();
        let a = accounting(&events, None);
        let plant = settled(&s);
        let max = Some(analysis.tau_max.unwrap() + 0.01);
        let stop = RunStop::Horizon;
        let v = verdict(
            &s,
            &analysis,
            (Some(&plant), None),
            &events,
            &a,
            &stop,
            (max, None),
        );
        assert_eq!(v.violations, 2);
        // The late impulse's snapshot was published 1 ms after its event, well before `tau`.
        assert_eq!(v.violations_with_late_snapshot, 0);
        assert!(v.completed && v.stable && v.envelope_ok && v.zeno_free);
        assert!(!v.admissible && !v.guarantee_held);
        assert!(v.slack.unwrap() < 0.0, "{v:?}");
    }

    #[test]
    fn only_events_on_time_to_the_horizon_hold_the_guarantee() {
        let (s, analysis, events) = one_of_each();
        let on_time = vec![events[0]];
        let a = accounting(&on_time, None);
        let plant = settled(&s);
        let judge = |plant: &PlantPart, stop: &RunStop| {
            let max = Some(s.tau);
            verdict(
                &s,
                &analysis,
                (Some(plant), None),
                &on_time,
                &a,
                stop,
                (max, None),
            )
        };
        let v = judge(&plant, &RunStop::Horizon);
        assert!(v.admissible && v.guarantee_held, "{v:?}");
        assert_eq!(v.slack, Some(analysis.tau_max.unwrap() - s.tau));
        // Stopped early, or not decaying: not stable, so not held.
        let failed = RunStop::Failed {
            message: "x".into(),
        };
        assert!(!judge(&plant, &failed).guarantee_held);
        let growing = PlantPart {
            half_peaks: [0.5, 1.0],
            ..settled(&s)
        };
        assert!(!judge(&growing, &RunStop::Horizon).stable);
        let outside = PlantPart {
            envelope_ratio: analysis.envelope_factor * 2.0,
            ..settled(&s)
        };
        let v = judge(&outside, &RunStop::Horizon);
        assert!(!v.envelope_ok && !v.guarantee_held, "{v:?}");
    }
}

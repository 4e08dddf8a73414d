//! Every event of the run matched with the impulse the plant applied for it, its outcome,
//! the replicas that carried it, and what follows from them: the accounting, the spread of
//! the real delays, the shortest gap, the plant's shadow.

use super::network::ClockUncertainty;
use super::parts::Parts;
use super::sections::{Accounting, EventOutcome, RealDelay, ReplicaRecord, RunEvent, ShadowReport};
use crate::launch::LaunchOutcome;
use etic_common::ipc::journal::AppliedImpulse;
use etic_model::theory::Analysis;
use etic_plant::report::PlantPart;
use etic_spec::role::Role;
use etic_spec::scenario::Scenario;
use etic_trigger::report::TriggerPart;

/// Every event the trigger detected, matched with the impulse the plant applied for it.
pub(super) fn run_events(
    s: &Scenario,
    analysis: &Analysis,
    parts: &Parts,
    journal: &crate::launch::JournalAccounting,
    uncertainty: Option<&ClockUncertainty>,
) -> Vec<RunEvent> {
    let deadline = etic_trigger::Trigger::default_impulse_deadline(s.tau, analysis.tau_max);
    let Some(trigger) = &parts.trigger else {
        return Vec::new();
    };
    // Each event's copies, by the time each trigger replica published it: once, not per event.
    let mut copies = std::collections::HashMap::<u64, Vec<(u32, f64)>>::new();
    for (replica, e) in &journal.copies {
        copies
            .entry(e.k)
            .or_default()
            .push((*replica, e.t_published));
    }
    for published in copies.values_mut() {
        published.sort_by(|a, b| a.1.total_cmp(&b.1));
    }
    trigger
        .events
        .iter()
        .map(|e| {
            let imp = parts.applied.iter().find(|a| a.k == e.k);
            let doubt = imp
                .zip(uncertainty)
                .map(|(a, u)| u.of_impulse(a.k, a.t_apply));
            RunEvent {
                clock_uncertainty: doubt,
                event: crate::closed_loop::simulate::EventRecord {
                    k: e.k,
                    t_event: e.t_event,
                    t_impulse: imp.map(|a| a.t_apply),
                    norm_at_event: e.norm_at_event,
                    norm_before_impulse: imp.map(|a| a.norm_before),
                    norm_after_impulse: imp.map(|a| a.norm_after),
                    real_delay: imp.map(|a| a.real_delay),
                },
                t_snapshot: e.t_published,
                replicas: replica_record(copies.get(&e.k), imp).map(|r| ReplicaRecord {
                    plant_replica: (parts.plant_replicas > 1).then_some(e.plant_replica),
                    ..r
                }),
                outcome: match (imp, analysis.tau_max) {
                    (Some(a), Some(tm)) if a.real_delay < tm => {
                        if a.real_delay + doubt.unwrap_or(0.0) < tm {
                            EventOutcome::OnTime
                        } else {
                            EventOutcome::Uncertain
                        }
                    }
                    (Some(_), _) => EventOutcome::Late,
                    // Lost once the trigger would have given up on it inside the run; an
                    // impulse still on its way when the plant stopped is pending.
                    (None, _) if e.t_event + deadline <= parts.final_time => EventOutcome::Lost,
                    (None, _) => EventOutcome::Pending,
                },
            }
        })
        .collect()
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Which replicas carried an event (`None` without replicas): of its `copies` (trigger replica
/// and publication time, earliest first) the first, and the actuator replica whose impulse
/// `applied` is.
pub(super) fn replica_record(
    copies: Option<&Vec<(u32, f64)>>,
    applied: Option<&AppliedImpulse>,
) -> Option<ReplicaRecord> {
    let copies = copies?;
    let (first, t_first) = *copies.first()?;
    Some(ReplicaRecord {
        trigger_replica: first,
        trigger_trailed_by: copies
            .iter()
            .find(|(r, _)| *r != first)
            .map(|(_, t)| t - t_first),
        actuator_replica: applied.map(|a| a.replica),
        actuator_trailed_by: applied.and_then(|a| a.other_trailed_by),
        plant_replica: None,
    })
}

/// What the plant's shadow did (`None` without one): its own counts, and from the triggers'
/// reports (every life's) how often its copy came first.
pub(super) fn shadow_report(launched: &LaunchOutcome, events: &[RunEvent]) -> Option<ShadowReport> {
    let part = |c: &crate::launch::ChildOutcome| c.report.as_ref().and_then(|r| r.part.clone());
    let shadow: PlantPart = launched
        .children
        .iter()
        .rev()
        .filter(|c| c.role == Role::Plant && c.replica == 1)
        .find_map(|c| part(c).and_then(|p| serde_json::from_value(p).ok()))?;
    let triggers: Vec<TriggerPart> = launched
        .children
        .iter()
        .filter(|c| c.role == Role::Trigger)
        .filter_map(|c| part(c).and_then(|p| serde_json::from_value(p).ok()))
        .collect();
    Some(ShadowReport {
        samples: shadow.samples,
        counts: shadow.shadow.unwrap_or_default(),
        samples_first: triggers.iter().map(|t| t.shadow_samples).sum(),
        events_revealed: events
            .iter()
            .filter(|e| e.replicas.and_then(|r| r.plant_replica) == Some(1))
            .count() as u64,
        differing_copies: triggers.iter().map(|t| t.differing_copies).sum(),
        stale_samples: triggers.iter().map(|t| t.stale_samples).sum(),
    })
}

/// The spread of the realised delays (`None` when no impulse was applied).
pub(super) fn real_delay(applied: &[AppliedImpulse]) -> Option<RealDelay> {
    let mut delays: Vec<f64> = applied.iter().map(|a| a.real_delay).collect();
    delays.sort_by(f64::total_cmp);
    (!delays.is_empty()).then(|| RealDelay {
        min: delays[0],
        p50: quantile(&delays, 0.5),
        p99: quantile(&delays, 0.99),
        max: delays[delays.len() - 1],
    })
}

/// The events counted by outcome.
pub(super) fn accounting(events: &[RunEvent], trigger: Option<&TriggerPart>) -> Accounting {
    let count = |o: EventOutcome| events.iter().filter(|e| e.outcome == o).count() as u64;
    Accounting {
        events: events.len() as u64,
        on_time: count(EventOutcome::OnTime),
        late: count(EventOutcome::Late),
        uncertain: count(EventOutcome::Uncertain),
        lost: count(EventOutcome::Lost),
        pending: count(EventOutcome::Pending),
        max_late_delay: events
            .iter()
            .filter(|e| e.outcome == EventOutcome::Late)
            .filter_map(|e| e.event.real_delay)
            .reduce(f64::max),
        re_armed: trigger.map_or(0, |t| t.missed_impulses),
    }
}

/// The shortest gap between two events in a row.
pub(super) fn min_inter_event(events: &[RunEvent]) -> Option<f64> {
    events
        .windows(2)
        .map(|w| w[1].event.t_event - w[0].event.t_event)
        .fold(None, |m: Option<f64>, g| Some(m.map_or(g, |m| m.min(g))))
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use etic_common::ipc::journal::DetectedEvent;
    use etic_spec::scenario::ScenarioArgs;

    pub(in crate::report::run) fn paper() -> (Scenario, Analysis) {
        let s = ScenarioArgs::default().validate().unwrap();
        let analysis = s.analysis();
        (s, analysis)
    }

    pub(in crate::report::run) fn detected(k: u64, t_event: f64) -> DetectedEvent {
        DetectedEvent {
            k,
            t_event,
            norm_at_event: 0.1,
            t_published: t_event + 0.001,
            plant_replica: 0,
        }
    }

    pub(in crate::report::run) fn applied(k: u64, t_event: f64, delay: f64) -> AppliedImpulse {
        AppliedImpulse {
            k,
            t_event,
            t_apply: t_event + delay,
            real_delay: delay,
            norm_before: 0.1,
            norm_after: 0.05,
            replica: 0,
            other_trailed_by: None,
        }
    }

    fn trigger_of(events: Vec<DetectedEvent>) -> TriggerPart {
        TriggerPart {
            events,
            missed_impulses: 2,
            ..TriggerPart::default()
        }
    }

    /// Five events, one of each outcome: on time, late, uncertain (on time by less than the
    /// clock's uncertainty), lost (its deadline passed while the plant ran), pending (still on
    /// its way when the plant stopped at 100).
    pub(in crate::report::run) fn one_of_each() -> (Scenario, Analysis, Vec<RunEvent>) {
        let (s, analysis) = paper();
        let tau_max = analysis.tau_max.unwrap();
        let parts = Parts {
            plant: None,
            trigger: Some(trigger_of(
                [1.0, 2.0, 3.0, 4.0, 99.99]
                    .iter()
                    .enumerate()
                    .map(|(i, &t)| detected(i as u64 + 1, t))
                    .collect(),
            )),
            applied: vec![
                applied(1, 1.0, s.tau),
                applied(2, 2.0, tau_max + 0.01),
                applied(4, 4.0, tau_max - 0.001),
            ],
            final_time: 100.0,
            plant_replicas: 1,
        };
        // 2 ms of model time of doubt on impulse 4, at speed 1.
        let doubt = ClockUncertainty {
            at_exchange_ns: 0.0,
            drift_ppm: 0.0,
            exchange_t: 0.0,
            speed: 1.0,
            per_impulse: [(4, 2e6)].into_iter().collect(),
        };
        let journal = crate::launch::JournalAccounting::default();
        let events = run_events(&s, &analysis, &parts, &journal, Some(&doubt));
        (s, analysis, events)
    }

    #[test]
    fn each_event_gets_the_outcome_its_impulse_and_deadline_give() {
        let (_, _, events) = one_of_each();
        let outcomes: Vec<_> = events.iter().map(|e| e.outcome).collect();
        use EventOutcome::*;
        assert_eq!(outcomes, [OnTime, Late, Lost, Uncertain, Pending]);
        assert_eq!(events[3].clock_uncertainty, Some(0.002));
        assert_eq!(events[0].clock_uncertainty, Some(0.0));
        assert!(events[2].event.real_delay.is_none() && events[4].event.t_impulse.is_none());
        assert_eq!(events[1].t_snapshot, 2.001);
        // Without replicas no event names one.
        assert!(events.iter().all(|e| e.replicas.is_none()));
    }

    #[test]
    fn the_accounting_counts_each_outcome_once_and_the_largest_late_delay() {
        let (_, analysis, events) = one_of_each();
        let trigger = trigger_of(Vec::new());
        let a = accounting(&events, Some(&trigger));
        let counts = (a.events, a.on_time, a.late, a.uncertain, a.lost, a.pending);
        assert_eq!(counts, (5, 1, 1, 1, 1, 1));
        assert_eq!(a.max_late_delay, Some(analysis.tau_max.unwrap() + 0.01));
        assert_eq!(a.re_armed, 2);
        assert_eq!(accounting(&[], None).max_late_delay, None);
    }

    #[test]
    fn the_real_delays_spread_and_the_shortest_gap_come_from_what_was_applied() {
        let delays: Vec<AppliedImpulse> = (0..100)
            .map(|i| applied(i, i as f64, 0.05 + i as f64 * 1e-4))
            .collect();
        let d = real_delay(&delays).unwrap();
        assert_eq!((d.min, d.max), (0.05, 0.05 + 99e-4));
        assert!((d.p50 - (0.05 + 50e-4)).abs() < 1e-12, "{d:?}");
        assert!((d.p99 - (0.05 + 98e-4)).abs() < 1e-12, "{d:?}");
        assert!(real_delay(&[]).is_none());
        let (_, _, events) = one_of_each();
        assert_eq!(min_inter_event(&events), Some(1.0));
        assert_eq!(min_inter_event(&events[..1]), None);
    }

    #[test]
    fn a_replicated_event_names_its_first_copy_and_the_actuator_whose_impulse_landed() {
        let copies = vec![(1, 2.0), (0, 2.0005)];
        let impulse = AppliedImpulse {
            replica: 1,
            other_trailed_by: Some(0.0002),
            ..applied(7, 2.0, 0.05)
        };
        let r = replica_record(Some(&copies), Some(&impulse)).unwrap();
        assert_eq!((r.trigger_replica, r.actuator_replica), (1, Some(1)));
        assert!(
            (r.trigger_trailed_by.unwrap() - 0.0005).abs() < 1e-12,
            "{r:?}"
        );
        assert_eq!(r.actuator_trailed_by, Some(0.0002));
        // One copy only: nothing trailed it; no impulse: no actuator.
        let alone = replica_record(Some(&vec![(0, 2.0)]), None).unwrap();
        assert_eq!(
            (alone.trigger_trailed_by, alone.actuator_replica),
            (None, None)
        );
        assert!(replica_record(None, Some(&impulse)).is_none());
    }
}

//! The run as its journals tell it while it goes: the plant's and the triggers' journals followed
//! line by line, for the launcher's live status and the accounting that survives a process
//! killed before it printed its report.

use etic_common::ipc::clock::ModelClock;
use etic_common::ipc::journal::{AppliedImpulse, DetectedEvent, JournalRecord, JournalTail};
use etic_spec::role::Role;
use std::path::Path;

/// What a running loop has done so far, read from its journals as they grow.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LiveStatus {
    /// Model time now (0 before the plant has started the clock).
    pub model_time: f64,
    /// Events the trigger published.
    pub events: u64,
    /// Impulses the plant applied.
    pub impulses: u64,
    /// The largest real delay so far.
    pub max_delay: Option<f64>,
}

/// The accounting as the journals hold it: what the roles wrote line by line, which survives a
/// process killed before it could print its report.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct JournalAccounting {
    /// Every event the trigger journalled, over all its lives; with replicas, each event once,
    /// as the replica that published it first journalled it.
    pub events: Vec<DetectedEvent>,
    /// With replicas: every copy of every event, by the trigger replica that journalled it.
    pub copies: Vec<(u32, DetectedEvent)>,
    /// Every impulse the plant journalled as applied, over all its lives.
    pub applied: Vec<AppliedImpulse>,
    /// Impulses the trigger gave up on.
    pub missed: u64,
    /// Model time the plant's last life ended (`None` if it never started the clock).
    pub plant_ended_at: Option<f64>,
}

/// Follows the plant's and the triggers' journals: the launcher's status and accounting as the
/// run goes, and what `etic watch` counts of a run it attached to late.
pub(crate) struct JournalWatch {
    plant: JournalTail,
    /// Each trigger replica's journal.
    triggers: Vec<(u32, JournalTail)>,
    pub(super) clock: Option<ModelClock>,
    pub(super) status: LiveStatus,
    pub(super) journal: JournalAccounting,
}

impl JournalWatch {
    /// Follows, from their start, the journals of the run of `settings` in its directory `dir`.
    pub(crate) fn new(dir: &Path, settings: &etic_spec::settings::RunSettings) -> Self {
        let journal_of = |role, replica| {
            let name = settings.process_name(role, replica);
            dir.join(etic_common::ipc::journal::journal_file_name(&name))
        };
        Self {
            plant: JournalTail::new(journal_of(Role::Plant, 0)),
            triggers: (0..settings.replicas)
                .map(|i| (i, JournalTail::new(journal_of(Role::Trigger, i))))
                .collect(),
            clock: None,
            status: LiveStatus::default(),
            journal: JournalAccounting::default(),
        }
    }

    /// What the journals held at the last [`poll`](Self::poll).
    pub(crate) fn status(&self) -> &LiveStatus {
        &self.status
    }

    /// Whether the plant's journal was found at the last [`poll`](Self::poll) (a plant of the
    /// user's own keeps none, so the impulses it applied are not in the journals).
    pub(crate) fn plant_journals(&self) -> bool {
        self.plant.found()
    }

    /// Reads what the journals gained since the last call.
    pub(crate) fn poll(&mut self) {
        for record in self.plant.poll() {
            match record {
                JournalRecord::Start { epoch_ns, speed } => {
                    self.clock = Some(ModelClock { epoch_ns, speed })
                }
                JournalRecord::Applied { impulse, .. } => {
                    let d = impulse.real_delay;
                    self.status.max_delay = Some(self.status.max_delay.map_or(d, |m| m.max(d)));
                    self.journal.applied.push(impulse);
                }
                _ => {}
            }
        }
        let replicated = self.triggers.len() > 1;
        for (replica, tail) in &mut self.triggers {
            for record in tail.poll() {
                match record {
                    // A plant of the user's own keeps no journal: the trigger journals the
                    // clock its first sample carried.
                    JournalRecord::Start { epoch_ns, speed } => {
                        self.clock.get_or_insert(ModelClock { epoch_ns, speed });
                    }
                    JournalRecord::Event { event } => {
                        if replicated {
                            self.journal.copies.push((*replica, event));
                        }
                        self.journal.add_event(event);
                    }
                    JournalRecord::Missed { total } => {
                        self.journal.missed = self.journal.missed.max(total)
                    }
                    _ => {}
                }
            }
        }
        // The status counts what the journals hold, so the two can never disagree.
        self.status.events = self.journal.events.len() as u64;
        self.status.impulses = self.journal.applied.len() as u64;
        if let Some(c) = self.clock {
            self.status.model_time = c.now().max(0.0);
        }
    }
}

impl JournalAccounting {
    /// Adds an event journalled by a trigger: a replica's copy of an event already in counts
    /// once, published when its first copy was.
    fn add_event(&mut self, event: DetectedEvent) {
        match self.events.iter_mut().rev().find(|e| e.k == event.k) {
            Some(known) => known.t_published = known.t_published.min(event.t_published),
            None => self.events.push(event),
        }
    }
}

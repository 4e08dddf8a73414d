//! The event triggers as pure state machines: each looks at the plant's flow one dense segment at a
//! time and says when the next controller snapshot is due. No clock, no transport: the one-process
//! simulation and the trigger process drive the same code.

mod continuous;
pub mod drift;
mod periodic;
pub mod plant_seen;
pub mod process;
pub mod report;
pub mod sampled;

pub use continuous::Etm1;
pub use periodic::{GridAnchor, PeriodicTrigger, SampleGrid, TimeTriggered};

use etic_model::theory::{ThresholdLine, TriggerKind};
use etic_model::{DenseSegment, State};

/// An event: the time `t_k` and the state `x(t_k)` the snapshot is taken from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection<const N: usize> {
    /// The event time `t_k`.
    pub t: f64,
    /// The state at the event time.
    pub x: State<N>,
}

/// Any of the four rules, chosen at run time.
#[derive(Debug, Clone, PartialEq)]
pub enum Rule {
    /// Continuous detection.
    Etm1(Etm1),
    /// Periodic detection: ETM2 on the global grid, ETM3 restarting at each impulse.
    Periodic(PeriodicTrigger),
    /// Fixed-period impulses.
    Tt(TimeTriggered),
}

impl Rule {
    /// The rule of `kind`; `delta` matters to ETM2/ETM3 and `period` to the time-triggered loop.
    pub fn new(kind: TriggerKind, line: ThresholdLine, delta: f64, period: f64) -> Self {
        match kind {
            TriggerKind::Etm1 => Self::Etm1(Etm1::new(line)),
            TriggerKind::Etm2 => {
                Self::Periodic(PeriodicTrigger::new(line, delta, GridAnchor::Global))
            }
            TriggerKind::Etm3 => {
                Self::Periodic(PeriodicTrigger::new(line, delta, GridAnchor::FromImpulse))
            }
            TriggerKind::Tt => Self::Tt(TimeTriggered::new(period)),
        }
    }

    /// Which trigger this is.
    pub fn kind(&self) -> TriggerKind {
        match self {
            Self::Etm1(_) => TriggerKind::Etm1,
            Self::Periodic(p) => match p.anchor() {
                GridAnchor::Global => TriggerKind::Etm2,
                GridAnchor::FromImpulse => TriggerKind::Etm3,
            },
            Self::Tt(_) => TriggerKind::Tt,
        }
    }

    /// Looks at the flow on `segment` from where monitoring stands and returns the first event in
    /// it. Call again on the same segment to look for a further event after the one returned.
    ///
    /// Sampled triggers take a grid time lying on the segment's end (within rounding) as belonging
    /// to the next segment, which starts with the post-impulse state if an impulse lands there:
    /// that is the paper's right continuity.
    pub fn inspect<const N: usize, const K: usize>(
        &mut self,
        segment: &DenseSegment<N, K>,
        lyapunov: impl Fn(&State<N>) -> f64,
    ) -> Option<Detection<N>> {
        match self {
            Self::Etm1(t) => t.inspect(segment, lyapunov),
            Self::Periodic(t) => t.inspect(segment, lyapunov),
            Self::Tt(t) => t.inspect(segment),
        }
    }

    /// The plant applied the awaited impulse at model time `t`: event triggers re-arm from there
    /// (the actual impulse time, which under real timing is later than `t_k + tau`).
    pub fn impulse_applied(&mut self, t: f64) {
        match self {
            Self::Etm1(tr) => tr.impulse_applied(t),
            Self::Periodic(tr) => tr.impulse_applied(t),
            Self::Tt(_) => {}
        }
    }

    /// Stops an event trigger monitoring until the next impulse, as after an event.
    pub fn rest(&mut self) {
        match self {
            Self::Etm1(t) => t.rest(),
            Self::Periodic(t) => t.rest(),
            Self::Tt(_) => {}
        }
    }

    /// Whether the trigger is monitoring (event triggers rest between an event and its impulse).
    pub fn is_armed(&self) -> bool {
        match self {
            Self::Etm1(t) => t.is_armed(),
            Self::Periodic(t) => t.is_armed(),
            Self::Tt(_) => true,
        }
    }

    /// Number of state samples the trigger has examined (for periodic triggers, grid points; for
    /// ETM1, evaluations of the interpolant).
    pub fn samples_examined(&self) -> u64 {
        match self {
            Self::Etm1(t) => t.samples_examined(),
            Self::Periodic(t) => t.samples_examined(),
            Self::Tt(t) => t.samples_examined(),
        }
    }

    /// The part of [`Self::samples_examined`] spent locating ETM1's crossings by root finding
    /// (0 for the other triggers, which find no roots).
    pub fn root_samples_examined(&self) -> u64 {
        match self {
            Self::Etm1(t) => t.root_samples_examined(),
            Self::Periodic(_) | Self::Tt(_) => 0,
        }
    }
}

/// A rule with the bookkeeping every event trigger needs: which event's impulse it waits for, and
/// when it stops waiting.
///
/// An event trigger rests between an event and its impulse. If the impulse never comes (lost on the
/// way, or the actuator is gone), waiting forever would leave the plant uncontrolled; so when
/// `impulse_deadline` of model time has passed since the event with no impulse applied, the
/// trigger counts it missed and re-arms from there. It re-arms rather than re-sending: a late
/// impulse may still arrive, and a re-sent snapshot would then jump the state twice.
#[derive(Debug, Clone, PartialEq)]
pub struct Trigger {
    rule: Rule,
    detections: u64,
    awaiting: Option<(u64, f64)>,
    impulse_deadline: f64,
    missed: u64,
}

impl Trigger {
    /// The trigger of `kind`, waiting for each impulse without a deadline.
    pub fn new(kind: TriggerKind, line: ThresholdLine, delta: f64, period: f64) -> Self {
        Self {
            rule: Rule::new(kind, line, delta, period),
            detections: 0,
            awaiting: None,
            impulse_deadline: f64::INFINITY,
            missed: 0,
        }
    }

    /// Gives up on an impulse `deadline` model seconds after its event.
    pub fn with_impulse_deadline(mut self, deadline: f64) -> Self {
        if deadline > 0.0 {
            self.impulse_deadline = deadline;
        }
        self
    }

    /// The deadline that etic uses: twice the larger of `tau` and `tau_max`, so that only an
    /// impulse far past the admissible delay counts as lost.
    pub fn default_impulse_deadline(tau: f64, tau_max: Option<f64>) -> f64 {
        2.0 * tau.max(tau_max.unwrap_or(tau)).max(1e-6)
    }

    /// Which trigger this is.
    pub fn kind(&self) -> TriggerKind {
        self.rule.kind()
    }

    fn is_event_trigger(&self) -> bool {
        self.kind() != TriggerKind::Tt
    }

    /// Looks at the flow on `segment` and returns the next event in it (see [`Rule::inspect`]);
    /// the event number is [`Self::detections`] afterwards.
    pub fn inspect<const N: usize, const K: usize>(
        &mut self,
        segment: &DenseSegment<N, K>,
        lyapunov: impl Fn(&State<N>) -> f64,
    ) -> Option<Detection<N>> {
        if let Some((_, waiting_since)) = self.awaiting {
            let give_up = waiting_since + self.impulse_deadline;
            if segment.t1 >= give_up {
                self.missed += 1;
                self.awaiting = None;
                self.rule.impulse_applied(give_up);
            }
        }
        let hit = self.rule.inspect(segment, lyapunov)?;
        self.detections += 1;
        if self.is_event_trigger() {
            self.awaiting = Some((self.detections, hit.t));
        }
        Some(hit)
    }

    /// The snapshot of the awaited event went out at model time `t`: the deadline runs from
    /// there, not from the event, because no impulse can come before its snapshot has gone out
    /// (a trigger that detects a crossing late, in samples it had queued or in a restarted
    /// life's history, must not give up on an impulse it has only just asked for).
    pub fn snapshot_sent(&mut self, t: f64) {
        if let Some((_, since)) = &mut self.awaiting {
            *since = since.max(t);
        }
    }

    /// The plant applied impulse `k` at model time `t`. An event trigger re-arms from there if it
    /// was waiting for that impulse; an impulse it already gave up on, or a duplicate, changes
    /// nothing.
    pub fn impulse_applied(&mut self, k: u64, t: f64) {
        if self.awaiting.is_some_and(|(awaited, _)| awaited == k) {
            self.awaiting = None;
            self.rule.impulse_applied(t);
        }
    }

    /// Takes over from a killed predecessor: `detections` events so far, `missed` impulses given
    /// up on, and the event whose impulse was still awaited (number, and when its snapshot went
    /// out), if any. The trigger
    /// rests until a sample shows that impulse applied or its deadline passes, so a restart never
    /// sends a second snapshot for an impulse that is still on its way.
    pub fn resume(&mut self, detections: u64, missed: u64, awaiting: Option<(u64, f64)>) {
        self.detections = detections;
        self.missed = missed;
        self.awaiting = awaiting.filter(|_| self.is_event_trigger());
        if self.awaiting.is_some() {
            self.rule.rest();
        }
    }

    /// A sample shows the plant applied impulse `k` at model time `t`, of an event this trigger
    /// never numbered: a replica that lost samples while it was stalled, whose peer detected the
    /// event. It takes the plant's numbering and re-arms from that impulse, so that its next event
    /// has the number its peer gives it and its copy is recognised as the same event. Returns
    /// whether it had fallen behind.
    pub fn catch_up(&mut self, k: u64, t: f64) -> bool {
        if k <= self.detections {
            return false;
        }
        self.detections = k;
        self.awaiting = None;
        self.rule.impulse_applied(t);
        true
    }

    /// Events detected so far.
    pub fn detections(&self) -> u64 {
        self.detections
    }

    /// Impulses given up on.
    pub fn missed_impulses(&self) -> u64 {
        self.missed
    }

    /// Whether the trigger is monitoring.
    pub fn is_armed(&self) -> bool {
        self.rule.is_armed()
    }

    /// State samples the rule examined.
    pub fn samples_examined(&self) -> u64 {
        self.rule.samples_examined()
    }

    /// The part of them spent on root finding (see [`Rule::root_samples_examined`]).
    pub fn root_samples_examined(&self) -> u64 {
        self.rule.root_samples_examined()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{abs, flat_line, linear_segment};

    #[test]
    fn a_lost_impulse_is_given_up_on_at_the_deadline() {
        let mut t =
            Trigger::new(TriggerKind::Etm1, flat_line(0.5), 0.0, 0.0).with_impulse_deadline(0.2);
        let hit = t.inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs).unwrap();
        assert_eq!(t.detections(), 1);
        // No impulse: before the deadline nothing is monitored...
        assert!(t
            .inspect(&linear_segment(hit.t, hit.t + 0.1, 0.9, 0.9), abs)
            .is_none());
        // ...after it, monitoring restarts at the deadline and finds V above the line there.
        let again = t
            .inspect(&linear_segment(hit.t + 0.1, hit.t + 0.3, 0.9, 0.9), abs)
            .unwrap();
        assert!((again.t - (hit.t + 0.2)).abs() < 1e-12);
        assert_eq!(t.missed_impulses(), 1);
        // The first impulse arriving late now changes nothing.
        t.impulse_applied(1, hit.t + 0.35);
        assert!(!t.is_armed());
        t.impulse_applied(2, hit.t + 0.4);
        assert!(t.is_armed());
    }

    #[test]
    fn a_resumed_trigger_waits_for_the_impulse_in_flight_then_numbers_on() {
        let mut t =
            Trigger::new(TriggerKind::Etm1, flat_line(0.5), 0.0, 0.0).with_impulse_deadline(0.5);
        t.resume(4, 1, Some((4, 2.0)));
        assert!(!t.is_armed());
        // V above the line, but impulse 4 is on its way: no second snapshot.
        assert!(t
            .inspect(&linear_segment(2.1, 2.2, 0.9, 0.9), abs)
            .is_none());
        t.impulse_applied(4, 2.25);
        let hit = t
            .inspect(&linear_segment(2.25, 2.4, 0.9, 0.9), abs)
            .unwrap();
        assert_eq!(hit.t, 2.25);
        assert_eq!(t.detections(), 5);
        assert_eq!(t.missed_impulses(), 1);
    }

    #[test]
    fn a_resumed_trigger_gives_up_on_a_lost_impulse_at_its_deadline() {
        let mut t =
            Trigger::new(TriggerKind::Etm3, flat_line(0.5), 0.1, 0.0).with_impulse_deadline(0.5);
        t.resume(2, 0, Some((2, 1.0)));
        assert!(t
            .inspect(&linear_segment(1.2, 1.4, 0.9, 0.9), abs)
            .is_none());
        let again = t.inspect(&linear_segment(1.4, 1.8, 0.9, 0.9), abs).unwrap();
        assert!(
            again.t >= 1.5,
            "monitoring restarts at the deadline, got {}",
            again.t
        );
        assert_eq!((t.detections(), t.missed_impulses()), (3, 1));
    }

    #[test]
    fn a_duplicate_impulse_does_not_re_arm_twice() {
        let mut t = Trigger::new(TriggerKind::Etm1, flat_line(0.5), 0.0, 0.0);
        t.inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs).unwrap();
        t.impulse_applied(1, 1.0);
        let hit = t.inspect(&linear_segment(1.0, 2.0, 0.9, 0.9), abs).unwrap();
        assert_eq!(hit.t, 1.0);
        t.impulse_applied(1, 1.05); // the duplicate of impulse 1
        assert!(!t.is_armed(), "still waiting for impulse 2");
    }

    #[test]
    fn a_replica_that_lost_an_event_takes_the_plants_numbering() {
        let mut t =
            Trigger::new(TriggerKind::Etm1, flat_line(0.5), 0.0, 0.0).with_impulse_deadline(0.5);
        t.inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs).unwrap();
        t.impulse_applied(1, 1.0);
        // Its peer numbered events 2 and 3 while it was stalled; the plant applied both.
        assert!(t.catch_up(3, 2.0));
        assert!(t.is_armed());
        let hit = t.inspect(&linear_segment(2.0, 2.5, 0.9, 0.9), abs).unwrap();
        assert_eq!(hit.t, 2.0);
        assert_eq!(t.detections(), 4);
        // A trigger that is not behind changes nothing.
        assert!(!t.catch_up(3, 2.6));
        assert!(!t.is_armed(), "still waiting for impulse 4");
    }
}

#[cfg(test)]
pub(crate) mod test_support {
    use etic_model::{DenseSegment, State};

    /// A segment whose interpolant is the straight line from `x0` at `t0` to `x1` at `t1`.
    pub fn linear_segment(t0: f64, t1: f64, x0: f64, x1: f64) -> DenseSegment<1> {
        DenseSegment {
            t0,
            t1,
            h: t1 - t0,
            coefficients: [
                State::<1>::new(x0),
                State::<1>::new(x1 - x0),
                State::<1>::zeros(),
                State::<1>::zeros(),
                State::<1>::zeros(),
            ],
        }
    }

    pub fn abs(x: &State<1>) -> f64 {
        x[0].abs()
    }

    /// A threshold that does not decay.
    pub fn flat_line(a: f64) -> etic_model::ThresholdLine {
        etic_model::ThresholdLine { a, b: 0.0 }
    }
}

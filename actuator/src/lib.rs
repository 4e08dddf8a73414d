//! The actuator's buffer as a pure state machine: controller snapshots held in fire-time order and
//! released each at its `t_k + tau`, never out of order, never dropped.

pub mod process;
pub mod report;

use etic_model::State;
use std::collections::VecDeque;

/// A controller snapshot waiting for its impulse time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Snapshot<const N: usize> {
    /// Event number `k`, from 1.
    pub k: u64,
    /// The event time `t_k`.
    pub t_event: f64,
    /// When the impulse is due: `t_k + tau`.
    pub fire_at: f64,
    /// The control `u_k = g(t_k, x(t_k))`.
    pub u: State<N>,
}

/// Snapshots ordered by `(fire_at, k)`.
#[derive(Debug, Clone, PartialEq)]
pub struct SnapshotBuffer<const N: usize> {
    pending: VecDeque<Snapshot<N>>,
    max_pending: usize,
    released: u64,
    last_released_fire: f64,
    late_arrivals: u64,
}

impl<const N: usize> Default for SnapshotBuffer<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> SnapshotBuffer<N> {
    /// An empty buffer.
    pub fn new() -> Self {
        Self {
            pending: VecDeque::new(),
            max_pending: 0,
            released: 0,
            last_released_fire: f64::NEG_INFINITY,
            late_arrivals: 0,
        }
    }

    /// Holds a snapshot until its fire time.
    ///
    /// Snapshots normally arrive in fire order, so insertion searches from the back.
    pub fn push(&mut self, snapshot: Snapshot<N>) {
        if snapshot.fire_at < self.last_released_fire {
            // It can no longer be released in order with the ones already gone; it is released
            // next, as late as it is, and counted.
            self.late_arrivals += 1;
        }
        let key = (snapshot.fire_at, snapshot.k);
        let at = self
            .pending
            .iter()
            .rposition(|s| (s.fire_at, s.k) <= key)
            .map_or(0, |i| i + 1);
        self.pending.insert(at, snapshot);
        self.max_pending = self.max_pending.max(self.pending.len());
    }

    /// When the earliest pending snapshot is due.
    pub fn next_fire_time(&self) -> Option<f64> {
        self.pending.front().map(|s| s.fire_at)
    }

    /// Releases the earliest snapshot if it is due at `now`.
    pub fn pop_due(&mut self, now: f64) -> Option<Snapshot<N>> {
        if self.pending.front()?.fire_at > now {
            return None;
        }
        let s = self.pending.pop_front()?;
        self.released += 1;
        self.last_released_fire = self.last_released_fire.max(s.fire_at);
        Some(s)
    }

    /// Snapshots waiting.
    pub fn len(&self) -> usize {
        self.pending.len()
    }

    /// Whether nothing is waiting.
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// The most snapshots that were ever waiting at once.
    pub fn max_pending(&self) -> usize {
        self.max_pending
    }

    /// Snapshots released so far.
    pub fn released(&self) -> u64 {
        self.released
    }

    /// Snapshots that arrived after a later-due one had already been released.
    pub fn late_arrivals(&self) -> u64 {
        self.late_arrivals
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn snap(k: u64, fire_at: f64) -> Snapshot<1> {
        Snapshot {
            k,
            t_event: fire_at - 0.05,
            fire_at,
            u: State::<1>::new(k as f64),
        }
    }

    #[test]
    fn releases_each_at_its_fire_time_in_order() {
        let mut buf = SnapshotBuffer::new();
        buf.push(snap(1, 1.0));
        buf.push(snap(2, 1.5));
        assert_eq!(buf.pop_due(0.99), None);
        assert_eq!(buf.pop_due(1.0).unwrap().k, 1);
        assert_eq!(buf.pop_due(1.2), None);
        assert_eq!(buf.next_fire_time(), Some(1.5));
        assert_eq!(buf.pop_due(2.0).unwrap().k, 2);
        assert!(buf.is_empty());
        assert_eq!(buf.released(), 2);
    }

    #[test]
    fn out_of_order_arrivals_are_released_in_fire_order() {
        let mut buf = SnapshotBuffer::new();
        for (k, t) in [(3, 3.0), (1, 1.0), (4, 4.0), (2, 2.0), (5, 2.0)] {
            buf.push(snap(k, t));
        }
        assert_eq!(buf.max_pending(), 5);
        let order: Vec<u64> = std::iter::from_fn(|| buf.pop_due(10.0))
            .map(|s| s.k)
            .collect();
        assert_eq!(order, vec![1, 2, 5, 3, 4]);
        assert_eq!(buf.late_arrivals(), 0);
    }

    #[test]
    fn never_drops_a_snapshot_under_load() {
        let mut buf = SnapshotBuffer::new();
        let mut released = Vec::new();
        let mut k = 0;
        for step in 0..1000 {
            let now = step as f64 * 0.01;
            for _ in 0..3 {
                k += 1;
                buf.push(snap(k, now + 0.05));
            }
            while let Some(s) = buf.pop_due(now) {
                released.push(s.k);
            }
        }
        while let Some(s) = buf.pop_due(f64::INFINITY) {
            released.push(s.k);
        }
        assert_eq!(released, (1..=k).collect::<Vec<_>>());
        // Right after a push: this step's three plus three from each of the 5 earlier steps still
        // inside the delay (6 when rounding keeps one more).
        assert!(
            (18..=21).contains(&buf.max_pending()),
            "{}",
            buf.max_pending()
        );
    }

    #[test]
    fn a_snapshot_arriving_after_its_successor_left_is_counted_late() {
        let mut buf = SnapshotBuffer::new();
        buf.push(snap(2, 2.0));
        assert_eq!(buf.pop_due(2.0).unwrap().k, 2);
        buf.push(snap(1, 1.0));
        assert_eq!(buf.late_arrivals(), 1);
        assert_eq!(buf.pop_due(2.0).unwrap().k, 1);
    }
}

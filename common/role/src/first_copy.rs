//! The first copy of each event wins: what a replicated run's actuators (snapshots from two
//! triggers) and plant (impulses from two actuators) keep, and what they count as dropped.

use std::collections::HashSet;

/// The events whose first copy has been taken.
#[derive(Debug, Clone, Default)]
pub struct FirstCopies {
    taken: HashSet<u64>,
    dropped: u64,
}

impl FirstCopies {
    /// Whether this copy of event `k` is its first (and is to be used); a later copy is counted
    /// and dropped.
    pub fn take(&mut self, k: u64) -> bool {
        let first = self.taken.insert(k);
        if !first {
            self.dropped += 1;
        }
        first
    }

    /// Marks event `k` as taken without a copy in hand: a restarted process taking over what its
    /// dead self had taken.
    pub fn mark_taken(&mut self, k: u64) {
        self.taken.insert(k);
    }

    /// Later copies dropped so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_first_copy_of_each_event_is_taken_and_the_rest_are_counted() {
        let mut copies = FirstCopies::default();
        assert!(copies.take(1));
        assert!(copies.take(2));
        assert!(!copies.take(1));
        assert!(!copies.take(2));
        assert!(!copies.take(2));
        // Out of order, as two replicas deliver: still the first of its event.
        assert!(copies.take(4));
        assert!(copies.take(3));
        assert_eq!(copies.dropped(), 3);
        copies.mark_taken(5);
        assert!(!copies.take(5));
        assert_eq!(copies.dropped(), 4);
    }
}

//! Model time and the clocks that drive it: one model clock for every process, and a manual clock
//! that tests advance by hand so no test sleeps to make time pass.

use std::cell::Cell;

/// A source of model time in seconds.
pub trait Clock {
    /// The current model time.
    fn now(&self) -> f64;
}

/// A clock that moves only when told to; for tests and the virtual-time simulation.
#[derive(Debug, Default)]
pub struct ManualClock {
    now: Cell<f64>,
}

impl ManualClock {
    /// A clock standing at `t`.
    pub fn at(t: f64) -> Self {
        Self { now: Cell::new(t) }
    }

    /// Moves the clock to `t`; model time never runs backwards, so earlier times are ignored.
    pub fn advance_to(&self, t: f64) {
        if t > self.now.get() {
            self.now.set(t);
        }
    }
}

impl Clock for ManualClock {
    fn now(&self) -> f64 {
        self.now.get()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn manual_clock_never_runs_backwards() {
        let clock = ManualClock::at(1.0);
        clock.advance_to(2.5);
        clock.advance_to(2.0);
        assert_eq!(clock.now(), 2.5);
    }
}

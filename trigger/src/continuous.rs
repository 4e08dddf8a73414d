//! ETM1: continuous detection, the exact first crossing of `V(x(t))` over `a e^{-bt}` located by
//! root finding on the integrator's dense output.

use crate::Detection;
use etic_model::roots::first_crossing_bracketed;
use etic_model::theory::ThresholdLine;
use etic_model::{DenseSegment, State};

/// Points at which each segment is probed before root finding. A crossing that goes up and back
/// down between two probes (a graze shorter than a quarter step) is not seen; at the default
/// tolerances a step is a few milliseconds of model time, far shorter than any excursion the
/// example produces.
const PROBES_PER_SEGMENT: usize = 4;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Monitoring {
    /// Watching from this model time on.
    From(f64),
    /// An event was detected; nothing is monitored until its impulse is applied.
    AwaitingImpulse,
}

/// Continuous event detection (eq. `ETM1`).
#[derive(Debug, Clone, PartialEq)]
pub struct Etm1 {
    line: ThresholdLine,
    monitoring: Monitoring,
    samples: u64,
    root_samples: u64,
}

impl Etm1 {
    /// Watching from `t = 0`.
    pub fn new(line: ThresholdLine) -> Self {
        Self {
            line,
            monitoring: Monitoring::From(0.0),
            samples: 0,
            root_samples: 0,
        }
    }

    /// Whether the trigger is monitoring.
    pub fn is_armed(&self) -> bool {
        matches!(self.monitoring, Monitoring::From(_))
    }

    /// Interpolant evaluations so far.
    pub fn samples_examined(&self) -> u64 {
        self.samples
    }

    /// The part of [`Self::samples_examined`] the root finder took, locating crossings inside the
    /// probes' brackets.
    pub fn root_samples_examined(&self) -> u64 {
        self.root_samples
    }

    /// The first `t` in the monitored part of `segment` with `V(x(t)) >= a e^{-bt}`.
    pub fn inspect<const N: usize, const K: usize>(
        &mut self,
        segment: &DenseSegment<N, K>,
        lyapunov: impl Fn(&State<N>) -> f64,
    ) -> Option<Detection<N>> {
        let Monitoring::From(from) = self.monitoring else {
            return None;
        };
        let start = from.max(segment.t0);
        if start > segment.t1 {
            return None;
        }
        let line = self.line;
        let mut samples = 0u64;
        let mut excess = |t: f64| {
            samples += 1;
            lyapunov(&segment.eval(t)) - line.at(t)
        };
        // The inf in ETM1 includes equality: at or above the line at the window's start is an event.
        let mut t_event = None;
        let mut lo = start;
        let mut excess_lo = excess(start);
        if excess_lo >= 0.0 {
            t_event = Some(start);
        } else {
            for i in 1..=PROBES_PER_SEGMENT {
                let t = if i == PROBES_PER_SEGMENT {
                    segment.t1
                } else {
                    start + (segment.t1 - start) * i as f64 / PROBES_PER_SEGMENT as f64
                };
                let excess_t = excess(t);
                if excess_t >= 0.0 {
                    let mut roots = 0u64;
                    let counted = |t: f64| {
                        roots += 1;
                        excess(t)
                    };
                    // The probes' values are the bracket's ends: not evaluated again.
                    t_event = Some(first_crossing_bracketed(
                        counted,
                        (lo, excess_lo),
                        (t, excess_t),
                    ));
                    self.root_samples += roots;
                    break;
                }
                lo = t;
                excess_lo = excess_t;
            }
        }
        self.samples += samples;
        let t = t_event?;
        self.monitoring = Monitoring::AwaitingImpulse;
        Some(Detection {
            t,
            x: segment.eval(t),
        })
    }

    /// Monitoring restarts at the actual impulse time.
    pub fn impulse_applied(&mut self, t: f64) {
        self.monitoring = Monitoring::From(t);
    }

    /// Stops monitoring until the next impulse, as after an event.
    pub fn rest(&mut self) {
        self.monitoring = Monitoring::AwaitingImpulse;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{abs, flat_line, linear_segment};

    #[test]
    fn locates_the_crossing_exactly() {
        let mut etm = Etm1::new(flat_line(0.5));
        // x goes 0 -> 1 over [0, 1]: crossing of 0.5 at t = 0.5.
        let d = etm
            .inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs)
            .unwrap();
        assert!((d.t - 0.5).abs() < 1e-15, "{}", d.t);
        assert!(d.x[0] >= 0.5);
        assert!(!etm.is_armed());
    }

    #[test]
    fn locates_a_crossing_of_the_decaying_line() {
        let line = ThresholdLine { a: 1.0, b: 1.0 };
        let mut etm = Etm1::new(line);
        // V = t on [0, 1] meets e^{-t} at the omega constant 0.5671432904097838.
        let d = etm
            .inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs)
            .unwrap();
        assert!((d.t - 0.567_143_290_409_783_8).abs() < 1e-14, "{}", d.t);
    }

    #[test]
    fn equality_at_the_window_start_is_an_event() {
        let mut etm = Etm1::new(flat_line(0.5));
        let d = etm
            .inspect(&linear_segment(2.0, 3.0, 0.5, 0.1), abs)
            .unwrap();
        assert_eq!(d.t, 2.0);
    }

    #[test]
    fn nothing_is_monitored_until_the_impulse() {
        let mut etm = Etm1::new(flat_line(0.5));
        etm.inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs)
            .unwrap();
        assert!(etm
            .inspect(&linear_segment(1.0, 2.0, 0.9, 0.9), abs)
            .is_none());
        etm.impulse_applied(2.0);
        let d = etm
            .inspect(&linear_segment(2.0, 3.0, 0.9, 0.9), abs)
            .unwrap();
        assert_eq!(d.t, 2.0);
    }

    #[test]
    fn monitoring_restarts_at_the_actual_impulse_time() {
        let mut etm = Etm1::new(flat_line(0.5));
        etm.inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs)
            .unwrap();
        etm.impulse_applied(1.5);
        // Above the line before 1.5 but that part of the segment is not monitored.
        let d = etm
            .inspect(&linear_segment(1.0, 2.0, 0.9, 0.9), abs)
            .unwrap();
        assert_eq!(d.t, 1.5);
    }

    #[test]
    fn no_crossing_means_no_event() {
        let mut etm = Etm1::new(flat_line(0.5));
        assert!(etm
            .inspect(&linear_segment(0.0, 1.0, 0.1, 0.4), abs)
            .is_none());
        assert!(etm.is_armed());
    }
}

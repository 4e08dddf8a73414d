//! The event triggers as pure state machines: each looks at the plant's flow one dense segment at a
//! time and says when the next controller snapshot is due. No clock, no transport: the one-process
//! simulation and the trigger process drive the same code.

mod continuous;
mod periodic;
pub mod process;

pub use continuous::Etm1;
pub use periodic::{GridAnchor, PeriodicTrigger, SampleGrid, TimeTriggered};

use etic_common::theory::{ThresholdLine, TriggerKind};
use etic_common::{DenseSegment, State};

/// An event: the time `t_k` and the state `x(t_k)` the snapshot is taken from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection<const N: usize> {
    /// The event time `t_k`.
    pub t: f64,
    /// The state at the event time.
    pub x: State<N>,
}

/// Any of the four triggers, chosen at run time.
#[derive(Debug, Clone, PartialEq)]
pub enum Trigger {
    /// Continuous detection.
    Etm1(Etm1),
    /// Periodic detection: ETM2 on the global grid, ETM3 restarting at each impulse.
    Periodic(PeriodicTrigger),
    /// Fixed-period impulses.
    Tt(TimeTriggered),
}

impl Trigger {
    /// The trigger of `kind`; `delta` matters to ETM2/ETM3 and `period` to the time-triggered loop.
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
    pub fn inspect<const N: usize>(
        &mut self,
        segment: &DenseSegment<N>,
        lyapunov: impl Fn(&State<N>) -> f64,
    ) -> Option<Detection<N>> {
        match self {
            Self::Etm1(t) => t.inspect(segment, lyapunov),
            Self::Periodic(t) => t.inspect(segment, lyapunov),
            Self::Tt(t) => t.inspect(segment),
        }
    }

    /// The plant applied an impulse at model time `t`: event triggers re-arm from there (the actual
    /// impulse time, which under real timing is later than `t_k + tau`).
    pub fn impulse_applied(&mut self, t: f64) {
        match self {
            Self::Etm1(tr) => tr.impulse_applied(t),
            Self::Periodic(tr) => tr.impulse_applied(t),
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
}

#[cfg(test)]
pub(crate) mod test_support {
    use etic_common::{DenseSegment, State};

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
    pub fn flat_line(a: f64) -> etic_common::ThresholdLine {
        etic_common::ThresholdLine { a, b: 0.0 }
    }
}

//! What every plant replica stamps on the samples it publishes: where a sample stands in the run.

use etic_common::ipc::clock::ModelClock;
use etic_common::ipc::wire::StateSample;
use etic_model::integrator::{DenseSegment, StepController};
use etic_model::State;

/// Where a sample stands in the run, as every plant replica stamps it on the samples it
/// publishes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct SampleHeader {
    /// The sample's sequence number.
    pub seq: u64,
    /// The run's clock.
    pub clock: ModelClock,
    /// The last impulse applied: its number and model time.
    pub last_impulse: (u64, f64),
    /// The publishing replica.
    pub replica: u32,
}

impl SampleHeader {
    /// The sample of `segment`, ending in `x_end`, with the integrator's `controller` after it.
    pub fn sample<const N: usize>(
        &self,
        segment: &DenseSegment<N>,
        x_end: &State<N>,
        controller: StepController,
        flags: u32,
    ) -> StateSample {
        let mut sample = StateSample::new(segment, x_end);
        sample.seq = self.seq;
        sample.epoch_ns = self.clock.epoch_ns;
        sample.speed = self.clock.speed;
        sample.flags = flags;
        sample.last_impulse_k = self.last_impulse.0;
        sample.last_impulse_t = self.last_impulse.1;
        sample.next_step = controller.next_step;
        sample.err_old = controller.err_old;
        sample.replica = self.replica;
        sample
    }
}

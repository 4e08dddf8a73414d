//! What every plant replica stamps on the samples it publishes: where a sample stands in the run.

use crate::report::PlantPart;
use etic_common::ipc::clock::{monotonic_ns, ModelClock};
use etic_common::ipc::latency::LatencyHistogram;
use etic_common::ipc::ports::{FaultyOutbox, LoopService};
use etic_common::ipc::wire::StateSample;
use etic_model::integrator::{DenseSegment, StepController};
use etic_model::State;
use etic_role::RoleError;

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

/// Publishes `sample` (its step ending at `t1`) on `states`, recording how far behind the clock
/// it went out in `part.max_lag` and `publish_lag`, and counting it: what every plant replica does
/// with each sample.
pub(crate) fn publish_sample<S: LoopService>(
    states: &mut FaultyOutbox<S, StateSample>,
    sample: StateSample,
    clock: &ModelClock,
    part: &mut PlantPart,
    publish_lag: &mut LatencyHistogram,
) -> Result<(), RoleError> {
    let lag = clock.model_at(monotonic_ns()) - sample.t1;
    part.max_lag = part.max_lag.max(lag);
    publish_lag.record((lag * 1e9) as i64);
    states.send(sample, sample.seq, sample.t1, clock, |s| {
        s.send_ns = monotonic_ns()
    })?;
    part.samples += 1;
    Ok(())
}

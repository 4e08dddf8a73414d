//! The sampled triggers: ETM2 on the global grid `j delta`, ETM3 on a grid restarting at each
//! impulse (one [`PeriodicTrigger`] with two anchors), and the time-triggered comparison with a
//! fixed period. All walk a [`SampleGrid`].

use crate::Detection;
use etic_model::theory::ThresholdLine;
use etic_model::{DenseSegment, State};

/// Grid times closer than this fraction of the spacing to a segment boundary or to the re-arming
/// time count as lying on it: `j delta` and `t_k + tau` computed in floating point differ in the
/// last bits even when they are equal in exact arithmetic.
const GRID_SNAP: f64 = 1e-9;

/// The sampling times `origin + j * spacing`, `j = next, next + 1, ...`, computed from the index
/// so that no rounding error accumulates along the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleGrid {
    origin: f64,
    spacing: f64,
    next: u64,
}

impl SampleGrid {
    /// Times `origin + j * spacing` for `j >= first`.
    pub fn new(origin: f64, spacing: f64, first: u64) -> Self {
        Self {
            origin,
            spacing,
            next: first,
        }
    }

    /// The next sampling time.
    pub fn next_time(&self) -> f64 {
        self.origin + self.next as f64 * self.spacing
    }

    /// Skips to the first grid time at or after `t` (within [`GRID_SNAP`]).
    pub fn skip_to(&mut self, t: f64) {
        let j = ((t - self.origin) / self.spacing - GRID_SNAP).ceil();
        if j > self.next as f64 {
            self.next = j as u64;
        }
    }

    /// Walks the grid times that fall into `[t0, t1)` of `segment`, calling `fires(t, x)` at each
    /// until it returns true; that time is consumed and returned with its state.
    fn scan<const N: usize, const K: usize>(
        &mut self,
        segment: &DenseSegment<N, K>,
        mut fires: impl FnMut(f64, &State<N>) -> bool,
        samples: &mut u64,
    ) -> Option<Detection<N>> {
        let snap = GRID_SNAP * self.spacing;
        loop {
            let t = self.next_time();
            if t >= segment.t1 - snap {
                return None;
            }
            self.next += 1;
            if t < segment.t0 - snap {
                // Already behind the flow; happens only if a caller skipped segments.
                continue;
            }
            let x = segment.eval(t);
            *samples += 1;
            if fires(t, &x) {
                return Some(Detection { t, x });
            }
        }
    }
}

/// What ETM2 and ETM3 share: compare the sample at each grid time with the line, rest after an event.
#[derive(Debug, Clone, PartialEq)]
struct LineSampler {
    line: ThresholdLine,
    grid: SampleGrid,
    armed: bool,
    samples: u64,
}

impl LineSampler {
    fn new(line: ThresholdLine, delta: f64) -> Self {
        Self {
            line,
            grid: SampleGrid::new(0.0, delta, 1),
            armed: true,
            samples: 0,
        }
    }

    fn inspect<const N: usize, const K: usize>(
        &mut self,
        segment: &DenseSegment<N, K>,
        lyapunov: impl Fn(&State<N>) -> f64,
    ) -> Option<Detection<N>> {
        if !self.armed {
            return None;
        }
        let line = self.line;
        let hit = self
            .grid
            .scan(segment, |t, x| lyapunov(x) >= line.at(t), &mut self.samples)?;
        self.armed = false;
        Some(hit)
    }
}

/// Where the sampling grid of a periodic trigger stands after an impulse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GridAnchor {
    /// ETM2: the global grid `j delta`, resumed at the first grid time at or after the impulse.
    Global,
    /// ETM3 (Remark 3): a new grid `t_k + tau + j delta`, `j = 1, 2, ...`, from the impulse.
    FromImpulse,
}

/// Periodic event detection: ETM2 or ETM3 by its [`GridAnchor`]. The first event is found on the
/// global grid `j delta`, `j = 1, 2, ...`, for both.
#[derive(Debug, Clone, PartialEq)]
pub struct PeriodicTrigger {
    sampler: LineSampler,
    delta: f64,
    anchor: GridAnchor,
}

impl PeriodicTrigger {
    /// Sampling every `delta` from `t = delta` on; after impulses as `anchor` says.
    pub fn new(line: ThresholdLine, delta: f64, anchor: GridAnchor) -> Self {
        Self {
            sampler: LineSampler::new(line, delta),
            delta,
            anchor,
        }
    }

    /// ETM2 or ETM3.
    pub fn anchor(&self) -> GridAnchor {
        self.anchor
    }

    /// Whether the trigger is monitoring.
    pub fn is_armed(&self) -> bool {
        self.sampler.armed
    }

    /// Grid samples examined so far.
    pub fn samples_examined(&self) -> u64 {
        self.sampler.samples
    }

    /// The first grid time in the segment whose sample is at or above the line.
    pub fn inspect<const N: usize, const K: usize>(
        &mut self,
        segment: &DenseSegment<N, K>,
        lyapunov: impl Fn(&State<N>) -> f64,
    ) -> Option<Detection<N>> {
        self.sampler.inspect(segment, lyapunov)
    }

    /// Monitoring restarts from the actual impulse time.
    pub fn impulse_applied(&mut self, t: f64) {
        match self.anchor {
            GridAnchor::Global => self.sampler.grid.skip_to(t),
            GridAnchor::FromImpulse => self.sampler.grid = SampleGrid::new(t, self.delta, 1),
        }
        self.sampler.armed = true;
    }

    /// Stops sampling until the next impulse, as after an event.
    pub fn rest(&mut self) {
        self.sampler.armed = false;
    }
}

/// Impulses at the fixed times `j * period`, `j = 1, 2, ...`: the time-triggered comparison.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeTriggered {
    grid: SampleGrid,
    samples: u64,
}

impl TimeTriggered {
    /// A snapshot every `period`, the first at `t = period`.
    pub fn new(period: f64) -> Self {
        Self {
            grid: SampleGrid::new(0.0, period, 1),
            samples: 0,
        }
    }

    /// Snapshots taken so far.
    pub fn samples_examined(&self) -> u64 {
        self.samples
    }

    /// The next scheduled snapshot inside the segment.
    pub fn inspect<const N: usize, const K: usize>(
        &mut self,
        segment: &DenseSegment<N, K>,
    ) -> Option<Detection<N>> {
        self.grid.scan(segment, |_, _| true, &mut self.samples)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{abs, flat_line, linear_segment};

    #[test]
    fn etm2_fires_on_the_first_grid_point_above_the_line() {
        let mut etm = PeriodicTrigger::new(flat_line(0.5), 0.1, GridAnchor::Global);
        // V = t crosses 0.5 at t = 0.5 exactly; the grid point 0.5 sees equality: an event.
        let d = etm
            .inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs)
            .unwrap();
        assert!((d.t - 0.5).abs() < 1e-15);
        let mut etm = PeriodicTrigger::new(flat_line(0.55), 0.1, GridAnchor::Global);
        let d = etm
            .inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs)
            .unwrap();
        assert!((d.t - 0.6).abs() < 1e-15, "{}", d.t);
    }

    #[test]
    fn etm2_keeps_the_global_grid_after_an_impulse() {
        let mut etm = PeriodicTrigger::new(flat_line(0.5), 0.1, GridAnchor::Global);
        etm.inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs)
            .unwrap();
        etm.impulse_applied(0.73);
        let d = etm
            .inspect(&linear_segment(0.73, 2.0, 0.9, 0.9), abs)
            .unwrap();
        assert!((d.t - 0.8).abs() < 1e-12, "{}", d.t);
    }

    #[test]
    fn a_sample_at_the_impulse_time_sees_the_post_impulse_state() {
        // The impulse lands exactly on the grid point 0.3: the pre-impulse segment ends there and
        // must leave that sample to the post-impulse segment.
        let mut etm = PeriodicTrigger::new(flat_line(0.5), 0.1, GridAnchor::Global);
        let pre = linear_segment(0.0, 0.1 * 3.0, 0.0, 0.9);
        assert!(etm.inspect(&pre, abs).is_some()); // at 0.2: 0.6 >= 0.5
        etm.impulse_applied(0.1 * 3.0);
        // The pre-impulse state at 0.3 is 0.9 (above); the post-impulse state is 0.1 (below).
        let post = linear_segment(0.1 * 3.0, 1.0, 0.1, 0.1);
        assert!(etm.inspect(&post, abs).is_none());
        assert_eq!(etm.samples_examined(), 2 + 7);
    }

    #[test]
    fn etm3_samples_from_the_impulse_on() {
        let mut etm = PeriodicTrigger::new(flat_line(0.5), 0.1, GridAnchor::FromImpulse);
        etm.inspect(&linear_segment(0.0, 1.0, 0.0, 1.0), abs)
            .unwrap();
        etm.impulse_applied(0.73);
        let d = etm
            .inspect(&linear_segment(0.73, 2.0, 0.9, 0.9), abs)
            .unwrap();
        assert!((d.t - 0.83).abs() < 1e-12, "{}", d.t);
    }

    #[test]
    fn time_triggered_fires_every_period_across_segments() {
        let mut tt = TimeTriggered::new(0.25);
        let mut times = Vec::new();
        for (t0, t1) in [(0.0, 0.6), (0.6, 1.0), (1.0, 1.3)] {
            let seg = linear_segment(t0, t1, 1.0, 1.0);
            while let Some(d) = tt.inspect(&seg) {
                times.push(d.t);
            }
        }
        assert_eq!(times, vec![0.25, 0.5, 0.75, 1.0, 1.25]);
    }

    #[test]
    fn grid_skip_snaps_to_a_grid_time_equal_to_the_impulse() {
        let mut grid = SampleGrid::new(0.0, 0.015, 1);
        // 0.045 + 0.03 is not bit-equal to 5 * 0.015, but is the same time.
        grid.skip_to(0.045 + 0.03);
        assert_eq!(grid.next, 5);
    }
}

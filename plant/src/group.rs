//! Which of a plant's steps go out together: those that end before any trigger's event could
//! come, by the theorem's own bound (`ThresholdLine::earliest_crossing`), published at the last
//! one's due with one sleep and one wake instead of one per step.

use crate::PlantSimulator;
use etic_common::ipc::ports::STATE_QOS;
use etic_common::ipc::run::RunContext;
use etic_model::integrator::{DenseSegment, StepController, StepError};
use etic_model::theory::ThresholdLine;
use etic_model::{Plant, State};
use etic_spec::role::Role;

/// One accepted step, as it is published: its interpolant, the state at its end and the step
/// controller after it (what a shadow needs to go on from it bit for bit).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Step<const N: usize> {
    pub segment: DenseSegment<N>,
    pub x_end: State<N>,
    pub controller: StepController,
    /// `V` at `x_end`.
    pub v: f64,
}

/// What a plant groups its steps by: the line, `mu`, the longest model time a group may span
/// ([`longest_group`]), horizon, sample interval and divergence level, fixed for the run.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GroupRule {
    pub line: ThresholdLine,
    pub mu: f64,
    pub longest: f64,
    pub horizon: f64,
    pub interval: f64,
    pub divergence: f64,
}

impl GroupRule {
    /// Integrates the next group from where `plant` stands into `group` (see [`group_until`]
    /// and [`integrate_group`]).
    pub fn next_group<P: Plant<N>, const N: usize>(
        &self,
        plant: &mut PlantSimulator<P, N>,
        group: &mut Vec<Step<N>>,
    ) -> Result<(), StepError> {
        let (t, v) = (plant.time(), plant.lyapunov());
        let until = group_until(&self.line, self.mu, t, v, self.longest);
        let bounds = (until, self.horizon, self.interval);
        integrate_group(plant, group, bounds, &self.line, self.divergence)
    }
}

/// The share of the time to the earliest possible crossing over which steps are grouped: the
/// rest is the margin for the integrator's error in `V` and for the trigger's own tolerance.
const GROUP_SHARE: f64 = 0.5;

/// The longest wall time a sample is held back in a group [s]: so a watcher or a recorder sees
/// the run move, and the trigger's silence is never near its stall timeout.
const MAX_GROUP_WALL_S: f64 = 0.02;

/// The longest wall time the plant of `ctx` holds a sample back in a group [s]: none when its
/// samples cross to the trigger's host over a bridge, which carries a group's samples one by one
/// ahead of the next sample (`etic-bench loop --speeds 100 --transport zenoh:plant-actuator`,
/// alternated with and without: docs/benchmarks.md), else [`MAX_GROUP_WALL_S`].
pub fn group_wall_cap(ctx: &RunContext) -> f64 {
    let settings = &ctx.settings;
    if settings.hosts && settings.split.crosses(Role::Plant, Role::Trigger) {
        0.0
    } else {
        MAX_GROUP_WALL_S
    }
}

/// The longest model time a group of the plant of `ctx` may span at `speed`: its wall cap there.
pub(crate) fn longest_group(ctx: &RunContext, speed: f64) -> f64 {
    speed * group_wall_cap(ctx)
}

/// The grouping rule of the plant of `ctx` in words, for the run report's `pacing`.
pub fn grouping_rule(ctx: &RunContext) -> String {
    if group_wall_cap(ctx) == 0.0 {
        return "each step goes out alone at its due: the samples cross to the trigger's host \
                over a bridge, which would carry a group's samples one by one ahead of the next"
            .to_string();
    }
    format!(
        "steps go out together up to {GROUP_SHARE} of the way to the earliest event that \
         D+V <= mu V allows, at most {} ms of wall time and {MAX_GROUP_STEPS} steps; \
         each step is its own sample",
        MAX_GROUP_WALL_S * 1e3
    )
}

/// The most steps in one group: a quarter of the state channel's queue, so a trigger a little
/// behind never sees one overwritten.
pub(crate) const MAX_GROUP_STEPS: usize = STATE_QOS.buffer / 4;

/// The model time up to which steps starting at `t`, where `V = v`, may go out together: half
/// the way to the earliest crossing of `line` that `D+V <= mu V` allows, and at most `longest`
/// model time (the wall cap at the run's speed). `t` itself (every step prompt) once `V` is at
/// the line or could reach it within a step.
pub(crate) fn group_until(line: &ThresholdLine, mu: f64, t: f64, v: f64, longest: f64) -> f64 {
    let earliest = line.earliest_crossing(mu, t, v);
    let by_theorem = t + GROUP_SHARE * (earliest - t);
    by_theorem.min(t + longest)
}

/// Integrates the next group into `group` (emptied first): steps of at most `interval`, as
/// one at a time would take them, until one ends at or past `until`, the horizon, or `V` past
/// `divergence`, or [`MAX_GROUP_STEPS`]. At least one step.
pub(crate) fn integrate_group<P: Plant<N>, const N: usize>(
    plant: &mut PlantSimulator<P, N>,
    group: &mut Vec<Step<N>>,
    (until, horizon, interval): (f64, f64, f64),
    line: &ThresholdLine,
    divergence: f64,
) -> Result<(), StepError> {
    group.clear();
    loop {
        // The absolute tolerance decays with the threshold line, as in the one-process loop.
        plant.set_atol_scale(line.at(plant.time()) / line.a);
        let limit = (plant.time() + interval).min(horizon);
        let segment = plant.advance_toward(limit)?;
        let x_end = *plant.state();
        let v = plant.model().lyapunov(&x_end);
        group.push(Step {
            segment,
            x_end,
            controller: plant.controller(),
            v,
        });
        let ends = segment.t1 >= until.min(horizon) || v.is_nan() || v > divergence;
        if ends || group.len() >= MAX_GROUP_STEPS {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use etic_model::{PaperExample, Tolerances};

    const LINE: ThresholdLine = ThresholdLine { a: 0.294, b: 0.1 };

    #[test]
    fn steps_are_grouped_only_far_from_the_line_and_never_past_the_wall_cap() {
        let mu = PaperExample::new().constants().mu;
        // At the line and above: every step prompt.
        assert_eq!(
            group_until(&LINE, mu, 2.0, LINE.at(2.0), 100.0 * MAX_GROUP_WALL_S),
            2.0
        );
        assert_eq!(
            group_until(&LINE, mu, 2.0, 1.0, 100.0 * MAX_GROUP_WALL_S),
            2.0
        );
        // Far below: half the way to the earliest crossing.
        let v = LINE.at(2.0) / 100.0;
        let half = 0.5 * (LINE.earliest_crossing(mu, 2.0, v) - 2.0);
        assert_eq!(
            group_until(&LINE, mu, 2.0, v, 1e3 * MAX_GROUP_WALL_S),
            2.0 + half
        );
        // At speed 1 the wall cap binds: 20 ms.
        assert!((group_until(&LINE, mu, 2.0, v, MAX_GROUP_WALL_S) - 2.02).abs() < 1e-12);
    }

    #[test]
    fn a_group_takes_the_steps_one_at_a_time_would_and_ends_past_its_bound() {
        let model = PaperExample::new();
        let x0 = State::<3>::new(0.1, 0.2, -0.1);
        let mut grouped = PlantSimulator::new(model.clone(), x0, Tolerances::default());
        let mut single = PlantSimulator::new(model, x0, Tolerances::default());
        let mut group = Vec::new();
        integrate_group(
            &mut grouped,
            &mut group,
            (0.1, 10.0, 0.0125),
            &LINE,
            f64::MAX,
        )
        .unwrap();
        assert!(group.len() > 2, "{} steps", group.len());
        assert!(group.last().unwrap().segment.t1 >= 0.1);
        assert!(group[group.len() - 2].segment.t1 < 0.1);
        for step in &group {
            let mut one = Vec::new();
            integrate_group(&mut single, &mut one, (0.0, 10.0, 0.0125), &LINE, f64::MAX).unwrap();
            assert_eq!(one.len(), 1);
            assert_eq!(one[0].segment, step.segment);
            assert_eq!(one[0].x_end, step.x_end);
            assert_eq!(one[0].controller, step.controller);
        }
    }
}

//! The plant role as a pure state machine: integrates `x' = f(x)` in model time, one accepted step
//! at a time and never past the time it is allowed to reach, and applies each impulse at the model
//! time it is handed.

mod group;
pub use group::grouping_rule;
pub mod process;
pub mod report;
mod sample;
mod shadow;

use etic_model::integrator::{IntegratorStats, StepController, StepError};
use etic_model::{DenseSegment, Integrator, Plant, State, Tolerances};

/// What an applied impulse did to the state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AppliedImpulse<const N: usize> {
    /// Model time of the jump.
    pub t: f64,
    /// `x((t)^-)`.
    pub before: State<N>,
    /// `x(t)`, the right limit.
    pub after: State<N>,
}

/// A plant model with its integrator, whose segments carry `K` coefficients: 5 for DOPRI5 (the
/// plant process's, whose samples carry its dense output), 8 for DOP853 (the one-process loop's
/// `--method dop853`); see [`Integrator`].
#[derive(Debug, Clone)]
pub struct PlantSimulator<P, const N: usize, const K: usize = 5> {
    model: P,
    integrator: Integrator<N, K>,
    impulses: u64,
}

impl<P: Plant<N>, const N: usize> PlantSimulator<P, N> {
    /// Starts `model` at `x0` at model time 0, stepping with DOPRI5.
    pub fn new(model: P, x0: State<N>, tolerances: Tolerances) -> Self {
        Self::starting(model, x0, tolerances)
    }

    /// Starts `model` at `x` at model time `t`: a restarted plant process going on from the state
    /// its journal recorded.
    pub fn resume_at(model: P, t: f64, x: State<N>, tolerances: Tolerances, impulses: u64) -> Self {
        let integrator = Integrator::new(&model, t, x, tolerances);
        Self {
            model,
            integrator,
            impulses,
        }
    }
}

impl<P: Plant<N>, const N: usize, const K: usize> PlantSimulator<P, N, K> {
    /// Starts `model` at `x0` at model time 0, stepping with the pair of `K`.
    pub fn starting(model: P, x0: State<N>, tolerances: Tolerances) -> Self {
        let integrator = Integrator::new(&model, 0.0, x0, tolerances);
        Self {
            model,
            integrator,
            impulses: 0,
        }
    }

    /// The plant model.
    pub fn model(&self) -> &P {
        &self.model
    }

    /// Model time reached.
    pub fn time(&self) -> f64 {
        self.integrator.time()
    }

    /// State at [`Self::time`].
    pub fn state(&self) -> &State<N> {
        self.integrator.state()
    }

    /// `V` of the current state.
    pub fn lyapunov(&self) -> f64 {
        self.model.lyapunov(self.state())
    }

    /// Impulses applied so far.
    pub fn impulses_applied(&self) -> u64 {
        self.impulses
    }

    /// Integrator work counters.
    pub fn stats(&self) -> IntegratorStats {
        self.integrator.stats()
    }

    /// Scales the integrator's absolute tolerance (see [`Integrator::set_atol_scale`]).
    pub fn set_atol_scale(&mut self, scale: f64) {
        self.integrator.set_atol_scale(scale);
    }

    /// One accepted step toward `t_limit`, ending at it exactly when within reach.
    pub fn advance_toward(&mut self, t_limit: f64) -> Result<DenseSegment<N, K>, StepError> {
        self.integrator.step_toward(&self.model, t_limit)
    }

    /// The integrator's step controller (see [`Integrator::controller`]).
    pub fn controller(&self) -> StepController {
        self.integrator.controller()
    }

    /// Goes on from another plant's sample: its time, state and step controller, so that the
    /// steps that follow are the other's (see [`Integrator::resume_exactly`]).
    pub fn follow(&mut self, t: f64, x: State<N>, controller: StepController) {
        self.integrator
            .resume_exactly(&self.model, t, x, controller);
    }

    /// Takes the plant back to `t` inside the last step (the state from the step's interpolant):
    /// used when an impulse turns out to be due before the step's end.
    pub fn rewind_to(&mut self, t: f64) {
        self.integrator.rewind_to(&self.model, t);
    }

    /// Takes the plant back to `t` inside `segment`, one of its accepted steps (an earlier one
    /// than the last when it went on ahead of the clock), as [`Self::rewind_to`] does.
    pub fn rewind_into(&mut self, segment: &DenseSegment<N, K>, t: f64) {
        self.integrator.rewind_into(&self.model, segment, t);
    }

    /// Adds `u` to the state at the current model time.
    pub fn apply_impulse(&mut self, u: &State<N>) -> AppliedImpulse<N> {
        let t = self.time();
        let before = *self.state();
        let after = before + u;
        self.integrator.restart(&self.model, t, after);
        self.impulses += 1;
        AppliedImpulse { t, before, after }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use etic_model::PaperExample;

    #[test]
    fn never_integrates_past_its_limit() {
        let mut plant = PlantSimulator::new(
            PaperExample::new(),
            State::<3>::new(0.1, 0.2, -0.1),
            Tolerances::default(),
        );
        while plant.time() < 0.5 {
            let seg = plant.advance_toward(0.5).unwrap();
            assert!(seg.t1 <= 0.5);
        }
        assert_eq!(plant.time(), 0.5);
    }

    #[test]
    fn impulse_adds_the_control_at_the_current_time() {
        let mut plant = PlantSimulator::new(
            PaperExample::new(),
            State::<3>::new(0.1, 0.2, -0.1),
            Tolerances::default(),
        );
        plant.advance_toward(0.01).unwrap();
        let u = -*plant.state() * 0.75;
        let applied = plant.apply_impulse(&u);
        assert_eq!(applied.t, plant.time());
        assert!((applied.after - applied.before * 0.25).norm() < 1e-15);
        assert_eq!(plant.state(), &applied.after);
        assert_eq!(plant.impulses_applied(), 1);
    }

    #[test]
    fn uncontrolled_example_grows_near_the_origin() {
        // Near the origin the flow is x' = (A + B) x, which is unstable: without impulses V grows.
        let mut plant = PlantSimulator::new(
            PaperExample::new(),
            State::<3>::new(0.01, 0.02, -0.01),
            Tolerances::default(),
        );
        let v0 = plant.lyapunov();
        while plant.time() < 2.0 {
            plant.advance_toward(2.0).unwrap();
        }
        assert!(plant.lyapunov() > 2.0 * v0, "{} vs {v0}", plant.lyapunov());
    }
}

//! Where a campaign's time goes: each worker's time in each part of a system's check (certifying
//! its constants, picking parameters, the first run, the runs at longer horizons, classifying and
//! shrinking a counterexample, finding the empirical boundary), summed over the workers. Wall time of the worker, not its thread's
//! CPU clock: the certifier runs on a thread of its own (a deep stack) while the worker waits, so
//! the worker's CPU clock would miss it; on a loaded machine the figures count other processes'
//! turns too (compare their total with the process's CPU time).

use serde::{Deserialize, Serialize};

/// Seconds the workers spent in each part of the campaign, summed over them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct WorkerSeconds {
    /// Drawing the systems and certifying their constants (the formula certifier; the linear
    /// family's constants are closed-form).
    pub certification: f64,
    /// Picking parameters inside the theorem's conditions.
    pub parameters: f64,
    /// The first run of each checked system and trigger, at the base horizon.
    pub simulation: f64,
    /// The runs again at a doubled horizon while the decay fit found no decay.
    pub longer_horizons: f64,
    /// Classifying counterexamples (the recorded run, the ratios sampled, the run at tight
    /// tolerances) and shrinking their horizon.
    pub classification: f64,
    /// Writing counterexample files.
    pub files: f64,
    /// Finding each row's empirical boundary (`--boundary`).
    #[serde(default)]
    pub boundary: f64,
}

/// A part of the campaign, as [`WorkerSeconds`] counts it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// [`WorkerSeconds::certification`].
    Certification,
    /// [`WorkerSeconds::parameters`].
    Parameters,
    /// [`WorkerSeconds::simulation`].
    Simulation,
    /// [`WorkerSeconds::longer_horizons`].
    LongerHorizons,
    /// [`WorkerSeconds::classification`].
    Classification,
    /// [`WorkerSeconds::files`].
    Files,
    /// [`WorkerSeconds::boundary`].
    Boundary,
}

impl WorkerSeconds {
    /// The sum of every part.
    pub fn total(&self) -> f64 {
        self.certification
            + self.parameters
            + self.simulation
            + self.longer_horizons
            + self.classification
            + self.files
            + self.boundary
    }

    /// `self` plus `other`, part by part.
    pub fn plus(&self, other: &WorkerSeconds) -> WorkerSeconds {
        WorkerSeconds {
            certification: self.certification + other.certification,
            parameters: self.parameters + other.parameters,
            simulation: self.simulation + other.simulation,
            longer_horizons: self.longer_horizons + other.longer_horizons,
            classification: self.classification + other.classification,
            files: self.files + other.files,
            boundary: self.boundary + other.boundary,
        }
    }

    fn part(&mut self, part: Part) -> &mut f64 {
        match part {
            Part::Certification => &mut self.certification,
            Part::Parameters => &mut self.parameters,
            Part::Simulation => &mut self.simulation,
            Part::LongerHorizons => &mut self.longer_horizons,
            Part::Classification => &mut self.classification,
            Part::Files => &mut self.files,
            Part::Boundary => &mut self.boundary,
        }
    }
}

std::thread_local! {
    static SPLIT: std::cell::Cell<WorkerSeconds> = const { std::cell::Cell::new(WorkerSeconds {
        certification: 0.0,
        parameters: 0.0,
        simulation: 0.0,
        longer_horizons: 0.0,
        classification: 0.0,
        files: 0.0,
        boundary: 0.0,
    }) };
}

/// Runs `work`, its time charged to `part` of the calling thread's split.
pub fn charged<T>(part: Part, work: impl FnOnce() -> T) -> T {
    let started = std::time::Instant::now();
    let out = work();
    let spent = started.elapsed().as_secs_f64();
    SPLIT.with(|s| {
        let mut split = s.get();
        *split.part(part) += spent;
        s.set(split);
    });
    out
}

/// The calling thread's split so far, reset to zero.
pub fn take() -> WorkerSeconds {
    SPLIT.with(|s| s.replace(WorkerSeconds::default()))
}

//! Trigger parameters picked inside the theorem's conditions: `a`, `b`, `delta` (ETM2, ETM3),
//! `tau` a random share of `tau_max`, and `x0` in the ball `V(x0) < a` (a quarter of the draws
//! at `V(x0) = 0.999 a`, the sphere's edge), each draw checked against every condition of the
//! analysis and redrawn a bounded number of times.

use super::rng::{SplitMix64, Stream};
use etic_model::integrator::Tolerances;
use etic_model::model::PlantConstants;
use etic_model::plants::PlantSpec;
use etic_model::theory::{analyse, Analysis, ThresholdLine, TriggerKind};
use etic_spec::scenario::Scenario;

/// Draws of the parameters before a system counts as having no guarantee for a trigger.
pub const MAX_ATTEMPTS: usize = 8;

/// The theorem's constants as the campaign takes them: the scenario's own
/// ([`Scenario::analysis`]), or with `L1` scaled by the planted bug's factor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constants {
    /// The factor the test hook scales `L1` by (`None`: the certified constants as they are).
    pub weaken_l1: Option<f64>,
}

impl Constants {
    /// The analysis of `s` the campaign picks parameters with and checks the run against.
    pub fn analysis(&self, s: &Scenario) -> Analysis {
        let honest = s.analysis();
        match self.weaken_l1 {
            None => honest,
            Some(k) => {
                let c = PlantConstants {
                    l1: honest.l1 * k,
                    l2: honest.l2,
                    mu: honest.mu,
                    radius: honest.radius,
                };
                analyse(&c, &s.run_parameters())
            }
        }
    }
}

/// The index of a trigger in the streams (fixed, whichever triggers are selected).
pub fn trigger_stream(trigger: TriggerKind) -> Stream {
    Stream::Trigger(match trigger {
        TriggerKind::Etm1 => 0,
        TriggerKind::Etm2 => 1,
        TriggerKind::Etm3 => 2,
        TriggerKind::Tt => 3,
    })
}

/// A scenario inside the theorem's conditions, with the analysis that says so.
#[derive(Debug, Clone)]
pub struct Picked {
    /// The scenario to simulate.
    pub scenario: Scenario,
    /// Its analysis under the campaign's constants.
    pub analysis: Analysis,
    /// `tau_max` for the picked `a`, `b` (and `delta`).
    pub tau_max: f64,
}

/// Picks the parameters of `trigger` for system `index` of campaign `seed`, or says why the
/// theorem promises nothing for it.
pub fn pick(
    (seed, index): (u64, u64),
    plant: &PlantSpec,
    trigger: TriggerKind,
    horizon: f64,
    constants: Constants,
) -> Result<Picked, String> {
    let mut rng = SplitMix64::for_system(seed, index, trigger_stream(trigger));
    let mut why = String::new();
    for _ in 0..MAX_ATTEMPTS {
        match attempt(&mut rng, plant, trigger, horizon, constants) {
            Ok(p) => return Ok(p),
            Err(reason) => why = reason,
        }
    }
    Err(why)
}

fn scenario(
    plant: &PlantSpec,
    trigger: TriggerKind,
    line: ThresholdLine,
    horizon: f64,
) -> Scenario {
    Scenario {
        plant: plant.clone(),
        trigger,
        line,
        tau: 0.0,
        delta: None,
        period: None,
        horizon,
        x0: vec![0.0; plant.dim()],
        tolerances: Tolerances::default(),
        // The campaign tests etic's certificate: the certified constants, whatever the default.
        constants: etic_model::plants::ConstantSet::Certified,
        method: etic_model::Method::default(),
    }
}

fn attempt(
    rng: &mut SplitMix64,
    plant: &PlantSpec,
    trigger: TriggerKind,
    horizon: f64,
    constants: Constants,
) -> Result<Picked, String> {
    let b = rng.log_uniform(0.05, 0.5);
    let radius = plant.constants().radius;
    let a = if radius.is_finite() {
        radius * rng.uniform(0.05, 0.6)
    } else {
        rng.log_uniform(0.1, 5.0)
    };
    let mut s = scenario(plant, trigger, ThresholdLine { a, b }, horizon);
    let probe = constants.analysis(&s);
    if probe.l2 >= 1.0 {
        return Err(format!(
            "L2 = {:.6} >= 1: rho >= 1 at every delay",
            probe.l2
        ));
    }
    if matches!(trigger, TriggerKind::Etm2 | TriggerKind::Etm3) {
        // Inequality (2.3) at tau = 0 and (2.1) bound delta from above.
        let rate = probe.mu + b;
        let limit = ((1.0 / probe.l2).ln() / rate).min((radius / a).ln() / rate);
        s.delta = Some(limit * rng.uniform(0.05, 0.6));
    }
    let tau_max = constants
        .analysis(&s)
        .tau_max
        .filter(|m| m.is_finite() && *m > 0.0)
        .ok_or_else(|| "no delay is admissible (no tau_max) for the drawn a, b".to_string())?;
    s.tau = tau_max * rng.uniform(0.1, 0.95);
    let share = if rng.chance(0.25) {
        0.999
    } else {
        rng.uniform(0.05, 0.999)
    };
    s.x0 = rng
        .direction(plant.dim())
        .into_iter()
        .map(|v| v * a * share)
        .collect();
    let analysis = constants.analysis(&s);
    if !analysis.admissible {
        let failing: Vec<&str> = (analysis.conditions.iter())
            .filter(|c| !c.holds)
            .map(|c| c.name)
            .collect();
        return Err(format!("the drawn parameters fail {}", failing.join(", ")));
    }
    Ok(Picked {
        scenario: s,
        analysis,
        tau_max,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::campaign::draw::{draw, Family};

    #[test]
    fn picked_parameters_satisfy_every_condition_and_are_reproducible() {
        let honest = Constants { weaken_l1: None };
        let mut picked = 0;
        for index in 0..20 {
            let system = draw(1, index, &[Family::Linear], 10.0);
            let plant = system.plant.unwrap();
            for trigger in [TriggerKind::Etm1, TriggerKind::Etm2, TriggerKind::Etm3] {
                let Ok(p) = pick((1, index), &plant, trigger, 10.0, honest) else {
                    continue;
                };
                picked += 1;
                assert!(p.analysis.admissible);
                assert!(p.scenario.tau < p.tau_max && p.scenario.tau >= 0.1 * p.tau_max);
                let v0: f64 = p.scenario.x0.iter().map(|v| v * v).sum::<f64>().sqrt();
                assert!(v0 < p.scenario.line.a);
                let again = pick((1, index), &plant, trigger, 10.0, honest).unwrap();
                assert_eq!(again.scenario, p.scenario);
            }
        }
        assert!(picked >= 50, "{picked} of 60");
    }

    #[test]
    fn the_weakened_constants_scale_l1_only() {
        let system = draw(1, 0, &[Family::Linear], 10.0);
        let s = scenario(
            &system.plant.unwrap(),
            TriggerKind::Etm1,
            ThresholdLine { a: 1.0, b: 0.1 },
            10.0,
        );
        let honest = Constants { weaken_l1: None }.analysis(&s);
        let weak = Constants {
            weaken_l1: Some(0.5),
        }
        .analysis(&s);
        assert_eq!(weak.l1, 0.5 * honest.l1);
        assert_eq!((weak.l2, weak.mu), (honest.l2, honest.mu));
        assert!(weak.tau_max.unwrap() > honest.tau_max.unwrap());
    }
}

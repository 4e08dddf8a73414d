//! The scenario flags shared by every etic command, and their validation into a [`Scenario`]: bad
//! input is rejected here, in one place, with one line that names the value and what is expected.

use crate::theory::{RunParameters, ThresholdLine, TriggerKind};
use crate::{PaperExample, Plant, State, Tolerances};
use clap::{Args, ValueEnum};
use std::fmt;

/// Dimension of the built-in plant (the paper's Section V example).
pub const PLANT_DIM: usize = 3;

/// `--trigger` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum TriggerArg {
    /// Continuous detection (ETM1): the exact crossing of V over the line.
    Etm1,
    /// Periodic detection on the global grid j*delta (ETM2).
    Etm2,
    /// Periodic detection restarting at each impulse (ETM3).
    Etm3,
    /// Time-triggered impulses every --period (the paper's comparison).
    Tt,
}

impl From<TriggerArg> for TriggerKind {
    fn from(t: TriggerArg) -> Self {
        match t {
            TriggerArg::Etm1 => Self::Etm1,
            TriggerArg::Etm2 => Self::Etm2,
            TriggerArg::Etm3 => Self::Etm3,
            TriggerArg::Tt => Self::Tt,
        }
    }
}

/// The scenario as typed on the command line. Defaults are the paper's Section V.
#[derive(Debug, Clone, Args)]
pub struct ScenarioArgs {
    /// Event trigger.
    #[arg(long, value_enum, default_value = "etm1")]
    pub trigger: TriggerArg,
    /// Height of the threshold line a*e^(-b t) at t = 0 [units of V].
    #[arg(long, default_value_t = 0.294, allow_hyphen_values = true)]
    pub a: f64,
    /// Decay rate b of the threshold line [1/model s].
    #[arg(long, default_value_t = 0.1, allow_hyphen_values = true)]
    pub b: f64,
    /// Actuation delay tau [model s]; default 0.05 for etm1 and tt, 0.04 for etm2 and etm3.
    #[arg(long, allow_hyphen_values = true)]
    pub tau: Option<f64>,
    /// Sampling period delta of etm2 and etm3 [model s]; default 0.015.
    #[arg(long, allow_hyphen_values = true)]
    pub delta: Option<f64>,
    /// Impulse period of tt [model s]; default T* = ln(1/rho(tau)) / (L1 + b).
    #[arg(long, allow_hyphen_values = true)]
    pub period: Option<f64>,
    /// Model time to simulate [model s].
    #[arg(long, default_value_t = 10.0, allow_hyphen_values = true)]
    pub horizon: f64,
    /// Initial state, comma separated.
    #[arg(long, default_value = "0.1,0.2,-0.1", allow_hyphen_values = true)]
    pub x0: String,
    /// Relative tolerance of the integrator.
    #[arg(long, default_value_t = 1e-10, allow_hyphen_values = true)]
    pub rtol: f64,
    /// Absolute tolerance of the integrator at t = 0 [units of x]; it decays with the threshold
    /// line, as e^(-b t), so long runs keep their accuracy as the state decays.
    #[arg(long, default_value_t = 1e-12, allow_hyphen_values = true)]
    pub atol: f64,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// Which trigger runs.
    pub trigger: TriggerKind,
    /// The threshold line.
    pub line: ThresholdLine,
    /// Actuation delay.
    pub tau: f64,
    /// Sampling period (ETM2/ETM3 only).
    pub delta: Option<f64>,
    /// Impulse period (tt only).
    pub period: Option<f64>,
    /// Model time to simulate.
    pub horizon: f64,
    /// Initial state.
    pub x0: State<PLANT_DIM>,
    /// Integrator tolerances.
    pub tolerances: Tolerances,
}

/// Why a scenario was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// A value that must be positive and finite is not.
    #[error("--{flag} must be a positive finite number, got {value}")]
    NotPositive {
        /// The flag, without dashes.
        flag: &'static str,
        /// The value given.
        value: f64,
    },
    /// A value that must be non-negative and finite is not.
    #[error("--{flag} must be a non-negative finite number, got {value}")]
    Negative {
        /// The flag, without dashes.
        flag: &'static str,
        /// The value given.
        value: f64,
    },
    /// `--x0` is not a comma-separated list of numbers.
    #[error("--x0 must be {PLANT_DIM} comma-separated numbers, got {text:?} ({detail})")]
    X0Syntax {
        /// What was typed.
        text: String,
        /// What is wrong with it.
        detail: String,
    },
    /// `--x0` has the wrong number of components.
    #[error("--x0 must have {expected} components for the {plant} plant, got {got} ({text:?})")]
    X0Length {
        /// What was typed.
        text: String,
        /// Components given.
        got: usize,
        /// The plant's dimension.
        expected: usize,
        /// The plant's name.
        plant: &'static str,
    },
    /// A component of `--x0` is not finite.
    #[error("--x0 component {index} must be finite, got {value}")]
    X0NotFinite {
        /// 1-based component index.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// A flag that the chosen trigger does not use.
    #[error("--{flag} does not apply to --trigger {trigger} (it is used by {used_by})")]
    NotApplicable {
        /// The flag, without dashes.
        flag: &'static str,
        /// The trigger chosen.
        trigger: &'static str,
        /// The triggers that use it.
        used_by: &'static str,
    },
    /// The time-triggered default period does not exist for this delay.
    #[error(
        "--trigger tt needs --period: the default T* = ln(1/rho(tau))/(L1 + b) is {t_star} at \
         tau = {tau}, not positive, because rho(tau) >= 1"
    )]
    NoDefaultPeriod {
        /// The delay.
        tau: f64,
        /// The computed `T*`.
        t_star: f64,
    },
}

fn positive(flag: &'static str, value: f64) -> Result<f64, ScenarioError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ScenarioError::NotPositive { flag, value })
    }
}

fn non_negative(flag: &'static str, value: f64) -> Result<f64, ScenarioError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ScenarioError::Negative { flag, value })
    }
}

fn parse_x0(text: &str, plant: &'static str) -> Result<State<PLANT_DIM>, ScenarioError> {
    let values = text
        .split(',')
        .map(|part| {
            part.trim()
                .parse::<f64>()
                .map_err(|e| ScenarioError::X0Syntax {
                    text: text.to_string(),
                    detail: format!("{:?}: {e}", part.trim()),
                })
        })
        .collect::<Result<Vec<f64>, _>>()?;
    if values.len() != PLANT_DIM {
        return Err(ScenarioError::X0Length {
            text: text.to_string(),
            got: values.len(),
            expected: PLANT_DIM,
            plant,
        });
    }
    if let Some((i, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(ScenarioError::X0NotFinite {
            index: i + 1,
            value,
        });
    }
    Ok(State::<PLANT_DIM>::from_column_slice(&values))
}

impl ScenarioArgs {
    /// Checks every value and fills in the trigger-dependent defaults.
    pub fn validate(&self) -> Result<Scenario, ScenarioError> {
        let plant = PaperExample::new();
        let trigger = TriggerKind::from(self.trigger);
        let line = ThresholdLine {
            a: positive("a", self.a)?,
            b: positive("b", self.b)?,
        };
        let default_tau = match trigger {
            TriggerKind::Etm1 | TriggerKind::Tt => 0.05,
            TriggerKind::Etm2 | TriggerKind::Etm3 => 0.04,
        };
        let tau = non_negative("tau", self.tau.unwrap_or(default_tau))?;
        let sampled = matches!(trigger, TriggerKind::Etm2 | TriggerKind::Etm3);
        let delta = match (sampled, self.delta) {
            (true, d) => Some(positive("delta", d.unwrap_or(0.015))?),
            (false, None) => None,
            (false, Some(_)) => {
                return Err(ScenarioError::NotApplicable {
                    flag: "delta",
                    trigger: trigger.as_str(),
                    used_by: "etm2 and etm3",
                })
            }
        };
        let period = match (trigger, self.period) {
            (TriggerKind::Tt, Some(p)) => Some(positive("period", p)?),
            (TriggerKind::Tt, None) => {
                let constants = plant.constants();
                let t_star = (1.0 / constants.rho(tau)).ln() / (constants.l1 + line.b);
                if t_star.is_nan() || t_star <= 0.0 {
                    return Err(ScenarioError::NoDefaultPeriod { tau, t_star });
                }
                Some(t_star)
            }
            (_, None) => None,
            (_, Some(_)) => {
                return Err(ScenarioError::NotApplicable {
                    flag: "period",
                    trigger: trigger.as_str(),
                    used_by: "tt",
                })
            }
        };
        Ok(Scenario {
            trigger,
            line,
            tau,
            delta,
            period,
            horizon: positive("horizon", self.horizon)?,
            x0: parse_x0(&self.x0, plant.name())?,
            tolerances: Tolerances {
                rtol: positive("rtol", self.rtol)?,
                atol: positive("atol", self.atol)?,
            },
        })
    }
}

impl Scenario {
    /// What the theorems need to know about this scenario.
    pub fn run_parameters<P: Plant<PLANT_DIM>>(&self, plant: &P) -> RunParameters {
        RunParameters {
            trigger: self.trigger,
            line: self.line,
            tau: self.tau,
            delta: self.delta.unwrap_or(0.0),
            period: self.period.unwrap_or(0.0),
            v0: plant.lyapunov(&self.x0),
        }
    }
}

impl Scenario {
    /// The flags that recreate this scenario in a child process (floats print round-trip exact).
    pub fn to_args(&self) -> Vec<String> {
        let mut args = vec![
            "--trigger".to_string(),
            self.trigger.as_str().to_string(),
            "--a".into(),
            self.line.a.to_string(),
            "--b".into(),
            self.line.b.to_string(),
            "--tau".into(),
            self.tau.to_string(),
        ];
        if let Some(d) = self.delta {
            args.extend(["--delta".into(), d.to_string()]);
        }
        if let Some(p) = self.period {
            args.extend(["--period".into(), p.to_string()]);
        }
        args.extend([
            "--horizon".into(),
            self.horizon.to_string(),
            "--x0".into(),
            self.x0
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(","),
            "--rtol".into(),
            self.tolerances.rtol.to_string(),
            "--atol".into(),
            self.tolerances.atol.to_string(),
        ]);
        args
    }

    /// A canonical one-line text of every parameter, for comparing scenarios across processes.
    pub fn canonical(&self) -> String {
        let opt = |v: Option<f64>| v.map_or_else(|| "-".to_string(), |v| format!("{v:e}"));
        format!(
            "plant=paper-example trigger={} a={:e} b={:e} tau={:e} delta={} period={} horizon={:e} \
             x0={} rtol={:e} atol={:e}",
            self.trigger.as_str(),
            self.line.a,
            self.line.b,
            self.tau,
            opt(self.delta),
            opt(self.period),
            self.horizon,
            self.x0
                .iter()
                .map(|v| format!("{v:e}"))
                .collect::<Vec<_>>()
                .join(","),
            self.tolerances.rtol,
            self.tolerances.atol
        )
    }
}

impl fmt::Display for Scenario {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}: a = {}, b = {}, tau = {}",
            self.trigger.as_str(),
            self.line.a,
            self.line.b,
            self.tau
        )?;
        if let Some(d) = self.delta {
            write!(f, ", delta = {d}")?;
        }
        if let Some(p) = self.period {
            write!(f, ", period = {p:.6}")?;
        }
        write!(
            f,
            ", horizon = {}, x0 = ({})",
            self.horizon,
            self.x0
                .iter()
                .map(|v| v.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Wrapper {
        #[command(flatten)]
        scenario: ScenarioArgs,
    }

    fn parse(args: &[&str]) -> Result<Scenario, ScenarioError> {
        let mut argv = vec!["etic"];
        argv.extend_from_slice(args);
        Wrapper::try_parse_from(argv).unwrap().scenario.validate()
    }

    #[test]
    fn defaults_are_the_papers() {
        let s = parse(&[]).unwrap();
        assert_eq!(s.trigger, TriggerKind::Etm1);
        assert_eq!((s.line.a, s.line.b, s.tau), (0.294, 0.1, 0.05));
        assert_eq!(s.delta, None);
        assert_eq!(s.x0, State::<3>::new(0.1, 0.2, -0.1));
        let s = parse(&["--trigger", "etm2"]).unwrap();
        assert_eq!((s.tau, s.delta), (0.04, Some(0.015)));
        let s = parse(&["--trigger", "tt"]).unwrap();
        assert!((s.period.unwrap() - 0.0135639768).abs() < 1e-9);
    }

    #[test]
    fn rejects_non_finite_and_negative_values_naming_them() {
        let cases: &[(&[&str], &str)] = &[
            (
                &["--a", "NaN"],
                "--a must be a positive finite number, got NaN",
            ),
            (
                &["--b", "-1"],
                "--b must be a positive finite number, got -1",
            ),
            (
                &["--tau", "inf"],
                "--tau must be a non-negative finite number, got inf",
            ),
            (
                &["--tau", "-0.01"],
                "--tau must be a non-negative finite number, got -0.01",
            ),
            (
                &["--trigger", "etm3", "--delta", "0"],
                "--delta must be a positive",
            ),
            (
                &["--trigger", "tt", "--period", "-2"],
                "--period must be a positive",
            ),
            (&["--horizon", "0"], "--horizon must be a positive"),
            (&["--rtol", "0"], "--rtol must be a positive"),
            (&["--atol", "-1e-12"], "--atol must be a positive"),
        ];
        for (args, expected) in cases {
            let err = parse(args).unwrap_err().to_string();
            assert!(err.starts_with(expected), "{args:?}: {err}");
            assert!(!err.contains('\n'));
        }
    }

    #[test]
    fn rejects_bad_initial_states() {
        let err = parse(&["--x0", "0.1,0.2"]).unwrap_err().to_string();
        assert!(
            err.contains("3 components") && err.contains("got 2"),
            "{err}"
        );
        let err = parse(&["--x0", "0.1,abc,0.3"]).unwrap_err().to_string();
        assert!(err.contains("\"abc\""), "{err}");
        let err = parse(&["--x0", "0.1,nan,0.3"]).unwrap_err().to_string();
        assert!(err.contains("component 2 must be finite"), "{err}");
        assert!(parse(&["--x0", "-0.1, 0.2 ,0.3"]).is_ok());
    }

    #[test]
    fn rejects_flags_the_trigger_does_not_use() {
        let err = parse(&["--delta", "0.01"]).unwrap_err().to_string();
        assert!(err.contains("does not apply to --trigger etm1"), "{err}");
        let err = parse(&["--trigger", "etm2", "--period", "0.1"]).unwrap_err();
        assert!(err.to_string().contains("--period does not apply"));
    }

    #[test]
    fn theorem_violations_are_allowed() {
        // V(x0) >= a and a delay beyond tau_max are for the report to flag, not errors.
        assert!(parse(&["--a", "0.1", "--tau", "0.3"]).is_ok());
    }

    #[test]
    fn time_triggered_default_period_needs_rho_below_one() {
        let err = parse(&["--trigger", "tt", "--tau", "0.3"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("needs --period"), "{err}");
        assert!(parse(&["--trigger", "tt", "--tau", "0.3", "--period", "0.1"]).is_ok());
    }
}

//! The one description of a run, [`RunSpec`]: plant, trigger, simulation, run settings, message
//! faults and process faults, as serde types. It is the scenario file format, the file the launcher
//! hands its children, the fingerprint the processes of a run compare, what `etic scenario show`
//! prints and, for its trigger, simulation and run tables, the reports' `params`.
//!
//! Every value of a table is optional: a file gives what it wants and the rest comes from the flags
//! and the defaults. The validated run ([`crate::scenario::Scenario`], [`RunSettings`],
//! [`FaultPlan`], [`ProcessFaultPlan`]) is the truth the code runs on; [`RunSpec::of`] writes it back
//! with every default filled in, so that a spec written by `toml` loads back to the same run.

use crate::faults::FaultPlan;
use crate::plants::{GainEntry, PlantSpec};
use crate::process_faults::{ProcessFault, ProcessFaultPlan};
use crate::scenario::Scenario;
use crate::settings::RunSettings;
use serde::{Deserialize, Serialize};

/// The whole description of a run.
///
/// ```
/// use etic_spec::run_spec::RunSpec;
/// use etic_spec::scenario::ScenarioArgs;
///
/// // A scenario file gives what it wants; the flags and the defaults give the rest.
/// let file: RunSpec = toml::from_str("[trigger]\nkind = \"etm2\"\ntau = 0.03\n").unwrap();
/// assert_eq!(file.trigger.tau, Some(0.03));
/// // The validated scenario written back has every default filled in, and loads back the same.
/// let scenario = ScenarioArgs { trigger: Some(etic_spec::scenario::TriggerArg::Etm2), tau: Some(0.03), ..Default::default() }
///     .validate()
///     .unwrap();
/// let spec = RunSpec::of_scenario(&scenario);
/// assert_eq!(spec.trigger.delta, Some(0.015));
/// let text = toml::to_string(&spec).unwrap();
/// assert_eq!(toml::from_str::<RunSpec>(&text).unwrap(), spec);
/// ```
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// `[plant]`: the model and its constants.
    #[serde(default)]
    pub plant: PlantTable,
    /// `[trigger]`: the rule, its threshold line and the delay.
    #[serde(default)]
    pub trigger: TriggerTable,
    /// `[simulation]`: horizon, initial state, tolerances.
    #[serde(default)]
    pub simulation: SimulationTable,
    /// `[run]`: how the real loop runs.
    #[serde(default)]
    pub run: RunTable,
    /// `[faults.state]`, `[faults.snapshot]`, `[faults.impulse]`: message faults per channel.
    #[serde(default, skip_serializing_if = "FaultPlan::is_empty")]
    pub faults: FaultPlan,
    /// `[[process_faults]]`: kills and pauses of `etic run`, in time order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub process_faults: Vec<ProcessFault>,
}

/// The `[plant]` table.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantTable {
    /// `"paper"` (the paper's Section V example), `"linear"` (`x' = A x + B h(x)`,
    /// `dx = C(t) x`), `"cubic"` (`f = g = x^3`) or `"power-impulse"` (`f = c x`, `g = x^{3/2}`).
    pub model: Option<String>,
    /// `A` of a linear plant, as rows.
    pub a: Option<Vec<Vec<f64>>>,
    /// `B` of a linear plant, as rows (default zero).
    pub b: Option<Vec<Vec<f64>>>,
    /// Whether `h` is the saturation `clamp(z, -1, 1)` (default false: `h(x) = x`).
    pub saturation: Option<bool>,
    /// `C(t)` of a linear plant, as rows; each entry a number or a table
    /// `{ value, amplitude, omega, phase }` for `value + amplitude sin(omega t + phase)`.
    pub c: Option<Vec<Vec<GainValue>>>,
    /// The radius `R` of the ball of the scalar examples.
    pub radius: Option<f64>,
    /// The growth rate `c` of the power-impulse example.
    pub rate: Option<f64>,
}

/// One entry of `C(t)` in a file.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum GainValue {
    /// A constant.
    Constant(f64),
    /// `value + amplitude sin(omega t + phase)`.
    Sinusoid(SinusoidEntry),
}

impl<'de> Deserialize<'de> for GainValue {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // By hand rather than untagged, so a table with a wrong key says which key.
        struct Entry;
        impl<'de> serde::de::Visitor<'de> for Entry {
            type Value = GainValue;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number or a table { value, amplitude, omega, phase }")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<GainValue, E> {
                Ok(GainValue::Constant(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<GainValue, E> {
                Ok(GainValue::Constant(v as f64))
            }
            fn visit_map<M: serde::de::MapAccess<'de>>(
                self,
                map: M,
            ) -> Result<GainValue, M::Error> {
                SinusoidEntry::deserialize(serde::de::value::MapAccessDeserializer::new(map))
                    .map(GainValue::Sinusoid)
            }
        }
        d.deserialize_any(Entry)
    }
}

impl From<GainValue> for GainEntry {
    fn from(g: GainValue) -> Self {
        match g {
            GainValue::Constant(value) => GainEntry {
                value,
                ..Default::default()
            },
            GainValue::Sinusoid(s) => GainEntry {
                value: s.value,
                amplitude: s.amplitude,
                omega: s.omega,
                phase: s.phase,
            },
        }
    }
}

impl From<GainEntry> for GainValue {
    fn from(e: GainEntry) -> Self {
        if e.amplitude == 0.0 {
            Self::Constant(e.value)
        } else {
            Self::Sinusoid(SinusoidEntry {
                value: e.value,
                amplitude: e.amplitude,
                omega: e.omega,
                phase: e.phase,
            })
        }
    }
}

/// A sinusoidal entry of `C(t)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SinusoidEntry {
    /// Constant part (default 0).
    #[serde(default)]
    pub value: f64,
    /// Amplitude.
    pub amplitude: f64,
    /// Angular frequency [rad per model s].
    pub omega: f64,
    /// Phase [rad] (default 0; pi/2 for a cosine).
    #[serde(default)]
    pub phase: f64,
}

/// The `[trigger]` table; also the trigger part of the reports' `params`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerTable {
    /// `etm1`, `etm2`, `etm3` or `tt`.
    pub kind: Option<String>,
    /// Height of the threshold line at t = 0.
    pub a: Option<f64>,
    /// Decay rate of the threshold line [1/model s].
    pub b: Option<f64>,
    /// Actuation delay [model s].
    pub tau: Option<f64>,
    /// Sampling period of etm2 and etm3 [model s].
    pub delta: Option<f64>,
    /// Impulse period of tt [model s].
    pub period: Option<f64>,
}

/// The `[simulation]` table; also part of the reports' `params`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationTable {
    /// Model time to simulate [model s].
    pub horizon: Option<f64>,
    /// Initial state.
    pub x0: Option<Vec<f64>>,
    /// Relative tolerance.
    pub rtol: Option<f64>,
    /// Absolute tolerance at t = 0.
    pub atol: Option<f64>,
}

/// The `[run]` table: how the real loop runs; also part of `etic run`'s `params`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunTable {
    /// The run id (a file meant for more than one run leaves it out: each run gets a fresh one).
    pub run_id: Option<String>,
    /// Model seconds per wall second.
    pub speed: Option<f64>,
    /// `block`, `spin` or `hybrid`.
    pub wait: Option<String>,
    /// Longest model time between two state samples [model s].
    pub sample_interval: Option<f64>,
    /// Wall seconds of silence after which a peer counts as hung.
    pub stall_timeout: Option<f64>,
}

impl PlantTable {
    /// The table of `plant`, every value given.
    pub fn of(plant: &PlantSpec) -> Self {
        let named = |model: &str| Self {
            model: Some(model.to_string()),
            ..Self::default()
        };
        match plant {
            PlantSpec::Paper => named("paper"),
            PlantSpec::Cubic { radius } => Self {
                radius: Some(*radius),
                ..named("cubic")
            },
            PlantSpec::PowerImpulse { c, radius } => Self {
                rate: Some(*c),
                radius: Some(*radius),
                ..named("power-impulse")
            },
            PlantSpec::Linear(l) => {
                let rows = |m: &[f64]| m.chunks(l.dim).map(<[f64]>::to_vec).collect();
                Self {
                    a: Some(rows(&l.a)),
                    b: Some(rows(&l.b)),
                    saturation: Some(l.saturation),
                    c: Some(
                        l.c.chunks(l.dim)
                            .map(|r| r.iter().map(|&e| GainValue::from(e)).collect())
                            .collect(),
                    ),
                    ..named("linear")
                }
            }
        }
    }
}

impl TriggerTable {
    /// The table of `scenario`, every default filled in.
    pub fn of(scenario: &Scenario) -> Self {
        Self {
            kind: Some(scenario.trigger.as_str().to_string()),
            a: Some(scenario.line.a),
            b: Some(scenario.line.b),
            tau: Some(scenario.tau),
            delta: scenario.delta,
            period: scenario.period,
        }
    }
}

impl SimulationTable {
    /// The table of `scenario`, every default filled in.
    pub fn of(scenario: &Scenario) -> Self {
        Self {
            horizon: Some(scenario.horizon),
            x0: Some(scenario.x0.clone()),
            rtol: Some(scenario.tolerances.rtol),
            atol: Some(scenario.tolerances.atol),
        }
    }
}

impl RunTable {
    /// The table of `settings`.
    pub fn of(settings: &RunSettings) -> Self {
        Self {
            run_id: Some(settings.run_id.to_string()),
            speed: Some(settings.speed),
            wait: Some(settings.wait.as_str().to_string()),
            sample_interval: Some(settings.sample_interval),
            stall_timeout: Some(settings.stall_timeout_ns as f64 / 1e9),
        }
    }
}

impl RunSpec {
    /// The description of a validated run, every default filled in: written by `toml`, it loads
    /// back to the same run.
    pub fn of(
        scenario: &Scenario,
        settings: &RunSettings,
        faults: &FaultPlan,
        process_faults: &ProcessFaultPlan,
    ) -> Self {
        Self {
            run: RunTable::of(settings),
            faults: *faults,
            process_faults: process_faults.faults.clone(),
            ..Self::of_scenario(scenario)
        }
    }

    /// The description of a scenario alone (no run settings, no faults).
    pub fn of_scenario(scenario: &Scenario) -> Self {
        Self {
            plant: PlantTable::of(&scenario.plant),
            trigger: TriggerTable::of(scenario),
            simulation: SimulationTable::of(scenario),
            ..Self::default()
        }
    }

    /// One line of what the run runs: the trigger's and the simulation's values, the plant, the
    /// run settings and which channels and processes have faults.
    pub fn summary(&self) -> String {
        let params = Params {
            trigger: self.trigger.clone(),
            simulation: self.simulation.clone(),
        };
        let mut line = format!(
            "{}; {} plant",
            params.summary(),
            self.plant.model.as_deref().unwrap_or("paper")
        );
        let r = &self.run;
        if let (Some(speed), Some(wait)) = (r.speed, &r.wait) {
            line.push_str(&format!("; speed {speed}, {wait} wait"));
        }
        if let Some(interval) = r.sample_interval {
            line.push_str(&format!(", samples every {interval}"));
        }
        let faulted: Vec<&str> = crate::faults::Channel::ALL
            .into_iter()
            .filter(|&c| self.faults.channel(c).is_some())
            .map(crate::faults::Channel::as_str)
            .collect();
        if !faulted.is_empty() {
            line.push_str(&format!("; faults on {}", faulted.join(", ")));
        }
        if !self.process_faults.is_empty() {
            line.push_str(&format!("; {} process faults", self.process_faults.len()));
        }
        line
    }

    /// The spec as a scenario file.
    pub fn to_toml(&self) -> String {
        // Every value is a finite number, a string, a bool or a table of them: nothing TOML
        // cannot hold.
        toml::to_string(self).unwrap_or_default()
    }

    /// What the processes of a run compare before they join: a hash of the whole spec as
    /// written, so that a process started with any other value (a scenario, a setting or a
    /// fault) is refused. FNV-1a, whose value is fixed by its definition: every binary of a run
    /// computes the same one, whatever compiler built it.
    pub fn fingerprint(&self) -> String {
        let hash = self
            .to_toml()
            .bytes()
            .fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
                (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
            });
        format!("spec-{hash:016x}")
    }
}

/// The parameters a report gives: the spec's trigger and simulation tables, flattened (the
/// field names `a`, `b`, `tau`, `delta`, `period`, `horizon`, `x0`, `rtol`, `atol` are a stable
/// interface, `kind` beside them).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Params {
    /// The `[trigger]` table.
    #[serde(flatten)]
    pub trigger: TriggerTable,
    /// The `[simulation]` table.
    #[serde(flatten)]
    pub simulation: SimulationTable,
}

impl Params {
    /// The parameters of a scenario.
    pub fn of(scenario: &Scenario) -> Self {
        Self {
            trigger: TriggerTable::of(scenario),
            simulation: SimulationTable::of(scenario),
        }
    }

    /// One line for titles and summaries: `etm1: a = 0.294, b = 0.1, tau = 0.05, horizon = 10,
    /// x0 = (0.1, 0.2, -0.1)`, the values the spec gives, in the tables' order.
    pub fn summary(&self) -> String {
        let t = &self.trigger;
        let s = &self.simulation;
        let mut parts = Vec::new();
        let mut number = |name: &str, v: Option<f64>| {
            if let Some(v) = v {
                parts.push(format!("{name} = {v}"));
            }
        };
        number("a", t.a);
        number("b", t.b);
        number("tau", t.tau);
        number("delta", t.delta);
        number("period", t.period.map(|p| (p * 1e6).round() / 1e6));
        number("horizon", s.horizon);
        if let Some(x0) = &s.x0 {
            let cells: Vec<String> = x0.iter().map(f64::to_string).collect();
            parts.push(format!("x0 = ({})", cells.join(", ")));
        }
        format!(
            "{}: {}",
            t.kind.as_deref().unwrap_or("etm1"),
            parts.join(", ")
        )
    }
}

/// Why a run's description was refused: the error of the part that is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunSpecError {
    /// The scenario (plant, trigger, simulation), or the file itself.
    #[error(transparent)]
    Scenario(#[from] crate::scenario::ScenarioError),
    /// The run settings.
    #[error(transparent)]
    Run(#[from] crate::settings::RunArgsError),
    /// A message fault.
    #[error(transparent)]
    Fault(#[from] crate::faults::FaultParseError),
    /// A process fault.
    #[error(transparent)]
    ProcessFault(#[from] crate::process_faults::ProcessFaultError),
}

/// Why [`ResolvedRun::from_flags`] made no run.
#[derive(Debug, thiserror::Error)]
pub enum FromFlagsError {
    /// The flags do not parse.
    #[error("{0}")]
    Flags(Box<clap::Error>),
    /// They parse, but describe no valid run.
    #[error(transparent)]
    Spec(#[from] RunSpecError),
}

/// The flags of a command that describe a run, each over its part of the scenario file.
#[derive(Debug, Clone, Copy)]
pub struct RunFlags<'a> {
    /// The scenario flags, with `--scenario FILE`.
    pub scenario: &'a crate::scenario::ScenarioArgs,
    /// The run flags.
    pub run: &'a crate::settings::RunArgs,
    /// `--fault CHANNEL:SPEC` values.
    pub faults: &'a [String],
    /// `--kill ROLE@T` values.
    pub kills: &'a [String],
    /// `--pause ROLE@T:D` values.
    pub pauses: &'a [String],
}

/// A run's description, validated: what the code runs on.
#[derive(Debug, Clone, PartialEq)]
pub struct ResolvedRun {
    /// The scenario.
    pub scenario: Scenario,
    /// The run settings (a fresh run id unless one was given).
    pub settings: RunSettings,
    /// Message faults.
    pub faults: FaultPlan,
    /// Process faults.
    pub process_faults: ProcessFaultPlan,
    /// Whether the sample interval was given (by a flag or the file) rather than the default.
    pub sample_interval_given: bool,
    /// Whether the run id was given rather than made fresh.
    pub run_id_given: bool,
}

impl ResolvedRun {
    /// Reads the scenario file of `flags` (if any), lays every flag over it and validates the
    /// whole; a bad value from the file is reported at its line and column, one from a flag by
    /// its flag.
    ///
    /// ```
    /// use etic_spec::run_spec::{ResolvedRun, RunFlags};
    /// use etic_spec::scenario::ScenarioArgs;
    /// use etic_spec::settings::RunArgs;
    ///
    /// let dir = tempfile::tempdir().unwrap();
    /// let path = dir.path().join("run.toml");
    /// std::fs::write(&path, "[trigger]\ntau = 0.03\n[run]\nspeed = 10.0\n").unwrap();
    /// let scenario = ScenarioArgs { scenario: Some(path.clone()), horizon: Some(5.0), ..Default::default() };
    /// let flags = RunFlags { scenario: &scenario, run: &RunArgs::default(), faults: &[], kills: &[], pauses: &[] };
    /// let run = ResolvedRun::resolve(flags).unwrap();
    /// // The file's values, the flag's horizon, and the defaults for the rest.
    /// assert_eq!((run.scenario.tau, run.scenario.horizon, run.settings.speed), (0.03, 5.0, 10.0));
    /// assert_eq!(run.scenario.line.a, 0.294);
    ///
    /// // A bad value in the file is named where it stands.
    /// std::fs::write(&path, "[trigger]\ntau = -1.0\n").unwrap();
    /// let e = ResolvedRun::resolve(flags).unwrap_err().to_string();
    /// assert!(e.ends_with("run.toml:2:7: tau must be a non-negative finite number, got -1"), "{e}");
    /// ```
    pub fn resolve(flags: RunFlags<'_>) -> Result<Self, RunSpecError> {
        let resolved = flags.scenario.resolve()?;
        let file = resolved.file.as_ref();
        let scenario = &resolved.scenario;
        let faults = FaultPlan::over_file(flags.faults, file)?;
        faults.check_horizon(scenario.horizon)?;
        let settings = flags.run.validate_in(scenario, file)?;
        let process_faults =
            ProcessFaultPlan::over_file(flags.kills, flags.pauses, scenario.horizon, file)?;
        let from_file = |value: fn(&RunTable) -> bool| file.is_some_and(|f| value(&f.spec.run));
        Ok(Self {
            sample_interval_given: flags.run.sample_interval.is_some()
                || from_file(|r| r.sample_interval.is_some()),
            run_id_given: flags.run.run_id.is_some() || from_file(|r| r.run_id.is_some()),
            scenario: resolved.scenario,
            settings,
            faults,
            process_faults,
        })
    }

    /// The run that flags `args` describe, as a command line would give them (scenario, run,
    /// `--fault`, `--kill` and `--pause` flags): for tests and tools that make a run by hand.
    pub fn from_flags(args: &[&str]) -> Result<Self, FromFlagsError> {
        use clap::Parser;
        #[derive(Parser)]
        struct Flags {
            #[command(flatten)]
            scenario: crate::scenario::ScenarioArgs,
            #[command(flatten)]
            run: crate::settings::RunArgs,
            #[arg(long)]
            fault: Vec<String>,
            #[command(flatten)]
            process_faults: crate::process_faults::ProcessFaultArgs,
        }
        let flags = Flags::try_parse_from(std::iter::once("etic").chain(args.iter().copied()))
            .map_err(|e| FromFlagsError::Flags(Box::new(e)))?;
        Ok(Self::resolve(RunFlags {
            scenario: &flags.scenario,
            run: &flags.run,
            faults: &flags.fault,
            kills: &flags.process_faults.kill,
            pauses: &flags.process_faults.pause,
        })?)
    }

    /// The description of this run, every default filled in.
    pub fn spec(&self) -> RunSpec {
        RunSpec::of(
            &self.scenario,
            &self.settings,
            &self.faults,
            &self.process_faults,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::ScenarioArgs;

    #[test]
    fn a_linear_plant_with_sinusoidal_gains_round_trips_through_toml() {
        let spec = RunSpec {
            plant: PlantTable::of(&PlantSpec::Linear(crate::plants::LinearSpec {
                dim: 2,
                a: vec![0.0, 1.0, -2.0, 0.5],
                b: vec![0.0; 4],
                saturation: true,
                c: vec![
                    GainEntry {
                        value: -0.5,
                        ..Default::default()
                    },
                    GainEntry {
                        value: 0.1,
                        amplitude: 0.2,
                        omega: 3.0,
                        phase: std::f64::consts::FRAC_PI_2,
                    },
                    GainEntry::default(),
                    GainEntry {
                        value: -0.25,
                        ..Default::default()
                    },
                ],
            })),
            ..RunSpec::default()
        };
        let text = spec.to_toml();
        assert!(text.contains("model = \"linear\""), "{text}");
        assert!(text.contains("omega = 3.0"), "{text}");
        assert_eq!(toml::from_str::<RunSpec>(&text).unwrap(), spec);
    }

    #[test]
    fn the_summary_names_the_trigger_and_every_value_given() {
        let s = ScenarioArgs::default().validate().unwrap();
        assert_eq!(
            Params::of(&s).summary(),
            "etm1: a = 0.294, b = 0.1, tau = 0.05, horizon = 10, x0 = (0.1, 0.2, -0.1)"
        );
    }

    fn resolve_file(text: &str, flags: &[&str]) -> Result<ResolvedRun, FromFlagsError> {
        let dir = tempfile::Builder::new()
            .prefix("etic-spec-")
            .tempdir()
            .unwrap();
        let path = dir.path().join("spec.toml");
        std::fs::write(&path, text).unwrap();
        let path = path.display().to_string();
        let mut args = vec!["--spec", path.as_str()];
        args.extend_from_slice(flags);
        ResolvedRun::from_flags(&args)
    }

    #[test]
    fn a_written_spec_loads_back_to_the_same_run() {
        let text = "[plant]\nmodel = \"linear\"\na = [[0.0, 1.0], [-1.0, 0.0]]\n\
                    c = [[-0.5, { amplitude = 0.1, omega = 2.0 }], [0.0, -0.5]]\n\
                    [trigger]\nkind = \"etm3\"\n[simulation]\nx0 = [1.0, 0.0]\nhorizon = 4.0\n\
                    [run]\nspeed = 7.0\nstall_timeout = 0.7\n\
                    [faults.snapshot]\ndrop = 0.1\nreorder = 0.2\n\
                    [[process_faults]]\nrole = \"trigger\"\nat = 2.0\nkind = \"pause\"\nduration = 0.1\n";
        let first = resolve_file(text, &["--tau", "0.03", "--kill", "plant@1"]).unwrap();
        let spec = first.spec();
        assert_eq!(spec.trigger.delta, Some(0.015));
        assert_eq!(
            spec.process_faults.len(),
            1,
            "flags replace the file's process faults"
        );
        let again = resolve_file(&spec.to_toml(), &[]).unwrap();
        assert_eq!(
            again,
            ResolvedRun {
                run_id_given: true,
                sample_interval_given: true,
                ..first
            }
        );
        assert_eq!(again.spec().fingerprint(), spec.fingerprint());
    }

    #[test]
    fn a_bad_value_of_the_file_is_placed_where_it_stands() {
        for (text, expected) in [
            (
                "[faults.impulse]\ndrop = 1.5\n",
                ":2:8: [faults.impulse]: drop=1.5: expected a probability",
            ),
            (
                "[faults.state]\nreorder = 0.5\n",
                ":2:11: [faults.state]: reorder applies to",
            ),
            (
                "[faults.impulse]\nspeed = 1.0\n",
                ":2:1: unknown field `speed`",
            ),
            (
                "[[process_faults]]\nrole = \"plant\"\nat = 20.0\nkind = \"kill\"\n",
                ":3:6: at must be a model time in [0, 10)",
            ),
            (
                "[[process_faults]]\nrole = \"plant\"\nat = 2.0\nkind = \"pause\"\n",
                "a pause needs a duration",
            ),
            (
                "[[process_faults]]\nrole = \"motor\"\nat = 2.0\nkind = \"kill\"\n",
                "unknown variant `motor`",
            ),
            (
                "[run]\nstall_timeout = 0.1\n",
                ":2:17: stall-timeout 0.1: expected at least 0.5 s",
            ),
            (
                "[plant]\nmodel = \"cubic\"\nradius = 2.0\nrate = 1.0\n",
                ":4:8: rate does not apply to the cubic plant",
            ),
        ] {
            let e = resolve_file(text, &[]).unwrap_err().to_string();
            assert!(e.contains(expected), "{text:?}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
        // A flag for the channel replaces the file's table, bad value and all.
        assert!(resolve_file(
            "[faults.impulse]\ndrop = 1.5\n",
            &["--fault", "impulse:drop=0.5"]
        )
        .is_ok());
    }

    #[test]
    fn the_fingerprint_changes_with_any_value() {
        let s = ScenarioArgs::default().validate().unwrap();
        let base = RunSpec::of_scenario(&s);
        let mut other = base.clone();
        other.simulation.atol = Some(2e-12);
        assert_ne!(base.fingerprint(), other.fingerprint());
        assert_eq!(base.fingerprint(), base.clone().fingerprint());
    }
}

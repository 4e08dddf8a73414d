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
use crate::plants::GainEntry;
use crate::process_faults::ProcessFault;
use etic_model::short_number::short;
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
    /// `dx = C(t) x`), `"cubic"` (`f = g = x^3`), `"power-impulse"` (`f = c x`, `g = x^{3/2}`)
    /// or `"formula"` (`f` and `g` written as formulas).
    pub model: Option<String>,
    /// `f` of a formula plant: one formula of `x1..xn` per component.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub f: Option<Vec<String>>,
    /// `g` of a formula plant, the impulse `u = g(t, x)`: one formula of `t, x1..xn` per
    /// component.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub g: Option<Vec<String>>,
    /// The Lyapunov function's weight `P` of a formula plant (`V = sqrt(x' P x)`), as rows
    /// (`n x n`, symmetric positive definite) or `"lyapunov"` (solved from `J0' P + P J0 = -I`);
    /// left out, `V = ||x||`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub p: Option<toml::Value>,
    /// The certifier's budget of a formula plant: a number of boxes per constant (`500000`), a
    /// time per constant (`"30s"`) or both (`"500000,30s"`); left out, the default.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub certify_budget: Option<toml::Value>,
    /// `A` of a linear plant, as rows.
    pub a: Option<Vec<Vec<f64>>>,
    /// `B` of a linear plant, as rows (default zero).
    pub b: Option<Vec<Vec<f64>>>,
    /// Whether `h` is the saturation `clamp(z, -1, 1)` (default false: `h(x) = x`).
    pub saturation: Option<bool>,
    /// `C(t)` of a linear plant, as rows; each entry a number or a table
    /// `{ value, amplitude, omega, phase }` for `value + amplitude sin(omega t + phase)`.
    pub c: Option<Vec<Vec<GainValue>>>,
    /// The radius `R` of the ball of the scalar examples and of a formula plant (for which
    /// leaving it out means `R = inf`).
    pub radius: Option<f64>,
    /// The growth rate `c` of the power-impulse example.
    pub rate: Option<f64>,
    /// The constants the theorems use: `"certified"` (default; etic's rigorous bounds) or
    /// `"paper"` (the paper's closed forms, for the built-in plants only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub constants: Option<String>,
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
    /// The one-process simulation's integrator, `dopri5` (left out) or `dop853`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<String>,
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
    /// Trigger and actuator replicas, 1 or 2.
    pub replicas: Option<u32>,
    /// Plant replicas, 1 or 2 (at most `replicas`).
    pub plant_replicas: Option<u32>,
    /// Whether the roles run under `SCHED_FIFO`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub realtime: Option<bool>,
    /// Whether one machine plays two hosts bridged over Zenoh.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hosts: Option<bool>,
    /// Which roles share the plant's host across hosts: plant, plant-actuator or plant-trigger.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub split: Option<String>,
}

impl RunSpec {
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
            line.push_str(&format!("; speed {}, {wait} wait", short(speed)));
        }
        if let Some(interval) = r.sample_interval {
            line.push_str(&format!(", samples every {}", short(interval)));
        }
        // What makes two processes' specs differ is said here, so that a refusal to join shows
        // it: the replicas and the hosts' split too.
        match (r.replicas.unwrap_or(1), r.plant_replicas.unwrap_or(1)) {
            (1, 1) => {}
            (roles, 1) => line.push_str(&format!("; {roles} replicas")),
            (roles, plant) => line.push_str(&format!("; {roles} replicas, {plant} of the plant")),
        }
        if r.hosts == Some(true) {
            let split = r.split.as_deref().unwrap_or("plant");
            line.push_str(&format!("; across hosts, split {split}"));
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

    /// The spec as `etic scenario show` prints it for a reader: [`to_toml`](Self::to_toml) with
    /// every long number in exponent form (`tau = 1e-300`, not 300 zeros). It reads back to the
    /// same spec, every digit kept; the fingerprint stays that of `to_toml`.
    pub fn to_toml_for_reading(&self) -> String {
        compact_long_floats(&self.to_toml())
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

/// Float literals of TOML `text` that are longer than a reader can take in, rewritten in their
/// shortest exact form (strings left alone).
fn compact_long_floats(text: &str) -> String {
    const LONG: usize = 20;
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    let mut quote: Option<char> = None;
    let mut previous = '\n';
    while let Some(c) = rest.chars().next() {
        let number_starts = quote.is_none()
            && !(previous.is_ascii_alphanumeric() || previous == '_' || previous == '.')
            && (c.is_ascii_digit()
                || ((c == '-' || c == '+') && rest[1..].starts_with(|d: char| d.is_ascii_digit())));
        if number_starts {
            let end = rest
                .find(|d: char| !(d.is_ascii_alphanumeric() || matches!(d, '.' | '_' | '+' | '-')))
                .unwrap_or(rest.len());
            let token = &rest[..end];
            let float = token.contains(['.', 'e', 'E']);
            match token.replace('_', "").parse::<f64>() {
                Ok(v) if float && token.len() > LONG => {
                    let exact = etic_model::short_number::exact(v);
                    out.push_str(&exact);
                    // Still a float to TOML, never an integer.
                    if !exact.contains(['.', 'e', 'i', 'N']) {
                        out.push_str(".0");
                    }
                }
                _ => out.push_str(token),
            }
            previous = token.chars().last().unwrap_or(previous);
            rest = &rest[end..];
            continue;
        }
        match quote {
            Some(q) if c == q && previous != '\\' => quote = None,
            None if c == '"' || c == '\'' => quote = Some(c),
            _ => {}
        }
        // An escaped backslash escapes nothing after it.
        previous = if previous == '\\' && c == '\\' {
            ' '
        } else {
            c
        };
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    out
}

impl Params {
    /// One line for titles and summaries: `etm1: a = 0.294, b = 0.1, tau = 0.05, horizon = 10,
    /// x0 = (0.1, 0.2, -0.1)`, the values the spec gives, in the tables' order.
    pub fn summary(&self) -> String {
        let t = &self.trigger;
        let s = &self.simulation;
        let mut parts = Vec::new();
        let mut number = |name: &str, v: Option<f64>| {
            if let Some(v) = v {
                parts.push(format!("{name} = {}", short(v)));
            }
        };
        number("a", t.a);
        number("b", t.b);
        number("tau", t.tau);
        number("delta", t.delta);
        number("period", t.period.map(|p| (p * 1e6).round() / 1e6));
        number("horizon", s.horizon);
        if let Some(x0) = &s.x0 {
            let cells: Vec<String> = x0.iter().map(|&v| short(v).to_string()).collect();
            parts.push(format!("x0 = ({})", cells.join(", ")));
        }
        format!(
            "{}: {}",
            t.kind.as_deref().unwrap_or("etm1"),
            parts.join(", ")
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::ScenarioArgs;

    // Long numbers read as exponents, and read back to the same spec; strings stay as they are.
    #[test]
    fn a_spec_for_reading_has_no_long_numbers_and_reads_back_the_same() {
        let args = ScenarioArgs {
            tau: Some(1e-300),
            horizon: Some(1e3),
            x0: Some("0.123456789012345678,2e-200,-1e150".into()),
            ..ScenarioArgs::default()
        };
        let spec = crate::resolve::ResolvedRun::resolve(crate::resolve::RunFlags {
            scenario: &args,
            run: &Default::default(),
            faults: &[],
            kills: &[],
            pauses: &[],
        })
        .unwrap()
        .spec();
        let text = spec.to_toml_for_reading();
        assert!(text.contains("tau = 1e-300\n"), "{text}");
        assert!(text.contains("2e-200") && text.contains("-1e150"), "{text}");
        for line in text.lines() {
            assert!(line.len() < 100, "{line}");
        }
        let back: RunSpec = toml::from_str(&text).unwrap();
        assert_eq!(back.fingerprint(), spec.fingerprint(), "{text}");
        let quoted = compact_long_floats(
            "run_id = \"0.000000000000000000000001 \\\" 0.000000000000000000000001\"\ny = 5.0000000000000000000001\n",
        );
        assert_eq!(
            quoted,
            "run_id = \"0.000000000000000000000001 \\\" 0.000000000000000000000001\"\ny = 5.0\n"
        );
    }

    #[test]
    fn a_linear_plant_with_sinusoidal_gains_round_trips_through_toml() {
        let spec = RunSpec {
            plant: PlantTable::of(&crate::plants::PlantSpec::Linear(
                crate::plants::LinearSpec {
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
                },
            )),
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

    #[test]
    fn the_spec_summary_says_the_replicas_and_the_split_across_hosts() {
        let s = ScenarioArgs::default().validate().unwrap();
        let mut spec = RunSpec::of_scenario(&s);
        let plain = spec.summary();
        assert!(
            !plain.contains("replicas") && !plain.contains("hosts"),
            "{plain}"
        );
        spec.run.replicas = Some(2);
        spec.run.hosts = Some(true);
        spec.run.split = Some("plant-actuator".into());
        let line = spec.summary();
        assert!(
            line.contains("; 2 replicas; across hosts, split plant-actuator"),
            "{line}"
        );
        spec.run.plant_replicas = Some(2);
        spec.run.split = None;
        let line = spec.summary();
        assert!(
            line.contains("; 2 replicas, 2 of the plant; across hosts, split plant"),
            "{line}"
        );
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

//! The scenario flags shared by every etic command, and their validation into a [`Scenario`]: bad
//! input is rejected here, in one place, with one line that names the value and what is expected.

use crate::file_error::ScenarioFileError;
use crate::plants::{ConstantSet, FormulaSpec, GainEntry, LinearSpec, PlantSpec, MAX_PLANT_DIM};
use crate::quote::excerpt;
use crate::run_spec::{GainValue, Params, PlantTable, RunSpec, SimulationTable, TriggerTable};
use crate::scenario_file::LoadedFile;
use crate::theory::{Analysis, RunParameters, ThresholdLine, TriggerKind};
use crate::{Method, State, Tolerances};
use clap::{Args, ValueEnum};
use etic_model::formula_plant::{certifies_by_boxes_only, CertifyBudget, FormulaOptions, Weight};
use etic_model::short_number::{exact, short};
use etic_model::PlantConstants;
use std::path::PathBuf;

/// Dimension of the paper's Section V example.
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

/// `--constants` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ConstantsArg {
    /// etic's certified upper bounds (for the paper's example L1 = 6.4549, mu = 4.677).
    Certified,
    /// The paper's closed forms (L1 = ||A|| + ||B|| = 8.0099, mu = L1), to reproduce its numbers.
    Paper,
}

impl From<ConstantsArg> for ConstantSet {
    fn from(c: ConstantsArg) -> Self {
        match c {
            ConstantsArg::Certified => Self::Certified,
            ConstantsArg::Paper => Self::Paper,
        }
    }
}

/// `--method` values: the one-process simulation's integrator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// Dormand-Prince 5(4) with its 4th-order dense output: the real plant's integrator.
    Dopri5,
    /// Dormand-Prince 8(5,3) with its 7th-order dense output: fewer steps at tight tolerances.
    Dop853,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Self {
        match m {
            MethodArg::Dopri5 => Self::Dopri5,
            MethodArg::Dop853 => Self::Dop853,
        }
    }
}

/// The scenario as typed on the command line, over an optional scenario file. Every value left
/// out comes from the file, and failing that from the paper's Section V.
#[derive(Debug, Clone, Default, Args)]
pub struct ScenarioArgs {
    /// Read the run from a TOML file, a run spec (see examples/; `etic scenario show` prints
    /// one): plant, trigger, simulation, run settings and faults. Flags given as well override it.
    #[arg(long, visible_alias = "spec", value_name = "FILE.toml")]
    pub scenario: Option<PathBuf>,
    /// Event trigger [default: etm1].
    #[arg(long, value_enum)]
    pub trigger: Option<TriggerArg>,
    /// Height of the threshold line a*e^(-b t) at t = 0 [units of V; default 0.294].
    #[arg(long, allow_hyphen_values = true)]
    pub a: Option<f64>,
    /// Decay rate b of the threshold line [1/model s; default 0.1].
    #[arg(long, allow_hyphen_values = true)]
    pub b: Option<f64>,
    /// Actuation delay tau [model s]; default 0.05 for etm1 and tt, 0.04 for etm2 and etm3.
    #[arg(long, allow_hyphen_values = true)]
    pub tau: Option<f64>,
    /// Sampling period delta of etm2 and etm3 [model s]; default 0.015.
    #[arg(long, allow_hyphen_values = true)]
    pub delta: Option<f64>,
    /// Impulse period of tt [model s]; default T* = ln(1/rho(tau)) / (L1 + b).
    #[arg(long, allow_hyphen_values = true)]
    pub period: Option<f64>,
    /// Model time to simulate [model s; default 10]; at most ln(a/1e-140)/b (3211 for the
    /// paper's line), where V of a state below the threshold line leaves the range of f64.
    #[arg(long, allow_hyphen_values = true)]
    pub horizon: Option<f64>,
    /// Initial state, comma separated [units of x; default 0.1,0.2,-0.1].
    #[arg(long, allow_hyphen_values = true)]
    pub x0: Option<String>,
    /// The constants the theorems use: certified (etic's rigorous bounds) or paper (the paper's
    /// closed forms, for reproducing its numbers) [default: certified].
    #[arg(long, value_enum)]
    pub constants: Option<ConstantsArg>,
    /// Relative tolerance of the integrator, 1e-14 to 0.1 [default 1e-10].
    #[arg(long, allow_hyphen_values = true)]
    pub rtol: Option<f64>,
    /// Absolute tolerance of the integrator at t = 0 [units of x; default 1e-12]; it decays with
    /// the threshold line, as e^(-b t), so long runs keep their accuracy as the state decays.
    #[arg(long, allow_hyphen_values = true)]
    pub atol: Option<f64>,
    /// The budget of the certifier of a formula plant's constants: boxes per constant (500000),
    /// a time per constant (30s), or both (500000,30s) [default: 200000,20s]. Where it is spent
    /// the bounds are still sound, only looser; `etic run` takes boxes only (its processes each
    /// certify, and a clock would stop each at a different box).
    #[arg(long, value_name = "BOXES|SECONDSs", allow_hyphen_values = true)]
    pub certify_budget: Option<String>,
    /// Integrator of the one-process simulation [default: dopri5]: dop853 takes far fewer steps
    /// at rtol 1e-9 and below; the real plant process (`etic run`) steps with dopri5.
    #[arg(long, value_enum)]
    pub method: Option<MethodArg>,
}

/// A scenario with the file it came from, whose `[run]` and `[faults]` tables the run flags and
/// the fault flags fall back on.
#[derive(Debug, Clone)]
pub struct ResolvedScenario {
    /// The validated scenario.
    pub scenario: Scenario,
    /// The scenario file, if one was given.
    pub file: Option<LoadedFile>,
}

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// The plant.
    pub plant: PlantSpec,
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
    /// Initial state (as many components as the plant's dimension).
    pub x0: Vec<f64>,
    /// Integrator tolerances.
    pub tolerances: Tolerances,
    /// The constants the theorems are evaluated with.
    pub constants: ConstantSet,
    /// The one-process simulation's integrator.
    pub method: Method,
}

/// Why a scenario was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// The scenario file is unreadable, or wrong at a place it names.
    #[error(transparent)]
    File(#[from] ScenarioFileError),
    /// The plant model is not one etic knows.
    #[error("unknown plant model {:?}, expected paper, linear, cubic, power-impulse or formula", excerpt(.0))]
    UnknownPlant(String),
    /// The integration method is not one etic knows.
    #[error("unknown integration method {:?}, expected dopri5 or dop853", excerpt(.0))]
    UnknownMethod(String),
    /// The trigger kind is not one etic knows.
    #[error("unknown trigger kind {:?}, expected etm1, etm2, etm3 or tt", excerpt(.0))]
    UnknownTrigger(String),
    /// A value that must be positive and finite is not.
    #[error("--{flag} must be a positive finite number, got {}", short(*.value))]
    NotPositive {
        /// The flag, without dashes.
        flag: &'static str,
        /// The value given.
        value: f64,
    },
    /// A value that must be non-negative and finite is not.
    #[error("--{flag} must be a non-negative finite number, got {}", short(*.value))]
    Negative {
        /// The flag, without dashes.
        flag: &'static str,
        /// The value given.
        value: f64,
    },
    /// `--x0` is not a comma-separated list of numbers.
    #[error("--x0 must be comma-separated numbers, got {:?} ({detail})", excerpt(.text))]
    X0Syntax {
        /// What was typed.
        text: String,
        /// What is wrong with it.
        detail: String,
    },
    /// `--x0` has the wrong number of components.
    #[error("--x0 must have {expected} components for the {plant} plant, got {got} ({:?})", excerpt(.text))]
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
    /// The plant has no default initial state.
    #[error("--x0 is needed for the {plant} plant ({dim} components): only the paper's example has a default")]
    X0Missing {
        /// The plant's name.
        plant: &'static str,
        /// Its dimension.
        dim: usize,
    },
    /// The `[plant]` table of the scenario file is wrong.
    #[error("{0}")]
    BadPlant(String),
    /// `--certify-budget` is refused.
    #[error("--certify-budget: {detail}")]
    CertifyBudget {
        /// What was typed.
        text: String,
        /// What is wrong with it.
        detail: String,
    },
    /// A component of `--x0` is not finite.
    #[error("--x0 component {index} must be finite, got {value}")]
    X0NotFinite {
        /// 1-based component index.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// `V(x0) = ||x0||` is not finite in f64: the loop would start at `V = inf`.
    #[error(
        "--x0 {}: V(x0) = ||x0|| = {v0} in f64 (the sum of the squares overflows): expected an \
         initial state of norm below {MAX_X0_NORM:e}",
        excerpt(.text)
    )]
    X0NormNotFinite {
        /// The value given.
        text: String,
        /// `V(x0)` as the loop computes it.
        v0: f64,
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
    /// A value outside the range the run can serve, with the reason.
    #[error("--{flag} {}: {reason}", short(*.value))]
    OutOfRange {
        /// The flag, without dashes.
        flag: &'static str,
        /// The value given.
        value: f64,
        /// The accepted range and why.
        reason: String,
    },
    /// The paper's constants asked of a plant that has none.
    #[error(
        "--constants paper: a {plant} plant has only certified constants (the paper's closed \
         forms are of its Section V example and the linear family); leave it out or give certified"
    )]
    NoPaperConstants {
        /// The plant's name.
        plant: &'static str,
    },
    /// The file's `constants` is not a set etic knows.
    #[error("unknown constants {:?}, expected certified or paper", excerpt(.0))]
    UnknownConstants(String),
    /// The time-triggered default period does not exist for this delay.
    #[error(
        "--trigger tt needs --period: the default T* = ln(1/rho(tau))/(L1 + b) is {} at \
         tau = {}, not positive, because rho(tau) >= 1",
        short(*.t_star),
        short(*.tau)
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

fn parse_x0(text: &str, dim: usize, plant: &'static str) -> Result<Vec<f64>, ScenarioError> {
    let values = text
        .split(',')
        .map(|part| {
            part.trim()
                .parse::<f64>()
                .map_err(|e| ScenarioError::X0Syntax {
                    text: text.to_string(),
                    detail: format!("{:?}: {e}", excerpt(part.trim())),
                })
        })
        .collect::<Result<Vec<f64>, _>>()?;
    if values.len() != dim {
        return Err(ScenarioError::X0Length {
            text: text.to_string(),
            got: values.len(),
            expected: dim,
            plant,
        });
    }
    if let Some((i, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(ScenarioError::X0NotFinite {
            index: i + 1,
            value,
        });
    }
    // Computed as the loop computes V, unscaled: finite components can still overflow it.
    let v0 = values.iter().map(|v| v * v).sum::<f64>().sqrt();
    if !v0.is_finite() {
        return Err(ScenarioError::X0NormNotFinite {
            text: text.to_string(),
            v0,
        });
    }
    Ok(values)
}

/// The largest norm of an initial state whose `V = ||x||` f64 computes: the square root of the
/// largest f64, about 1.3e154.
pub const MAX_X0_NORM: f64 = 1.3e154;

/// A plant as the `[plant]` table gives it: ready, or formulas whose constants are certified
/// once the horizon (the range of `t`) is known.
enum PlantDraft<'a> {
    Ready(PlantSpec),
    Formula(FormulaDraft<'a>),
}

/// The checked keys of a formula plant, not yet compiled and certified.
struct FormulaDraft<'a> {
    /// The file the formulas stand in, which places a refusal.
    loaded: &'a LoadedFile,
    f: Vec<String>,
    g: Vec<String>,
    radius: f64,
    weight: Weight,
    /// The file's `certify_budget`, as written.
    budget: Option<String>,
}

/// The plant of a scenario file's `[plant]` table (the paper's example when there is none).
fn plant_of(file: Option<&LoadedFile>) -> Result<PlantDraft<'_>, ScenarioError> {
    let Some(loaded) = file else {
        return Ok(PlantDraft::Ready(PlantSpec::Paper));
    };
    let plant = PlantFile {
        loaded,
        table: &loaded.spec.plant,
        model: loaded.spec.plant.model.as_deref().unwrap_or("paper"),
    };
    const FORMULA_KEYS: [&str; 4] = ["f", "g", "p", "certify_budget"];
    let refuse = |keys: &[&str]| plant.refuse_keys_of_other_models(&[keys, &FORMULA_KEYS].concat());
    let ready = match plant.model {
        "paper" => {
            refuse(&["a", "b", "c", "saturation", "radius", "rate"])?;
            PlantSpec::Paper
        }
        "cubic" => {
            refuse(&["a", "b", "c", "saturation", "rate"])?;
            let spec = PlantSpec::Cubic {
                radius: plant.positive("radius", plant.table.radius)?,
            };
            spec.try_constants()
                .map_err(|e| plant.at_key("radius", e.to_string()))?;
            spec
        }
        "power-impulse" => {
            refuse(&["a", "b", "c", "saturation"])?;
            PlantSpec::PowerImpulse {
                c: plant.positive("rate", plant.table.rate)?,
                radius: plant.positive("radius", plant.table.radius)?,
            }
        }
        "linear" => {
            refuse(&["radius", "rate"])?;
            plant.linear()?
        }
        "formula" => {
            plant.refuse_keys_of_other_models(&["a", "b", "c", "saturation", "rate"])?;
            return plant.formula().map(PlantDraft::Formula);
        }
        other => {
            return Err(plant.at_key(
                "model",
                ScenarioError::UnknownPlant(other.to_string()).to_string(),
            ))
        }
    };
    Ok(PlantDraft::Ready(ready))
}

/// The certify budget `text` (from `--certify-budget`, or the file's key when `flag` is false),
/// refused with the reason in words.
fn certify_budget(text: &str) -> Result<CertifyBudget, String> {
    let budget: CertifyBudget = text.parse().map_err(|e| format!("{e}"))?;
    let gives_time = text.split(',').any(|part| part.trim().ends_with('s'));
    if gives_time && certifies_by_boxes_only() {
        return Err(format!(
            "{:?}: a time budget does not apply to a run: its processes each certify the plant, \
             and only a budget of boxes brings them to the same constants (a clock stops each at \
             a different box); give boxes only, e.g. 500000",
            excerpt(text)
        ));
    }
    Ok(budget)
}

impl FormulaDraft<'_> {
    /// Compiles the formulas and certifies the constants for `t` in `[0, horizon]` within the
    /// budget (`flagged`, else the file's); a refusal is placed at the formula's character in the
    /// file (`f[2]` at its line and column), or at `p` or `certify_budget`.
    fn certify(self, horizon: f64, flagged: Option<&str>) -> Result<PlantSpec, ScenarioError> {
        let loaded = self.loaded;
        let budget = match (flagged, &self.budget) {
            (Some(text), _) => {
                certify_budget(text).map_err(|detail| ScenarioError::CertifyBudget {
                    text: text.to_string(),
                    detail,
                })?
            }
            (None, Some(text)) => certify_budget(text).map_err(|detail| {
                loaded.error_at_key("plant.certify_budget", format!("certify_budget: {detail}"))
            })?,
            (None, None) => CertifyBudget::default(),
        };
        let options = FormulaOptions {
            radius: self.radius,
            horizon,
            weight: self.weight.clone(),
            budget,
        };
        let e = match FormulaSpec::with_options(&self.f, &self.g, &options) {
            Ok(spec) => return Ok(PlantSpec::Formula(spec)),
            Err(e) => e,
        };
        if let etic_model::formula_plant::FormulaPlantError::Weight(w) = &e {
            let key = match w {
                etic_formula::weighted::WeightError::NotSymmetric { i, j, .. } => {
                    format!("plant.p.{}.{}", j - 1, i - 1)
                }
                _ => "plant.p".to_string(),
            };
            let at = loaded
                .offset(&key)
                .or_else(|| loaded.offset("plant.p"))
                .unwrap_or(0);
            return Err(loaded.error_at(at, w.to_string()).into());
        }
        let offset = match e.place() {
            Some((component, column)) => {
                let key = match component {
                    etic_formula::Component::F(i) => format!("plant.f.{}", i - 1),
                    etic_formula::Component::G(i) => format!("plant.g.{}", i - 1),
                };
                loaded
                    .offset(&key)
                    .map(|start| start + offset_in_string(&loaded.text[start..], column))
            }
            None => None,
        };
        let at = offset
            .or_else(|| loaded.offset("plant.f"))
            .or_else(|| loaded.offset("plant.model"))
            .unwrap_or(0);
        Err(loaded.error_at(at, e.detail()).into())
    }
}

/// The byte offset, from the opening quote of the TOML string `raw` starts with, of the
/// character at 1-based `column` of the string's value: escapes (`\"`, `\u00e9`, a line-ending
/// backslash) take more bytes in the file than characters in the value.
fn offset_in_string(raw: &str, column: usize) -> usize {
    let (open, escapes) = if raw.starts_with("\"\"\"") {
        (3, true)
    } else if raw.starts_with("'''") {
        (3, false)
    } else {
        (1, raw.starts_with('"'))
    };
    let mut pos = open.min(raw.len());
    // A multi-line string drops the newline right after its opening delimiter.
    if open == 3 {
        pos += ["\r\n", "\n"]
            .iter()
            .find(|nl| raw[pos..].starts_with(**nl))
            .map_or(0, |nl| nl.len());
    }
    let mut decoded = 1;
    while decoded < column {
        let Some(c) = raw[pos..].chars().next() else {
            break;
        };
        if !(escapes && c == '\\') {
            pos += c.len_utf8();
            decoded += 1;
            continue;
        }
        match raw[pos + 1..].chars().next() {
            Some('u') => pos += 6,
            Some('U') => pos += 10,
            // A line-ending backslash drops the whitespace up to the next character.
            Some(w) if w.is_whitespace() => {
                pos += 1;
                while let Some(w) = raw[pos..].chars().next().filter(|w| w.is_whitespace()) {
                    pos += w.len_utf8();
                }
                continue;
            }
            Some(e) => pos += 1 + e.len_utf8(),
            None => break,
        }
        decoded += 1;
    }
    pos.min(raw.len())
}

/// A `[plant]` table being checked, with the file that places its values.
struct PlantFile<'a> {
    loaded: &'a LoadedFile,
    table: &'a PlantTable,
    model: &'a str,
}

impl<'a> PlantFile<'a> {
    /// An error at `key` of the table, or at the model's name if the file does not give `key`.
    fn at_key(&self, key: &str, message: String) -> ScenarioError {
        let path = format!("plant.{key}");
        let at = self
            .loaded
            .offset(&path)
            .or_else(|| self.loaded.offset("plant.model"))
            .unwrap_or(0);
        self.loaded.error_at(at, message).into()
    }

    /// Keys of one model given to another are mistakes, not silently ignored values.
    fn refuse_keys_of_other_models(&self, keys: &[&str]) -> Result<(), ScenarioError> {
        let t = self.table;
        let given = |key: &str| match key {
            "a" => t.a.is_some(),
            "b" => t.b.is_some(),
            "c" => t.c.is_some(),
            "saturation" => t.saturation.is_some(),
            "radius" => t.radius.is_some(),
            "f" => t.f.is_some(),
            "g" => t.g.is_some(),
            "p" => t.p.is_some(),
            "certify_budget" => t.certify_budget.is_some(),
            _ => t.rate.is_some(),
        };
        match keys.iter().find(|k| given(k)) {
            Some(key) => Err(self.at_key(
                key,
                format!("{key} does not apply to the {} plant", self.model),
            )),
            None => Ok(()),
        }
    }

    fn positive(&self, name: &str, v: Option<f64>) -> Result<f64, ScenarioError> {
        match v {
            Some(v) if v.is_finite() && v > 0.0 => Ok(v),
            Some(v) => Err(self.at_key(
                name,
                format!("{name} must be a positive finite number, got {}", short(v)),
            )),
            None => Err(self.at_key("model", format!("the {} plant needs {name}", self.model))),
        }
    }

    /// `m` as a flat row-major `dim x dim` matrix of finite entries.
    fn square(&self, name: &str, rows: &[Vec<f64>], dim: usize) -> Result<Vec<f64>, ScenarioError> {
        if rows.len() != dim || rows.iter().any(|r| r.len() != dim) {
            let shape: Vec<String> = rows.iter().map(|r| r.len().to_string()).collect();
            return Err(self.at_key(
                name,
                format!(
                    "{name} must be {dim}x{dim} like a, got rows of {} entries",
                    shape.join(", ")
                ),
            ));
        }
        let flat: Vec<f64> = rows.iter().flatten().copied().collect();
        if let Some(v) = flat.iter().find(|v| !v.is_finite()) {
            return Err(self.at_key(
                name,
                format!("{name} must have finite entries, got {}", short(*v)),
            ));
        }
        Ok(flat)
    }

    /// The impulse gain `C(t)` of a linear plant of dimension `dim`.
    fn gains(&self, rows: &[Vec<GainValue>], dim: usize) -> Result<Vec<GainEntry>, ScenarioError> {
        if rows.len() != dim || rows.iter().any(|r| r.len() != dim) {
            return Err(self.at_key("c", format!("c must be {dim}x{dim} like a")));
        }
        let entries: Vec<GainEntry> = rows
            .iter()
            .flatten()
            .cloned()
            .map(GainEntry::from)
            .collect();
        let finite = |e: &GainEntry| {
            [e.value, e.amplitude, e.omega, e.phase]
                .iter()
                .all(|v| v.is_finite())
        };
        if !entries.iter().all(finite) {
            return Err(self.at_key("c", "c must have finite entries".into()));
        }
        Ok(entries)
    }

    /// The keys of a formula plant: `f` and `g` of one dimension `n` in 1..=8, `radius` positive
    /// or left out (`R = inf`), `p` rows or `"lyapunov"` or left out, `certify_budget`.
    fn formula(&self) -> Result<FormulaDraft<'a>, ScenarioError> {
        let t = self.table;
        let needs = |key: &str, what: &str| {
            self.at_key(
                "model",
                format!("the formula plant needs {key} ({what}, one formula per component)"),
            )
        };
        let f =
            t.f.clone()
                .ok_or_else(|| needs("f", "its vector field x' = f(x)"))?;
        let g =
            t.g.clone()
                .ok_or_else(|| needs("g", "its impulse u = g(t, x)"))?;
        if f.is_empty() || f.len() > MAX_PLANT_DIM {
            return Err(self.at_key(
                "f",
                format!(
                    "f must have 1 to {MAX_PLANT_DIM} formulas (the dimension n of x1..xn), got {}",
                    f.len()
                ),
            ));
        }
        if g.len() != f.len() {
            return Err(self.at_key(
                "g",
                format!(
                    "g must have {} formulas like f (one per state component), got {}",
                    f.len(),
                    g.len()
                ),
            ));
        }
        let radius = match t.radius {
            None => f64::INFINITY,
            Some(r) if r > 0.0 => r,
            Some(r) => {
                return Err(self.at_key(
                    "radius",
                    format!(
                        "radius must be a positive number (or left out for R = inf), got {}",
                        short(r)
                    ),
                ))
            }
        };
        let budget = match &t.certify_budget {
            None => None,
            Some(toml::Value::Integer(boxes)) => Some(boxes.to_string()),
            Some(toml::Value::String(text)) => Some(text.clone()),
            Some(other) => {
                return Err(self.at_key(
                    "certify_budget",
                    format!(
                        "certify_budget must be a number of boxes (500000) or a string \
                         (\"30s\", \"500000,30s\"), got a {}",
                        other.type_str()
                    ),
                ))
            }
        };
        Ok(FormulaDraft {
            loaded: self.loaded,
            weight: self.weight(f.len())?,
            f,
            g,
            radius,
            budget,
        })
    }

    /// The Lyapunov function of a formula plant of dimension `n`: `p` as `n` rows of `n` finite
    /// numbers, `"lyapunov"`, or left out for `V = ||x||`.
    fn weight(&self, n: usize) -> Result<Weight, ScenarioError> {
        let expected = || {
            format!(
                "p must be {n} rows of {n} numbers (a symmetric positive definite P for \
                 V = sqrt(x' P x)) or \"lyapunov\""
            )
        };
        let rows = match &self.table.p {
            None => return Ok(Weight::Euclidean),
            Some(toml::Value::String(s)) if s == "lyapunov" => return Ok(Weight::Lyapunov),
            Some(toml::Value::String(s)) => {
                return Err(self.at_key("p", format!("{}, got {:?}", expected(), excerpt(s))))
            }
            Some(toml::Value::Array(rows)) => rows,
            Some(other) => {
                return Err(self.at_key("p", format!("{}, got a {}", expected(), other.type_str())))
            }
        };
        let shape: Vec<String> = rows
            .iter()
            .map(|r| {
                r.as_array()
                    .map_or("not a row".into(), |r| r.len().to_string())
            })
            .collect();
        if rows.len() != n
            || rows
                .iter()
                .any(|r| r.as_array().is_none_or(|r| r.len() != n))
        {
            return Err(self.at_key(
                "p",
                format!(
                    "{}, got {} rows ({})",
                    expected(),
                    rows.len(),
                    if shape.is_empty() {
                        "none".into()
                    } else {
                        format!("of {} entries", shape.join(", "))
                    }
                ),
            ));
        }
        let mut flat = Vec::with_capacity(n * n);
        for (i, row) in rows.iter().enumerate() {
            for (j, entry) in row.as_array().into_iter().flatten().enumerate() {
                let value = match entry {
                    toml::Value::Float(v) => *v,
                    toml::Value::Integer(v) => *v as f64,
                    _ => f64::NAN,
                };
                if !value.is_finite() {
                    return Err(self.at_key(
                        &format!("p.{i}.{j}"),
                        format!(
                            "p[{}][{}] must be a finite number, got {entry}",
                            i + 1,
                            j + 1
                        ),
                    ));
                }
                flat.push(value);
            }
        }
        Ok(Weight::Given(flat))
    }

    fn linear(&self) -> Result<PlantSpec, ScenarioError> {
        let t = self.table;
        let a = t.a.as_ref().ok_or_else(|| {
            self.at_key(
                "model",
                "the linear plant needs a (its matrix A, as rows)".into(),
            )
        })?;
        let dim = a.len();
        if dim == 0 || dim > MAX_PLANT_DIM {
            return Err(self.at_key(
                "a",
                format!(
                    "a must be a square matrix of dimension 1 to {MAX_PLANT_DIM}, got {dim} rows"
                ),
            ));
        }
        let a = self.square("a", a, dim)?;
        let b = match &t.b {
            Some(b) => self.square("b", b, dim)?,
            None => vec![0.0; dim * dim],
        };
        let c = t.c.as_ref().ok_or_else(|| {
            self.at_key(
                "model",
                "the linear plant needs c (its impulse gain C(t), as rows)".into(),
            )
        })?;
        let spec = PlantSpec::Linear(LinearSpec {
            dim,
            a,
            b,
            saturation: t.saturation.unwrap_or(false),
            c: self.gains(c, dim)?,
        });
        // A constant that is not a finite number would make every verdict meaningless: the
        // plant is refused at the matrix that makes it so, never run with a clamped value.
        spec.try_constants().map_err(|e| {
            let key = match e.matrix {
                "b" if t.b.is_some() => "b",
                "c" => "c",
                _ => "a",
            };
            self.at_key(
                key,
                format!("{e}; scale the model (e.g. its time unit) so that L1 and L2 are finite"),
            )
        })?;
        Ok(spec)
    }
}

impl ScenarioError {
    /// The flag (or file key) the error is about, if it is about one.
    pub fn flag(&self) -> Option<&'static str> {
        match self {
            Self::NotPositive { flag, .. }
            | Self::Negative { flag, .. }
            | Self::OutOfRange { flag, .. }
            | Self::NotApplicable { flag, .. } => Some(flag),
            Self::X0Syntax { .. }
            | Self::X0Length { .. }
            | Self::X0NotFinite { .. }
            | Self::X0NormNotFinite { .. }
            | Self::X0Missing { .. } => Some("x0"),
            Self::BadPlant(_) => Some("plant"),
            Self::UnknownTrigger(_) => Some("trigger"),
            Self::UnknownMethod(_) => Some("method"),
            Self::UnknownPlant(_) => Some("plant"),
            Self::NoDefaultPeriod { .. } => Some("period"),
            Self::NoPaperConstants { .. } | Self::UnknownConstants(_) => Some("constants"),
            Self::CertifyBudget { .. } => Some("certify-budget"),
            Self::File(_) => None,
        }
    }
}

/// A value and where it came from: `Some(offset)` into the scenario file, `None` for a flag.
type Sourced<T> = Option<(T, Option<usize>)>;

/// The flag's value if given, else the file's at `key`, with its offset.
fn pick<T: Clone>(
    flag: &Option<T>,
    file: Option<&LoadedFile>,
    key: &str,
    value: impl FnOnce(&crate::run_spec::RunSpec) -> Option<T>,
) -> Sourced<T> {
    match (flag, file) {
        (Some(v), _) => Some((v.clone(), None)),
        (None, Some(loaded)) => value(&loaded.spec).map(|v| (v, loaded.offset(key))),
        (None, None) => None,
    }
}

/// The values to validate, each with its origin.
struct Raw {
    trigger: Sourced<String>,
    a: Sourced<f64>,
    b: Sourced<f64>,
    tau: Sourced<f64>,
    delta: Sourced<f64>,
    period: Sourced<f64>,
    horizon: Sourced<f64>,
    x0: Sourced<String>,
    rtol: Sourced<f64>,
    atol: Sourced<f64>,
    constants: Sourced<String>,
    method: Sourced<String>,
}

impl Raw {
    /// Where in the file the value of `flag` came from, if it came from the file.
    fn origin(&self, flag: &str) -> Option<usize> {
        let at = |v: &Sourced<f64>| v.as_ref().and_then(|(_, o)| *o);
        match flag {
            "trigger" => self.trigger.as_ref().and_then(|(_, o)| *o),
            "x0" => self.x0.as_ref().and_then(|(_, o)| *o),
            "constants" => self.constants.as_ref().and_then(|(_, o)| *o),
            "a" => at(&self.a),
            "b" => at(&self.b),
            "tau" => at(&self.tau),
            "delta" => at(&self.delta),
            "period" => at(&self.period),
            "horizon" => at(&self.horizon),
            "rtol" => at(&self.rtol),
            "atol" => at(&self.atol),
            "method" => self.method.as_ref().and_then(|(_, o)| *o),
            _ => None,
        }
    }
}

fn value<T: Clone>(v: &Sourced<T>, default: T) -> T {
    v.as_ref().map_or(default, |(v, _)| v.clone())
}

impl ScenarioArgs {
    /// Checks every value and fills in the trigger-dependent defaults.
    pub fn validate(&self) -> Result<Scenario, ScenarioError> {
        Ok(self.resolve()?.scenario)
    }

    /// Reads the scenario file (if any), lays the flags over it, checks every value and fills in
    /// the defaults. A bad value that came from the file is reported at its line and column.
    pub fn resolve(&self) -> Result<ResolvedScenario, ScenarioError> {
        let file = self.scenario.as_deref().map(LoadedFile::load).transpose()?;
        let plant = plant_of(file.as_ref())?;
        let f = file.as_ref();
        // Read back as typed, and shown in a refusal: every digit, in exponent form if long.
        let x0_text = |x0: &Vec<f64>| x0.iter().map(|&v| exact(v)).collect::<Vec<_>>().join(",");
        let raw = Raw {
            trigger: pick(
                &self
                    .trigger
                    .map(|t| TriggerKind::from(t).as_str().to_string()),
                f,
                "trigger.kind",
                |s| s.trigger.kind.clone(),
            ),
            a: pick(&self.a, f, "trigger.a", |s| s.trigger.a),
            b: pick(&self.b, f, "trigger.b", |s| s.trigger.b),
            tau: pick(&self.tau, f, "trigger.tau", |s| s.trigger.tau),
            delta: pick(&self.delta, f, "trigger.delta", |s| s.trigger.delta),
            period: pick(&self.period, f, "trigger.period", |s| s.trigger.period),
            horizon: pick(&self.horizon, f, "simulation.horizon", |s| {
                s.simulation.horizon
            }),
            x0: pick(&self.x0, f, "simulation.x0", |s| {
                s.simulation.x0.as_ref().map(x0_text)
            }),
            rtol: pick(&self.rtol, f, "simulation.rtol", |s| s.simulation.rtol),
            atol: pick(&self.atol, f, "simulation.atol", |s| s.simulation.atol),
            constants: pick(
                &self
                    .constants
                    .map(|c| ConstantSet::from(c).as_str().to_string()),
                f,
                "plant.constants",
                |s| s.plant.constants.clone(),
            ),
            method: pick(
                &self.method.map(|m| Method::from(m).as_str().to_string()),
                f,
                "simulation.method",
                |s| s.simulation.method.clone(),
            ),
        };
        // A trigger given as a flag overrides the file's, and with it the file's keys that only
        // the file's trigger uses.
        let mut raw = raw;
        if let Some(flagged) = self.trigger.map(TriggerKind::from) {
            let from_file = |v: &Sourced<f64>| v.as_ref().is_some_and(|(_, o)| o.is_some());
            if !matches!(flagged, TriggerKind::Etm2 | TriggerKind::Etm3) && from_file(&raw.delta) {
                raw.delta = None;
            }
            if flagged != TriggerKind::Tt && from_file(&raw.period) {
                raw.period = None;
            }
        }
        let plant = match plant {
            PlantDraft::Ready(_) if self.certify_budget.is_some() => {
                let detail = "it applies to a formula plant only (model = \"formula\"): the \
                              other plants' constants are not found by a search"
                    .to_string();
                return Err(ScenarioError::CertifyBudget {
                    text: self.certify_budget.clone().unwrap_or_default(),
                    detail,
                });
            }
            PlantDraft::Ready(plant) => plant,
            PlantDraft::Formula(draft) => {
                // The certificate covers t in [0, horizon]: the horizon is checked first.
                let horizon = positive("horizon", value(&raw.horizon, 10.0))
                    .map_err(|e| placed(e, &raw, Some(draft.loaded)))?;
                draft.certify(horizon, self.certify_budget.as_deref())?
            }
        };
        match check(&raw, plant) {
            Ok(scenario) => Ok(ResolvedScenario { scenario, file }),
            Err(e) => Err(placed(e, &raw, file.as_ref())),
        }
    }
}

/// `e` placed at the file's line and column when the value it is about came from the file.
fn placed(e: ScenarioError, raw: &Raw, file: Option<&LoadedFile>) -> ScenarioError {
    match (e.flag().and_then(|flag| raw.origin(flag)), file) {
        (Some(offset), Some(loaded)) => {
            // In a file the value has no dashes: "tau must be ...", not "--tau ...".
            let text = e.to_string().replacen("--", "", 1);
            loaded.error_at(offset, text).into()
        }
        _ => e,
    }
}

/// Checks every value of `raw` and fills in the trigger-dependent defaults.
fn check(raw: &Raw, plant: PlantSpec) -> Result<Scenario, ScenarioError> {
    let trigger = check_trigger(raw)?;
    let line = ThresholdLine {
        a: positive("a", value(&raw.a, 0.294))?,
        b: positive("b", value(&raw.b, 0.1))?,
    };
    let default_tau = match trigger {
        TriggerKind::Etm1 | TriggerKind::Tt => 0.05,
        TriggerKind::Etm2 | TriggerKind::Etm3 => 0.04,
    };
    let tau = non_negative("tau", value(&raw.tau, default_tau))?;
    let delta = check_delta(raw, trigger)?;
    let constants = check_constants(raw, &plant)?;
    let period = check_period(raw, trigger, &plant, constants, tau, line)?;
    let x0 = check_x0(raw, &plant)?;
    let horizon = positive("horizon", value(&raw.horizon, 10.0))?;
    check_horizon(horizon, line)?;
    check_schedule(trigger, horizon, delta, period)?;
    let tolerances = check_tolerances(raw)?;
    let method = check_method(raw)?;
    Ok(Scenario {
        plant,
        trigger,
        line,
        tau,
        delta,
        period,
        horizon,
        x0,
        tolerances,
        constants,
        method,
    })
}

/// The constant set: certified unless `paper` is asked for, which a formula plant has not.
fn check_constants(raw: &Raw, plant: &PlantSpec) -> Result<ConstantSet, ScenarioError> {
    let name = value(&raw.constants, "certified".to_string());
    let set = ConstantSet::named(&name).ok_or(ScenarioError::UnknownConstants(name))?;
    if set == ConstantSet::Paper && plant.paper_constants().is_none() {
        return Err(ScenarioError::NoPaperConstants {
            plant: plant.name(),
        });
    }
    Ok(set)
}

/// The integration method's name, `dopri5` when none was given.
fn check_method(raw: &Raw) -> Result<Method, ScenarioError> {
    let name = value(&raw.method, Method::default().as_str().to_string());
    MethodArg::from_str(&name, false)
        .map(Method::from)
        .map_err(|_| ScenarioError::UnknownMethod(name.clone()))
}

/// The trigger's name, `etm1` when none was given.
fn check_trigger(raw: &Raw) -> Result<TriggerKind, ScenarioError> {
    let trigger_name = value(&raw.trigger, "etm1".to_string());
    TriggerArg::from_str(&trigger_name, false)
        .map(TriggerKind::from)
        .map_err(|_| ScenarioError::UnknownTrigger(trigger_name.clone()))
}

/// The sampling period: 0.015 by default for the sampled triggers (etm2, etm3), refused for the
/// others.
fn check_delta(raw: &Raw, trigger: TriggerKind) -> Result<Option<f64>, ScenarioError> {
    let sampled = matches!(trigger, TriggerKind::Etm2 | TriggerKind::Etm3);
    let given_delta = raw.delta.as_ref().map(|(v, _)| *v);
    match (sampled, given_delta) {
        (true, d) => Ok(Some(positive("delta", d.unwrap_or(0.015))?)),
        (false, None) => Ok(None),
        (false, Some(_)) => Err(ScenarioError::NotApplicable {
            flag: "delta",
            trigger: trigger.as_str(),
            used_by: "etm2 and etm3",
        }),
    }
}

/// The impulse period of tt: by default T* = ln(1/rho(tau)) / (L1 + b) of the plant, refused
/// for the other triggers.
fn check_period(
    raw: &Raw,
    trigger: TriggerKind,
    plant: &PlantSpec,
    constants: ConstantSet,
    tau: f64,
    line: ThresholdLine,
) -> Result<Option<f64>, ScenarioError> {
    let given_period = raw.period.as_ref().map(|(v, _)| *v);
    match (trigger, given_period) {
        (TriggerKind::Tt, Some(p)) => Ok(Some(positive("period", p)?)),
        (TriggerKind::Tt, None) => {
            let constants = plant.constants_for(constants);
            let t_star = (1.0 / constants.rho(tau)).ln() / (constants.l1 + line.b);
            if t_star.is_nan() || t_star <= 0.0 {
                return Err(ScenarioError::NoDefaultPeriod { tau, t_star });
            }
            Ok(Some(t_star))
        }
        (_, None) => Ok(None),
        (_, Some(_)) => Err(ScenarioError::NotApplicable {
            flag: "period",
            trigger: trigger.as_str(),
            used_by: "tt",
        }),
    }
}

/// The initial state: one value per dimension of the plant; only the paper's plant has a
/// default.
fn check_x0(raw: &Raw, plant: &PlantSpec) -> Result<Vec<f64>, ScenarioError> {
    match (&raw.x0, plant) {
        (Some((text, _)), PlantSpec::Formula(_)) => {
            let x0 = parse_x0(text, plant.dim(), plant.name())?;
            // A weighted V can overflow where ||x0|| does not.
            let v0 = plant.lyapunov(&x0);
            if !v0.is_finite() {
                return Err(ScenarioError::X0NormNotFinite {
                    text: text.clone(),
                    v0,
                });
            }
            Ok(x0)
        }
        (Some((text, _)), _) => parse_x0(text, plant.dim(), plant.name()),
        (None, PlantSpec::Paper) => Ok(vec![0.1, 0.2, -0.1]),
        (None, _) => Err(ScenarioError::X0Missing {
            plant: plant.name(),
            dim: plant.dim(),
        }),
    }
}

/// The integrator's tolerances: rtol inside [`MIN_RTOL`, `MAX_RTOL`], atol positive.
fn check_tolerances(raw: &Raw) -> Result<Tolerances, ScenarioError> {
    let rtol = positive("rtol", value(&raw.rtol, 1e-10))?;
    if !(MIN_RTOL..=MAX_RTOL).contains(&rtol) {
        return Err(ScenarioError::OutOfRange {
            flag: "rtol",
            value: rtol,
            reason: format!(
                "expected a relative tolerance in [{MIN_RTOL:e}, {MAX_RTOL}]: above it the \
                 integrator's error is too coarse for event times and verdicts to mean anything, \
                 below it the tolerance is rounding noise of f64 (1 ulp = 2.2e-16) that no step \
                 can meet"
            ),
        });
    }
    Ok(Tolerances {
        rtol,
        atol: positive("atol", value(&raw.atol, 1e-12))?,
    })
}

/// The loosest `--rtol` accepted.
pub const MAX_RTOL: f64 = 0.1;
/// The tightest `--rtol` accepted: about 45 ulps of f64.
pub const MIN_RTOL: f64 = 1e-14;
/// The smallest height of the threshold line a run may reach. `V = ||x||` is computed from the
/// squares of the components, which underflow below about 1.5e-154: a state that small reads as
/// `V = 0`, the trigger stops firing, and the state grows unseen until its squares are normal
/// again, 1e140 times above the line (seen at t = 6889 of the paper's loop). 1e-140 keeps the
/// state's squares normal with ten orders of magnitude to spare below the line. (Near t = 745/b
/// the line itself underflows to 0, every `V >= 0` is an event and every envelope ratio 0/0.)
pub const MIN_LINE_HEIGHT: f64 = 1e-140;
/// The most events a run may schedule or record (each event record is about 100 bytes, the
/// trigger's and the report's copies included: about 0.2 GB at the limit).
pub const MAX_EVENTS: f64 = 1e6;
/// The most samples a periodic trigger may take over a run (each costs an interpolation, less
/// than the integrator step `etic bench sim-speed` times: 1e9 of them are minutes).
pub const MAX_GRID_SAMPLES: f64 = 1e9;

/// Refuses a horizon past which the threshold line `a e^{-bt}` falls below [`MIN_LINE_HEIGHT`].
fn check_horizon(horizon: f64, line: ThresholdLine) -> Result<(), ScenarioError> {
    let limit = (line.a / MIN_LINE_HEIGHT).ln() / line.b;
    if horizon > limit {
        return Err(ScenarioError::OutOfRange {
            flag: "horizon",
            value: horizon,
            reason: format!(
                "expected at most {limit:.6e} for a = {} and b = {}: there the threshold line \
                 a e^(-bt) falls below {MIN_LINE_HEIGHT:e}, and V = ||x|| of a state that small \
                 can no longer be computed in f64 (its squares underflow); the state has then \
                 decayed by 140 orders of magnitude, and a shorter horizon shows all there is",
                short(line.a),
                short(line.b)
            ),
        });
    }
    Ok(())
}

/// Refuses a run that would schedule more impulses, or take more grid samples, than a run may.
fn check_schedule(
    trigger: TriggerKind,
    horizon: f64,
    delta: Option<f64>,
    period: Option<f64>,
) -> Result<(), ScenarioError> {
    let count = |step: f64| (horizon / step).floor();
    if let (TriggerKind::Tt, Some(p)) = (trigger, period) {
        let n = count(p);
        if n > MAX_EVENTS {
            return Err(ScenarioError::OutOfRange {
                flag: "period",
                value: p,
                reason: format!(
                    "the time-triggered period {} over horizon {} schedules {n:e} \
                     impulses; at most {MAX_EVENTS:e} are allowed (a longer period, or a shorter \
                     horizon)",
                    short(p),
                    short(horizon)
                ),
            });
        }
    }
    if let Some(d) = delta {
        let n = count(d);
        if n > MAX_GRID_SAMPLES {
            return Err(ScenarioError::OutOfRange {
                flag: "delta",
                value: d,
                reason: format!(
                    "the sampling period {} over horizon {} is {n:e} samples; at most \
                     {MAX_GRID_SAMPLES:e} are allowed (a longer delta, or a shorter horizon)",
                    short(d),
                    short(horizon)
                ),
            });
        }
    }
    // ETM1's events are at least Gamma apart when the theorem holds and nothing bounds them
    // when it does not: the loop itself stops at MAX_EVENTS (simulate's TooManyEvents).
    Ok(())
}

impl Scenario {
    /// What the theorems need to know about this scenario.
    pub fn run_parameters(&self) -> RunParameters {
        RunParameters {
            trigger: self.trigger,
            line: self.line,
            tau: self.tau,
            delta: self.delta.unwrap_or(0.0),
            period: self.period.unwrap_or(0.0),
            // V of the plant: ||x||, or a formula plant's sqrt(x' P x).
            v0: self.plant.lyapunov(&self.x0),
        }
    }
}

impl Scenario {
    /// The theorems' constants and conditions for this scenario's plant and parameters.
    pub fn analysis(&self) -> Analysis {
        let mut analysis = crate::theory::analyse(&self.plant_constants(), &self.run_parameters());
        analysis.notes.extend(self.plant.note());
        analysis
    }

    /// The plant's constants of the scenario's set: what the theorems are evaluated with.
    pub fn plant_constants(&self) -> PlantConstants {
        self.plant.constants_for(self.constants)
    }

    /// The initial state as a vector of the plant's dimension `N`.
    pub fn x0_state<const N: usize>(&self) -> State<N> {
        State::<N>::from_iterator(self.x0.iter().copied().chain(std::iter::repeat(0.0)))
    }
}

/// The scenario written back as the run spec's tables, every default filled in.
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
            PlantSpec::Formula(spec) => Self {
                f: Some(spec.f().to_vec()),
                g: Some(spec.g().to_vec()),
                // Left out, the radius is infinite.
                radius: Some(spec.radius()).filter(|r| r.is_finite()),
                // The keyword, not the solved matrix: the file says what P is for, and a file
                // edited to another f solves for its own P.
                p: match spec.weight() {
                    Weight::Euclidean => None,
                    Weight::Lyapunov => Some(toml::Value::String("lyapunov".into())),
                    Weight::Given(p) => Some(toml::Value::Array(
                        p.chunks(spec.dim())
                            .map(|row| {
                                toml::Value::Array(
                                    row.iter().map(|&v| toml::Value::Float(v)).collect(),
                                )
                            })
                            .collect(),
                    )),
                },
                // Left out, the default: specs without a budget read as before.
                certify_budget: Some(spec.budget())
                    .filter(|b| *b != CertifyBudget::default())
                    .map(|b| toml::Value::String(b.to_string())),
                ..named("formula")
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
            // Left out at the default, so files and reports of DOPRI5 runs read as before.
            method: (scenario.method != Method::default()).then(|| scenario.method.to_string()),
        }
    }
}

impl RunSpec {
    /// The description of a scenario alone (no run settings, no faults).
    pub fn of_scenario(scenario: &Scenario) -> Self {
        Self {
            plant: PlantTable {
                constants: Some(scenario.constants.as_str().to_string()),
                ..PlantTable::of(&scenario.plant)
            },
            trigger: TriggerTable::of(scenario),
            simulation: SimulationTable::of(scenario),
            ..Self::default()
        }
    }
}

impl Params {
    /// The parameters of a scenario.
    pub fn of(scenario: &Scenario) -> Self {
        Self {
            trigger: TriggerTable::of(scenario),
            simulation: SimulationTable::of(scenario),
        }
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
        assert_eq!(s.x0, vec![0.1, 0.2, -0.1]);
        let s = parse(&["--trigger", "etm2"]).unwrap();
        assert_eq!((s.tau, s.delta), (0.04, Some(0.015)));
        // T* of the constants used: the paper's 0.0136 with its own, 0.0374 with etic's.
        let s = parse(&["--trigger", "tt", "--constants", "paper"]).unwrap();
        assert!((s.period.unwrap() - 0.0135639768).abs() < 1e-9);
        let s = parse(&["--trigger", "tt"]).unwrap();
        assert!(
            (s.period.unwrap() - 0.0374047271).abs() < 1e-9,
            "{:?}",
            s.period
        );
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

    fn with_file(name: &str, text: &str, args: &[&str]) -> Result<Scenario, ScenarioError> {
        let dir = tempfile::Builder::new()
            .prefix("etic-scn-")
            .tempdir()
            .unwrap();
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        let path_text = path.display().to_string();
        let mut all = vec!["--scenario", path_text.as_str()];
        all.extend_from_slice(args);
        parse(&all)
    }

    #[test]
    fn the_constants_are_certified_by_default_and_the_papers_on_request() {
        let certified = parse(&[]).unwrap();
        assert_eq!(certified.constants, ConstantSet::Certified);
        let a = certified.analysis();
        assert!(a.l1 <= 6.46 && a.tau_max.unwrap() >= 0.0715, "{a:?}");
        let paper = parse(&["--constants", "paper"]).unwrap();
        let a = paper.analysis();
        assert!((a.l1 - 8.0098581551).abs() < 1e-9, "{}", a.l1);
        assert!(
            (a.tau_max.unwrap() - 0.057818).abs() < 1e-6,
            "{:?}",
            a.tau_max
        );
        // tt's default period is T* of the set used.
        let tt = |flags: &[&str]| {
            parse(&[&["--trigger", "tt"], flags].concat())
                .unwrap()
                .period
        };
        assert!((tt(&["--constants", "paper"]).unwrap() - 0.0135639768).abs() < 1e-9);
        assert!(tt(&[]).unwrap() > 0.03);
        // The file's key, written back by the run spec, and the flag over it.
        let file = "[plant]\nmodel = \"paper\"\nconstants = \"paper\"\n";
        let s = with_file("paper-constants", file, &[]).unwrap();
        assert_eq!(s.constants, ConstantSet::Paper);
        assert_eq!(
            RunSpec::of_scenario(&s).plant.constants.as_deref(),
            Some("paper")
        );
        let s = with_file("flag-over", file, &["--constants", "certified"]).unwrap();
        assert_eq!(s.constants, ConstantSet::Certified);
        let e = with_file("bad", "[plant]\nconstants = \"exact\"\n", &[]).unwrap_err();
        assert!(
            e.to_string()
                .ends_with(":2:13: unknown constants \"exact\", expected certified or paper"),
            "{e}"
        );
        // A formula plant has only certified constants.
        let formula = "[plant]\nmodel = \"formula\"\nf = [\"-x1\"]\ng = [\"-0.5*x1\"]\nconstants = \"paper\"\n[simulation]\nx0 = [1.0]\n";
        let e = with_file("formula-paper", formula, &[])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(":5:13: constants paper: a formula plant has only certified"),
            "{e}"
        );
        let e = with_file(
            "formula-flag",
            &formula.replace("constants = \"paper\"\n", ""),
            &["--constants", "paper"],
        )
        .unwrap_err()
        .to_string();
        assert!(e.starts_with("--constants paper: a formula plant"), "{e}");
    }

    #[test]
    fn a_scenario_file_sets_values_and_flags_override_it() {
        let text =
            "[trigger]\nkind = \"etm3\"\ntau = 0.03\ndelta = 0.01\n[simulation]\nhorizon = 4.0\n";
        let s = with_file("set", text, &[]).unwrap();
        assert_eq!(s.trigger, TriggerKind::Etm3);
        assert_eq!((s.tau, s.delta, s.horizon), (0.03, Some(0.01), 4.0));
        // Unset keys keep the paper's defaults.
        assert_eq!(s.line.a, 0.294);
        let s = with_file("override", text, &["--tau", "0.02", "--horizon", "2"]).unwrap();
        assert_eq!((s.tau, s.delta, s.horizon), (0.02, Some(0.01), 2.0));
    }

    #[test]
    fn the_method_is_dopri5_unless_a_flag_or_the_file_says_dop853() {
        assert_eq!(parse(&[]).unwrap().method, Method::Dopri5);
        assert_eq!(
            parse(&["--method", "dop853"]).unwrap().method,
            Method::Dop853
        );
        let file = "[simulation]\nmethod = \"dop853\"\n";
        let s = with_file("dop853", file, &[]).unwrap();
        assert_eq!(s.method, Method::Dop853);
        assert_eq!(
            with_file("flagged", file, &["--method", "dopri5"])
                .unwrap()
                .method,
            Method::Dopri5
        );
        // The run spec of a DOP853 run names it, and one of a DOPRI5 run reads as before.
        assert_eq!(SimulationTable::of(&s).method.as_deref(), Some("dop853"));
        assert_eq!(SimulationTable::of(&parse(&[]).unwrap()).method, None);
        let err = with_file("rk4", "[simulation]\nmethod = \"rk4\"\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            err.ends_with(":2:10: unknown integration method \"rk4\", expected dopri5 or dop853"),
            "{err}"
        );
    }

    #[test]
    fn a_bad_value_in_the_file_is_reported_at_its_place() {
        let err = with_file("bad", "[trigger]\ntau = -0.5\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            err.ends_with(":2:7: tau must be a non-negative finite number, got -0.5"),
            "{err}"
        );
        // The same value given as a flag is the flag's error.
        let err = with_file("badflag", "[trigger]\ntau = 0.05\n", &["--tau", "-1"])
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("--tau must be"), "{err}");
        let err = with_file("kind", "[trigger]\nkind = \"etm4\"\n", &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains(":2:8: unknown trigger kind \"etm4\""), "{err}");
        let err = with_file("plant", "[plant]\nmodel = \"pendulum\"\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(":2:9: unknown plant model \"pendulum\""),
            "{err}"
        );
        let err = with_file("x0", "[simulation]\nx0 = [1.0, 2.0]\n", &[])
            .unwrap_err()
            .to_string();
        assert!(err.contains(":2:6: x0 must have 3 components"), "{err}");
        let err = with_file("delta", "[trigger]\ndelta = 0.01\n", &[])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains(":2:9: delta does not apply to --trigger etm1"),
            "{err}"
        );
    }

    #[test]
    fn plant_tables_are_checked_where_they_stand() {
        let cases: &[(&str, &str)] = &[
            ("[plant]\nmodel = \"linear\"\na = [[1.0, 0.0], [0.0]]\nc = [[0.0, 0.0], [0.0, 0.0]]\n", ":3:5: a must be 2x2 like a, got rows of 2, 1 entries"),
            ("[plant]\nmodel = \"linear\"\na = [[1.0]]\n", ":2:9: the linear plant needs c"),
            ("[plant]\nmodel = \"linear\"\na = [[1.0]]\nc = [[{ amplitude = 1.0 }]]\n", ":4:7: missing field `omega`"),
            ("[plant]\nmodel = \"cubic\"\nradius = -1.0\n", ":3:10: radius must be a positive finite number, got -1"),
            ("[plant]\nmodel = \"cubic\"\nradius = 1.0\nrate = 2.0\n", ":4:8: rate does not apply to the cubic plant"),
            ("[plant]\nmodel = \"paper\"\nradius = 1.0\n", ":3:10: radius does not apply to the paper plant"),
            ("[plant]\nmodel = \"pendulum\"\n", ":2:9: unknown plant model \"pendulum\", expected paper, linear"),
            ("[plant]\nmodel = \"cubic\"\nradius = 1.0\n", "--x0 is needed for the cubic plant (1 components)"),
        ];
        for (i, (text, expected)) in cases.iter().enumerate() {
            let err = with_file(&format!("plant{i}"), text, &[])
                .unwrap_err()
                .to_string();
            assert!(err.contains(expected), "{text:?}: {err}");
            assert!(!err.contains('\n'), "{err}");
        }
        let s = with_file(
            "linear",
            "[plant]\nmodel = \"linear\"\na = [[0.0, 1.0], [-1.0, 0.0]]\nc = [[-0.5, 0.0], [0.0, -0.5]]\n[simulation]\nx0 = [1.0, 0.0]\n",
            &[],
        )
        .unwrap();
        assert_eq!(s.plant.dim(), 2);
        // ||A + 0|| = 1 (a rotation), ||I + C|| = 0.5.
        let c = s.plant.constants();
        assert!(
            (c.l1 - 1.0).abs() < 1e-12 && (c.l2 - 0.5).abs() < 1e-12,
            "{c:?}"
        );
        assert!(matches!(&s.plant, PlantSpec::Linear(l) if !l.saturation && l.b == [0.0; 4]));
    }

    #[test]
    fn a_column_of_a_formula_is_found_in_the_files_text() {
        // Plain, with escapes, a literal string, and a multi-line one after its newline.
        assert_eq!(offset_in_string("\"-x1 + t\"", 7), 7);
        assert_eq!(offset_in_string(r#""\u0020-x1 + t""#, 7), 12);
        assert_eq!(offset_in_string(r#""\"a\" + t""#, 7), 9);
        assert_eq!(offset_in_string("'-x1 + t'", 7), 7);
        assert_eq!(offset_in_string("\"\"\"\n-x1 + t\"\"\"", 7), 10);
        assert_eq!(offset_in_string("\"-x1\"", 9), 5);
    }

    #[test]
    fn formula_plants_are_refused_at_the_character_of_the_formula() {
        let head = "[plant]\nmodel = \"formula\"\n";
        let x0 = "[simulation]\nx0 = [0.1, 0.2]\n";
        let cases: &[(&str, &str)] = &[
            (
                "f = [\"x2\", \"-x1 + \\u0020t\"]\ng = [\"-x1\", \"-x2\"]\n",
                ":3:25: f[2]: `t` in f",
            ),
            (
                "f = [\"x2\", \"-x1 +\"]\ng = [\"-x1\", \"-x2\"]\n",
                ":3:18: f[2]: the formula ends early",
            ),
            (
                "f = [\"x2\", \"1 - x1\"]\ng = [\"-x1\", \"-x2\"]\n",
                ":3:13: f[2] = `1 - x1` is 1 at x = 0",
            ),
            (
                "f = [\"x2\", \"-x1^3\"]\ng = [\"-x1\", \"-x2\"]\n",
                ":3:14: f[2]: `x1^3` has a derivative in x1",
            ),
            (
                "f = [\"x2\", \"-x1/(x2 - 1)\"]\ng = [\"-x1\", \"-x2\"]\nradius = 2\n",
                ":3:13: f[2]: `-x1/(x2 - 1)`: it divides",
            ),
            (
                "f = [\"x2\", \"-x1\"]\ng = [\"-x1\"]\n",
                ":4:5: g must have 2 formulas like f",
            ),
            (
                "f = [\"x2\", \"-x1\"]\ng = [\"-x1\", \"-x2\"]\np = \"lyapunov\"\n",
                ":5:5: the linearisation J0 = J_f(0, 0) has an eigenvalue with real part 0 >= 0",
            ),
            (
                "f = [\"x2\", \"-x1\"]\ng = [\"-x1\", \"-x2\"]\nradius = -1\n",
                ":5:10: radius must be a positive number",
            ),
            ("f = []\ng = []\n", ":3:5: f must have 1 to 8 formulas"),
            (
                "g = [\"-x1\", \"-x2\"]\n",
                ":2:9: the formula plant needs f",
            ),
        ];
        for (i, (plant, expected)) in cases.iter().enumerate() {
            let text = format!("{head}{plant}{x0}");
            let err = with_file(&format!("formula{i}"), &text, &[])
                .unwrap_err()
                .to_string();
            assert!(err.contains(expected), "{text:?}: {err}");
            assert!(!err.contains('\n'), "{err}");
        }
        let s = with_file(
            "formula-ok",
            &format!(
                "{head}f = [\"x2\", \"-sin(x1) - 0.5*x2\"]\ng = [\"-0.8*x1\", \"-0.8*x2\"]\n{x0}"
            ),
            &["--horizon", "3"],
        )
        .unwrap();
        let PlantSpec::Formula(spec) = &s.plant else {
            panic!("{:?}", s.plant)
        };
        assert_eq!(
            (spec.dim(), spec.horizon(), spec.radius()),
            (2, 3.0, f64::INFINITY)
        );
        // Written back and read again, the same plant.
        let text = RunSpec::of_scenario(&s).to_toml();
        let back = with_file("formula-back", &text, &[]).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn a_trigger_flag_overrides_the_files_trigger_and_its_keys() {
        let text = "[trigger]\nkind = \"etm2\"\ntau = 0.04\ndelta = 0.02\n";
        let s = with_file("trig", text, &["--trigger", "etm1"]).unwrap();
        assert_eq!((s.trigger, s.delta), (TriggerKind::Etm1, None));
        let s = with_file("trig3", text, &["--trigger", "etm3"]).unwrap();
        assert_eq!((s.trigger, s.delta), (TriggerKind::Etm3, Some(0.02)));
        // Given as a flag, a key the trigger does not use is still an error.
        assert!(with_file("trigd", text, &["--trigger", "etm1", "--delta", "0.1"]).is_err());
    }
}

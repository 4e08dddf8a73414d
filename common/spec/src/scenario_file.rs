//! Scenario files: a TOML file with the plant, the trigger, its parameters, the horizon, the run
//! settings and the faults, read with the position of every value, so that a wrong key, type or
//! value is reported as `FILE:LINE:COLUMN: what is wrong`. Command-line flags override the file.

use serde::Deserialize;
use std::path::{Path, PathBuf};
use toml::Spanned;

/// The `[plant]` table.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// `"paper"` (the paper's Section V example), `"linear"` (`x' = A x + B h(x)`,
    /// `dx = C(t) x`), `"cubic"` (`f = g = x^3`) or `"power-impulse"` (`f = c x`, `g = x^{3/2}`).
    pub model: Option<Spanned<String>>,
    /// `A` of a linear plant, as rows.
    pub a: Option<Spanned<Vec<Vec<f64>>>>,
    /// `B` of a linear plant, as rows (default zero).
    pub b: Option<Spanned<Vec<Vec<f64>>>>,
    /// Whether `h` is the saturation `clamp(z, -1, 1)` (default false: `h(x) = x`).
    pub saturation: Option<Spanned<bool>>,
    /// `C(t)` of a linear plant, as rows; each entry a number or a table
    /// `{ value, amplitude, omega, phase }` for `value + amplitude sin(omega t + phase)`.
    pub c: Option<Spanned<Vec<Vec<GainValue>>>>,
    /// The radius `R` of the ball of the scalar examples.
    pub radius: Option<Spanned<f64>>,
    /// The growth rate `c` of the power-impulse example.
    pub rate: Option<Spanned<f64>>,
}

/// One entry of `C(t)` in a file.
#[derive(Debug, Clone)]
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

/// A sinusoidal entry of `C(t)`.
#[derive(Debug, Clone, Deserialize)]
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

/// The `[trigger]` table.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerSection {
    /// `etm1`, `etm2`, `etm3` or `tt`.
    pub kind: Option<Spanned<String>>,
    /// Height of the threshold line at t = 0.
    pub a: Option<Spanned<f64>>,
    /// Decay rate of the threshold line.
    pub b: Option<Spanned<f64>>,
    /// Actuation delay.
    pub tau: Option<Spanned<f64>>,
    /// Sampling period of etm2 and etm3.
    pub delta: Option<Spanned<f64>>,
    /// Impulse period of tt.
    pub period: Option<Spanned<f64>>,
}

/// The `[simulation]` table.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSection {
    /// Model time to simulate.
    pub horizon: Option<Spanned<f64>>,
    /// Initial state.
    pub x0: Option<Spanned<Vec<f64>>>,
    /// Relative tolerance.
    pub rtol: Option<Spanned<f64>>,
    /// Absolute tolerance at t = 0.
    pub atol: Option<Spanned<f64>>,
}

/// The `[run]` table: how the real loop runs.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSection {
    /// Model seconds per wall second.
    pub speed: Option<Spanned<f64>>,
    /// `block`, `spin` or `hybrid`.
    pub wait: Option<Spanned<String>>,
    /// Longest model time between two state samples.
    pub sample_interval: Option<Spanned<f64>>,
    /// Wall seconds of silence after which a peer counts as hung.
    pub stall_timeout: Option<Spanned<f64>>,
}

/// One channel's faults, as in `--fault CHANNEL:SPEC`.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChannelFaults {
    /// Constant extra delay [model s].
    pub delay: Option<f64>,
    /// Uniform extra delay in [0, jitter) [model s].
    pub jitter: Option<f64>,
    /// Probability of loss.
    pub drop: Option<f64>,
    /// Probability of a duplicate.
    pub dup: Option<f64>,
    /// Probability of being held back behind the next message.
    pub reorder: Option<f64>,
    /// Seed of the channel's random stream.
    pub seed: Option<u64>,
}

/// The `[faults.CHANNEL]` tables.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultsSection {
    /// Plant to trigger.
    pub state: Option<Spanned<ChannelFaults>>,
    /// Trigger to actuator.
    pub snapshot: Option<Spanned<ChannelFaults>>,
    /// Actuator to plant.
    pub impulse: Option<Spanned<ChannelFaults>>,
}

/// The whole file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    /// `[plant]`.
    #[serde(default)]
    pub plant: PlantSection,
    /// `[trigger]`.
    #[serde(default)]
    pub trigger: TriggerSection,
    /// `[simulation]`.
    #[serde(default)]
    pub simulation: SimulationSection,
    /// `[run]`.
    #[serde(default)]
    pub run: RunSection,
    /// `[faults.state]`, `[faults.snapshot]`, `[faults.impulse]`.
    #[serde(default)]
    pub faults: FaultsSection,
}

/// Why a scenario file was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioFileError {
    /// The file could not be read.
    #[error("--scenario {path}: {detail}")]
    Unreadable {
        /// The file.
        path: String,
        /// The OS error.
        detail: String,
    },
    /// A key, a type or a value is wrong at this place in the file.
    #[error("{path}:{line}:{column}: {message}")]
    At {
        /// The file.
        path: String,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
}

/// A scenario file as read, with its text for locating values.
#[derive(Debug, Clone)]
pub struct LoadedFile {
    /// Where it was read from.
    pub path: PathBuf,
    /// Its text.
    pub text: String,
    /// Its contents.
    pub file: ScenarioFile,
}

/// The largest scenario file read [bytes]. The paper's scenario is under 1 KiB and an 8x8 plant
/// with sinusoidal gains a few KiB; a limit keeps `--scenario /dev/zero` or a runaway generated file
/// from filling memory before a line of it is parsed.
pub const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// The text of a scenario file, read only if it is a regular file of at most
/// [`MAX_SCENARIO_BYTES`]: a FIFO would block the read forever and a device never ends.
///
/// The path is checked before it is opened, and the opened descriptor again (a path swapped in
/// between is caught); it is opened non-blocking so that not even a FIFO swapped in at that moment
/// can block the open, and the read stops one byte past the limit whatever the file does meanwhile.
fn read_bounded(path: &Path) -> Result<String, String> {
    use std::io::Read as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let check = |meta: &std::fs::Metadata| -> Result<(), String> {
        if !meta.is_file() {
            return Err(format!(
                "is not a regular file (it is a {}): a scenario is read from a file",
                kind_of(meta)
            ));
        }
        if meta.len() > MAX_SCENARIO_BYTES {
            return Err(too_large(meta.len()));
        }
        Ok(())
    };
    check(&std::fs::metadata(path).map_err(|e| e.to_string())?)?;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(|e| e.to_string())?;
    check(&file.metadata().map_err(|e| e.to_string())?)?;
    let mut bytes = Vec::new();
    file.take(MAX_SCENARIO_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| e.to_string())?;
    if bytes.len() as u64 > MAX_SCENARIO_BYTES {
        return Err(too_large(bytes.len() as u64));
    }
    String::from_utf8(bytes).map_err(|e| format!("is not UTF-8 text ({e})"))
}

fn too_large(len: u64) -> String {
    format!(
        "is {len} bytes, more than the {MAX_SCENARIO_BYTES} bytes (1 MiB) a scenario file may have"
    )
}

fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt as _;
    let t = meta.file_type();
    if t.is_dir() {
        "directory"
    } else if t.is_fifo() {
        "FIFO"
    } else if t.is_char_device() {
        "character device"
    } else if t.is_block_device() {
        "block device"
    } else if t.is_socket() {
        "socket"
    } else {
        "special file"
    }
}

/// 1-based line and column of byte `offset` in `text`.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(before.chars().count(), |nl| {
        before[nl + 1..].chars().count()
    }) + 1;
    (line, column)
}

impl LoadedFile {
    /// Reads and parses `path`.
    pub fn load(path: &Path) -> Result<Self, ScenarioFileError> {
        let text = read_bounded(path).map_err(|detail| ScenarioFileError::Unreadable {
            path: path.display().to_string(),
            detail,
        })?;
        let file: ScenarioFile = toml::from_str(&text).map_err(|e| {
            let (line, column) = e
                .span()
                .map_or((1, 1), |span| line_column(&text, span.start));
            ScenarioFileError::At {
                path: path.display().to_string(),
                line,
                column,
                message: e.message().trim().to_string(),
            }
        })?;
        Ok(Self {
            path: path.to_path_buf(),
            text,
            file,
        })
    }

    /// An error about the value whose span starts at byte `offset`.
    pub fn error_at(&self, offset: usize, message: impl Into<String>) -> ScenarioFileError {
        let (line, column) = line_column(&self.text, offset);
        ScenarioFileError::At {
            path: self.path.display().to_string(),
            line,
            column,
            message: message.into(),
        }
    }

    /// The `[faults]` tables as `--fault CHANNEL:SPEC` values.
    pub fn fault_specs(&self) -> Vec<String> {
        let f = &self.file.faults;
        [
            ("state", &f.state),
            ("snapshot", &f.snapshot),
            ("impulse", &f.impulse),
        ]
        .into_iter()
        .filter_map(|(channel, spec)| {
            let spec = spec.as_ref()?.get_ref();
            let mut parts = Vec::new();
            let mut push = |key: &str, v: Option<String>| {
                if let Some(v) = v {
                    parts.push(format!("{key}={v}"));
                }
            };
            push("delay", spec.delay.map(|v| v.to_string()));
            push("jitter", spec.jitter.map(|v| v.to_string()));
            push("drop", spec.drop.map(|v| v.to_string()));
            push("dup", spec.dup.map(|v| v.to_string()));
            push("reorder", spec.reorder.map(|v| v.to_string()));
            push("seed", spec.seed.map(|v| v.to_string()));
            (!parts.is_empty()).then(|| format!("{channel}:{}", parts.join(",")))
        })
        .collect()
    }

    /// Where the `[faults.CHANNEL]` table of `channel` starts, if the file has one.
    pub fn fault_offset(&self, channel: &str) -> Option<usize> {
        let f = &self.file.faults;
        match channel {
            "state" => f.state.as_ref(),
            "snapshot" => f.snapshot.as_ref(),
            "impulse" => f.impulse.as_ref(),
            _ => None,
        }
        .map(|s| s.span().start)
    }
}

/// The `[plant]` table of `plant`.
pub fn plant_toml(plant: &crate::plants::PlantSpec) -> String {
    use crate::plants::PlantSpec;
    let rows = |dim: usize, m: &[f64]| {
        m.chunks(dim)
            .map(|r| {
                let cells: Vec<String> = r.iter().map(|v| format!("{v:?}")).collect();
                format!("[{}]", cells.join(", "))
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    match plant {
        PlantSpec::Paper => "[plant]\nmodel = \"paper\"\n".into(),
        PlantSpec::Cubic { radius } => format!("[plant]\nmodel = \"cubic\"\nradius = {radius:?}\n"),
        PlantSpec::PowerImpulse { c, radius } => {
            format!("[plant]\nmodel = \"power-impulse\"\nrate = {c:?}\nradius = {radius:?}\n")
        }
        PlantSpec::Linear(l) => {
            let c = l
                .c
                .chunks(l.dim)
                .map(|r| {
                    let cells: Vec<String> = r
                        .iter()
                        .map(|e| {
                            if e.amplitude == 0.0 {
                                format!("{:?}", e.value)
                            } else {
                                format!(
                                    "{{ value = {:?}, amplitude = {:?}, omega = {:?}, phase = {:?} }}",
                                    e.value, e.amplitude, e.omega, e.phase
                                )
                            }
                        })
                        .collect();
                    format!("[{}]", cells.join(", "))
                })
                .collect::<Vec<_>>()
                .join(", ");
            format!(
                "[plant]\nmodel = \"linear\"\na = [{}]\nb = [{}]\nsaturation = {}\nc = [{c}]\n",
                rows(l.dim, &l.a),
                rows(l.dim, &l.b),
                l.saturation
            )
        }
    }
}

/// The effective scenario, run settings and faults as a scenario file: what `etic scenario show`
/// prints, and loads back to the same run.
pub fn effective_toml(
    scenario: &crate::scenario::Scenario,
    run: &crate::settings::RunSettings,
    faults: &crate::faults::FaultPlan,
) -> String {
    use std::fmt::Write as _;
    // `{:?}` prints every f64 so that it reads back exactly, and always as a TOML float.
    let mut out = String::new();
    let _ = writeln!(out, "{}", plant_toml(&scenario.plant));
    let _ = writeln!(out, "[trigger]\nkind = \"{}\"", scenario.trigger.as_str());
    let _ = writeln!(
        out,
        "a = {:?}\nb = {:?}\ntau = {:?}",
        scenario.line.a, scenario.line.b, scenario.tau
    );
    if let Some(d) = scenario.delta {
        let _ = writeln!(out, "delta = {d:?}");
    }
    if let Some(p) = scenario.period {
        let _ = writeln!(out, "period = {p:?}");
    }
    let x0: Vec<String> = scenario.x0.iter().map(|v| format!("{v:?}")).collect();
    let _ = writeln!(
        out,
        "\n[simulation]\nhorizon = {:?}\nx0 = [{}]\nrtol = {:?}\natol = {:?}",
        scenario.horizon,
        x0.join(", "),
        scenario.tolerances.rtol,
        scenario.tolerances.atol
    );
    let _ = writeln!(
        out,
        "\n[run]\nspeed = {:?}\nwait = \"{}\"\nsample_interval = {:?}\nstall_timeout = {:?}",
        run.speed,
        run.wait.as_str(),
        run.sample_interval,
        run.stall_timeout_ns as f64 / 1e9
    );
    for (name, spec) in [
        ("state", faults.state),
        ("snapshot", faults.snapshot),
        ("impulse", faults.impulse),
    ] {
        if let Some(f) = spec {
            let _ = writeln!(
                out,
                "\n[faults.{name}]\ndelay = {:?}\njitter = {:?}\ndrop = {:?}\ndup = {:?}\nreorder = {:?}\nseed = {}",
                f.delay, f.jitter, f.drop, f.dup, f.reorder, f.seed
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load_text(name: &str, text: &str) -> Result<LoadedFile, ScenarioFileError> {
        let dir = tempfile::Builder::new()
            .prefix("etic-sf-")
            .tempdir()
            .unwrap();
        let path = dir.path().join(format!("{name}.toml"));
        std::fs::write(&path, text).unwrap();
        LoadedFile::load(&path)
    }

    #[test]
    fn every_table_reads() {
        let f = load_text(
            "ok",
            "[plant]\nmodel = \"paper\"\n[trigger]\nkind = \"etm2\"\ntau = 0.04\ndelta = 0.015\n\
             [simulation]\nhorizon = 5.0\nx0 = [0.1, 0.2, -0.1]\n[run]\nspeed = 10.0\nwait = \"hybrid\"\n\
             [faults.impulse]\ndelay = 0.01\nseed = 7\n",
        )
        .unwrap();
        assert_eq!(f.file.trigger.kind.as_ref().unwrap().get_ref(), "etm2");
        assert_eq!(*f.file.simulation.horizon.as_ref().unwrap().get_ref(), 5.0);
        assert_eq!(
            f.fault_specs(),
            vec!["impulse:delay=0.01,seed=7".to_string()]
        );
    }

    #[test]
    fn an_unknown_key_names_line_and_column() {
        let e = load_text("unknown", "[trigger]\ntau = 0.05\n  tua = 0.1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains(":3:3: unknown field `tua`"), "{e}");
    }

    #[test]
    fn a_wrong_type_names_line_and_column() {
        let e = load_text("type", "[simulation]\nhorizon = \"long\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains(":2:11: "), "{e}");
        assert!(e.contains("expected f64"), "{e}");
    }

    #[test]
    fn a_missing_file_is_named() {
        let e = LoadedFile::load(Path::new("/nonexistent/x.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("--scenario /nonexistent/x.toml: "), "{e}");
    }

    #[test]
    fn only_regular_files_under_the_limit_are_read() {
        let e = LoadedFile::load(Path::new("/dev/zero"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("is not a regular file (it is a character device)"),
            "{e}"
        );
        let e = LoadedFile::load(Path::new("/")).unwrap_err().to_string();
        assert!(e.contains("(it is a directory)"), "{e}");
        let scratch = tempfile::Builder::new()
            .prefix("etic-sf-big-")
            .tempdir()
            .unwrap();
        let dir = scratch.path();
        let big = dir.join("big.toml");
        std::fs::write(&big, vec![b'#'; MAX_SCENARIO_BYTES as usize + 1]).unwrap();
        let e = LoadedFile::load(&big).unwrap_err().to_string();
        assert!(e.contains("is 1048577 bytes, more than the 1048576"), "{e}");
        let fifo = dir.join("fifo.toml");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = LoadedFile::load(&fifo).unwrap_err().to_string();
        assert!(e.contains("(it is a FIFO)"), "{e}");
    }

    #[test]
    fn line_and_column_count_from_one() {
        assert_eq!(line_column("ab\ncd", 0), (1, 1));
        assert_eq!(line_column("ab\ncd", 4), (2, 2));
    }
}

//! Scenario files: a TOML file holding a [`RunSpec`] (plant, trigger, simulation, run settings,
//! faults), read with the position of every value, so that a wrong key, type or value is reported
//! as `FILE:LINE:COLUMN: what is wrong`. Command-line flags override the file.

use crate::file_error::ScenarioFileError;
use crate::run_spec::RunSpec;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A scenario file as read: its spec, and where each of its values stands in its text.
#[derive(Debug, Clone)]
pub struct LoadedFile {
    /// Where it was read from.
    pub path: PathBuf,
    /// Its text.
    pub text: String,
    /// Its contents.
    pub spec: RunSpec,
    /// Byte offset of every value, by its dotted key path (`trigger.tau`, `process_faults.0.at`).
    offsets: BTreeMap<String, usize>,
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
                file_kind(meta)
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

/// What a path that is not a regular file is, in words (`FIFO`, `character device`, ...).
pub fn file_kind(meta: &std::fs::Metadata) -> &'static str {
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

/// Records the offset of every value under `path` (dotted keys, array items by index).
fn collect_offsets(path: &str, item: &toml_edit::Item, into: &mut BTreeMap<String, usize>) {
    use toml_edit::Item;
    match item {
        Item::Table(table) => {
            for (key, value) in table.iter() {
                let key = join_key(path, key);
                into.extend(value.span().map(|s| (key.clone(), s.start)));
                collect_offsets(&key, value, into);
            }
        }
        Item::ArrayOfTables(tables) => {
            for (i, table) in tables.iter().enumerate() {
                let key = join_key(path, &i.to_string());
                into.extend(table.span().map(|s| (key.clone(), s.start)));
                for (name, value) in table.iter() {
                    let name = join_key(&key, name);
                    into.extend(value.span().map(|s| (name.clone(), s.start)));
                    collect_offsets(&name, value, into);
                }
            }
        }
        Item::Value(value) => collect_value_offsets(path, value, into),
        Item::None => {}
    }
}

fn collect_value_offsets(path: &str, value: &toml_edit::Value, into: &mut BTreeMap<String, usize>) {
    let children: Vec<(String, &toml_edit::Value)> = match value {
        toml_edit::Value::Array(items) => items
            .iter()
            .enumerate()
            .map(|(i, v)| (join_key(path, &i.to_string()), v))
            .collect(),
        toml_edit::Value::InlineTable(table) => {
            table.iter().map(|(k, v)| (join_key(path, k), v)).collect()
        }
        _ => Vec::new(),
    };
    for (key, child) in children {
        into.extend(child.span().map(|s| (key.clone(), s.start)));
        collect_value_offsets(&key, child, into);
    }
}

fn join_key(path: &str, key: &str) -> String {
    if path.is_empty() {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

impl LoadedFile {
    /// Reads and parses `path`.
    pub fn load(path: &Path) -> Result<Self, ScenarioFileError> {
        let text = read_bounded(path).map_err(|detail| ScenarioFileError::Unreadable {
            path: path.display().to_string(),
            detail,
        })?;
        let at = |e: toml::de::Error| {
            let (line, column) = e
                .span()
                .map_or((1, 1), |span| line_column(&text, span.start));
            ScenarioFileError::At {
                path: path.display().to_string(),
                line,
                column,
                message: e.message().trim().to_string(),
            }
        };
        let spec: RunSpec = toml::from_str(&text).map_err(at)?;
        // The same text again, for the place of every value: it parsed once, so it parses again.
        let mut offsets = BTreeMap::new();
        if let Ok(document) = toml_edit::ImDocument::parse(text.as_str()) {
            collect_offsets("", document.as_item(), &mut offsets);
        }
        Ok(Self {
            path: path.to_path_buf(),
            text,
            spec,
            offsets,
        })
    }

    /// Where the value at dotted key path `key` (`trigger.tau`) starts, if the file gives it.
    pub fn offset(&self, key: &str) -> Option<usize> {
        self.offsets.get(key).copied()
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

    /// An error about the value at `key`, placed where it stands (at the file's start if the file
    /// does not give it).
    pub fn error_at_key(&self, key: &str, message: impl Into<String>) -> ScenarioFileError {
        self.error_at(self.offset(key).unwrap_or(0), message)
    }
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
        assert_eq!(f.spec.trigger.kind.as_deref(), Some("etm2"));
        assert_eq!(f.spec.simulation.horizon, Some(5.0));
        let impulse = f.spec.faults.impulse.unwrap();
        assert_eq!((impulse.delay, impulse.seed, impulse.drop), (0.01, 7, 0.0));
        // Every value is found where it stands, inside arrays too.
        let at = |key: &str| f.offset(key).map(|o| line_column(&f.text, o));
        assert_eq!(at("trigger.tau"), Some((5, 7)));
        assert_eq!(at("simulation.x0.1"), Some((9, 12)));
        assert_eq!(at("faults.impulse.seed"), Some((15, 8)));
        assert_eq!(at("run.sample_interval"), None);
        assert!(f
            .error_at_key("trigger.tau", "tau is wrong")
            .to_string()
            .ends_with("ok.toml:5:7: tau is wrong"));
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

//! A workspace of its own (the bridge) copies dependency pins from the main workspace: each copy
//! must say what the main workspace's `[workspace.dependencies]` says (version, default features,
//! features) and lock to the same version, so that the two builds cannot drift apart unseen.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// Why the pins could not be compared.
#[derive(Debug, thiserror::Error)]
pub enum PinsError {
    /// A manifest or lock file could not be read.
    #[error("{path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What reading it said.
        source: std::io::Error,
    },
    /// A manifest or lock file is not TOML.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What the parser said.
        message: String,
    },
    /// The main manifest has no `[workspace.dependencies]`.
    #[error("{0}: no [workspace.dependencies] table (expected the main workspace's Cargo.toml)")]
    NoWorkspaceDependencies(PathBuf),
}

/// A dependency as a manifest pins it: what must agree between the copies.
#[derive(Debug, Clone, PartialEq, Eq)]
struct Pin {
    version: Option<String>,
    default_features: bool,
    features: BTreeSet<String>,
}

impl std::fmt::Display for Pin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let version = self.version.as_deref().unwrap_or("no version");
        write!(f, "\"{version}\"")?;
        if !self.default_features {
            write!(f, " without default features")?;
        }
        if !self.features.is_empty() {
            let features: Vec<_> = self.features.iter().map(String::as_str).collect();
            write!(f, " with {}", features.join(", "))?;
        }
        Ok(())
    }
}

/// Every disagreement between the pins `other` copies from `main`'s workspace, one line each,
/// and how many shared pins were compared.
pub fn disagreements(main: &Path, other: &Path) -> Result<(Vec<String>, usize), PinsError> {
    let main_table = read_toml(main)?;
    let workspace_pins = main_table
        .get("workspace")
        .and_then(|w| w.get("dependencies"))
        .and_then(toml::Value::as_table)
        .ok_or_else(|| PinsError::NoWorkspaceDependencies(main.to_path_buf()))?;
    let other_table = read_toml(other)?;
    let main_locked = locked_versions(&lock_beside(main))?;
    let other_locked = locked_versions(&lock_beside(other))?;
    let mut lines = Vec::new();
    let mut compared = 0;
    for section in ["dependencies", "dev-dependencies"] {
        let Some(deps) = other_table.get(section).and_then(toml::Value::as_table) else {
            continue;
        };
        for (name, spec) in deps {
            let (Some(ours), Some(theirs)) = (workspace_pins.get(name), pin_of(spec)) else {
                continue;
            };
            let Some(ours) = pin_of(ours) else {
                continue;
            };
            compared += 1;
            if ours != theirs {
                lines.push(format!(
                    "{}: [{section}] {name} {theirs}, where {}'s workspace pins {ours}",
                    other.display(),
                    main.display()
                ));
            }
            let (a, b) = (main_locked.get(name), other_locked.get(name));
            if a != b {
                lines.push(format!(
                    "{}: {name} locked at {}, where {} locks {}",
                    lock_beside(other).display(),
                    versions(b),
                    lock_beside(main).display(),
                    versions(a)
                ));
            }
        }
    }
    Ok((lines, compared))
}

/// The pin of a dependency entry; `None` for a path or git dependency (not a copied pin).
fn pin_of(spec: &toml::Value) -> Option<Pin> {
    match spec {
        toml::Value::String(version) => Some(Pin {
            version: Some(version.clone()),
            default_features: true,
            features: BTreeSet::new(),
        }),
        toml::Value::Table(t) if t.contains_key("path") || t.contains_key("git") => None,
        toml::Value::Table(t) => Some(Pin {
            version: t
                .get("version")
                .and_then(|v| v.as_str())
                .map(str::to_string),
            default_features: t
                .get("default-features")
                .and_then(toml::Value::as_bool)
                .unwrap_or(true),
            features: t
                .get("features")
                .and_then(toml::Value::as_array)
                .into_iter()
                .flatten()
                .filter_map(|f| f.as_str().map(str::to_string))
                .collect(),
        }),
        _ => None,
    }
}

fn lock_beside(manifest: &Path) -> PathBuf {
    manifest.with_file_name("Cargo.lock")
}

/// Package name -> the versions a lock file holds of it.
fn locked_versions(lock: &Path) -> Result<BTreeMap<String, BTreeSet<String>>, PinsError> {
    let table = read_toml(lock)?;
    let mut out: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let packages = table.get("package").and_then(toml::Value::as_array);
    for package in packages.into_iter().flatten() {
        let name = package.get("name").and_then(toml::Value::as_str);
        let version = package.get("version").and_then(toml::Value::as_str);
        if let (Some(name), Some(version)) = (name, version) {
            out.entry(name.to_string())
                .or_default()
                .insert(version.to_string());
        }
    }
    Ok(out)
}

fn versions(set: Option<&BTreeSet<String>>) -> String {
    match set {
        Some(set) => set.iter().cloned().collect::<Vec<_>>().join(" and "),
        None => "nothing".to_string(),
    }
}

fn read_toml(path: &Path) -> Result<toml::Table, PinsError> {
    let text = std::fs::read_to_string(path).map_err(|source| PinsError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    text.parse::<toml::Table>().map_err(|e| PinsError::Parse {
        path: path.to_path_buf(),
        message: e.message().to_string(),
    })
}

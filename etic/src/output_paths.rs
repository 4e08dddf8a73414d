//! Output paths checked before any work: a file or directory a command will write must be
//! creatable, so bad input fails at once, with exit 2, and leaves nothing behind. The commands
//! and the benchmarks share these checks.

use std::path::Path;

/// An output path that cannot be written: the flag, the path and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--{flag} {path}: {reason}")]
pub struct BadOutputPath {
    /// The flag.
    pub flag: &'static str,
    /// The path given.
    pub path: String,
    /// What is wrong with it.
    pub reason: String,
}

/// Checks before any work that an output file can be created, so bad input fails fast and leaves
/// nothing behind. `extensions` are the accepted ones, without the dot.
pub fn check_output_path(
    flag: &'static str,
    path: &Path,
    extensions: &[&str],
) -> Result<(), BadOutputPath> {
    let bad = |reason: String| BadOutputPath {
        flag,
        path: path.display().to_string(),
        reason,
    };
    let extension = path.extension().and_then(|e| e.to_str());
    if !extensions.iter().any(|e| Some(*e) == extension) {
        let names: Vec<String> = extensions.iter().map(|e| format!(".{e}")).collect();
        return Err(bad(format!(
            "expected a file name ending in {}",
            names.join(" or ")
        )));
    }
    if path.is_dir() {
        return Err(bad("is a directory, expected a file".into()));
    }
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !parent.is_dir() {
        return Err(bad(format!(
            "directory {} does not exist",
            parent.display()
        )));
    }
    writable_dir(parent).map_err(bad)
}

/// Whether files can be created in `dir` (an existing directory). `access(W_OK)` is not
/// enough: root passes it everywhere, even in `/proc`. So a probe file of unguessable name is
/// created exclusively (`O_EXCL`, never following a planted link) and removed at once: a
/// read-only file system, a directory without write permission for this user, or one that
/// takes no files is refused before the run, not after it.
fn writable_dir(dir: &Path) -> Result<(), String> {
    // A probe of random name created exclusively (tempfile's O_EXCL, mode 0600) and removed at
    // once: `access(W_OK)` says yes to root even where a write fails, and a guessable probe name
    // could be planted.
    tempfile::Builder::new()
        .prefix(".etic-probe-")
        .tempfile_in(dir)
        .map(drop)
        .map_err(|e| format!("directory {} is not writable: {e}", dir.display()))
}

/// Checks before the run that the directory a flag names can be written by the processes: it is
/// a writable directory, or it does not exist yet and its nearest existing ancestor is one (the
/// processes create it). Nothing is created here.
pub fn check_output_dir(flag: &'static str, dir: &Path) -> Result<(), BadOutputPath> {
    let bad = |reason: String| BadOutputPath {
        flag,
        path: dir.display().to_string(),
        reason,
    };
    if dir.exists() {
        if !dir.is_dir() {
            return Err(bad("exists and is not a directory".into()));
        }
        return writable_dir(dir).map_err(bad);
    }
    let ancestor = dir
        .ancestors()
        .skip(1)
        .map(|a| {
            if a.as_os_str().is_empty() {
                Path::new(".")
            } else {
                a
            }
        })
        .find(|a| a.exists())
        .unwrap_or(Path::new("."));
    if !ancestor.is_dir() {
        return Err(bad(format!(
            "{} exists and is not a directory",
            ancestor.display()
        )));
    }
    writable_dir(ancestor).map_err(bad)
}

/// Checks before any work that `--plot-dir` can hold the figures: a path that exists and is not a
/// directory is bad input, and so is one whose nearest existing ancestor is not a directory. A
/// missing directory is made only when the figures are written, so a run that is refused or fails
/// before leaves nothing behind.
pub fn check_plot_dir(dir: &Path) -> Result<(), BadOutputPath> {
    check_output_dir("plot-dir", dir)
}

//! The run directory of `etic run`: one private directory per run, under `$TMPDIR` with a random
//! name and mode 0700, that holds the roles' journals, the plant's scenario file, the run's
//! lock and, across hosts, the bridges' link secret and socket; removed when the launcher is
//! done.
//!
//! The lock (`run.lock`, mode 0600) holds the launcher's pid and the run id, and the launcher
//! keeps an exclusive `flock` on it for as long as it lives. The kernel drops that lock when the
//! launcher dies, however it dies, so the lock tells a live run from a dead one without trusting
//! a pid that may have been reused. A new run first makes and locks its own directory, then looks
//! at the other `etic-*` directories in `$TMPDIR` that are provably etic's (a directory, not a
//! symlink, owned by this user, private, holding a regular `run.lock` owned by this user):
//!
//! - one whose lock is held belongs to a live run: if it has the same run id, the new run is
//!   refused (two runs with one id would share, and break, each other's shared memory);
//! - one whose lock is free was left by a launcher that was killed: it is removed.
//!
//! Everything else, other users' files above all, is left alone. Two launchers started at the same
//! moment with the same id may both see the other and both be refused; neither harms the other.

use etic_common::ipc::run::RunId;
use std::fs::File;
use std::io::{Read, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

/// How every run directory's name starts.
const DIR_PREFIX: &str = "etic-";
/// The random characters of a run directory's name after [`DIR_PREFIX`].
const RAND_CHARS: usize = 10;
/// The lock file in a run directory, its marker as etic's.
const LOCK_NAME: &str = "run.lock";
/// The bridges' link secret in a run directory.
const LINK_SECRET_NAME: &str = "link.secret";

/// Why the run directory could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RunDirError {
    /// `TMPDIR` is set but names no directory.
    #[error(
        "TMPDIR={0}: not an existing directory (etic keeps each run's journals there); \
         create it, or unset TMPDIR to use /tmp"
    )]
    BadTmpdir(String),
    /// A live run has the same id.
    #[error("run id {id} is in use by pid {pid}: choose another --run-id, or leave it out for a fresh one")]
    InUse {
        /// The run id.
        id: String,
        /// The pid of the launcher of the live run.
        pid: u32,
    },
    /// The directory or its lock could not be made.
    #[error("cannot create the run directory in {base}: {source}")]
    Create {
        /// The directory it was to be made in.
        base: String,
        /// The OS error.
        source: std::io::Error,
    },
}

impl RunDirError {
    /// True when the user can fix it by what they typed (`TMPDIR`, `--run-id`).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Self::BadTmpdir(_) | Self::InUse { .. })
    }
}

/// A run's private directory, locked for as long as it lives.
#[derive(Debug)]
pub struct RunDir {
    dir: tempfile::TempDir,
    /// Holds the `flock` that marks the run as live; it goes with the file.
    _lock: File,
}

impl RunDir {
    /// Makes and locks the directory of run `id`, after refusing an id a live run has and
    /// removing the directories that killed launchers left.
    pub fn create(id: &RunId) -> Result<Self, RunDirError> {
        let base = base_dir()?;
        let create_error = |source| RunDirError::Create {
            base: base.display().to_string(),
            source,
        };
        let private = std::fs::Permissions::from_mode(0o700);
        let dir = tempfile::Builder::new()
            .prefix(DIR_PREFIX)
            .rand_bytes(RAND_CHARS)
            .permissions(private.clone())
            .tempdir_in(&base)
            .map_err(create_error)?;
        // The mode given at creation is narrowed by the umask; make it exactly 0700.
        std::fs::set_permissions(dir.path(), private).map_err(create_error)?;
        let lock = take_lock(dir.path(), id).map_err(create_error)?;
        let run_dir = Self { dir, _lock: lock };
        if let Some(pid) = sweep(&base, run_dir.path(), id) {
            return Err(RunDirError::InUse {
                id: id.to_string(),
                pid,
            });
        }
        Ok(run_dir)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    /// The journal of process `process` (`plant`, `trigger`, `trigger.1`).
    pub fn journal_of(&self, process: &str) -> PathBuf {
        self.path()
            .join(etic_common::ipc::journal::journal_file_name(process))
    }

    /// Writes a new file `name` into the directory, readable by its owner only.
    pub fn write_file(&self, name: &str, contents: &[u8]) -> std::io::Result<PathBuf> {
        let path = self.path().join(name);
        std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&path)?
            .write_all(contents)?;
        Ok(path)
    }

    /// Makes the run's link secret (`link.secret`, mode 0600), which the bridges of a run
    /// across hosts prove they hold: a file of the directory only the run's user can enter.
    pub fn create_link_secret(&self) -> Result<PathBuf, etic_common::secret::SecretError> {
        let path = self.path().join(LINK_SECRET_NAME);
        etic_common::secret::LinkSecret::create(&path)?;
        Ok(path)
    }
}

/// A run whose launcher is alive: what `etic watch` lists.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LiveRun {
    /// The run id.
    pub id: String,
    /// The launcher's pid.
    pub pid: u32,
    /// Its run directory (holds `run.toml`, the run's spec).
    pub dir: PathBuf,
}

/// Every run of this user whose launcher is alive, by the locks of their run directories.
pub fn live_runs() -> Vec<LiveRun> {
    let Ok(base) = base_dir() else {
        return Vec::new();
    };
    let Ok(entries) = std::fs::read_dir(&base) else {
        return Vec::new();
    };
    // SAFETY: geteuid has no preconditions.
    let uid = unsafe { libc::geteuid() };
    let mut runs: Vec<LiveRun> = entries
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(DIR_PREFIX))
        .filter_map(|e| match examine(&e.path(), uid) {
            Found::Live { pid, id } => Some(LiveRun {
                id,
                pid,
                dir: e.path(),
            }),
            _ => None,
        })
        .collect();
    runs.sort_by(|a, b| a.id.cmp(&b.id));
    runs
}

/// `$TMPDIR`, which must be a directory if it is set (an empty one counts as unset), or `/tmp`.
/// The path file `name` of a run's directory will have (every run directory's name has the same
/// length), for a limit to check before anything of the run is made.
pub fn path_in_a_run_dir(name: &str) -> Result<PathBuf, RunDirError> {
    Ok(base_dir()?
        .join(format!("{DIR_PREFIX}{}", "x".repeat(RAND_CHARS)))
        .join(name))
}

fn base_dir() -> Result<PathBuf, RunDirError> {
    match std::env::var_os("TMPDIR") {
        Some(value) if !value.is_empty() => {
            let path = PathBuf::from(value);
            if path.is_dir() {
                Ok(path)
            } else {
                Err(RunDirError::BadTmpdir(path.display().to_string()))
            }
        }
        _ => Ok(PathBuf::from("/tmp")),
    }
}

fn flock(file: &File, operation: libc::c_int) -> std::io::Result<()> {
    // SAFETY: flock on a descriptor this function borrows for the call.
    if unsafe { libc::flock(file.as_raw_fd(), operation) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Creates `run.lock` already locked: written and locked under a temporary name, then renamed into
/// place, so no other run ever sees it unlocked and takes this run for a dead one.
fn take_lock(dir: &Path, id: &RunId) -> std::io::Result<File> {
    let mut tmp = tempfile::Builder::new()
        .prefix(".run.lock.")
        .tempfile_in(dir)?;
    flock(tmp.as_file(), libc::LOCK_EX | libc::LOCK_NB)?;
    write!(tmp, "{}\n{id}\n", std::process::id())?;
    tmp.persist(dir.join(LOCK_NAME)).map_err(|e| e.error)
}

/// What another `etic-*` entry of the base directory is.
enum Found {
    /// Not provably a run directory of this user: left alone.
    NotOurs,
    /// A live run's, with its launcher's pid and its run id.
    Live { pid: u32, id: String },
    /// Left by a dead launcher; the lock is held while it is removed.
    Dead(File),
}

fn examine(path: &Path, uid: u32) -> Found {
    let Ok(meta) = std::fs::symlink_metadata(path) else {
        return Found::NotOurs;
    };
    if !meta.is_dir() || meta.uid() != uid || meta.mode() & 0o077 != 0 {
        return Found::NotOurs;
    }
    let Ok(mut lock) = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK)
        .open(path.join(LOCK_NAME))
    else {
        return Found::NotOurs;
    };
    match lock.metadata() {
        Ok(m) if m.is_file() && m.uid() == uid => {}
        _ => return Found::NotOurs,
    }
    // A shared lock: two runs sweeping at once may both take it and both remove the directory.
    match flock(&lock, libc::LOCK_SH | libc::LOCK_NB) {
        Ok(()) => Found::Dead(lock),
        Err(e) if e.raw_os_error() == Some(libc::EWOULDBLOCK) => {
            let mut text = String::new();
            let _ = lock.read_to_string(&mut text);
            let mut lines = text.lines();
            match (lines.next().and_then(|p| p.parse().ok()), lines.next()) {
                (Some(pid), Some(id)) => Found::Live {
                    pid,
                    id: id.to_string(),
                },
                _ => Found::NotOurs,
            }
        }
        Err(_) => Found::NotOurs,
    }
}

/// Removes the directories of dead runs; returns the launcher's pid of a live run with `id`.
fn sweep(base: &Path, own: &Path, id: &RunId) -> Option<u32> {
    let entries = std::fs::read_dir(base).ok()?;
    // SAFETY: geteuid cannot fail.
    let uid = unsafe { libc::geteuid() };
    let id = id.to_string();
    let mut in_use = None;
    for entry in entries.flatten() {
        let path = entry.path();
        if path == own || !entry.file_name().to_string_lossy().starts_with(DIR_PREFIX) {
            continue;
        }
        match examine(&path, uid) {
            Found::NotOurs => {}
            Found::Live { pid, id: other } => {
                if other == id {
                    in_use = Some(pid);
                }
            }
            // remove_dir_all removes symlinks inside, never what they point at.
            Found::Dead(_lock) => {
                let _ = std::fs::remove_dir_all(&path);
            }
        }
    }
    in_use
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_directory_is_private_and_goes_with_its_owner() {
        let run = RunDir::create(&RunId::fresh()).unwrap();
        let path = run.path().to_path_buf();
        let meta = std::fs::symlink_metadata(&path).unwrap();
        assert!(meta.is_dir());
        assert_eq!(meta.mode() & 0o777, 0o700);
        let lock = std::fs::metadata(path.join(LOCK_NAME)).unwrap();
        assert_eq!(lock.mode() & 0o777, 0o600);
        let file = run.write_file("plant.toml", b"x").unwrap();
        assert_eq!(std::fs::metadata(&file).unwrap().mode() & 0o777, 0o600);
        assert!(
            run.write_file("plant.toml", b"y").is_err(),
            "never overwritten"
        );
        let secret = run.create_link_secret().unwrap();
        assert_eq!(std::fs::metadata(&secret).unwrap().mode() & 0o777, 0o600);
        assert!(etic_common::secret::LinkSecret::read(&secret).is_ok());
        assert!(run.create_link_secret().is_err(), "one secret per run");
        drop(run);
        assert!(!path.exists());
    }

    #[test]
    fn a_live_id_is_refused_and_a_dead_runs_directory_is_removed() {
        let first_id = RunId::fresh();
        let first = RunDir::create(&first_id).unwrap();
        match RunDir::create(&first_id) {
            Err(RunDirError::InUse { pid, .. }) => assert_eq!(pid, std::process::id()),
            other => panic!("{other:?}"),
        }
        assert!(first.path().is_dir(), "the first run is untouched");
        // A killed launcher's directory: its lock file is there but nobody holds it.
        let dead = tempfile::Builder::new()
            .prefix(DIR_PREFIX)
            .permissions(std::fs::Permissions::from_mode(0o700))
            .tempdir_in(base_dir().unwrap())
            .unwrap()
            .keep();
        std::fs::write(dead.join(LOCK_NAME), format!("1\n{first_id}\n")).unwrap();
        std::fs::write(dead.join("plant.jsonl"), "").unwrap();
        let second = RunDir::create(&RunId::fresh()).unwrap();
        assert!(!dead.exists(), "{} was left", dead.display());
        assert!(first.path().is_dir());
        drop(second);
        drop(first);
        // Once the first is gone its id is free again.
        drop(RunDir::create(&first_id).unwrap());
    }
}

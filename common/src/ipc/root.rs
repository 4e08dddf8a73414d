//! The directory iceoryx2 keeps this user's runs in (node details, service descriptions, event
//! sockets): one only this user can write, so that another local user can neither delete a run's
//! services mid-run nor plant a symlink for etic to follow, as they could in iceoryx2's default
//! `/tmp/iceoryx2`, one directory for the whole host.
//!
//! Every process of a run must find the same directory, so it is a function of the user and the
//! environment the launcher hands its children, in this order:
//!
//! - `ETIC_IPC_ROOT`, when set: the directory the user names (for processes started from
//!   sessions whose environments differ);
//! - `$XDG_RUNTIME_DIR/etic-iceoryx2`, when `XDG_RUNTIME_DIR` is a directory of this user's that
//!   nobody else may enter (as the login manager makes it);
//! - else `etic-iceoryx2-UID` in `$TMPDIR` (or `/tmp`), where the run directories are too.
//!
//! It is made with `mkdir` mode 0700, which fails on anything already there, then examined without
//! following a symlink: it must be a directory, owned by this user, that neither group nor others
//! may write, in a parent that nobody else can rename it out of. Anything else is refused, naming
//! the path and its owner. iceoryx2's shared-memory segments stay in `/dev/shm` (POSIX
//! `shm_open`, whose directory no configuration moves), under names that start with the run's
//! prefix.

use iceoryx2::prelude::SemanticString;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};

/// The environment variable that names the root directory instead.
pub const ROOT_ENV: &str = "ETIC_IPC_ROOT";

/// Why the root directory cannot be used.
#[derive(Debug, Clone, thiserror::Error)]
pub enum PrivateRootError {
    /// Something other than a directory of this user's that only they may write.
    #[error(
        "{path}: {what}, owned by {owner}: etic keeps the run's iceoryx2 files in a directory \
         only you can write; {fix}"
    )]
    NotPrivate {
        /// The path.
        path: String,
        /// What it is (`a symlink`, `writable by others (mode 0777)`, ...).
        what: String,
        /// Its owner, by uid and name.
        owner: String,
        /// How to get past it.
        fix: String,
        /// Whether the user named the path (`ETIC_IPC_ROOT`).
        named_by_user: bool,
    },
    /// The path is not one iceoryx2 takes, or the directory cannot be made.
    #[error("{path}: {detail}: etic keeps the run's iceoryx2 files there; {fix}")]
    Unusable {
        /// The path.
        path: String,
        /// What is wrong with it.
        detail: String,
        /// How to get past it.
        fix: String,
        /// Whether the user named the path (`ETIC_IPC_ROOT`).
        named_by_user: bool,
        /// The OS error, if one.
        #[source]
        source: Option<Arc<std::io::Error>>,
    },
}

impl PrivateRootError {
    /// True when the user named the path (`ETIC_IPC_ROOT`), so the fix is theirs to type (exit
    /// 2); otherwise the machine's state is at fault (exit 3).
    pub fn is_bad_input(&self) -> bool {
        match self {
            Self::NotPrivate { named_by_user, .. } | Self::Unusable { named_by_user, .. } => {
                *named_by_user
            }
        }
    }

    /// The exit code of a command refused for it (see [`Self::is_bad_input`]).
    pub fn exit_code(&self) -> u8 {
        if self.is_bad_input() {
            2
        } else {
            3
        }
    }
}

/// This process's iceoryx2 root, made and checked on the first call (see the module's text).
pub fn iceoryx2_root() -> Result<&'static Path, PrivateRootError> {
    checked_root().map(|(path, _)| path.as_path())
}

/// The root as iceoryx2's configuration holds it.
pub(crate) fn iceoryx2_root_path() -> Result<iceoryx2::prelude::Path, PrivateRootError> {
    checked_root().map(|(_, path)| *path)
}

fn checked_root() -> Result<&'static (PathBuf, iceoryx2::prelude::Path), PrivateRootError> {
    static ROOT: OnceLock<Result<(PathBuf, iceoryx2::prelude::Path), PrivateRootError>> =
        OnceLock::new();
    ROOT.get_or_init(|| {
        let (path, named_by_user) = chosen_root()?;
        let root = make_private(&path, named_by_user)?;
        make_global_config_private(&root.0, named_by_user)?;
        Ok(root)
    })
    .as_ref()
    .map_err(Clone::clone)
}

/// The root this environment names, and whether the user named it.
fn chosen_root() -> Result<(PathBuf, bool), PrivateRootError> {
    let set = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
    if let Some(path) = set(ROOT_ENV) {
        return Ok((PathBuf::from(path), true));
    }
    let uid = this_uid();
    if let Some(runtime) = set("XDG_RUNTIME_DIR").map(PathBuf::from) {
        let private = std::fs::symlink_metadata(&runtime)
            .is_ok_and(|m| m.is_dir() && m.uid() == uid && m.mode() & 0o077 == 0);
        if runtime.is_absolute() && private {
            return Ok((runtime.join("etic-iceoryx2"), false));
        }
    }
    let tmpdir = set("TMPDIR").map(PathBuf::from);
    // As for the run directories: a TMPDIR the user set that names no directory is theirs to fix.
    if tmpdir.as_ref().is_some_and(|t| !t.is_dir()) {
        return Err(PrivateRootError::Unusable {
            path: format!("TMPDIR={}", tmpdir.unwrap_or_default().display()),
            detail: "not an existing directory".into(),
            fix: "create it, or unset TMPDIR to use /tmp".into(),
            named_by_user: true,
            source: None,
        });
    }
    let base = tmpdir.unwrap_or_else(|| PathBuf::from("/tmp"));
    Ok((base.join(format!("etic-iceoryx2-{uid}")), false))
}

fn this_uid() -> u32 {
    // SAFETY: geteuid cannot fail.
    unsafe { libc::geteuid() }
}

/// Makes `path` a directory of mode 0700 if nothing is there, then checks that it is one only
/// this user can write; returns it with its iceoryx2 form.
pub fn make_private(
    path: &Path,
    named_by_user: bool,
) -> Result<(PathBuf, iceoryx2::prelude::Path), PrivateRootError> {
    let shown = path.display().to_string();
    let fix = if named_by_user {
        format!("set {ROOT_ENV} to a directory of yours that nobody else can write")
    } else {
        format!(
            "have it removed (its owner or root can), or set {ROOT_ENV} to a directory of yours \
             that nobody else can write"
        )
    };
    let unusable = |detail: &str, source: Option<std::io::Error>| PrivateRootError::Unusable {
        path: shown.clone(),
        detail: detail.to_string(),
        fix: format!("set {ROOT_ENV} to a directory of yours that nobody else can write"),
        named_by_user,
        source: source.map(Arc::new),
    };
    if !path.is_absolute() {
        return Err(unusable("not an absolute path", None));
    }
    // iceoryx2 holds paths of at most 255 bytes, and appends `/services/` and file names of 64.
    if path.as_os_str().len() > 150 {
        return Err(unusable("longer than 150 bytes", None));
    }
    let Ok(iceoryx2_path) = iceoryx2::prelude::Path::new(path.as_os_str().as_encoded_bytes())
    else {
        return Err(unusable("not a path iceoryx2 takes", None));
    };
    match std::fs::DirBuilder::new().mode(0o700).create(path) {
        // The mode given is narrowed by the umask; 0700 exactly, so the check below holds.
        Ok(()) => std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o700))
            .map_err(|e| unusable("cannot set its mode to 0700", Some(e)))?,
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
        Err(e) => return Err(unusable("cannot create it", Some(e))),
    }
    let not_private = |what: String, meta: &std::fs::Metadata| PrivateRootError::NotPrivate {
        path: shown.clone(),
        what,
        owner: owner_of(meta.uid()),
        fix: fix.clone(),
        named_by_user,
    };
    let meta =
        std::fs::symlink_metadata(path).map_err(|e| unusable("cannot examine it", Some(e)))?;
    let mode = meta.mode() & 0o7777;
    if meta.file_type().is_symlink() {
        return Err(not_private("a symlink".into(), &meta));
    }
    if !meta.is_dir() {
        return Err(not_private("not a directory".into(), &meta));
    }
    if meta.uid() != this_uid() {
        return Err(not_private(
            format!("a directory of mode {mode:04o}"),
            &meta,
        ));
    }
    if mode & 0o022 != 0 {
        return Err(not_private(
            format!("writable by others (mode {mode:04o})"),
            &meta,
        ));
    }
    refuse_a_parent_others_can_rename_in(path, &shown, &fix, named_by_user)?;
    Ok((path.to_path_buf(), iceoryx2_path))
}

/// In a parent others may write without the sticky bit, they could rename the directory away and
/// put their own in its place.
fn refuse_a_parent_others_can_rename_in(
    path: &Path,
    shown: &str,
    fix: &str,
    named_by_user: bool,
) -> Result<(), PrivateRootError> {
    let Some(parent) = path.parent() else {
        return Ok(());
    };
    let Ok(meta) = std::fs::metadata(parent) else {
        return Ok(());
    };
    let mode = meta.mode() & 0o7777;
    let others_may_rename = mode & 0o022 != 0 && mode & 0o1000 == 0;
    if others_may_rename || (meta.uid() != this_uid() && meta.uid() != 0) {
        return Err(PrivateRootError::NotPrivate {
            path: shown.to_string(),
            what: format!(
                "in {}, of mode {mode:04o}, where another user can replace it",
                parent.display()
            ),
            owner: owner_of(meta.uid()),
            fix: fix.to_string(),
            named_by_user,
        });
    }
    Ok(())
}

/// iceoryx2 falls back to its global configuration where it has none of the node's (cleaning up
/// a dead node whose details are unreadable): that configuration, too, gets the private root,
/// from a file in it, so nothing of etic's acts in the host-wide `/tmp/iceoryx2`.
fn make_global_config_private(root: &Path, named_by_user: bool) -> Result<(), PrivateRootError> {
    use std::io::Write;
    let file = root.join("iceoryx2.toml");
    let unusable = |detail: &str, source: Option<std::io::Error>| PrivateRootError::Unusable {
        path: file.display().to_string(),
        detail: detail.to_string(),
        fix: format!("set {ROOT_ENV} to a directory of yours that nobody else can write"),
        named_by_user,
        source: source.map(Arc::new),
    };
    let quoted = root
        .display()
        .to_string()
        .replace('\\', "\\\\")
        .replace('"', "\\\"");
    let text = format!("[global]\nroot-path = \"{quoted}\"\n");
    // Written once, whole under a fresh name, then renamed: a process reading it never sees half,
    // and one killed while writing leaves its temporary file only the first time.
    if std::fs::read_to_string(&file).ok().as_deref() != Some(text.as_str()) {
        let mut tmp = tempfile_in(root).map_err(|e| unusable("cannot write it", Some(e)))?;
        tmp.1
            .write_all(text.as_bytes())
            .and_then(|()| std::fs::rename(&tmp.0, &file))
            .map_err(|e| {
                let _ = std::fs::remove_file(&tmp.0);
                unusable("cannot write it", Some(e))
            })?;
    }
    let path = iceoryx2::prelude::FilePath::new(file.as_os_str().as_encoded_bytes())
        .map_err(|_| unusable("not a path iceoryx2 takes", None))?;
    iceoryx2::config::Config::setup_global_config_from_file(&path)
        .map_err(|e| unusable(&format!("iceoryx2 cannot read it ({e:?})"), None))?;
    Ok(())
}

/// A new file of a name no other process of this user picks, in `dir`, mode 0600.
fn tempfile_in(dir: &Path) -> std::io::Result<(PathBuf, std::fs::File)> {
    use std::os::unix::fs::OpenOptionsExt;
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let path = dir.join(format!(".iceoryx2.toml.{}.{nanos}", std::process::id()));
    let file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&path)?;
    Ok((path, file))
}

/// `uid N (name)`, or `uid N` for a uid without an account.
fn owner_of(uid: u32) -> String {
    let mut entry: libc::passwd = unsafe { std::mem::zeroed() };
    let mut buffer = vec![0 as libc::c_char; 4096];
    let mut found = std::ptr::null_mut();
    // SAFETY: every pointer is to memory this function owns for the call, with its length.
    let rc = unsafe {
        libc::getpwuid_r(
            uid,
            &mut entry,
            buffer.as_mut_ptr(),
            buffer.len(),
            &mut found,
        )
    };
    if rc != 0 || found.is_null() || entry.pw_name.is_null() {
        return format!("uid {uid}");
    }
    // SAFETY: getpwuid_r succeeded, so pw_name is a NUL-terminated string inside `buffer`.
    let name = unsafe { std::ffi::CStr::from_ptr(entry.pw_name) };
    format!("uid {uid} ({})", name.to_string_lossy())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fresh_root_is_made_private_and_a_shared_one_refused() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("root");
        make_private(&root, false).unwrap();
        let meta = std::fs::symlink_metadata(&root).unwrap();
        assert_eq!(meta.mode() & 0o7777, 0o700);
        // Made already, by this user: used again.
        make_private(&root, false).unwrap();
        std::fs::set_permissions(&root, std::fs::Permissions::from_mode(0o777)).unwrap();
        let e = make_private(&root, true).unwrap_err();
        assert!(
            e.to_string().contains("writable by others (mode 0777)"),
            "{e}"
        );
        assert_eq!(e.exit_code(), 2);
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(dir.path(), &link).unwrap();
        let e = make_private(&link, false).unwrap_err();
        assert!(
            e.to_string()
                .starts_with(&format!("{}: a symlink, owned by uid", link.display())),
            "{e}"
        );
        assert_eq!(e.exit_code(), 3);
        let e = make_private(Path::new("relative"), true).unwrap_err();
        assert!(e.to_string().contains("not an absolute path"), "{e}");
    }

    #[test]
    fn iceoryx2s_global_configuration_gets_the_private_root_too() {
        let root = iceoryx2_root().unwrap();
        let global = iceoryx2::config::Config::global_config();
        assert_eq!(
            global.global.root_path().to_string(),
            root.display().to_string()
        );
    }
}

//! A second local user for the tests of attacks by one: a forked child that drops to uid and gid
//! 65534 (`nobody`) and makes directories and symlinks with plain system calls, and the files
//! such a test sets up (a precious target, a shared directory like /tmp).

// Two test binaries use this file, each a part of it.
#![allow(dead_code)]

use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};

/// The second user's uid (and gid).
pub const UID: u32 = 65534;

/// One thing the second user does.
pub enum Act {
    /// `mkdir(path, mode)`, then `chmod` to the mode exactly.
    Mkdir(CString, libc::mode_t),
    /// `symlink(target, link)`.
    Symlink(CString, CString),
}

fn c(path: &Path) -> CString {
    CString::new(path.as_os_str().as_bytes()).expect("no NUL in a test path")
}

impl Act {
    /// Makes directory `path` with `mode`.
    pub fn mkdir(path: &Path, mode: libc::mode_t) -> Self {
        Self::Mkdir(c(path), mode)
    }

    /// Makes a symlink at `link` pointing at `target`.
    pub fn symlink(target: &Path, link: &Path) -> Self {
        Self::Symlink(c(target), c(link))
    }
}

/// Does `acts` in order as the second user. `Err` carries why this machine has no second user
/// (the caller skips its test with it); a failing act panics.
pub fn as_second_user(acts: &[Act]) -> Result<(), String> {
    // SAFETY: geteuid cannot fail.
    if unsafe { libc::geteuid() } != 0 {
        return Err("not running as root, so no second user can be acted as".into());
    }
    // SAFETY: the child only makes system calls on memory prepared before the fork (no
    // allocation, no lock), as is required after forking a threaded process, then _exits.
    let pid = unsafe { libc::fork() };
    assert!(pid >= 0, "fork: {}", std::io::Error::last_os_error());
    if pid == 0 {
        unsafe {
            if libc::setgroups(0, std::ptr::null()) != 0
                || libc::setresgid(UID, UID, UID) != 0
                || libc::setresuid(UID, UID, UID) != 0
            {
                libc::_exit(10);
            }
            for (i, act) in acts.iter().enumerate() {
                let ok = match act {
                    Act::Mkdir(path, mode) => {
                        libc::mkdir(path.as_ptr(), *mode) == 0
                            && libc::chmod(path.as_ptr(), *mode) == 0
                    }
                    Act::Symlink(target, link) => {
                        libc::symlink(target.as_ptr(), link.as_ptr()) == 0
                    }
                };
                if !ok {
                    libc::_exit(20 + i.min(200) as i32);
                }
            }
            libc::_exit(0);
        }
    }
    let mut status = 0;
    // SAFETY: waiting for the child forked above.
    unsafe { libc::waitpid(pid, &mut status, 0) };
    match libc::WEXITSTATUS(status) {
        0 => Ok(()),
        10 => Err(format!("cannot become uid {UID}")),
        code => panic!("the second user's act {} failed", code - 20),
    }
}

/// A directory only this user can enter.
pub fn private_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("etic-test-{tag}-"))
        .tempdir()
        .unwrap()
}

/// A directory everyone may write in, sticky like /tmp.
pub fn shared_dir(tag: &str) -> tempfile::TempDir {
    let dir = private_dir(tag);
    std::fs::set_permissions(dir.path(), std::fs::Permissions::from_mode(0o1777)).unwrap();
    dir
}

/// A file only this user may read or write, the target of the planted symlinks.
pub struct Precious {
    _dir: tempfile::TempDir,
    /// The file.
    pub path: PathBuf,
}

const PRECIOUS: &str = "root's own data\n";

impl Precious {
    /// Makes the file.
    pub fn new() -> Self {
        let dir = private_dir("precious");
        let path = dir.path().join("precious");
        std::fs::write(&path, PRECIOUS).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        Self { _dir: dir, path }
    }

    /// Panics if anything wrote to it.
    pub fn assert_untouched(&self) {
        assert_eq!(
            std::fs::read_to_string(&self.path).unwrap(),
            PRECIOUS,
            "{} was written through a planted symlink",
            self.path.display()
        );
    }
}

/// The last pid the kernel handed out in this pid namespace.
pub fn last_pid() -> u32 {
    std::fs::read_to_string("/proc/sys/kernel/ns_last_pid")
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

/// How many pids ahead the planted names reach.
pub const PID_WINDOW: u32 = 400;

/// Symlinks, as the second user, to `target` at every name etic's old writer gave the temporary
/// file of `dir/name` (`.NAME.PID.tmp`), for the pids the next processes will get, and at
/// `dir/name` itself; returns the first pid covered.
pub fn plant_old_temp_names(target: &Path, outputs: &[(&Path, &str)]) -> Result<u32, String> {
    // The planting child takes the next pid; the ones after it are the window.
    let first = last_pid() + 2;
    let mut acts = Vec::new();
    for (dir, name) in outputs {
        acts.push(Act::symlink(target, &dir.join(name)));
        for pid in first..first + PID_WINDOW {
            acts.push(Act::symlink(
                target,
                &dir.join(format!(".{name}.{pid}.tmp")),
            ));
        }
    }
    as_second_user(&acts)?;
    Ok(first)
}

/// The entries of `dir` that are not symlinks the second user planted.
pub fn own_entries(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap())
        .filter(|e| {
            let m = std::fs::symlink_metadata(e.path()).unwrap();
            !(m.file_type().is_symlink() && m.uid() == UID)
        })
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

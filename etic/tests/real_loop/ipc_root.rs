//! iceoryx2's root directory on a shared host: a run keeps its node details, service descriptions
//! and event sockets in a directory only its user can write, never in the host-wide
//! /tmp/iceoryx2, and refuses, naming the path and its owner, a root another user holds.

use super::second_user::{as_second_user, private_dir, shared_dir, Act, UID};
use super::{assert_exit_is_the_verdict, role_bin, shm_leftovers, unique_id, wait_with_timeout};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// `program ARGS` with `TMPDIR=tmpdir`, the root left to etic's choice unless `root` names one.
fn in_tmpdir(program: &Path, args: &[&str], tmpdir: &Path, root: Option<&Path>) -> Command {
    let mut command = Command::new(program);
    command
        .args(args)
        .env("TMPDIR", tmpdir)
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("ETIC_IPC_ROOT")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    if let Some(root) = root {
        command.env("ETIC_IPC_ROOT", root);
    }
    command
}

fn run_in(tmpdir: &Path, root: Option<&Path>, args: &[&str]) -> Output {
    let etic = Path::new(env!("CARGO_BIN_EXE_etic"));
    let mut all = vec!["run"];
    all.extend_from_slice(args);
    let child = in_tmpdir(etic, &all, tmpdir, root).spawn().unwrap();
    wait_with_timeout(child, Duration::from_secs(60))
}

/// The files whose names start with `prefix` under `dir`, at any depth.
fn files_under(dir: &Path, prefix: &str) -> Vec<PathBuf> {
    fn walk(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            if e.file_name().to_string_lossy().starts_with(prefix) {
                found.push(e.path());
            }
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                walk(&e.path(), prefix, found);
            }
        }
    }
    let mut found = Vec::new();
    walk(dir, prefix, &mut found);
    found
}

/// The one line of a refusal, checked to name `path` and the second user as its owner, with
/// `code`, and nothing of run `id` made.
fn assert_refused(out: &Output, code: i32, path: &Path, id: &str, tmpdir: &Path) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
    assert!(
        stderr.contains(&path.display().to_string())
            && stderr.contains(&format!("owned by uid {UID}")),
        "names the path and its owner: {stderr}"
    );
    assert!(shm_leftovers(id).is_empty(), "{:?}", shm_leftovers(id));
    let run_dirs: Vec<_> = std::fs::read_dir(tmpdir)
        .unwrap()
        .flatten()
        .filter(|e| std::fs::symlink_metadata(e.path()).is_ok_and(|m| m.uid() != UID))
        .map(|e| e.path())
        .collect();
    assert!(run_dirs.is_empty(), "nothing of the run left: {run_dirs:?}");
}

// Another user who holds the place of this user's root (a directory of theirs there, or a symlink
// to one) could delete the run's services mid-run or have etic follow the link: etic refuses to
// run, in one line naming the path and its owner, exit 3 (the machine's state, not the user's
// typing), and leaves nothing; a root the user named (ETIC_IPC_ROOT) is refused with exit 2.
#[test]
fn a_root_another_user_holds_is_refused_naming_it_and_its_owner() {
    let tmp = shared_dir("iproot");
    // SAFETY: geteuid cannot fail.
    let uid = unsafe { libc::geteuid() };
    let root = tmp.path().join(format!("etic-iceoryx2-{uid}"));
    let theirs = tmp.path().join("theirs");
    if let Err(why) = as_second_user(&[Act::mkdir(&root, 0o777), Act::mkdir(&theirs, 0o777)]) {
        eprintln!("skipped: {why}");
        return;
    }
    let id = unique_id("iproot");
    let flags = ["--run-id", id.as_str(), "--horizon", "1", "--speed", "5"];
    let out = run_in(tmp.path(), None, &flags);
    assert_refused(&out, 3, &root, &id, tmp.path());
    // A role started by hand looks in the same place, and refuses it the same way.
    let trigger = in_tmpdir(&role_bin("trigger"), &flags, tmp.path(), None).spawn();
    let out = wait_with_timeout(trigger.unwrap(), Duration::from_secs(30));
    assert_refused(&out, 3, &root, &id, tmp.path());
    // Named by the user: their mistake to fix.
    let out = run_in(tmp.path(), Some(&theirs), &flags);
    assert_refused(&out, 2, &theirs, &id, tmp.path());
    assert!(std::fs::read_dir(&theirs).unwrap().next().is_none());

    // A symlink in its place, to a directory of theirs, is not followed.
    let tmp = shared_dir("iplink");
    let root = tmp.path().join(format!("etic-iceoryx2-{uid}"));
    let theirs = tmp.path().join("theirs");
    as_second_user(&[Act::mkdir(&theirs, 0o777), Act::symlink(&theirs, &root)]).unwrap();
    let out = run_in(tmp.path(), None, &flags);
    assert_refused(&out, 3, &root, &id, tmp.path());
    assert!(String::from_utf8_lossy(&out.stderr).contains("a symlink"));
    assert!(std::fs::read_dir(&theirs).unwrap().next().is_none());
}

// A normal run keeps its iceoryx2 files in this user's root, made private (0700, this user's),
// none under /tmp/iceoryx2, and leaves none behind in either.
#[test]
fn a_run_keeps_its_iceoryx2_files_in_a_private_root_only() {
    let tmp = private_dir("ipfiles");
    // SAFETY: geteuid cannot fail.
    let uid = unsafe { libc::geteuid() };
    let root = tmp.path().join(format!("etic-iceoryx2-{uid}"));
    let id = unique_id("ipfiles");
    let prefix = format!("iox2_etic_{id}_");
    let etic = Path::new(env!("CARGO_BIN_EXE_etic"));
    let args = [
        "run",
        "--run-id",
        &id,
        "--horizon",
        "2",
        "--speed",
        "2",
        "--json",
    ];
    let mut child = in_tmpdir(etic, &args, tmp.path(), None).spawn().unwrap();
    let start = Instant::now();
    let seen = loop {
        let seen = files_under(&root, &prefix);
        if seen
            .iter()
            .any(|f| f.to_string_lossy().contains("/services/"))
        {
            break seen;
        }
        if start.elapsed() > Duration::from_secs(20) || child.try_wait().unwrap().is_some() {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "no service of the run under {} ({seen:?}): {}",
                root.display(),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let shared = files_under(Path::new("/tmp/iceoryx2"), &prefix);
    let out = wait_with_timeout(child, Duration::from_secs(60));
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Completed, whatever its verdict (0 or 1, as its report accounts): where its files were is
    // what is checked here.
    assert!(out.status.code() != Some(3), "{stderr}");
    assert_exit_is_the_verdict(out.status.code(), &super::json(&out));
    assert!(shared.is_empty(), "in the host-wide root: {shared:?}");
    assert!(
        seen.iter().any(|f| f.to_string_lossy().contains("/nodes/")),
        "{seen:?}"
    );
    let meta = std::fs::symlink_metadata(&root).unwrap();
    assert!(meta.is_dir());
    assert_eq!((meta.mode() & 0o7777, meta.uid()), (0o700, uid));
    assert!(files_under(&root, &prefix).is_empty(), "left behind");
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
    let entries: Vec<_> = std::fs::read_dir(tmp.path())
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .collect();
    assert_eq!(entries, [root], "the run directory is gone, the root stays");
}

// The root is the user's runtime directory's when that is private to them (as the login manager
// makes $XDG_RUNTIME_DIR), and TMPDIR's otherwise; the wire card hands it to a plant of the
// user's own.
#[test]
fn the_root_is_in_a_private_runtime_directory_else_in_tmpdir() {
    let tmp = private_dir("ipxdg");
    let runtime = tmp.path().join("runtime");
    std::fs::create_dir(&runtime).unwrap();
    // SAFETY: geteuid cannot fail.
    let uid = unsafe { libc::geteuid() };
    let root_of = |mode: u32| {
        std::fs::set_permissions(&runtime, std::fs::Permissions::from_mode(mode)).unwrap();
        let etic = Path::new(env!("CARGO_BIN_EXE_etic"));
        let args = ["scenario", "wire", "--run-id", "ipxdg"];
        let out = in_tmpdir(etic, &args, tmp.path(), None)
            .env("XDG_RUNTIME_DIR", &runtime)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let card: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        PathBuf::from(card["root_path"].as_str().unwrap())
    };
    assert_eq!(root_of(0o700), runtime.join("etic-iceoryx2"));
    let fallback = tmp.path().join(format!("etic-iceoryx2-{uid}"));
    assert_eq!(
        root_of(0o755),
        fallback,
        "a runtime directory others may enter"
    );
    for root in [runtime.join("etic-iceoryx2"), fallback] {
        assert_eq!(
            std::fs::symlink_metadata(&root).unwrap().mode() & 0o7777,
            0o700
        );
    }
}

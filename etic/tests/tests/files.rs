//! Files in shared places: outputs are written through exclusive temporary files, so no symlink
//! another user planted is followed, a failed write leaves nothing behind, and `etic run` refuses
//! a `TMPDIR` that is no directory instead of creating it.

use super::second_user::{
    as_second_user, own_entries, plant_old_temp_names, private_dir, shared_dir, Act, Precious,
    PID_WINDOW,
};
use super::{etic, names_in};
use std::os::unix::fs::MetadataExt;
use std::process::{Command, Stdio};

// The temporary-file attack on `etic simulate`'s outputs (`--csv`, `--plot`, `--plot-dir`): the old
// writer opened `.NAME.PID.tmp` with File::create and wrote through a symlink planted there.
#[test]
fn simulate_outputs_never_follow_a_symlink_another_user_planted() {
    let shared = shared_dir("simulate-outputs");
    let precious = Precious::new();
    let figures = shared.path().join("figures");
    // The second user also made the figure directory (it is theirs) and filled it with symlinks.
    if let Err(reason) = as_second_user(&[Act::mkdir(&figures, 0o777)]) {
        eprintln!("skipped: {reason}");
        return;
    }
    let mut outputs = vec![(shared.path(), "r.csv"), (shared.path(), "r.svg")];
    for name in [
        "trajectory.svg",
        "trajectory.png",
        "components.svg",
        "components.png",
    ] {
        outputs.push((figures.as_path(), name));
    }
    let first = match plant_old_temp_names(&precious.path, &outputs) {
        Ok(first) => first,
        Err(reason) => {
            eprintln!("skipped: {reason}");
            return;
        }
    };
    let csv = shared.path().join("r.csv");
    let svg = shared.path().join("r.svg");
    let child = Command::new(env!("CARGO_BIN_EXE_etic"))
        .args(["simulate", "--horizon", "3", "--csv"])
        .arg(&csv)
        .arg("--plot")
        .arg(&svg)
        .arg("--plot-dir")
        .arg(&figures)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = child.id();
    let out = child.wait_with_output().unwrap();
    if !(first..first + PID_WINDOW).contains(&pid) {
        eprintln!("note: etic ran as pid {pid}, outside the planted window from {first}");
    }
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    precious.assert_untouched();
    assert!(std::fs::read_to_string(&csv).unwrap().starts_with("t,"));
    assert!(std::fs::read_to_string(&svg).unwrap().starts_with("<svg"));
    // The symlinks at the final names were replaced by the files, not written through.
    for (dir, name) in &outputs {
        let meta = std::fs::symlink_metadata(dir.join(name)).unwrap();
        assert!(meta.is_file() && meta.uid() == 0, "{name}");
    }
    assert_eq!(own_entries(shared.path()), ["figures", "r.csv", "r.svg"]);
    assert_eq!(
        own_entries(&figures),
        [
            "components.png",
            "components.svg",
            "trajectory.png",
            "trajectory.svg"
        ]
    );
}

// A write that fails once its temporary file exists (the destination is a non-empty directory,
// which a rename cannot replace) removes the temporary file.
#[test]
fn a_failed_write_leaves_no_temporary_file() {
    let scratch = private_dir("failed-write");
    let figures = scratch.path().join("figures");
    std::fs::create_dir_all(figures.join("trajectory.svg/in-the-way")).unwrap();
    let out = etic(&["simulate", "--plot-dir", figures.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("trajectory.svg"), "{stderr}");
    assert_eq!(names_in(&figures), ["trajectory.svg"]);
    assert_eq!(names_in(&figures.join("trajectory.svg")), ["in-the-way"]);
}

// `TMPDIR=/nonexistent etic run` used to create /nonexistent for its journals; it is refused, and
// refused before anything is made: no directory, no figure directory, no shared memory.
#[test]
fn run_refuses_a_tmpdir_that_is_no_directory() {
    let scratch = private_dir("tmpdir");
    let file = scratch.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    for tmpdir in [scratch.path().join("nonexistent"), file.clone()] {
        let id = format!("ttmpdir{}", std::process::id());
        let figures = scratch.path().join("figures");
        let out = Command::new(env!("CARGO_BIN_EXE_etic"))
            .args(["run", "--run-id", &id, "--plot-dir"])
            .arg(&figures)
            .env("TMPDIR", &tmpdir)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(
            stderr.contains(&format!("TMPDIR={}", tmpdir.display())),
            "{stderr}"
        );
        assert!(out.stdout.is_empty());
        assert_eq!(
            names_in(scratch.path()),
            ["a-file"],
            "nothing made for {}",
            tmpdir.display()
        );
        let leftovers: Vec<String> = std::fs::read_dir("/dev/shm")
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(&id))
            .collect();
        assert!(leftovers.is_empty(), "{leftovers:?}");
    }
}

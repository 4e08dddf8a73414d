//! `etic run` on a shared host: its run directory is private and of unpredictable name, its
//! outputs never follow another user's symlinks, a run id is used by one live run at a time, what
//! a killed launcher left is removed by the next run, and the role binaries are found on PATH.

use super::second_user::{
    as_second_user, own_entries, plant_old_temp_names, private_dir, shared_dir, Act, Precious,
    PID_WINDOW, UID,
};
use super::{
    assert_exit_is_the_verdict, bin_dir, etic_run, json, role_bin, run_dirs_of, shm_leftovers,
    unique_id, wait_for_pid, wait_with_timeout,
};
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Waits until `found` gives a value, for at most `limit`.
fn wait_for<T>(limit: Duration, what: &str, mut found: impl FnMut() -> Option<T>) -> T {
    let start = Instant::now();
    loop {
        if let Some(value) = found() {
            return value;
        }
        assert!(start.elapsed() < limit, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// A launcher that is killed and reaped if the test fails before it ends.
struct Launcher(Option<Child>);

impl Launcher {
    fn start(args: &[&str]) -> Self {
        Self(Some(etic_run(args)))
    }

    fn pid(&self) -> u32 {
        self.0.as_ref().map_or(0, Child::id)
    }

    fn finish(mut self) -> std::process::Output {
        wait_with_timeout(self.0.take().unwrap(), Duration::from_secs(60))
    }
}

impl Drop for Launcher {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn mode(path: &Path) -> u32 {
    std::fs::symlink_metadata(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .mode()
        & 0o7777
}

fn stderr_of(out: &std::process::Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

// The journal-directory attack: the old launcher removed and re-created /tmp/etic-<run-id>, so
// another user who made that directory in between, with symlinks inside, had root's journals
// written through them. Now the run directory has a random name and mode 0700, the journals are
// 0600, and a directory at the old path is another user's business: neither used nor removed.
#[test]
fn the_run_directory_is_private_and_one_planted_at_the_old_path_is_left_alone() {
    let id = unique_id("fplant");
    let precious = Precious::new();
    let old = std::env::temp_dir().join(format!("etic-{id}"));
    let names = ["plant.jsonl", "trigger.jsonl", "actuator.jsonl", "run.toml"];
    let mut acts = vec![Act::mkdir(&old, 0o777)];
    for name in names {
        acts.push(Act::symlink(&precious.path, &old.join(name)));
    }
    if let Err(reason) = as_second_user(&acts) {
        eprintln!("skipped: {reason}");
        return;
    }
    let launcher = Launcher::start(&["--run-id", &id, "--speed", "1", "--horizon", "3", "--json"]);
    let dir = wait_for(Duration::from_secs(20), "the run directory", || {
        run_dirs_of(&id).into_iter().next()
    });
    assert_ne!(dir, old);
    assert_eq!(mode(&dir), 0o700, "{}", dir.display());
    let journals: Vec<PathBuf> = ["plant", "trigger", "actuator"]
        .iter()
        .map(|r| dir.join(format!("{r}.jsonl")))
        .collect();
    wait_for(Duration::from_secs(20), "the three journals", || {
        journals.iter().all(|j| j.exists()).then_some(())
    });
    for file in journals
        .iter()
        .chain([&dir.join("run.toml"), &dir.join("run.lock")])
    {
        assert_eq!(mode(file), 0o600, "{}", file.display());
    }
    let out = launcher.finish();
    // The subject is the run directory, not the verdict: a loaded machine may make an impulse late
    // (exit 1), and the report accounts for it.
    assert!(out.status.code() != Some(3), "{}", stderr_of(&out));
    assert_exit_is_the_verdict(out.status.code(), &json(&out));
    json(&out);
    precious.assert_untouched();
    let planted = std::fs::symlink_metadata(&old).unwrap();
    assert!(
        planted.is_dir() && planted.uid() == UID,
        "the other user's directory was replaced"
    );
    for name in names {
        let meta = std::fs::symlink_metadata(old.join(name)).unwrap();
        assert!(meta.file_type().is_symlink() && meta.uid() == UID, "{name}");
    }
    assert!(!dir.exists(), "{} left behind", dir.display());
    std::fs::remove_dir_all(&old).unwrap();
}

// The temporary-file attack on `etic run`'s outputs: `--report` (through `.r.json.PID.tmp`),
// `--histograms` (fixed names written with std::fs::write) and `--plot-dir`.
#[test]
fn run_outputs_never_follow_a_symlink_another_user_planted() {
    let id = unique_id("fout");
    let shared = shared_dir("run-outputs");
    let precious = Precious::new();
    let histograms = shared.path().join("histograms");
    let figures = shared.path().join("figures");
    if let Err(reason) =
        as_second_user(&[Act::mkdir(&histograms, 0o777), Act::mkdir(&figures, 0o777)])
    {
        eprintln!("skipped: {reason}");
        return;
    }
    let hgrm = [
        "plant-fire_error.hgrm",
        "plant-impulse.hgrm",
        "plant-real_delay.hgrm",
        "plant-publish_lag.hgrm",
        "trigger-state.hgrm",
        "trigger-detection_lag.hgrm",
        "trigger-plant_publish_lag.hgrm",
        "trigger-plant_real_delay.hgrm",
        "actuator-snapshot.hgrm",
        "actuator-fire_error.hgrm",
    ];
    let svgs = [
        "real-delay.svg",
        "real-delay.png",
        "latency.svg",
        "latency.png",
    ];
    let mut outputs = vec![(shared.path(), "r.json")];
    outputs.extend(hgrm.iter().map(|n| (histograms.as_path(), *n)));
    outputs.extend(svgs.iter().map(|n| (figures.as_path(), *n)));
    let first = match plant_old_temp_names(&precious.path, &outputs) {
        Ok(first) => first,
        Err(reason) => {
            eprintln!("skipped: {reason}");
            return;
        }
    };
    let report = shared.path().join("r.json");
    let launcher = Launcher::start(&[
        "--run-id",
        &id,
        "--speed",
        "5",
        "--horizon",
        "2",
        "--json",
        "--report",
        report.to_str().unwrap(),
        "--histograms",
        histograms.to_str().unwrap(),
        "--plot-dir",
        figures.to_str().unwrap(),
    ]);
    let pid = launcher.pid();
    let out = launcher.finish();
    if !(first..first + PID_WINDOW).contains(&pid) {
        eprintln!("note: etic ran as pid {pid}, outside the planted window from {first}");
    }
    // The subject is where the outputs went, not the verdict: a loaded machine may make an impulse
    // late (exit 1), and the report accounts for it.
    assert!(out.status.code() != Some(3), "{}", stderr_of(&out));
    assert_exit_is_the_verdict(out.status.code(), &json(&out));
    precious.assert_untouched();
    let written: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    assert_eq!(written["params"]["run_id"], id.as_str());
    for (dir, name) in &outputs {
        let meta = std::fs::symlink_metadata(dir.join(name)).unwrap();
        assert!(meta.is_file() && meta.uid() == 0, "{name}");
    }
    assert_eq!(
        own_entries(shared.path()),
        ["figures", "histograms", "r.json"]
    );
    let mut expected: Vec<&str> = hgrm.to_vec();
    expected.sort();
    assert_eq!(own_entries(&histograms), expected);
    let mut expected: Vec<&str> = svgs.to_vec();
    expected.sort();
    assert_eq!(own_entries(&figures), expected);
}

// Two runs with one id used to share and break each other (the second deleted the first's
// journal directory; both ended with exit 3). The second is refused at once, before it makes
// anything, naming the first's pid, and the first runs on untouched.
#[test]
fn a_second_run_with_the_same_id_is_refused_and_the_first_is_untouched() {
    let id = unique_id("fsame");
    let first = Launcher::start(&["--run-id", &id, "--speed", "1", "--horizon", "3", "--json"]);
    wait_for(Duration::from_secs(20), "the first run's directory", || {
        run_dirs_of(&id).into_iter().next()
    });
    let scratch = private_dir("same-id");
    let figures = scratch.path().join("figures");
    let report = scratch.path().join("r.json");
    let second = wait_with_timeout(
        etic_run(&[
            "--run-id",
            &id,
            "--speed",
            "1",
            "--horizon",
            "3",
            "--json",
            "--plot-dir",
            figures.to_str().unwrap(),
            "--report",
            report.to_str().unwrap(),
        ]),
        Duration::from_secs(20),
    );
    let stderr = stderr_of(&second);
    assert_eq!(second.status.code(), Some(2), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains(&format!("run id {id} is in use by pid {}", first.pid())),
        "{stderr}"
    );
    assert!(second.stdout.is_empty());
    assert!(!figures.exists() && !report.exists());
    assert_eq!(run_dirs_of(&id).len(), 1);
    let out = first.finish();
    // The subject is the first run going on untouched, not the verdict: a loaded machine may make
    // an impulse late (exit 1), and the report accounts for it.
    assert!(out.status.code() != Some(3), "{}", stderr_of(&out));
    assert_exit_is_the_verdict(out.status.code(), &json(&out));
    let r = json(&out);
    assert_eq!(r["stop"]["kind"], "horizon", "{}", r["stop"]);
    assert!(run_dirs_of(&id).is_empty());
    assert!(shm_leftovers(&id).is_empty(), "{:?}", shm_leftovers(&id));
}

// A launcher killed by SIGKILL cannot remove its run directory; its lock dies with it, so the next
// run removes the directory (the dead run's id is free again: see the run_dir unit tests).
#[test]
fn the_next_run_removes_the_directory_a_killed_launcher_left() {
    let id = unique_id("fdead");
    let mut killed =
        Launcher::start(&["--run-id", &id, "--speed", "1", "--horizon", "3", "--json"]);
    let dir = wait_for(Duration::from_secs(20), "the run directory", || {
        run_dirs_of(&id).into_iter().next()
    });
    // Killed once the loop runs (the plant has fixed the clock), not while it is being set up.
    wait_for(Duration::from_secs(20), "the run's clock", || {
        std::fs::read_to_string(dir.join("plant.jsonl"))
            .is_ok_and(|j| j.contains("\"start\""))
            .then_some(())
    });
    let roles: Vec<i32> = ["plant", "trigger", "actuator"]
        .iter()
        .map(|role| wait_for_pid(role, &id))
        .collect();
    let mut child = killed.0.take().unwrap();
    child.kill().unwrap();
    child.wait().unwrap();
    for &pid in &roles {
        // SAFETY: ending the orphaned roles of the launcher killed above.
        unsafe { libc::kill(pid, libc::SIGKILL) };
    }
    wait_for(Duration::from_secs(20), "the roles to die", || {
        roles
            .iter()
            .all(|pid| {
                std::fs::read_to_string(format!("/proc/{pid}/stat"))
                    .map_or(true, |stat| stat.contains(") Z "))
            })
            .then_some(())
    });
    assert!(
        dir.exists(),
        "a SIGKILLed launcher cannot have removed its directory"
    );
    let next = unique_id("fnext");
    let out = Launcher::start(&[
        "--run-id",
        &next,
        "--speed",
        "5",
        "--horizon",
        "1",
        "--json",
    ])
    .finish();
    // The subject is the dead run's directory, not the verdict: a loaded machine may make an
    // impulse late (exit 1), and the report accounts for it.
    assert!(out.status.code() != Some(3), "{}", stderr_of(&out));
    assert_exit_is_the_verdict(out.status.code(), &json(&out));
    assert!(!dir.exists(), "{} left behind", dir.display());
    assert!(run_dirs_of(&id).is_empty());
    assert!(!std::env::temp_dir().join(format!("etic-{id}")).exists());
    // What the killed processes left in shared memory is the dead run's own business (its id's
    // next run cleans it); this test removes it so as to leave nothing behind.
    let ctx = super::context_of(&id);
    let start = Instant::now();
    loop {
        let left = etic::launch::clean_run_resources(&ctx).1;
        if left.is_empty() {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "the dead run's shared memory is still there: {left:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

// `cargo install --path etic` puts etic alone in ~/.cargo/bin: etic finds the role binaries next
// to itself, then on PATH, and names both places when it finds them in neither.
#[test]
fn role_binaries_are_found_on_path_and_a_missing_one_says_where_it_looked() {
    let install = private_dir("install");
    let etic = install.path().join("etic");
    std::fs::copy(env!("CARGO_BIN_EXE_etic"), &etic).unwrap();
    let id = unique_id("fpath");
    let run = |path: &Path, id: &str| {
        let child = Command::new(&etic)
            .args([
                "run",
                "--run-id",
                id,
                "--speed",
                "5",
                "--horizon",
                "1",
                "--json",
            ])
            .env("PATH", path)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        wait_with_timeout(child, Duration::from_secs(60))
    };
    let out = run(&bin_dir(), &id);
    // The subject is finding the binaries, not the verdict: a loaded machine may make an impulse
    // late (exit 1), and the report accounts for it.
    assert!(out.status.code() != Some(3), "{}", stderr_of(&out));
    assert_exit_is_the_verdict(out.status.code(), &json(&out));
    assert_eq!(json(&out)["processes"].as_array().unwrap().len(), 3);

    let empty = private_dir("empty-path");
    let id = unique_id("fnopath");
    let out = run(empty.path(), &id);
    let stderr = stderr_of(&out);
    assert_eq!(out.status.code(), Some(3), "{stderr}");
    assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
    for expected in [
        "cannot find the plant binary".to_string(),
        install.path().display().to_string(),
        format!("PATH ({})", empty.path().display()),
    ] {
        assert!(stderr.contains(&expected), "{expected}: {stderr}");
    }
    assert!(out.stdout.is_empty());
    assert!(run_dirs_of(&id).is_empty());
    assert!(shm_leftovers(&id).is_empty());
}

// A run's id names its shared memory, some of which iceoryx2 makes writable by everyone: an id
// another user can guess (the old `r<pid>x<clock>`, or a fixed default) lets them block the run.
#[test]
fn a_run_without_an_id_gets_an_unpredictable_one_and_the_roles_want_one() {
    let launcher = Launcher::start(&["--speed", "5", "--horizon", "1", "--json"]);
    let pid = launcher.pid();
    let out = launcher.finish();
    // The run's id is the subject here, not its verdict: a loaded machine may make one impulse
    // late (exit 1), which says nothing about the id.
    assert!(out.status.code() != Some(3), "{}", stderr_of(&out));
    assert_exit_is_the_verdict(out.status.code(), &json(&out));
    let r = json(&out);
    let id = r["params"]["run_id"].as_str().unwrap();
    assert!(
        id.len() == 17
            && id.starts_with('r')
            && id[1..].chars().all(|c| c.is_ascii_hexdigit())
            && !id.contains(&pid.to_string()),
        "{id} (launcher pid {pid})"
    );
    assert!(shm_leftovers(id).is_empty());
    for role in ["plant", "trigger", "actuator"] {
        let out = Command::new(role_bin(role))
            .args(["--speed", "1"])
            .output()
            .unwrap();
        let stderr = stderr_of(&out);
        assert_eq!(out.status.code(), Some(2), "{role}: {stderr}");
        assert_eq!(stderr.trim_end().lines().count(), 1, "{stderr}");
        assert!(stderr.contains("--run-id is required"), "{stderr}");
    }
}

//! Every command README.md and docs/*.md show, run as shown (issue 25), and the harness that
//! runs them checked on pages of its own (etic/tests/support/docs/).
//!
//! The format (docs/doc-tests.md says it for writers):
//! - A fenced block whose info string is `console` is run; `toml`, `json`, `text`, ... are not;
//!   a `sh`, `bash` or `shell` block is a failure ("write commands as console blocks").
//! - `$ COMMAND` starts a command, run by `sh -c` in the page's sandbox; a line ending in `\`
//!   continues onto the next. `? N` on the line after it is the expected exit code (default 0);
//!   `? 0|1` accepts either (a real loop's timing verdict on a loaded machine).
//!   The lines after it up to the next `$ ` or the fence are the expected output, stdout and
//!   stderr together as `2>&1` gives them; none means the output is not checked (the exit code
//!   is). `...` alone on a line matches any lines, `[..]` any characters in a line, `[CWD]` the
//!   sandbox's path (trycmd's syntax, by its engine snapbox); trailing spaces are ignored.
//! - Directives on the lines before a block: `<!-- doc-test: skip REASON -->` (not run),
//!   `<!-- doc-test: append ARGS -->` (appended to each of its commands), `<!-- doc-test: setup
//!   COMMAND -->` (run unseen before it); `<!-- doc-test: page bridge -->` anywhere: the page is
//!   the bridge's (bridge/tests/docs.rs runs it; this test skips it and says so).
//! - Each page runs in a fresh private directory (mode 0700) holding a copy of examples/, its
//!   blocks in order; pages run in parallel, as many as there are CPUs. PATH is a private directory of links to the test
//!   build's etic, plant, trigger, actuator and etic-bench, then the bin directory of
//!   ETIC_TEST_PYTHON's environment if set, then the inherited PATH. A command is killed (its
//!   process group) after 120 s, and with the test.
//! - Every failure of every page is reported: `docs/faults.md:42: $ etic run ...: exit 1,
//!   expected 0`, with a diff of the expected against the actual output.
//!
//! Run alone: `cargo test -p etic --test docs` after `cargo build --workspace` (or `./test.sh -p
//! etic --test docs`).

mod docs_harness;

use docs_harness::{guide_pages, read_page, run_pages, Env, Failure, Page, Report};
use std::path::{Path, PathBuf};

/// The repository's root (the parent of the etic crate).
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("etic/ is in the repository")
        .to_path_buf()
}

/// PATH's binaries: this test build's etic and the rest of the workspace's beside it.
fn env() -> Env {
    let dir = Path::new(env!("CARGO_BIN_EXE_etic"))
        .parent()
        .expect("a binary is in a directory");
    let binaries: Vec<PathBuf> = ["etic", "plant", "trigger", "actuator", "etic-bench"]
        .iter()
        .map(|name| dir.join(name))
        .collect();
    Env::new(
        &binaries,
        &root().join("examples"),
        "build the workspace first (`cargo build --workspace`), or run the tests with \
         `cargo test --workspace` or ./test.sh",
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

fn fixture(name: &str) -> Report {
    let path = root().join("etic/tests/support/docs").join(name);
    run_pages(vec![read_page(name, &path)], &env())
}

#[test]
fn every_command_of_the_readme_and_the_guide_runs_as_shown() {
    let root = root();
    let (bridge, pages): (Vec<Page>, Vec<Page>) = guide_pages(&root)
        .iter()
        .map(|(name, path)| read_page(name, path))
        .partition(|page| page.bridge);
    if !bridge.is_empty() {
        let names: Vec<&str> = bridge.iter().map(|p| p.name.as_str()).collect();
        eprintln!(
            "doc test: skipped {}: run by the bridge's tests (./test.sh --bridge --test \
             docs)",
            names.join(", ")
        );
    }
    run_pages(pages, &env()).assert_passed();
}

// Every feature of the format on commands that hold: continuations, exit codes, wildcards,
// [CWD], trailing spaces, directives, files kept across blocks, the sandbox and PATH.
#[test]
fn a_page_whose_commands_hold_passes() {
    let report = fixture("passing.md");
    report.assert_passed();
    assert_eq!(report.commands, 18, "every command of the page ran");
    assert_eq!(report.skipped.len(), 1, "{:?}", report.skipped);
    assert!(
        report.skipped[0].contains("fails if run"),
        "{:?}",
        report.skipped
    );
}

// The page broken on purpose: each fault is reported at its line (a `bash` block indented in a
// list item too), and the commands after the first failure still run (the last one fails too).
#[test]
fn a_page_broken_on_purpose_fails_with_each_fault_at_its_line() {
    let report = fixture("broken.md");
    let at = |line: usize| -> &Failure {
        report
            .failures
            .iter()
            .find(|f| f.line == line)
            .unwrap_or_else(|| panic!("no failure at line {line}: {:#?}", report.failures))
    };
    let wrong_output = at(9);
    assert!(
        wrong_output
            .to_string()
            .starts_with("broken.md:9: $ etic bounds --tau 0.03: output differs from the page's"),
        "{wrong_output}"
    );
    // The diff shows the page's line against the actual one, not the lines the wildcards took.
    let diff = &wrong_output.message;
    assert!(
        diff.contains("- |   L1 = 9.0 [..]") || diff.contains("-   L1 = 9.0 [..]"),
        "{diff}"
    );
    assert!(
        diff.contains("+   certified for V = ||x|| on R^n"),
        "{diff}"
    );
    assert!(
        diff.contains("| ...") && !diff.contains("x0_in_ball"),
        "{diff}"
    );
    assert_eq!(
        at(18).to_string().lines().next().unwrap(),
        "broken.md:18: $ etic bounds --tau nonsense: exit 2, expected 0; its output:"
    );
    assert!(at(18).message.contains("--tau"), "{}", at(18));
    assert_eq!(
        at(23).to_string(),
        "broken.md:23: a `sh` block: write commands as console blocks"
    );
    assert!(
        at(30)
            .to_string()
            .starts_with("broken.md:30: $ etic-no-such-command --help: exit 127, expected 0"),
        "{}",
        at(30)
    );
    assert!(at(30).message.contains("not found"), "{}", at(30));
    assert_eq!(
        at(34).to_string(),
        "broken.md:34: `doc-test: skip` needs a reason"
    );
    assert!(
        at(40)
            .to_string()
            .starts_with("broken.md:40: $ echo last: exit 0, expected 3; its output:\n    last"),
        "{}",
        at(40)
    );
    assert_eq!(
        at(48).to_string(),
        "broken.md:48: a `bash` block: write commands as console blocks"
    );
    assert!(
        at(55)
            .to_string()
            .starts_with("broken.md:55: $ sh -c 'exit 1': exit 1, expected 2 or 3"),
        "{}",
        at(55)
    );
    assert_eq!(report.failures.len(), 8, "{:#?}", report.failures);
    // The skip directive without a reason is a fault; its block still runs.
    assert_eq!(report.commands, 6);
}

// `cargo test -p etic` builds etic but not plant, trigger, actuator or etic-bench: the test says
// which are missing and to build the workspace, instead of commands failing one by one.
#[test]
fn missing_binaries_are_named_with_what_builds_them() {
    let etic = PathBuf::from(env!("CARGO_BIN_EXE_etic"));
    let missing = etic.with_file_name("etic-no-such-binary");
    let error = Env::new(
        &[etic, missing.clone()],
        &root().join("examples"),
        "build it",
    )
    .err()
    .expect("a missing binary is refused");
    assert_eq!(
        error,
        format!(
            "the doc test runs the binaries under test, and {} is missing: build it",
            missing.display()
        )
    );
}

#[test]
fn the_matcher_takes_wildcards_cwd_and_trailing_spaces_as_the_format_says() {
    use docs_harness::matches;
    let cwd = Path::new("/tmp/etic-doc-abc");
    let ok = |expected: &str, actual: &str| matches(expected, actual, cwd);
    assert_eq!(ok("a\nb", "a\nb\n"), Ok(()));
    assert_eq!(
        ok("a  \nb", "a\nb   \n\n"),
        Ok(()),
        "trailing spaces and blank lines"
    );
    assert_eq!(ok("first\n...\nlast", "first\n1\n2\n3\nlast"), Ok(()));
    assert_eq!(
        ok("first\n...\nlast", "first\nlast"),
        Ok(()),
        "... takes no lines too"
    );
    assert_eq!(ok("...", "anything\nat all"), Ok(()));
    assert_eq!(ok("run [..] took [..] s", "run t42 took 0.3 s"), Ok(()));
    assert_eq!(
        ok("wrote [CWD]/etm1.svg", "wrote /tmp/etic-doc-abc/etm1.svg"),
        Ok(())
    );
    assert!(ok("a\nb", "a\nb\nc").is_err(), "an extra line");
    assert!(ok("a\nb\nc", "a\nc").is_err(), "a missing line");
    assert!(ok("x [..] y", "x 1\ny").is_err(), "[..] stays in its line");
    assert!(ok("wrote [CWD]/a", "wrote /elsewhere/a").is_err());
    let diff = ok("one\n...\nthree = 3", "one\ntwo\nthree = 4").unwrap_err();
    assert!(
        diff.contains("three = 3") && diff.contains("three = 4"),
        "{diff}"
    );
}

/// Whether process `pid` has ended (gone, or a zombie nobody has reaped yet).
fn ended(pid: &str) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .map_or(true, |status| status.contains("State:\tZ"))
}

/// Waits until process `pid` has ended, for at most 10 s.
fn wait_until_ended(pid: &str) -> bool {
    let start = std::time::Instant::now();
    while !ended(pid) {
        if start.elapsed() > std::time::Duration::from_secs(10) {
            return false;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    true
}

// A command past its time is killed with what it started; what a command that has ended left in
// the background is ended too, at once (its output closed), not after the grace period.
#[test]
fn a_command_is_killed_with_its_process_group_past_its_time_or_once_it_ends() {
    use docs_harness::shell::run as run_command;
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let path = std::env::var_os("PATH").unwrap();
    let start = Instant::now();
    let outcome = run_command(
        "sleep 60 & echo $!; wait",
        dir.path(),
        &path,
        Duration::from_secs(1),
    )
    .unwrap();
    assert!(outcome.status.is_none(), "killed, not ended");
    assert!(
        start.elapsed() < Duration::from_secs(10),
        "{:?}",
        start.elapsed()
    );
    let pid = outcome.output.trim().to_string();
    assert!(wait_until_ended(&pid), "sleep {pid} outlived its command");
    let start = Instant::now();
    let outcome = run_command(
        "sleep 60 & echo $!",
        dir.path(),
        &path,
        Duration::from_secs(60),
    )
    .unwrap();
    assert_eq!(outcome.status.and_then(|s| s.code()), Some(0));
    assert!(
        start.elapsed() < Duration::from_secs(5),
        "{:?}",
        start.elapsed()
    );
    let pid = outcome.output.trim().to_string();
    assert!(wait_until_ended(&pid), "sleep {pid} outlived its command");
}

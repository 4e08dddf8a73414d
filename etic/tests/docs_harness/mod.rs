//! The doc-command harness: runs every `console` block of a set of Markdown pages as the pages
//! show it (docs/doc-tests.md is the format), each page in a private sandbox of its own holding
//! a copy of examples/, the pages in parallel, and gives every failure of every page.
//!
//! Shared by the workspace's test (etic/tests/docs.rs) and the bridge's (bridge/tests/docs.rs,
//! which includes this file by path), so that one copy of it exists.

mod expect;
mod page;
pub mod shell;

pub use expect::matches;
pub use page::{parse, Page};

use std::ffi::OsString;
use std::fmt;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Every command is killed (its process group) after this long.
pub const COMMAND_LIMIT: Duration = Duration::from_secs(120);

/// A fault at a line of a page: `PAGE:LINE: MESSAGE`, the message possibly followed by lines
/// of a diff or of output.
#[derive(Debug, Clone)]
pub struct Failure {
    pub page: String,
    pub line: usize,
    pub message: String,
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}: {}", self.page, self.line, self.message)
    }
}

/// What a run of pages did: every failure, in page and line order, and what it ran.
#[derive(Default)]
pub struct Report {
    pub failures: Vec<Failure>,
    pub pages: usize,
    pub commands: usize,
    /// `PAGE:LINE: REASON` of every block skipped by a directive.
    pub skipped: Vec<String>,
}

impl Report {
    /// Fails the test with every failure, or says in one line what passed.
    pub fn assert_passed(&self) {
        if self.failures.is_empty() {
            eprintln!(
                "doc test: {} commands of {} page(s) as shown, {} block(s) skipped",
                self.commands,
                self.pages,
                self.skipped.len()
            );
            return;
        }
        let list: Vec<String> = self.failures.iter().map(Failure::to_string).collect();
        panic!(
            "{} of the pages' commands or blocks failed:\n\n{}\n",
            self.failures.len(),
            list.join("\n\n")
        );
    }
}

/// Where the pages' commands run: PATH's private directory of the binaries under test and the
/// repository's examples/ that each sandbox gets a copy of.
pub struct Env {
    path: OsString,
    examples: PathBuf,
    _binaries: tempfile::TempDir,
}

impl Env {
    /// PATH: first a private directory of links to `binaries` (each must exist: the message of
    /// the error says to build `build_hint`), then the bin directory of ETIC_TEST_PYTHON's
    /// virtual environment when it is set, then the inherited PATH.
    pub fn new(binaries: &[PathBuf], examples: &Path, build_hint: &str) -> Result<Env, String> {
        let missing: Vec<String> = binaries
            .iter()
            .filter(|b| !b.is_file())
            .map(|b| b.display().to_string())
            .collect();
        if !missing.is_empty() {
            let verb = if missing.len() == 1 { "is" } else { "are" };
            return Err(format!(
                "the doc test runs the binaries under test, and {} {verb} missing: {build_hint}",
                missing.join(", ")
            ));
        }
        let dir = private_dir("etic-doc-bin-").map_err(|e| format!("a private directory: {e}"))?;
        for binary in binaries {
            let name = binary.file_name().expect("a binary has a name");
            std::os::unix::fs::symlink(binary, dir.path().join(name))
                .map_err(|e| format!("linking {}: {e}", binary.display()))?;
        }
        let mut entries = vec![dir.path().to_path_buf()];
        if let Some(python) = std::env::var_os("ETIC_TEST_PYTHON").filter(|p| !p.is_empty()) {
            entries.extend(Path::new(&python).parent().map(Path::to_path_buf));
        }
        entries.extend(std::env::split_paths(
            &std::env::var_os("PATH").unwrap_or_default(),
        ));
        Ok(Env {
            path: std::env::join_paths(entries).map_err(|e| format!("PATH: {e}"))?,
            examples: examples.to_path_buf(),
            _binaries: dir,
        })
    }
}

/// The pages of a repository at `root` whose commands the tests run: README.md and docs/*.md,
/// each with the name failures give it (`docs/faults.md`).
pub fn guide_pages(root: &Path) -> Vec<(String, PathBuf)> {
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .map(|dir| dir.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    docs.retain(|p| p.extension().is_some_and(|e| e == "md"));
    docs.sort();
    std::iter::once(root.join("README.md"))
        .chain(docs)
        .map(|p| (p.strip_prefix(root).unwrap_or(&p).display().to_string(), p))
        .collect()
}

/// Reads the page at `path`, named `name` in failures.
pub fn read_page(name: &str, path: &Path) -> Page {
    match std::fs::read_to_string(path) {
        Ok(text) => parse(name, &text),
        Err(e) => {
            let mut page = parse(name, "");
            page.faults.push(Failure {
                page: name.to_string(),
                line: 0,
                message: format!("cannot be read: {e}"),
            });
            page
        }
    }
}

/// Runs `pages`, each in a sandbox of its own, as many at once as the machine has CPUs (at least
/// two), and reports every failure. Not all at once: the pages' real loops are timed against
/// wall-clock slack, which a dozen pages competing for two cores would eat.
pub fn run_pages(pages: Vec<Page>, env: &Env) -> Report {
    let workers = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(2)
        .max(2)
        .min(pages.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<(usize, PageRun)> = std::thread::scope(|scope| {
        let running: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(page) = pages.get(i) else { break done };
                        done.push((i, run_page(page, env)));
                    }
                })
            })
            .collect();
        running
            .into_iter()
            .flat_map(|r| r.join().expect("a page's thread does not panic"))
            .collect()
    });
    results.sort_by_key(|(i, _)| *i);
    let results = results.into_iter().map(|(_, run)| run);
    let mut report = Report {
        pages: pages.len(),
        ..Report::default()
    };
    for (page, run) in pages.into_iter().zip(results) {
        report.failures.extend(page.faults);
        report.failures.extend(run.failures);
        report.commands += run.commands;
        report.skipped.extend(run.skipped);
    }
    report
        .failures
        .sort_by(|a, b| (&a.page, a.line).cmp(&(&b.page, b.line)));
    report
}

#[derive(Default)]
struct PageRun {
    failures: Vec<Failure>,
    commands: usize,
    skipped: Vec<String>,
}

fn run_page(page: &Page, env: &Env) -> PageRun {
    let mut run = PageRun::default();
    let fail = |line, message: String| Failure {
        page: page.name.clone(),
        line,
        message,
    };
    if page.blocks.is_empty() {
        return run;
    }
    let sandbox = match sandbox(&env.examples) {
        Ok(dir) => dir,
        Err(e) => {
            run.failures.push(fail(0, format!("its sandbox: {e}")));
            return run;
        }
    };
    // Its real path, as `pwd` and the commands print it ($TMPDIR may be a link).
    let cwd = &sandbox
        .path()
        .canonicalize()
        .unwrap_or(sandbox.path().to_path_buf());
    for block in &page.blocks {
        if let Some(reason) = &block.skip {
            run.skipped
                .push(format!("{}:{}: {reason}", page.name, block.line));
            continue;
        }
        for (line, command) in &block.setup {
            let outcome = shell::run(command, cwd, &env.path, COMMAND_LIMIT);
            if let Some(message) = verdict(outcome, &[0], None, cwd) {
                run.failures
                    .push(fail(*line, format!("setup `{command}`: {message}")));
            }
        }
        for shown in &block.commands {
            let text = match &block.append {
                Some(args) => format!("{} {args}", shown.text),
                None => shown.text.clone(),
            };
            run.commands += 1;
            let outcome = shell::run(&text, cwd, &env.path, COMMAND_LIMIT);
            if let Some(message) = verdict(outcome, &shown.exits, shown.expected.as_deref(), cwd) {
                run.failures.push(fail(
                    shown.line,
                    format!("$ {}: {message}", one_line(&text)),
                ));
            }
        }
    }
    run
}

/// What is wrong with a command's outcome, if anything: its exit code, then its output.
fn verdict(
    outcome: std::io::Result<shell::Outcome>,
    exits: &[i32],
    expected: Option<&str>,
    cwd: &Path,
) -> Option<String> {
    let expected_exit = exits
        .iter()
        .map(i32::to_string)
        .collect::<Vec<_>>()
        .join(" or ");
    let outcome = match outcome {
        Ok(outcome) => outcome,
        Err(e) => return Some(format!("cannot be started: {e}")),
    };
    let wrong_exit = match outcome.status {
        None => Some(format!("killed after {} s", COMMAND_LIMIT.as_secs())),
        Some(status) if status.code().is_some_and(|code| exits.contains(&code)) => None,
        Some(status) => Some(match status.code() {
            Some(code) => format!("exit {code}, expected {expected_exit}"),
            None => format!("ended by {status}, expected exit {expected_exit}"),
        }),
    };
    let diff = expected.and_then(|e| matches(e, &outcome.output, cwd).err());
    match (wrong_exit, diff) {
        (None, None) => None,
        (exit, Some(diff)) => Some(format!(
            "{}output differs from the page's\n{}",
            exit.map(|e| e + "; ").unwrap_or_default(),
            diff.trim_end()
        )),
        (Some(exit), None) => Some(format!("{exit}; its output:\n{}", tail(&outcome.output))),
    }
}

/// The last lines of an output, indented, for a failure's message.
fn tail(output: &str) -> String {
    const LINES: usize = 20;
    let lines: Vec<&str> = output.trim_end().lines().collect();
    let from = lines.len().saturating_sub(LINES);
    let shown: Vec<String> = lines[from..].iter().map(|l| format!("    {l}")).collect();
    if shown.is_empty() {
        "    (none)".to_string()
    } else {
        shown.join("\n")
    }
}

/// A command on one line: its continuations joined.
fn one_line(text: &str) -> String {
    text.replace("\\\n", " ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// A fresh sandbox: a private directory (mode 0700, random name) with a copy of `examples`.
fn sandbox(examples: &Path) -> std::io::Result<tempfile::TempDir> {
    let dir = private_dir("etic-doc-")?;
    copy_tree(examples, &dir.path().join("examples"))?;
    Ok(dir)
}

fn private_dir(prefix: &str) -> std::io::Result<tempfile::TempDir> {
    let private = std::fs::Permissions::from_mode(0o700);
    let dir = tempfile::Builder::new()
        .prefix(prefix)
        .permissions(private.clone())
        .tempdir()?;
    // The mode given at creation is narrowed by the umask; make it exactly 0700.
    std::fs::set_permissions(dir.path(), private)?;
    Ok(dir)
}

/// Copies the directory `from` to `to`: its files and directories (no links).
fn copy_tree(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::create_dir(to)?;
    for entry in std::fs::read_dir(from)? {
        let entry = entry?;
        let kind = entry.file_type()?;
        let target = to.join(entry.file_name());
        if kind.is_dir() {
            copy_tree(&entry.path(), &target)?;
        } else if kind.is_file() {
            std::fs::copy(entry.path(), target)?;
        }
    }
    Ok(())
}

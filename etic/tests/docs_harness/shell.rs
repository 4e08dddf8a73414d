//! One command of a page run as a shell would: `sh -c` in the sandbox, stdout and stderr in one
//! pipe as `2>&1` gives them, in a process group of its own that is killed when the command
//! overruns its time, when its shell has ended (what it left in the background), and when the
//! test that started it goes (a panic, the test process killed).

use std::ffi::OsStr;
use std::io::Read;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

/// How a command ended and what it printed.
pub struct Outcome {
    /// `None`: killed after its time.
    pub status: Option<ExitStatus>,
    pub output: String,
}

/// How long what a command left in the background has to end and close its output after a
/// SIGTERM, before a SIGKILL.
const LEFTOVER_GRACE: Duration = Duration::from_secs(10);

/// Runs `text` by `sh -c` in `cwd` with `PATH` set to `path`, killed after `limit`.
pub fn run(text: &str, cwd: &Path, path: &OsStr, limit: Duration) -> std::io::Result<Outcome> {
    let (mut reader, writer) = std::io::pipe()?;
    let mut command = Command::new("/bin/sh");
    command
        .arg("-c")
        .arg(text)
        .current_dir(cwd)
        .env("PWD", cwd)
        .env("PATH", path)
        .stdin(Stdio::null())
        .stdout(writer.try_clone()?)
        .stderr(writer)
        .process_group(0);
    die_with_parent(&mut command);
    let group = Group(Some(command.spawn()?));
    // The parent's ends of the pipe go with the command, so that the reader sees its end.
    drop(command);
    let (sent, output) = mpsc::channel();
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        let _ = reader.read_to_end(&mut bytes);
        let _ = sent.send(bytes);
    });
    let start = Instant::now();
    let mut finished = group.exited();
    while !finished && start.elapsed() < limit {
        std::thread::sleep(Duration::from_millis(5));
        finished = group.exited();
    }
    group.signal(libc::SIGTERM);
    let bytes = output.recv_timeout(LEFTOVER_GRACE).or_else(|_| {
        group.signal(libc::SIGKILL);
        output.recv_timeout(LEFTOVER_GRACE)
    });
    let status = group.reap();
    Ok(Outcome {
        status: status.filter(|_| finished),
        output: String::from_utf8_lossy(&bytes.unwrap_or_default()).into_owned(),
    })
}

/// The command's shell, leader of its process group; the group is killed if it is dropped
/// before it is reaped.
struct Group(Option<Child>);

impl Group {
    /// Whether the shell has ended, leaving it unreaped: its pid stays the group's, which no
    /// other process can take until it is reaped.
    fn exited(&self) -> bool {
        let pid = self.0.as_ref().map_or(0, Child::id);
        // SAFETY: a zeroed siginfo_t is a valid value for waitid to fill.
        let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
        // SAFETY: waitid on our own child, with WNOWAIT: it only reads its state.
        let done = unsafe {
            libc::waitid(
                libc::P_PID,
                pid,
                &mut info,
                libc::WEXITED | libc::WNOHANG | libc::WNOWAIT,
            )
        };
        // SAFETY: si_pid is the field waitid fills for WEXITED.
        done == 0 && unsafe { info.si_pid() } != 0
    }

    fn signal(&self, signal: i32) {
        if let Some(child) = &self.0 {
            // SAFETY: the group of our own unreaped child (ESRCH when it is empty is ignored).
            unsafe { libc::killpg(child.id() as i32, signal) };
        }
    }

    /// Waits for the shell (already ended or killed) and gives its status.
    fn reap(mut self) -> Option<ExitStatus> {
        self.signal(libc::SIGKILL);
        self.0.take().and_then(|mut child| child.wait().ok())
    }
}

impl Drop for Group {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            // SAFETY: the group of our own unreaped child.
            unsafe { libc::killpg(child.id() as i32, libc::SIGKILL) };
            let _ = child.wait();
        }
    }
}

/// Makes the shell get SIGKILL when the thread that started it ends (the test process killed),
/// and end at once if that thread is already gone when it is armed.
fn die_with_parent(command: &mut Command) {
    // SAFETY: getpid has no preconditions.
    let parent = unsafe { libc::getpid() };
    // SAFETY: between fork and exec the closure calls only prctl, getppid and _exit, which are
    // async-signal-safe, and allocates nothing.
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGKILL as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                libc::_exit(1);
            }
            Ok(())
        });
    }
}

//! Where every command's report goes: stdout, written whole, with one policy for what can go
//! wrong there, shared by `etic` and `etic-bench` (`print!` panics when stdout fails).
//!
//! - A reader that stopped reading (`etic simulate --json | head -c 10`, a broken pipe) is not
//!   an error of the command: the rest is dropped quietly and the command exits with its
//!   verdict, as if the reader had read it all (so `PIPESTATUS` keeps the verdict), as ripgrep
//!   does.
//! - A stdout that is not open for writing (opened read-only, `1</dev/null`) is the user's
//!   doing: one line, exit 2, as for any bad input. (A stdout closed before the command started,
//!   `>&-`, is opened on /dev/null by Rust's runtime before `main`: the report is discarded, as
//!   with `>/dev/null`, and the command exits with its verdict.)
//! - Any other failure (a full disk, `/dev/full`, an I/O error) loses the report: one line,
//!   exit 3.

use std::io::Write;

/// Why a report could not be written to stdout.
#[derive(Debug, thiserror::Error)]
pub enum StdoutError {
    /// Stdout is not open for writing.
    #[error(
        "stdout is not open for writing ({0}): nothing of the report could be written; send it \
         to a file, or to /dev/null to discard it"
    )]
    NotWritable(std::io::Error),
    /// Writing failed: the report is lost.
    #[error("writing the report to stdout: {0}")]
    Failed(std::io::Error),
}

impl StdoutError {
    /// The exit code: 2 for a stdout the user left unwritable, 3 for a failed write.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::NotWritable(_) => 2,
            Self::Failed(_) => 3,
        }
    }
}

/// Writes `text` to stdout whole, under the policy of the module's documentation.
pub fn write_report(text: &str) -> Result<(), StdoutError> {
    // Held so that nothing printed elsewhere interleaves with the report.
    let mut std_out = std::io::stdout().lock();
    std_out.flush().map_err(StdoutError::Failed)?;
    // Written to fd 1 itself: std's stdout takes EBADF for success and drops the report silently.
    // SAFETY: fd 1 is only borrowed; ManuallyDrop keeps the File from closing it.
    let mut fd1 = std::mem::ManuallyDrop::new(unsafe {
        <std::fs::File as std::os::fd::FromRawFd>::from_raw_fd(libc::STDOUT_FILENO)
    });
    match fd1.write_all(text.as_bytes()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) if e.raw_os_error() == Some(libc::EBADF) => Err(StdoutError::NotWritable(e)),
        Err(e) => Err(StdoutError::Failed(e)),
    }
}

//! How a benchmark ends and what it leaves: etic's stop handler and flag, which every loop
//! of etic checks (plus which signal it was, so a stopped benchmark exits 130 or 143), and run ids
//! no other run can guess, so nothing of two runs meets in /dev/shm or iceoryx2's root.

use std::sync::atomic::Ordering;

use etic_common::ipc::signals::{
    install_stop_handler, interrupted_exit_code, stop_requested, stop_signal,
};

/// Installs etic's stop handler (SIGINT, SIGTERM, SIGHUP set the flag every loop checks) and the
/// count of [`continued`]; call before any thread is spawned, so every thread shares them.
pub fn install() {
    install_stop_handler();
    // SAFETY: the handler only adds to an atomic, which is async-signal-safe.
    unsafe {
        let handler = on_continue as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGCONT, handler);
    }
}

/// SIGCONTs received: the process was stopped (SIGSTOP, Ctrl-Z) and continued.
static CONTINUED: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

extern "C" fn on_continue(_: libc::c_int) {
    CONTINUED.fetch_add(1, Ordering::SeqCst);
}

/// How many times the process was continued after a stop so far: a measurement across which
/// this changed timed the stop, not the machine.
pub fn continued() -> u64 {
    CONTINUED.load(Ordering::SeqCst)
}

/// The exit code of a run that was stopped by a signal: 128 + its number (130 for SIGINT, 143
/// for SIGTERM); `None` if no signal came.
pub fn exit_code() -> Option<u8> {
    stop_signal().map(|s| interrupted_exit_code(Some(s)))
}

/// A measurement ended early because a stop was requested.
#[derive(Debug, thiserror::Error)]
#[error("stopped by a signal")]
pub struct Stopped;

/// Polls of a busy wait between two looks at the stop flag: a relaxed load every 1024 polls costs
/// nothing measurable, and 1024 polls take well under a millisecond.
pub const POLLS_PER_STOP_CHECK: u32 = 1024;

/// Busy-polls `ready` until it yields a value, looking at the stop flag (and `abandoned`, set when
/// the partner thread failed) every [`POLLS_PER_STOP_CHECK`] polls; no clock read, no syscall.
#[inline(always)]
pub fn spin_for<T>(
    abandoned: &std::sync::atomic::AtomicBool,
    mut ready: impl FnMut() -> Option<T>,
) -> Result<T, Stopped> {
    let mut polls = 0u32;
    loop {
        if let Some(v) = ready() {
            return Ok(v);
        }
        polls = polls.wrapping_add(1);
        if polls.is_multiple_of(POLLS_PER_STOP_CHECK)
            && (stop_requested() || abandoned.load(Ordering::Relaxed))
        {
            return Err(Stopped);
        }
    }
}

/// A fresh run id for one benchmark run: random, so parallel runs (and other users) never meet in
/// a service name or a shared-memory file, and nobody can pre-create its files.
pub fn unique_run_id(tag: &str) -> String {
    format!("b{tag}{:016x}", etic_common::ipc::run::random_u64())
}

/// The run id prefix of a benchmark: the user's `--run-id-prefix`, checked, or a random one.
pub fn run_id_prefix(given: Option<&str>) -> Result<String, crate::BadInput> {
    match given {
        None => Ok(unique_run_id("")),
        Some(p)
            if !p.is_empty()
                && p.len() <= 24
                && p.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_') =>
        {
            Ok(p.to_string())
        }
        Some(p) => Err(crate::BadInput(format!(
            "--run-id-prefix {p:?}: expected 1 to 24 letters, digits, - or _"
        ))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_ids_are_fresh_and_prefixes_checked() {
        let (a, b) = (unique_run_id("x"), unique_run_id("x"));
        assert_ne!(a, b);
        assert!(a.len() <= 24, "{a}");
        assert!(run_id_prefix(Some("ok-1_2")).is_ok());
        assert!(run_id_prefix(Some("no/slash")).is_err());
        assert!(run_id_prefix(Some(&"x".repeat(25))).is_err());
        assert!(run_id_prefix(None).unwrap().starts_with('b'));
    }
}

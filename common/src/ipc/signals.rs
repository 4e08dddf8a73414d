//! Ctrl-C, SIGTERM and SIGHUP as a flag: every loop of the roles and the launcher checks it, so a
//! stop request ends the run cleanly and the report of what ran is still written. Written here
//! rather than with `signal-hook`: its safe API (`flag::register_usize`) keeps the last signal
//! of several, and the report names the first (a child gets the terminal's SIGINT before its
//! launcher forwards one), which only its `unsafe` low-level API could keep, as this handler of
//! two atomic stores does.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);
/// The first stop signal received (0: none).
static STOP_SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(signal: libc::c_int) {
    let _ = STOP_SIGNAL.compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst);
    STOP_REQUESTED.store(true, Ordering::SeqCst);
}

/// Installs the handler for SIGINT, SIGTERM and SIGHUP (idempotent). A hang-up of the terminal
/// (or of an ssh session) is a stop like the others: the run is torn down and cleaned, not left
/// running unattended.
pub fn install_stop_handler() {
    // SAFETY: the handler only stores to atomics, which is async-signal-safe.
    unsafe {
        let handler = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        libc::signal(libc::SIGINT, handler);
        libc::signal(libc::SIGTERM, handler);
        libc::signal(libc::SIGHUP, handler);
    }
}

/// Whether a stop was requested.
pub fn stop_requested() -> bool {
    STOP_REQUESTED.load(Ordering::Relaxed)
}

/// The signal that requested the stop, if a signal did (not [`request_stop`]).
pub fn stop_signal() -> Option<i32> {
    match STOP_SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// The exit code of a command stopped by `signal`: 128 + the signal number, as a shell reports
/// a process killed by it (SIGHUP 129, SIGINT 130, SIGTERM 143); 130 without a signal.
pub fn interrupted_exit_code(signal: Option<i32>) -> u8 {
    signal
        .filter(|s| (1..128).contains(s))
        .map_or(130, |s| 128 + s as u8)
}

/// The conventional name of a signal ("SIGTERM"), or "signal N".
pub fn signal_name(signal: i32) -> String {
    let name = match signal {
        libc::SIGHUP => "SIGHUP",
        libc::SIGINT => "SIGINT",
        libc::SIGQUIT => "SIGQUIT",
        libc::SIGILL => "SIGILL",
        libc::SIGTRAP => "SIGTRAP",
        libc::SIGABRT => "SIGABRT",
        libc::SIGBUS => "SIGBUS",
        libc::SIGFPE => "SIGFPE",
        libc::SIGKILL => "SIGKILL",
        libc::SIGUSR1 => "SIGUSR1",
        libc::SIGSEGV => "SIGSEGV",
        libc::SIGUSR2 => "SIGUSR2",
        libc::SIGPIPE => "SIGPIPE",
        libc::SIGALRM => "SIGALRM",
        libc::SIGTERM => "SIGTERM",
        libc::SIGSTOP => "SIGSTOP",
        libc::SIGTSTP => "SIGTSTP",
        _ => return format!("signal {signal}"),
    };
    name.to_string()
}

/// Requests a stop from inside the process (tests, the launcher's own logic).
pub fn request_stop() {
    STOP_REQUESTED.store(true, Ordering::SeqCst);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_by_signal_exits_with_128_plus_the_signal() {
        assert_eq!(interrupted_exit_code(Some(libc::SIGHUP)), 129);
        assert_eq!(interrupted_exit_code(Some(libc::SIGINT)), 130);
        assert_eq!(interrupted_exit_code(Some(libc::SIGTERM)), 143);
        assert_eq!(interrupted_exit_code(None), 130);
        assert_eq!(signal_name(libc::SIGTERM), "SIGTERM");
        assert_eq!(signal_name(64), "signal 64");
    }
}

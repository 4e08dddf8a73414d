//! One line on stderr in one write, so that the lines of processes sharing a stderr (the roles
//! under `etic run`, two bridges in one terminal) never interleave mid-line.
//!
//! `eprintln!` writes its pieces one by one to the unbuffered stderr: the prefix, each formatted
//! argument and the newline are separate `write` calls, between which another process's line
//! lands (seen as `etic-bridge: etic-bridge: refused ...` from two bridges refusing each other).

use std::io::Write;

/// Writes `line` and a newline to stderr in one `write_all` of one buffer; a stderr that cannot
/// be written to loses the line, as `eprintln!` would, but without its panic.
pub fn write(line: &str) {
    let mut whole = String::with_capacity(line.len() + 1);
    whole.push_str(line);
    whole.push('\n');
    let _ = std::io::stderr().lock().write_all(whole.as_bytes());
}

/// `eprintln!` with the line formatted first and written in one piece ([`write`]).
#[macro_export]
macro_rules! eprintln_whole {
    ($($arg:tt)*) => {
        $crate::stderr_line::write(&format!($($arg)*))
    };
}

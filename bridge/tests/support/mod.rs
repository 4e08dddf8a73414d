//! What the bridge's integration tests share: the binary, a free port, a deadline on a child.

// Each test binary uses its own part of it.
#![allow(dead_code)]

use std::process::{Child, Command, Output};
use std::time::{Duration, Instant};

/// The `etic-bridge` binary under test.
pub fn bridge() -> Command {
    Command::new(env!("CARGO_BIN_EXE_etic-bridge"))
}

/// A port nobody listens on now (the kernel's choice for an ephemeral bind, released).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Waits for a child with a deadline; kills it (and fails) if it does not finish.
pub fn wait_with_timeout(mut child: Child, limit: Duration) -> Output {
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > limit {
            let _ = child.kill();
            let out = child.wait_with_output().unwrap();
            panic!(
                "timed out; stderr: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    child.wait_with_output().unwrap()
}

//! What the bridge's integration tests share: the binaries, a free port, a deadline on a child,
//! the run's files in /dev/shm.

// Each test binary uses its own part of it.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Child, Command, Output, Stdio};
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

/// Waits for a child with a deadline; kills it (and fails) if it does not finish. Its stdout
/// and stderr are read as they come (a report of 200 KB would otherwise fill the pipe and block
/// the child until the deadline).
pub fn wait_with_timeout(mut child: Child, limit: Duration) -> Output {
    fn drain(
        pipe: Option<impl std::io::Read + Send + 'static>,
    ) -> std::thread::JoinHandle<Vec<u8>> {
        std::thread::spawn(move || {
            let mut bytes = Vec::new();
            if let Some(mut pipe) = pipe {
                let _ = pipe.read_to_end(&mut bytes);
            }
            bytes
        })
    }
    let (stdout, stderr) = (drain(child.stdout.take()), drain(child.stderr.take()));
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "timed out; stderr: {}",
                String::from_utf8_lossy(&stderr.join().unwrap())
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    Output {
        status,
        stdout: stdout.join().unwrap(),
        stderr: stderr.join().unwrap(),
    }
}

/// A directory of random name and mode 0700 in the temporary directory (mkdtemp), its name
/// beginning `etic-NAME-`.
pub fn private_dir(name: &str) -> PathBuf {
    let template = std::env::temp_dir().join(format!("etic-{name}-XXXXXX"));
    let mut bytes = std::ffi::CString::new(template.as_os_str().as_encoded_bytes())
        .unwrap()
        .into_bytes_with_nul();
    // SAFETY: a writable, NUL-terminated template that mkdtemp fills in place.
    let made = unsafe { libc::mkdtemp(bytes.as_mut_ptr().cast()) };
    assert!(
        !made.is_null(),
        "mkdtemp: {}",
        std::io::Error::last_os_error()
    );
    bytes.pop();
    PathBuf::from(String::from_utf8(bytes).unwrap())
}

/// `etic-bridge clock-serve` for `run_id` on a free port of 127.0.0.1 over `protocol` (`tcp`
/// or `tls`, with `extra` flags), once it says it is up; and its endpoint.
pub fn clock_server(run_id: &str, protocol: &str, extra: &[String]) -> (Child, String) {
    use std::io::BufRead;
    let endpoint = format!("{protocol}/127.0.0.1:{}", free_port());
    let mut server = bridge()
        .args(["clock-serve", "--run-id", run_id, "--listen", &endpoint])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(server.stderr.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.contains("answering the clock probes"), "{line}");
    (server, endpoint)
}

/// A binary of the main workspace (`etic`, `plant`, ...), built in the same target directory as
/// the bridge (CI builds both there; `cargo build --workspace` at the root builds them).
pub fn main_binary(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_BIN_EXE_etic-bridge"))
        .parent()
        .unwrap()
        .to_path_buf();
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: build the main workspace into the same target directory first (cargo \
         build --workspace)",
        path.display()
    );
    path
}

/// Starts `command` with its stdout and stderr piped.
pub fn spawn(mut command: Command) -> Child {
    command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The files of run `run_id` in /dev/shm, every host domain's included.
pub fn shm_files(run_id: &str) -> Vec<String> {
    let prefix = format!("iox2_etic_{run_id}_");
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

//! The two bridges of a run of two hosts (`etic run --hosts`): where they meet, and the command
//! line each is started with.

use super::binaries::{find_binary, BRIDGE_BINARY};
use super::error::LaunchError;
use etic_common::ipc::bridge_report::HostSide;
use std::path::{Path, PathBuf};

/// Where the two bridges of `etic run --hosts` meet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BridgeLink {
    /// A Unix-domain socket in the run's private directory (mode 0700): only the run's user
    /// can open it.
    #[default]
    UnixSocket,
    /// Plain TCP on a free port of 127.0.0.1 (`--insecure-tcp`): any local user can connect,
    /// and only the link secret keeps them out.
    InsecureTcp,
}

/// The two bridges of a run of two hosts (`etic run --hosts`): `etic-bridge run` on each host's
/// domain, the plant's listening on the run's endpoint and the control host's connecting to it,
/// both given the run's link secret (a file of the run's directory, mode 0600: by path, never
/// on a command line that `ps` shows).
pub(super) struct BridgeLaunch {
    pub(super) path: PathBuf,
    pub(super) endpoint: String,
    pub(super) link: BridgeLink,
    pub(super) secret_file: PathBuf,
    /// The run's spec and id (not the roles' `--json` and `--histograms`: the roles write
    /// their histograms; the network's hops are in the report).
    pub(super) run_flags: Vec<String>,
}

/// The bridges' Unix socket in the run's directory.
pub const BRIDGE_SOCKET: &str = "bridge.sock";

/// A socket's path holds 107 bytes (`sun_path`, NUL-terminated).
pub fn refuse_a_socket_path_too_long(socket: &Path) -> Result<(), LaunchError> {
    if socket.as_os_str().len() > 107 {
        return Err(LaunchError::SocketPath {
            path: socket.display().to_string(),
        });
    }
    Ok(())
}

impl BridgeLaunch {
    pub(super) fn prepare(
        run_flags: &[String],
        run_dir: &crate::run_dir::RunDir,
        link: BridgeLink,
    ) -> Result<Self, LaunchError> {
        let path = find_binary(BRIDGE_BINARY).map_err(|e| match e {
            LaunchError::MissingBinary { next_to, .. } => LaunchError::MissingBridge { next_to },
            other => other,
        })?;
        let endpoint = match link {
            BridgeLink::UnixSocket => {
                let socket = run_dir.path().join(BRIDGE_SOCKET);
                refuse_a_socket_path_too_long(&socket)?;
                format!("unixsock-stream/{}", socket.display())
            }
            BridgeLink::InsecureTcp => {
                let port = free_loopback_port().map_err(LaunchError::NoPort)?;
                format!("tcp/127.0.0.1:{port}")
            }
        };
        let secret_file = run_dir.create_link_secret().map_err(LaunchError::Secret)?;
        Ok(Self {
            path,
            endpoint,
            link,
            secret_file,
            run_flags: run_flags.to_vec(),
        })
    }

    /// `etic-bridge run` for the bridge on `side`.
    pub(super) fn args(&self, side: HostSide) -> Vec<String> {
        let link = match side {
            HostSide::Plant => "--listen",
            HostSide::Control => "--connect",
        };
        let mut args: Vec<String> = [
            "run",
            "--side",
            side.as_str(),
            "--host",
            side.as_str(),
            link,
            &self.endpoint,
            "--secret-file",
            &self.secret_file.display().to_string(),
            "--json",
        ]
        .iter()
        .map(|a| a.to_string())
        .collect();
        if self.link == BridgeLink::InsecureTcp {
            args.push("--insecure-tcp".into());
        }
        args.push("--".into());
        args.extend(self.run_flags.iter().cloned());
        args
    }
}

/// A TCP port of 127.0.0.1 free a moment ago: the kernel's pick for a socket bound to port 0,
/// closed again for the plant's bridge to listen on. Another process may take it in between;
/// the bridge then fails to listen and the run ends naming it.
fn free_loopback_port() -> std::io::Result<u16> {
    let socket = std::net::TcpListener::bind(("127.0.0.1", 0))?;
    Ok(socket.local_addr()?.port())
}

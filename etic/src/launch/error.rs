//! Why the launcher could not run the loop, and the exit code each reason gets.

/// Why the launcher could not run the loop.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// A binary `etic` launches is neither next to it nor on `PATH`.
    #[error(
        "cannot find the {role} binary: not in {next_to} (beside etic) nor on PATH ({path_var}); \
         install every etic binary (see the README's install command) or build them with \
         `cargo build --release --workspace`"
    )]
    MissingBinary {
        /// The binary.
        role: &'static str,
        /// The directory of the running `etic`.
        next_to: String,
        /// The `PATH` searched.
        path_var: String,
    },
    /// A child could not be started.
    #[error("cannot start the {role} process: {source}")]
    Spawn {
        /// The role.
        role: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// `etic run --hosts` without the bridge built.
    #[error(
        "--hosts needs the etic-bridge binary, which is not in {next_to} (beside etic) nor on \
         PATH; build it with `cargo build --release --manifest-path bridge/Cargo.toml \
         --target-dir target` (it stays out of the workspace's build for Zenoh's size)"
    )]
    MissingBridge {
        /// The directory of the running `etic`.
        next_to: String,
    },
    /// No port of 127.0.0.1 for the bridges to meet on.
    #[error("cannot find a free TCP port on 127.0.0.1 for the bridges: {0}")]
    NoPort(std::io::Error),
    /// The bridges' link secret could not be made.
    #[error("cannot make the bridges' link secret: {0}")]
    Secret(etic_common::secret::SecretError),
    /// The run directory's path is too long for the bridges' Unix socket.
    #[error(
        "the bridges' socket {path} is longer than a Unix socket's 107 bytes: set TMPDIR to a \
         shorter directory, or give --insecure-tcp"
    )]
    SocketPath {
        /// The socket's path.
        path: String,
    },
    /// The run's directory could not be made, or the run id is taken.
    #[error(transparent)]
    RunDir(#[from] crate::run_dir::RunDirError),
    /// The recording could not be started.
    #[error(transparent)]
    Record(#[from] etic_record::RecordError),
    /// A file of the run's directory could not be written.
    #[error("cannot write {path}: {source}")]
    JournalDir {
        /// The directory.
        path: String,
        /// The OS error.
        source: std::io::Error,
    },
}

impl LaunchError {
    /// The exit code: 2 for what the user can fix by what they typed, 3 otherwise.
    pub fn exit_code(&self) -> u8 {
        match self {
            Self::RunDir(e) if e.is_bad_input() => 2,
            Self::Record(e) if e.is_bad_input() => 2,
            Self::MissingBridge { .. } | Self::SocketPath { .. } => 2,
            _ => 3,
        }
    }
}

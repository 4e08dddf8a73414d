//! Why a file could not be read as an etic recording: the one error of reading one back, shared
//! by the MCAP reader below and the recording's reader above it.

use crate::format::{FORMAT_VERSION, MAX_RECORDING_BYTES};

/// Why a file could not be read as an etic recording. Every one is the user's to fix (exit 2).
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The path is not a regular file (a device never ends, a FIFO blocks).
    #[error("{path}: not a regular file (it is a {kind}); expected a recording made by etic run --record")]
    NotRegular {
        /// The path.
        path: String,
        /// What it is.
        kind: &'static str,
    },
    /// The file is not MCAP.
    #[error("{path}: not an MCAP file (it does not start with MCAP's magic bytes); expected a recording made by etic run --record")]
    NotMcap {
        /// The file.
        path: String,
    },
    /// The file is larger than a recording etic reads.
    #[error(
        "{path}: {what} than the {} bytes (4 GiB) etic reads of a recording (it holds what it \
         reads in memory to replay it)",
        MAX_RECORDING_BYTES
    )]
    TooLarge {
        /// The file.
        path: String,
        /// What is too large.
        what: String,
    },
    /// The file stops before its footer.
    #[error(
        "{path}: truncated: it ends after {bytes} bytes without MCAP's footer (a killed run's \
         .partial file, or a copy cut short); a replay needs a whole recording"
    )]
    Truncated {
        /// The file.
        path: String,
        /// Its length.
        bytes: u64,
    },
    /// The file's records do not parse.
    #[error("{path}: not a readable MCAP file: {detail}")]
    Corrupt {
        /// The file.
        path: String,
        /// The parser's message.
        detail: String,
    },
    /// An MCAP file, but not one etic recorded.
    #[error("{path}: an MCAP file but not an etic recording (no `etic` metadata or no run.toml attachment)")]
    NotEtic {
        /// The file.
        path: String,
    },
    /// An etic recording of another format version.
    #[error("{path}: recorded in etic's recording format {found}, this etic reads format {FORMAT_VERSION}; replay it with the etic that recorded it")]
    OtherVersion {
        /// The file.
        path: String,
        /// Its format version.
        found: String,
    },
    /// A message that is not what its channel carries.
    #[error("{path}: message {index} on {topic} is not a valid {topic} message: {detail}")]
    BadMessage {
        /// The file.
        path: String,
        /// The topic.
        topic: String,
        /// Its number on the topic, from 0.
        index: u64,
        /// What is wrong.
        detail: String,
    },
}

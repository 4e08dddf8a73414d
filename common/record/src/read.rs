//! A recording read back: the run's spec and report from the attachments, every message of the
//! loop's channels and the run's records, each checked against what this version of etic writes.

use crate::json::{
    ImpulseJson, SnapshotJson, StateJson, EVENT_TOPIC, FAULT_TOPIC, IMPULSE_TOPIC,
    PROCESS_FAULT_TOPIC, SNAPSHOT_TOPIC, STATE_TOPIC,
};
use crate::mcap_file::{read_records, McapRecord};
use crate::recording::FORMAT_VERSION;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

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
        crate::mcap_file::MAX_RECORDING_BYTES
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

/// What a recording holds.
#[derive(Debug, Clone, Default)]
pub struct RecordedRun {
    /// The `etic` metadata: format, version, run id, summary.
    pub metadata: BTreeMap<String, String>,
    /// The run's spec as the launcher handed it to the roles (TOML).
    pub spec_toml: String,
    /// The run's report, when the run ended (a killed launcher's file has none).
    pub report: Option<serde_json::Value>,
    /// Every state sample, in the order recorded.
    pub states: Vec<StateJson>,
    /// Every snapshot, in the order recorded.
    pub snapshots: Vec<SnapshotJson>,
    /// Every impulse and announcement, in the order recorded.
    pub impulses: Vec<ImpulseJson>,
    /// The run's events as its report has them.
    pub events: Vec<serde_json::Value>,
    /// The message faults and process faults.
    pub faults: Vec<serde_json::Value>,
}

impl RecordedRun {
    /// Reads the recording at `path`, record by record (see [`crate::mcap_file`]): never more
    /// than one record of the file in memory beside what is kept of it.
    pub fn read(path: &Path) -> Result<Self, ReadError> {
        let name = path.display().to_string();
        let mut run = RecordedRun::default();
        let mut topics: HashMap<u16, String> = HashMap::new();
        let mut counts: HashMap<String, u64> = HashMap::new();
        read_records(path, &mut |record| {
            match record {
                McapRecord::Channel { id, topic } => {
                    topics.insert(id, topic.to_string());
                }
                McapRecord::Message { channel_id, data } => {
                    let topic = topics.get(&channel_id).cloned().unwrap_or_default();
                    let index = counts.entry(topic.clone()).or_default();
                    run.take(&name, &topic, *index, data)?;
                    *index += 1;
                }
                McapRecord::Metadata {
                    name: "etic",
                    entries,
                } => run.metadata = entries,
                McapRecord::Attachment { name, data } => match name {
                    "run.toml" => run.spec_toml = String::from_utf8_lossy(data).into_owned(),
                    "report.json" => run.report = serde_json::from_slice(data).ok(),
                    _ => {}
                },
                McapRecord::Metadata { .. } => {}
            }
            Ok(())
        })?;
        let Some(format) = run.metadata.get("format") else {
            return Err(ReadError::NotEtic { path: name });
        };
        if format != FORMAT_VERSION {
            return Err(ReadError::OtherVersion {
                path: name,
                found: format.clone(),
            });
        }
        if run.spec_toml.is_empty() {
            return Err(ReadError::NotEtic { path: name });
        }
        Ok(run)
    }

    /// Files message `data` of `topic` (its `index`-th) where it belongs.
    fn take(&mut self, name: &str, topic: &str, index: u64, data: &[u8]) -> Result<(), ReadError> {
        let bad = |e: serde_json::Error| ReadError::BadMessage {
            path: name.into(),
            topic: topic.into(),
            index,
            detail: e.to_string(),
        };
        match topic {
            STATE_TOPIC => self.states.push(serde_json::from_slice(data).map_err(bad)?),
            SNAPSHOT_TOPIC => self
                .snapshots
                .push(serde_json::from_slice(data).map_err(bad)?),
            IMPULSE_TOPIC => self
                .impulses
                .push(serde_json::from_slice(data).map_err(bad)?),
            EVENT_TOPIC => self.events.push(serde_json::from_slice(data).map_err(bad)?),
            FAULT_TOPIC | PROCESS_FAULT_TOPIC => {
                self.faults.push(serde_json::from_slice(data).map_err(bad)?)
            }
            _ => {}
        }
        Ok(())
    }
}

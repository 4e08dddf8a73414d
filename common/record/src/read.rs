//! A recording read back: the run's spec and report from the attachments, every message of the
//! loop's channels and the run's records, each checked against what this version of etic writes.

use crate::format::FORMAT_VERSION;
use crate::json::{
    ImpulseJson, SnapshotJson, StateJson, EVENT_TOPIC, FAULT_TOPIC, IMPULSE_TOPIC,
    PROCESS_FAULT_TOPIC, SNAPSHOT_TOPIC, STATE_TOPIC,
};
use crate::mcap_file::{read_records, McapRecord};
pub use crate::read_error::ReadError;
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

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

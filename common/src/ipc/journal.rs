//! A role's journal: one JSON line per event that matters for accounting (the run's clock, each
//! event, each impulse fired and applied), written straight to the kernel so that it survives a
//! SIGKILL. A restarted process reads its journal back to resume where its killed life stopped,
//! and the launcher reads the plant's to learn the run's clock.

use serde::{Deserialize, Serialize};
use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// One impulse as the plant applied it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AppliedImpulse {
    /// Event number.
    pub k: u64,
    /// The event time `t_k`.
    pub t_event: f64,
    /// Model time the plant applied it.
    pub t_apply: f64,
    /// The realised delay `t_apply - t_k`.
    pub real_delay: f64,
    /// `V` just before the jump.
    pub norm_before: f64,
    /// `V` just after.
    pub norm_after: f64,
    /// Which actuator replica's impulse it was (0 without replicas).
    #[serde(default)]
    pub replica: u32,
    /// With replicas: how long after it the other replica's copy arrived [model s] (`None` until
    /// one does, and without replicas).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub other_trailed_by: Option<f64>,
}

/// One event as the trigger saw it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DetectedEvent {
    /// Event number.
    pub k: u64,
    /// The event time `t_k`.
    pub t_event: f64,
    /// `V(x(t_k))`.
    pub norm_at_event: f64,
    /// Model time when the trigger published the snapshot.
    pub t_published: f64,
    /// The plant replica whose sample revealed it (0 without plant replicas).
    #[serde(default)]
    pub plant_replica: u32,
}

/// One line of a journal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum JournalRecord {
    /// The plant fixed the run's clock: model time 0 is wall `epoch_ns` on CLOCK_MONOTONIC.
    Start {
        /// Wall nanoseconds of model time 0.
        epoch_ns: u64,
        /// Model seconds per wall second.
        speed: f64,
    },
    /// The plant applied an impulse; with the state after it and the plant's running figures, a
    /// restarted plant can integrate on from here (between impulses the flow is deterministic).
    Applied {
        /// The impulse.
        impulse: AppliedImpulse,
        /// The state just after the jump.
        x_after: Vec<f64>,
        /// The next sample's sequence number.
        next_seq: u64,
        /// Running `max V/line` and where.
        envelope_ratio: f64,
        /// Where the envelope ratio peaked.
        envelope_t: f64,
        /// Running peaks of `V` per half of the horizon.
        half_peaks: [f64; 2],
        /// Samples published so far.
        samples: u64,
    },
    /// The trigger published a snapshot.
    Event {
        /// The event.
        event: DetectedEvent,
    },
    /// The trigger gave up on an impulse.
    Missed {
        /// Impulses given up on so far.
        total: u64,
    },
    /// The actuator sent impulse `k`.
    Fired {
        /// Event number.
        k: u64,
    },
    /// A restarted process resumed at model time `t`.
    Resumed {
        /// Model time of the first message of the new life.
        t: f64,
    },
}

/// Why a journal could not be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum JournalError {
    /// The file could not be opened, read or written.
    #[error("journal {path}: {detail}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        detail: String,
    },
    /// `--resume` but the journal has nothing to resume from.
    #[error("cannot resume: journal {path} {detail}")]
    NothingToResume {
        /// The file.
        path: String,
        /// What is missing.
        detail: &'static str,
    },
}

/// Where a process keeps its journal, and whether it resumes from it.
#[derive(Debug, Clone, PartialEq)]
pub struct JournalTarget {
    /// The file.
    pub path: PathBuf,
    /// Read the earlier lives' records and go on from them, instead of starting afresh.
    pub resume: bool,
}

/// The file name of process `process`'s journal (`trigger.jsonl`, `trigger.1.jsonl`): what the
/// launcher names it, and where a restarted replica finds its peers' journals.
pub fn journal_file_name(process: &str) -> String {
    format!("{process}.jsonl")
}

impl JournalTarget {
    /// The journal of `process` beside this one.
    pub fn sibling(&self, process: &str) -> PathBuf {
        self.path.with_file_name(journal_file_name(process))
    }
}

/// An open journal (or none: a process run by hand without `--journal` keeps no journal).
#[derive(Debug, Default)]
pub struct Journal {
    file: Option<(File, String)>,
}

fn io_error(path: &Path, e: std::io::Error) -> JournalError {
    JournalError::Io {
        path: path.display().to_string(),
        detail: e.to_string(),
    }
}

impl Journal {
    /// Opens `target` (if any) and returns the records of earlier lives when it resumes; a fresh
    /// start empties the file.
    pub fn open(
        target: Option<&JournalTarget>,
    ) -> Result<(Self, Vec<JournalRecord>), JournalError> {
        let Some(target) = target else {
            return Ok((Self::default(), Vec::new()));
        };
        let earlier = if target.resume {
            read_journal(&target.path)?
        } else {
            Vec::new()
        };
        // Only its owner reads a journal; it lives in the launcher's private run directory, and
        // refusing a symlink there too keeps a journal from ever being written through one.
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .mode(0o600)
            .custom_flags(libc::O_NOFOLLOW)
            .open(&target.path)
            .map_err(|e| io_error(&target.path, e))?;
        if !target.resume {
            file.set_len(0).map_err(|e| io_error(&target.path, e))?;
        } else if !ends_with_newline(&target.path) {
            // End the torn line, so the next record starts a line of its own.
            (&file)
                .write_all(b"\n")
                .map_err(|e| io_error(&target.path, e))?;
        }
        Ok((
            Self {
                file: Some((file, target.path.display().to_string())),
            },
            earlier,
        ))
    }

    /// Appends one record with a single `write`, so a kill never leaves half a line behind a
    /// whole one.
    pub fn append(&mut self, record: &JournalRecord) -> Result<(), JournalError> {
        let Some((file, path)) = &mut self.file else {
            return Ok(());
        };
        let mut line = serde_json::to_string(record).unwrap_or_default();
        line.push('\n');
        file.write_all(line.as_bytes())
            .map_err(|e| JournalError::Io {
                path: path.clone(),
                detail: e.to_string(),
            })
    }
}

fn ends_with_newline(path: &Path) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    let Ok(mut f) = File::open(path) else {
        return true;
    };
    let Ok(len) = f.seek(SeekFrom::End(0)) else {
        return true;
    };
    if len == 0 {
        return true;
    }
    let mut last = [0u8; 1];
    f.seek(SeekFrom::End(-1)).is_ok() && f.read_exact(&mut last).is_ok() && last[0] == b'\n'
}

/// Every whole record of the journal at `path`; a torn last line (the writer was killed inside
/// its write) is skipped.
pub fn read_journal(path: &Path) -> Result<Vec<JournalRecord>, JournalError> {
    let file = match File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_error(path, e)),
    };
    let mut records = Vec::new();
    for line in BufReader::new(file).lines() {
        let line = line.map_err(|e| io_error(path, e))?;
        if let Ok(r) = serde_json::from_str(&line) {
            records.push(r);
        }
    }
    Ok(records)
}

/// Follows a journal as it grows: each call returns the records appended since the last one.
/// Once the journal exists it is kept open, so that what it holds can still be read after its
/// directory is removed (the launcher's, at the run's end, before a watcher's last look): every
/// life of a role appends to the same file.
#[derive(Debug)]
pub struct JournalTail {
    path: PathBuf,
    file: Option<File>,
    offset: u64,
    partial: String,
}

impl JournalTail {
    /// Follows the journal at `path` from its start (it need not exist yet).
    pub fn new(path: PathBuf) -> Self {
        Self {
            path,
            file: None,
            offset: 0,
            partial: String::new(),
        }
    }

    /// Whether the journal has been found (a process that keeps none never makes it).
    pub fn found(&self) -> bool {
        self.file.is_some()
    }

    /// The whole records appended since the last call; a line still being written waits for the
    /// next call.
    pub fn poll(&mut self) -> Vec<JournalRecord> {
        use std::io::{Read, Seek, SeekFrom};
        if self.file.is_none() {
            self.file = File::open(&self.path).ok();
        }
        let Some(file) = self.file.as_mut() else {
            return Vec::new();
        };
        // A file shorter than what was read is a fresh start of the same journal.
        if file.metadata().is_ok_and(|m| m.len() < self.offset) {
            self.offset = 0;
            self.partial.clear();
        }
        if file.seek(SeekFrom::Start(self.offset)).is_err() {
            return Vec::new();
        }
        let mut fresh = String::new();
        let Ok(read) = file.read_to_string(&mut fresh) else {
            return Vec::new();
        };
        self.offset += read as u64;
        self.partial.push_str(&fresh);
        let Some(end) = self.partial.rfind('\n') else {
            return Vec::new();
        };
        let complete: String = self.partial.drain(..=end).collect();
        complete
            .lines()
            .filter_map(|l| serde_json::from_str(l).ok())
            .collect()
    }
}

/// The run's clock from the plant's journal, once the plant has fixed it.
pub fn journal_clock(records: &[JournalRecord]) -> Option<(u64, f64)> {
    records.iter().find_map(|r| match r {
        JournalRecord::Start { epoch_ns, speed } => Some((*epoch_ns, *speed)),
        _ => None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A journal in a private directory of its own, removed with the returned guard.
    fn target(name: &str, resume: bool) -> (tempfile::TempDir, JournalTarget) {
        let dir = tempfile::Builder::new()
            .prefix("etic-journal-")
            .tempdir()
            .unwrap();
        let path = dir.path().join(format!("{name}.jsonl"));
        (dir, JournalTarget { path, resume })
    }

    #[test]
    fn a_resumed_journal_returns_the_earlier_records_and_appends() {
        let (_dir, t) = target("resume", false);
        let (mut j, earlier) = Journal::open(Some(&t)).unwrap();
        assert!(earlier.is_empty());
        j.append(&JournalRecord::Start {
            epoch_ns: 42,
            speed: 2.0,
        })
        .unwrap();
        j.append(&JournalRecord::Fired { k: 1 }).unwrap();
        drop(j);
        // A kill inside a write leaves a torn line: it is skipped.
        std::fs::OpenOptions::new()
            .append(true)
            .open(&t.path)
            .unwrap()
            .write_all(b"{\"kind\":\"fir")
            .unwrap();
        let resumed = JournalTarget {
            resume: true,
            ..t.clone()
        };
        let (mut j, earlier) = Journal::open(Some(&resumed)).unwrap();
        assert_eq!(earlier.len(), 2);
        assert_eq!(journal_clock(&earlier), Some((42, 2.0)));
        j.append(&JournalRecord::Resumed { t: 1.5 }).unwrap();
        drop(j);
        let all = read_journal(&t.path).unwrap();
        assert_eq!(all.last(), Some(&JournalRecord::Resumed { t: 1.5 }));
        // A fresh start empties it.
        let (_j, earlier) = Journal::open(Some(&t)).unwrap();
        assert!(earlier.is_empty());
        assert!(read_journal(&t.path).unwrap().is_empty());
        std::fs::remove_file(&t.path).unwrap();
    }

    #[test]
    fn a_tail_returns_each_record_once_and_waits_for_whole_lines() {
        let (_dir, t) = target("tail", false);
        let (mut j, _) = Journal::open(Some(&t)).unwrap();
        let mut tail = JournalTail::new(t.path.clone());
        assert!(tail.poll().is_empty());
        j.append(&JournalRecord::Fired { k: 1 }).unwrap();
        j.append(&JournalRecord::Fired { k: 2 }).unwrap();
        assert_eq!(tail.poll().len(), 2);
        assert!(tail.poll().is_empty());
        std::fs::OpenOptions::new()
            .append(true)
            .open(&t.path)
            .unwrap()
            .write_all(b"{\"kind\":\"fired\",")
            .unwrap();
        assert!(tail.poll().is_empty(), "half a line is not a record yet");
        std::fs::OpenOptions::new()
            .append(true)
            .open(&t.path)
            .unwrap()
            .write_all(b"\"k\":3}\n")
            .unwrap();
        assert_eq!(tail.poll(), vec![JournalRecord::Fired { k: 3 }]);
        std::fs::remove_file(&t.path).unwrap();
    }

    #[test]
    fn a_journal_is_private_to_its_owner_and_never_written_through_a_symlink() {
        use std::os::unix::fs::PermissionsExt;
        let (dir, t) = target("private", false);
        drop(Journal::open(Some(&t)).unwrap());
        let mode = std::fs::metadata(&t.path).unwrap().permissions().mode();
        assert_eq!(mode & 0o777, 0o600);
        let precious = dir.path().join("precious");
        std::fs::write(&precious, "precious").unwrap();
        let link = dir.path().join("link.jsonl");
        std::os::unix::fs::symlink(&precious, &link).unwrap();
        for resume in [false, true] {
            let err = Journal::open(Some(&JournalTarget {
                path: link.clone(),
                resume,
            }))
            .unwrap_err();
            assert!(err.to_string().contains("link.jsonl"), "{err}");
        }
        assert_eq!(std::fs::read_to_string(&precious).unwrap(), "precious");
    }

    #[test]
    fn no_target_keeps_no_journal() {
        let (mut j, earlier) = Journal::open(None).unwrap();
        assert!(earlier.is_empty());
        j.append(&JournalRecord::Fired { k: 1 }).unwrap();
    }
}

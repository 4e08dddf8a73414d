//! A run being recorded: taps on the loop's three channels, drained by a thread that does nothing
//! else into a bounded queue, and a writer thread that turns each message into JSON and writes it
//! to the MCAP file, closing a chunk at least every [`CHUNK_PERIOD`] so a killed run leaves a file
//! that reads up to its last chunk.
//!
//! The loop never waits for the recorder: its senders drop what a full tap cannot take (counted in
//! the roles' reports as `observer_drops`), and the tap thread drops what a full queue cannot take
//! (counted here). The file is written under a temporary name of its own beside the target
//! (`FILE.XXXXXX.partial`, created exclusively) and renamed into place when the run ends, so a
//! finished recording is never half-written and a killed one is found next to where it would be.

use crate::json::{
    schema_of, ImpulseJson, SnapshotJson, StateJson, IMPULSE_TOPIC, SNAPSHOT_TOPIC, STATE_TOPIC,
};
use etic_common::ipc::clock::monotonic_ns;
use etic_common::ipc::ports::{
    create_node, ConnectError, LoopService, TransferError, IMPULSE_QOS, SNAPSHOT_QOS, STATE_QOS,
};
use etic_common::ipc::run::{RunContext, IMPULSE_CHANNEL, SNAPSHOT_CHANNEL, STATE_CHANNEL};
use etic_common::ipc::tap::Tap;
use etic_common::ipc::wire::{ControllerSnapshot, Impulse, StateSample};
use serde::Serialize;
use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

pub use crate::format::FORMAT_VERSION;

/// The longest a message waits in the writer before its chunk is closed and on disk.
pub const CHUNK_PERIOD: Duration = Duration::from_millis(250);

/// The tap thread drains the taps when a quarter of a state tap's queue has filled at the plant's
/// pace (one sample per sample interval of model time: at 100x and 5 ms, 256 samples last 13 ms),
/// but at least this often...
const LONGEST_DRAIN_PERIOD: Duration = Duration::from_millis(20);
/// ... and at most this often: each wake-up of the tap thread is a CPU taken for a moment from a
/// role on two cores.
const SHORTEST_DRAIN_PERIOD: Duration = Duration::from_millis(1);

/// How often an observer of run `ctx` drains its taps (the recorder's tap thread, a watcher).
pub fn drain_period(ctx: &RunContext) -> Duration {
    let fill_wall_s =
        STATE_QOS.buffer as f64 * ctx.settings.sample_interval / ctx.settings.speed.max(1e-9);
    Duration::from_secs_f64(fill_wall_s / 4.0).clamp(SHORTEST_DRAIN_PERIOD, LONGEST_DRAIN_PERIOD)
}

/// Messages between the tap thread and the writer, at most.
const QUEUE_LENGTH: usize = 1 << 15;

/// Why a recording could not be made.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file asked for is not one a recording can be.
    #[error("--record {path}: {reason}")]
    BadPath {
        /// The file asked for.
        path: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The file could not be created where asked.
    #[error("cannot record to {path}: {source}")]
    Create {
        /// The file asked for.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// Writing the file failed.
    #[error("writing the recording {path} failed: {source}")]
    Write {
        /// The file.
        path: String,
        /// The MCAP writer's error.
        #[source]
        source: mcap::McapError,
    },
    /// The recorder could not join the loop's channels.
    #[error("the recorder could not join the run: {0}")]
    Join(#[source] ConnectError),
    /// The recorder failed to read a channel.
    #[error("the recorder failed: {0}")]
    Tap(#[source] TransferError),
    /// One of the recorder's threads ended without its result.
    #[error("the recorder's {0} thread panicked")]
    Thread(&'static str),
    /// A thread of the recorder could not be started.
    #[error("cannot start the recorder's threads: {0}")]
    Spawn(#[source] std::io::Error),
    /// The finished file could not be put on disk.
    #[error("finishing the recording {path} failed: {source}")]
    Finish {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The finished file could not be renamed into place: it is kept under its partial name.
    #[error(
        "the recording is complete in {partial} but could not be renamed to {path}: {source}; \
         it is kept there"
    )]
    Rename {
        /// Where the finished recording is.
        partial: String,
        /// Where it was to go.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The disk the recording is written to is full.
    #[error(
        "the disk holding {dir} is full ({source}): the recording stopped there; what it holds \
         up to its last whole chunk is kept in {partial}"
    )]
    DiskFull {
        /// The directory of the recording.
        dir: String,
        /// The partial file kept.
        partial: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The recording failed while the run went on (what `stop` found).
    #[error("the recording failed during the run: {0}")]
    Failed(String),
}

impl RecordError {
    /// Whether the user can fix it by what they typed (exit 2), rather than the machine (3).
    pub fn is_bad_input(&self) -> bool {
        matches!(self, Self::BadPath { .. } | Self::Create { .. })
    }
}

/// What a recording holds, for the run's report.
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct RecordingCounts {
    /// The file.
    pub file: String,
    /// Messages written per topic.
    pub messages: BTreeMap<String, u64>,
    /// Messages the tap thread took but the writer's queue had no room for.
    pub queue_drops: u64,
    /// Messages the loop's senders dropped for a full observer (the roles' `observer_drops`,
    /// filled in by whoever merges their reports): the recorder's taps, and those of any watcher
    /// attached at the time.
    pub tap_drops: u64,
    /// Gaps in the plant's sample numbers the recorder saw: samples its tap missed (or that a
    /// state fault dropped before they were sent).
    #[serde(default)]
    pub samples_missing: u64,
    /// Why the recording stopped before the run's end, if it did: `file` is then the partial
    /// file kept, and `messages` what it holds up to its last whole chunk (read back from it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failure: Option<String>,
}

/// The name of the status file a recording keeps in the run directory while it runs.
pub const STATUS_FILE: &str = "recording.json";

/// What a recording has done so far, written to its status file at every chunk (what
/// `etic watch` shows of the recorder).
#[derive(Debug, Clone, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct RecorderStatus {
    /// Messages written.
    pub messages: u64,
    /// Messages the writer's queue had no room for.
    pub queue_drops: u64,
    /// Gaps in the plant's sample numbers.
    pub samples_missing: u64,
}

// Messages travel by value: a box per message would put an allocation on the tap thread's path
// for every state sample, which is most of them anyway.
#[allow(clippy::large_enum_variant)]
enum Entry {
    State(StateSample),
    Snapshot(ControllerSnapshot),
    Impulse(Impulse),
}

/// The MCAP file and its channels, owned by the writer thread while the run lasts.
struct Sink {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    channels: HashMap<&'static str, u16>,
    sequence: u32,
    counts: BTreeMap<&'static str, u64>,
    /// CLOCK_REALTIME minus CLOCK_MONOTONIC: MCAP log times are wall time since 1970.
    realtime_offset_ns: i128,
    buffer: Vec<u8>,
    /// Where the status goes at every chunk (in the run's private directory), if anywhere.
    status: Option<PathBuf>,
    losses: Arc<Losses>,
}

/// What the tap thread lost, counted where the writer and the report read it.
#[derive(Debug, Default)]
struct Losses {
    queue_drops: AtomicU64,
    samples_missing: AtomicU64,
}

impl Sink {
    fn error(&self, source: mcap::McapError) -> RecordError {
        let partial = self.path.display().to_string();
        match source {
            mcap::McapError::Io(e)
                if matches!(e.raw_os_error(), Some(libc::ENOSPC | libc::EDQUOT)) =>
            {
                let dir = self.path.parent().unwrap_or(Path::new("."));
                RecordError::DiskFull {
                    dir: dir.display().to_string(),
                    partial,
                    source: e,
                }
            }
            source => RecordError::Write {
                path: partial,
                source,
            },
        }
    }

    fn channel(&mut self, topic: &'static str) -> Result<u16, RecordError> {
        if let Some(&id) = self.channels.get(topic) {
            return Ok(id);
        }
        let (name, schema) = schema_of(topic);
        let added = self
            .writer
            .add_schema(name, "jsonschema", schema.as_bytes())
            .and_then(|schema_id| {
                self.writer
                    .add_channel(schema_id, topic, "json", &BTreeMap::new())
            });
        let id = added.map_err(|e| self.error(e))?;
        self.channels.insert(topic, id);
        Ok(id)
    }

    /// Writes `message` on `topic`, logged at CLOCK_MONOTONIC `monotonic_ns`.
    fn write(
        &mut self,
        topic: &'static str,
        monotonic_ns: u64,
        message: &impl Serialize,
    ) -> Result<(), RecordError> {
        let channel_id = self.channel(topic)?;
        self.buffer.clear();
        serde_json::to_writer(&mut self.buffer, message)
            .map_err(|e| self.error(mcap::McapError::Io(std::io::Error::other(e))))?;
        let log_time = (monotonic_ns as i128 + self.realtime_offset_ns).max(0) as u64;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        let written = self.writer.write_to_known_channel(&header, &self.buffer);
        written.map_err(|e| self.error(e))?;
        *self.counts.entry(topic).or_default() += 1;
        Ok(())
    }

    fn write_entry(&mut self, entry: &Entry) -> Result<(), RecordError> {
        match entry {
            Entry::State(s) => self.write(STATE_TOPIC, s.send_ns, &StateJson::of(s)),
            Entry::Snapshot(s) => self.write(SNAPSHOT_TOPIC, s.send_ns, &SnapshotJson::of(s)),
            Entry::Impulse(i) => self.write(IMPULSE_TOPIC, i.send_ns, &ImpulseJson::of(i)),
        }
    }

    fn attach(&mut self, name: &str, media_type: &str, data: &[u8]) -> Result<(), RecordError> {
        let now = (monotonic_ns() as i128 + self.realtime_offset_ns).max(0) as u64;
        let attachment = mcap::Attachment {
            log_time: now,
            create_time: now,
            name: name.to_string(),
            media_type: media_type.to_string(),
            data: std::borrow::Cow::Borrowed(data),
        };
        let attached = self.writer.attach(&attachment);
        attached.map_err(|e| self.error(e))
    }

    /// Writes what the queue holds until the tap thread hangs up, closing a chunk every
    /// [`CHUNK_PERIOD`]; hands itself back with the error that stopped it, if one did (the
    /// partial file is still to be named and read back).
    fn drain(mut self, queue: Receiver<Entry>) -> (Self, Result<(), RecordError>) {
        let drained = self.write_queue(queue);
        (self, drained)
    }

    fn write_queue(&mut self, queue: Receiver<Entry>) -> Result<(), RecordError> {
        let mut chunk_closes = monotonic_ns() + CHUNK_PERIOD.as_nanos() as u64;
        loop {
            let wait = chunk_closes.saturating_sub(monotonic_ns());
            match queue.recv_timeout(Duration::from_nanos(wait)) {
                Ok(entry) => self.write_entry(&entry)?,
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Ok(()),
            }
            if monotonic_ns() >= chunk_closes {
                let flushed = self.writer.flush();
                flushed.map_err(|e| self.error(e))?;
                self.write_status();
                chunk_closes = monotonic_ns() + CHUNK_PERIOD.as_nanos() as u64;
            }
        }
    }

    /// The status file, replaced whole (a reader never sees half of it); a failure to write it
    /// costs the watcher its view of the recorder, not the recording.
    fn write_status(&self) {
        let Some(path) = &self.status else {
            return;
        };
        let status = RecorderStatus {
            messages: self.counts.values().sum(),
            queue_drops: self.losses.queue_drops.load(Ordering::Relaxed),
            samples_missing: self.losses.samples_missing.load(Ordering::Relaxed),
        };
        let next = path.with_extension("json.next");
        let written = serde_json::to_vec(&status)
            .map_err(std::io::Error::other)
            .and_then(|bytes| std::fs::write(&next, bytes))
            .and_then(|()| std::fs::rename(&next, path));
        let _ = written;
    }
}

/// A recording in progress.
pub struct Recording {
    path: PathBuf,
    partial: Option<tempfile::TempPath>,
    stop: Arc<AtomicBool>,
    losses: Arc<Losses>,
    taps: Option<JoinHandle<Result<(), RecordError>>>,
    writer: Option<JoinHandle<(Sink, Result<(), RecordError>)>>,
    /// The sink once the run's messages are all written (after [`Recording::stop`]).
    sink: Option<Sink>,
    /// What made the recording fail during the run, once `stop` found it.
    failure: Option<String>,
}

fn realtime_offset_ns() -> i128 {
    let mut now = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut now) };
    let realtime = now.tv_sec as i128 * 1_000_000_000 + now.tv_nsec as i128;
    realtime - monotonic_ns() as i128
}

/// Creates the partial file beside `path`, exclusively and of a random name.
fn create_partial(path: &Path) -> Result<(File, tempfile::TempPath), std::io::Error> {
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other("the path names no file"))?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if path.is_dir() {
        return Err(std::io::Error::other("it is a directory"));
    }
    let mut prefix = name.to_os_string();
    prefix.push(".");
    let file = tempfile::Builder::new()
        .prefix(&prefix)
        .suffix(".partial")
        .tempfile_in(dir)?;
    Ok(file.into_parts())
}

impl Recording {
    /// Creates the recording of run `ctx` at `path` (the run's spec, `spec_toml`, attached at once)
    /// and joins the loop's channels: a recording started before the roles sees every message.
    /// With `status`, what it has done is written there at every chunk (a file in a private
    /// directory: the run's).
    pub fn start<S: LoopService>(
        path: &Path,
        ctx: &RunContext,
        spec_toml: &str,
        status: Option<PathBuf>,
    ) -> Result<Self, RecordError> {
        let create_error = |source| RecordError::Create {
            path: path.display().to_string(),
            source,
        };
        if path.extension().and_then(|e| e.to_str()) != Some("mcap") {
            return Err(RecordError::BadPath {
                path: path.display().to_string(),
                reason: "expected a file name ending in .mcap",
            });
        }
        let (file, partial) = create_partial(path).map_err(create_error)?;
        let options = mcap::WriteOptions::new()
            .profile("")
            .library(concat!("etic ", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .chunk_size(Some(1 << 20))
            // Chunks are built in memory and written whole when closed: a seeking writer puts a
            // chunk's header in the file first with its length to come (u64::MAX), which a
            // reader of a killed run's file takes for a 16-EiB record instead of its end.
            .disable_seeking(true);
        let mut sink = Sink {
            path: partial.to_path_buf(),
            writer: options
                .create(BufWriter::new(file))
                .map_err(|source| RecordError::Write {
                    path: path.display().to_string(),
                    source,
                })?,
            channels: HashMap::new(),
            sequence: 0,
            counts: BTreeMap::new(),
            realtime_offset_ns: realtime_offset_ns(),
            buffer: Vec::with_capacity(2048),
            status,
            losses: Arc::new(Losses::default()),
        };
        let metadata = mcap::records::Metadata {
            name: "etic".to_string(),
            metadata: BTreeMap::from([
                ("format".to_string(), FORMAT_VERSION.to_string()),
                ("version".to_string(), env!("CARGO_PKG_VERSION").to_string()),
                ("run_id".to_string(), ctx.settings.run_id.to_string()),
                ("summary".to_string(), ctx.spec().summary()),
            ]),
        };
        let written = sink.writer.write_metadata(&metadata);
        written.map_err(|e| sink.error(e))?;
        sink.attach("run.toml", "application/toml", spec_toml.as_bytes())?;
        let (sender, queue) = sync_channel(QUEUE_LENGTH);
        let stop = Arc::new(AtomicBool::new(false));
        let losses = sink.losses.clone();
        let (joined, join_result) = sync_channel(1);
        let taps = {
            let (ctx, stop, losses) = (ctx.clone(), stop.clone(), losses.clone());
            std::thread::Builder::new()
                .name("recorder-taps".into())
                .spawn(move || run_taps::<S>(&ctx, &joined, &sender, &stop, &losses))
                .map_err(RecordError::Spawn)?
        };
        // Nodes are not shared across threads: the tap thread joins the channels itself, and
        // says whether it could before the run goes on.
        let joined = join_result
            .recv()
            .map_err(|_| RecordError::Thread("taps"))
            .and_then(|r| r);
        if let Err(e) = joined {
            let _ = taps.join();
            return Err(e);
        }
        let writer = std::thread::Builder::new()
            .name("recorder-writer".into())
            .spawn(move || {
                etic_common::ipc::clock::defer_this_thread();
                sink.drain(queue)
            });
        let writer = match writer {
            Ok(writer) => writer,
            Err(e) => {
                // The tap thread leaves the channels before the error goes up.
                stop.store(true, Ordering::Relaxed);
                let _ = taps.join();
                return Err(RecordError::Spawn(e));
            }
        };
        Ok(Self {
            path: path.to_path_buf(),
            partial: Some(partial),
            stop,
            losses,
            taps: Some(taps),
            writer: Some(writer),
            sink: None,
            failure: None,
        })
    }

    /// Takes the last messages, leaves the channels and waits for the writer: called once every
    /// process of the run has ended, before the run's shared memory is cleaned.
    pub fn stop(&mut self) -> Result<(), RecordError> {
        self.stop.store(true, Ordering::Relaxed);
        let taps = self.taps.take().map(|t| t.join());
        let writer = self.writer.take().map(|w| w.join());
        let stopped: Result<(), RecordError> = (|| {
            if let Some(writer) = writer {
                let (sink, drained) = writer.map_err(|_| RecordError::Thread("writer"))?;
                self.sink = Some(sink);
                drained?;
            }
            if let Some(taps) = taps {
                taps.map_err(|_| RecordError::Thread("taps"))??;
            }
            Ok(())
        })();
        if let Err(e) = &stopped {
            self.failure = Some(e.to_string());
        }
        stopped
    }

    /// Writes one of the run's records (an event, a fault) on `topic`, logged at CLOCK_MONOTONIC
    /// `monotonic_ns`; only after [`Recording::stop`].
    pub fn write_record(
        &mut self,
        topic: &'static str,
        monotonic_ns: u64,
        record: &impl Serialize,
    ) -> Result<(), RecordError> {
        match self.sink.as_mut() {
            Some(sink) if self.failure.is_none() => sink.write(topic, monotonic_ns, record),
            _ => Ok(()),
        }
    }

    /// What the recording holds so far (after [`Recording::stop`]: all its messages). Of one
    /// that failed, the partial file and what it holds, read back from it.
    pub fn counts(&self) -> RecordingCounts {
        let mut counts = RecordingCounts {
            file: self.path.display().to_string(),
            messages: self
                .sink
                .as_ref()
                .map(|s| s.counts.iter().map(|(t, n)| (t.to_string(), *n)).collect())
                .unwrap_or_default(),
            queue_drops: self.losses.queue_drops.load(Ordering::Relaxed),
            tap_drops: 0,
            samples_missing: self.losses.samples_missing.load(Ordering::Relaxed),
            failure: self.failure.clone(),
        };
        if let (Some(_), Some(partial)) = (&self.failure, &self.partial) {
            counts.file = partial.display().to_string();
            counts.messages = crate::mcap_file::messages_up_to_the_cut(partial).unwrap_or_default();
        }
        counts
    }

    /// Attaches the run's report, writes the file's summary and puts the file in place.
    pub fn finish(mut self, report_json: &[u8]) -> Result<PathBuf, RecordError> {
        self.stop()?;
        if let Some(failure) = self.failure.take() {
            return Err(RecordError::Failed(failure));
        }
        let Some(mut sink) = self.sink.take() else {
            return Err(RecordError::Failed("the writer ended".into()));
        };
        sink.attach("report.json", "application/json", report_json)?;
        let finished = sink.writer.finish();
        finished.map_err(|e| sink.error(e))?;
        let file = sink.writer.into_inner();
        let flushed = file
            .into_inner()
            .map_err(|e| e.into_error())
            .and_then(|f| f.sync_all());
        let finish_error = |source| RecordError::Finish {
            path: self.path.display().to_string(),
            source,
        };
        flushed.map_err(finish_error)?;
        if let Some(partial) = self.partial.take() {
            if let Err(e) = partial.persist(&self.path) {
                // The finished recording stays where it is, named, rather than going with the
                // temporary name's guard.
                let kept = e.path.keep().map_err(|k| finish_error(k.error))?;
                return Err(RecordError::Rename {
                    partial: kept.display().to_string(),
                    path: self.path.display().to_string(),
                    source: e.error,
                });
            }
        }
        Ok(self.path.clone())
    }

    /// Gives the recording up: the partial file is removed (a run refused before it started).
    pub fn abandon(mut self) {
        let _ = self.stop();
        self.sink = None;
        self.partial.take();
    }
}

impl Drop for Recording {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // A recording neither finished nor abandoned (the launcher's error path) keeps its partial
        // file: what was recorded up to there is worth more than a clean directory.
        if let Some(partial) = self.partial.take() {
            let _ = partial.keep();
        }
    }
}

/// The tap thread: joins the three channels, says so through `joined`, then drains them every
/// [`drain_period`] into `queue` until `stop` (and once more after it).
fn run_taps<S: LoopService>(
    ctx: &RunContext,
    joined: &SyncSender<Result<(), RecordError>>,
    queue: &SyncSender<Entry>,
    stop: &AtomicBool,
    losses: &Losses,
) -> Result<(), RecordError> {
    etic_common::ipc::clock::defer_this_thread();
    let period = drain_period(ctx);
    let opened = (|| {
        let node = create_node::<S>(ctx, "recorder")?;
        let states = Tap::<S, StateSample>::join(&node, ctx, STATE_CHANNEL, STATE_QOS)?;
        let snapshots =
            Tap::<S, ControllerSnapshot>::join(&node, ctx, SNAPSHOT_CHANNEL, SNAPSHOT_QOS)?;
        let impulses = Tap::<S, Impulse>::join(&node, ctx, IMPULSE_CHANNEL, IMPULSE_QOS)?;
        Ok::<_, ConnectError>((node, states, snapshots, impulses))
    })();
    let (_node, states, snapshots, impulses) = match opened {
        Ok(open) => {
            let _ = joined.send(Ok(()));
            open
        }
        Err(e) => {
            let _ = joined.send(Err(RecordError::Join(e)));
            return Ok(());
        }
    };
    let put = |entry: Entry| {
        if let Err(TrySendError::Full(_)) = queue.try_send(entry) {
            losses.queue_drops.fetch_add(1, Ordering::Relaxed);
        }
    };
    let mut next_seq: Option<u64> = None;
    loop {
        let last = stop.load(Ordering::Relaxed);
        states
            .drain(|s| {
                // The plant's numbers only: its shadow holds and skips some by design.
                if s.replica == 0 {
                    let missing = next_seq.map_or(0, |n| s.seq.saturating_sub(n));
                    losses.samples_missing.fetch_add(missing, Ordering::Relaxed);
                    next_seq = Some(s.seq + 1);
                }
                put(Entry::State(*s))
            })
            .map_err(RecordError::Tap)?;
        snapshots
            .drain(|s| put(Entry::Snapshot(*s)))
            .map_err(RecordError::Tap)?;
        impulses
            .drain(|i| put(Entry::Impulse(*i)))
            .map_err(RecordError::Tap)?;
        if last {
            return Ok(());
        }
        std::thread::sleep(period);
    }
}

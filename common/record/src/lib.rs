//! A run recorded as an MCAP file: every message of the loop's channels, taken by an observer the
//! loop never waits for, written in JSON with a JSON Schema per channel (Foxglove and PlotJuggler
//! open it with no plugin), the run's spec and report attached.

pub mod format;
pub mod json;
pub mod mcap_file;
pub mod read;
pub mod read_error;
pub mod recording;

pub use recording::{RecordError, Recording, RecordingCounts};

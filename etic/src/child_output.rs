//! A child's output as the launcher keeps it: each pipe read on a thread of its own at the rate
//! the child writes, only its last bytes kept (with a count of those dropped before them), and
//! the last line that may be the child's JSON report kept apart, so that a flood after the report
//! (a plant command's helper writing on the same pipe) cannot push it out.

use std::io::Read;
use std::sync::mpsc::{channel, Receiver};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How much of the end of each stream is kept: enough for the last lines of a process's errors,
/// never what a process writing without end (`yes`) would make it.
pub const TAIL_LIMIT: usize = 64 * 1024;

/// The longest line kept as a report candidate. A role's report lists every event of the run (a
/// few hundred bytes each), so it is far longer than the tail; a longer line is dropped whole.
pub const REPORT_LINE_LIMIT: usize = 64 * 1024 * 1024;

/// How long a child's pipes are read on after it exited: what it wrote is in the pipe by then,
/// and a process it left behind (a plant command's `helper &`) may hold the pipe open for ever.
const PIPE_GRACE: Duration = Duration::from_secs(1);

/// A pipe being read on a thread of its own: a report larger than the pipe buffer would
/// otherwise block the child before it exits, and a child writing without end fills no memory.
pub struct FollowedPipe {
    kept: Arc<Mutex<Kept>>,
    /// Disconnected when the reader has met the end of the pipe.
    closed: Receiver<()>,
}

/// What a pipe carried, as far as the launcher kept it.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CapturedOutput {
    /// Its last bytes (at most [`TAIL_LIMIT`]), as text.
    pub tail: String,
    /// How many bytes came before the tail and were dropped.
    pub dropped: u64,
    /// The last whole line that began with `{` (after blanks), if it was no longer than
    /// [`REPORT_LINE_LIMIT`].
    pub last_object_line: Option<String>,
}

impl CapturedOutput {
    /// The JSON document the child printed as its report: the whole output when it was kept
    /// whole, else its last line that began with `{` after blanks (a process may print other
    /// lines first).
    pub fn report<T: serde::de::DeserializeOwned>(&self) -> Option<T> {
        let whole = (self.dropped == 0)
            .then(|| serde_json::from_str(self.tail.trim()).ok())
            .flatten();
        whole.or_else(|| serde_json::from_str(self.last_object_line.as_deref()?).ok())
    }

    /// The tail, led by a line saying how much came before it when some was dropped.
    pub fn text_with_notice(&self) -> String {
        if self.dropped == 0 {
            return self.tail.clone();
        }
        format!(
            "({} earlier bytes dropped: etic keeps the last {} KiB of each stream)\n{}",
            self.dropped,
            TAIL_LIMIT / 1024,
            self.tail
        )
    }
}

impl FollowedPipe {
    /// Starts reading `pipe` on a thread of its own.
    pub fn start(mut pipe: impl Read + Send + 'static) -> Self {
        let kept = Arc::new(Mutex::new(Kept::default()));
        let into = Arc::clone(&kept);
        let (closing, closed) = channel::<()>();
        std::thread::spawn(move || {
            let _closing = closing;
            let mut chunk = vec![0u8; 64 * 1024];
            while let Ok(n) = pipe.read(&mut chunk) {
                if n == 0 {
                    break;
                }
                into.lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .take(&chunk[..n]);
            }
        });
        Self { kept, closed }
    }

    /// What was kept, once the pipe closed or, after the child exited, a second has passed (the
    /// reader is then left to whoever holds the pipe, not waited for).
    pub fn finish(self) -> CapturedOutput {
        let _ = self.closed.recv_timeout(PIPE_GRACE);
        let kept = self.kept.lock().unwrap_or_else(|p| p.into_inner());
        kept.captured()
    }
}

/// The reader's state: the tail, and the line being read when it may be a report.
#[derive(Default)]
struct Kept {
    /// The last bytes read, between [`TAIL_LIMIT`] and twice that once that many came, so that
    /// bytes are moved once per [`TAIL_LIMIT`] read, not once per read.
    tail: Vec<u8>,
    /// Bytes read in all.
    total: u64,
    /// The line being read, when it began with `{` (after blanks) and is not yet too long.
    line: Vec<u8>,
    /// Whether the line being read is a candidate (began with `{` (after blanks), not too long).
    candidate: bool,
    /// Whether the last byte read was inside a line (not its newline).
    mid_line: bool,
    last_object_line: Option<Vec<u8>>,
}

impl Kept {
    fn take(&mut self, bytes: &[u8]) {
        self.total += bytes.len() as u64;
        self.tail.extend_from_slice(bytes);
        if self.tail.len() > 2 * TAIL_LIMIT {
            let excess = self.tail.len() - TAIL_LIMIT;
            self.tail.drain(..excess);
        }
        for piece in bytes.split_inclusive(|&b| b == b'\n') {
            self.take_line_piece(piece);
        }
    }

    /// Follows the lines: a piece is a line's start, middle or end (with its newline).
    fn take_line_piece(&mut self, piece: &[u8]) {
        if !self.mid_line {
            // serde_json takes leading blanks, so may a report.
            self.candidate = piece.trim_ascii_start().first() == Some(&b'{');
            self.line.clear();
        }
        let ends = piece.last() == Some(&b'\n');
        self.mid_line = !ends;
        if !self.candidate {
            return;
        }
        if self.line.len() + piece.len() > REPORT_LINE_LIMIT {
            self.candidate = false;
            self.line = Vec::new();
            return;
        }
        self.line.extend_from_slice(piece);
        if ends {
            self.last_object_line = Some(std::mem::take(&mut self.line));
        }
    }

    fn captured(&self) -> CapturedOutput {
        let start = self.tail.len().saturating_sub(TAIL_LIMIT);
        let tail = &self.tail[start..];
        // A line still open when the pipe closed (a report without its newline) counts as whole.
        let last = match (self.candidate && self.mid_line, &self.last_object_line) {
            (true, _) => Some(&self.line),
            (false, last) => last.as_ref(),
        };
        CapturedOutput {
            tail: String::from_utf8_lossy(tail).into_owned(),
            dropped: self.total - tail.len() as u64,
            last_object_line: last.map(|l| String::from_utf8_lossy(l).trim_end().to_string()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kept_of(chunks: &[&[u8]]) -> CapturedOutput {
        let mut kept = Kept::default();
        for c in chunks {
            kept.take(c);
        }
        kept.captured()
    }

    #[test]
    fn a_flood_keeps_the_tail_and_the_report_before_it() {
        let flood = vec![b'y'; 1000]
            .into_iter()
            .chain([b'\n'])
            .collect::<Vec<_>>();
        let mut chunks: Vec<&[u8]> = vec![b"starting\n{\"a\":", b"1}\n"];
        chunks.extend(std::iter::repeat_n(flood.as_slice(), 1000));
        let out = kept_of(&chunks);
        assert_eq!(out.tail.len(), TAIL_LIMIT);
        assert_eq!(out.dropped, 9 + 5 + 3 + 1001 * 1000 - TAIL_LIMIT as u64);
        assert_eq!(out.last_object_line.as_deref(), Some("{\"a\":1}"));
        let report: serde_json::Value = out.report().unwrap();
        assert_eq!(report["a"], 1);
        assert!(out
            .text_with_notice()
            .starts_with(&format!("({} earlier bytes dropped", out.dropped)));
    }

    #[test]
    fn a_short_output_is_kept_whole_and_read_as_one_document() {
        let out = kept_of(&[b"{\n  \"a\": ", b"2\n}\n"]);
        assert_eq!(out.dropped, 0);
        assert_eq!(out.text_with_notice(), "{\n  \"a\": 2\n}\n");
        assert_eq!(out.report::<serde_json::Value>().unwrap()["a"], 2);
        // The last line that opens an object, even without its newline.
        let out = kept_of(&[b"noise\n{\"b\":3}\nmore noise\n  {\"c\"", b":4}"]);
        assert_eq!(out.report::<serde_json::Value>().unwrap()["c"], 4);
    }

    #[test]
    fn a_line_longer_than_a_report_may_be_is_dropped() {
        let mut kept = Kept::default();
        kept.take(b"{\"ok\":1}\n{");
        let block = vec![b'x'; 1024 * 1024];
        for _ in 0..=REPORT_LINE_LIMIT / block.len() {
            kept.take(&block);
        }
        kept.take(b"\n");
        assert!(kept.line.capacity() <= REPORT_LINE_LIMIT);
        assert_eq!(
            kept.captured().last_object_line.as_deref(),
            Some("{\"ok\":1}")
        );
    }

    #[test]
    fn a_pipe_is_read_to_its_end() {
        let out = FollowedPipe::start(std::io::Cursor::new(b"{\"d\":5}\n".to_vec())).finish();
        assert_eq!(out.report::<serde_json::Value>().unwrap()["d"], 5);
    }
}

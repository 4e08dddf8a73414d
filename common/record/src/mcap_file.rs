//! An MCAP file read record by record, each length checked against what holds it before a byte
//! of the record is looked at: the file's regular-ness and both magics first, then every record's
//! length against the bytes left in the file (or in its chunk), chunks decompressed (zstd, lz4:
//! what other writers produce by default) into exactly the size they declare, and the CRCs of
//! chunks, attachments and the data section checked.
//!
//! The mcap crate's readers trust a record's length: 2^64-1 overflows an addition inside its
//! linear reader (a panic), and its in-memory readers need the whole file in memory. This reader
//! streams the file, holds one record at a time (at most [`MAX_RECORD_BYTES`]), and parses only
//! the records a recording's reader needs, each field against the bytes that are there.

use crate::read_error::ReadError;
use std::collections::BTreeMap;
use std::io::{BufReader, Read, Seek};
use std::path::Path;

/// The 8 bytes an MCAP file starts and ends with.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// The largest record held in memory [bytes]: a chunk compressed or not, an attachment. etic
/// closes a chunk at 1 MiB and other writers at a few MiB; a length beyond this is a corrupt or
/// hostile file, refused before anything is allocated for it.
pub const MAX_RECORD_BYTES: u64 = 256 << 20;

pub use crate::format::MAX_RECORDING_BYTES;

/// The records a recording's reader uses; the rest (schemas, indexes, statistics, the summary)
/// are skipped.
#[derive(Debug)]
pub enum McapRecord<'a> {
    /// A channel: its id and topic.
    Channel {
        /// Its id.
        id: u16,
        /// Its topic.
        topic: &'a str,
    },
    /// A message on a channel.
    Message {
        /// The channel.
        channel_id: u16,
        /// Its payload.
        data: &'a [u8],
    },
    /// A metadata record.
    Metadata {
        /// Its name.
        name: &'a str,
        /// Its key-value pairs.
        entries: BTreeMap<String, String>,
    },
    /// An attachment.
    Attachment {
        /// Its name.
        name: &'a str,
        /// Its content.
        data: &'a [u8],
    },
}

mod opcode {
    pub const FOOTER: u8 = 0x02;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const ATTACHMENT: u8 = 0x09;
    pub const METADATA: u8 = 0x0C;
    pub const DATA_END: u8 = 0x0F;
}

/// An opcode and a little-endian u64 length start every record.
const RECORD_HEADER: u64 = 9;

/// Reads the MCAP file at `path`, handing each record of its data section to `visit` in order.
pub fn read_records(
    path: &Path,
    visit: &mut dyn FnMut(McapRecord<'_>) -> Result<(), ReadError>,
) -> Result<(), ReadError> {
    let name = path.display().to_string();
    let (mut file, len) = open_regular(path).map_err(|e| e.at(&name))?;
    check_magics(&file, len).map_err(|e| e.at(&name))?;
    if len > MAX_RECORDING_BYTES {
        return Err(Fault::TooLarge(format!("the file is {len} bytes, more")).at(&name));
    }
    file.seek(std::io::SeekFrom::Start(MAGIC.len() as u64))
        .map_err(|e| Fault::Io(e).at(&name))?;
    let mut walk = FileWalk::new(file, len - MAGIC.len() as u64, false);
    walk.run(visit).map_err(|e| e.at(&name))
}

/// The messages per topic of a file cut short (a recording's partial file: a killed run's, or
/// one whose disk filled), up to its last whole record: what a reader of it gets.
pub fn messages_up_to_the_cut(path: &Path) -> Result<BTreeMap<String, u64>, ReadError> {
    use std::os::unix::fs::FileExt as _;
    let name = path.display().to_string();
    let (mut file, len) = open_regular(path).map_err(|e| e.at(&name))?;
    let mut head = [0u8; 8];
    if file.read_exact_at(&mut head, 0).is_err() || &head != MAGIC {
        return Err(ReadError::NotMcap { path: name });
    }
    file.seek(std::io::SeekFrom::Start(MAGIC.len() as u64))
        .map_err(|e| Fault::Io(e).at(&name))?;
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut walk = FileWalk::new(file, len, true);
    walk.run(&mut |record| {
        match record {
            McapRecord::Channel { id, topic } => {
                topics.insert(id, topic.to_string());
            }
            McapRecord::Message { channel_id, .. } => {
                let topic = topics.get(&channel_id).cloned().unwrap_or_default();
                *counts.entry(topic).or_default() += 1;
            }
            _ => {}
        }
        Ok(())
    })
    .map_err(|e| e.at(&name))?;
    Ok(counts)
}

/// What is wrong with the file, before the reader names it.
#[derive(Debug)]
enum Fault {
    Io(std::io::Error),
    NotRegular(&'static str),
    NotMcap,
    Truncated(u64),
    Malformed(String),
    TooLarge(String),
    Visit(ReadError),
}

impl Fault {
    fn at(self, path: &str) -> ReadError {
        let path = path.to_string();
        match self {
            Fault::Io(source) => ReadError::Io { path, source },
            Fault::NotRegular(kind) => ReadError::NotRegular { path, kind },
            Fault::NotMcap => ReadError::NotMcap { path },
            Fault::Truncated(bytes) => ReadError::Truncated { path, bytes },
            Fault::Malformed(detail) => ReadError::Corrupt { path, detail },
            Fault::TooLarge(what) => ReadError::TooLarge { path, what },
            Fault::Visit(e) => e,
        }
    }
}

impl From<std::io::Error> for Fault {
    fn from(e: std::io::Error) -> Self {
        Fault::Io(e)
    }
}

fn malformed(detail: impl Into<String>) -> Fault {
    Fault::Malformed(detail.into())
}

/// The file, opened only if it is a regular file, and its length. Checked by path and again by
/// the open descriptor (a path swapped in between is caught); opened non-blocking so a FIFO
/// swapped in at that moment cannot block the open. A device never ends and a FIFO blocks.
fn open_regular(path: &Path) -> Result<(std::fs::File, u64), Fault> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let check = |meta: std::fs::Metadata| {
        if meta.is_file() {
            Ok(meta.len())
        } else {
            Err(Fault::NotRegular(etic_spec::scenario_file::file_kind(
                &meta,
            )))
        }
    };
    check(std::fs::metadata(path)?)?;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)?;
    let len = check(file.metadata()?)?;
    Ok((file, len))
}

/// MCAP's magic at the start (else not MCAP), and at the end (else cut short), read before the
/// rest: a large file that is not MCAP is refused after 8 bytes.
fn check_magics(file: &std::fs::File, len: u64) -> Result<(), Fault> {
    use std::os::unix::fs::FileExt as _;
    let mut head = [0u8; 8];
    let read = file.read_at(&mut head, 0)?;
    if read < head.len() || &head != MAGIC {
        return Err(
            if read > 0 && read < head.len() && MAGIC.starts_with(&head[..read]) {
                Fault::Truncated(len)
            } else {
                Fault::NotMcap
            },
        );
    }
    let mut tail = [0u8; 8];
    if len < 2 * MAGIC.len() as u64 + RECORD_HEADER
        || file.read_exact_at(&mut tail, len - 8).is_err()
        || &tail != MAGIC
    {
        return Err(Fault::Truncated(len));
    }
    Ok(())
}

/// The walk over the file's records, from the first after the magic to the footer.
struct FileWalk<R> {
    input: R,
    /// The offset of the next byte `input` gives.
    pos: u64,
    /// Where the closing magic starts.
    end: u64,
    /// The data section's CRC so far (until the data end record).
    data_crc: Option<crc32fast::Hasher>,
    body: Vec<u8>,
    chunks: u64,
    /// What the records read may still come to, decompressed ([`MAX_RECORDING_BYTES`] at first).
    budget: u64,
    /// The file may end anywhere: a record cut by its end ends the walk, as a footer does.
    cut_short: bool,
}

impl FileWalk<BufReader<std::fs::File>> {
    /// The walk of `file`, positioned after the opening magic, up to byte `end`.
    fn new(file: std::fs::File, end: u64, cut_short: bool) -> Self {
        let mut data_crc = crc32fast::Hasher::new();
        data_crc.update(MAGIC);
        Self {
            input: BufReader::with_capacity(1 << 16, file),
            pos: MAGIC.len() as u64,
            end,
            data_crc: Some(data_crc),
            body: Vec::new(),
            chunks: 0,
            budget: MAX_RECORDING_BYTES,
            cut_short,
        }
    }
}

impl<R: Read> FileWalk<R> {
    fn run(
        &mut self,
        visit: &mut dyn FnMut(McapRecord<'_>) -> Result<(), ReadError>,
    ) -> Result<(), Fault> {
        let mut in_summary = false;
        loop {
            let at = self.pos;
            let left = self.end - at;
            if self.cut_short && left < RECORD_HEADER {
                return Ok(());
            }
            if left < RECORD_HEADER {
                return Err(malformed(format!(
                    "no footer: {left} bytes at byte {at} before the closing magic, too few for \
                     a record"
                )));
            }
            // The data section's CRC covers the bytes before the data end record.
            let crc_before = self.data_crc.clone();
            let mut header = [0u8; RECORD_HEADER as usize];
            self.take(&mut header)?;
            let (op, len) = (
                header[0],
                u64::from_le_bytes(header[1..].try_into().unwrap()),
            );
            if op == 0 {
                return Err(malformed(format!(
                    "the record at byte {at} has opcode 0, which MCAP reserves as invalid"
                )));
            }
            if self.cut_short && len > left - RECORD_HEADER {
                return Ok(());
            }
            if len > left - RECORD_HEADER {
                return Err(malformed(format!(
                    "the record at byte {at} (opcode 0x{op:02x}) claims {len} bytes, but the \
                     file has {} left before its closing magic",
                    left - RECORD_HEADER
                )));
            }
            match op {
                opcode::FOOTER => return self.footer(at, len),
                opcode::DATA_END if !in_summary => {
                    let computed = crc_before.map(|h| h.finalize());
                    self.data_crc = None;
                    self.read_body(at, op, len)?;
                    check_data_crc(&self.body, computed)?;
                    in_summary = true;
                }
                opcode::CHUNK if !in_summary => {
                    self.read_body(at, op, len)?;
                    let chunk = self.chunks;
                    self.chunks += 1;
                    read_chunk(&self.body, chunk, at, &mut self.budget, visit)?;
                }
                opcode::CHANNEL | opcode::MESSAGE | opcode::METADATA | opcode::ATTACHMENT
                    if !in_summary =>
                {
                    self.read_body(at, op, len)?;
                    visit_record(op, &self.body, at, visit)?;
                }
                _ => self.skip(len)?,
            }
        }
    }

    /// The footer ends the file: the closing magic must come right after it (of a file that may
    /// be cut short, the walk's end is the file's, the magic included).
    fn footer(&mut self, at: u64, len: u64) -> Result<(), Fault> {
        let after = self.end - self.pos - len;
        if after != 0 && !self.cut_short {
            return Err(malformed(format!(
                "the footer at byte {at} is followed by {after} bytes before the closing magic"
            )));
        }
        Ok(())
    }

    /// Reads exactly `buf.len()` bytes (the file cut short meanwhile is an error).
    fn take(&mut self, buf: &mut [u8]) -> Result<(), Fault> {
        self.input.read_exact(buf)?;
        if let Some(hasher) = self.data_crc.as_mut() {
            hasher.update(buf);
        }
        self.pos += buf.len() as u64;
        Ok(())
    }

    /// Reads the body of record `op` at `at`, `len` bytes (at most [`MAX_RECORD_BYTES`]).
    fn read_body(&mut self, at: u64, op: u8, len: u64) -> Result<(), Fault> {
        if len > MAX_RECORD_BYTES {
            return Err(too_large(
                &format!("the record at byte {at} (opcode 0x{op:02x})"),
                len,
            ));
        }
        spend(&mut self.budget, len, || {
            format!("the records up to byte {at}")
        })?;
        let mut body = std::mem::take(&mut self.body);
        body.resize(len as usize, 0);
        let read = self.take(&mut body);
        self.body = body;
        read
    }

    /// Passes over `len` bytes (hashed while in the data section).
    fn skip(&mut self, mut len: u64) -> Result<(), Fault> {
        let mut scratch = [0u8; 8192];
        while len > 0 {
            let n = len.min(scratch.len() as u64) as usize;
            self.take(&mut scratch[..n])?;
            len -= n as u64;
        }
        Ok(())
    }
}

/// Takes `len` bytes off `budget`, or says what (`what`) would pass [`MAX_RECORDING_BYTES`].
fn spend(budget: &mut u64, len: u64, what: impl Fn() -> String) -> Result<(), Fault> {
    *budget = budget
        .checked_sub(len)
        .ok_or_else(|| Fault::TooLarge(format!("{} come to more", what())))?;
    Ok(())
}

fn too_large(what: &str, len: u64) -> Fault {
    malformed(format!(
        "{what} is {len} bytes, more than the {MAX_RECORD_BYTES} bytes (256 MiB) etic reads of \
         one record"
    ))
}

/// The data end record's CRC of everything before it (0: the writer computed none).
fn check_data_crc(body: &[u8], computed: Option<u32>) -> Result<(), Fault> {
    let saved = Fields::new(body)
        .u32()
        .ok_or_else(|| malformed("a data end record too short"))?;
    match computed {
        Some(computed) if saved != 0 && saved != computed => Err(malformed(format!(
            "the data section's CRC is 0x{saved:08x} but its bytes hash to 0x{computed:08x}: \
             the file was changed or damaged after it was written"
        ))),
        _ => Ok(()),
    }
}

/// Chunk number `chunk` (at byte `at`): its records decompressed, their CRC checked, each of
/// them walked as the file's are.
fn read_chunk(
    body: &[u8],
    chunk: u64,
    at: u64,
    budget: &mut u64,
    visit: &mut dyn FnMut(McapRecord<'_>) -> Result<(), ReadError>,
) -> Result<(), Fault> {
    let name = format!("chunk {chunk} (at byte {at})");
    let bad = |what: &str| malformed(format!("{name}: {what}"));
    let mut f = Fields::new(body);
    let header = (|| {
        let (_start, _end) = (f.u64()?, f.u64()?);
        let (size, crc, compression) = (f.u64()?, f.u32()?, f.str()?);
        Some((size, crc, compression, f.bytes_u64()?))
    })();
    let (size, crc, compression, stored) =
        header.ok_or_else(|| bad("its header does not fit in its record"))?;
    let compression = compression.ok_or_else(|| bad("its compression name is not UTF-8"))?;
    if size > MAX_RECORD_BYTES {
        return Err(too_large(&format!("{name} uncompressed"), size));
    }
    if !compression.is_empty() {
        spend(budget, size, || {
            format!("{name}'s records decompressed, with those before,")
        })?;
    }
    let decompressed;
    let records = match compression {
        "" => stored,
        "zstd" => {
            decompressed = unzstd(stored, size as usize).map_err(|e| bad(&e))?;
            &decompressed[..]
        }
        "lz4" => {
            decompressed = unlz4(stored, size as usize).map_err(|e| bad(&e))?;
            &decompressed[..]
        }
        other => {
            return Err(bad(&format!(
                "compressed with `{other}`, which etic does not read (it reads zstd, lz4 and \
                 uncompressed chunks)"
            )))
        }
    };
    if records.len() as u64 != size {
        return Err(bad(&format!(
            "it declares {size} bytes of records but holds {}",
            records.len()
        )));
    }
    let calculated = crc32fast::hash(records);
    if crc != 0 && crc != calculated {
        return Err(bad(&format!(
            "its records' CRC is 0x{crc:08x} but they hash to 0x{calculated:08x}: the file was \
             changed or damaged after it was written"
        )));
    }
    walk_chunk(records, &name, visit)
}

/// The records inside a chunk, each length checked against the chunk's bytes left.
fn walk_chunk(
    mut records: &[u8],
    name: &str,
    visit: &mut dyn FnMut(McapRecord<'_>) -> Result<(), ReadError>,
) -> Result<(), Fault> {
    let mut offset = 0u64;
    while !records.is_empty() {
        let mut f = Fields::new(records);
        let (op, len) = match (f.u8(), f.u64()) {
            (Some(op), Some(len)) if len <= f.left() as u64 => (op, len as usize),
            _ => {
                return Err(malformed(format!(
                    "{name}: the record at offset {offset} of its records runs past the chunk's \
                     end"
                )))
            }
        };
        let body = &records[RECORD_HEADER as usize..RECORD_HEADER as usize + len];
        if matches!(op, opcode::CHANNEL | opcode::MESSAGE) {
            visit_record(op, body, offset, visit).map_err(|e| match e {
                Fault::Malformed(detail) => malformed(format!("{name}: {detail}")),
                other => other,
            })?;
        }
        records = &records[RECORD_HEADER as usize + len..];
        offset += RECORD_HEADER + len as u64;
    }
    Ok(())
}

/// Parses record `op` (its `body`, at byte `at`) and hands it to `visit`.
fn visit_record(
    op: u8,
    body: &[u8],
    at: u64,
    visit: &mut dyn FnMut(McapRecord<'_>) -> Result<(), ReadError>,
) -> Result<(), Fault> {
    let record = match op {
        opcode::CHANNEL => channel(body),
        opcode::MESSAGE => message(body),
        opcode::METADATA => metadata(body),
        _ => attachment(body)?,
    };
    let what = match op {
        opcode::CHANNEL => "channel",
        opcode::MESSAGE => "message",
        opcode::METADATA => "metadata",
        _ => "attachment",
    };
    let record = record.ok_or_else(|| {
        malformed(format!(
            "the {what} record at byte {at} does not parse: a field's length runs past the \
             record's end, or a name is not UTF-8"
        ))
    })?;
    visit(record).map_err(Fault::Visit)
}

fn channel(body: &[u8]) -> Option<McapRecord<'_>> {
    let mut f = Fields::new(body);
    let id = f.u16()?;
    let _schema = f.u16()?;
    Some(McapRecord::Channel {
        id,
        topic: f.str()??,
    })
}

fn message(body: &[u8]) -> Option<McapRecord<'_>> {
    let mut f = Fields::new(body);
    let channel_id = f.u16()?;
    let (_sequence, _log_time, _publish_time) = (f.u32()?, f.u64()?, f.u64()?);
    Some(McapRecord::Message {
        channel_id,
        data: f.rest(),
    })
}

fn metadata(body: &[u8]) -> Option<McapRecord<'_>> {
    let mut f = Fields::new(body);
    let name = f.str()??;
    let mut map = Fields::new(f.bytes_u32()?);
    let mut entries = BTreeMap::new();
    while map.left() > 0 {
        let (key, value) = (map.str()??, map.str()??);
        entries.insert(key.to_string(), value.to_string());
    }
    Some(McapRecord::Metadata { name, entries })
}

/// An attachment, its CRC checked (0: the writer computed none).
fn attachment(body: &[u8]) -> Result<Option<McapRecord<'_>>, Fault> {
    let mut f = Fields::new(body);
    let parsed = (|| {
        let (_log_time, _create_time) = (f.u64()?, f.u64()?);
        let (name, _media_type) = (f.str()??, f.str()??);
        let data = f.bytes_u64()?;
        let covered = body.len() - f.left();
        Some((name, data, covered, f.u32()?))
    })();
    let Some((name, data, covered, crc)) = parsed else {
        return Ok(None);
    };
    let calculated = crc32fast::hash(&body[..covered]);
    if crc != 0 && crc != calculated {
        return Err(malformed(format!(
            "the attachment {name}'s CRC is 0x{crc:08x} but it hashes to 0x{calculated:08x}: \
             the file was changed or damaged after it was written"
        )));
    }
    Ok(Some(McapRecord::Attachment { name, data }))
}

/// Decompresses zstd `frames` into exactly `size` bytes (more is an error, not an allocation).
fn unzstd(frames: &[u8], size: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(size);
    ruzstd::decoding::FrameDecoder::new()
        .decode_all_to_vec(frames, &mut out)
        .map_err(|e| format!("its zstd data does not decompress: {e}"))?;
    Ok(out)
}

/// Decompresses lz4 `frames` into `size` bytes at most, and one more to tell a chunk that holds
/// more than it declares.
fn unlz4(frames: &[u8], size: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(size);
    lz4_flex::frame::FrameDecoder::new(frames)
        .take(size as u64 + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("its lz4 data does not decompress: {e}"))?;
    Ok(out)
}

/// Little-endian fields read off a record's bytes, each only if it is all there.
struct Fields<'a> {
    bytes: &'a [u8],
}

impl<'a> Fields<'a> {
    fn new(bytes: &'a [u8]) -> Self {
        Self { bytes }
    }

    fn left(&self) -> usize {
        self.bytes.len()
    }

    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if n > self.bytes.len() {
            return None;
        }
        let (head, rest) = self.bytes.split_at(n);
        self.bytes = rest;
        Some(head)
    }

    fn array<const N: usize>(&mut self) -> Option<[u8; N]> {
        self.take(N).map(|b| b.try_into().unwrap())
    }

    fn u8(&mut self) -> Option<u8> {
        self.array::<1>().map(|[b]| b)
    }

    fn u16(&mut self) -> Option<u16> {
        self.array().map(u16::from_le_bytes)
    }

    fn u32(&mut self) -> Option<u32> {
        self.array().map(u32::from_le_bytes)
    }

    fn u64(&mut self) -> Option<u64> {
        self.array().map(u64::from_le_bytes)
    }

    fn bytes_u32(&mut self) -> Option<&'a [u8]> {
        let n = self.u32()?;
        self.take(n as usize)
    }

    fn bytes_u64(&mut self) -> Option<&'a [u8]> {
        let n = usize::try_from(self.u64()?).ok()?;
        self.take(n)
    }

    /// A string: `None` when it does not fit, `Some(None)` when it is not UTF-8.
    fn str(&mut self) -> Option<Option<&'a str>> {
        self.bytes_u32().map(|b| std::str::from_utf8(b).ok())
    }

    fn rest(&mut self) -> &'a [u8] {
        std::mem::take(&mut self.bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Chunks that decompress to more than the reader takes are refused before they are
    // decompressed; the budget here is a few of this file's chunks.
    #[test]
    fn records_past_the_budget_are_refused_before_they_are_decompressed() {
        let dir = tempfile::Builder::new()
            .prefix("etic-budget-")
            .tempdir()
            .unwrap();
        let path = dir.path().join("zstd.mcap");
        let file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(4096))
            .create(file)
            .unwrap();
        let schema = writer.add_schema("s", "jsonschema", b"{}").unwrap();
        let channel = writer
            .add_channel(schema, "/state", "json", &BTreeMap::new())
            .unwrap();
        for seq in 0..100 {
            let header = mcap::records::MessageHeader {
                channel_id: channel,
                sequence: seq,
                log_time: seq as u64,
                publish_time: seq as u64,
            };
            writer
                .write_to_known_channel(&header, &[b'7'; 500])
                .unwrap();
        }
        writer.finish().unwrap();
        let (mut file, len) = open_regular(&path).unwrap();
        file.seek(std::io::SeekFrom::Start(8)).unwrap();
        let mut walk = FileWalk::new(file, len - 8, false);
        walk.budget = 20_000;
        let mut messages = 0;
        let walked = walk.run(&mut |r| {
            messages += matches!(r, McapRecord::Message { .. }) as u64;
            Ok(())
        });
        let Err(Fault::TooLarge(what)) = walked else {
            panic!("{walked:?}");
        };
        assert!(
            what.contains("decompressed, with those before, come to more"),
            "{what}"
        );
        assert!(messages > 0 && messages < 100, "{messages}");
    }
}

//! Recordings as other writers make them (zstd, lz4) read back, and hostile files refused in
//! words: record lengths that overrun the file, devices and FIFOs, huge files that are not MCAP,
//! chunks changed after they were written.

use etic_record::json::{StateJson, STATE_TOPIC};
use etic_record::read::{ReadError, RecordedRun};
use std::borrow::Cow;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn state(seq: u64) -> StateJson {
    StateJson {
        t: seq as f64 * 0.005,
        t0: (seq as f64 - 1.0) * 0.005,
        h: 0.005,
        seq,
        replica: 0,
        x: vec![1.0 / (seq + 1) as f64, -0.5, 0.25],
        impulse: false,
        last: false,
        last_impulse_k: 0,
        coefficients: vec![vec![0.0; 3]; 5],
        send_ns: 1_000 + seq,
        interpolant: 0,
        dx: vec![0.0; 3],
    }
}

/// An etic recording of `samples` state samples, written by the mcap crate's writer with
/// `compression` in chunks of `chunk_size` bytes.
fn write_recording(
    path: &Path,
    compression: Option<mcap::Compression>,
    chunk_size: u64,
    samples: u64,
) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut writer = mcap::WriteOptions::new()
        .compression(compression)
        .chunk_size(Some(chunk_size))
        .create(file)
        .unwrap();
    writer
        .write_metadata(&mcap::records::Metadata {
            name: "etic".into(),
            metadata: BTreeMap::from([
                ("format".into(), "1".into()),
                ("run_id".into(), "hostile".into()),
            ]),
        })
        .unwrap();
    writer
        .attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: "run.toml".into(),
            media_type: "application/toml".into(),
            data: Cow::Borrowed(b"[plant]\n"),
        })
        .unwrap();
    let schema = writer.add_schema("state", "jsonschema", b"{}").unwrap();
    let channel = writer
        .add_channel(schema, STATE_TOPIC, "json", &BTreeMap::new())
        .unwrap();
    for seq in 0..samples {
        let data = serde_json::to_vec(&state(seq)).unwrap();
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq as u32,
            log_time: seq,
            publish_time: seq,
        };
        writer.write_to_known_channel(&header, &data).unwrap();
    }
    writer.finish().unwrap();
}

fn temp_dir() -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix("etic-hostile-")
        .tempdir()
        .unwrap()
}

/// The offset of every top-level record of `bytes` (a well-formed MCAP file) with its opcode.
fn records_of(bytes: &[u8]) -> Vec<(usize, u8)> {
    let mut at = 8;
    let mut found = Vec::new();
    while at + 9 <= bytes.len() - 8 {
        let len = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().unwrap()) as usize;
        found.push((at, bytes[at]));
        at += 9 + len;
    }
    found
}

fn refusal(path: &Path) -> String {
    match RecordedRun::read(path) {
        Ok(run) => panic!("{} read: {} states", path.display(), run.states.len()),
        Err(e) => e.to_string(),
    }
}

/// A copy of `source` at `dir/name` with `change` applied to its bytes.
fn doctored(dir: &Path, source: &Path, name: &str, change: impl Fn(&mut Vec<u8>)) -> PathBuf {
    let mut bytes = std::fs::read(source).unwrap();
    change(&mut bytes);
    let path = dir.join(name);
    std::fs::write(&path, bytes).unwrap();
    path
}

// The file: a record whose length is 2^64-1 made the mcap crate's linear reader panic
// (an addition overflowed); at the file's first record, at a chunk, and at a record inside one.
#[test]
fn a_record_length_past_the_file_is_refused_naming_it_not_a_panic() {
    let dir = temp_dir();
    let source = dir.path().join("plain.mcap");
    write_recording(&source, None, 1 << 20, 20);
    let records = records_of(&std::fs::read(&source).unwrap());
    let chunk = records.iter().find(|(_, op)| *op == 0x06).unwrap().0;
    let set_len = |at: usize| move |b: &mut Vec<u8>| b[at + 1..at + 9].fill(0xff);
    let header = doctored(dir.path(), &source, "header.mcap", set_len(8));
    let e = refusal(&header);
    assert!(
        e.contains("the record at byte 8 (opcode 0x01) claims 18446744073709551615 bytes"),
        "{e}"
    );
    let e = refusal(&doctored(dir.path(), &source, "chunk.mcap", set_len(chunk)));
    assert!(
        e.contains(&format!("at byte {chunk} (opcode 0x06) claims")),
        "{e}"
    );
    // Inside the chunk: its header is 40 bytes and its compression name empty, so its first
    // record starts 9 + 40 bytes in.
    let inner = doctored(dir.path(), &source, "inner.mcap", set_len(chunk + 9 + 40));
    let e = refusal(&inner);
    assert!(e.contains("chunk 0"), "{e}");
    for e in [refusal(&header), refusal(&inner)] {
        assert_eq!(e.lines().count(), 1, "{e}");
    }
}

// `etic replay /dev/zero` never returned and a FIFO blocked: neither is a file to read.
#[test]
fn devices_and_fifos_are_refused_before_they_are_read() {
    let e = refusal(Path::new("/dev/zero"));
    assert!(
        e.contains("not a regular file (it is a character device)"),
        "{e}"
    );
    let dir = temp_dir();
    let fifo = dir.path().join("fifo.mcap");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo reads the NUL-terminated path we own.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    let e = refusal(&fifo);
    assert!(e.contains("(it is a FIFO)"), "{e}");
    assert!(matches!(
        RecordedRun::read(&dir.path().join("missing.mcap")),
        Err(ReadError::Io { .. })
    ));
}

// A 3 GB file that was not MCAP was read whole before "not an MCAP file". These files are sparse,
// 64 GiB each: read whole, they would not fit in this machine's memory; the magic at the start
// (and then the records' lengths) refuse them at once.
#[test]
fn a_huge_file_is_refused_by_its_first_bytes_not_read_whole() {
    let dir = temp_dir();
    let huge = 64u64 << 30;
    let not_mcap = dir.path().join("not.mcap");
    std::fs::write(&not_mcap, b"PK\x03\x04 a zip, say").unwrap();
    std::fs::File::options()
        .write(true)
        .open(&not_mcap)
        .unwrap()
        .set_len(huge)
        .unwrap();
    assert!(refusal(&not_mcap).contains("not an MCAP file"));
    // MCAP's magic at both ends and nothing between: past what a replay can hold in memory, and
    // under it, zeros that are opcode 0.
    let hollow = |name: &str, len: u64| {
        use std::os::unix::fs::FileExt as _;
        let path = dir.path().join(name);
        let file = std::fs::File::create(&path).unwrap();
        file.write_all_at(b"\x89MCAP0\r\n", 0).unwrap();
        file.write_all_at(b"\x89MCAP0\r\n", len - 8).unwrap();
        path
    };
    let e = refusal(&hollow("huge.mcap", huge));
    assert!(
        e.contains("the file is 68719476736 bytes, more than the 4294967296 bytes (4 GiB)"),
        "{e}"
    );
    let e = refusal(&hollow("hollow.mcap", 2 << 30));
    assert!(e.contains("opcode 0"), "{e}");
}

// Other writers compress their chunks by default (zstd, or lz4): etic read neither ("not
// readable"). Both read back to the same samples as the uncompressed file, over several chunks.
#[test]
fn zstd_and_lz4_recordings_read_back_like_uncompressed_ones() {
    let dir = temp_dir();
    let plain = dir.path().join("plain.mcap");
    write_recording(&plain, None, 4096, 200);
    let expected = RecordedRun::read(&plain).unwrap();
    assert_eq!(expected.states.len(), 200);
    assert_eq!(expected.metadata["run_id"], "hostile");
    assert_eq!(expected.spec_toml, "[plant]\n");
    for (name, compression) in [
        ("zstd", mcap::Compression::Zstd),
        ("lz4", mcap::Compression::Lz4),
    ] {
        let path = dir.path().join(format!("{name}.mcap"));
        write_recording(&path, Some(compression), 4096, 200);
        let bytes = std::fs::read(&path).unwrap();
        let chunks = records_of(&bytes).iter().filter(|r| r.1 == 0x06).count();
        assert!(chunks > 3, "{name}: {chunks} chunks");
        let run = RecordedRun::read(&path).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(run.states, expected.states, "{name}");
        assert_eq!(run.metadata, expected.metadata, "{name}");
    }
}

// A chunk changed after it was written (one byte of its data, compressed or not) is refused,
// naming the chunk, where its records' CRC no longer matches (or the data no longer
// decompresses).
#[test]
fn a_corrupted_chunk_is_refused_naming_it() {
    let dir = temp_dir();
    for (name, compression) in [
        ("plain", None),
        ("zstd", Some(mcap::Compression::Zstd)),
        ("lz4", Some(mcap::Compression::Lz4)),
    ] {
        let source = dir.path().join(format!("{name}.mcap"));
        write_recording(&source, compression, 4096, 200);
        let records = records_of(&std::fs::read(&source).unwrap());
        let (third, _) = *records.iter().filter(|r| r.1 == 0x06).nth(2).unwrap();
        let flipped = doctored(dir.path(), &source, &format!("{name}-bad.mcap"), |b| {
            // Well inside the chunk's data, past its header.
            b[third + 9 + 48 + 40] ^= 0x20;
        });
        let e = refusal(&flipped);
        assert!(
            e.contains(&format!("chunk 2 (at byte {third})")),
            "{name}: {e}"
        );
        assert!(
            e.contains("CRC") || e.contains("does not decompress"),
            "{name}: {e}"
        );
    }
}

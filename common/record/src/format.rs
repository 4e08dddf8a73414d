//! What an etic recording is on disk, for its writer and its readers alike: the format's version
//! and the most etic reads of one.

/// The recording format's version, in the file's `etic` metadata: a reader refuses other ones.
pub const FORMAT_VERSION: &str = "1";

/// The most a recording's records may come to [bytes], decompressed: what is read of them is held
/// in memory to be replayed. etic writes some 0.6 KB a sample of a 3-D plant, so this is millions
/// of samples; a larger file, or chunks that decompress to more (a few KB of zstd can declare
/// gigabytes), is refused before it is read or decompressed.
pub const MAX_RECORDING_BYTES: u64 = 4 << 30;

//! Errors of the AEDAT readers: always one line naming the source, the byte offset and the
//! problem.

use thiserror::Error;

use super::aedat4::flatbuf::FlatbufferError;

/// Name used for readers over in-memory or anonymous byte streams.
pub const MEMORY_SOURCE: &str = "<memory>";

/// A malformed, truncated or unreadable AEDAT file.
///
/// Displays as `<file>: byte <offset>: <problem>`, e.g.
/// `run1.aedat: byte 4104: truncated record (3 of 8 bytes)`.
#[derive(Debug, Error)]
#[error("{source_name}: byte {offset}: {kind}")]
pub struct AedatError {
    /// File path (or [`MEMORY_SOURCE`]) of the input.
    pub source_name: String,
    /// Byte offset in the file where the problem was found.
    pub offset: u64,
    /// What was wrong.
    pub kind: AedatErrorKind,
}

/// The problem behind an [`AedatError`].
#[derive(Debug, Error)]
pub enum AedatErrorKind {
    /// The operating system failed to open or read the file.
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
    /// The first line is not the expected format signature.
    #[error("not an {expected} file (first bytes {found:?})")]
    BadSignature {
        /// The signature that was expected, e.g. `#!AER-DAT2.0`.
        expected: &'static str,
        /// The first bytes found (lossy UTF-8, at most 32 bytes).
        found: String,
    },
    /// The AEDAT 2.0 text header is longer than the reader accepts.
    #[error("header longer than {limit} bytes (is this a text file?)")]
    HeaderTooLong {
        /// Largest accepted header, bytes.
        limit: usize,
    },
    /// A header line longer than the read buffer turned out to hold binary data.
    #[error("header line holds binary data")]
    BinaryHeaderLine,
    /// The file ends inside a fixed-size record or packet header.
    #[error("truncated {what} ({got} of {need} bytes)")]
    Truncated {
        /// What was being read ("record", "packet header", "packet payload", ...).
        what: &'static str,
        /// Bytes present.
        got: u64,
        /// Bytes needed.
        need: u64,
    },
    /// A length field is negative or beyond the reader's limit.
    #[error("bad {what} {value} (allowed 0..={limit})")]
    BadLength {
        /// Which length ("header size", "packet size", ...).
        what: &'static str,
        /// The value found.
        value: i64,
        /// Largest accepted value.
        limit: u64,
    },
    /// The file uses a compression this crate does not decode.
    #[error("unsupported compression {0} (only none and LZ4 are supported)")]
    UnsupportedCompression(String),
    /// LZ4 decompression of a packet failed.
    #[error("LZ4 decompression of stream {stream_id} packet failed: {reason}")]
    Decompression {
        /// Stream the packet belongs to.
        stream_id: i32,
        /// Decoder message.
        reason: String,
    },
    /// A flatbuffer (IOHeader or packet) is structurally invalid.
    #[error("{context}: {source}")]
    Flatbuffer {
        /// Which flatbuffer ("IOHeader", "stream 0 EVTS packet", ...).
        context: String,
        /// Position and nature of the fault inside the (decompressed) flatbuffer.
        source: FlatbufferError,
    },
    /// The header's stream description (infoNode XML) is unusable.
    #[error("bad stream description: {0}")]
    BadInfoNode(String),
    /// A packet names a stream id that the header does not declare.
    #[error("packet for undeclared stream id {0}")]
    UnknownStream(i32),
    /// A packet crosses the file data table that ends the packet area.
    #[error("packet of {size} bytes crosses the data table at byte {table}")]
    PacketCrossesDataTable {
        /// Payload size of the packet, bytes.
        size: u64,
        /// Byte offset of the data table.
        table: u64,
    },
}

impl AedatError {
    /// An error of `kind` at byte `offset` of `source_name`.
    pub fn new(source_name: &str, offset: u64, kind: AedatErrorKind) -> Self {
        Self {
            source_name: source_name.to_owned(),
            offset,
            kind,
        }
    }
}

/// Result of the AEDAT readers.
pub type Result<T> = core::result::Result<T, AedatError>;

/// The first `n` bytes of `bytes` as lossy UTF-8, for signature errors.
pub(crate) fn preview(bytes: &[u8], n: usize) -> String {
    String::from_utf8_lossy(&bytes[..bytes.len().min(n)]).into_owned()
}

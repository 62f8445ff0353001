//! Errors of the recording reader and writer; each names the byte offset it concerns.

use thiserror::Error;

/// A recording that cannot be written or read.
#[derive(Debug, Error)]
pub enum RecordingError {
    /// The file does not start with the magic bytes.
    #[error("not a fastslow recording: bad magic at offset 0")]
    BadMagic,
    /// A version this build does not read.
    #[error(
        "recording version {found} at offset 8 is not supported (this build reads {oldest} to {supported})"
    )]
    UnsupportedVersion {
        /// Version in the file.
        found: u16,
        /// Newest version this build reads.
        supported: u16,
        /// Oldest version this build reads.
        oldest: u16,
    },
    /// Reserved header flags set.
    #[error("recording header flags {flags:#06x} at offset 10 are not supported")]
    UnsupportedFlags {
        /// The flags.
        flags: u16,
    },
    /// The file ends inside the header or a record.
    #[error("recording truncated at offset {offset}: {what}")]
    Truncated {
        /// Offset of the header or record that is incomplete.
        offset: u64,
        /// What is missing.
        what: String,
    },
    /// A record kind this build does not know.
    #[error("unknown record kind {kind} at offset {offset}")]
    UnknownKind {
        /// The kind byte.
        kind: u8,
        /// Offset of the record.
        offset: u64,
    },
    /// A record kind that the file's version does not have.
    #[error("unknown record kind {kind} at offset {offset} ({name} records need version {needs})")]
    KindNeedsVersion {
        /// The kind byte.
        kind: u8,
        /// Offset of the record.
        offset: u64,
        /// What the kind is in newer versions.
        name: &'static str,
        /// The version that introduced it.
        needs: u16,
    },
    /// A record whose length does not fit its kind or the limit.
    #[error("record at offset {offset} has length {length}: {reason}")]
    BadLength {
        /// Offset of the record.
        offset: u64,
        /// The declared payload length.
        length: u32,
        /// Why it is wrong.
        reason: &'static str,
    },
    /// A bias-write record naming an address that is not a DAVIS346 bias.
    #[error("bias-write record at offset {offset}: no DAVIS346 bias at address {address}")]
    UnknownBias {
        /// Offset of the record.
        offset: u64,
        /// The address byte.
        address: u8,
    },
    /// An I/O failure.
    #[error("recording I/O error at offset {offset}: {source}")]
    Io {
        /// Offset being read or written.
        offset: u64,
        /// The OS error.
        source: std::io::Error,
    },
}

//! Errors of the ground-truth readers: one line naming the file, the byte offset or line, and
//! the problem.

use std::fmt;

use thiserror::Error;

/// Where in a ground-truth file a problem was found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Location {
    /// Byte offset in a binary file (ROS bag).
    Byte(u64),
    /// 1-based line number in a text file (CSV).
    Line(u64),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Byte(b) => write!(f, "byte {b}"),
            Self::Line(l) => write!(f, "line {l}"),
        }
    }
}

/// A malformed, truncated or unreadable ground-truth file.
#[derive(Debug, Error)]
#[error("{source_name}: {location}: {kind}")]
pub struct GroundTruthError {
    /// File path (or `<memory>`).
    pub source_name: String,
    /// Where the problem was found.
    pub location: Location,
    /// What was wrong.
    pub kind: GroundTruthErrorKind,
}

/// The problem behind a [`GroundTruthError`].
#[derive(Debug, Error)]
pub enum GroundTruthErrorKind {
    /// The operating system failed to open or read the file.
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
    /// The file does not start with `#ROSBAG V2.0`.
    #[error("not a ROS bag v2.0 file (first bytes {0:?})")]
    BadSignature(String),
    /// The file ends inside a record.
    #[error("truncated {what} ({got} of {need} bytes)")]
    Truncated {
        /// What was being read.
        what: &'static str,
        /// Bytes present.
        got: u64,
        /// Bytes needed.
        need: u64,
    },
    /// A record header or field is malformed.
    #[error("bad record: {0}")]
    BadRecord(String),
    /// A chunk uses a compression this crate does not decode.
    #[error("unsupported chunk compression {0:?} (supported: none, bz2, lz4)")]
    UnsupportedCompression(String),
    /// Chunk decompression failed.
    #[error("chunk decompression failed: {0}")]
    Decompression(String),
    /// A `/tf` message does not deserialize as tf2_msgs/TFMessage.
    #[error("bad TFMessage: {0}")]
    BadMessage(String),
    /// A CSV row is not `t,x,y`.
    #[error("{0}")]
    BadCsv(String),
}

impl GroundTruthError {
    /// An error of `kind` at `location` of `source_name`.
    pub fn new(source_name: &str, location: Location, kind: GroundTruthErrorKind) -> Self {
        Self {
            source_name: source_name.to_owned(),
            location,
            kind,
        }
    }
}

/// Result of the ground-truth readers.
pub type Result<T> = core::result::Result<T, GroundTruthError>;

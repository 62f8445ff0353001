//! Readers for recorded event-camera files: jAER AEDAT 2.0 and iniVation DV AEDAT 4.0.
//!
//! Both readers stream (memory stays bounded by one read buffer or one packet), work over any
//! [`std::io::Read`] (so they can be fuzzed on byte slices) and have file-path constructors
//! whose errors name the file. Errors are one line: `<file>: byte <offset>: <problem>`.

pub mod aedat2;
pub mod aedat4;
mod error;

pub use aedat2::{Aedat2Options, Aedat2Reader, Aedat2Stats, Aedat2Writer};
pub use aedat4::{Aedat4Reader, Aedat4Stats};
pub use error::{AedatError, AedatErrorKind, MEMORY_SOURCE, Result};

/// A recording format recognised by [`detect_format`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// jAER AEDAT 2.0 (`#!AER-DAT2.0`).
    Aedat2,
    /// iniVation DV AEDAT 4.0 (`#!AER-DAT4.0`).
    Aedat4,
}

/// The format of a recording from its first bytes (at least 12 are needed), or `None` when it
/// is neither AEDAT 2.0 nor AEDAT 4.0.
pub fn detect_format(first_bytes: &[u8]) -> Option<Format> {
    if first_bytes.starts_with(b"#!AER-DAT2.0") {
        Some(Format::Aedat2)
    } else if first_bytes.starts_with(b"#!AER-DAT4.0") {
        Some(Format::Aedat4)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn detects_formats() {
        assert_eq!(detect_format(b"#!AER-DAT2.0\r\n#"), Some(Format::Aedat2));
        assert_eq!(detect_format(b"#!AER-DAT4.0\r\n\x00"), Some(Format::Aedat4));
        assert_eq!(detect_format(b"#!AER-DAT3.1\r\n"), None);
        assert_eq!(detect_format(b"#!AER-DAT"), None);
        assert_eq!(detect_format(b""), None);
    }
}

//! jAER AEDAT 2.0 (reader and writer) and iniVation DV AEDAT 4.0 (reader); detection is
//! [`crate::formats::detect`].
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

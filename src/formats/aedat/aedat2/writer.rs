//! A small AEDAT 2.0 writer (DVS events only), for exporting events and for tests.

use std::io::{self, Write};

use super::address::encode_dvs_address;
use super::header::AEDAT2_SIGNATURE;
use crate::events::Event;

/// Writes DVS events as a jAER-style AEDAT 2.0 stream.
///
/// Timestamps are written as the low 32 bits of [`Event::t_us`] (the format's counter wraps
/// every 2³² µs, which the reader unwraps as long as consecutive events are less than 2³¹ µs
/// apart).
#[derive(Debug)]
pub struct Aedat2Writer<W: Write> {
    out: W,
    /// Events refused because their pixel lies outside the 346 × 260 array.
    pub out_of_range: u64,
}

impl<W: Write> Aedat2Writer<W> {
    /// Writes the header (signature, a comment and a `Creation time:` line with
    /// `creation_time_ms`, ms since the Unix epoch) and returns the writer.
    pub fn new(mut out: W, creation_time_ms: u64) -> io::Result<Self> {
        write!(
            out,
            "{AEDAT2_SIGNATURE}\r\n# This is a raw AE data file written by fastslow\r\n\
             # Creation time: System.currentTimeMillis() {creation_time_ms}\r\n"
        )?;
        Ok(Self {
            out,
            out_of_range: 0,
        })
    }

    /// Appends one event (counted in `out_of_range` and skipped if its pixel is invalid).
    pub fn write_event(&mut self, event: &Event) -> io::Result<()> {
        let Some(address) = encode_dvs_address(event.x, event.y, event.polarity) else {
            self.out_of_range += 1;
            return Ok(());
        };
        self.write_raw(address, event.t_us as u32)
    }

    /// Appends one raw record: address word and 32-bit µs timestamp, big-endian.
    pub fn write_raw(&mut self, address: u32, timestamp_us: u32) -> io::Result<()> {
        let mut record = [0u8; 8];
        record[..4].copy_from_slice(&address.to_be_bytes());
        record[4..].copy_from_slice(&timestamp_us.to_be_bytes());
        self.out.write_all(&record)
    }

    /// Flushes and returns the underlying writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

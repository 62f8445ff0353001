//! Streaming reader for jAER AEDAT 2.0 files (the QCR-Fast-and-Slow dataset's format).
//!
//! Body: 8-byte big-endian records (u32 address word, u32 µs timestamp), after a `#` text
//! header. The reader decodes DVS events into [`Event`]s with `t_us` relative to the first
//! record of the stream; [`Aedat2Reader::absolute_offset_us`] turns them back into µs since the
//! Unix epoch (`creation_ms · 1000 + first raw timestamp`, as the reference pipeline computes).
//! Non-DVS records, out-of-range pixels, timestamp wraps and backsteps are counted in
//! [`Aedat2Stats`], never silently dropped.

mod address;
mod header;
mod timestamp;
mod writer;

use std::fs::File;
use std::io::{BufReader, ErrorKind, Read};
use std::path::Path;

pub use address::{AddressKind, decode_address, encode_dvs_address};
pub use header::{AEDAT2_SIGNATURE, Aedat2Header, MAX_HEADER_BYTES};
pub use timestamp::TimestampUnwrapper;
pub use writer::Aedat2Writer;

use super::error::{AedatError, AedatErrorKind, MEMORY_SOURCE, Result};
use crate::events::Event;

/// Bytes of one AEDAT 2.0 record.
pub const RECORD_BYTES: usize = 8;
/// Records decoded per read from the underlying stream (64 KiB).
const RECORDS_PER_READ: usize = 8192;

/// Decoding choices of the AEDAT 2.0 reader.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Aedat2Options {
    /// Parity with the reference pipeline (tonic fork `read_davis_346`): treat external-input
    /// words (bit 31 clear, bit 10 set) as DVS events. Off by default: they are trigger events,
    /// not pixel events, and are counted in [`Aedat2Stats::external_input_events`].
    pub external_input_as_dvs: bool,
}

/// What the reader has seen so far; every record lands in exactly one of the record counters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Aedat2Stats {
    /// Records read.
    pub records: u64,
    /// DVS events emitted.
    pub dvs_events: u64,
    /// External-input events (skipped unless [`Aedat2Options::external_input_as_dvs`]).
    pub external_input_events: u64,
    /// APS ADC samples (skipped).
    pub aps_samples: u64,
    /// IMU samples (skipped).
    pub imu_samples: u64,
    /// DVS words with a column ≥ 346 or row ≥ 260 (skipped).
    pub out_of_range: u64,
    /// 32-bit timestamp wraps unwrapped.
    pub timestamp_wraps: u64,
    /// Records whose timestamp went backwards (kept, in file order).
    pub timestamp_backsteps: u64,
    /// Emitted events whose timestamp lies before the first record's; their `t_us` is 0.
    pub clamped_before_start: u64,
}

/// Streaming AEDAT 2.0 reader over any byte stream.
#[derive(Debug)]
pub struct Aedat2Reader<R: Read> {
    input: BufReader<R>,
    source_name: String,
    header: Aedat2Header,
    options: Aedat2Options,
    stats: Aedat2Stats,
    clock: TimestampUnwrapper,
    /// Unwrapped timestamp of the first record (the stream start), µs.
    start_us: Option<u64>,
    /// Raw 32-bit timestamp of the first record, µs.
    first_raw_us: Option<u32>,
    buf: Vec<u8>,
    /// Byte offset of the next unread body byte.
    offset: u64,
    /// An error found after the events returned by the last call (reported next call).
    pending: Option<AedatError>,
    done: bool,
}

impl Aedat2Reader<File> {
    /// Opens the file at `path`; errors name the file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(path, Aedat2Options::default())
    }

    /// Opens the file at `path` with decoding `options`.
    pub fn open_with(path: impl AsRef<Path>, options: Aedat2Options) -> Result<Self> {
        let name = path.as_ref().display().to_string();
        let file = File::open(path.as_ref())
            .map_err(|e| AedatError::new(&name, 0, AedatErrorKind::Io(e)))?;
        Self::with_options(file, &name, options)
    }
}

impl<'a> Aedat2Reader<&'a [u8]> {
    /// A reader over an in-memory file (errors name it [`MEMORY_SOURCE`]).
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self> {
        Self::with_options(bytes, MEMORY_SOURCE, Aedat2Options::default())
    }
}

impl<R: Read> Aedat2Reader<R> {
    /// Reads the header from `input` (named `source_name` in errors) and returns the reader,
    /// positioned at the first record.
    pub fn with_options(input: R, source_name: &str, options: Aedat2Options) -> Result<Self> {
        let mut input = BufReader::with_capacity(RECORDS_PER_READ * RECORD_BYTES, input);
        let header = header::read_header(&mut input, source_name)?;
        Ok(Self {
            input,
            source_name: source_name.to_owned(),
            offset: header.data_offset,
            header,
            options,
            stats: Aedat2Stats::default(),
            clock: TimestampUnwrapper::default(),
            start_us: None,
            first_raw_us: None,
            buf: vec![0; RECORDS_PER_READ * RECORD_BYTES],
            pending: None,
            done: false,
        })
    }

    /// The parsed text header.
    pub fn header(&self) -> &Aedat2Header {
        &self.header
    }

    /// Counters of everything read so far.
    pub fn stats(&self) -> Aedat2Stats {
        Aedat2Stats {
            timestamp_wraps: self.clock.wraps,
            timestamp_backsteps: self.clock.backsteps,
            ..self.stats
        }
    }

    /// Raw 32-bit timestamp of the first record (µs), once a record has been read.
    pub fn first_raw_timestamp_us(&self) -> Option<u32> {
        self.first_raw_us
    }

    /// µs to add to an emitted `t_us` to get µs since the Unix epoch:
    /// `creation_time_ms · 1000 + first raw timestamp`. `None` until the first record has been
    /// read, or when the header has no creation time.
    pub fn absolute_offset_us(&self) -> Option<u64> {
        let creation_ms = self.header.creation_time_ms?;
        Some(creation_ms.checked_mul(1000)? + u64::from(self.first_raw_us?))
    }

    /// Fills `buf` from the input; returns the bytes read (short only at end of stream).
    fn fill(&mut self) -> Result<usize> {
        let mut got = 0;
        while got < self.buf.len() {
            match self.input.read(&mut self.buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => {
                    return Err(AedatError::new(
                        &self.source_name,
                        self.offset + got as u64,
                        AedatErrorKind::Io(e),
                    ));
                }
            }
        }
        Ok(got)
    }

    /// Decodes one record into `out` (when it is an event to emit).
    #[inline]
    fn decode_record(&mut self, record: [u8; RECORD_BYTES], out: &mut Vec<Event>) {
        let [a0, a1, a2, a3, t0, t1, t2, t3] = record;
        let address = u32::from_be_bytes([a0, a1, a2, a3]);
        let raw_us = u32::from_be_bytes([t0, t1, t2, t3]);
        let t_abs = self.clock.unwrap(raw_us);
        let start = *self.start_us.get_or_insert(t_abs);
        self.first_raw_us.get_or_insert(raw_us);
        self.stats.records += 1;
        match decode_address(address, self.options.external_input_as_dvs) {
            AddressKind::Dvs { x, y, polarity } => {
                let t_us = t_abs.checked_sub(start).unwrap_or_else(|| {
                    self.stats.clamped_before_start += 1;
                    0
                });
                self.stats.dvs_events += 1;
                out.push(Event::new(t_us, x, y, polarity));
            }
            AddressKind::ExternalInput => self.stats.external_input_events += 1,
            AddressKind::ApsSample => self.stats.aps_samples += 1,
            AddressKind::ImuSample => self.stats.imu_samples += 1,
            AddressKind::OutOfRange => self.stats.out_of_range += 1,
        }
    }

    /// Appends the DVS events of the next run of records to `out`; returns how many were
    /// appended, 0 only at the end of the file.
    ///
    /// A truncated last record is reported as an error by the call after the one that returned
    /// the last complete events.
    pub fn read_batch(&mut self, out: &mut Vec<Event>) -> Result<usize> {
        if let Some(e) = self.pending.take() {
            return Err(e);
        }
        let before = out.len();
        while !self.done {
            let got = self.fill()?;
            let whole = got / RECORD_BYTES * RECORD_BYTES;
            for i in (0..whole).step_by(RECORD_BYTES) {
                let mut record = [0u8; RECORD_BYTES];
                record.copy_from_slice(&self.buf[i..i + RECORD_BYTES]);
                self.decode_record(record, out);
            }
            let record_offset = self.offset + whole as u64;
            self.offset += got as u64;
            if got < self.buf.len() {
                self.done = true;
                if got > whole {
                    let e = AedatError::new(
                        &self.source_name,
                        record_offset,
                        AedatErrorKind::Truncated {
                            what: "record",
                            got: (got - whole) as u64,
                            need: RECORD_BYTES as u64,
                        },
                    );
                    if out.len() == before {
                        return Err(e);
                    }
                    self.pending = Some(e);
                }
            }
            if out.len() > before {
                break;
            }
        }
        Ok(out.len() - before)
    }

    /// An iterator over the remaining events; it ends after the first error.
    pub fn events(self) -> Aedat2Events<R> {
        Aedat2Events {
            reader: self,
            batch: Vec::with_capacity(RECORDS_PER_READ),
            next: 0,
            failed: false,
        }
    }
}

/// Iterator over the events of an [`Aedat2Reader`] (see [`Aedat2Reader::events`]).
#[derive(Debug)]
pub struct Aedat2Events<R: Read> {
    reader: Aedat2Reader<R>,
    batch: Vec<Event>,
    next: usize,
    failed: bool,
}

impl<R: Read> Aedat2Events<R> {
    /// The reader (for its header, counters and time offset).
    pub fn reader(&self) -> &Aedat2Reader<R> {
        &self.reader
    }
}

impl<R: Read> Iterator for Aedat2Events<R> {
    type Item = Result<Event>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.next == self.batch.len() {
            if self.failed {
                return None;
            }
            self.batch.clear();
            self.next = 0;
            match self.reader.read_batch(&mut self.batch) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(e) => {
                    self.failed = true;
                    return Some(Err(e));
                }
            }
        }
        let event = self.batch.get(self.next).copied();
        self.next += 1;
        event.map(Ok)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Polarity;

    fn file_with(records: &[(u32, u32)], creation_ms: u64) -> Vec<u8> {
        let mut w = Aedat2Writer::new(Vec::new(), creation_ms).unwrap();
        for &(a, t) in records {
            w.write_raw(a, t).unwrap();
        }
        w.finish().unwrap()
    }

    fn read_all(bytes: &[u8], options: Aedat2Options) -> (Vec<Event>, Aedat2Stats, Option<u64>) {
        let mut r = Aedat2Reader::with_options(bytes, MEMORY_SOURCE, options).unwrap();
        let mut out = Vec::new();
        while r.read_batch(&mut out).unwrap() > 0 {}
        (out, r.stats(), r.absolute_offset_us())
    }

    #[test]
    fn decodes_events_counts_specials_and_offsets_time() {
        let on = encode_dvs_address(10, 20, Polarity::On).unwrap();
        let off = encode_dvs_address(345, 0, Polarity::Off).unwrap();
        let bytes = file_with(
            &[
                (1 << 31, 1000),               // APS sample: the stream start
                (on, 1005),                    //
                (1 << 10, 1006),               // external input
                ((1 << 31) | (3 << 10), 1007), // IMU
                (400 << 12, 1008),             // out of range
                (off, 990),                    // backstep before start → clamped
            ],
            1_700_000_000_000,
        );
        let (events, stats, offset) = read_all(&bytes, Aedat2Options::default());
        assert_eq!(
            events,
            vec![
                Event::new(5, 10, 20, Polarity::On),
                Event::new(0, 345, 0, Polarity::Off)
            ]
        );
        assert_eq!(offset, Some(1_700_000_000_000_000 + 1000));
        assert_eq!(
            stats,
            Aedat2Stats {
                records: 6,
                dvs_events: 2,
                external_input_events: 1,
                aps_samples: 1,
                imu_samples: 1,
                out_of_range: 1,
                timestamp_wraps: 0,
                timestamp_backsteps: 1,
                clamped_before_start: 1,
            }
        );
        let parity = Aedat2Options {
            external_input_as_dvs: true,
        };
        let (events, stats, _) = read_all(&bytes, parity);
        assert_eq!(events.len(), 3);
        assert_eq!(stats.external_input_events, 0);
        assert_eq!(events[1], Event::new(6, 345, 259, Polarity::Off));
    }

    #[test]
    fn unwraps_timestamp_wrap() {
        let a = encode_dvs_address(1, 1, Polarity::On).unwrap();
        let bytes = file_with(&[(a, u32::MAX - 1), (a, 3)], 0);
        let (events, stats, _) = read_all(&bytes, Aedat2Options::default());
        assert_eq!(events[1].t_us, 5);
        assert_eq!(stats.timestamp_wraps, 1);
    }

    #[test]
    fn truncated_record_is_reported_after_the_complete_events() {
        let a = encode_dvs_address(1, 1, Polarity::On).unwrap();
        let mut bytes = file_with(&[(a, 1), (a, 2)], 0);
        let data_start = bytes.len() - 16;
        bytes.truncate(bytes.len() - 3);
        let mut r = Aedat2Reader::from_bytes(&bytes).unwrap();
        let mut out = Vec::new();
        assert_eq!(r.read_batch(&mut out).unwrap(), 1);
        let e = r.read_batch(&mut out).unwrap_err();
        assert_eq!(e.offset, data_start as u64 + 8);
        assert_eq!(
            e.to_string(),
            format!(
                "<memory>: byte {}: truncated record (5 of 8 bytes)",
                data_start + 8
            )
        );
        assert_eq!(r.read_batch(&mut out).unwrap(), 0);
    }

    #[test]
    fn iterator_yields_all_events_and_stops_after_error() {
        let a = encode_dvs_address(3, 4, Polarity::Off).unwrap();
        let records: Vec<_> = (0..20_000).map(|t| (a, t)).collect();
        let mut bytes = file_with(&records, 0);
        let events: Vec<_> = Aedat2Reader::from_bytes(&bytes).unwrap().events().collect();
        assert_eq!(events.len(), 20_000);
        assert!(events.iter().all(|e| e.is_ok()));
        bytes.push(0);
        let events: Vec<_> = Aedat2Reader::from_bytes(&bytes).unwrap().events().collect();
        assert_eq!(events.len(), 20_001);
        assert!(events[20_000].is_err());
    }

    #[test]
    fn open_names_the_file() {
        let e = Aedat2Reader::open("/nonexistent/x.aedat").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/x.aedat: byte 0: I/O error"),
            "{e}"
        );
    }
}

//! Streaming reader for iniVation DV AEDAT 4.0 files.
//!
//! Layout: the signature `#!AER-DAT4.0\r\n`, an i32 (LE) header size and the IOHeader flatbuffer
//! (compression, data table position, stream description XML), then packets until the data
//! table (or the end of the file): i32 stream id, i32 payload size, payload. A payload
//! (decompressed when the file is LZ4-compressed) is a size-prefixed flatbuffer whose type
//! depends on the stream: polarity events (`EVTS`, decoded into [`Event`]s), frames (`FRME`),
//! IMU samples (`IMUS`) and triggers (`TRIG`), the last three counted.
//!
//! Event timestamps are kept as DV writes them: µs since the Unix epoch.

pub mod flatbuf;
mod header;
mod info;
mod packet;

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

pub use header::{AEDAT4_SIGNATURE, Aedat4Header, Compression, MAX_IO_HEADER_BYTES};
pub use info::{StreamInfo, StreamKind};
pub use packet::EVENT_BYTES;

use super::error::{AedatError, AedatErrorKind, MEMORY_SOURCE, Result};
use crate::events::Event;
use header::read_exact_at;

/// Largest packet payload accepted (compressed or not), bytes (64 MiB). DV cuts its streams
/// into packets of milliseconds: an event packet at the DAVIS346's 12 M events/s for 10 ms is
/// about 2 MB (16-byte events), a frame about 90 kB, so 64 MiB is far above any real packet
/// while bounding what one corrupt size field can make the reader buffer.
pub const MAX_PACKET_BYTES: u64 = 64 << 20;
/// Largest decompressed packet accepted, bytes (64 MiB, the same bound as
/// [`MAX_PACKET_BYTES`]): decompression stops one byte past it, so an LZ4 bomb costs at most
/// this much memory before the error.
pub const MAX_DECOMPRESSED_BYTES: u64 = 64 << 20;
/// Capacity the packet buffers keep between packets, bytes (4 MiB, twice the largest real
/// packet): a rare large packet does not pin its memory for the rest of the file.
pub const RETAINED_BUFFER_BYTES: usize = 4 << 20;

/// Counters of everything the reader has seen.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Aedat4Stats {
    /// Packets read, all streams.
    pub packets: u64,
    /// Packets read per stream id.
    pub packets_per_stream: BTreeMap<i32, u64>,
    /// Polarity events emitted.
    pub events: u64,
    /// Emitted ON events.
    pub on_events: u64,
    /// Events skipped because their pixel lies outside the 346 × 260 array.
    pub out_of_range: u64,
    /// Events skipped because their timestamp is negative.
    pub negative_timestamps: u64,
    /// Emitted events whose timestamp is smaller than the previous emitted one's.
    pub timestamp_backsteps: u64,
    /// APS frames (one per `FRME` packet).
    pub frames: u64,
    /// IMU samples.
    pub imu_samples: u64,
    /// Trigger events.
    pub triggers: u64,
    /// Packets of streams of another type (skipped).
    pub other_packets: u64,
}

/// Streaming AEDAT 4.0 reader over any byte stream.
#[derive(Debug)]
pub struct Aedat4Reader<R: Read> {
    input: BufReader<R>,
    source_name: String,
    header: Aedat4Header,
    stats: Aedat4Stats,
    /// Byte offset of the next packet header.
    offset: u64,
    compressed: Vec<u8>,
    payload: Vec<u8>,
    last_t_us: Option<u64>,
    done: bool,
}

impl Aedat4Reader<File> {
    /// Opens the file at `path`; errors name the file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let name = path.as_ref().display().to_string();
        let file = File::open(path.as_ref())
            .map_err(|e| AedatError::new(&name, 0, AedatErrorKind::Io(e)))?;
        Self::new(file, &name)
    }
}

impl<'a> Aedat4Reader<&'a [u8]> {
    /// A reader over an in-memory file (errors name it [`MEMORY_SOURCE`]).
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self> {
        Self::new(bytes, MEMORY_SOURCE)
    }
}

/// A packet's stream id, kind and payload position, as loaded by [`Aedat4Reader`].
#[derive(Debug, Clone, Copy)]
struct PacketHead {
    stream_id: i32,
    kind: StreamKind,
    /// Byte offset of the payload in the file.
    offset: u64,
}

impl<R: Read> Aedat4Reader<R> {
    /// Reads the header from `input` (named `source_name` in errors) and returns the reader,
    /// positioned at the first packet.
    pub fn new(input: R, source_name: &str) -> Result<Self> {
        let mut input = BufReader::with_capacity(1 << 16, input);
        let header = header::read_header(&mut input, source_name)?;
        Ok(Self {
            input,
            source_name: source_name.to_owned(),
            offset: header.data_offset,
            header,
            stats: Aedat4Stats::default(),
            compressed: Vec::new(),
            payload: Vec::new(),
            last_t_us: None,
            done: false,
        })
    }

    /// The parsed file header (compression, streams).
    pub fn header(&self) -> &Aedat4Header {
        &self.header
    }

    /// Counters of everything read so far.
    pub fn stats(&self) -> &Aedat4Stats {
        &self.stats
    }

    fn error(&self, offset: u64, kind: AedatErrorKind) -> AedatError {
        AedatError::new(&self.source_name, offset, kind)
    }

    /// Whether the packet area ends at the current offset; errors if a packet header would
    /// cross the data table.
    fn at_end_of_packets(&mut self) -> Result<bool> {
        match self.header.data_table_position {
            Some(table) if self.offset >= table => Ok(true),
            Some(table) if table - self.offset < 8 => Err(self.error(
                self.offset,
                AedatErrorKind::PacketCrossesDataTable { size: 8, table },
            )),
            Some(_) => Ok(false),
            None => {
                let at_eof = self
                    .input
                    .fill_buf()
                    .map_err(|e| {
                        AedatError::new(&self.source_name, self.offset, AedatErrorKind::Io(e))
                    })?
                    .is_empty();
                Ok(at_eof)
            }
        }
    }

    /// Reads the next packet into `self.payload` (decompressed); `None` at the end.
    fn load_packet(&mut self) -> Result<Option<PacketHead>> {
        if self.done || self.at_end_of_packets()? {
            self.done = true;
            return Ok(None);
        }
        let head_offset = self.offset;
        let mut head = [0u8; 8];
        read_exact_at(
            &mut self.input,
            &mut head,
            head_offset,
            "packet header",
            &self.source_name,
        )?;
        let [s0, s1, s2, s3, n0, n1, n2, n3] = head;
        let stream_id = i32::from_le_bytes([s0, s1, s2, s3]);
        let size = i32::from_le_bytes([n0, n1, n2, n3]);
        if size < 0 || size as u64 > MAX_PACKET_BYTES {
            return Err(self.error(
                head_offset + 4,
                AedatErrorKind::BadLength {
                    what: "packet size",
                    value: i64::from(size),
                    limit: MAX_PACKET_BYTES,
                },
            ));
        }
        let size = size as u64;
        let payload_offset = head_offset + 8;
        if let Some(table) = self.header.data_table_position
            && payload_offset + size > table
        {
            return Err(self.error(
                head_offset,
                AedatErrorKind::PacketCrossesDataTable { size, table },
            ));
        }
        let kind = self
            .header
            .stream(stream_id)
            .map(|s| s.kind)
            .ok_or_else(|| self.error(head_offset, AedatErrorKind::UnknownStream(stream_id)))?;
        self.compressed.clear();
        self.compressed.shrink_to(RETAINED_BUFFER_BYTES);
        (&mut self.input)
            .take(size)
            .read_to_end(&mut self.compressed)
            .map_err(|e| self.error(payload_offset, AedatErrorKind::Io(e)))?;
        if self.compressed.len() as u64 != size {
            return Err(self.error(
                payload_offset,
                AedatErrorKind::Truncated {
                    what: "packet payload",
                    got: self.compressed.len() as u64,
                    need: size,
                },
            ));
        }
        self.offset = payload_offset + size;
        self.decompress(stream_id, payload_offset)?;
        self.stats.packets += 1;
        *self.stats.packets_per_stream.entry(stream_id).or_default() += 1;
        Ok(Some(PacketHead {
            stream_id,
            kind,
            offset: payload_offset,
        }))
    }

    /// Decompresses `self.compressed` into `self.payload`.
    fn decompress(&mut self, stream_id: i32, payload_offset: u64) -> Result<()> {
        self.payload.clear();
        self.payload.shrink_to(RETAINED_BUFFER_BYTES);
        match self.header.compression {
            Compression::None => {
                core::mem::swap(&mut self.payload, &mut self.compressed);
                return Ok(());
            }
            Compression::Lz4 | Compression::Lz4High => {}
            other => {
                return Err(self.error(
                    payload_offset,
                    AedatErrorKind::UnsupportedCompression(format!("{other:?}")),
                ));
            }
        }
        let decoder = lz4_flex::frame::FrameDecoder::new(self.compressed.as_slice());
        let result = decoder
            .take(MAX_DECOMPRESSED_BYTES + 1)
            .read_to_end(&mut self.payload);
        let reason = match result {
            Ok(n) if n as u64 > MAX_DECOMPRESSED_BYTES => {
                format!("decompressed size exceeds {MAX_DECOMPRESSED_BYTES} bytes")
            }
            Ok(_) => return Ok(()),
            Err(e) => e.to_string(),
        };
        // Whatever the bomb made the buffer grow to is given back now.
        self.payload = Vec::new();
        Err(self.error(
            payload_offset,
            AedatErrorKind::Decompression { stream_id, reason },
        ))
    }

    /// Appends the polarity events of the next event packet(s) to `out`, counting the other
    /// packets it passes; returns how many were appended, 0 only at the end of the file.
    pub fn read_batch(&mut self, out: &mut Vec<Event>) -> Result<usize> {
        let before = out.len();
        while let Some(head) = self.load_packet()? {
            self.decode_packet(head, out)?;
            if out.len() > before {
                break;
            }
        }
        Ok(out.len() - before)
    }

    /// Decodes the loaded packet: events into `out`, other kinds into the counters.
    fn decode_packet(&mut self, head: PacketHead, out: &mut Vec<Event>) -> Result<()> {
        let kind_name = match head.kind {
            StreamKind::Events => "EVTS",
            StreamKind::Frames => "FRME",
            StreamKind::Imu => "IMUS",
            StreamKind::Triggers => "TRIG",
            StreamKind::Other => {
                self.stats.other_packets += 1;
                return Ok(());
            }
        };
        let result = match head.kind {
            StreamKind::Events => {
                packet::decode_events(&self.payload, out, &mut self.stats, &mut self.last_t_us)
            }
            StreamKind::Frames => {
                packet::check_frame(&self.payload).map(|()| self.stats.frames += 1)
            }
            StreamKind::Imu => {
                packet::count_imu(&self.payload).map(|n| self.stats.imu_samples += n)
            }
            StreamKind::Triggers => {
                packet::count_triggers(&self.payload).map(|n| self.stats.triggers += n)
            }
            StreamKind::Other => Ok(()),
        };
        result.map_err(|source| {
            self.error(
                head.offset,
                AedatErrorKind::Flatbuffer {
                    context: format!("stream {} {kind_name} packet", head.stream_id),
                    source,
                },
            )
        })
    }

    /// Reads all remaining packets, appending every event to `out` (convenience for small
    /// files and tests; large files should loop over [`Self::read_batch`]).
    pub fn read_to_end(&mut self, out: &mut Vec<Event>) -> Result<usize> {
        let before = out.len();
        while self.read_batch(out)? > 0 {}
        Ok(out.len() - before)
    }
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;

    /// Header end and IOHeader data-table position of the real test file.
    const HEADER_END: usize = 3_126;
    const DATA_TABLE_AT: usize = 54;

    /// The real file's LZ4 header (no data table) and one event packet holding an LZ4
    /// frame of `zeros` zero bytes.
    fn bomb(zeros: usize) -> Vec<u8> {
        let real = std::fs::read(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/aedat4/davis346.aedat4"
        ))
        .unwrap();
        let mut file = real[..HEADER_END].to_vec();
        file[DATA_TABLE_AT..DATA_TABLE_AT + 8].copy_from_slice(&(-1i64).to_le_bytes());
        let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
        let block = vec![0u8; 1 << 20];
        for _ in 0..zeros / block.len() {
            e.write_all(&block).unwrap();
        }
        e.write_all(&block[..zeros % block.len()]).unwrap();
        let payload = e.finish().unwrap();
        file.extend_from_slice(&0i32.to_le_bytes());
        file.extend_from_slice(&(payload.len() as i32).to_le_bytes());
        file.extend_from_slice(&payload);
        file
    }

    #[test]
    fn lz4_bomb_is_capped_and_its_buffer_released() {
        let file = bomb(MAX_DECOMPRESSED_BYTES as usize + (1 << 20));
        let mut r = Aedat4Reader::from_bytes(&file).unwrap();
        let e = r.read_batch(&mut Vec::new()).unwrap_err().to_string();
        assert!(
            e.starts_with("<memory>: byte 3134: ")
                && e.contains("decompressed size exceeds 67108864 bytes"),
            "{e}"
        );
        assert_eq!(r.payload.capacity(), 0);
        assert!(r.compressed.capacity() <= MAX_PACKET_BYTES as usize);
    }

    #[test]
    fn packet_size_over_the_limit_is_refused() {
        let mut file = bomb(0);
        let at = HEADER_END + 4;
        file[at..at + 4].copy_from_slice(&(MAX_PACKET_BYTES as i32 + 1).to_le_bytes());
        let mut r = Aedat4Reader::from_bytes(&file).unwrap();
        let e = r.read_batch(&mut Vec::new()).unwrap_err().to_string();
        assert!(e.contains("byte 3130") && e.contains("67108864"), "{e}");
    }
}

//! A streaming reader for ROS1 bag files (format v2.0), enough to pull the messages of chosen
//! topics: bag header, chunk (compression none, bz2, lz4), connection and message-data records.
//! Index records are skipped. Messages are handed out in file order.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::Path;

use super::error::{GroundTruthError, GroundTruthErrorKind, Location, Result};

/// The line that opens every v2.0 bag.
pub const ROSBAG_SIGNATURE: &[u8] = crate::formats::ROSBAG_SIGNATURE;
/// Largest record header or data accepted, bytes (1 GiB). Record buffers grow with the bytes
/// actually read, so a lying length costs at most the file's length; the limit stops a corrupt
/// length from making a pipe or a huge file look like one record.
pub const MAX_RECORD_BYTES: u64 = 1 << 30;
/// Largest decompressed chunk accepted, bytes (64 MiB), checked against the chunk's declared
/// `size` before decompressing and enforced while decompressing. `rosbag record` closes a chunk
/// once it passes 768 KiB (its default `--chunksize`), so a chunk exceeds that by at most one
/// message; 64 MiB covers any such message of the event-camera datasets (event arrays, images,
/// `/tf`) while keeping a compression bomb well under the memory of one evaluation worker.
pub const MAX_CHUNK_BYTES: u64 = 64 << 20;

const OP_MESSAGE_DATA: u8 = 0x02;
const OP_CHUNK: u8 = 0x05;
const OP_CONNECTION: u8 = 0x07;

/// A connection (topic + message type) declared by the bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Connection {
    /// Connection id used by message records.
    pub id: u32,
    /// Topic name, e.g. `/tf`.
    pub topic: String,
    /// Message type, e.g. `tf2_msgs/TFMessage` (empty when not declared).
    pub message_type: String,
}

/// Counters of a bag read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BagStats {
    /// Top-level records read.
    pub records: u64,
    /// Chunks decompressed.
    pub chunks: u64,
    /// Message records read (all topics).
    pub messages: u64,
    /// Message records handed to the caller (selected topics).
    pub selected_messages: u64,
    /// Message records whose connection had not been declared before them (skipped).
    pub unknown_connection_messages: u64,
}

/// Header fields of one record, `name → value bytes`.
struct RecordHeader<'a> {
    fields: Vec<(&'a str, &'a [u8])>,
}

impl<'a> RecordHeader<'a> {
    fn parse(bytes: &'a [u8]) -> core::result::Result<Self, String> {
        let mut fields = Vec::new();
        let mut rest = bytes;
        while !rest.is_empty() {
            let (len, tail) = split_u32(rest).ok_or("header field length cut short")?;
            let field = tail
                .get(..len as usize)
                .ok_or("header field runs past the header")?;
            rest = &tail[len as usize..];
            let eq = field
                .iter()
                .position(|&b| b == b'=')
                .ok_or("header field without '='")?;
            let name =
                core::str::from_utf8(&field[..eq]).map_err(|_| "header field name is not UTF-8")?;
            fields.push((name, &field[eq + 1..]));
        }
        Ok(Self { fields })
    }

    fn get(&self, name: &str) -> Option<&'a [u8]> {
        self.fields
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }

    fn op(&self) -> core::result::Result<u8, String> {
        match self.get("op") {
            Some([op]) => Ok(*op),
            _ => Err("record header without a 1-byte op field".into()),
        }
    }

    fn u32_field(&self, name: &str) -> core::result::Result<u32, String> {
        self.get(name)
            .and_then(|v| <[u8; 4]>::try_from(v).ok())
            .map(u32::from_le_bytes)
            .ok_or_else(|| format!("missing or malformed {name} field"))
    }

    fn string_field(&self, name: &str) -> core::result::Result<String, String> {
        let v = self
            .get(name)
            .ok_or_else(|| format!("missing {name} field"))?;
        String::from_utf8(v.to_vec()).map_err(|_| format!("{name} field is not UTF-8"))
    }
}

/// `(u32 LE, rest)` of a byte slice.
pub(crate) fn split_u32(bytes: &[u8]) -> Option<(u32, &[u8])> {
    let (head, rest) = bytes.split_first_chunk::<4>()?;
    Some((u32::from_le_bytes(*head), rest))
}

/// Streaming bag reader.
#[derive(Debug)]
pub struct BagReader<R: Read> {
    input: BufReader<R>,
    source_name: String,
    offset: u64,
    connections: HashMap<u32, Connection>,
    stats: BagStats,
}

impl BagReader<File> {
    /// Opens the bag at `path`; errors name the file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        let name = path.as_ref().display().to_string();
        let file = File::open(path.as_ref()).map_err(|e| {
            GroundTruthError::new(&name, Location::Byte(0), GroundTruthErrorKind::Io(e))
        })?;
        Self::new(file, &name)
    }
}

impl<R: Read> BagReader<R> {
    /// Checks the signature of `input` (named `source_name` in errors).
    pub fn new(input: R, source_name: &str) -> Result<Self> {
        let mut reader = Self {
            input: BufReader::new(input),
            source_name: source_name.to_owned(),
            offset: 0,
            connections: HashMap::new(),
            stats: BagStats::default(),
        };
        let mut signature = Vec::new();
        (&mut reader.input)
            .take(ROSBAG_SIGNATURE.len() as u64)
            .read_to_end(&mut signature)
            .map_err(|e| reader.error(0, GroundTruthErrorKind::Io(e)))?;
        if signature != ROSBAG_SIGNATURE {
            let found = String::from_utf8_lossy(&signature).into_owned();
            return Err(reader.error(0, GroundTruthErrorKind::BadSignature(found)));
        }
        reader.offset = signature.len() as u64;
        Ok(reader)
    }

    /// Counters so far.
    pub fn stats(&self) -> BagStats {
        self.stats
    }

    /// Connections declared so far.
    pub fn connections(&self) -> impl Iterator<Item = &Connection> {
        self.connections.values()
    }

    fn error(&self, offset: u64, kind: GroundTruthErrorKind) -> GroundTruthError {
        GroundTruthError::new(&self.source_name, Location::Byte(offset), kind)
    }

    /// Reads `n` bytes at the current offset, or a truncation error about `what`.
    fn read_block(&mut self, n: u64, what: &'static str) -> Result<Vec<u8>> {
        let mut buf = Vec::new();
        (&mut self.input)
            .take(n)
            .read_to_end(&mut buf)
            .map_err(|e| self.error(self.offset, GroundTruthErrorKind::Io(e)))?;
        if buf.len() as u64 != n {
            return Err(self.error(
                self.offset,
                GroundTruthErrorKind::Truncated {
                    what,
                    got: buf.len() as u64,
                    need: n,
                },
            ));
        }
        self.offset += n;
        Ok(buf)
    }

    /// Reads a u32 length prefix, checked against [`MAX_RECORD_BYTES`]; `None` at a clean end.
    fn read_len(&mut self, what: &'static str, eof_ok: bool) -> Result<Option<u64>> {
        let start = self.offset;
        let bytes = self.read_block(4, what);
        let bytes = match bytes {
            Ok(b) => b,
            Err(GroundTruthError {
                kind: GroundTruthErrorKind::Truncated { got: 0, .. },
                ..
            }) if eof_ok => return Ok(None),
            Err(e) => return Err(e),
        };
        let len = split_u32(&bytes).map_or(0, |(n, _)| u64::from(n));
        if len > MAX_RECORD_BYTES {
            return Err(self.error(
                start,
                GroundTruthErrorKind::BadRecord(format!("{what} {len} too large")),
            ));
        }
        Ok(Some(len))
    }

    /// Calls `on_message(connection, stamp_ns, data)` for every message on a topic for which
    /// `select(topic)` is true, in file order. An `Err` from the callback becomes an error at the
    /// message's offset.
    pub fn for_each_message(
        &mut self,
        select: impl Fn(&str) -> bool,
        mut on_message: impl FnMut(
            &Connection,
            u64,
            &[u8],
        ) -> core::result::Result<(), GroundTruthErrorKind>,
    ) -> Result<()> {
        loop {
            let record_offset = self.offset;
            let Some(header_len) = self.read_len("record header length", true)? else {
                return Ok(());
            };
            let header = self.read_block(header_len, "record header")?;
            let data_len = self.read_len("record data length", false)?.unwrap_or(0);
            let data_offset = self.offset;
            let data = self.read_block(data_len, "record data")?;
            self.stats.records += 1;
            let bad = |this: &Self, msg: String| {
                this.error(record_offset, GroundTruthErrorKind::BadRecord(msg))
            };
            let parsed = RecordHeader::parse(&header).map_err(|m| bad(self, m))?;
            match parsed.op().map_err(|m| bad(self, m))? {
                OP_CHUNK => {
                    let chunk = self.decompress_chunk(&parsed, &data, data_offset)?;
                    self.stats.chunks += 1;
                    self.walk_chunk(&chunk, data_offset, &select, &mut on_message)?;
                }
                op => self
                    .handle_record(op, &parsed, &data, &select, &mut on_message)
                    .map_err(|k| self.error(record_offset, k))?,
            }
        }
    }

    /// Decompressed contents of a chunk record.
    fn decompress_chunk(
        &self,
        header: &RecordHeader<'_>,
        data: &[u8],
        offset: u64,
    ) -> Result<Vec<u8>> {
        let fail = |kind| self.error(offset, kind);
        let compression = header
            .string_field("compression")
            .map_err(|m| fail(GroundTruthErrorKind::BadRecord(m)))?;
        let size = u64::from(
            header
                .u32_field("size")
                .map_err(|m| fail(GroundTruthErrorKind::BadRecord(m)))?,
        );
        if size > MAX_CHUNK_BYTES {
            return Err(fail(GroundTruthErrorKind::Decompression(format!(
                "{compression}: declared size {size} exceeds the limit of {MAX_CHUNK_BYTES} bytes"
            ))));
        }
        let mut out = Vec::new();
        let result = match compression.as_str() {
            "none" => return Ok(data.to_vec()),
            "bz2" => bzip2::read::BzDecoder::new(data)
                .take(size + 1)
                .read_to_end(&mut out),
            "lz4" => lz4_flex::frame::FrameDecoder::new(data)
                .take(size + 1)
                .read_to_end(&mut out),
            _ => {
                return Err(fail(GroundTruthErrorKind::UnsupportedCompression(
                    compression,
                )));
            }
        };
        result.map_err(|e| {
            fail(GroundTruthErrorKind::Decompression(format!(
                "{compression}: {e}"
            )))
        })?;
        if out.len() as u64 != size {
            return Err(fail(GroundTruthErrorKind::Decompression(format!(
                "{compression}: {} bytes instead of the declared {size}",
                out.len()
            ))));
        }
        Ok(out)
    }

    /// The records inside a decompressed chunk.
    fn walk_chunk(
        &mut self,
        chunk: &[u8],
        chunk_offset: u64,
        select: &impl Fn(&str) -> bool,
        on_message: &mut impl FnMut(
            &Connection,
            u64,
            &[u8],
        ) -> core::result::Result<(), GroundTruthErrorKind>,
    ) -> Result<()> {
        let mut pos = 0usize;
        while pos < chunk.len() {
            let at = pos;
            let fail = |this: &Self, kind: GroundTruthErrorKind| {
                let kind = match kind {
                    GroundTruthErrorKind::BadRecord(m) => {
                        GroundTruthErrorKind::BadRecord(format!("chunk byte {at}: {m}"))
                    }
                    GroundTruthErrorKind::BadMessage(m) => {
                        GroundTruthErrorKind::BadMessage(format!("chunk byte {at}: {m}"))
                    }
                    other => other,
                };
                this.error(chunk_offset, kind)
            };
            let mut take = |what: &str| -> core::result::Result<&[u8], GroundTruthErrorKind> {
                let rest = chunk.get(pos..).unwrap_or_default();
                let (len, tail) = split_u32(rest).ok_or_else(|| {
                    GroundTruthErrorKind::BadRecord(format!("{what} length cut short"))
                })?;
                let block = tail.get(..len as usize).ok_or_else(|| {
                    GroundTruthErrorKind::BadRecord(format!("{what} runs past the chunk"))
                })?;
                pos += 4 + len as usize;
                Ok(block)
            };
            let header = take("record header").map_err(|k| fail(self, k))?;
            let data = take("record data").map_err(|k| fail(self, k))?;
            let parsed = RecordHeader::parse(header)
                .map_err(|m| fail(self, GroundTruthErrorKind::BadRecord(m)))?;
            let op = parsed
                .op()
                .map_err(|m| fail(self, GroundTruthErrorKind::BadRecord(m)))?;
            self.handle_record(op, &parsed, data, select, on_message)
                .map_err(|k| fail(self, k))?;
        }
        Ok(())
    }

    /// A connection or message record (others are skipped).
    fn handle_record(
        &mut self,
        op: u8,
        header: &RecordHeader<'_>,
        data: &[u8],
        select: &impl Fn(&str) -> bool,
        on_message: &mut impl FnMut(
            &Connection,
            u64,
            &[u8],
        ) -> core::result::Result<(), GroundTruthErrorKind>,
    ) -> core::result::Result<(), GroundTruthErrorKind> {
        match op {
            OP_CONNECTION => {
                let id = header
                    .u32_field("conn")
                    .map_err(GroundTruthErrorKind::BadRecord)?;
                let topic = header
                    .string_field("topic")
                    .map_err(GroundTruthErrorKind::BadRecord)?;
                let fields = RecordHeader::parse(data).map_err(GroundTruthErrorKind::BadRecord)?;
                let message_type = fields.string_field("type").unwrap_or_default();
                self.connections.insert(
                    id,
                    Connection {
                        id,
                        topic,
                        message_type,
                    },
                );
            }
            OP_MESSAGE_DATA => {
                self.stats.messages += 1;
                let id = header
                    .u32_field("conn")
                    .map_err(GroundTruthErrorKind::BadRecord)?;
                let time = header
                    .get("time")
                    .and_then(|v| <[u8; 8]>::try_from(v).ok())
                    .ok_or_else(|| {
                        GroundTruthErrorKind::BadRecord("missing or malformed time field".into())
                    })?;
                let sec = u64::from(u32::from_le_bytes([time[0], time[1], time[2], time[3]]));
                let nsec = u64::from(u32::from_le_bytes([time[4], time[5], time[6], time[7]]));
                let Some(connection) = self.connections.get(&id) else {
                    self.stats.unknown_connection_messages += 1;
                    return Ok(());
                };
                if select(&connection.topic) {
                    self.stats.selected_messages += 1;
                    on_message(connection, sec * 1_000_000_000 + nsec, data)?;
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// The integration tests' bag builder, shared with the unit tests rather than copied.
#[cfg(test)]
#[allow(dead_code)]
#[path = "../../../tests/common/rosbag.rs"]
mod test_bag;

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;
    use test_bag::{field, record};

    /// A bag of one LZ4 chunk that decompresses to `zeros` zero bytes but declares `size`.
    fn lz4_bomb(zeros: usize, size: u32) -> Vec<u8> {
        let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
        let block = vec![0u8; 1 << 20];
        for _ in 0..zeros / block.len() {
            e.write_all(&block).unwrap();
        }
        e.write_all(&block[..zeros % block.len()]).unwrap();
        let data = e.finish().unwrap();
        let mut bag = ROSBAG_SIGNATURE.to_vec();
        bag.extend(record(
            &[
                field("op", &[OP_CHUNK]),
                field("compression", b"lz4"),
                field("size", &size.to_le_bytes()),
            ],
            &data,
        ));
        bag
    }

    fn first_error(bag: &[u8]) -> String {
        let mut r = BagReader::new(bag, "bomb.bag").unwrap();
        r.for_each_message(|_| true, |_, _, _| Ok(()))
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn declared_chunk_size_over_the_limit_is_refused_before_decompressing() {
        let e = first_error(&lz4_bomb(1000, u32::MAX));
        assert_eq!(
            e,
            "bomb.bag: byte 61: chunk decompression failed: lz4: declared size 4294967295 \
             exceeds the limit of 67108864 bytes"
        );
    }

    #[test]
    fn chunk_decompressing_past_its_declared_size_stops_there() {
        // Declares 1 MiB (under the limit) but holds a 40 MiB bomb: decoding stops after
        // 1 MiB + 1 byte.
        let e = first_error(&lz4_bomb(40 << 20, 1 << 20));
        assert!(
            e.contains("lz4: 1048577 bytes instead of the declared 1048576"),
            "{e}"
        );
    }
}

//! Reading a recording back.

use std::io::{ErrorKind, Read};

use super::{
    BIAS_WRITE_BYTES, GAP_BYTES, GAP_ELAPSED_UNKNOWN, HEADER_BYTES, KIND_BIAS_WRITE, KIND_GAP,
    KIND_TRANSFER, MAGIC, MAX_RECORD_BYTES, MIN_VERSION, RECORD_HEADER_BYTES, RecordingError,
    VERSION,
};
use crate::davis346::bias::BiasAddress;
use crate::davis346::wire::StreamGap;

/// One record, owned (what the iterator yields).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Record {
    /// The bytes of one bulk transfer.
    Transfer(Vec<u8>),
    /// `bias` was set to `word` at device time `t_us` µs.
    BiasWrite {
        /// Device time, µs.
        t_us: u64,
        /// The bias.
        bias: BiasAddress,
        /// The word written.
        word: u16,
    },
    /// The host lost this much just before the next transfer (version 2).
    Gap(StreamGap),
}

/// One record read into a caller's buffer (no allocation per record).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordRef<'a> {
    /// The bytes of one bulk transfer.
    Transfer(&'a [u8]),
    /// A bias write.
    BiasWrite {
        /// Device time, µs.
        t_us: u64,
        /// The bias.
        bias: BiasAddress,
        /// The word written.
        word: u16,
    },
    /// The host lost this much just before the next transfer (version 2).
    Gap(StreamGap),
}

/// Reads a recording from any [`Read`] (wrap files in a `BufReader`).
#[derive(Debug)]
pub struct RecordingReader<R: Read> {
    input: R,
    offset: u64,
    buf: Vec<u8>,
    failed: bool,
    version: u16,
}

/// Reads exactly `buf.len()` bytes; `Ok(n)` with `n < len` only at end of input.
fn read_full<R: Read>(input: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut n = 0;
    while n < buf.len() {
        match input.read(buf.get_mut(n..).unwrap_or(&mut [])) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(n)
}

impl<R: Read> RecordingReader<R> {
    /// Reads and checks the header.
    pub fn new(mut input: R) -> Result<Self, RecordingError> {
        let mut h = [0u8; HEADER_BYTES];
        let n = read_full(&mut input, &mut h)
            .map_err(|source| RecordingError::Io { offset: 0, source })?;
        if !h[..n.min(8)].iter().eq(MAGIC[..n.min(8)].iter()) {
            return Err(RecordingError::BadMagic);
        }
        if n < HEADER_BYTES {
            return Err(RecordingError::Truncated {
                offset: n as u64,
                what: format!("file header needs {HEADER_BYTES} bytes"),
            });
        }
        let version = u16::from_le_bytes([h[8], h[9]]);
        if !(MIN_VERSION..=VERSION).contains(&version) {
            return Err(RecordingError::UnsupportedVersion {
                found: version,
                supported: VERSION,
                oldest: MIN_VERSION,
            });
        }
        let flags = u16::from_le_bytes([h[10], h[11]]);
        if flags != 0 {
            return Err(RecordingError::UnsupportedFlags { flags });
        }
        Ok(Self {
            input,
            offset: HEADER_BYTES as u64,
            buf: Vec::new(),
            failed: false,
            version,
        })
    }

    /// The file's format version ([`MIN_VERSION`] ..= [`VERSION`]).
    pub fn version(&self) -> u16 {
        self.version
    }

    /// Offset of the next record, bytes from the start of the file.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// The next record, its payload in `buf` (reused across calls); `Ok(None)` at a clean end.
    pub fn next_into<'b>(
        &mut self,
        buf: &'b mut Vec<u8>,
    ) -> Result<Option<RecordRef<'b>>, RecordingError> {
        let at = self.offset;
        let mut head = [0u8; RECORD_HEADER_BYTES];
        let io = |source| RecordingError::Io { offset: at, source };
        let n = read_full(&mut self.input, &mut head).map_err(io)?;
        if n == 0 {
            return Ok(None);
        }
        if n < RECORD_HEADER_BYTES {
            return Err(RecordingError::Truncated {
                offset: at,
                what: format!("record header needs {RECORD_HEADER_BYTES} bytes, {n} present"),
            });
        }
        let kind = head[0];
        let length = u32::from_le_bytes([head[1], head[2], head[3], head[4]]);
        let name = match kind {
            KIND_TRANSFER => "transfer",
            KIND_BIAS_WRITE => "bias-write",
            KIND_GAP if self.version >= 2 => "gap",
            KIND_GAP => {
                return Err(RecordingError::KindNeedsVersion {
                    kind,
                    offset: at,
                    name: "gap",
                    needs: 2,
                });
            }
            _ => return Err(RecordingError::UnknownKind { kind, offset: at }),
        };
        if length > MAX_RECORD_BYTES {
            return Err(RecordingError::BadLength {
                offset: at,
                length,
                reason: "more than the 16 MiB record limit",
            });
        }
        if kind == KIND_BIAS_WRITE && length as usize != BIAS_WRITE_BYTES {
            return Err(RecordingError::BadLength {
                offset: at,
                length,
                reason: "a bias-write record has 11 payload bytes",
            });
        }
        if kind == KIND_GAP && length as usize != GAP_BYTES {
            return Err(RecordingError::BadLength {
                offset: at,
                length,
                reason: "a gap record has 24 payload bytes",
            });
        }
        buf.clear();
        buf.resize(length as usize, 0);
        let got = read_full(&mut self.input, buf).map_err(io)?;
        if got < length as usize {
            return Err(RecordingError::Truncated {
                offset: at,
                what: format!("{name} record needs {length} payload bytes, {got} present"),
            });
        }
        self.offset += (RECORD_HEADER_BYTES + length as usize) as u64;
        if kind == KIND_TRANSFER {
            return Ok(Some(RecordRef::Transfer(buf)));
        }
        let u64_at = |i: usize| {
            let mut b = [0u8; 8];
            if let Some(s) = buf.get(i..i + 8) {
                b.copy_from_slice(s);
            }
            u64::from_le_bytes(b)
        };
        if kind == KIND_GAP {
            let elapsed = u64_at(16);
            return Ok(Some(RecordRef::Gap(StreamGap {
                transfers: u64_at(0),
                bytes: u64_at(8),
                elapsed_us: (elapsed != GAP_ELAPSED_UNKNOWN).then_some(elapsed),
            })));
        }
        let mut t = [0u8; 8];
        t.copy_from_slice(buf.get(..8).unwrap_or(&[0; 8]));
        let address = buf.get(8).copied().unwrap_or(0);
        let word = u16::from_le_bytes([
            buf.get(9).copied().unwrap_or(0),
            buf.get(10).copied().unwrap_or(0),
        ]);
        let bias = BiasAddress::from_addr(address).ok_or(RecordingError::UnknownBias {
            offset: at,
            address,
        })?;
        Ok(Some(RecordRef::BiasWrite {
            t_us: u64::from_le_bytes(t),
            bias,
            word,
        }))
    }
}

impl<R: Read> Iterator for RecordingReader<R> {
    type Item = Result<Record, RecordingError>;

    /// The next record, owned; after an error the iteration ends.
    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        let mut buf = core::mem::take(&mut self.buf);
        let item = match self.next_into(&mut buf) {
            Ok(None) => None,
            Ok(Some(RecordRef::Transfer(b))) => Some(Ok(Record::Transfer(b.to_vec()))),
            Ok(Some(RecordRef::BiasWrite { t_us, bias, word })) => {
                Some(Ok(Record::BiasWrite { t_us, bias, word }))
            }
            Ok(Some(RecordRef::Gap(g))) => Some(Ok(Record::Gap(g))),
            Err(e) => {
                self.failed = true;
                Some(Err(e))
            }
        };
        self.buf = buf;
        item
    }
}

//! Writing a recording.

use std::io::Write;

use super::{
    BIAS_WRITE_BYTES, GAP_BYTES, GAP_ELAPSED_UNKNOWN, HEADER_BYTES, KIND_BIAS_WRITE, KIND_GAP,
    KIND_TRANSFER, MAGIC, MAX_RECORD_BYTES, RECORD_HEADER_BYTES, RecordingError, VERSION,
};
use crate::davis346::bias::BiasAddress;
use crate::davis346::wire::StreamGap;

/// Writes a recording to any [`Write`] (wrap files in a `BufWriter`).
#[derive(Debug)]
pub struct RecordingWriter<W: Write> {
    out: W,
    offset: u64,
}

impl<W: Write> RecordingWriter<W> {
    /// Writes the header to `out`.
    pub fn new(out: W) -> Result<Self, RecordingError> {
        let mut w = Self { out, offset: 0 };
        let mut header = [0u8; HEADER_BYTES];
        header[..8].copy_from_slice(&MAGIC);
        header[8..10].copy_from_slice(&VERSION.to_le_bytes());
        w.put(&header)?;
        Ok(w)
    }

    fn put(&mut self, bytes: &[u8]) -> Result<(), RecordingError> {
        self.out
            .write_all(bytes)
            .map_err(|source| RecordingError::Io {
                offset: self.offset,
                source,
            })?;
        self.offset += bytes.len() as u64;
        Ok(())
    }

    fn record(&mut self, kind: u8, payload: &[u8]) -> Result<(), RecordingError> {
        let length = u32::try_from(payload.len())
            .ok()
            .filter(|&l| l <= MAX_RECORD_BYTES)
            .ok_or(RecordingError::BadLength {
                offset: self.offset,
                length: payload.len().min(u32::MAX as usize) as u32,
                reason: "payload larger than the 16 MiB record limit",
            })?;
        let mut head = [0u8; RECORD_HEADER_BYTES];
        head[0] = kind;
        head[1..5].copy_from_slice(&length.to_le_bytes());
        self.put(&head)?;
        self.put(payload)
    }

    /// Appends one bulk transfer, bytes as received.
    pub fn write_transfer(&mut self, bytes: &[u8]) -> Result<(), RecordingError> {
        self.record(KIND_TRANSFER, bytes)
    }

    /// Appends a bias write: `bias` set to `word` at device time `t_us` µs.
    pub fn write_bias(
        &mut self,
        t_us: u64,
        bias: BiasAddress,
        word: u16,
    ) -> Result<(), RecordingError> {
        let mut p = [0u8; BIAS_WRITE_BYTES];
        p[..8].copy_from_slice(&t_us.to_le_bytes());
        p[8] = bias.addr();
        p[9..11].copy_from_slice(&word.to_le_bytes());
        self.record(KIND_BIAS_WRITE, &p)
    }

    /// Appends a gap record: `gap` was lost by the host just before the next transfer. An
    /// elapsed time of [`GAP_ELAPSED_UNKNOWN`] is stored as unknown.
    pub fn write_gap(&mut self, gap: StreamGap) -> Result<(), RecordingError> {
        let mut p = [0u8; GAP_BYTES];
        p[..8].copy_from_slice(&gap.transfers.to_le_bytes());
        p[8..16].copy_from_slice(&gap.bytes.to_le_bytes());
        let elapsed = gap.elapsed_us.unwrap_or(GAP_ELAPSED_UNKNOWN);
        p[16..24].copy_from_slice(&elapsed.to_le_bytes());
        self.record(KIND_GAP, &p)
    }

    /// Bytes written so far.
    pub fn bytes_written(&self) -> u64 {
        self.offset
    }

    /// Flushes and returns the underlying writer.
    pub fn finish(mut self) -> Result<W, RecordingError> {
        self.out.flush().map_err(|source| RecordingError::Io {
            offset: self.offset,
            source,
        })?;
        Ok(self.out)
    }
}

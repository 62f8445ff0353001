//! [`FileSource`]: an event file — jAER AEDAT 2.0, DV AEDAT 4.0 or a fastslow recording
//! (`fastslow record`), detected by [`formats::detect`] — streamed as an [`EventSource`], so it can be
//! replayed through the emulated camera into the real-time pipeline, paced in real time or as
//! fast as the pipeline takes it (the pacing is the emulator's, [`Pacing`]).
//!
//! The file is read one batch at a time (dataset files are gigabytes): memory stays bounded by
//! one decoder batch. Timestamps are shifted so that the first event is at 0 µs and clamped to
//! be non-decreasing (the [`EventSource`] contract); clamps are counted. A read error mid-file
//! ends the replay and is kept in the shared [`ReplayStatus`].
//!
//! [`Pacing`]: crate::davis346::emulated::Pacing

use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

use crate::davis346::bias::BiasAddress;
use crate::davis346::wire::{Decoder, DecoderConfig, Sideband};
use crate::events::Event;
use crate::formats::aedat::{Aedat2Reader, Aedat4Reader};
use crate::formats::recording::{RecordRef, RecordingReader};
use crate::formats::{self, Format};
use crate::source::EventSource;

/// An event file could not be opened or read; the message names the file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {what}")]
pub struct FileSourceError {
    /// The file.
    pub path: String,
    /// What failed (with the byte offset where the reader knows it).
    pub what: String,
}

impl FileSourceError {
    fn new(path: &Path, what: impl ToString) -> Self {
        Self {
            path: path.display().to_string(),
            what: what.to_string(),
        }
    }
}

/// Progress of a replay, shared between the source (in the emulator's thread) and its owner.
#[derive(Debug, Default)]
pub struct ReplayStatus {
    events: AtomicU64,
    clamped: AtomicU64,
    finished: AtomicBool,
    error: Mutex<Option<String>>,
}

impl ReplayStatus {
    /// Events handed to the camera so far.
    pub fn events(&self) -> u64 {
        self.events.load(Ordering::Acquire)
    }

    /// Events whose timestamp went backwards and was raised to the previous one's.
    pub fn clamped_timestamps(&self) -> u64 {
        self.clamped.load(Ordering::Acquire)
    }

    /// True once every event of the file has been handed to the camera (or a read failed).
    pub fn is_finished(&self) -> bool {
        self.finished.load(Ordering::Acquire)
    }

    /// The read error that ended the replay early, if any (one line naming the file).
    pub fn error(&self) -> Option<String> {
        self.error.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

/// Reads the next batch of events; 0 at the end.
trait BatchReader: Send {
    fn read_batch(&mut self, out: &mut Vec<Event>) -> Result<usize, String>;
}

impl<R: Read + Send> BatchReader for Aedat2Reader<R> {
    fn read_batch(&mut self, out: &mut Vec<Event>) -> Result<usize, String> {
        Aedat2Reader::read_batch(self, out).map_err(|e| e.to_string())
    }
}

impl<R: Read + Send> BatchReader for Aedat4Reader<R> {
    fn read_batch(&mut self, out: &mut Vec<Event>) -> Result<usize, String> {
        Aedat4Reader::read_batch(self, out).map_err(|e| e.to_string())
    }
}

/// A fastslow recording, decoded one USB transfer at a time.
struct RecordingBatches {
    path: PathBuf,
    reader: RecordingReader<BufReader<File>>,
    decoder: Decoder,
    sideband: Sideband,
    buf: Vec<u8>,
}

impl BatchReader for RecordingBatches {
    fn read_batch(&mut self, out: &mut Vec<Event>) -> Result<usize, String> {
        let before = out.len();
        while out.len() == before {
            let at = self.reader.offset();
            let record = self
                .reader
                .next_into(&mut self.buf)
                .map_err(|e| format!("{}: byte {at}: {e}", self.path.display()))?;
            match record {
                None => break,
                Some(RecordRef::Transfer(bytes)) => {
                    self.decoder.decode(bytes, out, &mut self.sideband);
                    for frame in self.sideband.frames.drain(..) {
                        self.decoder.recycle_frame(frame);
                    }
                    self.sideband.clear();
                }
                // Data lost while recording: resynchronise as the live driver did.
                Some(RecordRef::Gap(gap)) => self.decoder.note_loss(gap),
                Some(RecordRef::BiasWrite { .. }) => {}
            }
        }
        Ok(out.len() - before)
    }
}

/// The format of the event file at `path`, by signature: a fastslow recording, AEDAT 2.0 or
/// AEDAT 4.0. Anything else (including another of [`Format`]'s formats) is an error naming the
/// signatures expected. Raw camera bytes are not accepted: they carry no clock to replay by
/// and no signature to tell them from a corrupt file.
pub fn detect_event_file(path: &Path) -> Result<Format, FileSourceError> {
    let mut file = File::open(path).map_err(|e| FileSourceError::new(path, e))?;
    let head = formats::read_head(&mut file).map_err(|e| FileSourceError::new(path, e))?;
    match formats::detect(&head) {
        Some(f @ (Format::Recording | Format::Aedat2 | Format::Aedat4)) => Ok(f),
        _ => Err(FileSourceError::new(
            path,
            formats::refusal(&head, &[Format::Recording, Format::Aedat2, Format::Aedat4]),
        )),
    }
}

/// An event file streamed as an event source (played once).
pub struct FileSource {
    format: Format,
    reader: Box<dyn BatchReader>,
    batch: Vec<Event>,
    next: usize,
    /// Time of the first event in the file's clock, µs.
    t0_us: Option<u64>,
    /// Last emitted timestamp (after shifting), µs.
    last_us: u64,
    exhausted: bool,
    status: Arc<ReplayStatus>,
    bias_writes: u64,
}

impl std::fmt::Debug for FileSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FileSource")
            .field("format", &self.format)
            .field("status", &self.status)
            .finish_non_exhaustive()
    }
}

impl FileSource {
    /// Opens the event file at `path` (format detected by [`detect_event_file`]); errors name
    /// the file.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, FileSourceError> {
        let path = path.as_ref();
        let format = detect_event_file(path)?;
        let reader: Box<dyn BatchReader> = match format {
            Format::Aedat2 => {
                Box::new(Aedat2Reader::open(path).map_err(|e| FileSourceError::new(path, e))?)
            }
            Format::Aedat4 => {
                Box::new(Aedat4Reader::open(path).map_err(|e| FileSourceError::new(path, e))?)
            }
            // Format::Recording, the one other format `detect_event_file` returns.
            _ => {
                let file = File::open(path).map_err(|e| FileSourceError::new(path, e))?;
                let reader = RecordingReader::new(BufReader::new(file))
                    .map_err(|e| FileSourceError::new(path, e))?;
                Box::new(RecordingBatches {
                    path: path.to_path_buf(),
                    reader,
                    decoder: Decoder::new(DecoderConfig::default()),
                    sideband: Sideband::with_capacity(0, 0),
                    buf: Vec::new(),
                })
            }
        };
        Ok(Self {
            format,
            reader,
            batch: Vec::with_capacity(16_384),
            next: 0,
            t0_us: None,
            last_us: 0,
            exhausted: false,
            status: Arc::new(ReplayStatus::default()),
            bias_writes: 0,
        })
    }

    /// The detected format.
    pub fn format(&self) -> Format {
        self.format
    }

    /// The shared progress of this replay (keep a clone to watch it from another thread).
    pub fn status(&self) -> Arc<ReplayStatus> {
        self.status.clone()
    }

    /// Bias writes the replay was told about (a file cannot react to them).
    pub fn bias_writes(&self) -> u64 {
        self.bias_writes
    }

    /// Reads the next batch, shifted to start at 0 and made non-decreasing; false at the end.
    fn refill(&mut self) -> bool {
        self.batch.clear();
        self.next = 0;
        match self.reader.read_batch(&mut self.batch) {
            Ok(0) => false,
            Ok(_) => {
                let t0 = *self
                    .t0_us
                    .get_or_insert(self.batch.first().map_or(0, |e| e.t_us));
                let mut clamped = 0;
                for e in &mut self.batch {
                    let t = e.t_us.saturating_sub(t0);
                    if t < self.last_us {
                        clamped += 1;
                    }
                    self.last_us = self.last_us.max(t);
                    e.t_us = self.last_us;
                }
                self.status.clamped.fetch_add(clamped, Ordering::AcqRel);
                true
            }
            Err(e) => {
                *self.status.error.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                false
            }
        }
    }
}

impl EventSource for FileSource {
    fn produce(&mut self, until_us: u64, out: &mut Vec<Event>) -> bool {
        loop {
            let rest = self.batch.get(self.next..).unwrap_or(&[]);
            let n = rest.partition_point(|e| e.t_us < until_us);
            out.extend_from_slice(&rest[..n]);
            self.next += n;
            self.status.events.fetch_add(n as u64, Ordering::AcqRel);
            if self.next < self.batch.len() {
                return true;
            }
            if self.exhausted {
                return false;
            }
            if !self.refill() {
                self.exhausted = true;
                self.status.finished.store(true, Ordering::Release);
                return false;
            }
        }
    }

    fn apply_bias(&mut self, _t_us: u64, _bias: BiasAddress, _word: u16) {
        self.bias_writes += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Polarity;
    use crate::formats::aedat::Aedat2Writer;

    #[test]
    fn an_aedat2_file_streams_from_zero_in_order() {
        let path =
            std::env::temp_dir().join(format!("fastslow-file-source-{}.aedat", std::process::id()));
        let mut w = Aedat2Writer::new(File::create(&path).unwrap(), 1_700_000_000_000).unwrap();
        for (i, t) in [1000u32, 1010, 1005, 3000].into_iter().enumerate() {
            w.write_event(&Event::new(u64::from(t), i as u16, 2, Polarity::On))
                .unwrap();
        }
        w.finish().unwrap();
        let mut s = FileSource::open(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(s.format(), Format::Aedat2);
        let status = s.status();
        let mut out = Vec::new();
        assert!(s.produce(11, &mut out));
        assert_eq!(out.iter().map(|e| e.t_us).collect::<Vec<_>>(), [0, 10, 10]);
        assert!(!status.is_finished());
        assert!(!s.produce(5000, &mut out));
        assert_eq!(out.len(), 4);
        assert_eq!(out[3].t_us, 2000);
        assert!(status.is_finished());
        assert_eq!(status.events(), 4);
        assert_eq!(status.clamped_timestamps(), 1);
        assert!(status.error().is_none());
    }

    #[test]
    fn a_missing_or_foreign_file_is_named() {
        let e = FileSource::open("/nonexistent/x.aedat").unwrap_err();
        assert!(e.to_string().starts_with("/nonexistent/x.aedat: "), "{e}");
        let path =
            std::env::temp_dir().join(format!("fastslow-file-source-{}.txt", std::process::id()));
        std::fs::write(&path, b"hello, world").unwrap();
        let e = FileSource::open(&path).unwrap_err();
        std::fs::remove_file(&path).unwrap();
        let msg = e.to_string();
        assert!(msg.starts_with(&path.display().to_string()), "{e}");
        assert!(
            msg.ends_with(r##": offset 0: unknown signature "hello, world"; expected fastslow recording ("FSLOWRAW"), AEDAT 2.0 ("#!AER-DAT2.0") or AEDAT 4.0 ("#!AER-DAT4.0")"##),
            "{e}"
        );
        // A known format that carries no events is named as what it is.
        std::fs::write(&path, b"\x93NUMPY\x01\x00").unwrap();
        let e = FileSource::open(&path).unwrap_err();
        std::fs::remove_file(&path).unwrap();
        assert!(
            e.to_string()
                .contains("offset 0: a NumPy .npy file; expected "),
            "{e}"
        );
    }
}

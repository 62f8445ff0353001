//! Events across the boundary, and recordings (AEDAT 2.0, AEDAT 4.0, fastslow raw) read into
//! event arrays with the timestamps `fastslow decode` prints.

use std::fs::File;
use std::io::{BufReader, BufWriter, Read};
use std::path::PathBuf;

use fastslow::davis346::wire::{Decoder, DecoderConfig, Sideband};
use fastslow::events::{Event, Polarity};
use fastslow::formats::aedat::{Aedat2Options, Aedat2Reader, Aedat2Writer, Aedat4Reader};
use fastslow::formats::recording::{RecordRef, RecordingReader};
use fastslow::formats::{self, Format};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::err;

/// Bytes of one event record in an event array (the layout of [`Event`]).
pub const EVENT_BYTES: usize = 16;

/// Events converted per chunk when reading an event array (bounded scratch).
const CHUNK_EVENTS: usize = 1 << 16;

/// Writes `events` into `out` (`events.len() × 16` bytes) in the event-array layout.
pub fn write_event_bytes(events: &[Event], out: &mut [u8]) {
    for (e, rec) in events.iter().zip(out.chunks_exact_mut(EVENT_BYTES)) {
        rec[0..8].copy_from_slice(&e.t_us.to_le_bytes());
        rec[8..10].copy_from_slice(&e.x.to_le_bytes());
        rec[10..12].copy_from_slice(&e.y.to_le_bytes());
        rec[12] = e.polarity.bit();
        rec[13..16].fill(0);
    }
}

/// A new uint8 NumPy array holding `events` in the event-array layout (the Python side views
/// it as the structured event dtype without copying).
pub fn events_to_py<'py>(py: Python<'py>, events: &[Event]) -> Bound<'py, PyArray1<u8>> {
    let array = PyArray1::<u8>::zeros(py, events.len() * EVENT_BYTES, false);
    // SAFETY: the array was just created here and is not shared with any other code yet.
    let out = unsafe { array.as_slice_mut() }.expect("a new array is contiguous");
    write_event_bytes(events, out);
    array
}

/// Decodes the event records `bytes[..]` starting at event `first` into `out`; the error names
/// the first record whose polarity is not 0 or 1.
pub fn parse_events(bytes: &[u8], first: usize, out: &mut Vec<Event>) -> Result<(), String> {
    out.clear();
    for (i, rec) in bytes.chunks_exact(EVENT_BYTES).enumerate() {
        let polarity = match rec[12] {
            0 => Polarity::Off,
            1 => Polarity::On,
            p => {
                return Err(format!(
                    "event {}: polarity {p} is neither 0 (OFF) nor 1 (ON)",
                    first + i
                ));
            }
        };
        let t_us = u64::from_le_bytes(rec[0..8].try_into().unwrap_or_default());
        let x = u16::from_le_bytes([rec[8], rec[9]]);
        let y = u16::from_le_bytes([rec[10], rec[11]]);
        out.push(Event::new(t_us, x, y, polarity));
    }
    Ok(())
}

/// Calls `f` on the events of an event byte array, converted in bounded chunks.
pub fn for_each_chunk(
    bytes: &[u8],
    mut f: impl FnMut(&[Event]) -> Result<(), String>,
) -> Result<(), String> {
    if !bytes.len().is_multiple_of(EVENT_BYTES) {
        return Err(format!(
            "event array holds {} bytes, not a multiple of the {EVENT_BYTES}-byte record",
            bytes.len()
        ));
    }
    let mut chunk = Vec::with_capacity(CHUNK_EVENTS);
    for (k, block) in bytes.chunks(CHUNK_EVENTS * EVENT_BYTES).enumerate() {
        parse_events(block, k * CHUNK_EVENTS, &mut chunk)?;
        f(&chunk)?;
    }
    Ok(())
}

/// A bias write of a fastslow recording: camera time µs, bias name, 16-bit word.
type BiasWrite = (u64, String, u16);

/// What an event file held: events, the format read, and bias writes (fastslow recordings
/// only).
struct EventFile {
    events: Vec<Event>,
    format: &'static str,
    bias_writes: Vec<BiasWrite>,
}

/// Raw bulk bytes are cut into transfers of this size, as `fastslow decode` does by default.
const RAW_TRANSFER_BYTES: usize = 8192;

fn read_all(path: &PathBuf, format: &str) -> Result<EventFile, String> {
    let name = path.display().to_string();
    let file = File::open(path).map_err(|e| format!("{name}: cannot open: {e}"))?;
    let mut input = BufReader::with_capacity(1 << 20, file);
    let head = formats::read_head(&mut input).map_err(|e| format!("{name}: {e}"))?;
    let detected = match formats::detect(&head) {
        Some(Format::Recording) => Some("fastslow"),
        Some(Format::Aedat2) => Some("aedat2"),
        Some(Format::Aedat4) => Some("aedat4"),
        _ => None,
    };
    let format: &'static str = match (format, detected) {
        ("auto", Some(f)) => f,
        ("auto", None) => {
            return Err(format!(
                "{name}: {} (raw camera bytes need format=\"raw\")",
                formats::refusal(&head, &Format::EVENT_STREAMS)
            ));
        }
        ("raw", _) => "raw",
        ("fastslow", _) => "fastslow",
        ("aedat2", _) => "aedat2",
        ("aedat4", _) => "aedat4",
        (other, _) => {
            return Err(format!(
                "format {other:?} is not one of auto, fastslow, aedat2, aedat4, raw"
            ));
        }
    };
    let stream = std::io::Cursor::new(head).chain(input);
    let mut events = Vec::new();
    let mut bias_writes = Vec::new();
    match format {
        "aedat2" => {
            let mut reader = Aedat2Reader::with_options(stream, &name, Aedat2Options::default())
                .map_err(|e| e.to_string())?;
            // As `fastslow decode`: the stamps as stored, unwrapped to 64 bit (the reader's
            // start at 0; the first raw stamp is known once a record has been read).
            while reader.read_batch(&mut events).map_err(|e| e.to_string())? > 0 {}
            let offset = u64::from(reader.first_raw_timestamp_us().unwrap_or(0));
            for e in &mut events {
                e.t_us += offset;
            }
        }
        "aedat4" => {
            let mut reader = Aedat4Reader::new(stream, &name).map_err(|e| e.to_string())?;
            while reader.read_batch(&mut events).map_err(|e| e.to_string())? > 0 {}
        }
        "fastslow" => {
            let mut reader = RecordingReader::new(stream).map_err(|e| format!("{name}: {e}"))?;
            let mut decoder = Decoder::new(DecoderConfig::default());
            let mut side = Sideband::default();
            let mut buf = Vec::new();
            loop {
                let at = reader.offset();
                let record = reader
                    .next_into(&mut buf)
                    .map_err(|e| format!("{name}: byte {at}: {e}"))?;
                match record {
                    None => break,
                    Some(RecordRef::Transfer(bytes)) => {
                        decoder.decode(bytes, &mut events, &mut side);
                        for frame in side.frames.drain(..) {
                            decoder.recycle_frame(frame);
                        }
                        side.clear();
                    }
                    Some(RecordRef::BiasWrite { t_us, bias, word }) => {
                        bias_writes.push((t_us, bias.name().to_owned(), word));
                    }
                    // A host-side loss: resynchronise the time base, as `fastslow decode` does.
                    Some(RecordRef::Gap(gap)) => decoder.note_loss(gap),
                }
            }
        }
        _ => {
            let mut stream = stream;
            let mut decoder = Decoder::new(DecoderConfig::default());
            let mut side = Sideband::default();
            let mut transfer = vec![0u8; RAW_TRANSFER_BYTES];
            let mut offset = 0u64;
            loop {
                let mut got = 0;
                while got < transfer.len() {
                    match stream.read(&mut transfer[got..]) {
                        Ok(0) => break,
                        Ok(n) => got += n,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                        Err(e) => return Err(format!("{name}: offset {offset}: {e}")),
                    }
                }
                if got > 0 {
                    decoder.decode(&transfer[..got], &mut events, &mut side);
                    for frame in side.frames.drain(..) {
                        decoder.recycle_frame(frame);
                    }
                    side.clear();
                }
                if got < transfer.len() {
                    break;
                }
                offset += got as u64;
            }
        }
    }
    Ok(EventFile {
        events,
        format,
        bias_writes,
    })
}

/// Reads an event file; returns (event bytes, format, bias writes). Releases the GIL.
#[pyfunction]
#[pyo3(signature = (path, format = "auto"))]
pub fn read_event_file<'py>(
    py: Python<'py>,
    path: PathBuf,
    format: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let format = format.to_owned();
    let rec = py.detach(|| read_all(&path, &format)).map_err(err)?;
    let out = PyDict::new(py);
    out.set_item("events", events_to_py(py, &rec.events))?;
    out.set_item("format", rec.format)?;
    out.set_item("bias_writes", rec.bias_writes)?;
    Ok(out)
}

/// Writes an event byte array as an AEDAT 2.0 file (`creation_time_ms` in its header); returns
/// the number of events skipped because their pixel lies outside the sensor.
#[pyfunction]
#[pyo3(signature = (path, events, creation_time_ms = 0))]
pub fn write_aedat2(
    py: Python<'_>,
    path: PathBuf,
    events: PyReadonlyArray1<'_, u8>,
    creation_time_ms: u64,
) -> PyResult<u64> {
    let bytes = events.as_slice().map_err(err)?;
    py.detach(|| {
        let name = path.display().to_string();
        let file = File::create(&path).map_err(|e| format!("{name}: cannot create: {e}"))?;
        let mut w = Aedat2Writer::new(BufWriter::new(file), creation_time_ms)
            .map_err(|e| format!("{name}: {e}"))?;
        for_each_chunk(bytes, |chunk| {
            for e in chunk {
                w.write_event(e).map_err(|e| format!("{name}: {e}"))?;
            }
            Ok(())
        })?;
        let skipped = w.out_of_range;
        w.finish().map_err(|e| format!("{name}: {e}"))?;
        Ok::<u64, String>(skipped)
    })
    .map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_bytes_round_trip_and_bad_polarity_is_named() {
        let events = [
            Event::new(1, 2, 3, Polarity::On),
            Event::new(u64::MAX, 345, 259, Polarity::Off),
        ];
        let mut bytes = vec![0xAA; 2 * EVENT_BYTES];
        write_event_bytes(&events, &mut bytes);
        assert_eq!(&bytes[13..16], &[0, 0, 0]);
        let mut back = Vec::new();
        parse_events(&bytes, 0, &mut back).unwrap();
        assert_eq!(back, events);
        bytes[EVENT_BYTES + 12] = 7;
        let e = parse_events(&bytes, 10, &mut back).unwrap_err();
        assert_eq!(e, "event 11: polarity 7 is neither 0 (OFF) nor 1 (ON)");
        let e = for_each_chunk(&bytes[..17], |_| Ok(())).unwrap_err();
        assert!(e.contains("not a multiple"), "{e}");
    }
}

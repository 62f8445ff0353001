//! AEDAT 4.0 robustness: small files cut from the real recording (LZ4, and re-written
//! uncompressed) decode consistently, and mutated or truncated versions give errors, never
//! panics.

use std::io::Read;

use fastslow::events::Event;
use fastslow::formats::aedat::Aedat4Reader;
use fastslow::formats::aedat::aedat4::Compression;
use proptest::prelude::*;

/// End of the first three packets (EVTS, TRIG, FRME) of the real file.
const FIRST_PACKETS_END: usize = 96_660;
const HEADER_END: usize = 3_126;
/// Positions in the IOHeader flatbuffer of the real file (checked by `small_files_decode`).
const COMPRESSION_AT: usize = 46;
const DATA_TABLE_AT: usize = 54;

fn real() -> Vec<u8> {
    std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/aedat4/davis346.aedat4"
    ))
    .unwrap()
}

/// The header plus packets up to `end`, without a data table (position −1).
fn small_lz4(end: usize) -> Vec<u8> {
    let mut b = real()[..end].to_vec();
    b[DATA_TABLE_AT..DATA_TABLE_AT + 8].copy_from_slice(&(-1i64).to_le_bytes());
    b
}

/// The same packets, decompressed, in a file that declares no compression.
fn small_uncompressed(end: usize) -> Vec<u8> {
    let lz4 = small_lz4(end);
    let mut out = lz4[..HEADER_END].to_vec();
    out[COMPRESSION_AT..COMPRESSION_AT + 4].copy_from_slice(&0i32.to_le_bytes());
    let mut pos = HEADER_END;
    while pos < lz4.len() {
        let stream = &lz4[pos..pos + 4];
        let size = i32::from_le_bytes(lz4[pos + 4..pos + 8].try_into().unwrap()) as usize;
        let mut payload = Vec::new();
        lz4_flex::frame::FrameDecoder::new(&lz4[pos + 8..pos + 8 + size])
            .read_to_end(&mut payload)
            .unwrap();
        out.extend_from_slice(stream);
        out.extend_from_slice(&(payload.len() as i32).to_le_bytes());
        out.extend_from_slice(&payload);
        pos += 8 + size;
    }
    out
}

fn decode(bytes: &[u8]) -> fastslow::formats::aedat::Result<(Vec<Event>, u64, u64)> {
    let mut r = Aedat4Reader::from_bytes(bytes)?;
    let mut events = Vec::new();
    r.read_to_end(&mut events)?;
    Ok((events, r.stats().triggers, r.stats().frames))
}

#[test]
fn small_files_decode_with_and_without_compression() {
    let lz4 = small_lz4(FIRST_PACKETS_END);
    let raw = small_uncompressed(FIRST_PACKETS_END);
    assert_eq!(
        Aedat4Reader::from_bytes(&lz4).unwrap().header().compression,
        Compression::Lz4
    );
    assert_eq!(
        Aedat4Reader::from_bytes(&raw).unwrap().header().compression,
        Compression::None
    );
    let (events, triggers, frames) = decode(&lz4).unwrap();
    assert_eq!(events.len(), 402);
    assert_eq!((triggers, frames), (1, 1));
    assert_eq!(decode(&raw).unwrap(), (events, triggers, frames));
}

#[test]
fn zstd_is_reported_as_unsupported() {
    let mut b = small_lz4(FIRST_PACKETS_END);
    b[COMPRESSION_AT..COMPRESSION_AT + 4].copy_from_slice(&3i32.to_le_bytes());
    let e = Aedat4Reader::from_bytes(&b).unwrap_err();
    assert_eq!(
        e.to_string(),
        "<memory>: byte 18: unsupported compression Zstd (only none and LZ4 are supported)"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn mutated_or_truncated_files_never_panic(
        compressed in any::<bool>(),
        cut in 0usize..FIRST_PACKETS_END,
        flips in proptest::collection::vec((0usize..8000, any::<u8>()), 0..8),
    ) {
        let mut bytes = if compressed { small_lz4(FIRST_PACKETS_END) } else { small_uncompressed(FIRST_PACKETS_END) };
        for (at, value) in flips {
            let n = bytes.len();
            bytes[at % n] = value;
        }
        bytes.truncate(cut.max(1));
        let _ = decode(&bytes);
    }
}

//! fastslow's own raw recording format: the bulk stream of a DAVIS346 exactly as it arrived
//! (transfer boundaries kept), interleaved with every bias write and its device time.
//!
//! # Format (version 2, all integers little-endian)
//!
//! ```text
//! header, 16 bytes:
//!   0..8    magic    b"FSLOWRAW"
//!   8..10   version  u16 = 2 (1 is read too)
//!   10..12  flags    u16 = 0 (reserved; a reader refuses other values)
//!   12..16  reserved u32 = 0
//! then records until end of file, each:
//!   0       kind     u8
//!   1..5    length   u32, bytes of payload (at most MAX_RECORD_BYTES)
//!   5..     payload
//! kinds:
//!   1 TRANSFER    payload = the raw bytes of one bulk transfer (16-bit LE event words)
//!   2 BIAS_WRITE  payload = 11 bytes: t_us u64 (device time µs), address u8 (module 5
//!                 parameter), word u16
//!   3 GAP         payload = 24 bytes: transfers u64, bytes u64, elapsed_us u64 — data the host
//!                 lost between the records before and the next TRANSFER (its ring had no free
//!                 buffer), and the arrival-time difference across the loss, µs
//!                 (u64::MAX = unknown). Version 2 only.
//! ```
//!
//! A file that ends inside a record is truncated; the reader reports the offset of the record.
//! Decoding a recording replays its TRANSFER payloads through the wire decoder in order, exactly
//! as the driver would have, and tells the decoder of every GAP
//! ([`crate::davis346::wire::Decoder::note_loss`]) so that it resynchronises the same way.
//! Version 1 files (written before gap records existed) read unchanged: they have no GAP
//! records, and a loss during their recording was not recorded.

mod error;
mod reader;
mod writer;

pub use error::RecordingError;
pub use reader::{Record, RecordRef, RecordingReader};
pub use writer::RecordingWriter;

/// The first 8 bytes of every recording.
pub const MAGIC: [u8; 8] = *b"FSLOWRAW";
/// The format version this code writes (and the newest it reads).
pub const VERSION: u16 = 2;
/// The oldest format version this code reads.
pub const MIN_VERSION: u16 = 1;
/// Bytes of the file header.
pub const HEADER_BYTES: usize = 16;
/// Bytes of a record header (kind + length).
pub const RECORD_HEADER_BYTES: usize = 5;
/// Largest payload accepted (16 MiB; a bulk transfer is at most a few hundred KiB).
pub const MAX_RECORD_BYTES: u32 = 16 << 20;
/// Record kind of a bulk transfer.
pub const KIND_TRANSFER: u8 = 1;
/// Record kind of a bias write.
pub const KIND_BIAS_WRITE: u8 = 2;
/// Payload bytes of a bias-write record.
pub const BIAS_WRITE_BYTES: usize = 11;
/// Record kind of a gap (host-side loss), version 2.
pub const KIND_GAP: u8 = 3;
/// Payload bytes of a gap record.
pub const GAP_BYTES: usize = 24;
/// The gap record's `elapsed_us` when the elapsed time is unknown.
pub const GAP_ELAPSED_UNKNOWN: u64 = u64::MAX;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::davis346::bias::BiasAddress;
    use crate::davis346::wire::StreamGap;
    use proptest::prelude::*;

    fn arb_record() -> impl Strategy<Value = Record> {
        prop_oneof![
            (
                any::<u64>(),
                any::<u64>(),
                proptest::option::of(0..u64::MAX)
            )
                .prop_map(|(transfers, bytes, elapsed_us)| Record::Gap(StreamGap {
                    transfers,
                    bytes,
                    elapsed_us,
                })),
            proptest::collection::vec(any::<u8>(), 0..2048).prop_map(Record::Transfer),
            (any::<u64>(), 0..BiasAddress::ALL.len(), any::<u16>()).prop_map(|(t_us, i, word)| {
                Record::BiasWrite {
                    t_us,
                    bias: BiasAddress::ALL[i],
                    word,
                }
            }),
        ]
    }

    fn write_all(records: &[Record]) -> Vec<u8> {
        let mut w = RecordingWriter::new(Vec::new()).unwrap();
        for r in records {
            match r {
                Record::Transfer(b) => w.write_transfer(b).unwrap(),
                Record::BiasWrite { t_us, bias, word } => {
                    w.write_bias(*t_us, *bias, *word).unwrap()
                }
                Record::Gap(g) => w.write_gap(*g).unwrap(),
            }
        }
        w.finish().unwrap()
    }

    proptest! {
        #[test]
        fn round_trip(records in proptest::collection::vec(arb_record(), 0..40)) {
            let bytes = write_all(&records);
            prop_assert_eq!(crate::formats::detect(&bytes), Some(crate::formats::Format::Recording));
            let back: Result<Vec<Record>, _> = RecordingReader::new(&bytes[..]).unwrap().collect();
            prop_assert_eq!(back.unwrap(), records);
        }

        #[test]
        fn truncation_is_reported_never_panics(
            records in proptest::collection::vec(arb_record(), 1..10),
            cut in any::<prop::sample::Index>(),
        ) {
            let bytes = write_all(&records);
            let at = cut.index(bytes.len());
            if let Ok(reader) = RecordingReader::new(&bytes[..at]) {
                let n = reader.filter(|r| r.is_err()).count();
                prop_assert!(n <= 1);
            }
        }
    }

    #[test]
    fn header_errors_name_the_problem() {
        assert_eq!(crate::formats::detect(b"FSLOW"), None);
        let e = RecordingReader::new(&b"NOTARECORDING..."[..]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "not a fastslow recording: bad magic at offset 0"
        );
        let mut v = MAGIC.to_vec();
        v.extend([3, 0, 0, 0, 0, 0, 0, 0]);
        let e = RecordingReader::new(&v[..]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "recording version 3 at offset 8 is not supported (this build reads 1 to 2)"
        );
        let e = RecordingReader::new(&MAGIC[..]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "recording truncated at offset 8: file header needs 16 bytes"
        );
    }

    #[test]
    fn version_1_files_still_read_and_refuse_gap_records() {
        let mut v1 = write_all(&[Record::Transfer(vec![1, 2])]);
        v1[8] = 1;
        let back: Vec<Record> = RecordingReader::new(&v1[..])
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        assert_eq!(back, vec![Record::Transfer(vec![1, 2])]);
        let mut v1 = write_all(&[Record::Gap(StreamGap::default())]);
        v1[8] = 1;
        let e = RecordingReader::new(&v1[..])
            .unwrap()
            .next()
            .unwrap()
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown record kind 3 at offset 16 (gap records need version 2)"
        );
    }

    #[test]
    fn gap_records_round_trip_and_have_a_fixed_length() {
        let gap = StreamGap {
            transfers: 3,
            bytes: 24_576,
            elapsed_us: None,
        };
        let bytes = write_all(&[Record::Gap(gap)]);
        assert_eq!(bytes.len(), HEADER_BYTES + RECORD_HEADER_BYTES + GAP_BYTES);
        let back = RecordingReader::new(&bytes[..]).unwrap().next().unwrap();
        assert_eq!(back.unwrap(), Record::Gap(gap));
        let mut bad = write_all(&[]);
        bad.extend([KIND_GAP, 23, 0, 0, 0]);
        bad.extend([0u8; 23]);
        let e = RecordingReader::new(&bad[..])
            .unwrap()
            .next()
            .unwrap()
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "record at offset 16 has length 23: a gap record has 24 payload bytes"
        );
    }

    #[test]
    fn record_errors_name_offset_and_field() {
        let mut bytes = write_all(&[Record::Transfer(vec![1, 2, 3, 4])]);
        bytes.extend([9, 0, 0, 0, 0]);
        let mut r = RecordingReader::new(&bytes[..]).unwrap();
        assert_eq!(
            r.next().unwrap().unwrap(),
            Record::Transfer(vec![1, 2, 3, 4])
        );
        let e = r.next().unwrap().unwrap_err();
        assert_eq!(e.to_string(), "unknown record kind 9 at offset 25");
        assert!(r.next().is_none(), "the reader stops after an error");

        let mut bytes = write_all(&[]);
        bytes.extend([KIND_BIAS_WRITE, 11, 0, 0, 0]);
        bytes.extend([0u8; 8]);
        bytes.extend([5, 0, 0]); // address 5 is not a DAVIS346 bias
        let e = RecordingReader::new(&bytes[..])
            .unwrap()
            .next()
            .unwrap()
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "bias-write record at offset 16: no DAVIS346 bias at address 5"
        );

        let mut bytes = write_all(&[]);
        bytes.extend([KIND_TRANSFER, 10, 0, 0, 0, 1, 2]);
        let e = RecordingReader::new(&bytes[..])
            .unwrap()
            .next()
            .unwrap()
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "recording truncated at offset 16: transfer record needs 10 payload bytes, 2 present"
        );
    }
}

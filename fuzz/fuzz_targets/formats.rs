//! Fuzz target: the one format detector and the reader it picks, as `fastslow decode` and
//! `runtime::FileSource` dispatch: arbitrary bytes → `formats::detect` → that format's reader
//! to the end of the input. Detection must depend on the signature alone (the first
//! `DETECT_BYTES`), never detect the formats that have no signature, and every reader must
//! return its data or an error, never panic.
#![no_main]

use fastslow::formats::aedat::{Aedat2Reader, Aedat4Reader};
use fastslow::formats::groundtruth::{TfFrames, read_rosbag_poses_from};
use fastslow::formats::npy::read_npy_from;
use fastslow::formats::recording::RecordingReader;
use fastslow::formats::{DETECT_BYTES, Format, detect};
use fastslow::vpr::database::Database;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let format = detect(&data[..data.len().min(DETECT_BYTES)]);
    assert_eq!(format, detect(data));
    let Some(format) = format else { return };
    assert!(format.signature().is_some_and(|s| data.starts_with(s)));
    let mut events = Vec::new();
    match format {
        Format::Recording => {
            if let Ok(mut r) = RecordingReader::new(data) {
                let mut buf = Vec::new();
                while let Ok(Some(_)) = r.next_into(&mut buf) {}
                assert!(r.offset() <= data.len() as u64);
            }
        }
        Format::Aedat2 => {
            if let Ok(mut r) = Aedat2Reader::from_bytes(data) {
                while matches!(r.read_batch(&mut events), Ok(n) if n > 0) {}
            }
        }
        Format::Aedat4 => {
            if let Ok(mut r) = Aedat4Reader::from_bytes(data) {
                while matches!(r.read_batch(&mut events), Ok(n) if n > 0) {}
            }
        }
        Format::Npy => {
            let _ = read_npy_from(&mut &data[..], "fuzz.npy");
        }
        Format::Database => {
            if let Ok(db) = Database::read_from(data, "fuzz.db") {
                assert!(db.len() * db.dim() * 4 <= data.len());
            }
        }
        Format::Rosbag => {
            let _ = read_rosbag_poses_from(data, "fuzz.bag", TfFrames::default());
        }
        Format::GroundTruthCsv | Format::Raw => panic!("{format} has no signature to detect"),
    }
    assert!(events.iter().all(|e| e.x < 346 && e.y < 260));
});

//! Inputs the fuzz targets in `fuzz/` found interesting, kept in
//! `tests/data/fuzz-regressions/<target>/`: each goes through the reader its target exercises
//! and must give a value or an error, never a panic (and, where the target checks more, the same
//! invariant holds).

use std::path::PathBuf;

use fastslow::davis346::wire::{Decoder, Sideband};
use fastslow::formats::aedat::{Aedat2Reader, Aedat4Reader};
use fastslow::formats::groundtruth::{TfFrames, read_csv_from, read_rosbag_poses_from};
use fastslow::formats::npy::read_npy_from;
use fastslow::formats::recording::{RecordRef, RecordingReader};
use fastslow::vpr::database::Database;

/// The files kept for `target`, with their contents.
fn inputs(target: &str) -> Vec<(PathBuf, Vec<u8>)> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/fuzz-regressions")
        .join(target);
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).collect();
    files.sort();
    files
        .into_iter()
        .map(|p| {
            let bytes = std::fs::read(&p).unwrap();
            (p, bytes)
        })
        .collect()
}

#[test]
fn database_inputs() {
    for (path, bytes) in inputs("database") {
        // A database that reads must write back to the same bytes (the fuzz target's check).
        if let Ok(db) = Database::read_from(&bytes[..], "fuzz.fsdb") {
            let mut again = Vec::new();
            db.write_to(&mut again).unwrap();
            assert_eq!(again, bytes, "{}", path.display());
        }
    }
}

#[test]
fn npy_inputs() {
    for (_, bytes) in inputs("npy") {
        let _ = read_npy_from(&mut &bytes[..], "fuzz.npy");
    }
}

#[test]
fn recording_inputs() {
    for (_, bytes) in inputs("recording") {
        // As the fuzz target: transfers through the decoder, gaps through its resync.
        if let Ok(mut r) = RecordingReader::new(&bytes[..]) {
            let mut buf = Vec::new();
            let mut decoder = Decoder::default();
            let (mut events, mut side) = (Vec::new(), Sideband::default());
            while let Ok(Some(record)) = r.next_into(&mut buf) {
                match record {
                    RecordRef::Transfer(b) => {
                        events.clear();
                        decoder.decode(b, &mut events, &mut side);
                        assert!(events.iter().all(|e| e.x < 346 && e.y < 260));
                    }
                    RecordRef::Gap(g) => decoder.note_loss(g),
                    RecordRef::BiasWrite { .. } => {}
                }
            }
        }
    }
}

#[test]
fn rosbag_inputs() {
    for (_, bytes) in inputs("rosbag") {
        let _ = read_rosbag_poses_from(&bytes[..], "fuzz.bag", TfFrames::default());
    }
}

#[test]
fn groundtruth_csv_inputs() {
    for (_, bytes) in inputs("groundtruth_csv") {
        let _ = read_csv_from(&bytes[..], "fuzz.csv");
    }
}

#[test]
fn aedat_inputs() {
    for (_, bytes) in inputs("aedat2") {
        if let Ok(mut r) = Aedat2Reader::from_bytes(&bytes[..]) {
            let mut events = Vec::new();
            while let Ok(n) = r.read_batch(&mut events) {
                if n == 0 {
                    break;
                }
            }
        }
    }
    for (_, bytes) in inputs("aedat4") {
        if let Ok(mut r) = Aedat4Reader::from_bytes(&bytes[..]) {
            let _ = r.read_to_end(&mut Vec::new());
        }
    }
}

#[test]
fn the_database_finding_is_refused() {
    // The first finding: a nonzero reserved header field, which used to be read and then lost
    // on writing back.
    let found = inputs("database");
    let (_, bytes) = found
        .iter()
        .find(|(p, _)| p.ends_with("reserved-field-nonzero"))
        .expect("kept input");
    let e = Database::read_from(&bytes[..], "fuzz.fsdb").unwrap_err();
    assert_eq!(
        e.to_string(),
        "fuzz.fsdb: offset 20: unsupported reserved field 196608"
    );
}

//! The seed corpus of the fuzz targets in `fuzz/`: one small valid input per target, built here
//! with the crate's own writers (and, for AEDAT 4.0, the header of the real test recording), so
//! that a short fuzzing run starts past each format's signature and header instead of spending
//! its time guessing magic bytes. Every seed must be read without error by the reader its target
//! exercises — a format change that breaks a seed fails here. The `formats` target (the one
//! detector and the reader it picks) starts from the seed of every format with a signature.
//! With `FASTSLOW_FUZZ_SEEDS=DIR` the seeds are also written to `DIR/<target>/seed-<n>` (what
//! `.ci/fuzz` does before fuzzing).

mod common;

use std::path::PathBuf;

use fastslow::davis346::bias::BiasAddress;
use fastslow::davis346::wire::{Decoder, DecoderConfig, Sideband, example::example_stream};
use fastslow::events::{Event, Polarity};
use fastslow::formats::aedat::{Aedat2Reader, Aedat2Writer, Aedat4Reader};
use fastslow::formats::groundtruth::{TfFrames, read_csv_from, read_rosbag_poses_from};
use fastslow::formats::npy::{Dtype, read_npy_from, write_header};
use fastslow::formats::recording::{RecordingReader, RecordingWriter};
use fastslow::formats::{Format, detect};
use fastslow::vpr::database::Database;

/// Bytes of the real AEDAT 4.0 recording kept as its seed: the 3,126-byte IOHeader and the
/// start of the first packet (libFuzzer's default maximum input length is 4,096 bytes).
const AEDAT4_SEED_BYTES: usize = 4_096;

fn npy_seed() -> Vec<u8> {
    let mut v = Vec::new();
    write_header(&mut v, Dtype::F64, &[2, 3]).unwrap();
    for x in [0.0f64, 0.5, 1.0, -1.0, 2.5, 3.0] {
        v.extend_from_slice(&x.to_le_bytes());
    }
    v
}

fn database_seed() -> Vec<u8> {
    let mut db = Database::new(4);
    db.push(&[0.0, 0.25, -0.5, 1.0]).unwrap();
    db.push(&[1.0, 0.0, 0.5, -0.25]).unwrap();
    let mut v = Vec::new();
    db.write_to(&mut v).unwrap();
    v
}

fn raw_seed() -> Vec<u8> {
    // The first kilobyte of the example stream: polarity bursts, IMU, a timestamp wrap.
    let mut v = example_stream().unwrap();
    v.truncate(1024);
    v
}

fn recording_seed() -> Vec<u8> {
    let mut w = RecordingWriter::new(Vec::new()).unwrap();
    w.write_transfer(&raw_seed()[..512]).unwrap();
    w.write_bias(1_000, BiasAddress::RefrBp, 0x1234).unwrap();
    w.write_transfer(&raw_seed()[512..]).unwrap();
    w.finish().unwrap()
}

fn aedat2_seed() -> Vec<u8> {
    let mut w = Aedat2Writer::new(Vec::new(), 0).unwrap();
    for i in 0..16u16 {
        let e = Event {
            t_us: 100 + u64::from(i) * 10,
            x: i * 3,
            y: i * 2,
            polarity: if i % 2 == 0 {
                Polarity::On
            } else {
                Polarity::Off
            },
        };
        w.write_event(&e).unwrap();
    }
    w.finish().unwrap()
}

fn aedat4_seed() -> Vec<u8> {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/aedat4/davis346.aedat4");
    let mut v = std::fs::read(path).unwrap();
    v.truncate(AEDAT4_SEED_BYTES);
    v
}

fn rosbag_seed() -> Vec<u8> {
    common::rosbag::pose_bag(&[(0.0, 0.0, 0.0), (0.5, 0.4, 0.1), (1.0, 0.9, 0.1)])
}

fn groundtruth_csv_seed() -> Vec<u8> {
    b"t,x,y\n0.0,0.0,0.0\n0.5,0.4,0.1\n1.0,0.9,0.1\n".to_vec()
}

/// Every fuzz target's seeds.
fn seeds() -> Vec<(&'static str, Vec<u8>)> {
    let mut seeds = vec![
        ("npy", npy_seed()),
        ("database", database_seed()),
        ("decode", raw_seed()),
        ("recording", recording_seed()),
        ("aedat2", aedat2_seed()),
        ("aedat4", aedat4_seed()),
        ("rosbag", rosbag_seed()),
        ("groundtruth_csv", groundtruth_csv_seed()),
    ];
    let signed: Vec<Vec<u8>> = seeds
        .iter()
        .filter(|(_, bytes)| detect(bytes).is_some())
        .map(|(_, bytes)| bytes.clone())
        .collect();
    seeds.extend(signed.into_iter().map(|bytes| ("formats", bytes)));
    seeds
}

#[test]
fn every_seed_is_a_valid_input_of_its_reader() {
    for (target, bytes) in seeds() {
        match target {
            "npy" => assert_eq!(
                read_npy_from(&mut &bytes[..], "seed").unwrap().shape,
                [2, 3]
            ),
            "database" => assert_eq!(Database::read_from(&bytes[..], "seed").unwrap().len(), 2),
            "decode" => {
                let mut d = Decoder::new(DecoderConfig::default());
                let mut events = Vec::new();
                let mut side = Sideband::default();
                d.decode(&bytes, &mut events, &mut side);
                assert!(!events.is_empty());
            }
            "recording" => {
                let mut r = RecordingReader::new(&bytes[..]).unwrap();
                let mut buf = Vec::new();
                let mut records = 0;
                while r.next_into(&mut buf).unwrap().is_some() {
                    records += 1;
                }
                assert_eq!(records, 3);
            }
            "aedat2" => {
                let mut r = Aedat2Reader::from_bytes(&bytes[..]).unwrap();
                let mut events = Vec::new();
                assert_eq!(r.read_batch(&mut events).unwrap(), 16);
            }
            "aedat4" => {
                // The truncated recording opens (its header is whole); reading on stops at the
                // cut with an error, which the fuzzer then explores.
                Aedat4Reader::from_bytes(&bytes[..]).unwrap();
            }
            "rosbag" => {
                let poses = read_rosbag_poses_from(&bytes[..], "seed", TfFrames::default());
                assert_eq!(poses.unwrap().0.len(), 3);
            }
            "groundtruth_csv" => assert_eq!(read_csv_from(&bytes[..], "seed").unwrap().len(), 3),
            "formats" => assert!(detect(&bytes).is_some()),
            other => panic!("no reader for seed {other}"),
        }
    }
    if let Some(dir) = std::env::var_os("FASTSLOW_FUZZ_SEEDS") {
        for (n, (target, bytes)) in seeds().into_iter().enumerate() {
            let d = PathBuf::from(&dir).join(target);
            std::fs::create_dir_all(&d).unwrap();
            std::fs::write(d.join(format!("seed-{n}")), bytes).unwrap();
        }
    }
}

#[test]
fn there_is_a_seed_for_every_fuzz_target() {
    let manifest =
        std::fs::read_to_string(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fuzz/Cargo.toml"))
            .unwrap();
    let targets: Vec<&str> = manifest
        .lines()
        .filter_map(|l| l.strip_prefix("name = \""))
        .filter_map(|l| l.strip_suffix('"'))
        .filter(|n| *n != "fastslow-fuzz")
        .collect();
    let mut seeded: Vec<&str> = seeds().iter().map(|(t, _)| *t).collect();
    let mut targets = targets;
    targets.sort_unstable();
    seeded.sort_unstable();
    seeded.dedup();
    assert_eq!(targets, seeded);
}

#[test]
fn the_formats_target_starts_from_every_format_with_a_signature() {
    let mut found: Vec<Format> = seeds()
        .iter()
        .filter(|(t, _)| *t == "formats")
        .filter_map(|(_, bytes)| detect(bytes))
        .collect();
    found.sort_by_key(|f| Format::ALL.iter().position(|g| g == f));
    let signed: Vec<Format> = Format::ALL
        .into_iter()
        .filter(|f| f.signature().is_some())
        .collect();
    assert_eq!(found, signed);
}

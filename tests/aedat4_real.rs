//! The AEDAT 4.0 reader against a real DAVIS346 recording (DV, LZ4 packets; MIT-licensed test
//! data, see tests/data/aedat4/README.md), checked against every statistic that two
//! independent third-party decoders agree on (tests/data/aedat4/expected.json).

use std::path::PathBuf;

use fastslow::events::Polarity;
use fastslow::formats::aedat::Aedat4Reader;
use fastslow::formats::aedat::aedat4::{Compression, StreamKind};
use fastslow::formats::{Format, detect};
use serde_json::Value;
use sha2::{Digest, Sha256};

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/aedat4")
}

fn expected() -> Value {
    let text = std::fs::read_to_string(data_dir().join("expected.json")).unwrap();
    let all: Value = serde_json::from_str(&text).unwrap();
    all["aedat-mit/davis346.aedat4"].clone()
}

fn u(v: &Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a u64: {v}"))
}

/// Lower-case hex of `bytes`.
fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn sha256_digest_known_answer() {
    // FIPS 180-4 example "abc", so the check below cannot pass with a broken digest.
    assert_eq!(
        hex(&Sha256::digest(b"abc")),
        "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad"
    );
}

#[test]
fn data_files_match_sha256sums() {
    let sums = std::fs::read_to_string(data_dir().join("SHA256SUMS")).unwrap();
    let mut names = Vec::new();
    for line in sums.lines().filter(|l| !l.trim().is_empty()) {
        let (want, name) = line
            .split_once("  ")
            .unwrap_or_else(|| panic!("not a sha256sum line: {line:?}"));
        let bytes = std::fs::read(data_dir().join(name)).unwrap();
        assert_eq!(hex(&Sha256::digest(&bytes)), want, "{name}");
        names.push(name);
    }
    assert_eq!(names, ["davis346.aedat4", "LICENSE"]);
}

#[test]
fn real_davis346_recording_matches_expected_statistics() {
    let exp = expected();
    let path = data_dir().join("davis346.aedat4");
    let bytes = std::fs::read(&path).unwrap();
    assert_eq!(bytes.len() as u64, u(&exp["bytes"]));
    assert_eq!(detect(&bytes[..16]), Some(Format::Aedat4));

    let mut reader = Aedat4Reader::open(&path).unwrap();
    let header = reader.header().clone();
    assert_eq!(header.compression, Compression::Lz4);
    assert_eq!(header.data_table_position, Some(6_122_043));
    let kinds: Vec<_> = header.streams.iter().map(|s| (s.id, s.kind)).collect();
    assert_eq!(
        kinds,
        vec![
            (0, StreamKind::Events),
            (1, StreamKind::Frames),
            (2, StreamKind::Imu),
            (3, StreamKind::Triggers)
        ]
    );
    let events_stream = header.stream(0).unwrap();
    assert_eq!(events_stream.size_x, Some(u(&exp["width"]) as u32));
    assert_eq!(events_stream.size_y, Some(u(&exp["height"]) as u32));

    let mut events = Vec::new();
    reader.read_to_end(&mut events).unwrap();
    let stats = reader.stats().clone();

    assert_eq!(events.len() as u64, u(&exp["n_events"]));
    let n_on = events.iter().filter(|e| e.polarity == Polarity::On).count() as u64;
    assert_eq!(n_on, u(&exp["n_on"]));
    assert_eq!(events.len() as u64 - n_on, u(&exp["n_off"]));
    assert_eq!(stats.events, events.len() as u64);
    assert_eq!(stats.on_events, n_on);
    assert_eq!((stats.out_of_range, stats.negative_timestamps), (0, 0));

    let first = events[0].t_us;
    let last = events[events.len() - 1];
    assert_eq!(first, u(&exp["t_first_us"]));
    assert_eq!(last.t_us, u(&exp["t_last_us"]));
    assert_eq!(last.t_us - first, u(&exp["duration_us"]));
    assert_eq!(
        events.iter().map(|e| e.x).max().map(u64::from),
        Some(u(&exp["x_max"]))
    );
    assert_eq!(
        events.iter().map(|e| e.y).max().map(u64::from),
        Some(u(&exp["y_max"]))
    );
    let sum_x: u64 = events.iter().map(|e| u64::from(e.x)).sum();
    let sum_y: u64 = events.iter().map(|e| u64::from(e.y)).sum();
    let sum_dt: u64 = events.iter().map(|e| e.t_us - first).sum();
    assert_eq!(sum_x, u(&exp["sum_x"]));
    assert_eq!(sum_y, u(&exp["sum_y"]));
    assert_eq!(sum_dt, u(&exp["sum_t_minus_t_first"]));
    let non_decreasing = events.windows(2).all(|w| w[0].t_us <= w[1].t_us);
    assert_eq!(
        Value::Bool(non_decreasing),
        exp["timestamps_non_decreasing"]
    );
    assert_eq!(stats.timestamp_backsteps == 0, non_decreasing);

    let head = exp["first_events_t_x_y_on"].as_array().unwrap();
    for (event, want) in events.iter().zip(head) {
        let want = want.as_array().unwrap();
        let got = [
            event.t_us,
            u64::from(event.x),
            u64::from(event.y),
            u64::from(event.polarity.bit()),
        ];
        assert_eq!(got.to_vec(), want.iter().map(u).collect::<Vec<_>>());
    }
    assert_eq!(head.len(), 5);
    let want_last: Vec<u64> = exp["last_event_t_x_y_on"]
        .as_array()
        .unwrap()
        .iter()
        .map(u)
        .collect();
    assert_eq!(
        vec![
            last.t_us,
            u64::from(last.x),
            u64::from(last.y),
            u64::from(last.polarity.bit())
        ],
        want_last
    );

    assert_eq!(stats.frames, u(&exp["aedat4_frames"]));
    assert_eq!(stats.imu_samples, u(&exp["aedat4_imu_samples"]));
    assert_eq!(stats.triggers, u(&exp["aedat4_triggers"]));
    assert_eq!(stats.other_packets, 0);
    let per_stream = exp["aedat4_packets_per_stream_id"].as_object().unwrap();
    assert_eq!(stats.packets_per_stream.len(), per_stream.len());
    for (id, count) in per_stream {
        let id: i32 = id.parse().unwrap();
        assert_eq!(
            stats.packets_per_stream.get(&id).copied(),
            Some(u(count)),
            "stream {id}"
        );
    }
    assert_eq!(stats.packets, 708);
}

#[test]
fn in_memory_reader_gives_the_same_events_and_batches_are_non_empty() {
    let bytes = std::fs::read(data_dir().join("davis346.aedat4")).unwrap();
    let mut reader = Aedat4Reader::from_bytes(&bytes).unwrap();
    let mut all = Vec::new();
    let mut batch = Vec::new();
    loop {
        batch.clear();
        let n = reader.read_batch(&mut batch).unwrap();
        if n == 0 {
            break;
        }
        assert_eq!(n, batch.len());
        all.extend_from_slice(&batch);
    }
    assert_eq!(all.len() as u64, u(&expected()["n_events"]));
}

#[test]
fn truncated_real_file_errors_name_the_offset() {
    let bytes = std::fs::read(data_dir().join("davis346.aedat4")).unwrap();
    // Cut inside the payload of the first packet (header ends at 3,126; payload starts 3,134).
    let cut = &bytes[..3_200];
    let mut reader = Aedat4Reader::from_bytes(cut).unwrap();
    let err = reader.read_to_end(&mut Vec::new()).unwrap_err();
    assert_eq!(
        err.to_string(),
        "<memory>: byte 3134: truncated packet payload (66 of 3403 bytes)"
    );
}

//! Recordings replayed into the real-time pipeline: AEDAT 2.0 (generated) and AEDAT 4.0 (the
//! real DAVIS346 test recording), auto-detected, paced in real time or as fast as possible.

use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use fastslow::davis346::emulated::Pacing;
use fastslow::events::{Event, Polarity};
use fastslow::formats::Format;
use fastslow::formats::aedat::Aedat2Writer;
use fastslow::runtime::{FileSource, Pipeline, PipelineReport, Placements};

/// A 1 s AEDAT 2.0 file: 100 k events/s spread over the array (`tag` names it apart from
/// other tests' files).
fn one_second_aedat2(tag: &str) -> (PathBuf, u64) {
    let path = std::env::temp_dir().join(format!(
        "fastslow-replay-{tag}-{}.aedat",
        std::process::id()
    ));
    let mut w = Aedat2Writer::new(
        BufWriter::new(File::create(&path).unwrap()),
        1_700_000_000_000,
    )
    .unwrap();
    let n = 100_000u64;
    for i in 0..n {
        let polarity = if i % 2 == 0 {
            Polarity::On
        } else {
            Polarity::Off
        };
        let e = Event::new(
            2_000 + i * 10,
            (i * 7 % 346) as u16,
            (i * 13 % 260) as u16,
            polarity,
        );
        w.write_event(&e).unwrap();
    }
    w.finish().unwrap();
    (path, n)
}

/// Replays `path` with `pacing`; returns the wall time until every event reached the camera,
/// the events the replay handed over, and the pipeline's report.
fn replay(path: &Path, pacing: Pacing) -> (Duration, u64, PipelineReport) {
    let p = Pipeline::builder()
        .replay_file_paced(path, pacing)
        .placements(Placements::unpinned())
        .start()
        .unwrap();
    let started = Instant::now();
    let status = p.replay_status().unwrap();
    while !status.is_finished() && started.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(2));
    }
    let wall = started.elapsed();
    assert!(status.is_finished(), "replay did not finish in 20 s");
    assert!(status.error().is_none(), "{:?}", status.error());
    let events = status.events();
    // Let the pipeline drain what the camera sent.
    std::thread::sleep(Duration::from_millis(300));
    (wall, events, p.shutdown().unwrap())
}

#[test]
fn aedat2_replays_paced_and_as_fast_as_possible() {
    let (path, n) = one_second_aedat2("paced");
    assert_eq!(FileSource::open(&path).unwrap().format(), Format::Aedat2);
    let (paced, events, report) = replay(&path, Pacing::RealTime);
    assert_eq!(events, n);
    assert!(
        paced >= Duration::from_millis(900),
        "paced replay took {paced:?}"
    );
    assert!(report.stats.events >= n * 9 / 10, "{:?}", report.stats);

    let (fast, events, report) = replay(&path, Pacing::AsFastAsPossible);
    assert_eq!(events, n);
    assert!(
        fast < paced / 2,
        "as fast as possible {fast:?}, paced {paced:?}"
    );
    assert!(report.stats.events >= n * 9 / 10, "{:?}", report.stats);
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn an_as_fast_as_possible_replay_waits_for_a_slow_matcher_instead_of_dropping() {
    let (path, n) = one_second_aedat2("slow-matcher");
    // Queues of 4 × 1,024 events hold 41 ms of this file; the matcher spends 30 ms on every
    // frame's callback, so a replay that did not wait would overrun them at once.
    let p = Pipeline::builder()
        .replay_file_paced(&path, Pacing::AsFastAsPossible)
        .placements(Placements::unpinned())
        .queues(1024, 4)
        .on_match(|_| std::thread::sleep(Duration::from_millis(30)))
        .start()
        .unwrap();
    let started = Instant::now();
    let mut last = (0, 0, Instant::now());
    while started.elapsed() < Duration::from_secs(20) {
        let s = p.stats();
        if (s.events, s.frames) != (last.0, last.1) {
            last = (s.events, s.frames, Instant::now());
        } else if s.events == n && last.2.elapsed() > Duration::from_millis(500) {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let report = p.shutdown().unwrap();
    let s = &report.stats;
    assert_eq!(s.events, n, "{s:?}");
    assert_eq!(s.matcher_dropped_events, 0, "{s:?}");
    assert_eq!(s.controller_dropped_events, 0, "{s:?}");
    // 1 s of events in 66 ms frames: the 15th closes only at the end of the stream.
    assert!(s.frames >= 14, "{s:?}");
    std::fs::remove_file(&path).unwrap();
}

#[test]
fn the_real_aedat4_recording_replays_as_fast_as_possible() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/aedat4/davis346.aedat4");
    assert_eq!(FileSource::open(&path).unwrap().format(), Format::Aedat4);
    // 78,830 events over 2.36 s of camera time (expected.json).
    let (wall, events, report) = replay(&path, Pacing::AsFastAsPossible);
    assert_eq!(events, 78_830);
    assert!(wall < Duration::from_millis(1500), "{wall:?}");
    // As fast as possible is lossless: every event of the file is decoded.
    assert_eq!(report.stats.events, 78_830, "{:?}", report.stats);
}

#[test]
fn an_unreadable_file_is_a_start_error_naming_the_file() {
    let e = Pipeline::builder()
        .replay_file("/nonexistent/rec.aedat")
        .placements(Placements::unpinned())
        .start()
        .err()
        .unwrap();
    assert!(e.to_string().contains("/nonexistent/rec.aedat"), "{e}");
}

#[test]
fn a_file_of_unknown_signature_is_refused_at_start_naming_the_expected_ones() {
    // The real AEDAT 4.0 test file with its first byte flipped: not replayed as anything.
    let mut bytes = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/aedat4/davis346.aedat4"
    ))
    .unwrap();
    bytes[0] ^= 0x01;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flipped.aedat4");
    std::fs::write(&path, &bytes).unwrap();
    let e = Pipeline::builder()
        .replay_file(&path)
        .placements(Placements::unpinned())
        .start()
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains(&format!(
            "{}: offset 0: unknown signature \"\\\"!AER-DAT4.0\"; expected fastslow recording \
             (\"FSLOWRAW\"), AEDAT 2.0 (\"#!AER-DAT2.0\") or AEDAT 4.0 (\"#!AER-DAT4.0\")",
            path.display()
        )),
        "{e}"
    );
}

//! `fastslow decode` detects its input format: a fastslow recording, AEDAT 2.0 and AEDAT 4.0
//! (and raw bulk bytes with `--format raw`) all print the same `t_us,x,y,p` CSV; an unknown
//! signature is refused.

use std::path::PathBuf;
use std::process::Command;

use fastslow::davis346::bias::BiasAddress;
use fastslow::davis346::wire::{DecoderConfig, Encoder, StreamGap};
use fastslow::events::{Event, Polarity};
use fastslow::formats::aedat::Aedat2Writer;
use fastslow::formats::recording::RecordingWriter;

fn decode(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .arg("decode")
        .args(args)
        .output()
        .expect("run fastslow");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fastslow-decode-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn pattern() -> Vec<Event> {
    (0..5000u64)
        .map(|i| {
            let pol = if i % 3 == 0 {
                Polarity::On
            } else {
                Polarity::Off
            };
            Event::new(i * 37, (i * 7 % 346) as u16, (i / 40 % 260) as u16, pol)
        })
        .collect()
}

fn csv_of(events: &[Event]) -> String {
    let mut s = String::from("t_us,x,y,p\n");
    for e in events {
        s.push_str(&format!(
            "{},{},{},{}\n",
            e.t_us,
            e.x,
            e.y,
            e.polarity.bit()
        ));
    }
    s
}

#[test]
fn recording_decodes_like_its_raw_transfers_and_lists_bias_writes() {
    let events = pattern();
    let mut encoder = Encoder::new(DecoderConfig::default());
    let mut raw = Vec::new();
    let mut writer = RecordingWriter::new(Vec::new()).unwrap();
    for chunk in events.chunks(700) {
        let mut transfer = Vec::new();
        encoder.encode_events(chunk, &mut transfer).unwrap();
        raw.extend_from_slice(&transfer);
        writer.write_transfer(&transfer).unwrap();
        writer
            .write_bias(chunk[0].t_us, BiasAddress::RefrBp, 0x41ED)
            .unwrap();
    }
    let rec_path = temp("stream.fsrec");
    std::fs::write(&rec_path, writer.finish().unwrap()).unwrap();
    let raw_path = temp("stream.bin");
    std::fs::write(&raw_path, &raw).unwrap();
    let bias_path = temp("bias.csv");

    let (ok, from_rec, err) = decode(&[
        "--bias-out",
        bias_path.to_str().unwrap(),
        rec_path.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert_eq!(from_rec, csv_of(&events));
    let (ok, from_raw, err) = decode(&["--format", "raw", raw_path.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert_eq!(from_raw, from_rec);
    let bias = std::fs::read_to_string(&bias_path).unwrap();
    assert_eq!(bias.lines().next(), Some("t_us,bias,word"));
    assert_eq!(bias.lines().count(), 1 + events.chunks(700).count());
    assert_eq!(bias.lines().nth(2), Some("25900,RefrBp,0x41ED"));

    let (ok, _, err) = decode(&[
        "--transfer-sizes",
        raw_path.to_str().unwrap(),
        rec_path.to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        err.contains("--transfer-sizes applies to raw bulk bytes"),
        "{err}"
    );
}

#[test]
fn recording_gaps_are_reported_and_time_resynchronises_after_them() {
    // pattern() spans several 2^15 µs wraps. Cut it into transfers of 925 µs (a real camera
    // commits at least every early-packet interval, 1 ms), lose a run of 41 of them (38 ms, more
    // than a wrap) and one more at the "host", and keep a gap record (with the arrival-time
    // difference: the transfers' end times) for each loss.
    let events = pattern();
    let mut encoder = Encoder::new(DecoderConfig::default());
    let mut writer = RecordingWriter::new(Vec::new()).unwrap();
    let mut kept = Vec::new();
    let (mut lost, mut lost_bytes, mut last_arrival) = (0u64, 0u64, 0u64);
    for (i, chunk) in events.chunks(25).enumerate() {
        let mut transfer = Vec::new();
        encoder.encode_events(chunk, &mut transfer).unwrap();
        let arrival = chunk.last().unwrap().t_us;
        if (50..91).contains(&i) || i == 120 {
            lost += 1;
            lost_bytes += transfer.len() as u64;
            continue;
        }
        if lost > 0 {
            writer
                .write_gap(StreamGap {
                    transfers: lost,
                    bytes: lost_bytes,
                    elapsed_us: Some(arrival - last_arrival),
                })
                .unwrap();
            lost = 0;
            lost_bytes = 0;
        }
        last_arrival = arrival;
        writer.write_transfer(&transfer).unwrap();
        kept.push(chunk);
    }
    let path = temp("gaps.fsrec");
    std::fs::write(&path, writer.finish().unwrap()).unwrap();
    let (ok, csv, err) = decode(&[path.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(
        err.contains("recording version 2: 2 gaps (42 transfers, ")
            && err.contains("0 resynchronisations uncertain"),
        "{err}"
    );
    // Every event printed is one that was recorded, with its exact time: no wrap was lost.
    let truth: std::collections::HashSet<String> =
        csv_of(&events).lines().map(str::to_owned).collect();
    let lines: Vec<&str> = csv.lines().collect();
    assert!(
        lines.iter().all(|l| truth.contains(*l)),
        "an event off the recorded truth"
    );
    let recorded: usize = kept.iter().map(|c| c.len()).sum();
    assert!(lines.len() > recorded * 9 / 10 && lines.len() <= recorded + 1);
}

#[test]
fn aedat2_prints_the_same_csv() {
    // Stamps as stored: a file whose first event is not at 0 keeps its offset.
    let events: Vec<Event> = pattern()
        .into_iter()
        .map(|mut e| {
            e.t_us += 1_234;
            e
        })
        .collect();
    let mut writer = Aedat2Writer::new(Vec::new(), 1_700_000_000_000).unwrap();
    for e in &events {
        writer.write_event(e).unwrap();
    }
    let path = temp("stream.aedat");
    std::fs::write(&path, writer.finish().unwrap()).unwrap();
    let (ok, csv, err) = decode(&[path.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert_eq!(csv, csv_of(&events));
}

#[test]
fn real_aedat4_recording_decodes_to_its_expected_statistics() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/aedat4/davis346.aedat4"
    );
    let (ok, csv, err) = decode(&[path]);
    assert!(ok, "{err}");
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("t_us,x,y,p"));
    assert_eq!(lines.next(), Some("1589163147368868,215,164,1"));
    assert_eq!(csv.lines().count(), 1 + 78_830);
    assert_eq!(csv.lines().last(), Some("1589163149728813,233,205,1"));
    let on = csv.lines().skip(1).filter(|l| l.ends_with(",1")).count();
    assert_eq!(on, 41_257);
}

#[test]
fn truncated_aedat4_names_file_and_offset() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/aedat4/davis346.aedat4"
    );
    let bytes = std::fs::read(path).unwrap();
    let cut = temp("cut.aedat4");
    std::fs::write(&cut, &bytes[..100_000]).unwrap();
    let (ok, _, err) = decode(&[cut.to_str().unwrap()]);
    assert!(!ok);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("cut.aedat4") && err.contains("byte"), "{err}");
}

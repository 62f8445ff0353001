//! AEDAT 2.0: writer → reader round trips and robustness against mutated or truncated files.

use fastslow::events::{Event, Polarity};
use fastslow::formats::aedat::aedat2::encode_dvs_address;
use fastslow::formats::aedat::{Aedat2Reader, Aedat2Writer, AedatErrorKind};
use fastslow::formats::{Format, detect};
use proptest::prelude::*;

/// Events with increasing timestamps (steps below 2³¹ µs, so wraps are unambiguous).
fn events_strategy() -> impl Strategy<Value = (u64, Vec<Event>)> {
    let step = prop_oneof![0u64..1000, 0u64..(1 << 31)];
    (
        any::<u32>(),
        proptest::collection::vec((step, 0u16..346, 0u16..260, any::<bool>()), 0..400),
    )
        .prop_map(|(start, raw)| {
            let mut t = u64::from(start);
            let events = raw
                .into_iter()
                .map(|(dt, x, y, on)| {
                    t += dt;
                    Event::new(t, x, y, if on { Polarity::On } else { Polarity::Off })
                })
                .collect();
            (u64::from(start), events)
        })
}

fn write(events: &[Event], creation_ms: u64) -> Vec<u8> {
    let mut w = Aedat2Writer::new(Vec::new(), creation_ms).unwrap();
    for e in events {
        w.write_event(e).unwrap();
    }
    assert_eq!(w.out_of_range, 0);
    w.finish().unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn write_then_read_round_trips((_, events) in events_strategy(), creation_ms in 0u64..4_000_000_000_000) {
        let bytes = write(&events, creation_ms);
        prop_assert_eq!(detect(&bytes), Some(Format::Aedat2));
        let mut reader = Aedat2Reader::from_bytes(&bytes).unwrap();
        prop_assert_eq!(reader.header().creation_time_ms, Some(creation_ms));
        let mut got = Vec::new();
        while reader.read_batch(&mut got).unwrap() > 0 {}
        let t0 = events.first().map_or(0, |e| e.t_us);
        let want: Vec<Event> = events.iter().map(|e| Event { t_us: e.t_us - t0, ..*e }).collect();
        prop_assert_eq!(&got, &want);
        let stats = reader.stats();
        prop_assert_eq!(stats.records, events.len() as u64);
        prop_assert_eq!(stats.dvs_events, events.len() as u64);
        prop_assert_eq!(stats.timestamp_backsteps, 0);
        let wraps = events.last().map_or(0, |e| (e.t_us >> 32) - (t0 >> 32));
        prop_assert_eq!(stats.timestamp_wraps, wraps);
        if let Some(first) = events.first() {
            // Absolute time = creation · 1000 + raw timestamp, as the reference computes it.
            prop_assert_eq!(
                reader.absolute_offset_us(),
                Some(creation_ms * 1000 + (first.t_us & 0xFFFF_FFFF))
            );
        }
    }

    #[test]
    fn mutated_or_truncated_files_never_panic(
        (_, events) in events_strategy(),
        cut in 0usize..4000,
        flips in proptest::collection::vec((0usize..4000, any::<u8>()), 0..8),
    ) {
        let mut bytes = write(&events, 1);
        for (at, value) in flips {
            let n = bytes.len();
            bytes[at % n] = value;
        }
        bytes.truncate(cut.min(bytes.len()));
        if let Ok(reader) = Aedat2Reader::from_bytes(&bytes) {
            let results: Vec<_> = reader.events().collect();
            // At most one error, and it is the last item.
            let errors = results.iter().filter(|r| r.is_err()).count();
            prop_assert!(errors <= 1);
            if errors == 1 {
                prop_assert!(results.last().is_some_and(|r| r.is_err()));
            }
        }
    }
}

#[test]
fn truncated_file_error_names_file_and_offset() {
    let path = std::env::temp_dir().join(format!("fastslow-trunc-{}.aedat", std::process::id()));
    let mut bytes = write(&[Event::new(5, 1, 2, Polarity::On)], 7);
    let data_offset = bytes.len() - 8;
    bytes.truncate(bytes.len() - 1);
    std::fs::write(&path, &bytes).unwrap();
    let mut reader = Aedat2Reader::open(&path).unwrap();
    let err = reader.read_batch(&mut Vec::new()).unwrap_err();
    std::fs::remove_file(&path).unwrap();
    assert!(matches!(
        err.kind,
        AedatErrorKind::Truncated {
            got: 7,
            need: 8,
            ..
        }
    ));
    assert_eq!(
        err.to_string(),
        format!(
            "{}: byte {data_offset}: truncated record (7 of 8 bytes)",
            path.display()
        )
    );
}

#[test]
fn writer_counts_out_of_range_pixels() {
    let mut w = Aedat2Writer::new(Vec::new(), 0).unwrap();
    w.write_event(&Event::new(0, 346, 0, Polarity::On)).unwrap();
    assert_eq!(w.out_of_range, 1);
    assert!(encode_dvs_address(345, 259, Polarity::On).is_some());
}

/// Every DVS pixel and polarity as the first record (some start with the byte `#`) decodes as
/// data, not as a header line.
#[test]
fn every_pixel_as_first_record_is_data() {
    let header = write(&[], 1);
    for y in 0..260u16 {
        for x in 0..346u16 {
            for polarity in [Polarity::Off, Polarity::On] {
                let mut bytes = header.clone();
                let event = Event::new(3, x, y, polarity);
                bytes.extend_from_slice(&encode_dvs_address(x, y, polarity).unwrap().to_be_bytes());
                bytes.extend_from_slice(&3u32.to_be_bytes());
                let mut reader = Aedat2Reader::from_bytes(&bytes).unwrap();
                let mut got = Vec::with_capacity(1);
                reader.read_batch(&mut got).unwrap();
                assert_eq!(got, vec![Event { t_us: 0, ..event }], "pixel ({x}, {y})");
            }
        }
    }
}

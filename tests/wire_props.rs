//! Property tests of the wire codec: encode → decode round trips over arbitrary streams with
//! wraps, resets, IMU samples, specials and invalid words; transfer-split invariance; no panics
//! on arbitrary bytes.

use fastslow::davis346::wire::words::{code, data_word};
use fastslow::davis346::wire::{
    DecodeStats, Decoder, DecoderConfig, Encoder, ImuRaw, ImuSample, Sideband, SpecialEvent,
    SpecialKind, StreamGap, TimeBase,
};
use fastslow::events::{Event, Polarity};
use proptest::prelude::*;

#[derive(Debug, Clone)]
enum Op {
    /// Events: (time step µs, x, y, ON?).
    Events(Vec<(u64, u16, u16, bool)>),
    /// Row burst: (time step µs, row, first x, ON bits): one Y word, many X words.
    Burst(u64, u16, u16, Vec<bool>),
    /// Long silence, µs (multi-wrap words).
    Gap(u64),
    Imu(ImuRaw),
    Special(SpecialKind),
    Reset,
    InvalidX(u16),
    InvalidY(u16),
}

fn op() -> impl Strategy<Value = Op> {
    let dt = prop_oneof![Just(0u64), 0u64..40, 0u64..70_000];
    let event = (dt, 0u16..346, 0u16..260, any::<bool>());
    let raw = (
        any::<[i16; 3]>(),
        any::<i16>(),
        any::<[i16; 3]>(),
        0u8..4,
        0u8..4,
    )
        .prop_map(|(accel, temp, gyro, accel_scale, gyro_scale)| ImuRaw {
            accel,
            temp,
            gyro,
            accel_scale,
            gyro_scale,
        });
    let kinds: Vec<SpecialKind> = SpecialKind::ALL[1..6].to_vec();
    prop_oneof![
        6 => prop::collection::vec(event, 0..40).prop_map(Op::Events),
        3 => (0u64..100, 0u16..260, 0u16..346, prop::collection::vec(any::<bool>(), 0..64))
            .prop_map(|(dt, y, x, p)| Op::Burst(dt, y, x, p)),
        1 => (1u64..(1 << 34)).prop_map(Op::Gap),
        1 => raw.prop_map(Op::Imu),
        1 => prop::sample::select(kinds).prop_map(Op::Special),
        1 => Just(Op::Reset),
        1 => (346u16..4096).prop_map(Op::InvalidX),
        1 => (260u16..4096).prop_map(Op::InvalidY),
    ]
}

/// What the decoder must produce, in the monotonic time base.
#[derive(Debug, Default)]
struct Expected {
    events: Vec<Event>,
    specials: Vec<SpecialEvent>,
    imu: Vec<ImuSample>,
    invalid_x: u64,
    invalid_y: u64,
    resets: u64,
}

/// Encodes `ops` and builds the expected output alongside (device time → monotonic time).
fn encode(ops: &[Op], config: &DecoderConfig) -> (Vec<u8>, Expected, Expected) {
    let mut enc = Encoder::new(*config);
    let mut bytes = Vec::new();
    let mut mono = Expected::default();
    let mut dev = Expected::default();
    let mut t = 0u64; // device time
    let mut epoch = 0u64;
    for op in ops {
        match op {
            Op::Events(list) => {
                let events: Vec<Event> = list
                    .iter()
                    .map(|&(dt, x, y, on)| {
                        t += dt;
                        Event::new(t, x, y, Polarity::from_bit(on as u8))
                    })
                    .collect();
                enc.encode_events(&events, &mut bytes).unwrap();
                for e in &events {
                    dev.events.push(*e);
                    mono.events.push(Event {
                        t_us: e.t_us + epoch,
                        ..*e
                    });
                }
            }
            Op::Burst(dt, y, x0, polarities) => {
                t += dt;
                let events: Vec<Event> = polarities
                    .iter()
                    .enumerate()
                    .map(|(k, &on)| {
                        Event::new(t, (x0 + k as u16) % 346, *y, Polarity::from_bit(on as u8))
                    })
                    .collect();
                enc.encode_events(&events, &mut bytes).unwrap();
                dev.events.extend(events.iter().copied());
                mono.events.extend(events.iter().map(|e| Event {
                    t_us: e.t_us + epoch,
                    ..*e
                }));
            }
            Op::Gap(g) => {
                t += g;
                enc.encode_time(t, &mut bytes).unwrap();
            }
            Op::Imu(raw) => {
                enc.encode_imu(t, raw, &mut bytes).unwrap();
                dev.imu.push(raw.to_sample(t, config));
                mono.imu.push(raw.to_sample(t + epoch, config));
            }
            Op::Special(kind) => {
                enc.encode_special(t, *kind, &mut bytes).unwrap();
                dev.specials.push(SpecialEvent {
                    t_us: t,
                    kind: *kind,
                });
                mono.specials.push(SpecialEvent {
                    t_us: t + epoch,
                    kind: *kind,
                });
            }
            Op::Reset => {
                enc.encode_timestamp_reset(t, &mut bytes).unwrap();
                dev.specials.push(SpecialEvent {
                    t_us: t,
                    kind: SpecialKind::TimestampReset,
                });
                mono.specials.push(SpecialEvent {
                    t_us: t + epoch,
                    kind: SpecialKind::TimestampReset,
                });
                epoch += t;
                t = 0;
                dev.resets += 1;
                mono.resets += 1;
            }
            Op::InvalidX(x) => {
                enc.encode_raw_word(data_word(code::X_ON, *x), &mut bytes);
                dev.invalid_x += 1;
                mono.invalid_x += 1;
            }
            Op::InvalidY(y) => {
                enc.encode_raw_word(data_word(code::Y_ADDRESS, *y), &mut bytes);
                dev.invalid_y += 1;
                mono.invalid_y += 1;
            }
        }
    }
    (bytes, mono, dev)
}

struct Decoded {
    events: Vec<Event>,
    side: Sideband,
    stats: DecodeStats,
}

/// Decodes `bytes` split at `cuts` (byte offsets; sorted and clamped here).
fn decode_split(config: DecoderConfig, bytes: &[u8], cuts: &[usize]) -> Decoded {
    let mut d = Decoder::new(config);
    let mut events = Vec::new();
    let mut side = Sideband::default();
    let mut cuts: Vec<usize> = cuts.iter().map(|&c| c.min(bytes.len())).collect();
    cuts.sort_unstable();
    let mut from = 0;
    for cut in cuts.into_iter().chain([bytes.len()]) {
        d.decode(&bytes[from..cut], &mut events, &mut side);
        from = cut;
    }
    Decoded {
        events,
        side,
        stats: *d.stats(),
    }
}

fn check(decoded: &Decoded, expected: &Expected) {
    assert_eq!(decoded.events, expected.events);
    assert_eq!(decoded.side.specials, expected.specials);
    assert_eq!(decoded.side.imu, expected.imu);
    assert_eq!(decoded.stats.invalid_x, expected.invalid_x);
    assert_eq!(decoded.stats.invalid_y, expected.invalid_y);
    assert_eq!(decoded.stats.resets, expected.resets);
    assert_eq!(decoded.stats.events, expected.events.len() as u64);
    assert_eq!(
        decoded.stats.unknown_specials + decoded.stats.imu_dropped + decoded.stats.orphan_words,
        0
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn round_trip_in_both_time_bases(ops in prop::collection::vec(op(), 0..30), imu_flips in 0u32..8) {
        let config = DecoderConfig::default().with_imu_orientation(imu_flips);
        let (bytes, mono, dev) = encode(&ops, &config);
        let decoded = decode_split(config, &bytes, &[]);
        check(&decoded, &mono);
        prop_assert!(decoded.events.windows(2).all(|w| w[0].t_us <= w[1].t_us), "monotonic time");
        let device = DecoderConfig { time_base: TimeBase::Device, ..config };
        check(&decode_split(device, &bytes, &[]), &dev);
    }

    #[test]
    fn round_trip_with_invert_xy(list in prop::collection::vec((0u64..50_000, 0u16..260, 0u16..346, any::<bool>()), 0..200)) {
        // Under invertXY the output x is the row word (< 260 raw rows), y the column (< 346).
        let config = DecoderConfig { dvs_invert_xy: true, ..DecoderConfig::default() };
        let (bytes, mono, _) = encode(&[Op::Events(list)], &config);
        check(&decode_split(config, &bytes, &[]), &mono);
    }

    #[test]
    fn even_transfer_splits_do_not_change_the_output(
        ops in prop::collection::vec(op(), 0..20),
        cuts in prop::collection::vec(any::<usize>(), 0..12),
    ) {
        let config = DecoderConfig::default();
        let (bytes, _, _) = encode(&ops, &config);
        let whole = decode_split(config, &bytes, &[]);
        let even: Vec<usize> = cuts.iter().map(|c| (c % (bytes.len() + 1)) & !1).collect();
        let split = decode_split(config, &bytes, &even);
        prop_assert_eq!(&split.events, &whole.events);
        prop_assert_eq!(&split.side.specials, &whole.side.specials);
        prop_assert_eq!(&split.side.imu, &whole.side.imu);
        prop_assert_eq!(DecodeStats { transfers: 0, ..split.stats }, DecodeStats { transfers: 0, ..whole.stats });
    }

    #[test]
    fn arbitrary_bytes_split_anywhere_never_panic_and_split_evenly_agree(
        bytes in prop::collection::vec(any::<u8>(), 0..4096),
        cuts in prop::collection::vec(any::<usize>(), 0..8),
        orientation in 0u32..8,
        invert in any::<bool>(),
    ) {
        let config = DecoderConfig { dvs_invert_xy: invert, ..DecoderConfig::default() }
            .with_aps_orientation(orientation)
            .with_imu_orientation(orientation);
        let any_cuts: Vec<usize> = cuts.iter().map(|c| c % (bytes.len() + 1)).collect();
        let odd = decode_split(config, &bytes, &any_cuts);
        prop_assert!(odd.stats.odd_bytes <= any_cuts.len() as u64 + 1);
        let whole = decode_split(config, &bytes, &[]);
        let even: Vec<usize> = any_cuts.iter().map(|c| c & !1).collect();
        let split = decode_split(config, &bytes, &even);
        prop_assert_eq!(&split.events, &whole.events);
        prop_assert_eq!(&split.side.specials, &whole.side.specials);
        prop_assert_eq!(split.side.frames.len(), whole.side.frames.len());
        for e in &whole.events {
            let (w, h) = config.dvs_output_size();
            prop_assert!(e.x < w && e.y < h);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn aps_frames_round_trip_in_any_orientation(
        x0 in 0u16..340, y0 in 0u16..255, w in 1u16..7, h in 1u16..6,
        orientation in 0u32..8, seed in any::<u64>(), cycles in 0u32..(1 << 30), global in any::<bool>(),
    ) {
        use fastslow::davis346::wire::{ApsFrame, ApsRoi};
        let config = DecoderConfig::default().with_aps_orientation(orientation);
        let roi = ApsRoi { start_x: x0, start_y: y0, end_x: x0 + w - 1, end_y: y0 + h - 1 };
        let pixels: Vec<u16> = (0..w as u64 * h as u64)
            .map(|i| ((seed.wrapping_mul(i + 1) >> 20) % 1024) as u16 * 64)
            .collect();
        let frame = ApsFrame {
            start_us: 100, end_us: 900, exposure_start_us: Some(150), exposure_end_us: Some(400),
            exposure_cycles: cycles, exposure_us: cycles as f32 / config.adc_clock_mhz,
            global_shutter: global, roi, width: w, height: h, pixels,
        };
        let mut enc = Encoder::new(config);
        let mut bytes = Vec::new();
        enc.encode_aps_frame(&frame, &mut bytes).unwrap();
        enc.encode_aps_frame(&ApsFrame { start_us: 1000, end_us: 1100, exposure_start_us: None, exposure_end_us: None, ..frame.clone() }, &mut bytes).unwrap();
        let mut d = Decoder::new(config);
        let (mut events, mut side) = (Vec::new(), Sideband::default());
        d.decode(&bytes, &mut events, &mut side);
        prop_assert_eq!(side.frames.len(), 2);
        prop_assert_eq!(&side.frames[0], &frame);
        prop_assert_eq!(&side.frames[1].pixels, &frame.pixels);
        prop_assert_eq!(d.stats().aps_frames_dropped + d.stats().aps_samples_ignored + d.stats().orphan_words, 0);
        // Recycled buffers are reused for the next frame.
        let recycled = side.frames.pop().unwrap();
        d.recycle_frame(recycled);
        side.clear();
        d.decode(&bytes, &mut events, &mut side);
        prop_assert_eq!(side.frames.len(), 2);
        prop_assert_eq!(&side.frames[1].pixels, &frame.pixels);
    }
}

/// Dense streams (≤ 200 µs between events) cut into transfers of up to 20 events (≤ 4 ms each,
/// as a camera's early-packet commit keeps them short), with any subset of transfers lost.
fn lossy_stream() -> impl Strategy<Value = (Vec<Event>, usize, Vec<bool>)> {
    (
        prop::collection::vec((0u64..200, 0u16..346, 0u16..260, any::<bool>()), 1..3000),
        1usize..20,
        prop::collection::vec(prop::bool::weighted(0.3), 1..400),
    )
        .prop_map(|(raw, per, lost)| {
            let mut t = 0;
            let events = raw
                .into_iter()
                .map(|(dt, x, y, on)| {
                    t += dt;
                    Event::new(t, x, y, if on { Polarity::On } else { Polarity::Off })
                })
                .collect();
            (events, per, lost)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// After any pattern of lost transfers, told with the arrival-time difference, every event
    /// decoded is one that was sent, with its exact time: no lost wrap shifts the time base.
    #[test]
    fn resynchronised_time_equals_ground_truth((events, per, lost) in lossy_stream()) {
        let mut enc = Encoder::default();
        let mut d = Decoder::default();
        let (mut out, mut side) = (Vec::new(), Sideband::default());
        let (mut gap_transfers, mut gap_bytes, mut last_arrival) = (0u64, 0u64, 0u64);
        for (i, chunk) in events.chunks(per).enumerate() {
            let mut bytes = Vec::new();
            enc.encode_events(chunk, &mut bytes).unwrap();
            let arrival = chunk.last().map_or(0, |e| e.t_us);
            if lost.get(i % lost.len()).copied().unwrap_or(false) {
                gap_transfers += 1;
                gap_bytes += bytes.len() as u64;
                continue;
            }
            if gap_transfers > 0 {
                d.note_loss(StreamGap {
                    transfers: gap_transfers,
                    bytes: gap_bytes,
                    elapsed_us: Some(arrival - last_arrival),
                });
                gap_transfers = 0;
                gap_bytes = 0;
            }
            last_arrival = arrival;
            d.decode(&bytes, &mut out, &mut side);
        }
        let truth: std::collections::HashSet<Event> = events.iter().copied().collect();
        prop_assert!(out.iter().all(|e| truth.contains(e)));
        prop_assert!(out.windows(2).all(|w| w[0].t_us <= w[1].t_us));
        prop_assert_eq!(d.stats().resync_uncertain, 0);
    }
}

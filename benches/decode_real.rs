//! Decoder throughput on streams with realistic burst statistics, each beside a minimal scalar
//! decoding loop written here (the baseline), timed in the same run, rounds interleaved:
//!
//! - `aedat4_davis346`: the bundled DAVIS346 AEDAT 4.0 recording (`tests/data/aedat4/`, a road
//!   seen by a real camera) re-encoded to wire words by the crate's encoder, repeated end to
//!   end (time continuing) to 1 M events;
//! - `sim_corridor_1mps`, `sim_corridor_5mps`: the simulator's corridor (full array, high
//!   light, jAER default biases, constant speed) for 2 s and 0.5 s of camera time, encoded;
//! - `dense_bursts`: one Y word then 1–12 X words per burst (uniform), the next burst 1–5 µs
//!   later (one timestamp word per burst), random rows, columns and polarities, 4 M events;
//! - `y_per_x`: a Y word before every X word, a timestamp word every 16 events (worst case);
//! - `best_case_200x_rows`: one Y then 200 X words per row (a best case no scene produces).
//!
//! Every stream is decoded in 8,192-byte transfers (libcaer's size) into a reused vector; both
//! decoders' events are checked equal first. Each of 15 rounds times both decoders (order
//! alternating) over the whole stream, repeated to at least 40 ms; the report is the median
//! rate of each and the median and range of the per-round ratio fastslow ÷ minimal. The bench
//! pins itself to the last core. `FASTSLOW_DECODE_ROUNDS=N` changes the number of rounds.
//!
//! `cargo bench --bench decode_real`

use std::hint::black_box;
use std::sync::Arc;
use std::time::Instant;

use fastslow::davis346::wire::{Decoder, Encoder, Sideband};
use fastslow::events::{Event, Polarity};
use fastslow::formats::aedat::Aedat4Reader;
use fastslow::sim::traversal::SpeedProfile;
use fastslow::sim::{Brightness, SimConfig, Simulator};

const TRANSFER_BYTES: usize = 8192;
/// DAVIS346 array (the decoder's default configuration).
const SIZE_X: u16 = 346;
const SIZE_Y: u16 = 260;

/// The baseline: the simplest correct loop over 16-bit words for DVS streams (timestamp, wrap,
/// Y and X words; everything else skipped), with the decoder's range checks.
struct Minimal {
    base: u64,
    now: u64,
    y: u16,
}

impl Minimal {
    fn new() -> Self {
        Self {
            base: 0,
            now: 0,
            y: 0,
        }
    }

    #[inline(never)]
    fn decode(&mut self, bytes: &[u8], out: &mut Vec<Event>) -> usize {
        let start = out.len();
        for pair in bytes.chunks_exact(2) {
            let w = u16::from_le_bytes([pair[0], pair[1]]);
            if w & 0x8000 != 0 {
                self.now = self.base + (w & 0x7FFF) as u64;
                continue;
            }
            let data = w & 0x0FFF;
            match w >> 12 {
                1 if data < SIZE_Y => self.y = data,
                2 | 3 if data < SIZE_X => out.push(Event {
                    t_us: self.now,
                    x: data,
                    y: self.y,
                    polarity: Polarity::from_bit((w >> 12) as u8 & 1),
                }),
                7 => {
                    self.base += 0x8000 * data as u64;
                    self.now = self.base;
                }
                _ => {}
            }
        }
        out.len() - start
    }
}

/// xorshift64*: deterministic draws for the synthetic streams.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        ((self.next() >> 32) * n) >> 32
    }
}

fn encode(events: &[Event]) -> Vec<u8> {
    let mut bytes = Vec::new();
    Encoder::default()
        .encode_events(events, &mut bytes)
        .expect("stream encodes");
    bytes
}

fn aedat4() -> Vec<Event> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/aedat4/davis346.aedat4"
    );
    let bytes = std::fs::read(path).expect("bundled AEDAT 4.0 recording");
    let mut reader = Aedat4Reader::from_bytes(&bytes).expect("recording opens");
    let mut one = Vec::new();
    let mut batch = Vec::new();
    loop {
        batch.clear();
        if reader.read_batch(&mut batch).expect("recording reads") == 0 {
            break;
        }
        one.extend_from_slice(&batch);
    }
    // Device time from 0; the few out-of-order stamps are held at the latest time so far.
    let t0 = one.first().map_or(0, |e| e.t_us);
    let mut latest = 0;
    for e in &mut one {
        latest = e.t_us.saturating_sub(t0).max(latest);
        e.t_us = latest;
    }
    let span = latest + 1;
    let copies = (1_000_000 / one.len().max(1)).max(1);
    (0..copies as u64)
        .flat_map(|k| {
            one.iter().map(move |e| Event {
                t_us: e.t_us + k * span,
                ..*e
            })
        })
        .collect()
}

fn corridor(speed_mps: f64, seconds: f64) -> Vec<Event> {
    let cfg = SimConfig {
        brightness: Brightness::High,
        speed_mps,
        speed_profile: SpeedProfile::Constant,
        start_m: 5.0,
        ..SimConfig::default()
    };
    let world = Simulator::build_world(&cfg).expect("world builds");
    let mut sim = Simulator::with_world(cfg, Arc::clone(&world)).expect("simulator builds");
    let mut events = Vec::new();
    sim.run_until((seconds * 1e6) as u64, &mut events);
    events
}

fn dense_bursts(n: usize) -> Vec<Event> {
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let mut events = Vec::with_capacity(n + 12);
    let mut t = 0;
    while events.len() < n {
        t += 1 + rng.below(5);
        let y = rng.below(SIZE_Y as u64) as u16;
        for _ in 0..1 + rng.below(12) {
            let x = rng.below(SIZE_X as u64) as u16;
            events.push(Event::new(t, x, y, Polarity::from_bit(rng.below(2) as u8)));
        }
    }
    events
}

fn y_per_x(n: usize) -> Vec<Event> {
    (0..n)
        .map(|i| {
            let p = Polarity::from_bit((i & 1) as u8);
            Event::new((i / 16) as u64, (i * 7 % 346) as u16, (i % 260) as u16, p)
        })
        .collect()
}

fn rows_200(n: usize) -> Vec<Event> {
    (0..n)
        .map(|i| {
            let row = i / 200;
            let x = (i % 200) as u16 + 73;
            let p = Polarity::from_bit((i % 3 == 0) as u8);
            Event::new(row as u64 * 3, x, (row % 260) as u16, p)
        })
        .collect()
}

/// Word counts of an encoded stream: (X, Y, timestamp and wrap) words.
fn word_mix(bytes: &[u8]) -> (u64, u64, u64) {
    let (mut x, mut y, mut t) = (0, 0, 0);
    for p in bytes.chunks_exact(2) {
        let w = u16::from_le_bytes([p[0], p[1]]);
        match w >> 12 {
            _ if w & 0x8000 != 0 => t += 1,
            1 => y += 1,
            2 | 3 => x += 1,
            7 => t += 1,
            _ => {}
        }
    }
    (x, y, t)
}

fn run_fastslow(bytes: &[u8], out: &mut Vec<Event>, side: &mut Sideband) -> usize {
    let mut decoder = Decoder::default();
    let mut total = 0;
    for transfer in bytes.chunks(TRANSFER_BYTES) {
        out.clear();
        total += decoder.decode(black_box(transfer), out, side);
        black_box(&*out);
    }
    total
}

fn run_minimal(bytes: &[u8], out: &mut Vec<Event>) -> usize {
    let mut m = Minimal::new();
    let mut total = 0;
    for transfer in bytes.chunks(TRANSFER_BYTES) {
        out.clear();
        total += m.decode(black_box(transfer), out);
        black_box(&*out);
    }
    total
}

/// Every event of both decoders, transfer by transfer.
fn check_equal(bytes: &[u8]) {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let mut decoder = Decoder::default();
    let mut side = Sideband::default();
    let mut m = Minimal::new();
    let mut out = Vec::with_capacity(TRANSFER_BYTES / 2);
    for transfer in bytes.chunks(TRANSFER_BYTES) {
        out.clear();
        decoder.decode(transfer, &mut out, &mut side);
        a.extend_from_slice(&out);
        out.clear();
        m.decode(transfer, &mut out);
        b.extend_from_slice(&out);
    }
    assert_eq!(a.len(), b.len(), "event counts differ");
    assert!(a == b, "the decoders' events differ");
}

/// Seconds per pass of `f`, repeated to at least 40 ms.
fn time_passes(mut f: impl FnMut() -> usize, events: usize) -> f64 {
    let mut passes = 0u32;
    let start = Instant::now();
    loop {
        assert_eq!(f(), events);
        passes += 1;
        let dt = start.elapsed().as_secs_f64();
        if dt >= 0.04 {
            return dt / passes as f64;
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    // `cargo bench` passes `--bench`; a filter argument selects streams by substring.
    let filter: Option<String> = std::env::args().skip(1).find(|a| !a.starts_with('-'));
    let rounds: usize = std::env::var("FASTSLOW_DECODE_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(15);
    if let Some(core) = core_affinity::get_core_ids().and_then(|c| c.last().copied()) {
        core_affinity::set_for_current(core);
    }
    type Build = fn() -> Vec<Event>;
    let streams: [(&str, Build); 6] = [
        ("aedat4_davis346", aedat4),
        ("sim_corridor_1mps", || corridor(1.0, 2.0)),
        ("sim_corridor_5mps", || corridor(5.0, 0.5)),
        ("dense_bursts", || dense_bursts(4 << 20)),
        ("y_per_x", || y_per_x(1 << 20)),
        ("best_case_200x_rows", || rows_200(1 << 20)),
    ];
    println!(
        "| stream | events | X per Y word | time words per event | fastslow M events/s | minimal loop M events/s | ratio median (min–max of {rounds} rounds) |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (name, build) in streams {
        if filter.as_ref().is_some_and(|f| !name.contains(f.as_str())) {
            continue;
        }
        let events = build();
        let bytes = encode(&events);
        check_equal(&bytes);
        let (x, y, t) = word_mix(&bytes);
        let n = events.len();
        let mut out = Vec::with_capacity(TRANSFER_BYTES / 2);
        let mut side = Sideband::default();
        let (mut fast, mut slow, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
        for round in 0..rounds {
            let mut tf = 0.0;
            let mut tm = 0.0;
            for k in 0..2 {
                if (round + k) % 2 == 0 {
                    tf = time_passes(|| run_fastslow(&bytes, &mut out, &mut side), n);
                } else {
                    tm = time_passes(|| run_minimal(&bytes, &mut out), n);
                }
            }
            fast.push(n as f64 / tf / 1e6);
            slow.push(n as f64 / tm / 1e6);
            ratio.push(tm / tf);
        }
        let (lo, hi) = ratio
            .iter()
            .fold((f64::MAX, f64::MIN), |(l, h), &r| (l.min(r), h.max(r)));
        println!(
            "| {name} | {n} | {:.2} | {:.3} | {:.0} | {:.0} | {:.2} ({lo:.2}–{hi:.2}) |",
            x as f64 / y.max(1) as f64,
            t as f64 / n as f64,
            median(fast),
            median(slow),
            median(ratio),
        );
    }
}

//! Decoder throughput in events/s on two synthetic streams, decoded in 8,192-byte transfers
//! (libcaer's transfer size) into a reused event vector:
//!
//! - `dense_rows`: one Y word then 200 X words per row, a timestamp word per row (a best case no
//!   scene produces; `decode_real` has realistic streams beside a minimal decoding loop);
//! - `y_per_x`: a Y word before every X word (worst case), a timestamp word every 16 events.
//!
//! Also `encode/dense_rows`: encoder throughput. Run: `cargo bench --bench decode`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fastslow::davis346::wire::{Decoder, Encoder, Sideband};
use fastslow::events::{Event, Polarity};
use std::hint::black_box;

const TRANSFER_BYTES: usize = 8192;
const EVENTS: usize = 1 << 20;

fn dense_rows() -> Vec<Event> {
    (0..EVENTS)
        .map(|i| {
            let row = i / 200;
            let x = (i % 200) as u16 + 73;
            let p = Polarity::from_bit((i % 3 == 0) as u8);
            Event::new(row as u64 * 3, x, (row % 260) as u16, p)
        })
        .collect()
}

fn y_per_x() -> Vec<Event> {
    (0..EVENTS)
        .map(|i| {
            let p = Polarity::from_bit((i & 1) as u8);
            Event::new((i / 16) as u64, (i * 7 % 346) as u16, (i % 260) as u16, p)
        })
        .collect()
}

fn bench_stream(c: &mut Criterion, name: &str, events: &[Event]) {
    let mut bytes = Vec::new();
    Encoder::default()
        .encode_events(events, &mut bytes)
        .expect("synthetic stream encodes");
    let mut out = Vec::with_capacity(TRANSFER_BYTES / 2);
    let mut side = Sideband::default();
    let mut group = c.benchmark_group("decode");
    group.throughput(Throughput::Elements(events.len() as u64));
    group.bench_function(name, |b| {
        b.iter(|| {
            let mut decoder = Decoder::default();
            let mut total = 0usize;
            for transfer in bytes.chunks(TRANSFER_BYTES) {
                out.clear();
                total += decoder.decode(black_box(transfer), &mut out, &mut side);
                black_box(&out);
            }
            assert_eq!(total, events.len());
            total
        })
    });
    group.finish();
}

/// Encoder throughput (the emulated camera's hot path) on the dense-row stream, in chunks of
/// 4,096 events into a reused byte buffer.
fn bench_encode(c: &mut Criterion, events: &[Event]) {
    let mut out = Vec::with_capacity(4096 * 6);
    let mut group = c.benchmark_group("encode");
    group.throughput(Throughput::Elements(events.len() as u64));
    group.bench_function("dense_rows", |b| {
        b.iter(|| {
            let mut encoder = Encoder::default();
            let mut bytes = 0usize;
            for chunk in events.chunks(4096) {
                out.clear();
                encoder
                    .encode_events(black_box(chunk), &mut out)
                    .expect("encodes");
                bytes += out.len();
            }
            black_box(bytes)
        })
    });
    group.finish();
}

fn decode_benches(c: &mut Criterion) {
    let dense = dense_rows();
    bench_stream(c, "dense_rows", &dense);
    bench_stream(c, "y_per_x", &y_per_x());
    bench_encode(c, &dense);
}

criterion_group!(benches, decode_benches);
criterion_main!(benches);

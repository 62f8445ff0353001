//! Streaming-read memory bandwidth of one core, to put the matcher's GB/s beside: sums a
//! buffer of u64 (vectorised by the compiler) that is larger than L2 (32 MiB) and larger than
//! the 300 MiB L3 of the development machine (512 MiB).
//! `cargo bench --bench vpr_bandwidth`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

fn sum(data: &[u64]) -> u64 {
    // Eight independent lanes so the adds are not one dependency chain.
    let mut acc = [0u64; 8];
    for c in data.chunks_exact(8) {
        for (a, v) in acc.iter_mut().zip(c) {
            *a = a.wrapping_add(*v);
        }
    }
    acc.iter().fold(0, |s, &a| s.wrapping_add(a))
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("stream_read");
    for mib in [32usize, 512] {
        let data: Vec<u64> = (0..mib * 1024 * 1024 / 8).map(|i| i as u64).collect();
        g.throughput(Throughput::Bytes((data.len() * 8) as u64));
        g.bench_function(format!("{mib}MiB"), |b| b.iter(|| sum(black_box(&data))));
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);

//! One query and 8 batched queries against 1,000 / 3,000 / 10,000 references (5,590-value
//! descriptors, rows padded to 5,632), f32 and u8, per kernel, with the scalar baseline; and
//! against 100,000 references (2.25 GB f32, 563 MB u8: far larger than any cache) for the
//! AVX2 and AVX-512 kernels (`query_large`).
//! Single-query groups report bytes of the database scanned per second (Throughput::Bytes;
//! references/s = that / row bytes, 22,528 B f32 and 5,632 B u8); batched groups report
//! query–reference comparisons per second (Throughput::Elements). `quantize` times the u8
//! code of one query (the batched u8 pass quantises its eight queries on every call).
//! `cargo bench --bench vpr_matcher`.

use criterion::{
    BenchmarkId, Criterion, SamplingMode, Throughput, criterion_group, criterion_main,
};
#[path = "common/descriptors.rs"]
mod descriptors;
#[path = "common/isa.rs"]
mod isa;

use descriptors::{database, descriptor};
use fastslow::simd::Isa;
use fastslow::vpr::database::Quantizer;
use fastslow::vpr::matcher::{BATCH, Matcher};
use std::hint::black_box;

/// Single and batched queries against a database far larger than the caches.
fn bench_large(c: &mut Criterion) {
    let n = 100_000;
    let queries: Vec<Vec<f32>> = (0..BATCH as u64)
        .map(|i| descriptor(1_000_000 + i))
        .collect();
    let qs: Vec<&[f32]> = queries.iter().map(|q| &q[..]).collect();
    let db = database(n);
    let qdb = db.quantize(Quantizer::default());
    let mut out = vec![0.0f32; n * BATCH];
    let kernels = isa::kernels(&[Isa::Avx2, Isa::Avx512]);
    let mut g = c.benchmark_group(format!("query_large/{n}"));
    g.sampling_mode(SamplingMode::Flat);
    for k in kernels {
        let mut m = Matcher::with_isa(k);
        g.throughput(Throughput::Bytes(db.scan_bytes() as u64));
        g.bench_function(BenchmarkId::new("single_f32", k.name()), |b| {
            b.iter(|| m.distances(&db, black_box(qs[0]), &mut out[..n]))
        });
        g.throughput(Throughput::Bytes(qdb.scan_bytes() as u64));
        g.bench_function(BenchmarkId::new("single_u8", k.name()), |b| {
            b.iter(|| m.distances_quantized(&qdb, black_box(qs[0]), &mut out[..n]))
        });
        g.throughput(Throughput::Elements((n * BATCH) as u64));
        g.bench_function(BenchmarkId::new("batch8_f32", k.name()), |b| {
            b.iter(|| m.distances_batch(&db, black_box(&qs), &mut out))
        });
        g.bench_function(BenchmarkId::new("batch8_u8", k.name()), |b| {
            b.iter(|| m.distances_batch_quantized(&qdb, black_box(&qs), &mut out))
        });
    }
    g.finish();
}

/// Quantising one seed-mode query into its u8 row (values per second).
fn bench_quantize(c: &mut Criterion) {
    let q = descriptor(1_000_000);
    let quantizer = Quantizer::default();
    let mut row = vec![0u8; fastslow::vpr::database::padded_len(q.len())];
    let mut g = c.benchmark_group("quantize");
    g.throughput(Throughput::Elements(q.len() as u64));
    g.bench_function("seed_query", |b| {
        b.iter(|| quantizer.quantize_into(black_box(&q), &mut row))
    });
    g.finish();
}

fn bench(c: &mut Criterion) {
    let queries: Vec<Vec<f32>> = (0..BATCH as u64)
        .map(|i| descriptor(1_000_000 + i))
        .collect();
    let qs: Vec<&[f32]> = queries.iter().map(|q| &q[..]).collect();
    for n in [1_000usize, 3_000, 10_000] {
        let db = database(n);
        let qdb = db.quantize(Quantizer::default());
        let mut out = vec![0.0f32; n * BATCH];

        let mut g = c.benchmark_group(format!("query_single/{n}"));
        g.throughput(Throughput::Bytes(db.scan_bytes() as u64));
        for &k in &isa::kernels(&Isa::ALL) {
            let mut m = Matcher::with_isa(k);
            g.bench_function(BenchmarkId::new("f32", k.name()), |b| {
                b.iter(|| m.distances(&db, black_box(qs[0]), &mut out[..n]))
            });
        }
        g.throughput(Throughput::Bytes(qdb.scan_bytes() as u64));
        for &k in &isa::kernels(&Isa::ALL) {
            let mut m = Matcher::with_isa(k);
            g.bench_function(BenchmarkId::new("u8", k.name()), |b| {
                b.iter(|| m.distances_quantized(&qdb, black_box(qs[0]), &mut out[..n]))
            });
        }
        g.finish();

        let mut g = c.benchmark_group(format!("query_batch8/{n}"));
        g.throughput(Throughput::Elements((n * BATCH) as u64));
        for &k in &isa::kernels(&Isa::ALL) {
            let mut m = Matcher::with_isa(k);
            g.bench_function(BenchmarkId::new("f32", k.name()), |b| {
                b.iter(|| m.distances_batch(&db, black_box(&qs), &mut out))
            });
            let mut m = Matcher::with_isa(k);
            g.bench_function(BenchmarkId::new("u8", k.name()), |b| {
                b.iter(|| m.distances_batch_quantized(&qdb, black_box(&qs), &mut out))
            });
        }
        g.finish();
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(2)).warm_up_time(std::time::Duration::from_millis(500));
    targets = bench_quantize, bench, bench_large
}
criterion_main!(benches);

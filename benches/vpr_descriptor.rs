//! Descriptor cost per frame: whole seed-mode / fast-mode descriptor and patch normalisation
//! alone, per kernel. `cargo bench --bench vpr_descriptor`.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use fastslow::events::PIXELS;
use fastslow::simd::Isa;
use fastslow::vpr::descriptor::{DescriptorExtractor, FramePlanes};
use fastslow::vpr::kernels::Kernels;
use fastslow::vpr::{SEED_DESCRIPTOR_LEN, SMALL_HEIGHT, SMALL_WIDTH};
use std::hint::black_box;

#[path = "common/isa.rs"]
mod isa;

/// A sparse event frame: about 15 % of pixels active per polarity, counts 1..8.
fn planes(seed: u64) -> (Vec<u8>, Vec<u8>) {
    let mut s = seed;
    let mut plane = || {
        (0..PIXELS)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                if s % 100 < 15 {
                    1 + (s >> 32) as u8 % 8
                } else {
                    0
                }
            })
            .collect::<Vec<u8>>()
    };
    (plane(), plane())
}

fn bench(c: &mut Criterion) {
    let (off, on) = planes(42);
    let p = FramePlanes {
        b: &off,
        g: None,
        r: &on,
    };
    let mut g = c.benchmark_group("descriptor");
    g.throughput(Throughput::Elements(1));
    for &k in &isa::kernels(&Isa::ALL) {
        let mut ex = DescriptorExtractor::with_isa(k);
        let mut out64 = vec![0.0f64; SEED_DESCRIPTOR_LEN];
        let mut out32 = vec![0.0f32; 5632];
        g.bench_function(format!("seed/{}", k.name()), |b| {
            b.iter(|| ex.seed(black_box(p), &mut out64))
        });
        g.bench_function(format!("fast/{}", k.name()), |b| {
            b.iter(|| ex.fast(black_box(p), &mut out32))
        });
    }
    let mut ex = DescriptorExtractor::new();
    let small = ex.small_image(p).map(<[u8]>::to_vec).unwrap_or_default();
    for &k in &isa::kernels(&Isa::ALL) {
        let mut out64 = vec![0.0f64; SEED_DESCRIPTOR_LEN];
        let mut out32 = vec![0.0f32; SEED_DESCRIPTOR_LEN];
        g.bench_function(format!("patchnorm_f64/{}", k.name()), |b| {
            b.iter(|| {
                Kernels::new(k).patch_norm_f64(
                    black_box(&small),
                    SMALL_WIDTH,
                    SMALL_HEIGHT,
                    &mut out64,
                )
            })
        });
        g.bench_function(format!("patchnorm_f32/{}", k.name()), |b| {
            b.iter(|| {
                Kernels::new(k).patch_norm_f32(
                    black_box(&small),
                    SMALL_WIDTH,
                    SMALL_HEIGHT,
                    &mut out32,
                )
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);

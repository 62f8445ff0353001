//! Streaming-read memory bandwidth of one core, to put the matcher's GB/s beside.
//!
//! Reads a buffer of 32 MiB (beyond the 2 MiB L2; in the shared L3) and one of 1 GiB (well
//! beyond the 300 MiB the VM reports as L3) with several loops, so the best a core can stream is
//! measured rather than one loop's limit:
//! - `u64`: the compiler-vectorised sum of u64 words with eight independent lanes (the old bench);
//! - `avx2`: 256-bit loads, eight independent accumulators, 256 B per iteration;
//! - `avx512`: 512-bit loads, eight accumulators, 512 B per iteration;
//! - `avx512-pf`: the same plus software prefetch 4 KiB ahead (what the matcher kernels do);
//! - `avx512-pf-huge`: the same on a 2 MiB-aligned buffer advised `MADV_HUGEPAGE` (Linux).
//!
//! `cargo bench --bench vpr_bandwidth`. The SIMD loops run only when the CPU has the features.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

#[path = "common/stream.rs"]
mod stream;
#[cfg(target_arch = "x86_64")]
use stream::simd;
use stream::sum_u64;

/// A zero-filled, 2 MiB-aligned anonymous mapping advised to use transparent huge pages.
#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
struct HugeBuf {
    base: *mut libc::c_void,
    map_len: usize,
    data: *mut u64,
    words: usize,
}

#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
impl HugeBuf {
    fn new(bytes: usize) -> Option<Self> {
        const HUGE: usize = 2 << 20;
        let map_len = bytes + HUGE;
        // SAFETY: a fresh private anonymous mapping; checked for failure below.
        let base = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                map_len,
                libc::PROT_READ | libc::PROT_WRITE,
                libc::MAP_PRIVATE | libc::MAP_ANONYMOUS,
                -1,
                0,
            )
        };
        if base == libc::MAP_FAILED {
            return None;
        }
        let offset = (HUGE - base as usize % HUGE) % HUGE;
        // SAFETY: offset < HUGE, so [offset, offset + bytes) lies inside the mapping.
        let data = unsafe { base.cast::<u8>().add(offset) };
        // SAFETY: the range is inside the mapping; the advice is only a hint.
        unsafe { libc::madvise(data.cast(), bytes, libc::MADV_HUGEPAGE) };
        let words = bytes / 8;
        let mut b = Self {
            base,
            map_len,
            data: data.cast(),
            words,
        };
        for (i, w) in b.as_mut_slice().iter_mut().enumerate() {
            *w = i as u64;
        }
        Some(b)
    }

    fn as_slice(&self) -> &[u64] {
        // SAFETY: `data` is 8-aligned, inside the live mapping, and holds `words` words.
        unsafe { std::slice::from_raw_parts(self.data, self.words) }
    }

    fn as_mut_slice(&mut self) -> &mut [u64] {
        // SAFETY: as in `as_slice`; the borrow is exclusive.
        unsafe { std::slice::from_raw_parts_mut(self.data, self.words) }
    }
}

#[cfg(all(target_os = "linux", target_arch = "x86_64"))]
impl Drop for HugeBuf {
    fn drop(&mut self) {
        // SAFETY: unmaps exactly the mapping created in `new`.
        unsafe { libc::munmap(self.base, self.map_len) };
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("stream_read");
    for mib in [32usize, 1024] {
        let bytes = mib << 20;
        let data: Vec<u64> = (0..bytes / 8).map(|i| i as u64).collect();
        g.throughput(Throughput::Bytes(bytes as u64));
        g.bench_function(format!("{mib}MiB/u64"), |b| {
            b.iter(|| sum_u64(black_box(&data)))
        });
        #[cfg(target_arch = "x86_64")]
        {
            if fastslow::simd::Avx2::new().is_some() {
                g.bench_function(format!("{mib}MiB/avx2"), |b| {
                    // SAFETY: the AVX2 token (checked above) proves AVX2.
                    b.iter(|| unsafe { simd::sum_avx2(black_box(&data)) })
                });
            }
            if fastslow::simd::Avx512::new().is_some() {
                g.bench_function(format!("{mib}MiB/avx512"), |b| {
                    // SAFETY: the AVX-512 token (checked above) proves AVX-512 F.
                    b.iter(|| unsafe { simd::sum_avx512::<false>(black_box(&data)) })
                });
                g.bench_function(format!("{mib}MiB/avx512-pf"), |b| {
                    // SAFETY: as above.
                    b.iter(|| unsafe { simd::sum_avx512::<true>(black_box(&data)) })
                });
                #[cfg(target_os = "linux")]
                if let Some(huge) = HugeBuf::new(bytes) {
                    g.bench_function(format!("{mib}MiB/avx512-pf-huge"), |b| {
                        // SAFETY: as above.
                        b.iter(|| unsafe { simd::sum_avx512::<true>(black_box(huge.as_slice())) })
                    });
                }
            }
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(3));
    targets = bench
}
criterion_main!(benches);

//! What fraction of one core's streaming-read bandwidth a single-query scan reaches, measured
//! so that the machine's drifting memory bandwidth cancels out: every round reads the same
//! database buffer once with the plain streaming loop (`common/stream.rs`, AVX-512 with 4 KiB
//! prefetch, the best loop of `vpr_bandwidth`) and once with the matcher, back to back, and the
//! ratio of the two rates is taken per round. Reports the median and range over the rounds for
//! the f32 and the u8 database of 100,000 seed-mode descriptors (2.25 GB and 563 MB: far beyond
//! the caches), with the kernels `Kernels::detect()` picks (`FASTSLOW_ISA` chooses them), and the batched (8-query) rates on
//! the same databases.
//!
//! For the batched passes each round also measures their compute ceiling, the same pass over
//! databases small enough to stay in L2 (32 and 64 f32, 128 and 256 u8 references; the time
//! per reference is the difference of the two over the difference in size, so the per-call
//! staging and quantising of the queries drops out), and reports two bounds
//! that follow from it and from the streaming read: "overlapped", the rate if reading and
//! computing overlapped perfectly (the slower of the two), and "serial", the rate if they did
//! not overlap at all (the times add). Where the measured rate sits between them shows how much
//! of the memory time the pass hides.
//!
//! Last, the batched kernels run on L1-resident rows (512 values), timed against the core clock
//! measured with a chain of dependent adds, as cycles per value and query: the figure that
//! `docs/performance.md` compares with the kernels' instruction counts.
//!
//! `cargo bench --bench vpr_scan_fraction` (a bench binary, not criterion: the pairing of each
//! scan with its own bandwidth reading is the point). `FASTSLOW_SCAN_REFS=N` changes the size.

#[path = "common/stream.rs"]
mod stream;

#[path = "common/descriptors.rs"]
mod descriptors;

#[path = "common/probe.rs"]
mod probe;

use descriptors::{database, descriptor};
use fastslow::vpr::SEED_DESCRIPTOR_LEN;
use fastslow::vpr::database::Quantizer;
use fastslow::vpr::kernels::Kernels;
use fastslow::vpr::matcher::{BATCH, Matcher};
use std::hint::black_box;
use std::time::Instant;

const ROUNDS: usize = 7;
/// References of the larger in-cache database for the batched passes' compute ceiling: 1.4 MB
/// (f32 and u8), inside a 2 MB L2 (the AVX-512 VM's) and in L3 where L2 is smaller; the
/// smaller one has half as many.
const CACHED_REFS_F32: usize = 64;
const CACHED_REFS_U8: usize = 256;

/// The best streaming read of `words` this CPU has (AVX-512 with prefetch, else the portable
/// eight-lane loop).
fn stream_read(words: &[u64]) -> u64 {
    #[cfg(target_arch = "x86_64")]
    if fastslow::simd::Avx512::new().is_some() {
        // SAFETY: the AVX-512 token (checked just above) proves AVX-512 F.
        return unsafe { stream::simd::sum_avx512::<true>(words) };
    }
    stream::sum_u64(words)
}

/// The u64 words of a 64-byte-aligned database buffer (the unaligned ends, empty for these
/// buffers, are left out).
fn words_of<T: Copy>(data: &[T]) -> &[u64] {
    // SAFETY: every bit pattern is a valid u64, and `align_to` only returns the aligned middle.
    unsafe { data.align_to::<u64>().1 }
}

/// Seconds of the fastest of three runs of `f`.
fn best_of_three(mut f: impl FnMut()) -> f64 {
    (0..3)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// Median, minimum and maximum of `v`.
fn summary(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0], v[v.len() - 1])
}

fn main() {
    let n: usize = std::env::var("FASTSLOW_SCAN_REFS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let kernel = Kernels::detect();
    let db = database(n);
    let qdb = db.quantize(Quantizer::default());
    let queries: Vec<Vec<f32>> = (0..BATCH as u64).map(|i| descriptor(1 << 40 | i)).collect();
    let qs: Vec<&[f32]> = queries.iter().map(|q| &q[..]).collect();
    let mut m = Matcher::new();
    let mut out = vec![0.0f32; n * BATCH];
    let cached_f32 = [database(CACHED_REFS_F32 / 2), database(CACHED_REFS_F32)];
    let cached_u8 =
        [CACHED_REFS_U8 / 2, CACHED_REFS_U8].map(|n| database(n).quantize(Quantizer::default()));
    let (f32_bytes, u8_bytes) = (db.scan_bytes() as f64, qdb.scan_bytes() as f64);
    println!(
        "{n} references × {SEED_DESCRIPTOR_LEN} values; kernel {}; {ROUNDS} rounds, best of 3 per reading",
        kernel.name()
    );
    println!("{} (before)", probe::line());
    let (mut fr, mut ur, mut fb, mut ub) = (vec![], vec![], vec![], vec![]);
    let (mut f_bw, mut u_bw) = (vec![], vec![]);
    // Per round: [measured, in-cache ceiling, overlapped bound, serial bound], M comparisons/s.
    let (mut f_bounds, mut u_bounds) = (vec![], vec![]);
    for round in 1..=ROUNDS {
        let s_f = best_of_three(|| {
            black_box(stream_read(black_box(words_of(db.as_slice()))));
        });
        let t_f = best_of_three(|| {
            m.distances(&db, qs[0], &mut out[..n]).expect("sizes match");
        });
        let s_u = best_of_three(|| {
            black_box(stream_read(black_box(words_of(qdb.as_slice()))));
        });
        let t_u = best_of_three(|| {
            m.distances_quantized(&qdb, qs[0], &mut out[..n])
                .expect("sizes match");
        });
        let b_f = best_of_three(|| m.distances_batch(&db, &qs, &mut out).expect("sizes match"));
        let b_u = best_of_three(|| {
            m.distances_batch_quantized(&qdb, &qs, &mut out)
                .expect("sizes match")
        });
        let [c_f0, c_f1] = cached_f32.each_ref().map(|db| {
            best_of_three(|| {
                m.distances_batch(db, &qs, &mut out[..db.len() * BATCH])
                    .expect("sizes match")
            })
        });
        let [c_u0, c_u1] = cached_u8.each_ref().map(|db| {
            best_of_three(|| {
                m.distances_batch_quantized(db, &qs, &mut out[..db.len() * BATCH])
                    .expect("sizes match")
            })
        });
        let per_ref = |t0: f64, t1: f64, refs: usize| (t1 - t0) / (refs / 2) as f64;
        f_bounds.push(bounds(n, b_f, per_ref(c_f0, c_f1, CACHED_REFS_F32), s_f));
        u_bounds.push(bounds(n, b_u, per_ref(c_u0, c_u1, CACHED_REFS_U8), s_u));
        println!(
            "round {round}: f32 stream {:.2} GB/s, scan {:.2} GB/s ({:.0} %); u8 stream {:.2} GB/s, \
             scan {:.2} GB/s ({:.0} %); batch8 f32 {:.2} M, u8 {:.2} M comparisons/s",
            f32_bytes / s_f / 1e9,
            f32_bytes / t_f / 1e9,
            100.0 * s_f / t_f,
            u8_bytes / s_u / 1e9,
            u8_bytes / t_u / 1e9,
            100.0 * s_u / t_u,
            (n * BATCH) as f64 / b_f / 1e6,
            (n * BATCH) as f64 / b_u / 1e6,
        );
        fr.push(s_f / t_f);
        ur.push(s_u / t_u);
        f_bw.push(f32_bytes / s_f / 1e9);
        u_bw.push(u8_bytes / s_u / 1e9);
        fb.push((n * BATCH) as f64 / b_f / 1e6);
        ub.push((n * BATCH) as f64 / b_u / 1e6);
    }
    let line = |name: &str, v: Vec<f64>, scale: f64, unit: &str| {
        let (med, lo, hi) = summary(v);
        println!(
            "{name:<34} median {:.2}{unit}  (range {:.2}–{:.2})",
            med * scale,
            lo * scale,
            hi * scale
        );
    };
    l1_kernel_rates(kernel);
    println!("{} (after)", probe::line());
    line("single f32: scan / stream", fr, 100.0, " %");
    line("single u8: scan / stream", ur, 100.0, " %");
    line("stream read of the f32 buffer", f_bw, 1.0, " GB/s");
    line("stream read of the u8 buffer", u_bw, 1.0, " GB/s");
    line("batch8 f32", fb, 1.0, " M comparisons/s");
    line("batch8 u8", ub, 1.0, " M comparisons/s");
    for (name, b) in [("batch8 f32", f_bounds), ("batch8 u8", u_bounds)] {
        let col = |i: usize| summary(b.iter().map(|r: &[f64; 4]| r[i]).collect()).0;
        println!(
            "{name}: in-cache ceiling {:.2} M, bounds overlapped {:.2} M / serial {:.2} M, \
             measured {:.2} M comparisons/s (medians)",
            col(1),
            col(2),
            col(3),
            col(0)
        );
    }
}

/// Core clock in Hz from a chain of dependent integer adds (one per cycle on every x86-64
/// core), or `None` off x86-64.
fn measured_clock_hz() -> Option<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        let steps = 25_000_000u64;
        let t = Instant::now();
        let mut x = 0u64;
        for _ in 0..steps {
            // SAFETY: eight register adds, no memory access.
            unsafe {
                std::arch::asm!(
                    "add {0}, 1", "add {0}, 1", "add {0}, 1", "add {0}, 1",
                    "add {0}, 1", "add {0}, 1", "add {0}, 1", "add {0}, 1",
                    inout(reg) x,
                    options(nomem, nostack)
                );
            }
        }
        black_box(x);
        Some((steps * 8) as f64 / t.elapsed().as_secs_f64())
    }
    #[cfg(not(target_arch = "x86_64"))]
    None
}

/// Values per row of the L1-resident kernel runs: nine rows (one reference, eight queries) of
/// 512 f32 are 18 KiB, of 512 u8 4.5 KiB, inside any L1 data cache.
const L1_ROW: usize = 512;

/// The batched passes' kernels on L1-resident rows: their compute rate without the memory
/// hierarchy, as cycles of the measured clock per value and query, and the rate in
/// comparisons/s that it allows for a row of `SEED_DESCRIPTOR_LEN` values.
fn l1_kernel_rates(kernel: Kernels) {
    let Some(hz) = measured_clock_hz() else {
        println!("L1-resident kernels: no clock measurement on this architecture");
        return;
    };
    let rows_f32: Vec<Vec<f32>> = (0..=BATCH as u64)
        .map(|i| descriptor(1 << 41 | i)[..L1_ROW].to_vec())
        .collect();
    let rows_u8: Vec<Vec<u8>> = rows_f32
        .iter()
        .map(|r| r.iter().map(|v| (v.abs() * 60.0) as u8).collect())
        .collect();
    let calls = 200_000usize;
    let f = best_of_three(|| {
        let q: [&[f32]; BATCH] = std::array::from_fn(|j| &rows_f32[j + 1][..]);
        for _ in 0..calls {
            black_box(kernel.min_sum_f32_x8_prefetch(black_box(&rows_f32[0]), q, &[]));
        }
    });
    let u = best_of_three(|| {
        let q: [&[u8]; BATCH] = std::array::from_fn(|j| &rows_u8[j + 1][..]);
        for _ in 0..calls {
            black_box(kernel.sad_u8_x8_prefetch(black_box(&rows_u8[0]), q, &[]));
        }
    });
    let per_value = |s: f64| s * hz / (calls * L1_ROW * BATCH) as f64;
    let rate = |s: f64| hz / (per_value(s) * SEED_DESCRIPTOR_LEN as f64) / 1e6;
    println!(
        "L1-resident kernels at {:.2} GHz (dependent-add clock): f32 Σmin {:.4} cycles per value \
         and query ({:.2} M comparisons/s of {SEED_DESCRIPTOR_LEN} values), u8 SAD {:.4} ({:.2} M)",
        hz / 1e9,
        per_value(f),
        rate(f),
        per_value(u),
        rate(u)
    );
}

/// [measured, in-cache ceiling, overlapped bound, serial bound] in M comparisons/s of a batched
/// pass over `n` references that took `batch_s`, from its in-cache time per reference
/// `cached_s_per_ref` and the streaming read time `stream_s` of the same database.
fn bounds(n: usize, batch_s: f64, cached_s_per_ref: f64, stream_s: f64) -> [f64; 4] {
    let rate = |seconds: f64| (n * BATCH) as f64 / seconds / 1e6;
    let compute_s = cached_s_per_ref * n as f64;
    [
        rate(batch_s),
        rate(compute_s),
        rate(compute_s.max(stream_s)),
        rate(compute_s + stream_s),
    ]
}

//! A probe of how much of its core the host leaves this VM: a register-only loop of the u8
//! batched kernel's instruction pair (VPSADBW + VPDPWSSD, sixteen independent chains, no memory
//! access), timed and turned into cycles per pair with the clock measured by a dependent IMUL
//! chain in the same call (3 cycles per IMUL on current Intel and AMD cores). About 1.1 cycles
//! means the core is ours; readings of 1.3–1.6 at the same clock were seen while the host ran
//! something beside us on the physical core, and every compute-bound bench is slower then.

#![allow(dead_code)]

#[cfg(target_arch = "x86_64")]
use std::time::Instant;

/// Clock in GHz from a chain of dependent IMULs (~0.2 s).
#[cfg(target_arch = "x86_64")]
fn clock_ghz() -> f64 {
    const IMULS: u64 = 200_000_000;
    let t = Instant::now();
    let mut x: u64 = std::hint::black_box(1);
    for _ in 0..IMULS / 8 {
        // SAFETY: register-only arithmetic, no memory or flags are relied on.
        unsafe {
            std::arch::asm!(
                "imul {0}, {0}", "imul {0}, {0}", "imul {0}, {0}", "imul {0}, {0}",
                "imul {0}, {0}", "imul {0}, {0}", "imul {0}, {0}", "imul {0}, {0}",
                inout(reg) x,
                options(nomem, nostack),
            );
        }
    }
    std::hint::black_box(x);
    3.0 * IMULS as f64 / t.elapsed().as_secs_f64() / 1e9
}

/// `iters` rounds of sixteen VPSADBW + VPDPWSSD pairs in registers; returns a sink value.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
fn sad_pairs(iters: usize) -> i32 {
    use std::arch::x86_64::*;
    let seed = _mm512_set1_epi8(std::hint::black_box(7));
    let ones = _mm512_set1_epi16(1);
    let mut q = [seed; 8];
    for (j, q) in q.iter_mut().enumerate() {
        *q = _mm512_add_epi8(seed, _mm512_set1_epi8(j as i8));
    }
    let (mut r0, mut r1) = (seed, _mm512_xor_si512(seed, _mm512_set1_epi8(3)));
    let mut acc = [_mm512_setzero_si512(); 16];
    for _ in 0..iters {
        for j in 0..8 {
            acc[j] = _mm512_dpwssd_epi32(acc[j], _mm512_sad_epu8(r0, q[j]), ones);
            acc[8 + j] = _mm512_dpwssd_epi32(acc[8 + j], _mm512_sad_epu8(r1, q[j]), ones);
        }
        r0 = _mm512_add_epi8(r0, q[0]);
        r1 = _mm512_add_epi8(r1, q[1]);
    }
    let mut t = _mm512_setzero_si512();
    for a in acc {
        t = _mm512_add_epi32(t, a);
    }
    _mm512_reduce_add_epi32(t)
}

/// Cycles per VPSADBW + VPDPWSSD pair and the clock in GHz, or `None` on a CPU without
/// AVX-512 VNNI (or off x86-64).
pub fn cycles_per_pair() -> Option<(f64, f64)> {
    #[cfg(target_arch = "x86_64")]
    if fastslow::simd::Avx512::new()
        .and_then(|t| t.vnni())
        .is_some()
    {
        const ITERS: usize = 10_000_000;
        let ghz = clock_ghz();
        let t = Instant::now();
        // SAFETY: the VNNI token (checked just above) proves AVX-512 F/BW/VNNI.
        std::hint::black_box(unsafe { sad_pairs(ITERS) });
        let s = t.elapsed().as_secs_f64();
        return Some((s * ghz * 1e9 / (ITERS as f64 * 16.0), ghz));
    }
    None
}

/// One line for a bench's output: `host probe: 1.12 cycles per pair at 2.97 GHz`.
pub fn line() -> String {
    match cycles_per_pair() {
        Some((c, ghz)) => {
            format!("host probe: {c:.2} cycles per VPSADBW+VPDPWSSD pair at {ghz:.2} GHz")
        }
        None => "host probe: not available on this CPU (needs AVX-512 VNNI)".to_string(),
    }
}

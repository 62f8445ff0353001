//! Streaming-read loops shared by the bandwidth benches (`vpr_bandwidth`, `vpr_scan_fraction`):
//! they touch every byte once and do the least work per byte, so their rate is what one core
//! can read from wherever the buffer lives.

#![allow(dead_code)]

/// Sum of the u64 words of `data`, eight independent lanes (compiler-vectorised).
pub fn sum_u64(data: &[u64]) -> u64 {
    // Eight independent lanes so the adds are not one dependency chain.
    let mut acc = [0u64; 8];
    for c in data.chunks_exact(8) {
        for (a, v) in acc.iter_mut().zip(c) {
            *a = a.wrapping_add(*v);
        }
    }
    acc.iter().fold(0, |s, &a| s.wrapping_add(a))
}

#[cfg(target_arch = "x86_64")]
pub mod simd {
    use std::arch::x86_64::*;

    /// Sum of the u64 words of `data` (a multiple of 32 words) with 256-bit loads.
    #[target_feature(enable = "avx2")]
    pub fn sum_avx2(data: &[u64]) -> u64 {
        let mut acc = [_mm256_setzero_si256(); 8];
        for block in data.chunks_exact(32) {
            for (k, acc) in acc.iter_mut().enumerate() {
                // SAFETY: words 4k..4k+4 of the 32-word block are in bounds.
                let v = unsafe { _mm256_loadu_si256(block.as_ptr().add(4 * k).cast()) };
                *acc = _mm256_add_epi64(*acc, v);
            }
        }
        let mut lanes = [0u64; 4];
        let total = acc
            .iter()
            .fold(_mm256_setzero_si256(), |s, &a| _mm256_add_epi64(s, a));
        // SAFETY: `lanes` is 32 writable bytes.
        unsafe { _mm256_storeu_si256(lanes.as_mut_ptr().cast(), total) };
        lanes.iter().fold(0, |s, &a| s.wrapping_add(a))
    }

    /// Sum with 512-bit loads; with `PREFETCH` also prefetches 4 KiB ahead.
    #[target_feature(enable = "avx512f")]
    pub fn sum_avx512<const PREFETCH: bool>(data: &[u64]) -> u64 {
        let mut acc = [_mm512_setzero_si512(); 8];
        for block in data.chunks_exact(64) {
            let p = block.as_ptr();
            if PREFETCH {
                for line in 0..8 {
                    let ahead = p.cast::<i8>().wrapping_add(4096 + 64 * line);
                    // A prefetch is a hint: it never faults, even past the end.
                    _mm_prefetch::<_MM_HINT_T0>(ahead);
                }
            }
            for (k, acc) in acc.iter_mut().enumerate() {
                // SAFETY: words 8k..8k+8 of the 64-word block are in bounds.
                let v = unsafe { _mm512_loadu_si512(p.add(8 * k).cast()) };
                *acc = _mm512_add_epi64(*acc, v);
            }
        }
        let total = acc
            .iter()
            .fold(_mm512_setzero_si512(), |s, &a| _mm512_add_epi64(s, a));
        _mm512_reduce_add_epi64(total) as u64
    }
}

//! AVX2 versions of the seed pipeline's histogram and fused equalise + grey + 4 × 4 area pass,
//! bit-identical to the scalar code in `seed.rs`. Event-count planes hold small counts, so
//! both take a vector fast path for values below 16 and fall back to scalar lookups otherwise.

use super::seed::{gray4, mean16};
use crate::events::WIDTH;
use crate::vpr::{SMALL_HEIGHT, SMALL_WIDTH};
use std::arch::x86_64::*;

/// Values counted by the vector histogram path (1..=SMALL_MAX); zero is the remainder.
const SMALL_MAX: u8 = 8;
/// 32-byte chunks between flushes of the u8 lane counters (each lane gains ≤ 1 per chunk).
const FLUSH_CHUNKS: usize = 255;

#[inline]
#[target_feature(enable = "avx2")]
fn load32(chunk: &[u8; 32]) -> __m256i {
    // SAFETY: `chunk` is 32 readable bytes; loadu has no alignment requirement.
    unsafe { _mm256_loadu_si256(chunk.as_ptr().cast()) }
}

/// Sum of the 32 u8 lanes of `v`.
#[inline]
#[target_feature(enable = "avx2")]
fn hsum_u8(v: __m256i) -> u32 {
    let s = _mm256_sad_epu8(v, _mm256_setzero_si256());
    let s = _mm_add_epi64(_mm256_castsi256_si128(s), _mm256_extracti128_si256::<1>(s));
    (_mm_cvtsi128_si64(s) as u64).wrapping_add(_mm_extract_epi64::<1>(s) as u64) as u32
}

/// 256-bin histogram: values 1..=8 counted with byte compares in u8 lane counters, larger
/// values (lanes found with a saturating subtract) counted one by one, bin 0 the remainder.
#[target_feature(enable = "avx2")]
pub(super) fn histogram(src: &[u8]) -> [u32; 256] {
    let mut h = [0u32; 256];
    let (chunks, tail) = src.as_chunks::<32>();
    let limit = _mm256_set1_epi8(SMALL_MAX as i8);
    let zero = _mm256_setzero_si256();
    for block in chunks.chunks(FLUSH_CHUNKS) {
        let mut cnt = [zero; SMALL_MAX as usize];
        for chunk in block {
            let v = load32(chunk);
            for (k, c) in cnt.iter_mut().enumerate() {
                let eq = _mm256_cmpeq_epi8(v, _mm256_set1_epi8(k as i8 + 1));
                *c = _mm256_sub_epi8(*c, eq);
            }
            let big = !_mm256_movemask_epi8(_mm256_cmpeq_epi8(_mm256_subs_epu8(v, limit), zero));
            let mut big = big as u32;
            while big != 0 {
                let i = big.trailing_zeros() as usize;
                h[usize::from(chunk[i])] += 1;
                big &= big - 1;
            }
        }
        for (k, c) in cnt.iter().enumerate() {
            h[k + 1] += hsum_u8(*c);
        }
    }
    for &v in tail {
        h[usize::from(v)] += 1;
    }
    let nonzero: u64 = h.iter().skip(1).map(|&c| u64::from(c)).sum();
    h[0] = (src.len() as u64 - nonzero) as u32;
    h
}

/// The 16-entry table `lut[0..16]` in both 128-bit halves, for `pshufb`.
#[inline]
#[target_feature(enable = "avx2")]
fn table16(lut: &[u8; 256]) -> __m256i {
    let mut t = [0u8; 16];
    t.copy_from_slice(&lut[..16]);
    // SAFETY: `t` is 16 readable bytes; loadu has no alignment requirement.
    let t = unsafe { _mm_loadu_si128(t.as_ptr().cast()) };
    _mm256_broadcastsi128_si256(t)
}

/// Per-pixel grey (3735·b + 9798·r + 16384) >> 15 of 32 equalised pixel pairs, as four i32
/// vectors holding pixels 0–3|16–19, 4–7|20–23, 8–11|24–27, 12–15|28–31.
#[inline]
#[target_feature(enable = "avx2")]
fn gray32(lb: __m256i, lr: __m256i) -> [__m256i; 4] {
    let zero = _mm256_setzero_si256();
    let w = _mm256_set1_epi32(3735 | (9798 << 16));
    let round = _mm256_set1_epi32(16384);
    let (b_lo, b_hi) = (
        _mm256_unpacklo_epi8(lb, zero),
        _mm256_unpackhi_epi8(lb, zero),
    );
    let (r_lo, r_hi) = (
        _mm256_unpacklo_epi8(lr, zero),
        _mm256_unpackhi_epi8(lr, zero),
    );
    let pairs = [
        _mm256_unpacklo_epi16(b_lo, r_lo),
        _mm256_unpackhi_epi16(b_lo, r_lo),
        _mm256_unpacklo_epi16(b_hi, r_hi),
        _mm256_unpackhi_epi16(b_hi, r_hi),
    ];
    pairs.map(|p| _mm256_srli_epi32::<15>(_mm256_add_epi32(_mm256_madd_epi16(p, w), round)))
}

/// Fused equalise + grey + 4 × 4 area sum for planes without a G channel: `out` (86 × 65).
/// 32-pixel spans of four rows whose counts are all below 16 use `pshufb` lookups and
/// `pmaddwd`; other spans use the scalar weighted tables.
#[target_feature(enable = "avx2")]
pub(super) fn gray_resize_quarter(b: &[u8], r: &[u8], luts: &[[u8; 256]; 3], out: &mut [u8]) {
    let wl = super::seed::weighted(luts);
    let (tb, tr) = (table16(&luts[0]), table16(&luts[2]));
    let high = _mm256_set1_epi8(0xF0u8 as i8);
    let width = WIDTH as usize;
    // Ten aligned 32-pixel spans plus one overlapping span ending at column 344.
    let starts = (0..10).map(|s| 32 * s).chain([4 * SMALL_WIDTH - 32]);
    let mut sums = [0u32; SMALL_WIDTH];
    for (i, orow) in out
        .chunks_exact_mut(SMALL_WIDTH)
        .take(SMALL_HEIGHT)
        .enumerate()
    {
        for start in starts.clone() {
            let span = |p: &[u8], row: usize| -> [u8; 32] {
                let at = (4 * i + row) * width + start;
                let mut s = [0u8; 32];
                s.copy_from_slice(&p[at..at + 32]);
                s
            };
            let rows_b: [[u8; 32]; 4] = std::array::from_fn(|k| span(b, k));
            let rows_r: [[u8; 32]; 4] = std::array::from_fn(|k| span(r, k));
            let dst = &mut sums[start / 4..start / 4 + 8];
            let mut any = _mm256_setzero_si256();
            for (rb, rr) in rows_b.iter().zip(&rows_r) {
                any = _mm256_or_si256(any, _mm256_or_si256(load32(rb), load32(rr)));
            }
            if _mm256_testz_si256(any, high) == 0 {
                dst.fill(0);
                for (rb, rr) in rows_b.iter().zip(&rows_r) {
                    let (bc, _) = rb.as_chunks::<4>();
                    let (rc, _) = rr.as_chunks::<4>();
                    for ((d, b4), r4) in dst.iter_mut().zip(bc).zip(rc) {
                        *d += gray4(&wl, b4, None, r4);
                    }
                }
                continue;
            }
            let mut acc = [_mm256_setzero_si256(); 4];
            for (rb, rr) in rows_b.iter().zip(&rows_r) {
                let lb = _mm256_shuffle_epi8(tb, load32(rb));
                let lr = _mm256_shuffle_epi8(tr, load32(rr));
                for (a, g) in acc.iter_mut().zip(gray32(lb, lr)) {
                    *a = _mm256_add_epi32(*a, g);
                }
            }
            // Two horizontal-add levels turn the four vectors into the 8 span sums in order.
            let q = _mm256_hadd_epi32(
                _mm256_hadd_epi32(acc[0], acc[1]),
                _mm256_hadd_epi32(acc[2], acc[3]),
            );
            let mut q8 = [0u32; 8];
            // SAFETY: `q8` is 8 writable u32; storeu has no alignment requirement.
            unsafe { _mm256_storeu_si256(q8.as_mut_ptr().cast(), q) };
            dst.copy_from_slice(&q8);
        }
        for (o, s) in orow.iter_mut().zip(&sums) {
            *o = mean16(*s);
        }
    }
}

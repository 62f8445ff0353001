//! AVX2 kernels (`std::arch::x86_64`), compiled with `#[target_feature(enable = "avx2")]` so a
//! default build carries them; callers hold an AVX2 token (`crate::simd::Avx2`), which only
//! detection mints.

use std::arch::x86_64::*;

#[inline]
#[target_feature(enable = "avx2")]
fn hsum_ps(v: __m256) -> f32 {
    let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
    let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
    let s = _mm_add_ss(s, _mm_shuffle_ps::<0b01>(s, s));
    _mm_cvtss_f32(s)
}

#[inline]
#[target_feature(enable = "avx2")]
fn hsum_epi64(v: __m256i) -> u64 {
    let s = _mm_add_epi64(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
    (_mm_cvtsi128_si64(s) as u64).wrapping_add(_mm_extract_epi64::<1>(s) as u64)
}

#[inline]
#[target_feature(enable = "avx2")]
fn load_ps(chunk: &[f32; 8]) -> __m256 {
    // SAFETY: `chunk` is 8 readable f32; loadu has no alignment requirement.
    unsafe { _mm256_loadu_ps(chunk.as_ptr()) }
}

#[inline]
#[target_feature(enable = "avx2")]
fn load_si(chunk: &[u8; 32]) -> __m256i {
    // SAFETY: `chunk` is 32 readable bytes; loadu has no alignment requirement.
    unsafe { _mm256_loadu_si256(chunk.as_ptr().cast()) }
}

#[inline]
#[target_feature(enable = "avx2")]
fn absdiff_ps(x: __m256, y: __m256) -> __m256 {
    let sign_clear = _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff));
    _mm256_and_ps(_mm256_sub_ps(x, y), sign_clear)
}

/// f32 SAD with four independent 8-lane accumulators (32 floats per iteration).
#[target_feature(enable = "avx2")]
pub(super) fn sad_f32(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (a8, a_tail) = a[..n].as_chunks::<8>();
    let (b8, b_tail) = b[..n].as_chunks::<8>();
    let (a32, a_rest) = a8.as_chunks::<4>();
    let (b32, b_rest) = b8.as_chunks::<4>();
    let mut acc = [_mm256_setzero_ps(); 4];
    for (x, y) in a32.iter().zip(b32) {
        for ((acc, x), y) in acc.iter_mut().zip(x).zip(y) {
            *acc = _mm256_add_ps(*acc, absdiff_ps(load_ps(x), load_ps(y)));
        }
    }
    for (x, y) in a_rest.iter().zip(b_rest) {
        acc[0] = _mm256_add_ps(acc[0], absdiff_ps(load_ps(x), load_ps(y)));
    }
    let total = _mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]));
    hsum_ps(total) + super::scalar::sad_f32(a_tail, b_tail)
}

/// One reference against four queries: each reference vector is loaded once and compared with
/// four query vectors; two vectors per iteration give eight accumulators.
#[target_feature(enable = "avx2")]
pub(super) fn sad_f32_x4(r: &[f32], q: [&[f32]; 4]) -> [f32; 4] {
    let n = q.iter().fold(r.len(), |n, q| n.min(q.len()));
    let (r8, r_tail) = r[..n].as_chunks::<8>();
    let [(q0, t0), (q1, t1), (q2, t2), (q3, t3)] = q.map(|q| q[..n].as_chunks::<8>());
    let mut acc = [_mm256_setzero_ps(); 8];
    let pairs = r8.len() / 2;
    for i in 0..pairs {
        let (j, k) = (2 * i, 2 * i + 1);
        let (ra, rb) = (load_ps(&r8[j]), load_ps(&r8[k]));
        for (m, qs) in [q0, q1, q2, q3].iter().enumerate() {
            acc[m] = _mm256_add_ps(acc[m], absdiff_ps(ra, load_ps(&qs[j])));
            acc[m + 4] = _mm256_add_ps(acc[m + 4], absdiff_ps(rb, load_ps(&qs[k])));
        }
    }
    if r8.len() % 2 == 1 {
        let j = r8.len() - 1;
        let ra = load_ps(&r8[j]);
        for (m, qs) in [q0, q1, q2, q3].iter().enumerate() {
            acc[m] = _mm256_add_ps(acc[m], absdiff_ps(ra, load_ps(&qs[j])));
        }
    }
    let tails = [t0, t1, t2, t3];
    let mut out = [0.0f32; 4];
    for (m, o) in out.iter_mut().enumerate() {
        *o = hsum_ps(_mm256_add_ps(acc[m], acc[m + 4])) + super::scalar::sad_f32(r_tail, tails[m]);
    }
    out
}

/// u8 SAD with `_mm256_sad_epu8` (PSADBW): 32 bytes → four u64 partial sums per instruction.
#[target_feature(enable = "avx2")]
pub(super) fn sad_u8(a: &[u8], b: &[u8]) -> u64 {
    let n = a.len().min(b.len());
    let (a32, a_tail) = a[..n].as_chunks::<32>();
    let (b32, b_tail) = b[..n].as_chunks::<32>();
    let (a64, a_rest) = a32.as_chunks::<2>();
    let (b64, b_rest) = b32.as_chunks::<2>();
    let mut acc = [_mm256_setzero_si256(); 2];
    for (x, y) in a64.iter().zip(b64) {
        for ((acc, x), y) in acc.iter_mut().zip(x).zip(y) {
            *acc = _mm256_add_epi64(*acc, _mm256_sad_epu8(load_si(x), load_si(y)));
        }
    }
    for (x, y) in a_rest.iter().zip(b_rest) {
        acc[0] = _mm256_add_epi64(acc[0], _mm256_sad_epu8(load_si(x), load_si(y)));
    }
    hsum_epi64(_mm256_add_epi64(acc[0], acc[1])) + super::scalar::sad_u8(a_tail, b_tail)
}

/// One u8 reference against four queries (reference vector loaded once per four PSADBW).
#[target_feature(enable = "avx2")]
pub(super) fn sad_u8_x4(r: &[u8], q: [&[u8]; 4]) -> [u64; 4] {
    let n = q.iter().fold(r.len(), |n, q| n.min(q.len()));
    let (r32, r_tail) = r[..n].as_chunks::<32>();
    let [(q0, t0), (q1, t1), (q2, t2), (q3, t3)] = q.map(|q| q[..n].as_chunks::<32>());
    let mut acc = [_mm256_setzero_si256(); 4];
    for ((((rv, a), b), c), d) in r32.iter().zip(q0).zip(q1).zip(q2).zip(q3) {
        let rv = load_si(rv);
        acc[0] = _mm256_add_epi64(acc[0], _mm256_sad_epu8(rv, load_si(a)));
        acc[1] = _mm256_add_epi64(acc[1], _mm256_sad_epu8(rv, load_si(b)));
        acc[2] = _mm256_add_epi64(acc[2], _mm256_sad_epu8(rv, load_si(c)));
        acc[3] = _mm256_add_epi64(acc[3], _mm256_sad_epu8(rv, load_si(d)));
    }
    let tails = [t0, t1, t2, t3];
    // Loops, not `array::from_fn` closures, which the inliner may leave as calls (see
    // `x86_512::reduce_ps`).
    let mut out = [0; 4];
    for (m, o) in out.iter_mut().enumerate() {
        *o = hsum_epi64(acc[m]) + super::scalar::sad_u8(r_tail, tails[m]);
    }
    out
}

/// One f32 reference against eight queries: Σ |r − q| (`TERM_ABS_DIFF`) or Σ min(r, q)
/// (`TERM_MIN`: one VMINPS instead of VSUBPS and VANDPS) per query. Each reference vector is
/// loaded once and reused for eight comparisons (eight accumulators in registers).
#[target_feature(enable = "avx2")]
pub(super) fn sums_f32_x8<const TERM: u8>(r: &[f32], q: [&[f32]; 8]) -> [f32; 8] {
    let n = q.iter().fold(r.len(), |n, q| n.min(q.len()));
    let (r8, r_tail) = r[..n].as_chunks::<8>();
    let qc = q.map(|q| q[..n].as_chunks::<8>());
    // Raw query pointers: with a bounds check per query and step (which the compiler cannot
    // drop) the eight pointers and lengths did not fit in registers, and the reloads and
    // checks made the loop about three times slower than its vector work.
    let qp: [*const [f32; 8]; 8] = std::array::from_fn(|m| qc[m].0.as_ptr());
    let mut acc = [_mm256_setzero_ps(); 8];
    for (j, rv) in r8.iter().enumerate() {
        let rv = load_ps(rv);
        for (acc, qp) in acc.iter_mut().zip(&qp) {
            // SAFETY: every query holds at least `n` values, so at least `r8.len()` vectors,
            // and j < r8.len().
            let qv = load_ps(unsafe { &*qp.add(j) });
            let term = if TERM == super::TERM_MIN {
                _mm256_min_ps(rv, qv)
            } else {
                absdiff_ps(rv, qv)
            };
            *acc = _mm256_add_ps(*acc, term);
        }
    }
    let mut out = [0.0; 8];
    for (m, o) in out.iter_mut().enumerate() {
        *o = hsum_ps(acc[m]) + super::scalar::sums_f32::<TERM>(r_tail, qc[m].1);
    }
    out
}

/// One u8 reference against eight queries (reference vector loaded once per eight PSADBW).
#[target_feature(enable = "avx2")]
pub(super) fn sad_u8_x8(r: &[u8], q: [&[u8]; 8]) -> [u64; 8] {
    let n = q.iter().fold(r.len(), |n, q| n.min(q.len()));
    let (r32, r_tail) = r[..n].as_chunks::<32>();
    let qc = q.map(|q| q[..n].as_chunks::<32>());
    // Raw query pointers, as in `sums_f32_x8`.
    let qp: [*const [u8; 32]; 8] = std::array::from_fn(|m| qc[m].0.as_ptr());
    let mut acc = [_mm256_setzero_si256(); 8];
    for (j, rv) in r32.iter().enumerate() {
        let rv = load_si(rv);
        for (acc, qp) in acc.iter_mut().zip(&qp) {
            // SAFETY: every query holds at least `n` bytes, so at least `r32.len()` vectors,
            // and j < r32.len().
            let qv = load_si(unsafe { &*qp.add(j) });
            *acc = _mm256_add_epi64(*acc, _mm256_sad_epu8(rv, qv));
        }
    }
    let mut out = [0; 8];
    for (m, o) in out.iter_mut().enumerate() {
        *o = hsum_epi64(acc[m]) + super::scalar::sad_u8(r_tail, qc[m].1);
    }
    out
}

/// Integer sum and sum of squares of the 8 × 8 tile at (`tr`, `tc`) and its rows as u64 words.
/// Exact for any u8 image: the sum needs 14 bits and the sum of squares 22.
#[inline]
fn tile_stats(image: &[u8], width: usize, tr: usize, tc: usize) -> ([u64; 8], u32, u32) {
    let mut rows = [0u64; 8];
    let (mut sum, mut sq) = (0u32, 0u32);
    for (r, word) in rows.iter_mut().enumerate() {
        let start = (tr * 8 + r) * width + tc * 8;
        let mut row = [0u8; 8];
        row.copy_from_slice(&image[start..start + 8]);
        for v in row.map(u32::from) {
            sum += v;
            sq += v * v;
        }
        *word = u64::from_le_bytes(row);
    }
    (rows, sum, sq)
}

/// 64 · Σ(v − mean)² = 64 · Σv² − (Σv)², an exact integer (< 2^28).
#[inline]
fn scaled_ss(sum: u32, sq: u32) -> u64 {
    64 * u64::from(sq) - u64::from(sum) * u64::from(sum)
}

/// Eight u8 pixels (a little-endian word) as eight i32 lanes.
#[inline]
#[target_feature(enable = "avx2")]
fn widen8(word: u64) -> __m256i {
    _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(word as i64))
}

/// f64 patch normalisation of the full tiles. Bit-identical to the scalar definition: its
/// f64 sum of squared deviations is exact (each term is a multiple of 2^-12 below 2^16, the
/// total below 2^22), so it equals the integer `scaled_ss / 64`; every z-score is a true division.
#[target_feature(enable = "avx2")]
pub(super) fn patch_norm_tiles_f64(image: &[u8], width: usize, height: usize, out: &mut [f64]) {
    for tr in 0..height / 8 {
        for tc in 0..width / 8 {
            let (rows, sum, sq) = tile_stats(image, width, tr, tc);
            let mean = f64::from(sum) / 64.0;
            let std = (scaled_ss(sum, sq) as f64 / 64.0 / 64.0).sqrt();
            let (vmean, vstd) = (_mm256_set1_pd(mean), _mm256_set1_pd(std));
            for (r, &word) in rows.iter().enumerate() {
                let start = (tr * 8 + r) * width + tc * 8;
                let dst = &mut out[start..start + 8];
                if std == 0.0 {
                    dst.fill(0.0);
                    continue;
                }
                let v = widen8(word);
                let lo = _mm256_cvtepi32_pd(_mm256_castsi256_si128(v));
                let hi = _mm256_cvtepi32_pd(_mm256_extracti128_si256::<1>(v));
                let lo = _mm256_div_pd(_mm256_sub_pd(lo, vmean), vstd);
                let hi = _mm256_div_pd(_mm256_sub_pd(hi, vmean), vstd);
                // SAFETY: `dst` holds exactly 8 f64; storeu has no alignment requirement.
                unsafe {
                    _mm256_storeu_pd(dst.as_mut_ptr(), lo);
                    _mm256_storeu_pd(dst.as_mut_ptr().add(4), hi);
                }
            }
        }
    }
}

/// f32 patch normalisation of the full tiles: mean exact in f32, the standard deviation from
/// the exact integer sum of squares (correctly rounded via f64), true f32 division.
#[target_feature(enable = "avx2")]
pub(super) fn patch_norm_tiles_f32(image: &[u8], width: usize, height: usize, out: &mut [f32]) {
    for tr in 0..height / 8 {
        for tc in 0..width / 8 {
            let (rows, sum, sq) = tile_stats(image, width, tr, tc);
            let mean = sum as f32 / 64.0;
            let std = (scaled_ss(sum, sq) as f64 / 64.0 / 64.0).sqrt() as f32;
            let (vmean, vstd) = (_mm256_set1_ps(mean), _mm256_set1_ps(std));
            for (r, &word) in rows.iter().enumerate() {
                let start = (tr * 8 + r) * width + tc * 8;
                let dst = &mut out[start..start + 8];
                if std == 0.0 {
                    dst.fill(0.0);
                    continue;
                }
                let v = _mm256_cvtepi32_ps(widen8(word));
                let z = _mm256_div_ps(_mm256_sub_ps(v, vmean), vstd);
                // SAFETY: `dst` holds exactly 8 f32; storeu has no alignment requirement.
                unsafe { _mm256_storeu_ps(dst.as_mut_ptr(), z) };
            }
        }
    }
}

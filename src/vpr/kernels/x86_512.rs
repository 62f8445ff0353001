//! AVX-512 kernels (`std::arch::x86_64`), compiled with `#[target_feature]` so a default build
//! carries them; callers hold an AVX-512 token (`crate::simd::Avx512`, or `Avx512Vnni` for the
//! VNNI kernel), which only detection mints. Tails use masked loads (masked-off lanes read as zero and never fault), so no
//! scalar remainder loop is needed.

use std::arch::x86_64::*;

/// Mask of the first `left.min(16)` lanes of a 16-lane vector.
#[inline]
fn mask16(left: usize) -> __mmask16 {
    if left >= 16 { !0 } else { (1u16 << left) - 1 }
}

/// Mask of the first `left.min(64)` bytes of a 64-byte vector.
#[inline]
fn mask64(left: usize) -> __mmask64 {
    if left >= 64 { !0 } else { (1u64 << left) - 1 }
}

/// 16 f32 at `p + i`, lanes past `n` zero.
///
/// # Safety
/// `p` points to at least `n` readable f32 and `i < n`.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn load16(p: *const f32, i: usize, n: usize) -> __m512 {
    // SAFETY: lanes at or past `n` are masked off (no access, no fault); the rest are in bounds.
    unsafe { _mm512_maskz_loadu_ps(mask16(n - i), p.add(i)) }
}

/// 64 bytes at `p + i`, bytes past `n` zero.
///
/// # Safety
/// `p` points to at least `n` readable bytes and `i < n`.
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn load64(p: *const u8, i: usize, n: usize) -> __m512i {
    // SAFETY: bytes at or past `n` are masked off (no access, no fault); the rest are in bounds.
    unsafe { _mm512_maskz_loadu_epi8(mask64(n - i), p.add(i).cast()) }
}

/// 16 f32 at `p + i`.
///
/// # Safety
/// `p + i .. p + i + 16` is readable.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn load16_full(p: *const f32, i: usize) -> __m512 {
    // SAFETY: the caller guarantees the 16 values are in bounds.
    unsafe { _mm512_loadu_ps(p.add(i)) }
}

/// 64 bytes at `p + i`.
///
/// # Safety
/// `p + i .. p + i + 64` is readable.
#[inline]
#[target_feature(enable = "avx512f")]
unsafe fn load64_full(p: *const u8, i: usize) -> __m512i {
    // SAFETY: the caller guarantees the 64 bytes are in bounds.
    unsafe { _mm512_loadu_si512(p.add(i).cast()) }
}

#[inline]
#[target_feature(enable = "avx512f")]
fn absdiff_ps(x: __m512, y: __m512) -> __m512 {
    _mm512_abs_ps(_mm512_sub_ps(x, y))
}

/// Per 128-bit lane `[a.q0 + a.q1, b.q0 + b.q1]`: one level of the add trees below.
#[inline]
#[target_feature(enable = "avx512f")]
fn fold_pairs_epi64(a: __m512i, b: __m512i) -> __m512i {
    _mm512_add_epi64(_mm512_unpacklo_epi64(a, b), _mm512_unpackhi_epi64(a, b))
}

/// 128-bit lanes `[x.l0 + x.l1, x.l2 + x.l3, y.l0 + y.l1, y.l2 + y.l3]`.
#[inline]
#[target_feature(enable = "avx512f")]
fn fold_lanes_epi64(x: __m512i, y: __m512i) -> __m512i {
    _mm512_add_epi64(
        _mm512_shuffle_i64x2::<0b10_00_10_00>(x, y),
        _mm512_shuffle_i64x2::<0b11_01_11_01>(x, y),
    )
}

/// The eight horizontal sums of eight u64-lane accumulators, by one add tree whose last level
/// holds all eight: 21 intrinsics in the source, where each `_mm512_reduce_add_epi64` is an
/// extract-and-add sequence of about nine instructions.
/// The kernels reduce once per call, and a call covers one row segment, so this matters for
/// short segments (a seed descriptor's raw border is 8 vectors).
///
/// Plain calls rather than `array::map` with a closure: the closure is a separate function to
/// the inliner, and a build where it was not inlined passed every accumulator through memory,
/// which made the batched passes ~30 % slower.
#[inline]
#[target_feature(enable = "avx512f")]
fn reduce8_epi64(acc: &[__m512i; 8]) -> [u64; 8] {
    let ab = fold_pairs_epi64(acc[0], acc[1]);
    let cd = fold_pairs_epi64(acc[2], acc[3]);
    let ef = fold_pairs_epi64(acc[4], acc[5]);
    let gh = fold_pairs_epi64(acc[6], acc[7]);
    // Lanes [ab, ab, cd, cd] and [ef, ef, gh, gh] (partials), then [ab, cd, ef, gh] (totals).
    let all = fold_lanes_epi64(fold_lanes_epi64(ab, cd), fold_lanes_epi64(ef, gh));
    let mut out = [0u64; 8];
    // SAFETY: `out` is 64 writable bytes; storeu has no alignment requirement.
    unsafe { _mm512_storeu_si512(out.as_mut_ptr().cast(), all) };
    out
}

/// Per 128-bit lane `[a0 + a2, b0 + b2, a1 + a3, b1 + b3]`.
#[inline]
#[target_feature(enable = "avx512f")]
fn fold_pairs_ps(a: __m512, b: __m512) -> __m512 {
    _mm512_add_ps(_mm512_unpacklo_ps(a, b), _mm512_unpackhi_ps(a, b))
}

/// Per 128-bit lane `[x0 + x2, x1 + x3, y0 + y2, y1 + y3]` (pairs of f32 moved as f64).
#[inline]
#[target_feature(enable = "avx512f")]
fn fold_quads_ps(x: __m512, y: __m512) -> __m512 {
    let (x, y) = (_mm512_castps_pd(x), _mm512_castps_pd(y));
    _mm512_add_ps(
        _mm512_castpd_ps(_mm512_unpacklo_pd(x, y)),
        _mm512_castpd_ps(_mm512_unpackhi_pd(x, y)),
    )
}

/// 128-bit lanes `[x.l0 + x.l1, x.l2 + x.l3, y.l0 + y.l1, y.l2 + y.l3]`.
#[inline]
#[target_feature(enable = "avx512f")]
fn fold_lanes_ps(x: __m512, y: __m512) -> __m512 {
    _mm512_add_ps(
        _mm512_shuffle_f32x4::<0b10_00_10_00>(x, y),
        _mm512_shuffle_f32x4::<0b11_01_11_01>(x, y),
    )
}

/// The eight horizontal sums of eight f32 accumulators by one add tree, as
/// [`reduce8_epi64`] (24 intrinsics for all eight). Every accumulator's sixteen lanes are
/// added in the same order, so equal accumulators give bit-equal sums.
#[inline]
#[target_feature(enable = "avx512f")]
fn reduce8_ps(acc: &[__m512; 8]) -> [f32; 8] {
    let ab = fold_pairs_ps(acc[0], acc[1]);
    let cd = fold_pairs_ps(acc[2], acc[3]);
    let ef = fold_pairs_ps(acc[4], acc[5]);
    let gh = fold_pairs_ps(acc[6], acc[7]);
    // Per lane [a, b, c, d] and [e, f, g, h] partials; then lanes [abcd, abcd, efgh, efgh];
    // then [abcd, efgh, abcd, efgh] totals.
    let halves = fold_lanes_ps(fold_quads_ps(ab, cd), fold_quads_ps(ef, gh));
    let all = fold_lanes_ps(halves, halves);
    let mut out = [0.0f32; 8];
    // SAFETY: `out` is 32 writable bytes; storeu has no alignment requirement.
    unsafe { _mm256_storeu_ps(out.as_mut_ptr(), _mm512_castps512_ps256(all)) };
    out
}

/// Bytes ahead of the current position that the single-query kernels prefetch: the hardware
/// prefetcher alone leaves a one-core scan of DRAM ~10 % short of what it can stream.
const PREFETCH_AHEAD: usize = 4096;

/// Prefetches the four cache lines `PREFETCH_AHEAD` bytes past `p` (may be past the slice: a
/// prefetch is only a hint, never an access, and cannot fault).
#[inline]
fn prefetch_ahead(p: *const u8) {
    for line in 0..4 {
        let target = p.wrapping_add(PREFETCH_AHEAD + 64 * line).cast::<i8>();
        // SAFETY: prefetching never dereferences in the language's sense and never faults.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(target) };
    }
}

/// f32 SAD, four independent 16-lane accumulators (64 floats per iteration). Prefetches the
/// memory following `a` (the next references of a contiguous database) 4 KiB ahead.
#[target_feature(enable = "avx512f")]
pub(super) fn sad_f32(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let mut acc = [_mm512_setzero_ps(); 4];
    let mut i = 0;
    while i + 64 <= n {
        prefetch_ahead(pa.wrapping_add(i).cast());
        for (k, acc) in acc.iter_mut().enumerate() {
            // SAFETY: i + 16k + 16 ≤ n, and both slices hold ≥ n values.
            let (x, y) = unsafe { (load16_full(pa, i + 16 * k), load16_full(pb, i + 16 * k)) };
            *acc = _mm512_add_ps(*acc, absdiff_ps(x, y));
        }
        i += 64;
    }
    while i < n {
        // SAFETY: i < n, and both slices hold ≥ n values.
        let (x, y) = unsafe { (load16(pa, i, n), load16(pb, i, n)) };
        acc[0] = _mm512_add_ps(acc[0], absdiff_ps(x, y));
        i += 16;
    }
    let total = _mm512_add_ps(_mm512_add_ps(acc[0], acc[1]), _mm512_add_ps(acc[2], acc[3]));
    _mm512_reduce_add_ps(total)
}

/// Prefetches the cache line holding `next[i]` (the last line when `i` is past the end; nothing
/// when `next` is empty).
#[inline]
fn prefetch_line<T>(next: &[T], i: usize) {
    if let Some(last) = next.len().checked_sub(1) {
        let p = next.as_ptr().wrapping_add(i.min(last)).cast::<i8>();
        // SAFETY: the address is inside `next`; a prefetch never faults.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(p) };
    }
}

/// The per-pair term of [`sums_f32_x8`]: |r − q| or min(r, q) (see `super::TERM_MIN`).
#[inline]
#[target_feature(enable = "avx512f")]
fn term_ps<const TERM: u8>(r: __m512, q: __m512) -> __m512 {
    if TERM == super::TERM_MIN {
        _mm512_min_ps(r, q)
    } else {
        absdiff_ps(r, q)
    }
}

/// One f32 reference against eight queries: Σ |r − q| (`TERM_ABS_DIFF`) or Σ min(r, q)
/// (`TERM_MIN`, one VMINPS instead of VSUBPS and VANDPS) per query. Each 16-value reference
/// vector is loaded once and compared with the eight query vectors (eight accumulators in
/// registers). One cache line of `next` (the reference data compared after this call) is
/// prefetched per reference vector, so the prefetches are spread over the computation instead
/// of queueing up in a burst.
#[target_feature(enable = "avx512f")]
pub(super) fn sums_f32_x8<const TERM: u8>(r: &[f32], q: [&[f32]; 8], next: &[f32]) -> [f32; 8] {
    let n = q.iter().fold(r.len(), |n, q| n.min(q.len()));
    let pr = r.as_ptr();
    let pq = q.map(<[f32]>::as_ptr);
    let mut acc = [_mm512_setzero_ps(); 8];
    let mut i = 0;
    while i + 16 <= n {
        prefetch_line(next, i);
        // SAFETY: i + 16 ≤ n, and all nine slices hold ≥ n values.
        let rv = unsafe { load16_full(pr, i) };
        for (acc, &p) in acc.iter_mut().zip(&pq) {
            // SAFETY: as above.
            let qv = unsafe { load16_full(p, i) };
            *acc = _mm512_add_ps(*acc, term_ps::<TERM>(rv, qv));
        }
        i += 16;
    }
    if i < n {
        // SAFETY: i < n, and all nine slices hold ≥ n values. Masked-off lanes are 0 in both,
        // and both terms of (0, 0) are 0.
        let rv = unsafe { load16(pr, i, n) };
        for (acc, &p) in acc.iter_mut().zip(&pq) {
            // SAFETY: as above.
            let qv = unsafe { load16(p, i, n) };
            *acc = _mm512_add_ps(*acc, term_ps::<TERM>(rv, qv));
        }
    }
    reduce8_ps(&acc)
}

/// Σ min(r, q) of two f32 references against eight queries: each query vector is loaded once
/// for two comparisons (16 accumulators in registers), halving the query loads of
/// [`sums_f32_x8`]; prefetches one line of each `next` slice per reference vector.
///
/// Why min and not |r − q|: the batched matcher recovers the SAD from Σr + Σq − 2 Σmin, and a
/// min plus an add is two instructions per pair where subtract, absolute value (a mask) and add
/// are three, all competing for the same two vector ports: 1.11–1.12 against 1.64–1.66 cycles
/// per 16-lane pair in a register-only loop on this machine.
#[target_feature(enable = "avx512f")]
pub(super) fn min_sum_f32_2x8(r: [&[f32]; 2], q: [&[f32]; 8], next: [&[f32]; 2]) -> [[f32; 8]; 2] {
    let n = q
        .iter()
        .fold(r[0].len().min(r[1].len()), |n, q| n.min(q.len()));
    let pr = r.map(<[f32]>::as_ptr);
    let pq = q.map(<[f32]>::as_ptr);
    let (mut acc0, mut acc1) = ([_mm512_setzero_ps(); 8], [_mm512_setzero_ps(); 8]);
    let mut i = 0;
    while i + 16 <= n {
        prefetch_line(next[0], i);
        prefetch_line(next[1], i);
        // SAFETY: i + 16 ≤ n, and all ten slices hold ≥ n values.
        let (r0, r1) = unsafe { (load16_full(pr[0], i), load16_full(pr[1], i)) };
        for ((a0, a1), &p) in acc0.iter_mut().zip(acc1.iter_mut()).zip(&pq) {
            // SAFETY: as above.
            let qv = unsafe { load16_full(p, i) };
            *a0 = _mm512_add_ps(*a0, _mm512_min_ps(r0, qv));
            *a1 = _mm512_add_ps(*a1, _mm512_min_ps(r1, qv));
        }
        i += 16;
    }
    if i < n {
        // SAFETY: i < n, and all ten slices hold ≥ n values. Masked-off lanes are 0 in both.
        let (r0, r1) = unsafe { (load16(pr[0], i, n), load16(pr[1], i, n)) };
        for ((a0, a1), &p) in acc0.iter_mut().zip(acc1.iter_mut()).zip(&pq) {
            // SAFETY: as above.
            let qv = unsafe { load16(p, i, n) };
            *a0 = _mm512_add_ps(*a0, _mm512_min_ps(r0, qv));
            *a1 = _mm512_add_ps(*a1, _mm512_min_ps(r1, qv));
        }
    }
    [reduce8_ps(&acc0), reduce8_ps(&acc1)]
}

/// u8 SAD with `_mm512_sad_epu8` (VPSADBW): 64 bytes → eight u64 partial sums per instruction.
/// Prefetches the memory following `a` 4 KiB ahead, as [`sad_f32`].
#[target_feature(enable = "avx512f,avx512bw")]
pub(super) fn sad_u8(a: &[u8], b: &[u8]) -> u64 {
    let n = a.len().min(b.len());
    let (pa, pb) = (a.as_ptr(), b.as_ptr());
    let mut acc = [_mm512_setzero_si512(); 4];
    let mut i = 0;
    while i + 256 <= n {
        prefetch_ahead(pa.wrapping_add(i));
        for (k, acc) in acc.iter_mut().enumerate() {
            // SAFETY: i + 64k + 64 ≤ n, and both slices hold ≥ n bytes.
            let (x, y) = unsafe { (load64_full(pa, i + 64 * k), load64_full(pb, i + 64 * k)) };
            *acc = _mm512_add_epi64(*acc, _mm512_sad_epu8(x, y));
        }
        i += 256;
    }
    while i < n {
        // SAFETY: i < n, and both slices hold ≥ n bytes.
        let (x, y) = unsafe { (load64(pa, i, n), load64(pb, i, n)) };
        acc[0] = _mm512_add_epi64(acc[0], _mm512_sad_epu8(x, y));
        i += 64;
    }
    let total = _mm512_add_epi64(
        _mm512_add_epi64(acc[0], acc[1]),
        _mm512_add_epi64(acc[2], acc[3]),
    );
    _mm512_reduce_add_epi64(total) as u64
}

/// One u8 reference against eight queries (each 64-byte reference vector loaded once per eight
/// VPSADBW); prefetches one line of `next` per reference vector, as [`sums_f32_x8`].
#[target_feature(enable = "avx512f,avx512bw")]
pub(super) fn sad_u8_x8(r: &[u8], q: [&[u8]; 8], next: &[u8]) -> [u64; 8] {
    let n = q.iter().fold(r.len(), |n, q| n.min(q.len()));
    let pr = r.as_ptr();
    let pq = q.map(<[u8]>::as_ptr);
    let mut acc = [_mm512_setzero_si512(); 8];
    let mut i = 0;
    while i + 64 <= n {
        prefetch_line(next, i);
        // SAFETY: i + 64 ≤ n, and all nine slices hold ≥ n bytes.
        let rv = unsafe { load64_full(pr, i) };
        for (acc, &p) in acc.iter_mut().zip(&pq) {
            // SAFETY: as above.
            let qv = unsafe { load64_full(p, i) };
            *acc = _mm512_add_epi64(*acc, _mm512_sad_epu8(rv, qv));
        }
        i += 64;
    }
    if i < n {
        // SAFETY: i < n, and all nine slices hold ≥ n bytes.
        let rv = unsafe { load64(pr, i, n) };
        for (acc, &p) in acc.iter_mut().zip(&pq) {
            // SAFETY: as above.
            let qv = unsafe { load64(p, i, n) };
            *acc = _mm512_add_epi64(*acc, _mm512_sad_epu8(rv, qv));
        }
    }
    reduce8_epi64(&acc)
}

/// Bytes up to which [`sad_u8_2x8`] is exact: its 32-bit lanes never wrap while the whole SAD
/// (≤ 255 per byte) stays below 2^32, and 255 · 2^24 < 2^32. (The odd 32-bit lanes stay zero, so
/// the reduction reads the accumulators as 64-bit lanes.)
pub(super) const SAD_U8_2X8_MAX_LEN: usize = 1 << 24;

/// Two u8 references against eight queries: each 64-byte query vector is loaded once for two
/// VPSADBW (16 accumulators in registers), halving the query loads of [`sad_u8_x8`], which
/// otherwise compete with the reference stream for the load ports; prefetches one line of each
/// `next` slice per reference vector.
///
/// The VPSADBW results are accumulated with VPDPWSSD (their u16 sums times one, added into i32
/// lanes) rather than VPADDQ. By the published port tables VPSADBW runs only on port 5 and
/// VPADDQ on port 0 or 5, so the adds can steal port-5 slots, while VPDPWSSD runs on port 0
/// only; measured in a register-only loop here: 1.27–1.31 cycles per pair with VPADDQ,
/// 1.13–1.16 with VPDPWSSD. Exact for up to [`SAD_U8_2X8_MAX_LEN`] bytes; the caller checks.
#[target_feature(enable = "avx512f,avx512bw,avx512vnni")]
pub(super) fn sad_u8_2x8(r: [&[u8]; 2], q: [&[u8]; 8], next: [&[u8]; 2]) -> [[u64; 8]; 2] {
    let n = q
        .iter()
        .fold(r[0].len().min(r[1].len()), |n, q| n.min(q.len()));
    debug_assert!(n <= SAD_U8_2X8_MAX_LEN);
    let pr = r.map(<[u8]>::as_ptr);
    let pq = q.map(<[u8]>::as_ptr);
    let ones = _mm512_set1_epi16(1);
    let (mut acc0, mut acc1) = ([_mm512_setzero_si512(); 8], [_mm512_setzero_si512(); 8]);
    let mut i = 0;
    while i + 64 <= n {
        prefetch_line(next[0], i);
        prefetch_line(next[1], i);
        // SAFETY: i + 64 ≤ n, and all ten slices hold ≥ n bytes.
        let (r0, r1) = unsafe { (load64_full(pr[0], i), load64_full(pr[1], i)) };
        for ((a0, a1), &p) in acc0.iter_mut().zip(acc1.iter_mut()).zip(&pq) {
            // SAFETY: as above.
            let qv = unsafe { load64_full(p, i) };
            *a0 = _mm512_dpwssd_epi32(*a0, _mm512_sad_epu8(r0, qv), ones);
            *a1 = _mm512_dpwssd_epi32(*a1, _mm512_sad_epu8(r1, qv), ones);
        }
        i += 64;
    }
    if i < n {
        // SAFETY: i < n, and all ten slices hold ≥ n bytes.
        let (r0, r1) = unsafe { (load64(pr[0], i, n), load64(pr[1], i, n)) };
        for ((a0, a1), &p) in acc0.iter_mut().zip(acc1.iter_mut()).zip(&pq) {
            // SAFETY: as above.
            let qv = unsafe { load64(p, i, n) };
            *a0 = _mm512_dpwssd_epi32(*a0, _mm512_sad_epu8(r0, qv), ones);
            *a1 = _mm512_dpwssd_epi32(*a1, _mm512_sad_epu8(r1, qv), ones);
        }
    }
    [reduce8_epi64(&acc0), reduce8_epi64(&acc1)]
}

/// The quantiser's u8 codes, 16 values per step with the scalar definition's f32 operations
/// (so the same codes): x = scale · v clamped to ±2^30, t = trunc(x), a step of ±1 where the
/// fraction x − t reaches ±½ (round half away from zero), then offset + t + step clamped to
/// 0..=255, NaN → 0. Tails use masked loads and stores.
#[target_feature(enable = "avx512f,avx512bw,avx512vl")]
pub(super) fn quantize_u8(src: &[f32], dst: &mut [u8], scale: f32, offset: f32) {
    let n = src.len().min(dst.len());
    let (scale, offset) = (_mm512_set1_ps(scale), _mm512_set1_ps(offset));
    let limit = _mm512_set1_ps(super::scalar::ROUND_LIMIT);
    let (half, one) = (_mm512_set1_ps(0.5), _mm512_set1_ps(1.0));
    let (zero, top) = (_mm512_setzero_ps(), _mm512_set1_ps(255.0));
    let mut i = 0;
    while i < n {
        let m = mask16(n - i);
        // SAFETY: lanes at or past `n` are masked off (no access, no fault); the rest are in
        // bounds of `src`.
        let v = unsafe { _mm512_maskz_loadu_ps(m, src.as_ptr().add(i)) };
        let x = _mm512_mul_ps(v, scale);
        let nan = _mm512_cmp_ps_mask::<_CMP_UNORD_Q>(x, x);
        let x = _mm512_min_ps(_mm512_max_ps(x, _mm512_sub_ps(zero, limit)), limit);
        let t = _mm512_cvtepi32_ps(_mm512_cvttps_epi32(x));
        let f = _mm512_sub_ps(x, t);
        let up = _mm512_cmp_ps_mask::<_CMP_GE_OQ>(f, half);
        let down = _mm512_cmp_ps_mask::<_CMP_LE_OQ>(f, _mm512_sub_ps(zero, half));
        let step = _mm512_sub_ps(_mm512_maskz_mov_ps(up, one), _mm512_maskz_mov_ps(down, one));
        let c = _mm512_add_ps(_mm512_add_ps(offset, t), step);
        let c = _mm512_min_ps(_mm512_max_ps(c, zero), top);
        let codes = _mm512_cvtepi32_epi8(_mm512_maskz_cvttps_epi32(!nan, c));
        // SAFETY: bytes at or past `n` are masked off; the rest are in bounds of `dst`.
        unsafe { _mm_mask_storeu_epi8(dst.as_mut_ptr().add(i).cast(), m, codes) };
        i += 16;
    }
}

/// The 8 × 8 tile at (`tr`, `tc`) as one vector (row r in bytes 8r..8r+8).
#[inline]
#[target_feature(enable = "avx512f")]
fn load_tile(image: &[u8], width: usize, tr: usize, tc: usize) -> __m512i {
    let row = |r: usize| {
        let start = (tr * 8 + r) * width + tc * 8;
        let mut b = [0u8; 8];
        b.copy_from_slice(&image[start..start + 8]);
        i64::from_le_bytes(b)
    };
    _mm512_set_epi64(
        row(7),
        row(6),
        row(5),
        row(4),
        row(3),
        row(2),
        row(1),
        row(0),
    )
}

/// Exact integer sum and sum of squares of a tile's 64 pixels.
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
fn tile_sums(t: __m512i) -> (u32, u32) {
    let sum = _mm512_reduce_add_epi64(_mm512_sad_epu8(t, _mm512_setzero_si512())) as u32;
    let lo = _mm512_cvtepu8_epi16(_mm512_castsi512_si256(t));
    let hi = _mm512_cvtepu8_epi16(_mm512_extracti64x4_epi64::<1>(t));
    // Pairs of squares ≤ 2 · 255² fit an i32 lane; the total needs 22 bits.
    let sq = _mm512_add_epi32(_mm512_madd_epi16(lo, lo), _mm512_madd_epi16(hi, hi));
    (sum, _mm512_reduce_add_epi32(sq) as u32)
}

/// Lanes where `q` is provably the correctly rounded `d / std` (see [`patch_norm_tiles_f64`]);
/// `half_ulp_std` is `std · 2^-53`.
#[inline]
#[target_feature(enable = "avx512f,avx512dq,fma")]
fn certified(d: __m512d, q: __m512d, std: __m512d, half_ulp_std: __m512d) -> __mmask8 {
    const EXP: i64 = 0x7ff0_0000_0000_0000;
    const MANT: i64 = 0x000f_ffff_ffff_ffff;
    let res = _mm512_fnmadd_pd(q, std, d);
    let qi = _mm512_castpd_si512(q);
    // 2^e(q), times std · 2^-53 = ½ ulp(q) · std.
    let pow2 = _mm512_castsi512_pd(_mm512_and_si512(qi, _mm512_set1_epi64(EXP)));
    let bound = _mm512_mul_pd(pow2, half_ulp_std);
    let close = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(_mm512_abs_pd(res), bound);
    let not_pow2 = _mm512_test_epi64_mask(qi, _mm512_set1_epi64(MANT));
    let exact = _mm512_cmp_pd_mask::<_CMP_EQ_OQ>(res, _mm512_setzero_pd());
    (close & not_pow2) | exact
}

/// f64 patch normalisation of the full tiles, bit-identical to the scalar definition
/// `(v − mean) / std`.
///
/// Division is the bottleneck of the straightforward kernel (VDIVPD retires one vector per
/// ~16 cycles), so each quotient is computed as q = d·(1/std) refined by one FMA Newton step
/// (Markstein), and then *certified*: the FMA residual r = d − q·std is exact-rounded, and
/// |r| < ½ ulp(q) · std proves q is the correctly rounded quotient (quotients are never exact
/// midpoints). The bound is a power-of-two multiple of std, hence representable, so rounding of
/// r cannot make a wrong q pass. Lanes with r = 0 are exact; when a lane fails (or q is a power
/// of two, where the ulp below is smaller) the row is recomputed with true division.
#[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl,fma")]
pub(super) fn patch_norm_tiles_f64(image: &[u8], width: usize, height: usize, out: &mut [f64]) {
    let tiles_w = width / 8;
    let n_tiles = tiles_w * (height / 8);
    // Groups of eight tiles: their statistics (square root, reciprocal) are computed together,
    // so those long-latency steps overlap instead of stalling every tile.
    for first in (0..n_tiles).step_by(8) {
        let count = (n_tiles - first).min(8);
        let mut pixels = [[0i64; 8]; 8];
        let (mut sums, mut sqs) = ([0u32; 8], [0u32; 8]);
        for (i, px) in pixels.iter_mut().enumerate().take(count) {
            let (tr, tc) = ((first + i) / tiles_w, (first + i) % tiles_w);
            let t = load_tile(image, width, tr, tc);
            (sums[i], sqs[i]) = tile_sums(t);
            // SAFETY: `px` is 64 writable bytes; storeu has no alignment requirement.
            unsafe { _mm512_storeu_si512(px.as_mut_ptr().cast(), t) };
        }
        let stats = group_stats(sums, sqs);
        for (i, px) in pixels.iter().enumerate().take(count) {
            let (tr, tc) = ((first + i) / tiles_w, (first + i) % tiles_w);
            let [mean, std, inv, half_ulp_std] = stats.map(|s| _mm512_set1_pd(s[i]));
            for (r, &word) in px.iter().enumerate() {
                let start = (tr * 8 + r) * width + tc * 8;
                let dst = &mut out[start..start + 8];
                if stats[1][i] == 0.0 {
                    dst.fill(0.0);
                    continue;
                }
                let v = _mm256_cvtepu8_epi32(_mm_cvtsi64_si128(word));
                // Exact: v is an integer, mean a multiple of 1/64 below 256.
                let d = _mm512_sub_pd(_mm512_cvtepi32_pd(v), mean);
                let q0 = _mm512_mul_pd(d, inv);
                let q = _mm512_fmadd_pd(_mm512_fnmadd_pd(q0, std, d), inv, q0);
                let z = if certified(d, q, std, half_ulp_std) == 0xff {
                    q
                } else {
                    _mm512_div_pd(d, std)
                };
                // SAFETY: `dst` holds exactly 8 f64; storeu has no alignment requirement.
                unsafe { _mm512_storeu_pd(dst.as_mut_ptr(), z) };
            }
        }
    }
}

/// f32 patch normalisation of the full tiles, bit-identical to the AVX2 kernel: the mean exact,
/// the standard deviation the correctly rounded f64 root of the exact integer variance, rounded
/// to f32, then true f32 division (VDIVPS on 16 lanes is cheap enough that no reciprocal trick
/// is needed). Tiles go in groups of eight so their roots overlap, as in
/// [`patch_norm_tiles_f64`].
#[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vl")]
pub(super) fn patch_norm_tiles_f32(image: &[u8], width: usize, height: usize, out: &mut [f32]) {
    let tiles_w = width / 8;
    let n_tiles = tiles_w * (height / 8);
    for first in (0..n_tiles).step_by(8) {
        let count = (n_tiles - first).min(8);
        let mut pixels = [[0u8; 64]; 8];
        let (mut sums, mut sqs) = ([0u32; 8], [0u32; 8]);
        for (i, px) in pixels.iter_mut().enumerate().take(count) {
            let (tr, tc) = ((first + i) / tiles_w, (first + i) % tiles_w);
            let t = load_tile(image, width, tr, tc);
            (sums[i], sqs[i]) = tile_sums(t);
            // SAFETY: `px` is 64 writable bytes; storeu has no alignment requirement.
            unsafe { _mm512_storeu_si512(px.as_mut_ptr().cast(), t) };
        }
        let [mean, std, _, _] = group_stats(sums, sqs);
        for (i, px) in pixels.iter().enumerate().take(count) {
            let (tr, tc) = ((first + i) / tiles_w, (first + i) % tiles_w);
            let row = |r: usize| (tr * 8 + r) * width + tc * 8;
            if std[i] == 0.0 {
                (0..8).for_each(|r| out[row(r)..row(r) + 8].fill(0.0));
                continue;
            }
            let (m, sd) = (
                _mm512_set1_ps(mean[i] as f32),
                _mm512_set1_ps(std[i] as f32),
            );
            // Two tile rows (16 pixels) per vector.
            for (k, two_rows) in px.chunks_exact(16).enumerate() {
                // SAFETY: `two_rows` is 16 readable bytes; loadu has no alignment requirement.
                let b = unsafe { _mm_loadu_si128(two_rows.as_ptr().cast()) };
                let v = _mm512_cvtepi32_ps(_mm512_cvtepu8_epi32(b));
                let z = _mm512_div_ps(_mm512_sub_ps(v, m), sd);
                let halves = [_mm512_castps512_ps256(z), _mm512_extractf32x8_ps::<1>(z)];
                for (h, half) in halves.into_iter().enumerate() {
                    let dst = &mut out[row(2 * k + h)..row(2 * k + h) + 8];
                    // SAFETY: `dst` holds exactly 8 f32; storeu has no alignment requirement.
                    unsafe { _mm256_storeu_ps(dst.as_mut_ptr(), half) };
                }
            }
        }
    }
}

/// Mean, population std, 1/std and std · 2^-53 of eight tiles from their integer pixel sums and
/// sums of squares. The std is the definition's: √((64 Σv² − (Σv)²) / 4096), the integer
/// exact, the scaling a power of two, the root correctly rounded.
#[inline]
#[target_feature(enable = "avx512f,avx512dq")]
fn group_stats(sums: [u32; 8], sqs: [u32; 8]) -> [[f64; 8]; 4] {
    // SAFETY: both arrays are 32 readable bytes; loadu has no alignment requirement.
    let (sum, sq) = unsafe {
        (
            _mm512_cvtepu32_epi64(_mm256_loadu_si256(sums.as_ptr().cast())),
            _mm512_cvtepu32_epi64(_mm256_loadu_si256(sqs.as_ptr().cast())),
        )
    };
    let scaled_ss = _mm512_sub_epi64(_mm512_slli_epi64::<6>(sq), _mm512_mul_epu32(sum, sum));
    let mean = _mm512_mul_pd(_mm512_cvtepu64_pd(sum), _mm512_set1_pd(1.0 / 64.0));
    let var = _mm512_mul_pd(_mm512_cvtepu64_pd(scaled_ss), _mm512_set1_pd(1.0 / 4096.0));
    let std = _mm512_sqrt_pd(var);
    let inv = _mm512_div_pd(_mm512_set1_pd(1.0), std);
    // ½ ulp(q) · std = 2^(e(q) − 53) · std: exact, std ≥ 1/64 so nothing underflows.
    let half = _mm512_mul_pd(std, _mm512_set1_pd(f64::from_bits(0x3ca0_0000_0000_0000)));
    let mut out = [[0.0; 8]; 4];
    for (o, v) in out.iter_mut().zip([mean, std, inv, half]) {
        // SAFETY: `o` is 8 writable f64; storeu has no alignment requirement.
        unsafe { _mm512_storeu_pd(o.as_mut_ptr(), v) };
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn add_trees_give_each_accumulators_lane_sum() {
        if !avx512() {
            return;
        }
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let ints: [[u64; 8]; 8] = std::array::from_fn(|_| std::array::from_fn(|_| next() >> 20));
        let floats: [[f32; 16]; 8] =
            std::array::from_fn(|_| std::array::from_fn(|_| (next() % 2001) as f32 / 8.0 - 125.0));
        // SAFETY: only reached when the CPU has AVX-512 (checked above); loads read the arrays.
        let (got_i, got_f, same) = unsafe {
            let vi = ints.map(|a| _mm512_loadu_si512(a.as_ptr().cast()));
            let vf = floats.map(|a| _mm512_loadu_ps(a.as_ptr()));
            (reduce8_epi64(&vi), reduce8_ps(&vf), reduce8_ps(&[vf[3]; 8]))
        };
        for j in 0..8 {
            assert_eq!(got_i[j], ints[j].iter().sum::<u64>(), "u64 accumulator {j}");
            // Multiples of 1/8 below 2^13: every partial sum is exact in f32.
            assert_eq!(
                got_f[j],
                floats[j].iter().sum::<f32>(),
                "f32 accumulator {j}"
            );
            assert_eq!(same[j].to_bits(), same[0].to_bits());
        }
    }

    fn avx512() -> bool {
        crate::simd::Avx512::new().is_some()
    }

    /// `certified` on eight (d, q) lanes with one std.
    fn certify(d: [f64; 8], q: [f64; 8], std: f64) -> u8 {
        // SAFETY: only called after `avx512()` said the CPU has the features.
        unsafe {
            certified(
                _mm512_loadu_pd(d.as_ptr()),
                _mm512_loadu_pd(q.as_ptr()),
                _mm512_set1_pd(std),
                _mm512_set1_pd(std * f64::from_bits(0x3ca0_0000_0000_0000)),
            )
        }
    }

    #[test]
    fn certification_accepts_the_rounded_quotient_and_rejects_its_neighbours() {
        if !avx512() {
            return;
        }
        let mut tried = 0;
        for k in (1u64..(1 << 28)).step_by(99_991) {
            let std = (k as f64 / 4096.0).sqrt();
            let d: [f64; 8] = std::array::from_fn(|i| (i as f64 * 37.0 - 130.0) / 64.0);
            let q = d.map(|d| d / std);
            assert_eq!(certify(d, q, std), 0xff, "k {k}");
            for wrong in [q.map(f64::next_up), q.map(f64::next_down)] {
                // Lanes with d = 0 stay exact (0 ± tiny is never certified as 0).
                let m = certify(d, wrong, std);
                for (i, &di) in d.iter().enumerate() {
                    assert!(m & (1 << i) == 0 || di == 0.0, "k {k} lane {i}");
                }
                tried += 1;
            }
        }
        assert!(tried > 1000);
    }
}

//! Kernels on the `wide` crate: SSE2 on a default x86-64 build, NEON on aarch64, AVX2 with
//! `-C target-cpu=native` on an AVX2 machine.

use wide::{f32x8, f64x4, u8x16, u16x16};

pub(super) fn sad_f32(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let (a8, a_tail) = a.as_chunks::<8>();
    let (b8, b_tail) = b.as_chunks::<8>();
    let (a32, a_rest) = a8.as_chunks::<4>();
    let (b32, b_rest) = b8.as_chunks::<4>();
    // Four independent accumulators hide the add latency.
    let mut acc = [f32x8::ZERO; 4];
    for (x, y) in a32.iter().zip(b32) {
        for ((acc, x), y) in acc.iter_mut().zip(x).zip(y) {
            *acc += (f32x8::new(*x) - f32x8::new(*y)).abs();
        }
    }
    for (x, y) in a_rest.iter().zip(b_rest) {
        acc[0] += (f32x8::new(*x) - f32x8::new(*y)).abs();
    }
    let total = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    total.reduce_add() + super::scalar::sad_f32(a_tail, b_tail)
}

/// |r − q| or min(r, q) per lane, as `TERM` says (a function, not a closure, so the inliner
/// treats it like the `wide` operations it wraps).
#[inline]
fn term<const TERM: u8>(r: f32x8, q: &[f32; 8]) -> f32x8 {
    let q = f32x8::new(*q);
    if TERM == super::TERM_MIN {
        r.min(q)
    } else {
        (r - q).abs()
    }
}

/// One reference against four queries: Σ |r − q| (`TERM_ABS_DIFF`) or Σ min(r, q)
/// (`TERM_MIN`) per query, the reference vector loaded once per four comparisons.
pub(super) fn sums_f32_x4<const TERM: u8>(r: &[f32], q: [&[f32]; 4]) -> [f32; 4] {
    let n = q.iter().fold(r.len(), |n, q| n.min(q.len()));
    let (r8, r_tail) = r[..n].as_chunks::<8>();
    let [(q0, t0), (q1, t1), (q2, t2), (q3, t3)] = q.map(|q| q[..n].as_chunks::<8>());
    let mut acc = [f32x8::ZERO; 4];
    for ((((rv, a), b), c), d) in r8.iter().zip(q0).zip(q1).zip(q2).zip(q3) {
        let rv = f32x8::new(*rv);
        acc[0] += term::<TERM>(rv, a);
        acc[1] += term::<TERM>(rv, b);
        acc[2] += term::<TERM>(rv, c);
        acc[3] += term::<TERM>(rv, d);
    }
    let tails = [t0, t1, t2, t3];
    std::array::from_fn(|i| acc[i].reduce_add() + super::scalar::sums_f32::<TERM>(r_tail, tails[i]))
}

/// [`super::scalar::quantize_u8`] eight lanes at a time (the scalar loop does not vectorise:
/// its saturating float-to-int casts are scalar code). The same rounding as `round_half_away`;
/// NaN gives code 0, as the scalar path.
pub(super) fn quantize_u8(src: &[f32], dst: &mut [u8], scale: f32, offset: f32) {
    let n = src.len().min(dst.len());
    let (s8, s_tail) = src[..n].as_chunks::<8>();
    let (d8, d_tail) = dst[..n].as_chunks_mut::<8>();
    let (scale_v, offset_v) = (f32x8::splat(scale), f32x8::splat(offset));
    let limit = f32x8::splat(super::scalar::ROUND_LIMIT);
    let (half, one) = (f32x8::splat(0.5), f32x8::ONE);
    for (s, d) in s8.iter().zip(d8) {
        let x = f32x8::new(*s) * scale_v;
        let nan = x.is_nan();
        let x = x.fast_clamp(-limit, limit);
        let t = f32x8::from_i32x8(x.fast_trunc_int());
        let f = x - t;
        let step = (f.simd_ge(half) & one) - (f.simd_le(-half) & one);
        let c = (offset_v + t + step).fast_clamp(f32x8::ZERO, f32x8::splat(255.0));
        let c = nan.select(f32x8::ZERO, c).fast_trunc_int().to_array();
        for (d, c) in d.iter_mut().zip(c) {
            *d = c as u8; // 0..=255 after the clamp
        }
    }
    super::scalar::quantize_u8(s_tail, d_tail, scale, offset);
}

pub(super) fn sad_f64(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a4, a_tail) = a[..n].as_chunks::<4>();
    let (b4, b_tail) = b[..n].as_chunks::<4>();
    let (a16, a_rest) = a4.as_chunks::<4>();
    let (b16, b_rest) = b4.as_chunks::<4>();
    let mut acc = [f64x4::ZERO; 4];
    for (x, y) in a16.iter().zip(b16) {
        for ((acc, x), y) in acc.iter_mut().zip(x).zip(y) {
            *acc += (f64x4::new(*x) - f64x4::new(*y)).abs();
        }
    }
    for (x, y) in a_rest.iter().zip(b_rest) {
        acc[0] += (f64x4::new(*x) - f64x4::new(*y)).abs();
    }
    let total = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    total.reduce_add() + super::scalar::sad_f64(a_tail, b_tail)
}

pub(super) fn sad_u8(a: &[u8], b: &[u8]) -> u64 {
    let n = a.len().min(b.len());
    let (a16, a_tail) = a[..n].as_chunks::<16>();
    let (b16, b_tail) = b[..n].as_chunks::<16>();
    let mut total = 0u64;
    // A u16 lane gains ≤ 255 per 16-byte chunk, so 256 chunks cannot overflow it.
    for (xa, xb) in a16.chunks(256).zip(b16.chunks(256)) {
        let mut acc = u16x16::ZERO;
        for (x, y) in xa.iter().zip(xb) {
            let (x, y) = (u8x16::new(*x), u8x16::new(*y));
            acc += u16x16::from(x.max(y) - x.min(y));
        }
        total += acc.to_array().iter().map(|&v| u64::from(v)).sum::<u64>();
    }
    total + super::scalar::sad_u8(a_tail, b_tail)
}

/// Rows of the tile at (`tr`, `tc`) as 8 lanes each, and the integer pixel sum.
#[inline]
fn tile_rows(image: &[u8], width: usize, tr: usize, tc: usize) -> ([[u8; 8]; 8], u32) {
    let mut rows = [[0u8; 8]; 8];
    let mut sum = 0u32;
    for (r, row) in rows.iter_mut().enumerate() {
        let start = (tr * 8 + r) * width + tc * 8;
        row.copy_from_slice(&image[start..start + 8]);
        sum += row.iter().map(|&v| u32::from(v)).sum::<u32>();
    }
    (rows, sum)
}

pub(super) fn patch_norm_tiles_f64(image: &[u8], width: usize, height: usize, out: &mut [f64]) {
    for tr in 0..height / 8 {
        for tc in 0..width / 8 {
            let (rows, sum) = tile_rows(image, width, tr, tc);
            let mean = f64x4::splat(f64::from(sum) / 64.0);
            let mut d = [[f64x4::ZERO; 2]; 8];
            let mut ss = f64x4::ZERO;
            for (d, row) in d.iter_mut().zip(&rows) {
                let lo = f64x4::new(std::array::from_fn(|i| f64::from(row[i])));
                let hi = f64x4::new(std::array::from_fn(|i| f64::from(row[i + 4])));
                *d = [lo - mean, hi - mean];
                ss += d[0] * d[0] + d[1] * d[1];
            }
            // Exact sums (≤ 26-bit squares), so the order matches the scalar definition bit for bit.
            let std = (ss.reduce_add() / 64.0).sqrt();
            for (r, d) in d.iter().enumerate() {
                let start = (tr * 8 + r) * width + tc * 8;
                let dst = &mut out[start..start + 8];
                if std == 0.0 {
                    dst.fill(0.0);
                } else {
                    let s = f64x4::splat(std);
                    dst[..4].copy_from_slice(&(d[0] / s).to_array());
                    dst[4..].copy_from_slice(&(d[1] / s).to_array());
                }
            }
        }
    }
}

pub(super) fn patch_norm_tiles_f32(image: &[u8], width: usize, height: usize, out: &mut [f32]) {
    for tr in 0..height / 8 {
        for tc in 0..width / 8 {
            let (rows, sum) = tile_rows(image, width, tr, tc);
            let mean = f32x8::splat(sum as f32 / 64.0);
            let mut d = [f32x8::ZERO; 8];
            let mut ss = f32x8::ZERO;
            for (d, row) in d.iter_mut().zip(&rows) {
                *d = f32x8::new(row.map(f32::from)) - mean;
                ss += *d * *d;
            }
            let std = (ss.reduce_add() / 64.0).sqrt();
            for (r, d) in d.iter().enumerate() {
                let start = (tr * 8 + r) * width + tc * 8;
                let dst = &mut out[start..start + 8];
                if std == 0.0 {
                    dst.fill(0.0);
                } else {
                    dst.copy_from_slice(&(*d / f32x8::splat(std)).to_array());
                }
            }
        }
    }
}

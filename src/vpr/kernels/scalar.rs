//! Plain scalar definitions of the kernels; every SIMD kernel is tested against these.

pub(super) fn sad_f32(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

pub(super) fn min_sum_f32(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x.min(*y)).sum()
}

/// [`sad_f32`] or [`min_sum_f32`] as the multi-query kernels' `TERM` says.
pub(super) fn sums_f32<const TERM: u8>(a: &[f32], b: &[f32]) -> f32 {
    if TERM == super::TERM_MIN {
        min_sum_f32(a, b)
    } else {
        sad_f32(a, b)
    }
}

/// Magnitude above which [`round_half_away`] saturates (2^30: inside i32, and every f32 there is
/// an integer already).
pub(super) const ROUND_LIMIT: f32 = (1u32 << 30) as f32;

/// `x` rounded half away from zero, as `f32::round` but branch-free and without its libm call
/// (baseline x86-64 has no rounding instruction, and quantising one query takes ~5,600 of
/// these), so the quantising loops vectorise: truncate toward zero, then step by the exactly
/// computed fraction. Equal to `x.round()` for every x of magnitude below 2^30 and for NaN;
/// larger magnitudes come out as ±2^30, which clamps to the same code.
#[inline]
pub(crate) fn round_half_away(x: f32) -> f32 {
    let x = x.clamp(-ROUND_LIMIT, ROUND_LIMIT); // NaN stays NaN
    let t = x as i32 as f32;
    let f = x - t;
    let step = f32::from(u8::from(f >= 0.5)) - f32::from(u8::from(f <= -0.5));
    // NaN: t is 0 and f NaN; x + 0 passes it on.
    // The sign of x, as `round` keeps it (−0.3 → −0).
    if x.is_nan() {
        x
    } else {
        (t + step).copysign(x)
    }
}

/// The quantiser's u8 codes, value by value: clamp(offset + round_half_away(scale · v), 0, 255),
/// NaN → 0 (the float-to-int cast of a NaN).
pub(super) fn quantize_u8(src: &[f32], dst: &mut [u8], scale: f32, offset: f32) {
    for (d, &v) in dst.iter_mut().zip(src) {
        *d = (offset + round_half_away(scale * v)).clamp(0.0, 255.0) as u8;
    }
}

pub(super) fn sad_f64(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

pub(super) fn sad_u8(a: &[u8], b: &[u8]) -> u64 {
    a.iter()
        .zip(b)
        .map(|(&x, &y)| u64::from(x.abs_diff(y)))
        .sum()
}

/// The 64 pixels of the tile at tile row `tr`, tile column `tc`, row-major.
fn tile(image: &[u8], width: usize, tr: usize, tc: usize) -> [u8; 64] {
    let mut t = [0u8; 64];
    for (r, row) in t.chunks_exact_mut(8).enumerate() {
        let start = (tr * 8 + r) * width + tc * 8;
        row.copy_from_slice(&image[start..start + 8]);
    }
    t
}

fn store_tile<T: Copy>(out: &mut [T], width: usize, tr: usize, tc: usize, v: &[T; 64]) {
    for (r, row) in v.chunks_exact(8).enumerate() {
        let start = (tr * 8 + r) * width + tc * 8;
        out[start..start + 8].copy_from_slice(row);
    }
}

pub(super) fn patch_norm_tiles_f64(image: &[u8], width: usize, height: usize, out: &mut [f64]) {
    for tr in 0..height / 8 {
        for tc in 0..width / 8 {
            let t = tile(image, width, tr, tc);
            let sum: u32 = t.iter().map(|&v| u32::from(v)).sum();
            let mean = f64::from(sum) / 64.0;
            let ss: f64 = t.iter().map(|&v| (f64::from(v) - mean).powi(2)).sum();
            let std = (ss / 64.0).sqrt();
            let z = t.map(|v| {
                if std == 0.0 {
                    0.0
                } else {
                    (f64::from(v) - mean) / std
                }
            });
            store_tile(out, width, tr, tc, &z);
        }
    }
}

pub(super) fn patch_norm_tiles_f32(image: &[u8], width: usize, height: usize, out: &mut [f32]) {
    for tr in 0..height / 8 {
        for tc in 0..width / 8 {
            let t = tile(image, width, tr, tc);
            let sum: u32 = t.iter().map(|&v| u32::from(v)).sum();
            // Exact: sum ≤ 16,320 needs 14 bits, /64 adds 6 fraction bits (< 24).
            let mean = sum as f32 / 64.0;
            let ss: f32 = t.iter().map(|&v| (f32::from(v) - mean).powi(2)).sum();
            let std = (ss / 64.0).sqrt();
            let z = t.map(|v| {
                if std == 0.0 {
                    0.0
                } else {
                    (f32::from(v) - mean) / std
                }
            });
            store_tile(out, width, tr, tc, &z);
        }
    }
}

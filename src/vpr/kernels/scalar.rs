//! Plain scalar definitions of the kernels; every SIMD kernel is tested against these.

pub(super) fn sad_f32(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

pub(super) fn min_sum_f32(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x.min(*y)).sum()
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

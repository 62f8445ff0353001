//! Bit-exact re-implementations of the OpenCV steps the reference uses (VPR reference §8).
//!
//! Section numbers (§) are those of the VPR reference, `docs/reference/vpr-pipeline.md`.

use super::FramePlanes;
use crate::events::{HEIGHT, WIDTH};
use crate::vpr::{SMALL_HEIGHT, SMALL_WIDTH};

/// 256-bin histogram of `src`. Zero-heavy event frames are the common case, so all-zero 8-byte
/// words are skipped and bin 0 is the remainder.
pub fn histogram(src: &[u8]) -> [u32; 256] {
    // Four sub-histograms break the store-to-load chain on a repeated value.
    let mut sub = [[0u32; 256]; 4];
    let (words, tail) = src.as_chunks::<8>();
    for w in words {
        if u64::from_ne_bytes(*w) == 0 {
            continue;
        }
        for (i, &v) in w.iter().enumerate() {
            sub[i & 3][usize::from(v)] += 1;
        }
    }
    for &v in tail {
        sub[0][usize::from(v)] += 1;
    }
    let mut h = [0u32; 256];
    for (k, h) in h.iter_mut().enumerate().skip(1) {
        *h = sub.iter().map(|s| s[k]).sum();
    }
    let nonzero: u64 = h.iter().map(|&c| u64::from(c)).sum();
    h[0] = (src.len() as u64 - nonzero) as u32;
    h
}

/// OpenCV `equalizeHist` lookup table for a histogram of `n` pixels: identity when every pixel
/// has the same value; else `lut[i0] = 0` and, in f32,
/// `lut[k] = round_half_even(cumsum(h[i0+1..=k]) · 255/(n − h[i0]))` for k > i0, i0 = the
/// smallest value present.
pub fn equalize_lut(hist: &[u32; 256], n: usize) -> [u8; 256] {
    let identity = std::array::from_fn(|i| i as u8);
    let Some(i0) = hist.iter().position(|&c| c != 0) else {
        return identity;
    };
    let at_i0 = hist[i0] as usize;
    if at_i0 >= n {
        return identity;
    }
    let scale = 255.0f32 / (n - at_i0) as f32;
    let mut lut = [0u8; 256];
    let mut sum = 0u32;
    for k in i0 + 1..256 {
        sum += hist[k];
        lut[k] = (sum as f32 * scale).round_ties_even().clamp(0.0, 255.0) as u8;
    }
    lut
}

/// OpenCV `equalizeHist` of one channel: `dst[i] = lut[src[i]]` over the common length.
pub fn equalize_hist(src: &[u8], dst: &mut [u8]) {
    let lut = equalize_lut(&histogram(src), src.len());
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = lut[usize::from(s)];
    }
}

/// OpenCV `cvtColor(BGR2GRAY)` on u8: (3735·B + 19235·G + 9798·R + 16384) >> 15.
#[inline]
pub fn bgr_to_gray(b: u8, g: u8, r: u8) -> u8 {
    ((3735 * u32::from(b) + 19235 * u32::from(g) + 9798 * u32::from(r) + 16384) >> 15) as u8
}

/// Round-half-to-even of `sum / 16` (cvRound of the 4 × 4 mean).
#[inline]
pub(super) fn mean16(sum: u32) -> u8 {
    let (q, rem) = (sum >> 4, sum & 15);
    (q + u32::from(rem > 8 || (rem == 8 && q & 1 == 1))) as u8
}

/// OpenCV `resize(fx = fy = 0.25, INTER_AREA)` of a row-major `width × height` image:
/// out[i, j] = round_half_even(sum of rows 4i..4i+4, columns 4j..4j+4 / 16), output
/// (width / 4) × (height / 4) (86 × 65 for 346 × 260; the last two columns are unused).
/// Writes nothing beyond what fits in `out` or is covered by `src`.
pub fn resize_quarter_area(src: &[u8], width: usize, height: usize, out: &mut [u8]) {
    let (ow, oh) = (width / 4, height / 4);
    if src.len() < width * height || ow == 0 {
        return;
    }
    for (i, orow) in out.chunks_exact_mut(ow).take(oh).enumerate() {
        for (j, o) in orow.iter_mut().enumerate() {
            let sum: u32 = (4 * i..4 * i + 4)
                .flat_map(|r| &src[r * width + 4 * j..r * width + 4 * j + 4])
                .map(|&v| u32::from(v))
                .sum();
            *o = mean16(sum);
        }
    }
}

/// Weighted LUTs: the grey conversion's products of each equalised channel value.
pub(super) fn weighted(luts: &[[u8; 256]; 3]) -> [[u32; 256]; 3] {
    let w = [3735u32, 19235, 9798];
    std::array::from_fn(|c| std::array::from_fn(|v| w[c] * u32::from(luts[c][v])))
}

/// Sum of the equalised grey of one 4-pixel group (`g` = `None`: channel 1 all zero).
#[inline(always)]
pub(super) fn gray4(wl: &[[u32; 256]; 3], b: &[u8; 4], g: Option<&[u8; 4]>, r: &[u8; 4]) -> u32 {
    let mut s = 0;
    for k in 0..4 {
        let gw = g.map_or(0, |g| wl[1][usize::from(g[k])]);
        s += (wl[0][usize::from(b[k])] + gw + wl[2][usize::from(r[k])] + 16384) >> 15;
    }
    s
}

/// Equalise (via `luts`), convert to grey and downsample 4× in one pass into `out` (86 × 65).
/// Groups of 4 pixels with no event in any channel (the common case) take a shortcut.
pub(super) fn gray_resize_quarter(p: FramePlanes<'_>, luts: &[[u8; 256]; 3], out: &mut [u8]) {
    let wl = weighted(luts);
    let g0 = if p.g.is_some() { wl[1][0] } else { 0 };
    let gray0x4 = 4 * ((wl[0][0] + g0 + wl[2][0] + 16384) >> 15);
    let width = WIDTH as usize;
    let used = 4 * SMALL_WIDTH;
    for (i, orow) in out
        .chunks_exact_mut(SMALL_WIDTH)
        .take(SMALL_HEIGHT)
        .enumerate()
    {
        let mut sums = [0u32; SMALL_WIDTH];
        for r in 4 * i..4 * i + 4 {
            let span = r * width..r * width + used;
            let (bc, _) = p.b[span.clone()].as_chunks::<4>();
            let (rc, _) = p.r[span.clone()].as_chunks::<4>();
            match p.g {
                None => {
                    for ((s, b), rr) in sums.iter_mut().zip(bc).zip(rc) {
                        *s += if u32::from_ne_bytes(*b) | u32::from_ne_bytes(*rr) == 0 {
                            gray0x4
                        } else {
                            gray4(&wl, b, None, rr)
                        };
                    }
                }
                Some(g) => {
                    let (gc, _) = g[span].as_chunks::<4>();
                    for (((s, b), gg), rr) in sums.iter_mut().zip(bc).zip(gc).zip(rc) {
                        let any = u32::from_ne_bytes(*b)
                            | u32::from_ne_bytes(*gg)
                            | u32::from_ne_bytes(*rr);
                        *s += if any == 0 {
                            gray0x4
                        } else {
                            gray4(&wl, b, Some(gg), rr)
                        };
                    }
                }
            }
        }
        for (o, s) in orow.iter_mut().zip(&sums) {
            *o = mean16(*s);
        }
    }
}

/// Equalise and convert to grey at full resolution (260 × 346) into `out`.
pub(super) fn gray_full(p: FramePlanes<'_>, luts: &[[u8; 256]; 3], out: &mut [u8]) {
    let wl = weighted(luts);
    let n = WIDTH as usize * HEIGHT as usize;
    for (i, o) in out.iter_mut().enumerate().take(n) {
        let gw = p.g.map_or(0, |g| wl[1][usize::from(g[i])]);
        *o = ((wl[0][usize::from(p.b[i])] + gw + wl[2][usize::from(p.r[i])] + 16384) >> 15) as u8;
    }
}

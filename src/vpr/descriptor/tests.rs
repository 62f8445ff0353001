use super::*;
use crate::simd::Isa;

#[test]
fn equalize_known_answer() {
    // h0 = 3 of n = 7 ⇒ scale = 255/4 = 63.75; cumsums 2, 3, 4 ⇒ 127.5 → 128 (tie to even),
    // 191.25 → 191, 255.
    let src = [0u8, 0, 0, 1, 1, 2, 5];
    let mut dst = [0u8; 7];
    equalize_hist(&src, &mut dst);
    assert_eq!(dst, [0, 0, 0, 128, 128, 191, 255]);
    let lut = equalize_lut(&histogram(&src), 7);
    assert_eq!((lut[3], lut[4]), (191, 191));
    // A constant channel is returned unchanged (also the all-zero channel 1).
    let mut dst = [0u8; 3];
    equalize_hist(&[7, 7, 7], &mut dst);
    assert_eq!(dst, [7, 7, 7]);
    equalize_hist(&[0, 0, 0], &mut dst);
    assert_eq!(dst, [0, 0, 0]);
}

#[test]
fn equalize_without_zero_bin() {
    // i0 = 3 (h = 2): scale = 255/2; lut[3] = 0, lut[9] = round(127.5) = 128, lut[200] = 255.
    let src = [3u8, 9, 3, 200];
    let mut dst = [0u8; 4];
    equalize_hist(&src, &mut dst);
    assert_eq!(dst, [0, 128, 0, 255]);
}

#[test]
fn histogram_counts_zero_words_and_tails() {
    let mut src = vec![0u8; 37];
    src[9] = 4;
    src[36] = 4;
    src[10] = 255;
    let h = histogram(&src);
    assert_eq!((h[0], h[4], h[255]), (34, 2, 1));
}

#[test]
fn gray_known_answer_uses_15_bit_weights() {
    assert_eq!(bgr_to_gray(0, 0, 0), 0);
    assert_eq!(bgr_to_gray(255, 0, 255), 105);
    // (3735·13 + 9798·184 + 16384) >> 15 = 1,867,771 >> 15 = 56; the 14-bit form gives 57.
    assert_eq!(bgr_to_gray(13, 0, 184), 56);
    assert_eq!(bgr_to_gray(0, 255, 0), 150);
}

#[test]
fn resize_rounds_half_to_even() {
    // 4 rows × 12 columns → 3 outputs; block sums 24 (1.5 → 2), 40 (2.5 → 2), 9 (0.5625 → 1).
    let mut src = vec![0u8; 48];
    let fill = |src: &mut Vec<u8>, col: usize, sum: u32| {
        for k in 0..sum as usize {
            src[(k % 4) * 12 + col + (k / 4) % 4] += 1;
        }
    };
    fill(&mut src, 0, 24);
    fill(&mut src, 4, 40);
    fill(&mut src, 8, 9);
    let mut out = [0u8; 3];
    resize_quarter_area(&src, 12, 4, &mut out);
    assert_eq!(out, [2, 2, 1]);
}

/// A pseudo-random sparse event frame, counts 0..=12 in about a third of the pixels.
fn test_planes(seed: u64) -> (Vec<u8>, Vec<u8>) {
    let mut s = seed;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut plane = || {
        (0..PIXELS)
            .map(|_| {
                let v = next();
                if v % 3 == 0 { (v >> 8) as u8 % 13 } else { 0 }
            })
            .collect::<Vec<u8>>()
    };
    (plane(), plane())
}

/// The seed pipeline written step by step, without the fused shortcuts.
fn naive_seed(off: &[u8], on: &[u8]) -> Vec<f64> {
    let (mut b, mut r) = (vec![0; PIXELS], vec![0; PIXELS]);
    equalize_hist(off, &mut b);
    equalize_hist(on, &mut r);
    let gray: Vec<u8> = b
        .iter()
        .zip(&r)
        .map(|(&b, &r)| bgr_to_gray(b, 0, r))
        .collect();
    let mut small = vec![0u8; SEED_DESCRIPTOR_LEN];
    resize_quarter_area(&gray, 346, 260, &mut small);
    let mut out: Vec<f64> = small.iter().map(|&v| f64::from(v)).collect();
    for tr in 0..8 {
        for tc in 0..10 {
            let idx: Vec<usize> = (0..64)
                .map(|k| (tr * 8 + k / 8) * 86 + tc * 8 + k % 8)
                .collect();
            let mean = idx.iter().map(|&i| f64::from(small[i])).sum::<f64>() / 64.0;
            let var = idx
                .iter()
                .map(|&i| (f64::from(small[i]) - mean).powi(2))
                .sum::<f64>()
                / 64.0;
            for &i in &idx {
                out[i] = if var == 0.0 {
                    0.0
                } else {
                    (f64::from(small[i]) - mean) / var.sqrt()
                };
            }
        }
    }
    out
}

#[test]
fn seed_matches_the_step_by_step_definition_on_every_kernel() {
    let (off, on) = test_planes(11);
    let want = naive_seed(&off, &on);
    for k in Isa::ALL {
        let mut ex = DescriptorExtractor::with_isa(k);
        let mut got = vec![0.0; SEED_DESCRIPTOR_LEN];
        ex.seed(
            FramePlanes {
                b: &off,
                g: None,
                r: &on,
            },
            &mut got,
        )
        .unwrap();
        assert!(
            got.iter()
                .zip(&want)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
            "{k:?}"
        );
        // Border values are raw grey (0..=105), not z-scores.
        assert!(
            got[64 * 86..]
                .iter()
                .all(|&v| v.fract() == 0.0 && (0.0..=105.0).contains(&v))
        );
    }
}

#[test]
fn large_counts_and_dense_frames_match_the_definition_on_every_kernel() {
    // Counts above the vector fast paths' small-value range (≥ 9 histogram, ≥ 16 grey), in
    // patches and everywhere, plus an all-zero frame.
    let (mut off, mut on) = test_planes(23);
    for (i, (b, r)) in off.iter_mut().zip(on.iter_mut()).enumerate() {
        if (i / 346) % 7 == 3 || i % 97 < 20 {
            *b = (i * 31 % 256) as u8;
            *r = (i * 17 % 251) as u8;
        }
    }
    let zeros = vec![0u8; PIXELS];
    for (off, on) in [(&off, &on), (&zeros, &zeros), (&on, &zeros)] {
        let want = naive_seed(off, on);
        for k in Isa::ALL {
            let mut ex = DescriptorExtractor::with_isa(k);
            let mut got = vec![0.0; SEED_DESCRIPTOR_LEN];
            let p = FramePlanes {
                b: off,
                g: None,
                r: on,
            };
            ex.seed(p, &mut got).unwrap();
            assert!(
                got.iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{k:?}"
            );
            assert_eq!(histogram_on(Kernels::new(k), off), histogram(off), "{k:?}");
        }
    }
}

#[test]
fn interleaved_image_and_zero_green_plane_agree() {
    let (off, on) = test_planes(12);
    let zeros = vec![0u8; PIXELS];
    let mut img = vec![0u8; 3 * PIXELS];
    for (i, px) in img.chunks_exact_mut(3).enumerate() {
        px.copy_from_slice(&[off[i], 0, on[i]]);
    }
    let mut ex = DescriptorExtractor::new();
    let (mut a, mut b, mut c) = (vec![0.0; 5590], vec![0.0; 5590], vec![0.0; 5590]);
    ex.seed_from_image(&img, &mut a).unwrap();
    ex.seed(
        FramePlanes {
            b: &off,
            g: None,
            r: &on,
        },
        &mut b,
    )
    .unwrap();
    ex.seed(
        FramePlanes {
            b: &off,
            g: Some(&zeros),
            r: &on,
        },
        &mut c,
    )
    .unwrap();
    assert_eq!(a, b);
    assert_eq!(b, c);
    assert!(matches!(
        ex.seed_from_image(&img[1..], &mut a),
        Err(DescriptorError::ImageSize { .. })
    ));
}

#[test]
fn fast_mode_is_within_f32_tolerance_of_seed() {
    let (off, on) = test_planes(13);
    let planes = FramePlanes {
        b: &off,
        g: None,
        r: &on,
    };
    let mut ex = DescriptorExtractor::new();
    let mut seed = vec![0.0; SEED_DESCRIPTOR_LEN];
    let mut fast = vec![9.0f32; 5632];
    ex.seed(planes, &mut seed).unwrap();
    ex.fast(planes, &mut fast).unwrap();
    assert!(
        seed.iter()
            .zip(&fast)
            .all(|(s, f)| (s - f64::from(*f)).abs() < 1e-5)
    );
    assert!(
        fast[SEED_DESCRIPTOR_LEN..].iter().all(|&v| v == 9.0),
        "padding untouched"
    );
    let mut full = vec![0.0f32; FULL_DESCRIPTOR_LEN];
    ex.fast_full_resolution(planes, &mut full).unwrap();
    let zs = &full[..8];
    assert!(zs.iter().any(|&v| v != 0.0) || off[..8].iter().all(|&v| v == 0));
}

#[test]
fn bad_sizes_are_errors() {
    let mut ex = DescriptorExtractor::with_isa(Isa::Portable);
    let short = vec![0u8; 100];
    let ok = vec![0u8; PIXELS];
    let mut out = vec![0.0; 5590];
    assert_eq!(
        ex.seed(
            FramePlanes {
                b: &short,
                g: None,
                r: &ok
            },
            &mut out
        ),
        Err(DescriptorError::PlaneSize {
            plane: "B",
            got: 100,
            needed: PIXELS
        })
    );
    let mut small = vec![0.0; 10];
    assert!(matches!(
        ex.seed(
            FramePlanes {
                b: &ok,
                g: None,
                r: &ok
            },
            &mut small
        ),
        Err(DescriptorError::ShortOutput {
            got: 10,
            needed: 5590
        })
    ));
}

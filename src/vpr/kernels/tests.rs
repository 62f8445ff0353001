use super::*;

/// Deterministic xorshift64 stream for test inputs.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn f32(&mut self) -> f32 {
        (self.next() % 20_000) as f32 / 1000.0 - 10.0
    }
    fn u8(&mut self) -> u8 {
        self.next() as u8
    }
    fn f32s(&mut self, n: usize) -> Vec<f32> {
        (0..n).map(|_| self.f32()).collect()
    }
    fn u8s(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.u8()).collect()
    }
}

/// Names the kernels test `test` runs and those this CPU cannot run.
fn announce(test: &str) {
    eprintln!("{test}: {}", crate::simd::coverage_summary());
}

const LENS: [usize; 8] = [0, 1, 7, 8, 31, 33, 5590, 5632];

#[test]
fn sad_f32_every_kernel_matches_scalar() {
    announce("sad_f32_every_kernel_matches_scalar");
    let mut rng = Rng(1);
    for n in LENS {
        let a: Vec<f32> = rng.f32s(n);
        let b: Vec<f32> = (0..n + 3).map(|_| rng.f32()).collect();
        let want = f64::from(scalar::sad_f32(&a, &b));
        for k in Kernels::all() {
            let got = f64::from(k.sad_f32(&a, &b));
            assert!(
                (got - want).abs() <= 1e-5 * want.max(1.0),
                "{k:?} n={n}: {got} vs {want}"
            );
        }
    }
}

#[test]
fn sad_f32_x4_every_kernel_matches_single() {
    announce("sad_f32_x4_every_kernel_matches_single");
    let mut rng = Rng(2);
    for n in LENS {
        let r: Vec<f32> = rng.f32s(n);
        let q: Vec<Vec<f32>> = (0..4).map(|_| rng.f32s(n)).collect();
        let qs = [&q[0][..], &q[1][..], &q[2][..], &q[3][..]];
        for k in Kernels::all() {
            let got = k.sad_f32_x4(&r, qs);
            for (g, q) in got.iter().zip(qs) {
                let want = scalar::sad_f32(&r, q);
                assert!((g - want).abs() <= 1e-5 * want.max(1.0), "{k:?} n={n}");
            }
        }
    }
}

#[test]
fn sad_x8_every_kernel_matches_single() {
    announce("sad_x8_every_kernel_matches_single");
    let mut rng = Rng(5);
    for n in LENS {
        let r: Vec<f32> = rng.f32s(n);
        let q: Vec<Vec<f32>> = (0..8).map(|_| rng.f32s(n)).collect();
        let qs: [&[f32]; 8] = std::array::from_fn(|i| &q[i][..]);
        let ru: Vec<u8> = rng.u8s(n);
        let qu: Vec<Vec<u8>> = (0..8).map(|_| rng.u8s(n)).collect();
        let qus: [&[u8]; 8] = std::array::from_fn(|i| &qu[i][..]);
        for k in Kernels::all() {
            let got = k.sad_f32_x8(&r, qs);
            for (g, q) in got.iter().zip(qs) {
                let want = scalar::sad_f32(&r, q);
                assert!((g - want).abs() <= 1e-5 * want.max(1.0), "{k:?} n={n}");
            }
            let want = qus.map(|q| scalar::sad_u8(&ru, q));
            assert_eq!(k.sad_u8_x8(&ru, qus), want, "{k:?} n={n}");
        }
    }
}

#[test]
fn two_by_eight_kernels_match_the_scalar_definitions() {
    announce("two_by_eight_kernels_match_the_scalar_definitions");
    let mut rng = Rng(8);
    for n in LENS {
        let r: Vec<Vec<f32>> = (0..2).map(|_| rng.f32s(n + 1)).collect();
        let q: Vec<Vec<f32>> = (0..8).map(|_| rng.f32s(n)).collect();
        let qs: [&[f32]; 8] = std::array::from_fn(|i| &q[i][..]);
        for k in Kernels::all() {
            let got = k.min_sum_f32_2x8_prefetch([&r[0], &r[1]], qs, [&r[1], &[]]);
            for (g, r) in got.iter().zip(&r) {
                for (g, q) in g.iter().zip(qs) {
                    let want = f64::from(scalar::min_sum_f32(r, q));
                    let scale = (0..n).map(|i| r[i].abs().min(q[i].abs())).sum::<f32>();
                    let err = (f64::from(*g) - want).abs();
                    assert!(err <= 1e-5 * f64::from(scale.max(1.0)), "{k:?} n={n}");
                }
            }
            let ru: Vec<Vec<u8>> = (0..2).map(|_| rng.u8s(n + 1)).collect();
            let qu: Vec<Vec<u8>> = (0..8).map(|_| rng.u8s(n)).collect();
            let qus: [&[u8]; 8] = std::array::from_fn(|i| &qu[i][..]);
            let got = k.sad_u8_2x8_prefetch([&ru[0], &ru[1]], qus, [&ru[1], &[]]);
            for (g, r) in got.iter().zip(&ru) {
                let want = qus.map(|q| scalar::sad_u8(r, q));
                assert_eq!(*g, want, "{k:?} n={n}");
            }
        }
    }
}

#[test]
fn sad_u8_every_kernel_is_exact() {
    announce("sad_u8_every_kernel_is_exact");
    let mut rng = Rng(3);
    for n in LENS.iter().copied().chain([100_000]) {
        let a: Vec<u8> = rng.u8s(n);
        let b: Vec<u8> = rng.u8s(n);
        let c: Vec<u8> = rng.u8s(n);
        let want = scalar::sad_u8(&a, &b);
        for k in Kernels::all() {
            assert_eq!(k.sad_u8(&a, &b), want, "{k:?} n={n}");
            let got = k.sad_u8_x4(&a, [&b, &a, &c, &b]);
            assert_eq!(got, [want, 0, scalar::sad_u8(&a, &c), want], "{k:?} n={n}");
        }
    }
    // Worst case per byte: 255 everywhere, long enough to overflow any u16 lane if not flushed.
    let (a, b) = (vec![255u8; 70_000], vec![0u8; 70_000]);
    for k in Kernels::all() {
        assert_eq!(k.sad_u8(&a, &b), 255 * 70_000);
    }
}

/// The two-reference AVX-512 kernel adds in 32-bit lanes. At its length bound the worst-case
/// SAD (255 per byte) still fits 32 bits; at the first length whose worst case does not, the
/// dispatch must take the u64 path (the 32-bit sum would have wrapped). Both are exact.
#[cfg(target_arch = "x86_64")]
#[test]
fn sad_u8_2x8_is_exact_at_its_bound_and_where_32_bits_would_wrap() {
    announce("sad_u8_2x8_is_exact_at_its_bound_and_where_32_bits_would_wrap");
    let bound = x86_512::SAD_U8_2X8_MAX_LEN;
    let wraps = (u32::MAX as usize / 255 + 1).next_multiple_of(64);
    let (a, b) = (vec![255u8; wraps], vec![0u8; wraps]);
    for n in [bound, wraps] {
        let got = Kernels::new(Isa::Avx512).sad_u8_2x8_prefetch(
            [&a[..n], &b[..n]],
            [&b[..n]; 8],
            [&[]; 2],
        );
        assert_eq!(got, [[255 * n as u64; 8], [0; 8]], "n={n}");
    }
}

#[test]
fn sad_f64_every_kernel_matches_scalar_closely() {
    announce("sad_f64_every_kernel_matches_scalar_closely");
    let mut rng = Rng(4);
    for n in LENS {
        let a: Vec<f64> = (0..n).map(|_| f64::from(rng.f32())).collect();
        let b: Vec<f64> = (0..n).map(|_| f64::from(rng.f32())).collect();
        let want = scalar::sad_f64(&a, &b);
        for k in Kernels::all() {
            assert!((k.sad_f64(&a, &b) - want).abs() <= 1e-12 * want.max(1.0));
        }
    }
}

fn random_image(rng: &mut Rng, w: usize, h: usize, max: u8) -> Vec<u8> {
    (0..w * h)
        .map(|_| (u16::from(rng.u8()) % (u16::from(max) + 1)) as u8)
        .collect()
}

#[test]
fn patch_norm_f64_is_bit_identical_across_kernels() {
    announce("patch_norm_f64_is_bit_identical_across_kernels");
    let mut rng = Rng(5);
    for (w, h) in [(86, 65), (16, 8), (9, 17), (346, 260)] {
        let mut img = random_image(&mut rng, w, h, 105);
        // A constant tile and a two-valued tile exercise the std == 0 and exact paths.
        for r in 0..8 {
            img[r * w..r * w + 8].fill(42);
        }
        let mut want = vec![0.0; w * h];
        Kernels::new(Isa::Scalar)
            .patch_norm_f64(&img, w, h, &mut want)
            .unwrap();
        for k in Kernels::all() {
            let mut got = vec![1.0; w * h];
            k.patch_norm_f64(&img, w, h, &mut got).unwrap();
            assert!(
                got.iter()
                    .zip(&want)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{k:?} {w}x{h}"
            );
        }
        assert!(want[..8].iter().all(|&v| v == 0.0));
    }
}

#[test]
fn patch_norm_f64_is_bit_identical_on_many_tiles() {
    announce("patch_norm_f64_is_bit_identical_on_many_tiles");
    // 4,000 tiles of every contrast (binary, low, full range, offset), so the AVX-512 kernel's
    // certified reciprocal quotients and its true-division fallback both meet the definition.
    let mut rng = Rng(7);
    let (w, h) = (80, 400);
    for (max, offset) in [(1u8, 0u8), (2, 100), (7, 0), (50, 3), (255, 0)] {
        let img: Vec<u8> = random_image(&mut rng, w, h, max)
            .iter()
            .map(|&v| v.saturating_add(offset))
            .collect();
        let mut want = vec![0.0; w * h];
        Kernels::new(Isa::Scalar)
            .patch_norm_f64(&img, w, h, &mut want)
            .unwrap();
        for k in Kernels::all() {
            let mut got = vec![1.0; w * h];
            k.patch_norm_f64(&img, w, h, &mut got).unwrap();
            let bad = got
                .iter()
                .zip(&want)
                .position(|(a, b)| a.to_bits() != b.to_bits());
            assert_eq!(bad, None, "{k:?} max {max} offset {offset}");
        }
    }
}

#[test]
fn patch_norm_f32_matches_f64_definition() {
    announce("patch_norm_f32_matches_f64_definition");
    let mut rng = Rng(6);
    let (w, h) = (86, 65);
    let img = random_image(&mut rng, w, h, 105);
    let mut want = vec![0.0; w * h];
    Kernels::new(Isa::Scalar)
        .patch_norm_f64(&img, w, h, &mut want)
        .unwrap();
    for k in Kernels::all() {
        let mut got = vec![0.0f32; w * h];
        k.patch_norm_f32(&img, w, h, &mut got).unwrap();
        for (g, w) in got.iter().zip(&want) {
            assert!((f64::from(*g) - w).abs() < 1e-5, "{k:?}: {g} vs {w}");
        }
    }
}

#[test]
fn patch_norm_f32_avx512_is_bit_identical_to_avx2() {
    announce("patch_norm_f32_avx512_is_bit_identical_to_avx2");
    if !(Isa::Avx512.is_native() && Isa::Avx2.is_native()) {
        eprintln!(
            "patch_norm_f32_avx512_is_bit_identical_to_avx2: SKIPPED, needs AVX-512 and AVX2 on this CPU"
        );
        return;
    }
    let mut rng = Rng(16);
    // The full array (1,376 tiles), 75 × 29 (27 tiles: a partial group of eight, raw border
    // columns and rows), and a flat image (std 0 everywhere).
    for (w, h, flat) in [(346, 260, false), (75, 29, false), (86, 65, true)] {
        let img = if flat {
            vec![9u8; w * h]
        } else {
            random_image(&mut rng, w, h, 200)
        };
        let (mut a, mut b) = (vec![0.0f32; w * h], vec![0.0f32; w * h]);
        Kernels::new(Isa::Avx2)
            .patch_norm_f32(&img, w, h, &mut a)
            .unwrap();
        Kernels::new(Isa::Avx512)
            .patch_norm_f32(&img, w, h, &mut b)
            .unwrap();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a), bits(&b));
    }
}

#[test]
fn patch_norm_known_answer() {
    announce("patch_norm_known_answer");
    // 8 × 9 image: one tile with columns alternating 0 and 2 (mean 1, std 1), plus a raw column.
    let (w, h) = (9, 8);
    let img: Vec<u8> = (0..w * h)
        .map(|i| {
            if i % w == 8 {
                77
            } else if (i % w) % 2 == 0 {
                0
            } else {
                2
            }
        })
        .collect();
    for k in Kernels::all() {
        let mut out = vec![0.0; w * h];
        k.patch_norm_f64(&img, w, h, &mut out).unwrap();
        for (i, v) in out.iter().enumerate() {
            let want = if i % w == 8 {
                77.0
            } else if (i % w) % 2 == 0 {
                -1.0
            } else {
                1.0
            };
            assert_eq!(*v, want, "{k:?} index {i}");
        }
    }
}

#[test]
fn patch_norm_rejects_short_buffers() {
    let img = [0u8; 10];
    let mut out = [0.0f64; 64];
    assert_eq!(
        Kernels::new(Isa::Portable).patch_norm_f64(&img, 8, 8, &mut out),
        Err(KernelError::ShortInput {
            needed: 64,
            got: 10
        })
    );
    let img = [0u8; 64];
    let mut out = [0.0f32; 3];
    assert_eq!(
        Kernels::new(Isa::Portable).patch_norm_f32(&img, 8, 8, &mut out),
        Err(KernelError::ShortOutput { needed: 64, got: 3 })
    );
}

#[test]
fn kernels_run_the_resolved_instruction_set() {
    for isa in Isa::ALL {
        let k = Kernels::new(isa);
        assert_eq!(k.isa(), Dispatch::new(isa).isa());
        assert_eq!(k.isa() == isa, isa.is_native(), "{isa:?}");
        assert_eq!(k.name(), k.isa().name());
    }
    assert_eq!(Kernels::detect().isa(), Isa::detect());
    assert_eq!(Kernels::default(), Kernels::detect());
}

#[test]
fn min_sums_every_kernel_matches_scalar_and_give_the_sad() {
    announce("min_sums_every_kernel_matches_scalar_and_give_the_sad");
    let mut rng = Rng(21);
    for n in LENS {
        let r: Vec<f32> = rng.f32s(n);
        let q: Vec<Vec<f32>> = (0..8).map(|_| rng.f32s(n)).collect();
        let qs: [&[f32]; 8] = std::array::from_fn(|i| &q[i][..]);
        let sum = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>();
        for k in Kernels::all() {
            let got = k.min_sum_f32_x8_prefetch(&r, qs, &q[0]);
            for (&g, q) in got.iter().zip(qs) {
                let want = scalar::min_sum_f32(&r, q);
                // Values in [−10, 10): sums of up to 5,632 terms of magnitude ≤ 10.
                assert!(
                    (g - want).abs() <= 1e-5 * (10.0 * n as f32).max(1.0),
                    "{k:?} n={n}"
                );
                let sad = sum(&r) + sum(q) - 2.0 * f64::from(g);
                let direct: f64 = r.iter().zip(q).map(|(a, b)| f64::from((a - b).abs())).sum();
                assert!(
                    (sad - direct).abs() <= 1e-3 * (n as f64).max(1.0),
                    "{k:?} n={n}"
                );
            }
        }
    }
}

#[test]
fn min_sum_of_a_row_with_itself_is_its_sum() {
    announce("min_sum_of_a_row_with_itself_is_its_sum");
    let mut rng = Rng(22);
    let r: Vec<f32> = rng.f32s(5590);
    for k in Kernels::all() {
        let got = k.min_sum_f32_x8_prefetch(&r, [&r[..]; 8], &[]);
        let pair = k.min_sum_f32_2x8_prefetch([&r, &r], [&r[..]; 8], [&[], &[]]);
        let sad = k.sad_f32(&r, &r);
        assert_eq!(sad, 0.0, "{k:?}");
        for g in got.iter().chain(pair.iter().flatten()) {
            assert_eq!(
                *g, got[0],
                "{k:?}: every lane sums the same values in the same order"
            );
        }
        let want: f32 = r.iter().sum();
        assert!((got[0] - want).abs() <= 1e-2, "{k:?}: {} vs {want}", got[0]);
    }
}

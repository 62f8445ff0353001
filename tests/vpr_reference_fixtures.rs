//! The descriptor and matching steps against fixtures computed by OpenCV and numpy themselves
//! (`scripts/reference-fixtures.py`, outputs in `tests/data/reference-fixtures/`): equalised
//! channels, grey and resized images exactly, seed descriptors within 1e-9, the f64 distance
//! matrix within 1e-12 and the same top-1 reference for every query, on every kernel.
//!
//! Four of the six frames hold equalisation inputs whose table entry is exactly k + 0.5 (see
//! the fixtures' `manifest.txt`), so rounding half up instead of OpenCV's half to even changes
//! the equalised channels, and in three of them also the resized image and the descriptor.

use std::path::{Path, PathBuf};

use fastslow::formats::npy::{NpyData, read_npy};
use fastslow::simd::Isa;
use fastslow::vpr::SEED_DESCRIPTOR_LEN;
use fastslow::vpr::descriptor::{
    DescriptorExtractor, FramePlanes, bgr_to_gray, equalize_hist, resize_quarter_area,
};
use fastslow::vpr::matcher::Matcher;

/// Frame height, pixels.
const H: usize = 260;
/// Frame width, pixels.
const W: usize = 346;
/// Pixels per plane.
const N: usize = H * W;
/// Frames in the fixture set: 0–2 references, 3–5 queries.
const FRAMES: usize = 6;
/// Reference frames (the first ones).
const REFS: usize = 3;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/reference-fixtures")
}

/// Decodes an 8-bit PNG into (channels, interleaved samples in the file's order).
fn png_samples(name: &str) -> (usize, Vec<u8>) {
    let path = dir().join(name);
    let file = std::fs::File::open(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let decoder = png::Decoder::new(std::io::BufReader::new(file));
    let mut reader = decoder.read_info().expect("PNG header");
    let mut buf = vec![0u8; reader.output_buffer_size().expect("PNG size")];
    let info = reader.next_frame(&mut buf).expect("PNG data");
    assert_eq!(
        (info.width as usize, info.height as usize),
        (W, H),
        "{name}"
    );
    assert_eq!(info.bit_depth, png::BitDepth::Eight, "{name}");
    let channels = info.color_type.samples();
    assert_eq!(info.line_size, W * channels, "{name}");
    buf.truncate(N * channels);
    (channels, buf)
}

/// A colour PNG as OpenCV's `imread` returns it: interleaved B, G, R (the file holds R, G, B).
fn bgr(name: &str) -> Vec<u8> {
    let (channels, rgb) = png_samples(name);
    assert_eq!(channels, 3, "{name} is not RGB");
    rgb.chunks_exact(3)
        .flat_map(|p| [p[2], p[1], p[0]])
        .collect()
}

/// A grey PNG's samples.
fn grey(name: &str) -> Vec<u8> {
    let (channels, g) = png_samples(name);
    assert_eq!(channels, 1, "{name} is not grey");
    g
}

/// Channel `c` of an interleaved BGR image.
fn plane(image: &[u8], c: usize) -> Vec<u8> {
    image.iter().skip(c).step_by(3).copied().collect()
}

fn npy_f64(name: &str, shape: &[usize]) -> Vec<f64> {
    let a = read_npy(&dir().join(name)).expect(name);
    assert_eq!(a.shape, shape, "{name}");
    match a.data {
        NpyData::F64(v) => v,
        other => panic!("{name}: float64 expected, got {other:?}"),
    }
}

fn npy_u8(name: &str, shape: &[usize]) -> Vec<u8> {
    let a = read_npy(&dir().join(name)).expect(name);
    assert_eq!(a.shape, shape, "{name}");
    match a.data {
        NpyData::U8(v) => v,
        other => panic!("{name}: uint8 expected, got {other:?}"),
    }
}

fn npy_i64(name: &str, shape: &[usize]) -> Vec<i64> {
    let a = read_npy(&dir().join(name)).expect(name);
    assert_eq!(a.shape, shape, "{name}");
    match a.data {
        NpyData::I64(v) => v,
        other => panic!("{name}: int64 expected, got {other:?}"),
    }
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Names the kernels test `test` runs and those this CPU cannot run.
fn kernel_summary(test: &str) {
    eprintln!("{test}: {}", fastslow::simd::coverage_summary());
}

#[test]
fn equalised_channels_match_opencv_exactly() {
    for k in 0..FRAMES {
        let frame = bgr(&format!("frame-{k}.png"));
        let want = bgr(&format!("equalised-{k}.png"));
        for c in 0..3 {
            let src = plane(&frame, c);
            let mut got = vec![0u8; N];
            equalize_hist(&src, &mut got);
            let want = plane(&want, c);
            let bad = got.iter().zip(&want).filter(|(g, w)| g != w).count();
            let first = got.iter().zip(&want).zip(&src).find(|((g, w), _)| g != w);
            assert_eq!(
                bad, 0,
                "frame {k} channel {c}: {bad} pixels differ from cv2.equalizeHist, first (got, want, input) {first:?}"
            );
        }
    }
}

#[test]
fn grey_and_resized_match_opencv_exactly() {
    let resized = npy_u8("resized.npy", &[FRAMES, 65, 86]);
    for k in 0..FRAMES {
        let eq = bgr(&format!("equalised-{k}.png"));
        let got: Vec<u8> = eq
            .chunks_exact(3)
            .map(|p| bgr_to_gray(p[0], p[1], p[2]))
            .collect();
        let want = grey(&format!("grey-{k}.png"));
        assert!(got == want, "frame {k}: grey differs from cv2.cvtColor");
        let mut small = vec![0u8; SEED_DESCRIPTOR_LEN];
        resize_quarter_area(&want, W, H, &mut small);
        let want_small = &resized[k * SEED_DESCRIPTOR_LEN..(k + 1) * SEED_DESCRIPTOR_LEN];
        assert!(
            small == want_small,
            "frame {k}: resize differs from cv2.resize"
        );
    }
}

#[test]
fn small_image_matches_opencv_on_every_kernel() {
    kernel_summary("vpr_reference_fixtures::small_image");
    let resized = npy_u8("resized.npy", &[FRAMES, 65, 86]);
    for kernel in Isa::ALL {
        let mut ex = DescriptorExtractor::with_isa(kernel);
        for k in 0..FRAMES {
            let frame = bgr(&format!("frame-{k}.png"));
            let (b, g, r) = (plane(&frame, 0), plane(&frame, 1), plane(&frame, 2));
            let want = &resized[k * SEED_DESCRIPTOR_LEN..(k + 1) * SEED_DESCRIPTOR_LEN];
            let got = ex
                .small_image(FramePlanes {
                    b: &b,
                    g: Some(&g),
                    r: &r,
                })
                .unwrap();
            assert!(got == want, "{kernel:?} frame {k}: small image differs");
            if g.iter().all(|&v| v == 0) {
                // The event-frame path (channel 1 absent) must give the same image.
                let got = ex
                    .small_image(FramePlanes {
                        b: &b,
                        g: None,
                        r: &r,
                    })
                    .unwrap();
                assert!(
                    got == want,
                    "{kernel:?} frame {k}: small image (no G) differs"
                );
            }
        }
    }
}

/// Seed descriptors of all frames on `kernel`, row-major (frame, 5,590).
fn seed_descriptors(kernel: Isa) -> Vec<f64> {
    let mut ex = DescriptorExtractor::with_isa(kernel);
    let mut out = vec![0.0; FRAMES * SEED_DESCRIPTOR_LEN];
    for (k, d) in out.chunks_exact_mut(SEED_DESCRIPTOR_LEN).enumerate() {
        ex.seed_from_image(&bgr(&format!("frame-{k}.png")), d)
            .unwrap();
    }
    out
}

#[test]
fn descriptors_distances_and_top1_match_numpy_on_every_kernel() {
    kernel_summary("vpr_reference_fixtures::descriptors");
    let want_d = npy_f64("descriptors.npy", &[FRAMES, SEED_DESCRIPTOR_LEN]);
    let want_dist = npy_f64("distances.npy", &[REFS, FRAMES - REFS]);
    let want_top1 = npy_i64("top1.npy", &[FRAMES - REFS]);
    // The fixture is not degenerate: the queries' best references are not all the same.
    assert_eq!(want_top1, [1, 0, 0]);
    for kernel in Isa::ALL {
        let got = seed_descriptors(kernel);
        let err = max_abs_diff(&got, &want_d);
        assert!(err <= 1e-9, "{kernel:?}: descriptors differ by {err:e}");
        let split = REFS * SEED_DESCRIPTOR_LEN;
        let d = Matcher::with_isa(kernel)
            .distance_matrix_f64(&got[..split], &got[split..], SEED_DESCRIPTOR_LEN)
            .unwrap();
        let err = max_abs_diff(d.values(), &want_dist);
        assert!(err <= 1e-12, "{kernel:?}: distances differ by {err:e}");
        for (q, &want) in want_top1.iter().enumerate() {
            assert_eq!(
                d.top1(q).map(|(r, _)| r as i64),
                Some(want),
                "{kernel:?} query {q}"
            );
        }
        // Fast mode: the same definition in f32.
        let mut ex = DescriptorExtractor::with_isa(kernel);
        let mut fast = vec![0.0f32; SEED_DESCRIPTOR_LEN];
        for k in 0..FRAMES {
            ex.fast(
                FramePlanes {
                    b: &plane(&bgr(&format!("frame-{k}.png")), 0),
                    g: Some(&plane(&bgr(&format!("frame-{k}.png")), 1)),
                    r: &plane(&bgr(&format!("frame-{k}.png")), 2),
                },
                &mut fast,
            )
            .unwrap();
            let want = &want_d[k * SEED_DESCRIPTOR_LEN..(k + 1) * SEED_DESCRIPTOR_LEN];
            let fast: Vec<f64> = fast.iter().map(|&v| f64::from(v)).collect();
            let err = max_abs_diff(&fast, want);
            assert!(
                err <= 1e-5,
                "{kernel:?} frame {k}: fast descriptor differs by {err:e}"
            );
        }
    }
}

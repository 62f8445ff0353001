//! Runs the `fastslow vpr` binary on tiny .npy files and checks its outputs against the library.

use std::path::{Path, PathBuf};
use std::process::Command;

use fastslow::events::PIXELS;
use fastslow::formats::npy::{NpyArray, NpyData, read_npy, write_npy_f64, write_npy_u8};
use fastslow::simd::Isa;
use fastslow::vpr::SEED_DESCRIPTOR_LEN;
use fastslow::vpr::descriptor::DescriptorExtractor;

fn temp_dir(tag: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("fastslow-cli-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `n` frame images (260, 346, 3) with sparse pseudo-random counts in channels 0 and 2.
fn frames(n: usize, seed: u64) -> Vec<u8> {
    let mut s = seed;
    let mut img = vec![0u8; n * 3 * PIXELS];
    for (i, v) in img.iter_mut().enumerate() {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        if i % 3 != 1 && s.is_multiple_of(4) {
            *v = (s >> 20) as u8 % 9;
        }
    }
    img
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args(args)
        .output()
        .unwrap()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn descriptors_then_distances_match_the_library() {
    let dir = temp_dir("ok");
    let (f1, f2) = (dir.join("a.npy"), dir.join("b.npy"));
    let (img1, img2) = (frames(2, 1), frames(1, 2));
    write_npy_u8(&f1, &[2, 260, 346, 3], &img1).unwrap();
    write_npy_u8(&f2, &[1, 260, 346, 3], &img2).unwrap();
    let d = dir.join("d.npy");
    let out = run(&[
        "vpr",
        "descriptors",
        "--frames",
        s(&f1),
        "--frames",
        s(&f2),
        "--out",
        s(&d),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    let NpyArray {
        shape,
        data: NpyData::F64(desc),
    } = read_npy(&d).unwrap()
    else {
        panic!("dtype")
    };
    assert_eq!(shape, vec![3, SEED_DESCRIPTOR_LEN]);
    let mut ex = DescriptorExtractor::with_isa(Isa::Scalar);
    let mut want = vec![0.0; SEED_DESCRIPTOR_LEN];
    for (i, img) in img1
        .chunks_exact(3 * PIXELS)
        .chain(img2.chunks_exact(3 * PIXELS))
        .enumerate()
    {
        ex.seed_from_image(img, &mut want).unwrap();
        assert_eq!(
            &desc[i * SEED_DESCRIPTOR_LEN..(i + 1) * SEED_DESCRIPTOR_LEN],
            &want[..],
            "frame {i}"
        );
    }

    // References = all three descriptors, queries = the first two written separately.
    let q = dir.join("q.npy");
    write_npy_f64(
        &q,
        &[2, SEED_DESCRIPTOR_LEN],
        &desc[..2 * SEED_DESCRIPTOR_LEN],
    )
    .unwrap();
    let (m, t) = (dir.join("m.npy"), dir.join("t.npy"));
    let out = run(&[
        "vpr",
        "distances",
        "--reference",
        s(&d),
        "--query",
        s(&q),
        "--out",
        s(&m),
        "--top1",
        s(&t),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let NpyArray {
        shape,
        data: NpyData::F64(dm),
    } = read_npy(&m).unwrap()
    else {
        panic!("dtype")
    };
    assert_eq!(shape, vec![3, 2]);
    for r in 0..3 {
        for qi in 0..2 {
            let a = &desc[r * SEED_DESCRIPTOR_LEN..(r + 1) * SEED_DESCRIPTOR_LEN];
            let b = &desc[qi * SEED_DESCRIPTOR_LEN..(qi + 1) * SEED_DESCRIPTOR_LEN];
            let want = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f64>()
                / SEED_DESCRIPTOR_LEN as f64;
            assert!((dm[r * 2 + qi] - want).abs() < 1e-12);
        }
    }
    assert_eq!(
        read_npy(&t).unwrap(),
        NpyArray {
            shape: vec![2],
            data: NpyData::I64(vec![0, 1])
        }
    );

    // --drop-leading 1: references 1..3 against query 1 only; indices count from the kept set.
    let out = run(&[
        "vpr",
        "distances",
        "--reference",
        s(&d),
        "--query",
        s(&q),
        "--out",
        s(&m),
        "--top1",
        s(&t),
        "--drop-leading",
        "1",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let NpyArray {
        shape,
        data: NpyData::F64(dropped),
    } = read_npy(&m).unwrap()
    else {
        panic!("dtype")
    };
    assert_eq!(shape, vec![2, 1]);
    assert_eq!(dropped, vec![dm[2 + 1], dm[2 * 2 + 1]]);
    assert_eq!(read_npy(&t).unwrap().data, NpyData::I64(vec![0]));
    let out = run(&[
        "vpr",
        "distances",
        "--reference",
        s(&d),
        "--query",
        s(&q),
        "--out",
        s(&m),
        "--drop-leading",
        "2",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("leaves no query descriptors"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_inputs_fail_with_one_line_naming_the_file() {
    let dir = temp_dir("bad");
    let wrong = dir.join("wrong.npy");
    write_npy_f64(&wrong, &[1, 3], &[0.0; 3]).unwrap();
    let out = run(&[
        "vpr",
        "descriptors",
        "--frames",
        s(&wrong),
        "--out",
        s(&dir.join("o.npy")),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.starts_with("fastslow: error: ") && err.contains("wrong.npy"),
        "{err}"
    );
    assert_eq!(err.lines().count(), 1);

    let trunc = dir.join("trunc.npy");
    write_npy_u8(&trunc, &[1, 260, 346, 3], &frames(1, 3)).unwrap();
    let len = std::fs::metadata(&trunc).unwrap().len();
    std::fs::OpenOptions::new()
        .write(true)
        .open(&trunc)
        .unwrap()
        .set_len(len - 10)
        .unwrap();
    let out = run(&[
        "vpr",
        "descriptors",
        "--frames",
        s(&trunc),
        "--out",
        s(&dir.join("o.npy")),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("trunc.npy: truncated at frame 0"), "{err}");

    let (r, q) = (dir.join("r.npy"), dir.join("q.npy"));
    write_npy_f64(&r, &[1, 4], &[0.0; 4]).unwrap();
    write_npy_f64(&q, &[1, 5], &[0.0; 5]).unwrap();
    let out = run(&[
        "vpr",
        "distances",
        "--reference",
        s(&r),
        "--query",
        s(&q),
        "--out",
        s(&dir.join("m.npy")),
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("4 values, query descriptors 5"));
    std::fs::remove_dir_all(&dir).unwrap();
}

//! Hard limits at the command line: inputs that lie about their sizes, compression bombs,
//! unknown signatures, non-finite descriptors and out-of-range numbers each give one error line
//! and exit 1, and no run needs more than [`MAX_CHILD_RSS_KB`] of memory. The bad inputs are
//! built here.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use fastslow::formats::ROSBAG_SIGNATURE;
use fastslow::formats::npy::write_npy_f64;

#[path = "common/rosbag.rs"]
#[allow(dead_code)]
mod rosbag;

const BIN: &str = env!("CARGO_BIN_EXE_fastslow");

/// Peak resident memory any run here may reach, KiB (the issue's 200 MB).
const MAX_CHILD_RSS_KB: i64 = 200_000;

/// Header end and data-table position in the IOHeader of the real AEDAT 4.0 test file.
const AEDAT4_HEADER_END: usize = 3_126;
const AEDAT4_DATA_TABLE_AT: usize = 54;

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fastslow-limits-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Largest resident set of any child waited for so far, KiB.
fn children_max_rss_kb() -> i64 {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    assert_eq!(
        unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage) },
        0
    );
    usage.ru_maxrss
}

/// Runs the binary with `args` (and `stdin` piped in when given).
fn run(args: &[&str], stdin: Option<&[u8]>) -> Output {
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(if stdin.is_some() {
            Stdio::piped()
        } else {
            Stdio::null()
        })
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    if let Some(bytes) = stdin {
        let mut pipe = child.stdin.take().unwrap();
        // The child may stop reading early (an error): a broken pipe is fine.
        let _ = pipe.write_all(bytes);
    }
    let out = child.wait_with_output().unwrap();
    let rss = children_max_rss_kb();
    assert!(rss < MAX_CHILD_RSS_KB, "a run reached {rss} KiB");
    out
}

/// Asserts `out` failed with exit 1 and exactly one stderr line holding every `needles`; returns
/// that line.
fn one_line_error(out: &Output, needles: &[&str]) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
    err
}

/// A version-1.0 `.npy` file with `dict` as its header and `body` as its data.
fn npy(path: &Path, dict: &str, body: &[u8]) {
    let mut v = b"\x93NUMPY\x01\x00".to_vec();
    v.extend_from_slice(&(dict.len() as u16).to_le_bytes());
    v.extend_from_slice(dict.as_bytes());
    v.extend_from_slice(body);
    std::fs::write(path, v).unwrap();
}

#[test]
fn frame_count_from_a_npy_header_is_not_allocated() {
    let f = temp("lie.npy");
    npy(
        &f,
        "{'descr': '|u1', 'fortran_order': False, 'shape': (1000000, 260, 346, 3), }",
        &[0; 16],
    );
    let out = run(
        &[
            "vpr",
            "descriptors",
            "--frames",
            s(&f),
            "--out",
            s(&temp("o.npy")),
        ],
        None,
    );
    one_line_error(&out, &["lie.npy: truncated at frame 0 (offset 85)"]);
}

#[test]
fn npy_shapes_that_overflow_are_errors() {
    for (i, shape) in [
        "18446744073709551615, 260, 346, 3",
        "3300000000000001, 260, 346, 3",
    ]
    .iter()
    .enumerate()
    {
        let f = temp(&format!("big{i}.npy"));
        let dict = format!("{{'descr': '|u1', 'fortran_order': False, 'shape': ({shape}), }}");
        npy(&f, &dict, &[0; 16]);
        let out = run(
            &[
                "vpr",
                "descriptors",
                "--frames",
                s(&f),
                "--out",
                s(&temp("o.npy")),
            ],
            None,
        );
        one_line_error(
            &out,
            &[&format!("big{i}.npy: header: shape"), "needs more than"],
        );
    }
    let (r, q) = (temp("huge.npy"), temp("q.npy"));
    npy(
        &r,
        "{'descr': '<f8', 'fortran_order': False, 'shape': (4611686018427387904, 4), }",
        &[],
    );
    write_npy_f64(&q, &[1, 4], &[0.0; 4]).unwrap();
    let out = run(
        &[
            "vpr",
            "distances",
            "--reference",
            s(&r),
            "--query",
            s(&q),
            "--out",
            s(&temp("d.npy")),
        ],
        None,
    );
    one_line_error(&out, &["huge.npy: header: shape", "needs more than"]);
}

#[test]
fn non_finite_descriptors_are_errors_naming_the_row() {
    let (r, q) = (temp("nan-r.npy"), temp("nan-q.npy"));
    let mut refs = vec![0.5; 12];
    refs[6] = f64::NAN;
    write_npy_f64(&r, &[3, 4], &refs).unwrap();
    let mut queries = vec![0.5; 8];
    queries[3] = f64::INFINITY;
    write_npy_f64(&q, &[2, 4], &queries).unwrap();
    let d = temp("nan-d.npy");
    let out = run(
        &[
            "vpr",
            "distances",
            "--reference",
            s(&r),
            "--query",
            s(&q),
            "--out",
            s(&d),
        ],
        None,
    );
    one_line_error(
        &out,
        &["nan-r.npy: offset 176: row 1 column 2", "NaN is not finite"],
    );
    let out = run(
        &[
            "vpr",
            "distances",
            "--reference",
            s(&q),
            "--query",
            s(&q),
            "--out",
            s(&d),
        ],
        None,
    );
    one_line_error(
        &out,
        &["nan-q.npy: offset 152: row 0 column 3", "inf is not finite"],
    );
}

fn real_aedat4() -> Vec<u8> {
    std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/aedat4/davis346.aedat4"
    ))
    .unwrap()
}

#[test]
fn unknown_signature_is_refused_and_raw_needs_its_flag() {
    let mut bytes = real_aedat4();
    bytes[0] ^= 0x01;
    let f = temp("flipped.aedat4");
    std::fs::write(&f, &bytes).unwrap();
    let out = run(&["decode", s(&f)], None);
    let err = one_line_error(
        &out,
        &[
            r#"flipped.aedat4: offset 0: unknown signature "\"!AER-DAT4.0""#,
            "\"FSLOWRAW\"",
            "\"#!AER-DAT2.0\"",
            "\"#!AER-DAT4.0\"",
            "--format raw",
        ],
    );
    assert!(out.stdout.is_empty(), "{err}");
    // A file of a known format that holds no events is named as what it is.
    let npy_file = temp("descriptors.npy");
    write_npy_f64(&npy_file, &[1, 2], &[0.5, 1.5]).unwrap();
    let out = run(&["decode", s(&npy_file)], None);
    one_line_error(
        &out,
        &["descriptors.npy: offset 0: a NumPy .npy file; expected fastslow recording"],
    );
    // The same bytes as raw camera data, asked for explicitly.
    let out = run(&["decode", "--format", "raw", s(&f)], None);
    assert!(out.status.success());
}

#[test]
fn aedat4_lz4_bomb_stops_at_the_decompression_limit() {
    let mut file = real_aedat4()[..AEDAT4_HEADER_END].to_vec();
    file[AEDAT4_DATA_TABLE_AT..AEDAT4_DATA_TABLE_AT + 8].copy_from_slice(&(-1i64).to_le_bytes());
    let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
    let block = vec![0u8; 1 << 20];
    for _ in 0..80 {
        e.write_all(&block).unwrap();
    }
    let payload = e.finish().unwrap();
    file.extend_from_slice(&0i32.to_le_bytes());
    file.extend_from_slice(&(payload.len() as i32).to_le_bytes());
    file.extend_from_slice(&payload);
    let f = temp("bomb.aedat4");
    std::fs::write(&f, &file).unwrap();
    let out = run(&["decode", s(&f)], None);
    one_line_error(
        &out,
        &[
            "bomb.aedat4: byte 3134",
            "decompressed size exceeds 67108864 bytes",
        ],
    );
}

#[test]
fn raw_decode_streams_from_stdin() {
    // 48 MiB through a pipe: far more than the decoder may hold.
    let zeros = vec![0u8; 48 << 20];
    let out = run(&["decode", "--format", "raw", "-"], Some(&zeros));
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bytes=50331648"), "{err}");
}

#[test]
fn emulated_rate_above_the_sensor_maximum_is_refused() {
    let rec = temp("rate.fsrec");
    let out = run(
        &[
            "record",
            "--emulated",
            "--rate-hz",
            "18446744073709551615",
            "--out",
            s(&rec),
        ],
        None,
    );
    one_line_error(
        &out,
        &["--rate-hz 18446744073709551615 exceeds the limit of 12000000 events/s"],
    );
    assert!(!rec.exists());
    let out = run(
        &[
            "record",
            "--emulated",
            "--seconds",
            "1e300",
            "--out",
            s(&rec),
        ],
        None,
    );
    one_line_error(
        &out,
        &["--seconds must be a positive number of at most 31536000, got 1e300"],
    );
    assert!(!rec.exists());
}

#[test]
fn run_and_eval_numbers_out_of_range_are_refused_before_any_work() {
    let out = run(&["run", "--drop-leading", "100000000"], None);
    one_line_error(
        &out,
        &[
            "--drop-leading 100000000 leaves no places",
            "909 frames of 66 ms",
        ],
    );
    let out = run(&["run", "--speed-mps", "0"], None);
    one_line_error(&out, &["--speed-mps must be in (0, 20], got 0"]);
    // A library error that quotes its cause is printed with that cause once.
    let out = run(&["eval", "--quick", "--step-us", "0"], None);
    let line = one_line_error(&out, &["step 0 µs is outside 100..=10000"]);
    assert_eq!(line.matches("outside").count(), 1, "{line}");
}

/// A ROS1 bag of one chunk compressed with `compression` (`lz4` or `bz2`) that inflates to
/// `zeros` zero bytes but declares `size`.
fn bomb_bag(compression: &str, zeros: usize, size: u32) -> Vec<u8> {
    let block = vec![0u8; 1 << 20];
    let data = match compression {
        "lz4" => {
            let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
            for _ in 0..zeros / block.len() {
                e.write_all(&block).unwrap();
            }
            e.finish().unwrap()
        }
        _ => {
            let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
            for _ in 0..zeros / block.len() {
                e.write_all(&block).unwrap();
            }
            e.finish().unwrap()
        }
    };
    let mut bag = ROSBAG_SIGNATURE.to_vec();
    bag.extend(rosbag::record(
        &[
            rosbag::field("op", &[0x05]),
            rosbag::field("compression", compression.as_bytes()),
            rosbag::field("size", &size.to_le_bytes()),
        ],
        &data,
    ));
    bag
}

/// `fastslow eval --dataset` on one RfPr iteration whose five ground-truth bags are `bag` (the
/// bag is read before the events, so the AEDAT files may be empty); returns the run's output.
/// The dataset lives in a temporary directory removed on return.
fn eval_dataset_with_bag(bag: &[u8]) -> Output {
    let root = tempfile::Builder::new()
        .prefix("fastslow-bag-bomb-")
        .tempdir()
        .unwrap();
    let dir = root.path().join("RfPr").join("1");
    std::fs::create_dir_all(dir.join("aedats")).unwrap();
    std::fs::create_dir_all(dir.join("bags")).unwrap();
    for stem in ["h_ref", "l_ref", "h_qry", "m_qry", "l_qry"] {
        std::fs::write(dir.join("aedats").join(format!("lr_{stem}.aedat")), b"").unwrap();
        std::fs::write(dir.join("bags").join(format!("lr_{stem}.bag")), bag).unwrap();
    }
    let out = root.path().join("out");
    let args = [
        "eval",
        "--dataset",
        s(root.path()),
        "--dataset-experiments",
        "RfPr",
    ];
    run(&[&args[..], &["--out", s(&out)]].concat(), None)
}

#[test]
fn bag_chunk_declaring_4_gib_is_refused_by_eval_dataset_before_decompressing() {
    // 256 MiB of zeros in about 1 MB of LZ4, declaring 0xFFFFFFFF bytes.
    let out = eval_dataset_with_bag(&bomb_bag("lz4", 256 << 20, u32::MAX));
    one_line_error(
        &out,
        &[
            ".bag: byte 61: chunk decompression failed: lz4: declared size 4294967295 exceeds \
             the limit of 67108864 bytes",
        ],
    );
    let out = eval_dataset_with_bag(&bomb_bag("bz2", 16 << 20, u32::MAX));
    one_line_error(
        &out,
        &["bz2: declared size 4294967295 exceeds the limit of 67108864 bytes"],
    );
}

#[test]
fn bag_chunk_inflating_past_its_declared_size_stops_there_in_eval_dataset() {
    let out = eval_dataset_with_bag(&bomb_bag("lz4", 256 << 20, 1 << 20));
    one_line_error(
        &out,
        &["lz4: 1048577 bytes instead of the declared 1048576"],
    );
    let out = eval_dataset_with_bag(&bomb_bag("bz2", 16 << 20, 1 << 20));
    one_line_error(
        &out,
        &["bz2: 1048577 bytes instead of the declared 1048576"],
    );
}

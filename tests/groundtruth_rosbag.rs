//! ROS1 bag `/tf` ground truth on small synthetic bags (chunks uncompressed, bz2 and lz4), plus
//! robustness: truncated or mutated bags give errors, never panics.

use std::io::Write;

use fastslow::groundtruth::{
    GroundTruthErrorKind, Pose, TfFrames, Trajectory, read_rosbag_poses, read_rosbag_poses_from,
};
use proptest::prelude::*;

fn field(name: &str, value: &[u8]) -> Vec<u8> {
    let mut f = ((name.len() + 1 + value.len()) as u32)
        .to_le_bytes()
        .to_vec();
    f.extend_from_slice(name.as_bytes());
    f.push(b'=');
    f.extend_from_slice(value);
    f
}

fn record(header_fields: &[Vec<u8>], data: &[u8]) -> Vec<u8> {
    let header: Vec<u8> = header_fields.concat();
    let mut r = (header.len() as u32).to_le_bytes().to_vec();
    r.extend_from_slice(&header);
    r.extend_from_slice(&(data.len() as u32).to_le_bytes());
    r.extend_from_slice(data);
    r
}

fn ros_string(s: &str) -> Vec<u8> {
    let mut b = (s.len() as u32).to_le_bytes().to_vec();
    b.extend_from_slice(s.as_bytes());
    b
}

/// (sec, nsec, child frame, translation, yaw) → one serialized TransformStamped.
fn transform(sec: u32, nsec: u32, parent: &str, child: &str, t: [f64; 3], yaw: f64) -> Vec<u8> {
    let mut b = 7u32.to_le_bytes().to_vec();
    b.extend_from_slice(&sec.to_le_bytes());
    b.extend_from_slice(&nsec.to_le_bytes());
    b.extend(ros_string(parent));
    b.extend(ros_string(child));
    for v in t {
        b.extend_from_slice(&v.to_le_bytes());
    }
    for v in [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()] {
        b.extend_from_slice(&f64::to_le_bytes(v));
    }
    b
}

fn tf_message(transforms: &[Vec<u8>]) -> Vec<u8> {
    let mut b = (transforms.len() as u32).to_le_bytes().to_vec();
    b.extend(transforms.concat());
    b
}

fn connection(id: u32, topic: &str, ty: &str) -> Vec<u8> {
    let data = [
        field("topic", topic.as_bytes()),
        field("type", ty.as_bytes()),
        field("md5sum", b"x"),
    ]
    .concat();
    record(
        &[
            field("op", &[7]),
            field("conn", &id.to_le_bytes()),
            field("topic", topic.as_bytes()),
        ],
        &data,
    )
}

fn message(conn: u32, sec: u32, data: &[u8]) -> Vec<u8> {
    let mut time = sec.to_le_bytes().to_vec();
    time.extend_from_slice(&0u32.to_le_bytes());
    record(
        &[
            field("op", &[2]),
            field("conn", &conn.to_le_bytes()),
            field("time", &time),
        ],
        data,
    )
}

/// A bag with one chunk holding the /tf and another topic's messages.
fn bag(compression: &str) -> Vec<u8> {
    let quarter = core::f64::consts::FRAC_PI_2;
    let inner = [
        connection(0, "/tf", "tf2_msgs/TFMessage"),
        connection(1, "/odom", "nav_msgs/Odometry"),
        message(1, 10, b"ignored"),
        message(
            0,
            10,
            &tf_message(&[transform(10, 0, "map", "odom", [1.0, 0.0, 0.0], quarter)]),
        ),
        message(
            0,
            10,
            &tf_message(&[
                transform(
                    10,
                    500_000_000,
                    "odom",
                    "base_footprint",
                    [2.0, 0.0, 0.0],
                    0.0,
                ),
                transform(10, 600_000_000, "base_footprint", "camera", [0.0; 3], 0.0),
            ]),
        ),
        message(
            0,
            11,
            &tf_message(&[transform(
                11,
                0,
                "odom",
                "base_footprint",
                [3.0, 1.0, 0.0],
                0.0,
            )]),
        ),
        message(
            0,
            11,
            &tf_message(&[transform(
                11,
                250_000_000,
                "map",
                "odom",
                [0.0, 0.0, 0.0],
                0.0,
            )]),
        ),
    ]
    .concat();
    let data = match compression {
        "none" => inner.clone(),
        "bz2" => {
            let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
            e.write_all(&inner).unwrap();
            e.finish().unwrap()
        }
        "lz4" => {
            let mut e = lz4_flex::frame::FrameEncoder::new(Vec::new());
            e.write_all(&inner).unwrap();
            e.finish().unwrap()
        }
        other => other.as_bytes().to_vec(),
    };
    let mut bag = b"#ROSBAG V2.0\n".to_vec();
    let mut padding = vec![b' '; 4096 - 13 - 4 - 4];
    let bag_header_fields = [
        field("op", &[3]),
        field("index_pos", &0u64.to_le_bytes()),
        field("conn_count", &2u32.to_le_bytes()),
        field("chunk_count", &1u32.to_le_bytes()),
    ];
    padding.truncate(padding.len() - bag_header_fields.concat().len());
    bag.extend(record(&bag_header_fields, &padding));
    bag.extend(record(
        &[
            field("op", &[5]),
            field("compression", compression.as_bytes()),
            field("size", &(inner.len() as u32).to_le_bytes()),
        ],
        &data,
    ));
    // Index section: connection records again, then an index record (skipped).
    bag.extend(connection(0, "/tf", "tf2_msgs/TFMessage"));
    bag.extend(record(
        &[field("op", &[4]), field("ver", &1u32.to_le_bytes())],
        &[],
    ));
    bag
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn tf_poses_from_uncompressed_bz2_and_lz4_chunks() {
    for compression in ["none", "bz2", "lz4"] {
        let bytes = bag(compression);
        let (poses, stats) =
            read_rosbag_poses_from(&bytes[..], "t.bag", TfFrames::default()).unwrap();
        assert_eq!(poses.len(), 2, "{compression}");
        // Pair 1: map→odom (1,0) rotated 90°, odom→base (2,0) ⇒ (1, 2), stamped with map→odom.
        assert!(
            close(poses[0].t_s, 10.0) && close(poses[0].x_m, 1.0) && close(poses[0].y_m, 2.0),
            "{poses:?}"
        );
        // Pair 2: odom→base first (3,1), then identity map→odom ⇒ (3, 1) at 11.0 s.
        assert_eq!(
            poses[1],
            Pose {
                t_s: 11.0,
                x_m: 3.0,
                y_m: 1.0
            }
        );
        assert_eq!(stats.transforms, 5);
        assert_eq!(stats.other_frames, 1);
        assert_eq!(stats.poses, 2);
        assert_eq!(stats.bag.chunks, 1);
        assert_eq!(stats.bag.messages, 5);
        assert_eq!(stats.bag.selected_messages, 4);
        let traj = Trajectory::new(poses).unwrap();
        assert!(close(traj.nearest(10.4).unwrap().t_s, 10.0));
        let (x, y) = traj.interpolate(10.5).unwrap();
        assert!(close(x, 2.0) && close(y, 1.5), "{x} {y}");
    }
}

#[test]
fn reads_a_bag_file_by_path() {
    let path = std::env::temp_dir().join(format!("fastslow-gt-{}.bag", std::process::id()));
    std::fs::write(&path, bag("lz4")).unwrap();
    let (poses, _) = read_rosbag_poses(&path, TfFrames::default()).unwrap();
    std::fs::remove_file(&path).unwrap();
    assert_eq!(poses.len(), 2);
}

#[test]
fn unsupported_compression_and_truncation_are_clear_errors() {
    let bytes = bag("zstd");
    let e = read_rosbag_poses_from(&bytes[..], "t.bag", TfFrames::default()).unwrap_err();
    assert!(matches!(e.kind, GroundTruthErrorKind::UnsupportedCompression(ref c) if c == "zstd"));
    assert!(e.to_string().starts_with("t.bag: byte 4"), "{e}");

    let bytes = bag("none");
    let e = read_rosbag_poses_from(&bytes[..5000], "t.bag", TfFrames::default()).unwrap_err();
    assert!(
        matches!(
            e.kind,
            GroundTruthErrorKind::Truncated {
                what: "record data",
                ..
            }
        ),
        "{e}"
    );
    let e =
        read_rosbag_poses_from(&b"#ROSBAG V1.2\n"[..], "t.bag", TfFrames::default()).unwrap_err();
    assert_eq!(
        e.to_string(),
        "t.bag: byte 0: not a ROS bag v2.0 file (first bytes \"#ROSBAG V1.2\\n\")"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]
    #[test]
    fn mutated_or_truncated_bags_never_panic(
        which in 0usize..3,
        cut in 0usize..6000,
        flips in proptest::collection::vec((0usize..6000, any::<u8>()), 0..8),
    ) {
        let mut bytes = bag(["none", "bz2", "lz4"][which]);
        for (at, value) in flips {
            let n = bytes.len();
            bytes[at % n] = value;
        }
        bytes.truncate(cut.min(bytes.len()));
        let _ = read_rosbag_poses_from(&bytes[..], "fuzz.bag", TfFrames::default());
    }
}

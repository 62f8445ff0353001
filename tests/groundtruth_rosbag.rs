//! ROS1 bag `/tf` ground truth on small synthetic bags (chunks uncompressed, bz2 and lz4), plus
//! robustness: truncated or mutated bags give errors, never panics.

mod common;

use common::rosbag::{bag_with_chunk, connection, message, tf_message, transform};
use fastslow::formats::groundtruth::{
    GroundTruthErrorKind, Pose, TfFrames, Trajectory, read_rosbag_poses, read_rosbag_poses_from,
};
use proptest::prelude::*;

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
    bag_with_chunk(compression, &inner, 2)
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

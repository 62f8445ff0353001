//! Fuzz target: the ROS1 bag reader (records, bz2/lz4 chunks, connections) and the `/tf`
//! ground-truth extraction on arbitrary bytes: poses or an error, never a panic, and chunk
//! decompression within the reader's limit.
#![no_main]

use fastslow::formats::groundtruth::rosbag::BagReader;
use fastslow::formats::groundtruth::{TfFrames, read_rosbag_poses_from};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(mut bag) = BagReader::new(data, "fuzz.bag") {
        let mut selected = 0u64;
        let _ = bag.for_each_message(
            |_| true,
            |_, _, _| {
                selected += 1;
                Ok(())
            },
        );
        assert_eq!(bag.stats().selected_messages, selected);
    }
    if let Ok((poses, _)) = read_rosbag_poses_from(data, "fuzz.bag", TfFrames::default()) {
        assert!(poses.iter().all(|p| p.t_s.is_finite()));
    }
});

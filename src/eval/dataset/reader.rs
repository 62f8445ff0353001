//! One recorded traversal → its place set, following the reference pipeline's steps 1–6
//! (vpr-pipeline.md §3) without holding the events: the AEDAT 2.0 file is streamed in batches
//! through the frame builder, and only the descriptors of frames that pass the keep rule stay in
//! memory (5,590 f64 each).
//!
//! Timing: t0 = the first DVS event; window k = [t0 + 66 ms·k, t0 + 66 ms·(k + 1)); the last
//! incomplete window is never emitted. Ground truth of a frame = the `/tf` pose nearest to its
//! window start, both on the epoch clock (event µs = creation time · 1000 + raw timestamp), i.e.
//! relative to t0 as the reference intends (its bug 1 — subtracting event i's time from GT row
//! i — is not reproduced). Positions are kept at the 3 decimals the reference stores them with.

use std::path::Path;

use crate::events::Event;
use crate::formats::aedat::{Aedat2Options, Aedat2Reader, Aedat2Stats};
use crate::formats::groundtruth::{TfFrames, TfStats, Trajectory, read_rosbag_poses};
use crate::vpr::frames::{EventFrame, FrameStats};
use crate::vpr::recognizer::{Descriptor, DescriptorMode, PlaceRecognizer};

use super::DatasetError;
use crate::eval::traversal::{PlaceRules, TraversalRun};

/// How a dataset traversal is read.
#[derive(Debug, Clone, PartialEq)]
pub struct TraversalOptions {
    /// Frames → places (parity: 66 ms, counts wrapping mod 256, occupancy, burst 3σ, 200 dropped).
    pub rules: PlaceRules,
    /// AEDAT 2.0 decoding choices.
    pub aedat: Aedat2Options,
    /// `/tf` frame names of the chain map → odom → base.
    pub tf_frames: TfFrames,
}

/// What reading one dataset traversal counted.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TraversalStats {
    /// The AEDAT reader's counters (records, DVS events, skipped kinds, wraps).
    pub aedat: Aedat2Stats,
    /// The frame builder's counters (frames, events counted, late or out-of-bounds drops).
    pub frames: FrameStats,
    /// The `/tf` pairing's counters.
    pub tf: TfStats,
    /// Ground-truth poses read.
    pub poses: usize,
    /// Camera time from the first to the last DVS event, seconds.
    pub camera_s: f64,
    /// Kept frames whose window start lies outside the ground truth's time span by more than
    /// one second (their nearest pose is stale; counted so that a clock mismatch shows).
    pub frames_outside_ground_truth: u64,
}

/// Reads the traversal recorded in `aedat` with ground truth `bag` into the frames that pass the keep rule,
/// with their descriptors and positions; [`TraversalRun::into_places`] then applies the offline
/// filters. The run's trace is empty (a dataset traversal has no bias trace) and its summary counts
/// only the events.
pub fn read_traversal(
    aedat: &Path,
    bag: &Path,
    options: &TraversalOptions,
) -> Result<(TraversalRun, TraversalStats), DatasetError> {
    let (poses, tf) = read_rosbag_poses(bag, options.tf_frames.clone())?;
    let mut stats = TraversalStats {
        tf,
        poses: poses.len(),
        ..TraversalStats::default()
    };
    let trajectory = Trajectory::new(poses)
        .filter(|t| !t.poses().is_empty())
        .ok_or_else(|| DatasetError::NoGroundTruth {
            path: bag.display().to_string(),
        })?;
    let mut reader = Aedat2Reader::open_with(aedat, options.aedat)?;
    let mut places = PlaceRecognizer::new(
        options.rules.frames,
        options.rules.occupancy,
        DescriptorMode::Seed,
    );
    let mut run = TraversalRun::default();
    let mut batch: Vec<Event> = Vec::with_capacity(16_384);
    let mut epoch_offset_us: Option<u64> = None;
    let (mut first_us, mut last_us) = (None, 0u64);
    loop {
        batch.clear();
        if reader.read_batch(&mut batch)? == 0 {
            break;
        }
        let offset = match epoch_offset_us {
            Some(o) => o,
            None => *epoch_offset_us.insert(reader.absolute_offset_us().ok_or_else(|| {
                DatasetError::NoCreationTime {
                    path: aedat.display().to_string(),
                }
            })?),
        };
        first_us.get_or_insert(batch.first().map_or(0, |e| e.t_us));
        last_us = batch.last().map_or(last_us, |e| e.t_us.max(last_us));
        places
            .push_events(&batch, |p| {
                run.frames_total += 1;
                if let Some(Descriptor::Seed(d)) = p.descriptor
                    && keep_frame(&mut run, p.frame, d, &trajectory, offset)
                {
                    stats.frames_outside_ground_truth += 1;
                }
            })
            .map_err(crate::eval::EvalError::Recognizer)?;
    }
    stats.aedat = reader.stats();
    stats.frames = places.frame_stats();
    // Windows skipped over a long gap were built (empty) by the reference too.
    run.frames_total += stats.frames.skipped_windows;
    run.summary.events = stats.aedat.dvs_events;
    stats.camera_s = first_us.map_or(0.0, |f| last_us.saturating_sub(f) as f64 * 1e-6);
    Ok((run, stats))
}

/// Stores a kept frame with the ground truth nearest its window start; returns true when that
/// start lies more than 1 s outside the ground truth's span.
fn keep_frame(
    run: &mut TraversalRun,
    frame: &EventFrame,
    descriptor: &[f64],
    trajectory: &Trajectory,
    epoch_offset_us: u64,
) -> bool {
    let t_s = (epoch_offset_us + frame.start_us) as f64 * 1e-6;
    let (x, y, outside) = match (
        trajectory.nearest(t_s),
        trajectory.poses().first(),
        trajectory.poses().last(),
    ) {
        (Some(p), Some(a), Some(b)) => (p.x_m, p.y_m, t_s < a.t_s - 1.0 || t_s > b.t_s + 1.0),
        _ => (f64::NAN, f64::NAN, true),
    };
    run.descriptors.extend_from_slice(descriptor);
    run.frame_start_us.push(frame.start_us);
    run.positions_m.push([millimetres(x), millimetres(y)]);
    run.nnz.push(frame.nonzero_counts());
    outside
}

/// `v` as the reference stores it: printed with 3 decimals and parsed back.
fn millimetres(v: f64) -> f64 {
    format!("{v:.3}").parse().unwrap_or(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn positions_keep_three_decimals() {
        assert_eq!(millimetres(12.34249), 12.342);
        assert_eq!(millimetres(-1.2496), -1.25);
        assert!(millimetres(f64::NAN).is_nan());
    }
}

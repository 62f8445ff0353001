//! `/tf` ground truth: tf2_msgs/TFMessage deserialization, the reference pipeline's pairing of
//! map → odom with odom → base_footprint (vpr-pipeline.md §3 step 2) and their composition.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use super::Pose;
use super::error::{GroundTruthErrorKind, Result};
use super::rosbag::{BagReader, BagStats, split_u32};

/// One geometry_msgs/TransformStamped.
#[derive(Debug, Clone, PartialEq)]
pub struct TransformStamped {
    /// Header stamp, s.
    pub stamp_s: f64,
    /// Parent frame (header.frame_id).
    pub frame_id: String,
    /// Child frame.
    pub child_frame_id: String,
    /// Translation x, y, z in m.
    pub translation_m: [f64; 3],
    /// Rotation quaternion x, y, z, w.
    pub rotation_xyzw: [f64; 4],
}

/// A cursor over a ROS1-serialized message (little-endian, u32-length-prefixed strings).
struct Cursor<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(
        &mut self,
        n: usize,
        what: &str,
    ) -> core::result::Result<&'a [u8], GroundTruthErrorKind> {
        let block = self
            .pos
            .checked_add(n)
            .and_then(|end| self.bytes.get(self.pos..end))
            .ok_or_else(|| {
                GroundTruthErrorKind::BadMessage(format!(
                    "{what} cut short at message byte {}",
                    self.pos
                ))
            })?;
        self.pos += n;
        Ok(block)
    }

    fn u32(&mut self, what: &str) -> core::result::Result<u32, GroundTruthErrorKind> {
        let b = self.take(4, what)?;
        Ok(split_u32(b).map_or(0, |(v, _)| v))
    }

    fn f64(&mut self, what: &str) -> core::result::Result<f64, GroundTruthErrorKind> {
        let b = self.take(8, what)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }

    fn string(&mut self, what: &str) -> core::result::Result<String, GroundTruthErrorKind> {
        let len = self.u32(what)? as usize;
        let raw = self.take(len, what)?;
        String::from_utf8(raw.to_vec())
            .map_err(|_| GroundTruthErrorKind::BadMessage(format!("{what} is not UTF-8")))
    }
}

/// The transforms of one serialized tf2_msgs/TFMessage (also tf/tfMessage, same layout).
pub fn parse_tf_message(
    bytes: &[u8],
) -> core::result::Result<Vec<TransformStamped>, GroundTruthErrorKind> {
    let mut c = Cursor { bytes, pos: 0 };
    let count = c.u32("transform count")? as usize;
    // Each TransformStamped takes at least 4+8+4+4+56 bytes: bound the allocation by the data.
    if count > bytes.len() / 76 {
        return Err(GroundTruthErrorKind::BadMessage(format!(
            "{count} transforms cannot fit in {} bytes",
            bytes.len()
        )));
    }
    let mut transforms = Vec::with_capacity(count);
    for _ in 0..count {
        let _seq = c.u32("header.seq")?;
        let sec = c.u32("header.stamp.sec")?;
        let nsec = c.u32("header.stamp.nsec")?;
        let frame_id = c.string("header.frame_id")?;
        let child_frame_id = c.string("child_frame_id")?;
        let mut translation_m = [0.0; 3];
        for v in &mut translation_m {
            *v = c.f64("translation")?;
        }
        let mut rotation_xyzw = [0.0; 4];
        for v in &mut rotation_xyzw {
            *v = c.f64("rotation")?;
        }
        transforms.push(TransformStamped {
            stamp_s: f64::from(sec) + f64::from(nsec) * 1e-9,
            frame_id,
            child_frame_id,
            translation_m,
            rotation_xyzw,
        });
    }
    if c.pos != bytes.len() {
        return Err(GroundTruthErrorKind::BadMessage(format!(
            "{} trailing bytes after the transforms",
            bytes.len() - c.pos
        )));
    }
    Ok(transforms)
}

/// Rotates `v` by the unit quaternion `q` (x, y, z, w).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [x, y, z, w] = q;
    // t = 2 (u × v); v' = v + w t + u × t
    let t = [
        2.0 * (y * v[2] - z * v[1]),
        2.0 * (z * v[0] - x * v[2]),
        2.0 * (x * v[1] - y * v[0]),
    ];
    [
        v[0] + w * t[0] + (y * t[2] - z * t[1]),
        v[1] + w * t[1] + (z * t[0] - x * t[2]),
        v[2] + w * t[2] + (x * t[1] - y * t[0]),
    ]
}

/// `q` scaled to unit length, or `None` for a zero or non-finite quaternion.
fn normalised(q: [f64; 4]) -> Option<[f64; 4]> {
    let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    (n.is_finite() && n > 0.0).then(|| q.map(|c| c / n))
}

/// Frame names of the chain map → odom → base (leading `/` ignored when matching).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TfFrames {
    /// Child frame of the map → odom transform (default `odom`).
    pub odom: String,
    /// Child frame of the odom → base transform (default `base_footprint`).
    pub base: String,
}

impl Default for TfFrames {
    fn default() -> Self {
        Self {
            odom: "odom".into(),
            base: "base_footprint".into(),
        }
    }
}

/// Counters of the `/tf` pairing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TfStats {
    /// Transforms seen.
    pub transforms: u64,
    /// Transforms of other child frames (ignored).
    pub other_frames: u64,
    /// Transforms with a zero or non-finite rotation (ignored).
    pub invalid_rotations: u64,
    /// Kept transforms replaced by a newer one of the same kind before a pair formed.
    pub superseded: u64,
    /// Poses emitted.
    pub poses: u64,
    /// Bag-level counters.
    pub bag: BagStats,
}

/// The reference pairing rule: keep the latest map → odom (child `odom`) and the latest
/// odom → base (child `base_footprint`) transform; as soon as both have been seen since the last
/// pose, emit T_map_base = T_map_odom · T_odom_base stamped with the header time of the earlier
/// received of the two, then forget both. Frames are matched on the child frame only, as the
/// reference does.
#[derive(Debug, Clone, Default)]
pub struct TfPairing {
    frames: TfFrames,
    map_odom: Option<TransformStamped>,
    odom_base: Option<TransformStamped>,
    /// True when the kept map → odom arrived before the kept odom → base.
    map_odom_first: bool,
    /// Counters.
    pub stats: TfStats,
}

impl TfPairing {
    /// A pairing for the chain named by `frames`.
    pub fn new(frames: TfFrames) -> Self {
        Self {
            frames,
            ..Self::default()
        }
    }

    /// Feeds one transform; returns a pose when it completes a pair.
    pub fn push(&mut self, tf: TransformStamped) -> Option<Pose> {
        self.stats.transforms += 1;
        let child = tf.child_frame_id.trim_start_matches('/');
        let is_odom = child == self.frames.odom.trim_start_matches('/');
        let is_base = child == self.frames.base.trim_start_matches('/');
        if !is_odom && !is_base {
            self.stats.other_frames += 1;
            return None;
        }
        let Some(rotation) = normalised(tf.rotation_xyzw) else {
            self.stats.invalid_rotations += 1;
            return None;
        };
        let tf = TransformStamped {
            rotation_xyzw: rotation,
            ..tf
        };
        let (slot, other_present) = if is_odom {
            (&mut self.map_odom, self.odom_base.is_some())
        } else {
            (&mut self.odom_base, self.map_odom.is_some())
        };
        if slot.replace(tf).is_some() {
            self.stats.superseded += 1;
        } else if !other_present {
            self.map_odom_first = is_odom;
        }
        let (map_odom, odom_base) = (self.map_odom.take()?, self.odom_base.take());
        let Some(odom_base) = odom_base else {
            self.map_odom = Some(map_odom);
            return None;
        };
        let t_s = if self.map_odom_first {
            map_odom.stamp_s
        } else {
            odom_base.stamp_s
        };
        let r = rotate(map_odom.rotation_xyzw, odom_base.translation_m);
        self.stats.poses += 1;
        Some(Pose {
            t_s,
            x_m: map_odom.translation_m[0] + r[0],
            y_m: map_odom.translation_m[1] + r[1],
        })
    }
}

/// Ground-truth poses from the `/tf` topic of the ROS1 bag at `path`.
pub fn read_rosbag_poses(path: impl AsRef<Path>, frames: TfFrames) -> Result<(Vec<Pose>, TfStats)> {
    let bag = BagReader::<File>::open(path)?;
    poses_from_bag(bag, frames)
}

/// Ground-truth poses from the `/tf` topic of a ROS1 bag stream named `source_name` in errors.
pub fn read_rosbag_poses_from(
    input: impl Read,
    source_name: &str,
    frames: TfFrames,
) -> Result<(Vec<Pose>, TfStats)> {
    poses_from_bag(BagReader::new(input, source_name)?, frames)
}

fn poses_from_bag<R: Read>(
    mut bag: BagReader<R>,
    frames: TfFrames,
) -> Result<(Vec<Pose>, TfStats)> {
    let mut pairing = TfPairing::new(frames);
    let mut poses = Vec::new();
    bag.for_each_message(
        |topic| topic == "/tf",
        |_, _, data| {
            for tf in parse_tf_message(data)? {
                poses.extend(pairing.push(tf));
            }
            Ok(())
        },
    )?;
    let mut stats = pairing.stats;
    stats.bag = bag.stats();
    Ok((poses, stats))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tf(stamp_s: f64, child: &str, t: [f64; 3], yaw: f64) -> TransformStamped {
        TransformStamped {
            stamp_s,
            frame_id: "parent".into(),
            child_frame_id: child.into(),
            translation_m: t,
            rotation_xyzw: [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()],
        }
    }

    #[test]
    fn composes_map_odom_with_odom_base() {
        let mut p = TfPairing::new(TfFrames::default());
        assert_eq!(
            p.push(tf(
                1.0,
                "odom",
                [10.0, 0.0, 0.0],
                core::f64::consts::FRAC_PI_2
            )),
            None
        );
        let pose = p
            .push(tf(1.5, "/base_footprint", [1.0, 2.0, 0.0], 0.3))
            .unwrap();
        // map → odom rotated by 90°: (1, 2) → (−2, 1); plus (10, 0).
        assert!(
            (pose.x_m - 8.0).abs() < 1e-12 && (pose.y_m - 1.0).abs() < 1e-12,
            "{pose:?}"
        );
        assert_eq!(pose.t_s, 1.0);
        assert_eq!(p.stats.poses, 1);
    }

    #[test]
    fn keeps_latest_and_stamps_with_the_earlier_of_the_pair() {
        let mut p = TfPairing::new(TfFrames::default());
        assert_eq!(
            p.push(tf(1.0, "base_footprint", [1.0, 0.0, 0.0], 0.0)),
            None
        );
        assert_eq!(
            p.push(tf(2.0, "base_footprint", [2.0, 0.0, 0.0], 0.0)),
            None
        );
        assert_eq!(p.push(tf(2.5, "camera", [0.0; 3], 0.0)), None);
        let pose = p.push(tf(3.0, "odom", [0.0, 5.0, 0.0], 0.0)).unwrap();
        assert_eq!((pose.t_s, pose.x_m, pose.y_m), (2.0, 2.0, 5.0));
        // Both were cleared: one more transform alone emits nothing.
        assert_eq!(p.push(tf(4.0, "odom", [0.0; 3], 0.0)), None);
        assert_eq!((p.stats.superseded, p.stats.other_frames), (1, 1));
        let mut bad = tf(5.0, "odom", [0.0; 3], 0.0);
        bad.rotation_xyzw = [0.0; 4];
        assert_eq!(p.push(bad), None);
        assert_eq!(p.stats.invalid_rotations, 1);
    }

    #[test]
    fn tf_message_bounds_are_checked() {
        assert!(parse_tf_message(&[]).is_err());
        assert!(parse_tf_message(&u32::MAX.to_le_bytes()).is_err());
        assert_eq!(parse_tf_message(&0u32.to_le_bytes()).unwrap(), vec![]);
    }
}

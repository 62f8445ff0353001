//! Ground-truth robot positions for place recognition: read from a ROS1 bag's `/tf`
//! (map → odom → base_footprint, the QCR-Fast-and-Slow layout) or from a `t,x,y` CSV file, and
//! looked up by time (nearest row, as the reference pipeline does, or linear interpolation).

mod csv;
mod error;
pub mod rosbag;
pub mod tf;

pub use csv::{MAX_CSV_LINE_BYTES, read_csv, read_csv_from};
pub use error::{GroundTruthError, GroundTruthErrorKind, Location, Result};
pub use tf::{TfFrames, TfPairing, TfStats, read_rosbag_poses, read_rosbag_poses_from};

/// One ground-truth position of the robot's base in the map frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Time, s (ROS header stamp, or the CSV's `t` column).
    pub t_s: f64,
    /// Position along the map's x axis, m.
    pub x_m: f64,
    /// Position along the map's y axis, m.
    pub y_m: f64,
}

/// Poses sorted by time, for lookups.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trajectory {
    poses: Vec<Pose>,
    reordered: bool,
}

impl Trajectory {
    /// A trajectory from `poses` in any order: sorted stably by time (rows with equal times
    /// keep their order, so "first on ties" keeps its meaning). `None` if a time is not finite.
    pub fn new(mut poses: Vec<Pose>) -> Option<Self> {
        if poses.iter().any(|p| !p.t_s.is_finite()) {
            return None;
        }
        let sorted = poses.windows(2).all(|w| w[0].t_s <= w[1].t_s);
        if !sorted {
            poses.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        }
        Some(Self {
            poses,
            reordered: !sorted,
        })
    }

    /// The poses, oldest first.
    pub fn poses(&self) -> &[Pose] {
        &self.poses
    }

    /// True when the input was not in time order and had to be sorted.
    pub fn was_reordered(&self) -> bool {
        self.reordered
    }

    /// The pose whose time is closest to `t_s` (the earliest one on ties), `None` when empty.
    pub fn nearest(&self, t_s: f64) -> Option<&Pose> {
        let after = self.poses.partition_point(|p| p.t_s < t_s);
        let best = match (after.checked_sub(1), self.poses.get(after)) {
            (Some(before), Some(next)) => {
                let before_pose = self.poses.get(before)?;
                if (t_s - before_pose.t_s) <= (next.t_s - t_s) {
                    before_pose.t_s
                } else {
                    next.t_s
                }
            }
            (Some(before), None) => self.poses.get(before)?.t_s,
            (None, Some(next)) => next.t_s,
            (None, None) => return None,
        };
        // First row with the winning time.
        self.poses.get(self.poses.partition_point(|p| p.t_s < best))
    }

    /// Position (x, y) in m at `t_s`, linearly interpolated between the two poses around it;
    /// `None` outside the trajectory's time span.
    pub fn interpolate(&self, t_s: f64) -> Option<(f64, f64)> {
        let first = self.poses.first()?;
        let last = self.poses.last()?;
        if !(first.t_s..=last.t_s).contains(&t_s) {
            return None;
        }
        let after = self.poses.partition_point(|p| p.t_s <= t_s);
        let (Some(a), Some(b)) = (
            self.poses.get(after.saturating_sub(1)),
            self.poses.get(after),
        ) else {
            return Some((last.x_m, last.y_m));
        };
        let span = b.t_s - a.t_s;
        if span <= 0.0 {
            return Some((a.x_m, a.y_m));
        }
        let f = (t_s - a.t_s) / span;
        Some((a.x_m + f * (b.x_m - a.x_m), a.y_m + f * (b.y_m - a.y_m)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(t_s: f64, x_m: f64, y_m: f64) -> Pose {
        Pose { t_s, x_m, y_m }
    }

    #[test]
    fn nearest_prefers_earliest_on_ties() {
        let t = Trajectory::new(vec![
            pose(0.0, 0.0, 0.0),
            pose(1.0, 1.0, 0.0),
            pose(1.0, 9.0, 0.0),
            pose(2.0, 2.0, 0.0),
        ])
        .unwrap();
        assert_eq!(t.nearest(-5.0).unwrap().x_m, 0.0);
        assert_eq!(t.nearest(0.5).unwrap().x_m, 0.0); // tie between 0 and 1 → earlier
        assert_eq!(t.nearest(0.6).unwrap().x_m, 1.0);
        assert_eq!(t.nearest(1.2).unwrap().x_m, 1.0); // first of the equal-time rows
        assert_eq!(t.nearest(1.9).unwrap().x_m, 2.0);
        assert_eq!(t.nearest(9.0).unwrap().x_m, 2.0);
        assert!(Trajectory::default().nearest(0.0).is_none());
    }

    #[test]
    fn interpolates_inside_span_only() {
        let t = Trajectory::new(vec![pose(2.0, 2.0, 4.0), pose(0.0, 0.0, 0.0)]).unwrap();
        assert!(t.was_reordered());
        assert_eq!(t.interpolate(0.5), Some((0.5, 1.0)));
        assert_eq!(t.interpolate(2.0), Some((2.0, 4.0)));
        assert_eq!(t.interpolate(0.0), Some((0.0, 0.0)));
        assert_eq!(t.interpolate(2.1), None);
        assert_eq!(t.interpolate(-0.1), None);
        assert!(Trajectory::new(vec![pose(f64::NAN, 0.0, 0.0)]).is_none());
    }
}

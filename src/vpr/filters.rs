//! Frame filters: the reference's occupancy keep rule, burst rejection (offline and online), a
//! learned hot-pixel filter, and stationary-frame rejection (offline and online).

use crate::events::PIXELS;
use crate::vpr::frames::EventFrame;

/// The reference's keep rule: for both polarities, `min_percent < 100 · nnz / 89,960 <
/// max_percent` (strict), nnz = pixels with a non-zero count (after any wrap).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OccupancyRule {
    /// Lower bound, percent of the 89,960 pixels (reference: 1).
    pub min_percent: f64,
    /// Upper bound, percent (reference pipeline: 100; the script default is 90).
    pub max_percent: f64,
}

impl Default for OccupancyRule {
    fn default() -> Self {
        Self {
            min_percent: 1.0,
            max_percent: 100.0,
        }
    }
}

impl OccupancyRule {
    /// True when a polarity with `nnz` active pixels passes.
    pub fn accepts_nnz(&self, nnz: usize) -> bool {
        let percent = 100.0 * nnz as f64 / PIXELS as f64;
        self.min_percent < percent && percent < self.max_percent
    }

    /// True when both polarities of `frame` pass.
    pub fn keeps(&self, frame: &EventFrame) -> bool {
        let (off, on) = frame.nonzero_counts();
        self.accepts_nnz(off) && self.accepts_nnz(on)
    }
}

/// Mean and population standard deviation of `values` (0, 0 when empty).
fn mean_std(values: &[usize]) -> (f64, f64) {
    if values.is_empty() {
        return (0.0, 0.0);
    }
    let n = values.len() as f64;
    let mean = values.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = values
        .iter()
        .map(|&v| (v as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    (mean, var.sqrt())
}

/// The reference's offline burst filter over one traversal: frame i is kept iff
/// `nnz_off[i] < μ_off + k·σ_off` **and** `nnz_on[i] < μ_on + k·σ_on` (population σ, k = 3 in
/// the reference). Both slices give per-frame active-pixel counts; the shorter length wins.
pub fn burst_keep_mask(nnz_off: &[usize], nnz_on: &[usize], k_sigma: f64) -> Vec<bool> {
    let n = nnz_off.len().min(nnz_on.len());
    let (off, on) = (&nnz_off[..n], &nnz_on[..n]);
    let (m0, s0) = mean_std(off);
    let (m2, s2) = mean_std(on);
    off.iter()
        .zip(on)
        .map(|(&a, &b)| (a as f64) < m0 + k_sigma * s0 && (b as f64) < m2 + k_sigma * s2)
        .collect()
}

/// Running mean and variance (Welford).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Running {
    n: u64,
    mean: f64,
    m2: f64,
}

impl Running {
    fn push(&mut self, x: f64) {
        self.n += 1;
        let d = x - self.mean;
        self.mean += d / self.n as f64;
        self.m2 += d * (x - self.mean);
    }
    fn limit(&self, k: f64) -> f64 {
        let std = if self.n == 0 {
            0.0
        } else {
            (self.m2 / self.n as f64).sqrt()
        };
        self.mean + k * std
    }
}

/// Online burst rejection: a frame is rejected when either polarity's active-pixel count is at
/// or above the running mean + k·σ of all frames seen before it; every frame (kept or not)
/// then updates the statistics, as in the offline rule. The first `warmup_frames` are kept.
#[derive(Debug, Clone, PartialEq)]
pub struct RunningBurstFilter {
    k_sigma: f64,
    warmup_frames: u64,
    off: Running,
    on: Running,
    rejected: u64,
}

impl RunningBurstFilter {
    /// A filter with threshold `k_sigma` standard deviations (reference: 3).
    pub fn new(k_sigma: f64, warmup_frames: u64) -> Self {
        Self {
            k_sigma,
            warmup_frames,
            off: Running::default(),
            on: Running::default(),
            rejected: 0,
        }
    }

    /// Judges a frame from its (OFF, ON) active-pixel counts; true = keep.
    pub fn keep_nnz(&mut self, nnz_off: usize, nnz_on: usize) -> bool {
        let (a, b) = (nnz_off as f64, nnz_on as f64);
        let keep = self.off.n < self.warmup_frames
            || (a < self.off.limit(self.k_sigma) && b < self.on.limit(self.k_sigma));
        self.off.push(a);
        self.on.push(b);
        self.rejected += u64::from(!keep);
        keep
    }

    /// Judges `frame`; true = keep.
    pub fn keep(&mut self, frame: &EventFrame) -> bool {
        let (off, on) = frame.nonzero_counts();
        self.keep_nnz(off, on)
    }

    /// Frames rejected so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }
}

/// Settings of [`HotPixelFilter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HotPixelConfig {
    /// Smoothing of the per-pixel rate: rate ← rate + α·(count − rate) per frame.
    pub alpha: f32,
    /// A pixel is hot when its smoothed rate exceeds the mean over pixels + k·σ ...
    pub k_sigma: f32,
    /// ... and at least this many events per frame.
    pub min_events_per_frame: f32,
    /// Frames observed before any pixel is marked hot.
    pub warmup_frames: u64,
    /// The hot set is recomputed every this many frames.
    pub update_every_frames: u64,
}

impl Default for HotPixelConfig {
    fn default() -> Self {
        Self {
            alpha: 0.05,
            k_sigma: 6.0,
            min_events_per_frame: 0.5,
            warmup_frames: 30,
            update_every_frames: 10,
        }
    }
}

/// Hot-pixel filter learned online: per-pixel event rates (events per frame, exponentially
/// smoothed over both polarities) whose value is an outlier against the whole array are masked.
/// Memory is allocated once; [`HotPixelFilter::observe`] and [`HotPixelFilter::apply`] do not
/// allocate.
#[derive(Debug, Clone)]
pub struct HotPixelFilter {
    config: HotPixelConfig,
    rate: Vec<f32>,
    hot: Vec<bool>,
    hot_pixels: usize,
    frames: u64,
    removed_events: u64,
}

impl HotPixelFilter {
    /// A filter with no pixel marked yet.
    pub fn new(config: HotPixelConfig) -> Self {
        Self {
            config,
            rate: vec![0.0; PIXELS],
            hot: vec![false; PIXELS],
            hot_pixels: 0,
            frames: 0,
            removed_events: 0,
        }
    }

    /// Learns from one (unfiltered) frame.
    pub fn observe(&mut self, frame: &EventFrame) {
        let a = self.config.alpha;
        for ((r, &off), &on) in self.rate.iter_mut().zip(frame.off()).zip(frame.on()) {
            *r += a * (f32::from(off) + f32::from(on) - *r);
        }
        self.frames += 1;
        if self.frames >= self.config.warmup_frames
            && self
                .frames
                .is_multiple_of(self.config.update_every_frames.max(1))
        {
            self.update_mask();
        }
    }

    fn update_mask(&mut self) {
        let n = self.rate.len() as f64;
        let mean = self.rate.iter().map(|&r| f64::from(r)).sum::<f64>() / n;
        let var = self
            .rate
            .iter()
            .map(|&r| (f64::from(r) - mean).powi(2))
            .sum::<f64>()
            / n;
        let limit = (mean + f64::from(self.config.k_sigma) * var.sqrt())
            .max(f64::from(self.config.min_events_per_frame));
        self.hot_pixels = 0;
        for (h, &r) in self.hot.iter_mut().zip(&self.rate) {
            *h = f64::from(r) > limit;
            self.hot_pixels += usize::from(*h);
        }
    }

    /// Zeroes the hot pixels of `frame`; returns the events removed (also accumulated).
    pub fn apply(&mut self, frame: &mut EventFrame) -> u64 {
        if self.hot_pixels == 0 {
            return 0;
        }
        let mut removed = 0u64;
        let (off, on) = frame.planes_mut();
        for ((&h, o), n) in self.hot.iter().zip(off.iter_mut()).zip(on.iter_mut()) {
            if h {
                removed += u64::from(*o) + u64::from(*n);
                (*o, *n) = (0, 0);
            }
        }
        frame.events = frame.events.saturating_sub(removed);
        self.removed_events += removed;
        removed
    }

    /// True when pixel `index` (y · 346 + x) is currently masked.
    pub fn is_hot(&self, index: usize) -> bool {
        self.hot.get(index).copied().unwrap_or(false)
    }

    /// Pixels currently masked.
    pub fn hot_pixels(&self) -> usize {
        self.hot_pixels
    }

    /// Events removed so far.
    pub fn removed_events(&self) -> u64 {
        self.removed_events
    }
}

/// The reference's offline stationary filter: frame i is kept iff frame i + 1's position
/// differs from its own; the last frame is always dropped. Positions are compared at the
/// reference's resolution (values printed with 3 decimals, i.e. millimetres).
pub fn stationary_keep_mask(positions_m: &[[f64; 2]]) -> Vec<bool> {
    let key = |p: &[f64; 2]| (format!("{:.3}", p[0]), format!("{:.3}", p[1]));
    let mut keep: Vec<bool> = positions_m
        .windows(2)
        .map(|w| key(&w[0]) != key(&w[1]))
        .collect();
    if !positions_m.is_empty() {
        keep.push(false);
    }
    keep
}

/// Online stationary rejection from odometry: a frame is kept when the robot moves at least
/// `min_speed_m_per_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionGate {
    /// Slowest speed still counted as moving, m/s.
    pub min_speed_m_per_s: f64,
}

impl MotionGate {
    /// True when the velocity (`vx`, `vy`) in m/s counts as moving.
    pub fn is_moving(&self, vx_m_per_s: f64, vy_m_per_s: f64) -> bool {
        vx_m_per_s.hypot(vy_m_per_s) >= self.min_speed_m_per_s
    }

    /// True when moving from `from` to `to` (metres) in `dt_s` seconds is fast enough; a
    /// non-positive `dt_s` counts as moving only if the position changed.
    pub fn is_moving_between(&self, from: [f64; 2], to: [f64; 2], dt_s: f64) -> bool {
        let d = (to[0] - from[0]).hypot(to[1] - from[1]);
        if dt_s <= 0.0 {
            return d > 0.0;
        }
        d / dt_s >= self.min_speed_m_per_s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::{Event, Polarity};
    use crate::vpr::frames::{CountMode, reference_frames};

    #[test]
    fn occupancy_rule_is_strict_at_one_percent() {
        let rule = OccupancyRule::default();
        // 100 · 899 / 89,960 = 0.9993 %, 900 ⇒ 1.0004 %.
        assert!(!rule.accepts_nnz(899));
        assert!(rule.accepts_nnz(900));
        assert!(rule.accepts_nnz(PIXELS - 1));
        assert!(!rule.accepts_nnz(PIXELS));
        let events: Vec<Event> = (0..1000u16)
            .flat_map(|i| {
                [
                    Event::new(0, i % 346, i / 346, Polarity::On),
                    Event::new(0, i % 346, i / 346, Polarity::Off),
                ]
            })
            .collect();
        let (frames, _) = reference_frames(&events, 66_000, CountMode::Wrap);
        assert!(rule.keeps(&frames[0]));
        let (frames, _) = reference_frames(&events[..1798], 66_000, CountMode::Wrap);
        assert!(!rule.keeps(&frames[0]), "899 pixels per polarity");
    }

    #[test]
    fn burst_mask_hand_computed() {
        // OFF: 10 × 10 and one 100: μ = 18.18, σ = 25.87, limit 95.8 ⇒ the 100 is a burst.
        let mut off = vec![10usize; 10];
        off.push(100);
        let on: Vec<usize> = (0..11).map(|i| 5 + i % 2).collect();
        let keep = burst_keep_mask(&off, &on, 3.0);
        assert_eq!(keep.iter().filter(|&&k| !k).count(), 1);
        assert!(!keep[10]);
        // Constant ON: σ = 0, x < μ is false ⇒ every frame rejected (the reference's strict rule).
        assert!(burst_keep_mask(&[1, 1], &[1, 1], 3.0).iter().all(|&k| !k));
    }

    #[test]
    fn running_burst_filter_rejects_spike_after_warmup() {
        let mut f = RunningBurstFilter::new(3.0, 5);
        for i in 0..50 {
            assert!(
                f.keep_nnz(1000 + (i % 7) * 10, 800 + (i % 5) * 10),
                "frame {i}"
            );
        }
        assert!(!f.keep_nnz(5000, 800));
        assert!(f.keep_nnz(1020, 810));
        assert_eq!(f.rejected(), 1);
    }

    #[test]
    fn hot_pixel_filter_finds_constant_firing_pixels_only() {
        let mut filter = HotPixelFilter::new(HotPixelConfig::default());
        let hot = [5 * 346 + 9, 100 * 346 + 300, 259 * 346 + 345];
        let mut s = 7u64;
        for k in 0..60u64 {
            let mut events = Vec::new();
            for _ in 0..3000 {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let i = (s % PIXELS as u64) as usize;
                events.push(Event::new(
                    k,
                    (i % 346) as u16,
                    (i / 346) as u16,
                    Polarity::from_bit(s as u8 >> 7),
                ));
            }
            for &i in &hot {
                for _ in 0..4 {
                    events.push(Event::new(
                        k,
                        (i % 346) as u16,
                        (i / 346) as u16,
                        Polarity::On,
                    ));
                }
            }
            let (mut frames, _) = reference_frames(&events, 66_000, CountMode::Saturate);
            filter.observe(&frames[0]);
            if k == 59 {
                let before = frames[0].events;
                let removed = filter.apply(&mut frames[0]);
                assert!(removed >= 12);
                assert_eq!(frames[0].events, before - removed);
                assert!(hot.iter().all(|&i| frames[0].on()[i] == 0));
            }
        }
        assert_eq!(filter.hot_pixels(), 3);
        assert!(hot.iter().all(|&i| filter.is_hot(i)));
    }

    #[test]
    fn stationary_mask_drops_repeats_and_last() {
        let p = [
            [0.0, 0.0],
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0004, 0.0],
            [2.0, 0.0],
        ];
        assert_eq!(
            stationary_keep_mask(&p),
            vec![false, true, false, true, false]
        );
        assert!(stationary_keep_mask(&[]).is_empty());
    }

    #[test]
    fn motion_gate() {
        let g = MotionGate {
            min_speed_m_per_s: 0.05,
        };
        assert!(g.is_moving(0.03, 0.04));
        assert!(!g.is_moving(0.01, 0.0));
        assert!(g.is_moving_between([0.0, 0.0], [0.0, 0.01], 0.066));
        assert!(!g.is_moving_between([0.0, 0.0], [0.0, 0.001], 0.066));
        assert!(!g.is_moving_between([1.0, 1.0], [1.0, 1.0], 0.0));
    }
}

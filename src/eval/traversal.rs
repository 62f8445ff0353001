//! One simulated traversal in closed loop, turned into the paper's place set.
//!
//! The simulator runs as fast as it can under a controller ([`ClosedLoop`]); the same pass cuts
//! the events into 66 ms frames, applies the reference's keep rule (step 3) and computes the
//! seed-mode descriptor of every kept frame. [`TraversalRun::into_places`] then applies the
//! offline filters that need the whole traversal — stationary frames (step 4), burst frames
//! (step 5) and the leading frames the reference drops (step 6.6) — in the reference's order.

use std::sync::Arc;

use crate::control::{ClosedLoop, Controller, LoopRecord, LoopSummary};
use crate::davis346::bias::{BiasAddress, BiasSet, CurrentModel};
use crate::sim::world::World;
use crate::sim::{SimConfig, Simulator};
use crate::vpr::SEED_DESCRIPTOR_LEN;
use crate::vpr::filters::{OccupancyRule, burst_keep_mask, stationary_keep_mask};
use crate::vpr::frames::{EventFrame, FrameConfig};
use crate::vpr::recognizer::{Descriptor, DescriptorMode, PlaceRecognizer};

use super::EvalError;

/// The biases the loop reports in its trace (Fig. 2 of the paper).
pub const TRACED_BIASES: [BiasAddress; 5] = [
    BiasAddress::RefrBp,
    BiasAddress::PrBp,
    BiasAddress::PrSFBp,
    BiasAddress::OnBn,
    BiasAddress::OffBn,
];

/// One 300 ms point of the bias/rate trace.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    /// Camera time at the window's end, seconds.
    pub t_s: f64,
    /// Event rate in the window, events/s.
    pub rate_hz: f64,
    /// Currents of [`TRACED_BIASES`] on the device at the window's end, amperes (jAER's model).
    pub currents_a: [f64; 5],
    /// Fine codes of [`TRACED_BIASES`] (0..=255).
    pub fine: [u8; 5],
    /// The controller's band, events/s.
    pub band_hz: Option<(f64, f64)>,
}

impl TracePoint {
    /// The point of one 300 ms loop record.
    pub fn from_record(r: &LoopRecord) -> Self {
        let mut currents_a = [0.0; 5];
        let mut fine = [0; 5];
        for (i, &b) in TRACED_BIASES.iter().enumerate() {
            currents_a[i] = r
                .biases
                .current_amperes(b, CurrentModel::Jaer)
                .unwrap_or(f64::NAN);
            fine[i] = r.biases.coarse_fine(b).map_or(0, |cf| cf.fine);
        }
        Self {
            t_s: r.t_us as f64 * 1e-6,
            rate_hz: r.rate_hz,
            currents_a,
            fine,
            band_hz: r.band_hz,
        }
    }
}

/// How a traversal's events become places.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaceRules {
    /// Frame settings (66 ms windows by default).
    pub frames: FrameConfig,
    /// The reference's occupancy keep rule.
    pub occupancy: OccupancyRule,
    /// Burst rejection at mean + k σ of the active-pixel counts (reference: 3); `None` = off.
    pub burst_k_sigma: Option<f64>,
    /// Leading descriptors dropped after filtering (reference: 200).
    pub drop_leading: usize,
}

impl Default for PlaceRules {
    fn default() -> Self {
        Self {
            frames: FrameConfig::default(),
            occupancy: OccupancyRule::default(),
            burst_k_sigma: Some(3.0),
            drop_leading: crate::vpr::REFERENCE_DROPPED_LEADING_DESCRIPTORS,
        }
    }
}

/// The raw outcome of one traversal: every frame that passed the keep rule, with its
/// descriptor, plus the loop's trace.
#[derive(Debug, Clone, Default)]
pub struct TraversalRun {
    /// Seed-mode descriptors of the kept frames, row-major, 5,590 f64 each.
    pub descriptors: Vec<f64>,
    /// Window start of each kept frame, µs.
    pub frame_start_us: Vec<u64>,
    /// Ground-truth position (along, across) at each kept frame's window start, metres.
    pub positions_m: Vec<[f64; 2]>,
    /// Active pixels (OFF, ON) of each kept frame.
    pub nnz: Vec<(usize, usize)>,
    /// Frames built in total (kept or not).
    pub frames_total: u64,
    /// The loop's 300 ms trace.
    pub trace: Vec<TracePoint>,
    /// The loop's totals.
    pub summary: LoopSummary,
}

/// A traversal's places after every offline filter: what the matcher sees.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Places {
    /// Descriptors, row-major, 5,590 f64 each.
    pub descriptors: Vec<f64>,
    /// Ground-truth position of each place, metres.
    pub positions_m: Vec<[f64; 2]>,
    /// Window start of each place, µs.
    pub frame_start_us: Vec<u64>,
}

impl Places {
    /// Number of places.
    pub fn len(&self) -> usize {
        self.positions_m.len()
    }

    /// True when no frame survived the filters.
    pub fn is_empty(&self) -> bool {
        self.positions_m.is_empty()
    }
}

/// Frames removed by each offline filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FilterCounts {
    /// Frames built.
    pub frames: u64,
    /// Rejected by the occupancy rule.
    pub occupancy: u64,
    /// Rejected as stationary.
    pub stationary: u64,
    /// Rejected as bursts.
    pub burst: u64,
    /// Dropped as leading frames.
    pub leading: u64,
    /// Places left.
    pub places: u64,
}

impl TraversalRun {
    /// Applies the stationary, burst and leading-frame filters (reference steps 4, 5, 6.6).
    pub fn into_places(self, rules: &PlaceRules) -> (Places, FilterCounts) {
        let mut counts = FilterCounts {
            frames: self.frames_total,
            occupancy: self.frames_total - self.positions_m.len() as u64,
            ..FilterCounts::default()
        };
        let moving = stationary_keep_mask(&self.positions_m);
        let after_stationary: Vec<usize> = (0..moving.len()).filter(|&i| moving[i]).collect();
        counts.stationary = (self.positions_m.len() - after_stationary.len()) as u64;
        let keep_burst = match rules.burst_k_sigma {
            Some(k) => {
                let off: Vec<usize> = after_stationary.iter().map(|&i| self.nnz[i].0).collect();
                let on: Vec<usize> = after_stationary.iter().map(|&i| self.nnz[i].1).collect();
                burst_keep_mask(&off, &on, k)
            }
            None => vec![true; after_stationary.len()],
        };
        let after_burst: Vec<usize> = after_stationary
            .iter()
            .zip(&keep_burst)
            .filter_map(|(&i, &k)| k.then_some(i))
            .collect();
        counts.burst = (after_stationary.len() - after_burst.len()) as u64;
        let skip = rules.drop_leading.min(after_burst.len());
        counts.leading = skip as u64;
        let chosen = &after_burst[skip..];
        counts.places = chosen.len() as u64;
        let mut places = Places {
            descriptors: Vec::with_capacity(chosen.len() * SEED_DESCRIPTOR_LEN),
            positions_m: Vec::with_capacity(chosen.len()),
            frame_start_us: Vec::with_capacity(chosen.len()),
        };
        for &i in chosen {
            let d = &self.descriptors[i * SEED_DESCRIPTOR_LEN..(i + 1) * SEED_DESCRIPTOR_LEN];
            places.descriptors.extend_from_slice(d);
            places.positions_m.push(self.positions_m[i]);
            places.frame_start_us.push(self.frame_start_us[i]);
        }
        (places, counts)
    }
}

/// Runs one traversal of `world` under `controller`, the device starting from `config.biases`.
pub fn run_traversal(
    config: SimConfig,
    world: &Arc<World>,
    controller: Box<dyn Controller + Send>,
    rules: &PlaceRules,
    chunk_us: u64,
) -> Result<TraversalRun, EvalError> {
    let device: BiasSet = config.biases;
    let sim = Simulator::with_world(config, world.clone()).map_err(EvalError::Sim)?;
    let end_us = sim.route_end_us();
    let trajectory = sim.trajectory().clone();
    let lateral_m = sim.position_m(0).1;
    let mut lp = ClosedLoop::new(sim, controller, device).with_step_us(chunk_us);
    let mut places = PlaceRecognizer::new(rules.frames, rules.occupancy, DescriptorMode::Seed);
    let mut run = TraversalRun::default();
    let mut failure = None;
    let mut trace = Vec::new();
    lp.run_for_with_events(
        end_us,
        |r| trace.push(TracePoint::from_record(r)),
        |events| {
            let pushed = places.push_events(events, |p| {
                run.frames_total += 1;
                if let Some(Descriptor::Seed(d)) = p.descriptor {
                    keep_frame(&mut run, p.frame, d, &trajectory, lateral_m);
                }
            });
            if let Err(e) = pushed {
                failure.get_or_insert(e);
            }
        },
    );
    if let Some(e) = failure.take() {
        return Err(EvalError::Recognizer(e));
    }
    run.trace = trace;
    run.summary = lp.summary();
    Ok(run)
}

fn keep_frame(
    run: &mut TraversalRun,
    frame: &EventFrame,
    descriptor: &[f64],
    trajectory: &crate::sim::traversal::Trajectory,
    lateral_m: f64,
) {
    // Ground truth at the window start (reference step 3), at the reference's millimetre
    // resolution so that the stationary filter sees a stopped robot as stopped.
    let along = (trajectory.position_m(frame.start_us) * 1000.0).round() / 1000.0;
    let across = (lateral_m * 1000.0).round() / 1000.0;
    run.descriptors.extend_from_slice(descriptor);
    run.frame_start_us.push(frame.start_us);
    run.positions_m.push([along, across]);
    run.nnz.push(frame.nonzero_counts());
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A run of `n` kept frames, frame i at position `pos(i)` with `nnz(i)` active pixels and
    /// a descriptor filled with i.
    fn run(n: usize, pos: impl Fn(usize) -> f64, nnz: impl Fn(usize) -> usize) -> TraversalRun {
        TraversalRun {
            descriptors: (0..n)
                .flat_map(|i| std::iter::repeat_n(i as f64, SEED_DESCRIPTOR_LEN))
                .collect(),
            frame_start_us: (0..n as u64).map(|i| i * 66_000).collect(),
            positions_m: (0..n).map(|i| [pos(i), 0.0]).collect(),
            nnz: (0..n).map(|i| (nnz(i), nnz(i))).collect(),
            frames_total: n as u64 + 7,
            trace: Vec::new(),
            summary: LoopSummary::default(),
        }
    }

    #[test]
    fn filters_apply_in_the_reference_order() {
        // Frames 10..15 stand still (each has the same position as the next, except 15);
        // frame 30 is a burst; the last frame is always dropped by the stationary rule.
        let pos = |i: usize| {
            if (10..=15).contains(&i) {
                10.0
            } else {
                i as f64
            }
        };
        let nnz = |i: usize| {
            if i == 30 {
                60_000
            } else {
                5_000 + (i % 3) * 10
            }
        };
        let rules = PlaceRules {
            drop_leading: 4,
            ..PlaceRules::default()
        };
        let (places, counts) = run(40, pos, nnz).into_places(&rules);
        assert_eq!(counts.frames, 47);
        assert_eq!(counts.occupancy, 7);
        assert_eq!(counts.stationary, 5 + 1);
        assert_eq!(counts.burst, 1);
        assert_eq!(counts.leading, 4);
        assert_eq!(places.len(), 40 - 6 - 1 - 4);
        assert_eq!(counts.places, places.len() as u64);
        // Places keep their own descriptors and positions, in order.
        let firsts: Vec<f64> = places
            .descriptors
            .chunks_exact(SEED_DESCRIPTOR_LEN)
            .map(|d| d[0])
            .collect();
        assert_eq!(&firsts[..8], &[4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 15.0, 16.0]);
        assert!(!firsts.contains(&30.0) && !firsts.contains(&39.0));
        assert_eq!(places.positions_m[6], [10.0, 0.0]);
    }

    #[test]
    fn everything_filtered_leaves_no_places() {
        let rules = PlaceRules {
            drop_leading: 1000,
            ..PlaceRules::default()
        };
        let (places, counts) = run(20, |i| i as f64, |i| 5000 + i).into_places(&rules);
        assert!(places.is_empty());
        assert_eq!(counts.leading, 19);
    }
}

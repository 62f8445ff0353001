//! The pixel array: structure-of-arrays state of all 346 × 260 pixels and its exact integration.
//!
//! Each pixel is a first-order low-pass of its log photocurrent (the photoreceptor), a memorised
//! level (the differencing amplifier's reset value) and ON/OFF comparators. Between two step
//! boundaries the input is a straight line in time, for which the low-pass has the closed form
//!
//! `lp(t) = L0 + ṡ·t − τ·ṡ + (lp0 − L0 + τ·ṡ)·e^(−t/τ)`,
//!
//! so the update is exact for any step; the cutoff τ = 1/(2π·f3dB) is taken at the step's mean
//! intensity, and a step whose input changes by more than [`SUBSTEP_LOG_CHANGE`] ln units is cut
//! into sub-steps, because f3dB follows the photocurrent and must not change much within one.
//! The vector pass (8 pixels per `f32x8`) finds pixels that cross a threshold or leave their
//! refractory period; only those run the scalar path, which locates each crossing on the exact
//! trajectory (regula falsi) and applies the refractory period: after an event the pixel is held
//! in reset for T_refr, and on release memorises whatever the photoreceptor then says (changes
//! during the refractory period are lost, as on the chip).
//!
//! The module is split along that flow: this file holds the state and its constructors,
//! `pass.rs` the per-step vector pass, `events.rs` the scalar crossing and refractory path, and
//! `cutoff.rs` the photoreceptor cutoff (τ/h, e^(−h/τ)) and its table.

mod cutoff;
mod events;
#[cfg(target_arch = "x86_64")]
mod events_avx512;
mod pass;
#[cfg(test)]
mod tests;

pub use cutoff::fast_exp;

use cutoff::CutoffTable;
use events::DeferredLane;

use super::lanes::{Lanes, load};
use super::physics::reset_residual;
use super::rng::{hash3, normal_from_bits};
use crate::events::PIXELS;
use crate::simd::{Dispatch, Isa};

/// Input change (ln units) above which a step is split into sub-steps.
pub const SUBSTEP_LOG_CHANGE: f32 = 0.25;
/// Change of a pixel's mean log intensity (ln units) since its cutoff was last computed below
/// which the cached cutoff is kept: 0.01 ln units moves the photocurrent-limited input pole
/// (∝ I) by 1 %, far less than the cutoff's own spread across pixels.
pub const CUTOFF_LOG_TOLERANCE: f32 = 0.01;
/// Most sub-steps per step.
pub const MAX_SUBSTEPS: usize = 16;
/// Most events one pixel may emit in one (sub-)step; further crossings are counted as capped.
pub const MAX_EVENTS_PER_PIXEL_STEP: usize = 256;

const LANES: usize = 8;
const _: () = assert!(PIXELS.is_multiple_of(LANES));

/// Per-pixel state, one entry per *slot*: pixels stored in the order the scene sampler reads
/// them (see [`super::scene::SceneSampler::slot_pixels`]); slot q holds pixel `cells[q].pixel`.
///
/// The vector pass streams the whole array every step, so its arrays hold only what it needs
/// (input, photoreceptor output, the two comparator levels, the cached cutoff); everything the
/// scalar event path needs besides sits in one [`PixelCell`] per slot (32 bytes, half a cache
/// line), so a pixel that fires costs one miss instead of one per field; the scalar work of a
/// step runs after its vector pass, prefetching those cells ahead. Refractory pixels are flagged per group
/// of 8, so the pass reads the remaining refractory times only where some pixel is refractory.
#[derive(Debug, Clone)]
pub struct PixelState {
    /// Photoreceptor output: low-passed log photocurrent, ln(I / 1 fA).
    pub lp: Vec<f32>,
    /// Input log photocurrent at the last step boundary, ln(I / 1 fA).
    pub input: Vec<f32>,
    /// ON comparator level: memorised level + ON threshold, ln units (meaningful while free).
    pub on_level: Vec<f32>,
    /// OFF comparator level: memorised level − OFF threshold, ln units (meaningful while free).
    pub off_level: Vec<f32>,
    /// Refractory time left after the last step boundary, µs (0 = free).
    pub refr_rem_us: Vec<f32>,
    /// Per group of 8 slots: bit `lane` set while that slot is refractory (`refr_rem_us > 0`).
    pub refractory_lanes: Vec<u8>,
    /// Fixed-pattern coupling of bias-change transients.
    pub coupling: Vec<f32>,
    /// Cached τ/h of the photoreceptor for the standard step.
    pub beta: Vec<f32>,
    /// Cached e^(−h/τ) for the standard step.
    pub alpha: Vec<f32>,
    /// Mean log intensity the cached cutoff was computed at, ln(I / 1 fA).
    pub cutoff_log: Vec<f32>,
    /// The standard step's cutoff as a function of log intensity.
    cutoff_table: CutoffTable,
    /// What the scalar paths (events, noise) need of each slot.
    pub cells: Vec<PixelCell>,
    /// Fixed-pattern ON threshold offset, ln units.
    pub mismatch_on: Vec<f32>,
    /// Fixed-pattern OFF threshold offset, ln units.
    pub mismatch_off: Vec<f32>,
    /// Fixed-pattern factor on the refractory period.
    pub refr_factor: Vec<f32>,
    /// Lanes of the current step waiting for the scalar path (empty between steps).
    deferred: Vec<DeferredLane>,
    /// The instruction set of the vector pass and the deferred lanes' path, resolved when the
    /// state is built (see [`PixelState::set_isa`]).
    dispatch: Dispatch,
}

/// The per-slot values only the scalar paths read, together in one cache line.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(32))]
pub struct PixelCell {
    /// Memorised level of the differencing amplifier, ln(I / 1 fA); while refractory, the
    /// signed part of the last event's step still on the capacitor.
    pub reference: f32,
    /// ON threshold (nominal + mismatch), ln units.
    pub theta_on: f32,
    /// OFF threshold magnitude, ln units.
    pub theta_off: f32,
    /// Refractory period (nominal × mismatch), µs.
    pub refractory_us: f32,
    /// Fraction of an event's step left after the reset ([`reset_residual`]).
    pub residual: f32,
    /// Pixel index `y · 346 + x`.
    pub pixel: u32,
    /// Time of the last event, µs (−∞ before the first).
    pub last_event_us: f64,
}

/// Streams of the sensor seed for fixed-pattern values.
pub mod fixed_pattern {
    /// ON threshold offsets.
    pub const THETA_ON: u64 = 11;
    /// OFF threshold offsets.
    pub const THETA_OFF: u64 = 12;
    /// Refractory factors.
    pub const REFRACTORY: u64 = 13;
    /// Transient couplings.
    pub const COUPLING: u64 = 14;
    /// Leak-rate factors.
    pub const LEAK: u64 = 15;
    /// Hot pixels.
    pub const HOT: u64 = 16;
}

/// A standard normal fixed-pattern value of pixel `p`.
pub fn pattern_normal(seed: u64, stream: u64, p: usize) -> f64 {
    normal_from_bits(
        hash3(seed, stream, 2 * p as u64),
        hash3(seed, stream, 2 * p as u64 + 1),
    )
}

/// Scalars of one (sub-)step shared by all pixels.
#[derive(Debug, Clone, Copy)]
pub struct StepParams {
    /// Start of the (sub-)step, µs.
    pub t0_us: f64,
    /// Length, µs.
    pub h_us: f64,
    /// τ/h of the bias-limited poles in series: (1/f_sf + 1/f_pr) / (2π·h).
    pub beta_bias: f32,
    /// τ/h of the photocurrent-limited input pole at 1 fA: multiply by e^(−L) (that pole's
    /// bandwidth grows in proportion to I).
    pub beta_photo: f32,
    /// Bias-change transient amplitude at the step start, ln units.
    pub kick0: f32,
    /// Transient settling time constant, µs.
    pub kick_tau_us: f64,
    /// e^(−h/τ_kick): the transient's decay over this (sub-)step.
    pub kick_decay: f32,
    /// The cutoff (τ/h and e^(−h/τ)) of a group is checked against its intensity every this many
    /// steps (1 = every step) and recomputed if the intensity moved by more than
    /// [`CUTOFF_LOG_TOLERANCE`]; it changes slowly because it follows the photocurrent.
    pub cutoff_refresh_period: u32,
    /// Which groups refresh their cutoff this step: those with index ≡ phase (mod period).
    pub cutoff_refresh_phase: u32,
    /// Recompute every group's cutoff this step (after a bias change).
    pub cutoff_refresh_all: bool,
}

/// Where the pixel pass gets the new input of each group of 8 slots.
pub trait GroupInput {
    /// Log photocurrent ln(I / 1 fA) at the step end of the 8 slots from `o` (a multiple of 8),
    /// as lanes made with `t`.
    fn group<V: Lanes>(&mut self, t: V::Token, o: usize) -> V;
}

/// Input read from a slice in slot order (length [`PIXELS`]).
#[derive(Debug, Clone, Copy)]
pub struct SliceInput<'a>(pub &'a [f32]);

impl GroupInput for SliceInput<'_> {
    #[inline(always)]
    fn group<V: Lanes>(&mut self, t: V::Token, o: usize) -> V {
        load(t, self.0, o)
    }
}

/// Counters of the integrator.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntegratorCounts {
    /// Signal events emitted.
    pub events: u64,
    /// Threshold crossings not emitted because a pixel hit [`MAX_EVENTS_PER_PIXEL_STEP`].
    pub capped: u64,
    /// Groups of 8 pixels that needed sub-steps.
    pub substepped_groups: u64,
}

impl PixelState {
    /// State for a sensor with fixed pattern from `sensor_seed`, slot q holding pixel
    /// `slot_pixel[q]` at rest at log intensity `initial[q]`, its memorised level spread
    /// uniformly inside its thresholds by `spread(pixel) ∈ [0, 1)` (a sensor that has been
    /// running). Fixed-pattern values belong to pixels, not slots.
    pub fn new(
        sensor_seed: u64,
        initial: &[f32],
        slot_pixel: &[u32],
        spread: impl Fn(usize) -> f32,
    ) -> Self {
        let n = PIXELS;
        let px = |q: usize| slot_pixel.get(q).copied().unwrap_or(q as u32) as usize;
        let normal = |stream: u64, q: usize| pattern_normal(sensor_seed, stream, px(q));
        let mut lp = initial.to_vec();
        lp.resize(n, 0.0);
        let mut s = Self {
            input: lp.clone(),
            lp,
            on_level: vec![0.0; n],
            off_level: vec![0.0; n],
            refr_rem_us: vec![0.0; n],
            refractory_lanes: vec![0; n / LANES],
            coupling: (0..n)
                .map(|q| {
                    (1.0 + super::physics::TRANSIENT_COUPLING_SPREAD
                        * normal(fixed_pattern::COUPLING, q)) as f32
                })
                .collect(),
            beta: vec![1.0; n],
            alpha: vec![0.0; n],
            cutoff_log: vec![f32::INFINITY; n],
            cutoff_table: CutoffTable::default(),
            cells: (0..n)
                .map(|q| PixelCell {
                    reference: 0.0,
                    theta_on: 0.0,
                    theta_off: 0.0,
                    refractory_us: 0.0,
                    residual: 0.0,
                    pixel: px(q) as u32,
                    last_event_us: f64::NEG_INFINITY,
                })
                .collect(),
            mismatch_on: (0..n)
                .map(|q| {
                    (super::physics::THETA_MISMATCH_SIGMA * normal(fixed_pattern::THETA_ON, q))
                        as f32
                })
                .collect(),
            mismatch_off: (0..n)
                .map(|q| {
                    (super::physics::THETA_MISMATCH_SIGMA * normal(fixed_pattern::THETA_OFF, q))
                        as f32
                })
                .collect(),
            refr_factor: (0..n)
                .map(|q| {
                    (super::physics::REFRACTORY_MISMATCH_SIGMA
                        * normal(fixed_pattern::REFRACTORY, q))
                    .exp() as f32
                })
                .collect(),
            deferred: Vec::with_capacity(1 << 12),
            dispatch: Dispatch::detect(),
        };
        s.set_refractory(0.0, 0.0);
        s.set_thresholds(0.2, 0.2);
        for q in 0..n {
            let u = spread(px(q));
            let c = s.cells[q];
            let d = -c.theta_off + u * (c.theta_on + c.theta_off);
            s.set_reference(q, s.lp[q] - 0.9 * d, 0.0);
        }
        s
    }

    /// The instruction set the per-step pass runs ([`Isa::detect`] unless set).
    pub fn isa(&self) -> Isa {
        self.dispatch.isa()
    }

    /// Runs the per-step pass on `isa` from now on (where the CPU lacks it, the code
    /// [`Dispatch::new`] falls back to). Every instruction set gives the same events and state,
    /// bit for bit; this is for testing and benchmarking them. The vector pass has AVX2 and
    /// portable versions ([`Isa::Scalar`] runs the portable one); the deferred lanes' path has an
    /// AVX-512 version and a scalar one.
    pub fn set_isa(&mut self, isa: Isa) {
        self.dispatch = Dispatch::new(isa);
    }

    /// Sets slot `q`'s memorised level (`reference`) and remaining refractory time
    /// (`refr_rem_us`, µs; while it is positive, `reference` is the residual of the last event),
    /// keeping the comparator levels and the group's refractory flags consistent.
    #[inline]
    pub fn set_reference(&mut self, q: usize, reference: f32, refr_rem_us: f32) {
        let c = &mut self.cells[q];
        c.reference = reference;
        self.on_level[q] = reference + c.theta_on;
        self.off_level[q] = reference - c.theta_off;
        self.refr_rem_us[q] = refr_rem_us;
        // Branch-free: whether a pixel ends its step refractory is not predictable.
        let lane = q % LANES;
        let flags = &mut self.refractory_lanes[q / LANES];
        *flags = (*flags & !(1u8 << lane)) | (u8::from(refr_rem_us > 0.0) << lane);
    }

    /// Applies nominal thresholds (ln units) plus each pixel's mismatch.
    pub fn set_thresholds(&mut self, theta_on: f64, theta_off: f64) {
        let min = super::physics::THETA_MIN as f32;
        for q in 0..self.cells.len() {
            let c = &mut self.cells[q];
            c.theta_on = (theta_on as f32 + self.mismatch_on[q]).max(min);
            c.theta_off = (theta_off as f32 + self.mismatch_off[q]).max(min);
            self.on_level[q] = c.reference + c.theta_on;
            self.off_level[q] = c.reference - c.theta_off;
        }
    }

    /// Applies a nominal refractory period (µs) and reset settling time (µs) to every pixel.
    pub fn set_refractory(&mut self, refractory_us: f64, settle_us: f64) {
        for (c, &f) in self.cells.iter_mut().zip(&self.refr_factor) {
            let t = refractory_us * f as f64;
            c.refractory_us = t as f32;
            c.residual = reset_residual(t, settle_us) as f32;
        }
    }

    /// Smallest ON and OFF thresholds in the array, ln units.
    pub fn min_thresholds(&self) -> (f32, f32) {
        self.cells
            .iter()
            .fold((f32::INFINITY, f32::INFINITY), |(on, off), c| {
                (on.min(c.theta_on), off.min(c.theta_off))
            })
    }
}

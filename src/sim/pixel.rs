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

use wide::f32x8;

use super::exp::exp;
#[cfg(target_arch = "x86_64")]
use super::lanes::Avx2F32x8;
use super::lanes::{ALL_LANES, Lanes, PassKernel, load, store};
use super::physics::reset_residual;
use super::rng::{hash3, normal_from_bits};
use crate::events::{Event, PIXELS, Polarity, WIDTH};

/// Input change (ln units) above which a step is split into sub-steps.
pub const SUBSTEP_LOG_CHANGE: f32 = 0.25;
/// Change of a pixel's mean log intensity (ln units) since its cutoff was last computed below
/// which the cached cutoff is kept: 0.01 ln units moves the photoreceptor loop's bandwidth
/// (∝ √I) by 0.5 %, far less than the cutoff's own spread across pixels.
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
}

/// A lane the vector pass found crossing or leaving its refractory period: what its scalar path
/// needs, so it can run after the pass (a group's scalar path only touches that group's slots,
/// and the pass never reads them again in the same step, so deferring changes nothing).
#[derive(Debug, Clone, Copy)]
struct DeferredLane {
    q: u32,
    lp0: f32,
    l0: f32,
    l1: f32,
    beta: f32,
    alpha: f32,
    rem_us: f32,
}

/// How many deferred lanes ahead the scalar path prefetches their cells.
const PREFETCH_AHEAD: usize = 8;

/// Asks the cache for `value` ahead of use (no effect where there is no prefetch instruction).
#[inline(always)]
fn prefetch<T>(value: &T) {
    #[cfg(target_arch = "x86_64")]
    {
        use core::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        // SAFETY: a prefetch is a hint; it never faults or changes memory, and the address
        // comes from a reference.
        unsafe { _mm_prefetch::<_MM_HINT_T0>((value as *const T).cast::<i8>()) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = value;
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
    /// τ/h of the source-follower pole: 1 / (2π·h·f_sf).
    pub beta_bias: f32,
    /// τ/h of the photoreceptor loop at 1 fA: multiply by e^(−L/2) (the loop bandwidth grows as
    /// √I).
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
    /// Log photocurrent ln(I / 1 fA) at the step end of the 8 slots from `o` (a multiple of 8).
    fn group<V: Lanes>(&mut self, o: usize) -> V;
}

/// Input read from a slice in slot order (length [`PIXELS`]).
#[derive(Debug, Clone, Copy)]
pub struct SliceInput<'a>(pub &'a [f32]);

impl GroupInput for SliceInput<'_> {
    #[inline(always)]
    fn group<V: Lanes>(&mut self, o: usize) -> V {
        load(self.0, o)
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
        let bit = 1u8 << (q % LANES);
        let flags = &mut self.refractory_lanes[q / LANES];
        if refr_rem_us > 0.0 {
            *flags |= bit;
        } else {
            *flags &= !bit;
        }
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

    /// Advances every pixel from `p.t0_us` by `p.h_us`, the input going linearly from
    /// `self.input` to the new input `input` gives for each group of 8 slots; signal events are
    /// appended to `out` (unsorted). `kernel` picks the vector pass (all kernels give the same
    /// bits; see [`super::lanes`]).
    pub fn step<S: GroupInput>(
        &mut self,
        p: &StepParams,
        kernel: PassKernel,
        input: &mut S,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        // A new table (new biases), or none yet: every cached cutoff is recomputed, so no pixel
        // keeps a cutoff of other biases even if the caller did not ask for a refresh.
        let rebuilt = self.cutoff_table.prepare(p);
        let forced;
        let p = if rebuilt && !p.cutoff_refresh_all {
            forced = StepParams {
                cutoff_refresh_all: true,
                ..*p
            };
            &forced
        } else {
            p
        };
        match kernel {
            #[cfg(target_arch = "x86_64")]
            PassKernel::Avx2 if kernel.is_native() => {
                // SAFETY: `is_native` checked that the CPU has AVX2.
                unsafe { self.pass_avx2(p, input, out, counts) }
            }
            _ => self.pass::<f32x8, S>(p, input, out, counts),
        }
        self.run_deferred(p, out, counts);
    }

    /// [`PixelState::pass`] compiled for AVX2.
    ///
    /// # Safety
    /// The CPU must have AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn pass_avx2<S: GroupInput>(
        &mut self,
        p: &StepParams,
        input: &mut S,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        self.pass::<Avx2F32x8, S>(p, input, out, counts);
    }

    /// The vector pass over all groups: new input, cutoff refresh, closed-form update and
    /// comparators; lanes that need the scalar path are deferred (sub-stepped groups run theirs
    /// at once).
    #[inline(always)]
    fn pass<V: Lanes, S: GroupInput>(
        &mut self,
        p: &StepParams,
        input: &mut S,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let groups = PIXELS / LANES;
        let period = p.cutoff_refresh_period.max(1);
        let mut phase = 0u32;
        let sub_limit = V::splat(SUBSTEP_LOG_CHANGE);
        for g in 0..groups {
            let o = g * LANES;
            let l1: V = input.group(o);
            let l0: V = load(&self.input, o);
            let dl = l1 - l0;
            store(&mut self.input, o, l1);
            let refresh = p.cutoff_refresh_all || phase == p.cutoff_refresh_phase;
            phase = if phase + 1 == period { 0 } else { phase + 1 };
            if dl.abs().gt(sub_limit) != 0 {
                self.substeps(o, p, l0.to_array(), dl.to_array(), out, counts);
                continue;
            }
            let (beta, alpha) = if refresh && self.cutoff_moved(o, p, l0, l1) {
                let (b, a) = self.cutoff_table.cutoff(p, l0, l1);
                store(&mut self.beta, o, b);
                store(&mut self.alpha, o, a);
                (b, a)
            } else {
                (load(&self.beta, o), load(&self.alpha, o))
            };
            self.group_step(o, p, l0, l1, beta, alpha, true, out, counts);
        }
    }

    /// The scalar path of every lane the vector pass deferred, in slot order, prefetching the
    /// cells [`PREFETCH_AHEAD`] lanes ahead.
    fn run_deferred(
        &mut self,
        p: &StepParams,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let deferred = core::mem::take(&mut self.deferred);
        for (i, d) in deferred.iter().enumerate() {
            if let Some(cell) = deferred
                .get(i + PREFETCH_AHEAD)
                .and_then(|a| self.cells.get(a.q as usize))
            {
                prefetch(cell);
            }
            let q = d.q as usize;
            let traj = Trajectory::of_lane(p, d.lp0, d.l0, d.l1, d.beta, d.alpha, self.coupling[q]);
            self.lane_events(q, p, &traj, d.rem_us as f64, out, counts);
        }
        self.deferred = deferred;
        self.deferred.clear();
    }

    /// Whether the group at `o` needs its cutoff recomputed for a step from `l0` to `l1`: after
    /// a bias change (`p.cutoff_refresh_all`), or when some lane's mean intensity moved more than
    /// [`CUTOFF_LOG_TOLERANCE`] from the intensity its cached cutoff was computed at (which it
    /// then records). Skipping the rest saves two exponentials and a division per group.
    #[inline(always)]
    fn cutoff_moved<V: Lanes>(&mut self, o: usize, p: &StepParams, l0: V, l1: V) -> bool {
        let lm = (l0 + l1) * V::splat(0.5);
        let moved = p.cutoff_refresh_all
            || (lm - load::<V>(&self.cutoff_log, o))
                .abs()
                .gt(V::splat(CUTOFF_LOG_TOLERANCE))
                != 0;
        if moved {
            store(&mut self.cutoff_log, o, lm);
        }
        moved
    }

    /// A group whose input changes by more than [`SUBSTEP_LOG_CHANGE`]: the step cut into
    /// sub-steps, each with its own cutoff (the cutoff follows the photocurrent).
    #[inline(never)]
    fn substeps(
        &mut self,
        o: usize,
        p: &StepParams,
        l0: [f32; LANES],
        dl: [f32; LANES],
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let (l0, dl) = (f32x8::new(l0), f32x8::new(dl));
        let max_change = dl.abs().to_array().into_iter().fold(0.0f32, f32::max);
        counts.substepped_groups += 1;
        let n = ((max_change / SUBSTEP_LOG_CHANGE).ceil() as usize).clamp(1, MAX_SUBSTEPS);
        let h = p.h_us / n as f64;
        let decay = (-h / p.kick_tau_us).exp() as f32;
        let mut sub = StepParams {
            h_us: h,
            beta_bias: p.beta_bias * n as f32,
            beta_photo: p.beta_photo * n as f32,
            kick_decay: decay,
            ..*p
        };
        for k in 0..n {
            let a = l0 + dl * f32x8::splat(k as f32 / n as f32);
            let b = l0 + dl * f32x8::splat((k + 1) as f32 / n as f32);
            sub.t0_us = p.t0_us + k as f64 * h;
            let (beta, alpha) = cutoff(&sub, a, b);
            self.group_step(o, &sub, a, b, beta, alpha, false, out, counts);
            sub.kick0 *= decay;
        }
    }

    /// One (sub-)step of the 8 pixels at `o`, input from `l0` to `l1`, with cutoff `beta` = τ/h
    /// and `alpha` = e^(−h/τ); `defer` queues the scalar path for after the pass (sub-steps
    /// cannot: the next sub-step needs its result).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn group_step<V: Lanes>(
        &mut self,
        o: usize,
        p: &StepParams,
        l0: V,
        l1: V,
        beta: V,
        alpha: V,
        defer: bool,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let lp0: V = load(&self.lp, o);
        let bdl = beta * (l1 - l0);
        let lp1 = l1 - bdl + (lp0 - l0 + bdl) * alpha;
        store(&mut self.lp, o, lp1);
        let on_level: V = load(&self.on_level, o);
        let off_level: V = load(&self.off_level, o);
        let mut bits = if p.kick0 != 0.0 {
            // A decaying kick is largest at the step start: test both ends.
            let c: V = load(&self.coupling, o);
            let y0 = lp0 + c * V::splat(p.kick0);
            let y1 = lp1 + c * V::splat(p.kick0 * p.kick_decay);
            y0.ge(on_level) | y0.le(off_level) | y1.ge(on_level) | y1.le(off_level)
        } else {
            lp1.ge(on_level) | lp1.le(off_level)
        };
        let g = o / LANES;
        let refractory = self.refractory_lanes[g];
        if refractory != 0 {
            // Refractory lanes ignore their comparators; those whose period ends in this step
            // take the scalar path (release, then possibly new crossings).
            let rem: V = load(&self.refr_rem_us, o);
            let rem1 = rem - V::splat(p.h_us as f32);
            let zero = V::splat(0.0);
            store(&mut self.refr_rem_us, o, rem1.max(zero));
            let release = rem1.le(zero) & refractory as u32;
            let still = refractory as u32 & !release;
            bits = (bits & !(refractory as u32)) | release;
            self.refractory_lanes[g] = still as u8;
            if bits != 0 {
                let v = [lp0, l0, l1, beta, alpha].map(V::to_array);
                self.lanes_events(o, p, bits, v, rem.to_array(), defer, out, counts);
            }
        } else if bits != 0 {
            let v = [lp0, l0, l1, beta, alpha].map(V::to_array);
            self.lanes_events(o, p, bits, v, [0.0; LANES], defer, out, counts);
        }
    }

    /// The scalar path of the lanes in `bits` of the group at `o` (queued if `defer`); `v` = the
    /// group's lp0, l0, l1, β and α, `rem` its refractory times at the step start.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn lanes_events(
        &mut self,
        o: usize,
        p: &StepParams,
        bits: u32,
        v: [[f32; LANES]; 5],
        rem: [f32; LANES],
        defer: bool,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let [lp0, l0, l1, beta, alpha] = v;
        for lane in 0..LANES {
            if bits & (1 << lane) == 0 {
                continue;
            }
            let d = DeferredLane {
                q: (o + lane) as u32,
                lp0: lp0[lane],
                l0: l0[lane],
                l1: l1[lane],
                beta: beta[lane],
                alpha: alpha[lane],
                rem_us: rem[lane],
            };
            if defer {
                self.deferred.push(d);
            } else {
                let q = o + lane;
                let traj =
                    Trajectory::of_lane(p, d.lp0, d.l0, d.l1, d.beta, d.alpha, self.coupling[q]);
                self.lane_events(q, p, &traj, d.rem_us as f64, out, counts);
            }
        }
    }

    /// The scalar path of one pixel: release from refractory, threshold crossings on the exact
    /// trajectory, refractory after each event.
    fn lane_events(
        &mut self,
        px: usize,
        p: &StepParams,
        traj: &Trajectory,
        rem_us: f64,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let cell = self.cells[px];
        let theta_on = cell.theta_on as f64;
        let theta_off = cell.theta_off as f64;
        let refractory = cell.refractory_us as f64;
        // Fraction of the last step left on the differencing capacitor after the reset.
        let residual = cell.residual as f64;
        let mut u = 0.0;
        let mut reference = cell.reference as f64;
        // y(0) in closed form.
        let mut y_u = traj.l0 - traj.beta * traj.dl + traj.a0 + traj.kick;
        if rem_us > 0.0 {
            // While refractory, `reference` holds the signed residual of the last event.
            u = (rem_us / p.h_us).min(1.0);
            y_u = traj.y(u);
            reference = y_u - reference;
        }
        let y_end = traj.y_end();
        let mut emitted = 0;
        let mut rem_after = 0.0;
        let mut last_event_us = cell.last_event_us;
        let (x, y) = (
            (cell.pixel % WIDTH as u32) as u16,
            (cell.pixel / WIDTH as u32) as u16,
        );
        loop {
            // The signal may already be past a threshold at u (a kick, a lowered threshold).
            let hi = y_end.max(y_u);
            let lo = y_end.min(y_u);
            let (level, polarity) = if hi - reference >= theta_on {
                (reference + theta_on, Polarity::On)
            } else if reference - lo >= theta_off {
                (reference - theta_off, Polarity::Off)
            } else {
                break;
            };
            if emitted == MAX_EVENTS_PER_PIXEL_STEP {
                counts.capped += 1;
                reference = y_end;
                break;
            }
            let uc = traj.crossing(u, y_u, y_end, level, polarity == Polarity::On);
            let t_us = p.t0_us + uc * p.h_us;
            out.push(Event::new(t_us as u64, x, y, polarity));
            emitted += 1;
            counts.events += 1;
            last_event_us = t_us;
            let release = uc + refractory / p.h_us;
            let left = residual
                * if polarity == Polarity::On {
                    theta_on
                } else {
                    -theta_off
                };
            if release >= 1.0 {
                rem_after = (release - 1.0) * p.h_us;
                reference = left;
                break;
            }
            u = release;
            y_u = traj.y(u);
            reference = y_u - left;
        }
        self.cells[px].last_event_us = last_event_us;
        self.set_reference(px, reference as f32, rem_after as f32);
    }
}

/// The exact photoreceptor trajectory of one pixel within one (sub-)step, u ∈ [0, 1] the
/// fraction of the step: y(u) = L0 + ΔL·u − β·ΔL + a0·e^(−u/β) + kick·e^(−u·h/τ_kick).
struct Trajectory {
    l0: f64,
    dl: f64,
    beta: f64,
    /// 1/β.
    inv_beta: f64,
    a0: f64,
    kick: f64,
    kick_rate: f64,
    /// e^(−1/β).
    alpha: f64,
    /// e^(−h/τ_kick).
    kick_decay: f64,
    /// Step length, µs.
    h_us: f64,
}

/// A Newton correction (µs) below which a crossing time is final.
const NEWTON_DONE_US: f64 = 0.1;

impl Trajectory {
    /// The trajectory of a lane with output `lp0` at the step start, input from `l0` to `l1`,
    /// cutoff `beta` = τ/h and `alpha` = e^(−1/β), transient coupling `coupling`.
    #[inline]
    fn of_lane(
        p: &StepParams,
        lp0: f32,
        l0: f32,
        l1: f32,
        beta: f32,
        alpha: f32,
        coupling: f32,
    ) -> Self {
        let dl = (l1 - l0) as f64;
        Self {
            l0: l0 as f64,
            dl,
            beta: beta as f64,
            inv_beta: 1.0 / beta as f64,
            a0: (lp0 - l0) as f64 + beta as f64 * dl,
            kick: if p.kick0 != 0.0 {
                coupling as f64 * p.kick0 as f64
            } else {
                0.0
            },
            kick_rate: p.h_us / p.kick_tau_us,
            alpha: alpha as f64,
            kick_decay: p.kick_decay as f64,
            h_us: p.h_us,
        }
    }

    #[inline]
    fn y(&self, u: f64) -> f64 {
        let x = u * self.inv_beta;
        // e^(−x) below 1e-13 changes nothing a threshold can see.
        let decay = if x > 30.0 { 0.0 } else { exp(-x) };
        let mut v = self.l0 + self.dl * u - self.beta * self.dl + self.a0 * decay;
        if self.kick != 0.0 {
            v += self.kick * exp(-u * self.kick_rate);
        }
        v
    }

    /// y(1), from the step's precomputed decays.
    #[inline]
    fn y_end(&self) -> f64 {
        self.l0 + self.dl - self.beta * self.dl + self.a0 * self.alpha + self.kick * self.kick_decay
    }

    /// y(u) and dy/du together (one exponential).
    #[inline]
    fn y_and_slope(&self, u: f64) -> (f64, f64) {
        let x = u * self.inv_beta;
        let decay = if x > 30.0 { 0.0 } else { exp(-x) };
        let mut v = self.l0 + self.dl * u - self.beta * self.dl + self.a0 * decay;
        let mut d = self.dl - self.a0 * self.inv_beta * decay;
        if self.kick != 0.0 {
            let k = self.kick * exp(-u * self.kick_rate);
            v += k;
            d -= k * self.kick_rate;
        }
        (v, d)
    }

    /// First u in [`lo`, 1] where y crosses `level`, given y(lo) = `y_lo` and y(1) = `y_hi` on
    /// either side of it: the secant as first guess, then Newton steps on the exact trajectory
    /// until the signal is within 1e-6 ln units of the level (the trajectory is smooth and nearly
    /// linear over a step, so one step usually does). Returns `lo` when y(lo) is already past the
    /// level (a threshold that moved onto the signal, e.g. after a bias change).
    fn crossing(&self, lo: f64, y_lo: f64, y_hi: f64, level: f64, up: bool) -> f64 {
        let sign = if up { 1.0 } else { -1.0 };
        let (fa, fb) = (sign * (y_lo - level), sign * (y_hi - level));
        if fa >= 0.0 {
            return lo;
        }
        let mut u = (lo + (1.0 - lo) * (-fa) / (fb - fa)).clamp(lo, 1.0);
        for _ in 0..3 {
            let (v, d) = self.y_and_slope(u);
            let f = v - level;
            if f.abs() < 1e-6 || d == 0.0 {
                break;
            }
            let newton = f / d;
            let next = u - newton;
            if !next.is_finite() {
                break;
            }
            u = next.clamp(lo, 1.0);
            // Newton converges quadratically: after a correction of under NEWTON_DONE_US the
            // error left is orders of magnitude below the 1 µs timestamp resolution.
            if newton.abs() * self.h_us < NEWTON_DONE_US {
                break;
            }
        }
        u.clamp(lo, 1.0 - 1e-9)
    }
}

/// τ/h and e^(−h/τ) of 8 pixels whose input goes from `l0` to `l1`: the source-follower pole in
/// series with the photoreceptor loop at the mean photocurrent (1/f3dB = 1/f_sf + 1/√(K·I·f_pr),
/// see [`super::physics::cutoff_hz`]).
#[inline]
fn cutoff(p: &StepParams, l0: f32x8, l1: f32x8) -> (f32x8, f32x8) {
    cutoff_at(p, (l0 + l1) * f32x8::splat(0.5))
}

/// [`cutoff`] at mean log intensity `lm`.
#[inline]
fn cutoff_at(p: &StepParams, lm: f32x8) -> (f32x8, f32x8) {
    let beta =
        f32x8::splat(p.beta_bias) + f32x8::splat(p.beta_photo) * fast_exp(lm * f32x8::splat(-0.5));
    (beta, fast_exp(-(f32x8::ONE / beta)))
}

/// The cutoff of the standard step (τ/h and e^(−h/τ), see [`cutoff`]) tabulated against log
/// intensity and interpolated linearly: a refresh costs a few loads from a table that stays in
/// L1 instead of two exponentials and a division per group. Nodes are exact (f64); with
/// [`CutoffTable::PER_LN`] nodes per ln unit the interpolation error is below 1e-5 relative,
/// the accuracy of [`fast_exp`]. Rebuilt when the step's bias-dependent constants change.
#[derive(Debug, Clone, Default)]
struct CutoffTable {
    /// (β_bias, β_photo) the table was built for.
    key: (f32, f32),
    /// Per node: β, β(next) − β, α, α(next) − α.
    nodes: Vec<[f32; 4]>,
}

impl CutoffTable {
    /// Nodes per ln unit of intensity.
    const PER_LN: f32 = 64.0;
    /// Lowest tabulated log intensity, ln(I / 1 fA) (below the dark current of any light gain).
    const LOG_MIN: f32 = -2.0;
    /// Highest tabulated log intensity (a lamp at the largest light gain allowed).
    const LOG_MAX: f32 = 20.0;

    /// Makes the table match `p`; true if it had to be (re)built.
    fn prepare(&mut self, p: &StepParams) -> bool {
        let key = (p.beta_bias, p.beta_photo);
        if key == self.key && !self.nodes.is_empty() {
            return false;
        }
        self.key = key;
        let n = ((Self::LOG_MAX - Self::LOG_MIN) * Self::PER_LN) as usize + 2;
        let at = |i: usize| {
            let l = Self::LOG_MIN as f64 + i as f64 / Self::PER_LN as f64;
            let beta = p.beta_bias as f64 + p.beta_photo as f64 * (-0.5 * l).exp();
            (beta, (-1.0 / beta).exp())
        };
        self.nodes.clear();
        for i in 0..n {
            let ((b0, a0), (b1, a1)) = (at(i), at(i + 1));
            self.nodes
                .push([b0 as f32, (b1 - b0) as f32, a0 as f32, (a1 - a0) as f32]);
        }
        true
    }

    /// τ/h and e^(−h/τ) of 8 pixels whose input goes from `l0` to `l1` (computed directly where a
    /// lane falls outside the table).
    #[inline(always)]
    fn cutoff<V: Lanes>(&self, p: &StepParams, l0: V, l1: V) -> (V, V) {
        self.cutoff_at(p, (l0 + l1) * V::splat(0.5))
    }

    /// [`CutoffTable::cutoff`] at mean log intensity `lm`.
    #[inline(always)]
    fn cutoff_at<V: Lanes>(&self, p: &StepParams, lm: V) -> (V, V) {
        let x = (lm - V::splat(Self::LOG_MIN)) * V::splat(Self::PER_LN);
        let last = self.nodes.len().saturating_sub(1) as f32;
        let inside = x.ge(V::splat(0.0)) & x.lt(V::splat(last));
        if inside != ALL_LANES {
            let (b, a) = cutoff_at(p, f32x8::new(lm.to_array()));
            return (V::load(&b.to_array()), V::load(&a.to_array()));
        }
        let i = x.trunc_int();
        let f = x - V::int_to_float(i);
        if V::HAS_GATHER {
            // Node k's four values start at 4k of the flattened table.
            let flat = self.nodes.as_flattened();
            let k4 = V::int_add(i, i);
            let k4 = V::int_add(k4, k4);
            let at = |field: i32| V::gather(flat, V::int_add(k4, V::int_splat(field)));
            let beta = at(1).mul_add(f, at(0));
            let alpha = at(3).mul_add(f, at(2));
            return (beta, alpha);
        }
        let (mut b, mut db, mut a, mut da) =
            ([0f32; LANES], [0f32; LANES], [0f32; LANES], [0f32; LANES]);
        for (lane, &k) in V::int_to_array(i).iter().enumerate() {
            let [nb, ndb, na, nda] = self.nodes.get(k as usize).copied().unwrap_or_default();
            (b[lane], db[lane], a[lane], da[lane]) = (nb, ndb, na, nda);
        }
        let beta = V::load(&db).mul_add(f, V::load(&b));
        let alpha = V::load(&da).mul_add(f, V::load(&a));
        (beta, alpha)
    }
}

/// e^x for 8 lanes, relative error < 1e-5 for x in [−87, 88] (0 below): round-to-nearest
/// range reduction to 2^f with |f| ≤ 1/2 and the degree-5 Taylor polynomial of 2^f. About a
/// third of the cost of `f32x8::exp`, whose special-value handling the simulator does not need.
#[inline]
pub fn fast_exp(x: f32x8) -> f32x8 {
    let t =
        x.clamp(f32x8::splat(-87.0), f32x8::splat(88.0)) * f32x8::splat(core::f32::consts::LOG2_E);
    let n = t.round_int();
    let f = t - n.round_float();
    let c = |v: f32| f32x8::splat(v);
    let ln2 = core::f32::consts::LN_2;
    let p = c(ln2.powi(5) / 120.0)
        .mul_add(f, c(ln2.powi(4) / 24.0))
        .mul_add(f, c(ln2.powi(3) / 6.0))
        .mul_add(f, c(ln2 * ln2 / 2.0))
        .mul_add(f, c(ln2))
        .mul_add(f, f32x8::ONE);
    let bits = (n + wide::i32x8::splat(127)) << 23;
    p * wide::bytemuck::cast::<wide::i32x8, f32x8>(bits)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A state whose pixels all start at log intensity `l`, memorised level equal to it.
    fn flat(l: f32, theta: f64) -> PixelState {
        let init = vec![l; PIXELS];
        let slots: Vec<u32> = (0..PIXELS as u32).collect();
        let mut s = PixelState::new(1, &init, &slots, |_| 0.5);
        s.mismatch_on.iter_mut().for_each(|m| *m = 0.0);
        s.mismatch_off.iter_mut().for_each(|m| *m = 0.0);
        s.refr_factor.iter_mut().for_each(|m| *m = 1.0);
        s.set_thresholds(theta, theta);
        for (q, &l) in init.iter().enumerate() {
            s.set_reference(q, l, 0.0);
        }
        s
    }

    /// One step of `s` with input `next`, by the portable kernel and (where the CPU has it) the
    /// AVX2 kernel on a copy, which must agree bit for bit.
    fn step_both(
        s: &mut PixelState,
        p: &StepParams,
        next: &[f32],
        out: &mut Vec<Event>,
        c: &mut IntegratorCounts,
    ) {
        let mut twin = (PassKernel::Avx2.is_native()).then(|| (s.clone(), out.clone(), *c));
        s.step(p, PassKernel::Portable, &mut SliceInput(next), out, c);
        if let Some((mut t, mut t_out, mut t_c)) = twin.take() {
            t.step(
                p,
                PassKernel::Avx2,
                &mut SliceInput(next),
                &mut t_out,
                &mut t_c,
            );
            assert_eq!(&t_out, out, "events of the two kernels");
            assert_eq!(t_c, *c);
            for (a, b) in [
                (&t.lp, &s.lp),
                (&t.on_level, &s.on_level),
                (&t.beta, &s.beta),
            ] {
                assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
            }
            assert_eq!(t.cells, s.cells);
        }
    }

    #[test]
    fn fast_exp_is_accurate() {
        for k in -2000..2000 {
            let x = k as f32 * 0.04;
            let got = fast_exp(f32x8::splat(x)).to_array()[0];
            let want = x.exp();
            assert!(((got - want) / want).abs() < 1e-5, "{x}: {got} vs {want}");
        }
        assert!(fast_exp(f32x8::splat(-1000.0)).to_array()[0] < 1e-37);
    }

    fn params(h_us: f64, f_bias_hz: f64) -> StepParams {
        let h_s = h_us * 1e-6;
        StepParams {
            t0_us: 0.0,
            h_us,
            beta_bias: (1.0 / (core::f64::consts::TAU * h_s * f_bias_hz)) as f32,
            beta_photo: 0.0,
            kick0: 0.0,
            kick_tau_us: 1000.0,
            kick_decay: (-h_us / 1000.0f64).exp() as f32,
            cutoff_refresh_period: 1,
            cutoff_refresh_phase: 0,
            cutoff_refresh_all: true,
        }
    }

    /// Drives pixel 0 with a ramp of `rate` ln units/s for `ms` steps of 1 ms.
    fn ramp(s: &mut PixelState, rate: f64, ms: usize, f_bias: f64, refr: f64) -> Vec<Event> {
        s.set_refractory(refr, 0.0);
        let mut out = Vec::new();
        let mut c = IntegratorCounts::default();
        let mut next = s.input.clone();
        for k in 0..ms {
            let mut p = params(1000.0, f_bias);
            p.t0_us = k as f64 * 1000.0;
            next[0] += (rate * 1e-3) as f32;
            step_both(s, &p, &next, &mut out, &mut c);
        }
        out.retain(|e| e.x == 0 && e.y == 0);
        out
    }

    #[test]
    fn ideal_pixel_counts_contrast_over_threshold() {
        // Fast photoreceptor, no refractory: a rise of 1.0 ln gives floor(1.0 / 0.2) = 5 ON events.
        let mut s = flat(5.0, 0.2);
        let ev = ramp(&mut s, 10.0, 100, 1e6, 0.0);
        assert_eq!(ev.len(), 5);
        assert!(ev.iter().all(|e| e.polarity == Polarity::On));
        // Halving θ doubles the count.
        let mut s = flat(5.0, 0.1);
        assert_eq!(ramp(&mut s, 10.0, 100, 1e6, 0.0).len(), 10);
    }

    #[test]
    fn crossing_times_are_accurate_within_a_step() {
        // Ramp of 10 ln/s through a fast photoreceptor (τ = 0.16 µs): the k-th crossing of
        // θ = 0.2 happens at k · 20 ms (+ lag τ); timestamps must be within a few µs.
        let mut s = flat(5.0, 0.2);
        let ev = ramp(&mut s, 10.0, 100, 1e6, 0.0);
        for (k, e) in ev.iter().enumerate() {
            let expect = (k + 1) as f64 * 20_000.0;
            assert!(
                (e.t_us as f64 - expect).abs() <= 3.0,
                "event {k} at {} µs",
                e.t_us
            );
        }
        // A slow photoreceptor (f3dB = 20 Hz, τ = 7.96 ms) lags a ramp by τ in steady state.
        let mut s = flat(5.0, 0.2);
        let ev = ramp(&mut s, 10.0, 300, 20.0, 0.0);
        let tau_us = 1e6 / (core::f64::consts::TAU * 20.0);
        let last = ev.last().unwrap();
        let k = ev.len() as f64;
        // Exact solution for a ramp from rest: lp(t) − L0 = r(t − τ(1 − e^(−t/τ))).
        let t = last.t_us as f64;
        let lp = 10.0 * (t - tau_us * (1.0 - (-t / tau_us).exp())) * 1e-6;
        assert!((lp - 0.2 * k).abs() < 1e-3, "lp {lp} vs {}", 0.2 * k);
    }

    #[test]
    fn step_response_reaches_63_percent_after_tau() {
        let f = 50.0;
        let tau_us = 1e6 / (core::f64::consts::TAU * f);
        let mut s = flat(5.0, 10.0);
        let mut next = s.input.clone();
        next.iter_mut().for_each(|v| *v += 1.0);
        let mut out = Vec::new();
        let mut c = IntegratorCounts::default();
        // First step carries the jump (sub-stepped), then hold.
        let mut t = 0.0;
        let h = 100.0f64;
        while t < tau_us - 1e-9 {
            let mut p = params(h.min(tau_us - t), f);
            p.t0_us = t;
            p.beta_bias = (1.0 / (core::f64::consts::TAU * p.h_us * 1e-6 * f)) as f32;
            step_both(&mut s, &p, &next, &mut out, &mut c);
            t += p.h_us;
        }
        // The jump happened within the first 100 µs, so compare with 1 − e^(−(τ − 50 µs)/τ).
        let got = s.lp[0] - 5.0;
        let expect = 1.0 - (-(tau_us - 50.0) / tau_us).exp();
        assert!((got as f64 - expect).abs() < 0.01, "{got} vs {expect}");
    }

    #[test]
    fn refractory_caps_the_rate_and_loses_change() {
        // 100 ln/s with θ 0.2 wants 500 ev/s; a 10 ms refractory allows ≤ 100 ev/s.
        let mut s = flat(5.0, 0.2);
        let ev = ramp(&mut s, 100.0, 200, 1e6, 10_000.0);
        assert!(ev.len() <= 21, "{}", ev.len());
        assert!(ev.len() >= 15, "{}", ev.len());
        for w in ev.windows(2) {
            assert!(w[1].t_us - w[0].t_us >= 9_999, "{:?}", w);
        }
        let mut s = flat(5.0, 0.2);
        assert!(ramp(&mut s, 100.0, 200, 1e6, 0.0).len() >= 99);
    }

    #[test]
    fn transient_kick_fires_pixels_near_threshold() {
        let mut s = flat(5.0, 0.2);
        // Half the pixels sit 0.15 above their memorised level.
        for p in 0..PIXELS / 2 {
            let r = s.cells[p].reference;
            s.set_reference(p, r - 0.15, 0.0);
        }
        s.coupling.iter_mut().for_each(|c| *c = 1.0);
        let next = s.input.clone();
        let mut p = params(1000.0, 1e3);
        p.kick0 = 0.1;
        p.kick_tau_us = 3000.0;
        p.kick_decay = (-1000.0f64 / 3000.0).exp() as f32;
        let mut out = Vec::new();
        let mut c = IntegratorCounts::default();
        step_both(&mut s, &p, &next, &mut out, &mut c);
        assert_eq!(out.len(), PIXELS / 2);
        assert!(out.iter().all(|e| e.t_us < 5));
    }

    /// Every slot's comparator levels and refractory flag agree with its memorised level,
    /// thresholds and refractory time (what the vector pass reads instead of them).
    fn assert_consistent(s: &PixelState) {
        for (q, c) in s.cells.iter().enumerate() {
            let flagged = s.refractory_lanes[q / LANES] & (1 << (q % LANES)) != 0;
            assert_eq!(flagged, s.refr_rem_us[q] > 0.0, "slot {q}");
            if !flagged {
                assert_eq!(s.on_level[q], c.reference + c.theta_on, "slot {q}");
                assert_eq!(s.off_level[q], c.reference - c.theta_off, "slot {q}");
            }
        }
    }

    #[test]
    fn comparator_levels_and_refractory_flags_track_the_direct_values() {
        let mut s = flat(5.0, 0.2);
        assert_consistent(&s);
        // Ramps of different rates and signs per pixel, a refractory period that spans steps,
        // and a threshold change midway.
        s.set_refractory(1500.0, 0.0);
        let mut out = Vec::new();
        let mut c = IntegratorCounts::default();
        let mut next = s.input.clone();
        for k in 0..40 {
            let mut p = params(1000.0, 300.0);
            p.t0_us = k as f64 * 1000.0;
            for (q, v) in next.iter_mut().enumerate() {
                *v += ((q % 7) as f32 - 3.0) * 0.02;
            }
            step_both(&mut s, &p, &next, &mut out, &mut c);
            assert_consistent(&s);
            if k == 20 {
                s.set_thresholds(0.15, 0.25);
                assert_consistent(&s);
            }
        }
        assert!(out.len() > PIXELS, "{} events", out.len());
    }

    #[test]
    fn cached_cutoff_is_kept_only_while_the_intensity_stays_within_tolerance() {
        let mut s = flat(5.0, 10.0);
        let mut out = Vec::new();
        let mut c = IntegratorCounts::default();
        let mut p = params(1000.0, 200.0);
        p.beta_photo = 40.0;
        let mut next = s.input.clone();
        step_both(&mut s, &p, &next, &mut out, &mut c);
        let p0 = p;
        let table = s.cutoff_table.clone();
        let direct = |l0: f32, l1: f32| {
            let (b, a) = table.cutoff(&p0, f32x8::splat(l0), f32x8::splat(l1));
            (b.to_array()[0], a.to_array()[0])
        };
        assert_eq!((s.beta[0], s.alpha[0]), direct(5.0, 5.0));
        // A refresh step in which group 0 moves less than the tolerance and group 1 more.
        p.cutoff_refresh_all = false;
        next[..8]
            .iter_mut()
            .for_each(|v| *v += 0.5 * CUTOFF_LOG_TOLERANCE);
        next[8] += 4.0 * CUTOFF_LOG_TOLERANCE;
        next[9] += 0.5 * CUTOFF_LOG_TOLERANCE;
        let (l1_0, l1_8, l1_9) = (next[0], next[8], next[9]);
        step_both(&mut s, &p, &next, &mut out, &mut c);
        assert_eq!((s.beta[0], s.alpha[0]), direct(5.0, 5.0), "kept");
        assert_ne!((s.beta[0], s.alpha[0]), direct(5.0, l1_0));
        assert_eq!((s.beta[8], s.alpha[8]), direct(5.0, l1_8), "recomputed");
        assert_eq!(
            (s.beta[9], s.alpha[9]),
            direct(5.0, l1_9),
            "lane of a moved group"
        );
        assert!(s.beta[8] < s.beta[0], "brighter is faster");
    }

    #[test]
    fn cutoff_table_matches_the_direct_cutoff() {
        let mut t = CutoffTable::default();
        let mut p = params(2000.0, 100.0);
        p.beta_photo = 30.0;
        t.prepare(&p);
        let check = |t: &CutoffTable, p: &StepParams| {
            for k in -300..2200 {
                let l = k as f32 * 0.0097;
                let (l0, l1) = (f32x8::splat(l - 0.003), f32x8::splat(l + 0.003));
                let (bt, at) = t.cutoff(p, l0, l1);
                let (bd, ad) = cutoff(p, l0, l1);
                let (bt, at, bd, ad) = (
                    bt.to_array()[0],
                    at.to_array()[0],
                    bd.to_array()[0],
                    ad.to_array()[0],
                );
                assert!(((bt - bd) / bd).abs() < 2e-5, "β at {l}: {bt} vs {bd}");
                assert!(
                    (at - ad).abs() < 2e-5 * ad.max(1e-3),
                    "α at {l}: {at} vs {ad}"
                );
            }
        };
        check(&t, &p);
        // New biases rebuild it.
        p.beta_bias *= 3.0;
        p.beta_photo *= 0.5;
        t.prepare(&p);
        check(&t, &p);
        // Outside the table: the direct computation.
        let far = f32x8::splat(CutoffTable::LOG_MAX + 5.0);
        assert_eq!(t.cutoff(&p, far, far), cutoff(&p, far, far));
    }
}

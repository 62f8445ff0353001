//! The per-step vector pass: new input, cutoff refresh, the closed-form update of 8 pixels at a
//! time and their comparators; lanes that cross or leave their refractory period go to the
//! scalar path (`events.rs`).

use wide::f32x8;

use crate::events::{Event, PIXELS};
#[cfg(target_arch = "x86_64")]
use crate::sim::lanes::Avx2F32x8;
use crate::sim::lanes::{Lanes, load, store};
#[cfg(target_arch = "x86_64")]
use crate::simd::{Avx2, Avx512, Dispatch};

use super::cutoff::{CutoffTable, cutoff};
use super::events::{DeferredLane, defer_lanes};
use super::{
    CUTOFF_LOG_TOLERANCE, GroupInput, IntegratorCounts, LANES, MAX_SUBSTEPS, PixelState,
    SUBSTEP_LOG_CHANGE, StepParams,
};

impl PixelState {
    /// Advances every pixel from `p.t0_us` by `p.h_us`, the input going linearly from
    /// `self.input` to the new input `input` gives for each group of 8 slots; signal events are
    /// appended to `out` (unsorted). The vector pass runs the instruction set this state was
    /// built with (all give the same bits; see [`PixelState::set_isa`] and
    /// [`crate::sim::lanes`]).
    pub fn step<S: GroupInput>(
        &mut self,
        p: &StepParams,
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
        #[cfg(target_arch = "x86_64")]
        if let Some(t) = self.dispatch.avx2() {
            Self::pass_avx2(t, self, p, input, out, counts);
        } else {
            self.pass::<f32x8, S>((), p, input, out, counts);
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.pass::<f32x8, S>((), p, input, out, counts);
        #[cfg(target_arch = "x86_64")]
        if let Dispatch::Avx512(t) = self.dispatch {
            Self::run_deferred_avx512(t, self, p, out, counts);
            return;
        }
        self.run_deferred(p, out, counts);
    }

    /// [`PixelState::pass`] compiled for AVX2; `t` proves that the CPU has it.
    #[cfg(target_arch = "x86_64")]
    fn pass_avx2<S: GroupInput>(
        t: Avx2,
        s: &mut Self,
        p: &StepParams,
        input: &mut S,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        #[target_feature(enable = "avx2")]
        fn pass<S: GroupInput>(
            t: Avx2,
            s: &mut PixelState,
            p: &StepParams,
            input: &mut S,
            out: &mut Vec<Event>,
            counts: &mut IntegratorCounts,
        ) {
            s.pass::<Avx2F32x8, S>(t, p, input, out, counts);
        }
        // SAFETY: the token proves that the CPU has AVX2.
        unsafe { pass(t, s, p, input, out, counts) }
    }

    /// [`PixelState::run_deferred_avx512`] behind its token: `t` proves that the CPU has
    /// AVX-512.
    #[cfg(target_arch = "x86_64")]
    fn run_deferred_avx512(
        t: Avx512,
        s: &mut Self,
        p: &StepParams,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        // SAFETY: the token proves that the CPU has AVX-512 F (and more).
        unsafe { s.run_deferred_avx512_f(t, p, out, counts) }
    }

    /// The vector pass over all groups: new input, cutoff refresh, closed-form update and
    /// comparators; lanes that need the scalar path are deferred (sub-stepped groups run theirs
    /// at once).
    #[inline(always)]
    fn pass<V: Lanes, S: GroupInput>(
        &mut self,
        t: V::Token,
        p: &StepParams,
        input: &mut S,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let mut from = 0;
        while let Some((g, l0, dl)) = self.streams().run::<V, S>(t, from, p, input) {
            self.substeps(g * LANES, p, l0, dl, out, counts);
            from = g + 1;
        }
    }

    /// The arrays of the vector pass (see [`Streams`]).
    #[inline(always)]
    fn streams(&mut self) -> Streams<'_> {
        let (n, groups) = (PIXELS, PIXELS / LANES);
        Streams {
            input: &mut self.input[..n],
            lp: &mut self.lp[..n],
            on_level: &self.on_level[..n],
            off_level: &self.off_level[..n],
            refr_rem_us: &mut self.refr_rem_us[..n],
            refractory_lanes: &mut self.refractory_lanes[..groups],
            coupling: &self.coupling[..n],
            beta: &mut self.beta[..n],
            alpha: &mut self.alpha[..n],
            cutoff_log: &mut self.cutoff_log[..n],
            cutoff_table: &self.cutoff_table,
            deferred: &mut self.deferred,
        }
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
            // The scalar path at once: the next sub-step needs its result.
            let (bits, lp0, rem) = self.streams().group_step(o, &sub, a, b, beta, alpha);
            if bits != 0 {
                let v = [lp0, a, b, beta, alpha].map(f32x8::to_array);
                self.lanes_events(o, &sub, bits, v, rem.to_array(), out, counts);
            }
            sub.kick0 *= decay;
        }
    }
}

/// The arrays the vector pass reads and writes, borrowed from [`PixelState`] for a run of
/// groups as slices of exactly [`PIXELS`] (per group for the refractory flags): the loop then
/// needs no bounds checks and keeps their addresses in registers, where through `&mut self` it
/// would reload every array's address and length after each call it makes.
struct Streams<'a> {
    input: &'a mut [f32],
    lp: &'a mut [f32],
    on_level: &'a [f32],
    off_level: &'a [f32],
    refr_rem_us: &'a mut [f32],
    refractory_lanes: &'a mut [u8],
    coupling: &'a [f32],
    beta: &'a mut [f32],
    alpha: &'a mut [f32],
    cutoff_log: &'a mut [f32],
    cutoff_table: &'a CutoffTable,
    deferred: &'a mut Vec<DeferredLane>,
}

impl Streams<'_> {
    /// The vector pass over the groups from `from` on, deferring flagged lanes; stops at the
    /// first group that needs sub-steps and returns it with its l0 and input change (its new
    /// input already stored), or `None` at the end of the array.
    #[inline(always)]
    #[allow(clippy::type_complexity)]
    fn run<V: Lanes, S: GroupInput>(
        &mut self,
        t: V::Token,
        from: usize,
        p: &StepParams,
        input: &mut S,
    ) -> Option<(usize, [f32; LANES], [f32; LANES])> {
        let groups = PIXELS / LANES;
        let period = p.cutoff_refresh_period.max(1);
        // The refresh phase runs through the groups: group g is at g mod period.
        let mut phase = (from % period as usize) as u32;
        let sub_limit = V::splat(t, SUBSTEP_LOG_CHANGE);
        for g in from..groups {
            let o = g * LANES;
            let l1: V = input.group(t, o);
            let l0: V = load(t, self.input, o);
            let dl = l1 - l0;
            store(self.input, o, l1);
            let refresh = p.cutoff_refresh_all || phase == p.cutoff_refresh_phase;
            phase = if phase + 1 == period { 0 } else { phase + 1 };
            if dl.abs().gt(sub_limit) != 0 {
                return Some((g, l0.to_array(), dl.to_array()));
            }
            let (beta, alpha) = if refresh && self.cutoff_moved(o, p, l0, l1) {
                let (b, a) = self.cutoff_table.cutoff(p, l0, l1);
                store(self.beta, o, b);
                store(self.alpha, o, a);
                (b, a)
            } else {
                (load(t, self.beta, o), load(t, self.alpha, o))
            };
            let (bits, lp0, rem) = self.group_step(o, p, l0, l1, beta, alpha);
            if bits != 0 {
                let v = [lp0, l0, l1, beta, alpha].map(V::to_array);
                defer_lanes(self.deferred, o, bits, v, rem.to_array());
            }
        }
        None
    }

    /// Whether the group at `o` needs its cutoff recomputed for a step from `l0` to `l1`: after
    /// a bias change (`p.cutoff_refresh_all`), or when some lane's mean intensity moved more than
    /// [`CUTOFF_LOG_TOLERANCE`] from the intensity its cached cutoff was computed at (which it
    /// then records). Skipping the rest saves two exponentials and a division per group.
    #[inline(always)]
    fn cutoff_moved<V: Lanes>(&mut self, o: usize, p: &StepParams, l0: V, l1: V) -> bool {
        let t = l0.token();
        let lm = (l0 + l1) * V::splat(t, 0.5);
        let moved = p.cutoff_refresh_all
            || (lm - load::<V>(t, self.cutoff_log, o))
                .abs()
                .gt(V::splat(t, CUTOFF_LOG_TOLERANCE))
                != 0;
        if moved {
            store(self.cutoff_log, o, lm);
        }
        moved
    }

    /// One (sub-)step of the 8 pixels at `o`, input from `l0` to `l1`, with cutoff `beta` = τ/h
    /// and `alpha` = e^(−h/τ). Returns the lanes that need the scalar path (crossing, or
    /// leaving their refractory period), the group's photoreceptor output at the step start and
    /// its refractory times then (0 where none is refractory).
    #[inline(always)]
    fn group_step<V: Lanes>(
        &mut self,
        o: usize,
        p: &StepParams,
        l0: V,
        l1: V,
        beta: V,
        alpha: V,
    ) -> (u32, V, V) {
        let t = l0.token();
        let lp0: V = load(t, self.lp, o);
        let bdl = beta * (l1 - l0);
        let lp1 = l1 - bdl + (lp0 - l0 + bdl) * alpha;
        store(self.lp, o, lp1);
        let on_level: V = load(t, self.on_level, o);
        let off_level: V = load(t, self.off_level, o);
        let mut bits = if p.kick0 != 0.0 {
            // A decaying kick is largest at the step start: test both ends.
            let c: V = load(t, self.coupling, o);
            let y0 = lp0 + c * V::splat(t, p.kick0);
            let y1 = lp1 + c * V::splat(t, p.kick0 * p.kick_decay);
            y0.ge(on_level) | y0.le(off_level) | y1.ge(on_level) | y1.le(off_level)
        } else {
            lp1.ge(on_level) | lp1.le(off_level)
        };
        let g = o / LANES;
        let refractory = self.refractory_lanes[g];
        if refractory == 0 {
            return (bits, lp0, V::splat(t, 0.0));
        }
        // Refractory lanes ignore their comparators; those whose period ends in this step take
        // the scalar path (release, then possibly new crossings).
        let rem: V = load(t, self.refr_rem_us, o);
        let rem1 = rem - V::splat(t, p.h_us as f32);
        let zero = V::splat(t, 0.0);
        store(self.refr_rem_us, o, rem1.max(zero));
        let release = rem1.le(zero) & refractory as u32;
        let still = refractory as u32 & !release;
        bits = (bits & !(refractory as u32)) | release;
        self.refractory_lanes[g] = still as u8;
        (bits, lp0, rem)
    }
}

//! The deferred lanes' scalar path (`events.rs`) sixteen lanes at a time in AVX-512 f64 lanes.
//!
//! A flagged pixel's work is a chain of dependent divisions and exponentials (the trajectory
//! at its release, the secant and Newton steps of each crossing) with data-dependent branches
//! between them, so one pixel after the other the core mostly waits. Sixteen pixels side by
//! side in [`F64x16`] lanes (two registers, so two independent chains) run the same chain once
//! for all of them; a lane that is done (no more
//! crossings, refractory past the step end, event cap) or whose Newton iteration has converged
//! is masked off while the others go on. Each lane performs exactly the scalar path's IEEE
//! operations in the same order, so the result is bit-identical: the same events (in another
//! order within the step, which the step's sort removes) and the same pixel state.
//!
//! Safety: the lanes are made with an [`Avx512`] token, which only CPU detection mints (see
//! [`crate::sim::lanes64`]); everything here runs inside
//! [`PixelState::run_deferred_avx512_f`], compiled with `#[target_feature(enable = "avx512f")]`.

use crate::events::{Event, Polarity, WIDTH};
use crate::sim::lanes64::{F64Lanes, F64x16, Mask};
use crate::simd::Avx512;

use super::events::{
    DECAY_NEGLIGIBLE, DeferredLane, LAST_CROSSING_U, LEVEL_DONE, NEWTON_DONE_US, NEWTON_STEPS,
    Trajectory, prefetch,
};
use super::{IntegratorCounts, MAX_EVENTS_PER_PIXEL_STEP, PixelState, StepParams};

/// Deferred lanes handled together: two registers' worth (four were slower: more lanes wait
/// for the slowest).
const WIDTH_LANES: usize = F64x16::LANES;

/// The trajectories of a group of lanes ([`Trajectory`] transposed); the step-wide values
/// (`kick_rate`, `kick_decay`, `h_us`) are the same in every lane.
struct Trajectories<V> {
    l0: V,
    dl: V,
    beta: V,
    inv_beta: V,
    a0: V,
    kick: V,
    alpha: V,
    /// Lanes with a transient (kick ≠ 0).
    kicked: Mask,
    kick_rate: V,
    kick_decay: V,
    h_us: V,
}

impl<V: F64Lanes> Trajectories<V> {
    /// [`Trajectory::y`] per lane.
    #[inline(always)]
    fn y(&self, u: V) -> V {
        let s = |c| V::splat(u.token(), c);
        let x = u * self.inv_beta;
        let decay = V::select(x.gt(s(DECAY_NEGLIGIBLE)), s(0.0), (-x).exp());
        let v = self.l0 + self.dl * u - self.beta * self.dl + self.a0 * decay;
        if self.kicked == 0 {
            return v;
        }
        let k = self.kick * (-u * self.kick_rate).exp();
        V::select(self.kicked, v + k, v)
    }

    /// [`Trajectory::y_end`] per lane.
    #[inline(always)]
    fn y_end(&self) -> V {
        self.l0 + self.dl - self.beta * self.dl + self.a0 * self.alpha + self.kick * self.kick_decay
    }

    /// [`Trajectory::y_and_slope`] per lane.
    #[inline(always)]
    fn y_and_slope(&self, u: V) -> (V, V) {
        let s = |c| V::splat(u.token(), c);
        let x = u * self.inv_beta;
        let decay = V::select(x.gt(s(DECAY_NEGLIGIBLE)), s(0.0), (-x).exp());
        let v = self.l0 + self.dl * u - self.beta * self.dl + self.a0 * decay;
        let d = self.dl - self.a0 * self.inv_beta * decay;
        if self.kicked == 0 {
            return (v, d);
        }
        let k = self.kick * (-u * self.kick_rate).exp();
        (
            V::select(self.kicked, v + k, v),
            V::select(self.kicked, d - k * self.kick_rate, d),
        )
    }

    /// [`Trajectory::crossing`] for the lanes of `m` (`up` = lanes crossing upwards); other
    /// lanes' results are meaningless.
    #[inline(always)]
    fn crossing(&self, m: Mask, lo: V, y_lo: V, y_hi: V, level: V, up: Mask) -> V {
        let s = |c| V::splat(lo.token(), c);
        let sign = V::select(up, s(1.0), s(-1.0));
        let (fa, fb) = (sign * (y_lo - level), sign * (y_hi - level));
        let already = fa.ge(s(0.0));
        let mut act = m & !already;
        // The scalar path's bounds, ordered the same way (`lo` ≤ 1 by construction).
        let lo_1 = lo.min(s(1.0));
        let mut u = (lo + (s(1.0) - lo) * -fa / (fb - fa)).clamp(lo_1, s(1.0));
        for _ in 0..NEWTON_STEPS {
            if act == 0 {
                break;
            }
            let (v, d) = self.y_and_slope(u);
            let f = v - level;
            act &= !(f.abs().lt(s(LEVEL_DONE)) | d.eq(s(0.0)));
            let newton = f / d;
            let next = u - newton;
            act &= next.is_finite();
            u = V::select(act, next.clamp(lo_1, s(1.0)), u);
            act &= !(newton.abs() * self.h_us).lt(s(NEWTON_DONE_US));
        }
        let last = s(LAST_CROSSING_U);
        V::select(already, lo, u.clamp(lo.min(last), last))
    }
}

/// The per-lane inputs of a group of up to [`WIDTH_LANES`] deferred lanes.
struct LaneGroup<V> {
    /// Slots.
    q: [usize; WIDTH_LANES],
    /// Valid lanes (a last group may have fewer).
    valid: Mask,
    traj: Trajectories<V>,
    rem_us: V,
    theta_on: V,
    theta_off: V,
    /// Refractory period in steps (refractory_us / h_us).
    refractory_h: V,
    residual: V,
    reference: V,
    last_event_us: V,
    x: [u16; WIDTH_LANES],
    y: [u16; WIDTH_LANES],
}

impl PixelState {
    /// [`PixelState::run_deferred`] [`WIDTH_LANES`] lanes at a time (see the module doc).
    ///
    /// # Safety
    /// The CPU must have AVX-512F (which `t` proves).
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn run_deferred_avx512_f(
        &mut self,
        t: Avx512,
        p: &StepParams,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let deferred = core::mem::take(&mut self.deferred);
        let mut chunks = deferred.chunks(WIDTH_LANES).peekable();
        while let Some(chunk) = chunks.next() {
            if let Some(next) = chunks.peek() {
                for d in *next {
                    if let Some(cell) = self.cells.get(d.q as usize) {
                        prefetch(cell);
                    }
                }
            }
            let lanes = self.gather_lanes::<F64x16>(t, p, chunk);
            self.group_events(p, &lanes, out, counts);
        }
        self.deferred = deferred;
        self.deferred.clear();
    }

    /// The inputs of up to [`WIDTH_LANES`] deferred lanes, transposed into lanes (unused lanes
    /// repeat the first, so they compute harmless values, and are masked off).
    #[inline(always)]
    fn gather_lanes<V: F64Lanes>(
        &self,
        t: Avx512,
        p: &StepParams,
        chunk: &[DeferredLane],
    ) -> LaneGroup<V> {
        let n = V::LANES.min(WIDTH_LANES);
        let mut f = [[0f64; WIDTH_LANES]; 14];
        let mut q = [0usize; WIDTH_LANES];
        let (mut x, mut y) = ([0u16; WIDTH_LANES], [0u16; WIDTH_LANES]);
        let mut kicked: Mask = 0;
        for lane in 0..n {
            let d = chunk.get(lane).unwrap_or(&chunk[0]);
            let s = d.q as usize;
            let t = Trajectory::of_lane(p, d.lp0, d.l0, d.l1, d.beta, d.alpha, self.coupling[s]);
            let c = &self.cells[s];
            if t.kick != 0.0 {
                kicked |= 1 << lane;
            }
            q[lane] = s;
            x[lane] = (c.pixel % WIDTH as u32) as u16;
            y[lane] = (c.pixel / WIDTH as u32) as u16;
            let v = [
                t.l0,
                t.dl,
                t.beta,
                t.inv_beta,
                t.a0,
                t.kick,
                t.alpha,
                d.rem_us as f64,
                c.theta_on as f64,
                c.theta_off as f64,
                c.refractory_us as f64 / p.h_us,
                c.residual as f64,
                c.reference as f64,
                c.last_event_us,
            ];
            for (k, v) in v.into_iter().enumerate() {
                f[k][lane] = v;
            }
        }
        let t0 = Trajectory::of_lane(p, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let l = |k: usize| V::from_slice(t, &f[k]);
        LaneGroup {
            q,
            valid: ((1u64 << chunk.len().min(n)) - 1) as Mask,
            traj: Trajectories {
                l0: l(0),
                dl: l(1),
                beta: l(2),
                inv_beta: l(3),
                a0: l(4),
                kick: l(5),
                alpha: l(6),
                kicked,
                kick_rate: V::splat(t, t0.kick_rate),
                kick_decay: V::splat(t, t0.kick_decay),
                h_us: V::splat(t, t0.h_us),
            },
            rem_us: l(7),
            theta_on: l(8),
            theta_off: l(9),
            refractory_h: l(10),
            residual: l(11),
            reference: l(12),
            last_event_us: l(13),
            x,
            y,
        }
    }

    /// [`PixelState::lane_events`] of the valid lanes of `g`.
    #[inline(always)]
    fn group_events<V: F64Lanes>(
        &mut self,
        p: &StepParams,
        g: &LaneGroup<V>,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let s = |c| V::splat(g.rem_us.token(), c);
        let tr = &g.traj;
        let mut u = s(0.0);
        let mut reference = g.reference;
        let mut y_u = tr.l0 - tr.beta * tr.dl + tr.a0 + tr.kick;
        let releasing = g.valid & g.rem_us.gt(s(0.0));
        if releasing != 0 {
            // While refractory, `reference` holds the signed residual of the last event.
            u = V::select(releasing, (g.rem_us / tr.h_us).min(s(1.0)), u);
            y_u = V::select(releasing, tr.y(u), y_u);
            reference = V::select(releasing, y_u - reference, reference);
        }
        let y_end = tr.y_end();
        let mut emitted = s(0.0);
        let mut rem_after = s(0.0);
        let mut last_event_us = g.last_event_us;
        let mut active = g.valid;
        let mut times = [0f64; WIDTH_LANES];
        while active != 0 {
            // The signal may already be past a threshold at u (a kick, a lowered threshold).
            let hi = y_end.max(y_u);
            let lo = y_end.min(y_u);
            let on = (hi - reference).ge(g.theta_on);
            let off = !on & (reference - lo).ge(g.theta_off);
            active &= on | off;
            let capped = active & emitted.eq(s(MAX_EVENTS_PER_PIXEL_STEP as f64));
            if capped != 0 {
                counts.capped += capped.count_ones() as u64;
                reference = V::select(capped, y_end, reference);
                active &= !capped;
            }
            if active == 0 {
                break;
            }
            let level = V::select(on, reference + g.theta_on, reference - g.theta_off);
            let uc = tr.crossing(active, u, y_u, y_end, level, on);
            let t_us = s(p.t0_us) + uc * tr.h_us;
            t_us.write_to(&mut times);
            let mut m = active;
            while m != 0 {
                let lane = m.trailing_zeros() as usize;
                m &= m - 1;
                let polarity = if on >> lane & 1 == 1 {
                    Polarity::On
                } else {
                    Polarity::Off
                };
                out.push(Event::new(
                    times[lane] as u64,
                    g.x[lane],
                    g.y[lane],
                    polarity,
                ));
            }
            counts.events += active.count_ones() as u64;
            emitted = V::select(active, emitted + s(1.0), emitted);
            last_event_us = V::select(active, t_us, last_event_us);
            let release = uc + g.refractory_h;
            let left = g.residual * V::select(on, g.theta_on, -g.theta_off);
            let done = active & release.ge(s(1.0));
            rem_after = V::select(done, (release - s(1.0)) * tr.h_us, rem_after);
            reference = V::select(done, left, reference);
            active &= !done;
            if active != 0 {
                u = V::select(active, release, u);
                y_u = V::select(active, tr.y(u), y_u);
                reference = V::select(active, y_u - left, reference);
            }
        }
        let (mut r, mut ra, mut le) = (
            [0f64; WIDTH_LANES],
            [0f64; WIDTH_LANES],
            [0f64; WIDTH_LANES],
        );
        reference.write_to(&mut r);
        rem_after.write_to(&mut ra);
        last_event_us.write_to(&mut le);
        for lane in 0..g.valid.count_ones() as usize {
            let q = g.q[lane];
            self.cells[q].last_event_us = le[lane];
            self.set_reference(q, r[lane] as f32, ra[lane] as f32);
        }
    }
}

//! The deferred lanes' scalar path (`events.rs`) eight lanes at a time in AVX-512 f64 lanes.
//!
//! A flagged pixel's work is a chain of dependent divisions and exponentials (the trajectory
//! at its release, the secant and Newton steps of each crossing) with data-dependent branches
//! between them, so one pixel after the other the core mostly waits. Eight pixels side by side
//! in [`F64x8`] lanes run the same chain once for all of them; a lane that is done (no more
//! crossings, refractory past the step end, event cap) or whose Newton iteration has converged
//! is masked off while the others go on. Each lane performs exactly the scalar path's IEEE
//! operations in the same order, so the result is bit-identical: the same events (in another
//! order within the step, which the step's sort removes) and the same pixel state.
//!
//! Safety: everything here runs inside [`PixelState::run_deferred_avx512`], which is compiled
//! with `#[target_feature(enable = "avx512f")]` and called only after
//! [`crate::sim::lanes::PassKernel::is_native`] found AVX-512F (see [`crate::sim::lanes64`]).

use crate::events::{Event, Polarity, WIDTH};
use crate::sim::lanes64::{F64x8, Mask, exp};

use super::events::{
    DECAY_NEGLIGIBLE, DeferredLane, LAST_CROSSING_U, LEVEL_DONE, NEWTON_DONE_US, NEWTON_STEPS,
    Trajectory, prefetch,
};
use super::{IntegratorCounts, LANES, MAX_EVENTS_PER_PIXEL_STEP, PixelState, StepParams};

/// The trajectories of eight lanes ([`Trajectory`] transposed); the step-wide values
/// (`kick_rate`, `kick_decay`, `h_us`) are the same in every lane.
struct Trajectories {
    l0: F64x8,
    dl: F64x8,
    beta: F64x8,
    inv_beta: F64x8,
    a0: F64x8,
    kick: F64x8,
    alpha: F64x8,
    /// Lanes with a transient (kick ≠ 0).
    kicked: Mask,
    kick_rate: F64x8,
    kick_decay: F64x8,
    h_us: F64x8,
}

impl Trajectories {
    /// [`Trajectory::y`] per lane.
    #[inline(always)]
    fn y(&self, u: F64x8) -> F64x8 {
        let x = u * self.inv_beta;
        let decay = F64x8::select(
            x.gt(F64x8::splat(DECAY_NEGLIGIBLE)),
            F64x8::splat(0.0),
            exp(-x),
        );
        let v = self.l0 + self.dl * u - self.beta * self.dl + self.a0 * decay;
        if self.kicked == 0 {
            return v;
        }
        let k = self.kick * exp(-u * self.kick_rate);
        F64x8::select(self.kicked, v + k, v)
    }

    /// [`Trajectory::y_end`] per lane.
    #[inline(always)]
    fn y_end(&self) -> F64x8 {
        self.l0 + self.dl - self.beta * self.dl + self.a0 * self.alpha + self.kick * self.kick_decay
    }

    /// [`Trajectory::y_and_slope`] per lane.
    #[inline(always)]
    fn y_and_slope(&self, u: F64x8) -> (F64x8, F64x8) {
        let x = u * self.inv_beta;
        let decay = F64x8::select(
            x.gt(F64x8::splat(DECAY_NEGLIGIBLE)),
            F64x8::splat(0.0),
            exp(-x),
        );
        let v = self.l0 + self.dl * u - self.beta * self.dl + self.a0 * decay;
        let d = self.dl - self.a0 * self.inv_beta * decay;
        if self.kicked == 0 {
            return (v, d);
        }
        let k = self.kick * exp(-u * self.kick_rate);
        (
            F64x8::select(self.kicked, v + k, v),
            F64x8::select(self.kicked, d - k * self.kick_rate, d),
        )
    }

    /// [`Trajectory::crossing`] for the lanes of `m` (`up` = lanes crossing upwards); other
    /// lanes' results are meaningless.
    #[inline(always)]
    fn crossing(
        &self,
        m: Mask,
        lo: F64x8,
        y_lo: F64x8,
        y_hi: F64x8,
        level: F64x8,
        up: Mask,
    ) -> F64x8 {
        let s = F64x8::splat;
        let sign = F64x8::select(up, s(1.0), s(-1.0));
        let (fa, fb) = (sign * (y_lo - level), sign * (y_hi - level));
        let already = fa.ge(s(0.0));
        let mut act = m & !already;
        // The scalar `clamp(lo, 1.0)` asserts lo ≤ 1; so does this (with its panic).
        assert_clamp_bounds(act, lo, 1.0);
        let mut u = (lo + (s(1.0) - lo) * -fa / (fb - fa)).clamp(lo, s(1.0));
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
            u = F64x8::select(act, next.clamp(lo, s(1.0)), u);
            act &= !(newton.abs() * self.h_us).lt(s(NEWTON_DONE_US));
        }
        assert_clamp_bounds(m & !already, lo, LAST_CROSSING_U);
        F64x8::select(already, lo, u.clamp(lo, s(LAST_CROSSING_U)))
    }
}

/// Panics, as the scalar path's `lo.clamp(·, hi)` would, if some lane of `m` has `lo > hi`
/// or a NaN `lo` (never seen: lo is a time inside the step).
#[inline(always)]
fn assert_clamp_bounds(m: Mask, lo: F64x8, hi: f64) {
    let bad = m & !lo.le(F64x8::splat(hi));
    if bad != 0 {
        // The scalar call, so the panic (and its message) is the same.
        let lo = lo.to_array()[bad.trailing_zeros() as usize];
        let _ = lo.clamp(lo, hi);
    }
}

/// The per-lane inputs of one group of up to eight deferred lanes.
struct Lanes8 {
    /// Slots.
    q: [usize; LANES],
    /// Valid lanes (a last group may have fewer than eight).
    valid: Mask,
    traj: Trajectories,
    rem_us: F64x8,
    theta_on: F64x8,
    theta_off: F64x8,
    /// Refractory period in steps (refractory_us / h_us).
    refractory_h: F64x8,
    residual: F64x8,
    reference: F64x8,
    last_event_us: F64x8,
    x: [u16; LANES],
    y: [u16; LANES],
}

impl PixelState {
    /// [`PixelState::run_deferred`] eight lanes at a time (see the module doc).
    ///
    /// # Safety
    /// The CPU must have AVX-512F.
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn run_deferred_avx512(
        &mut self,
        p: &StepParams,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let deferred = core::mem::take(&mut self.deferred);
        let mut chunks = deferred.chunks(LANES).peekable();
        while let Some(chunk) = chunks.next() {
            if let Some(next) = chunks.peek() {
                for d in *next {
                    if let Some(cell) = self.cells.get(d.q as usize) {
                        prefetch(cell);
                    }
                }
            }
            let lanes = self.gather_lanes(p, chunk);
            self.lanes8_events(p, &lanes, out, counts);
        }
        self.deferred = deferred;
        self.deferred.clear();
    }

    /// The inputs of up to eight deferred lanes, transposed into lanes (unused lanes repeat
    /// the first, so they compute harmless values, and are masked off).
    #[inline(always)]
    fn gather_lanes(&self, p: &StepParams, chunk: &[DeferredLane]) -> Lanes8 {
        let mut f = [[0f64; LANES]; 14];
        let mut q = [0usize; LANES];
        let (mut x, mut y) = ([0u16; LANES], [0u16; LANES]);
        let mut kicked: Mask = 0;
        for lane in 0..LANES {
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
        let l = |k: usize| F64x8::new(f[k]);
        Lanes8 {
            q,
            valid: ((1u32 << chunk.len().min(LANES)) - 1) as Mask,
            traj: Trajectories {
                l0: l(0),
                dl: l(1),
                beta: l(2),
                inv_beta: l(3),
                a0: l(4),
                kick: l(5),
                alpha: l(6),
                kicked,
                kick_rate: F64x8::splat(t0.kick_rate),
                kick_decay: F64x8::splat(t0.kick_decay),
                h_us: F64x8::splat(t0.h_us),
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
    fn lanes8_events(
        &mut self,
        p: &StepParams,
        g: &Lanes8,
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let s = F64x8::splat;
        let tr = &g.traj;
        let mut u = s(0.0);
        let mut reference = g.reference;
        let mut y_u = tr.l0 - tr.beta * tr.dl + tr.a0 + tr.kick;
        let releasing = g.valid & g.rem_us.gt(s(0.0));
        if releasing != 0 {
            // While refractory, `reference` holds the signed residual of the last event.
            u = F64x8::select(releasing, (g.rem_us / tr.h_us).min(s(1.0)), u);
            y_u = F64x8::select(releasing, tr.y(u), y_u);
            reference = F64x8::select(releasing, y_u - reference, reference);
        }
        let y_end = tr.y_end();
        let mut emitted = s(0.0);
        let mut rem_after = s(0.0);
        let mut last_event_us = g.last_event_us;
        let mut active = g.valid;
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
                reference = F64x8::select(capped, y_end, reference);
                active &= !capped;
            }
            if active == 0 {
                break;
            }
            let level = F64x8::select(on, reference + g.theta_on, reference - g.theta_off);
            let uc = tr.crossing(active, u, y_u, y_end, level, on);
            let t_us = s(p.t0_us) + uc * tr.h_us;
            let times = t_us.to_array();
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
            emitted = F64x8::select(active, emitted + s(1.0), emitted);
            last_event_us = F64x8::select(active, t_us, last_event_us);
            let release = uc + g.refractory_h;
            let left = g.residual * F64x8::select(on, g.theta_on, -g.theta_off);
            let done = active & release.ge(s(1.0));
            rem_after = F64x8::select(done, (release - s(1.0)) * tr.h_us, rem_after);
            reference = F64x8::select(done, left, reference);
            active &= !done;
            if active != 0 {
                u = F64x8::select(active, release, u);
                y_u = F64x8::select(active, tr.y(u), y_u);
                reference = F64x8::select(active, y_u - left, reference);
            }
        }
        let (reference, rem_after, last_event_us) = (
            reference.to_array(),
            rem_after.to_array(),
            last_event_us.to_array(),
        );
        for lane in 0..g.valid.count_ones() as usize {
            let q = g.q[lane];
            self.cells[q].last_event_us = last_event_us[lane];
            self.set_reference(q, reference[lane] as f32, rem_after[lane] as f32);
        }
    }
}

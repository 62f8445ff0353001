//! The scalar path of a pixel the vector pass flagged: release from refractory, each threshold
//! crossing located on the exact trajectory, event emission and the refractory period after it.

use crate::events::{Event, Polarity, WIDTH};
use crate::sim::exp::exp;

use super::{IntegratorCounts, LANES, MAX_EVENTS_PER_PIXEL_STEP, PixelState, StepParams};

/// A lane the vector pass found crossing or leaving its refractory period: what its scalar path
/// needs, so it can run after the pass (a group's scalar path only touches that group's slots,
/// and the pass never reads them again in the same step, so deferring changes nothing).
#[derive(Debug, Clone, Copy)]
pub(super) struct DeferredLane {
    pub(super) q: u32,
    pub(super) lp0: f32,
    pub(super) l0: f32,
    pub(super) l1: f32,
    pub(super) beta: f32,
    pub(super) alpha: f32,
    pub(super) rem_us: f32,
}

/// How many deferred lanes ahead the scalar path prefetches their cells.
pub(super) const PREFETCH_AHEAD: usize = 8;

/// Asks the cache for `value` ahead of use (no effect where there is no prefetch instruction).
#[inline(always)]
pub(super) fn prefetch<T>(value: &T) {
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

/// The lanes (0..8) whose bits are set in `bits`, lowest first: only the set bits are visited,
/// since a test per lane would be a branch the predictor cannot learn.
#[inline(always)]
fn set_lanes(bits: u32) -> impl Iterator<Item = usize> {
    let mut rest = bits & ((1 << LANES) - 1);
    core::iter::from_fn(move || {
        (rest != 0).then(|| {
            let lane = rest.trailing_zeros() as usize;
            rest &= rest - 1;
            lane
        })
    })
}

/// Queues the lanes in `bits` of the group at `o` for the scalar path; `v` = the group's lp0,
/// l0, l1, β and α, `rem` its refractory times at the step start.
#[inline(never)]
pub(super) fn defer_lanes(
    deferred: &mut Vec<DeferredLane>,
    o: usize,
    bits: u32,
    v: [[f32; LANES]; 5],
    rem: [f32; LANES],
) {
    let [lp0, l0, l1, beta, alpha] = v;
    for lane in set_lanes(bits) {
        deferred.push(DeferredLane {
            q: (o + lane) as u32,
            lp0: lp0[lane],
            l0: l0[lane],
            l1: l1[lane],
            beta: beta[lane],
            alpha: alpha[lane],
            rem_us: rem[lane],
        });
    }
}

impl PixelState {
    /// The scalar path of every lane the vector pass deferred, in slot order, prefetching the
    /// cells [`PREFETCH_AHEAD`] lanes ahead.
    pub(super) fn run_deferred(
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

    /// The scalar path of the lanes in `bits` of the group at `o`, at once (sub-steps: the next
    /// sub-step needs the result); `v` = the group's lp0, l0, l1, β and α, `rem` its refractory
    /// times at the step start.
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    pub(super) fn lanes_events(
        &mut self,
        o: usize,
        p: &StepParams,
        bits: u32,
        v: [[f32; LANES]; 5],
        rem: [f32; LANES],
        out: &mut Vec<Event>,
        counts: &mut IntegratorCounts,
    ) {
        let [lp0, l0, l1, beta, alpha] = v;
        for lane in set_lanes(bits) {
            let q = o + lane;
            let (lp0, l0, l1, beta, alpha) =
                (lp0[lane], l0[lane], l1[lane], beta[lane], alpha[lane]);
            let traj = Trajectory::of_lane(p, lp0, l0, l1, beta, alpha, self.coupling[q]);
            self.lane_events(q, p, &traj, rem[lane] as f64, out, counts);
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
pub(super) struct Trajectory {
    pub(super) l0: f64,
    pub(super) dl: f64,
    pub(super) beta: f64,
    /// 1/β.
    pub(super) inv_beta: f64,
    pub(super) a0: f64,
    pub(super) kick: f64,
    pub(super) kick_rate: f64,
    /// e^(−1/β).
    pub(super) alpha: f64,
    /// e^(−h/τ_kick).
    pub(super) kick_decay: f64,
    /// Step length, µs.
    pub(super) h_us: f64,
}

/// A Newton correction (µs) below which a crossing time is final.
pub(super) const NEWTON_DONE_US: f64 = 0.1;
/// Distance of the signal from a level (ln units) at which a crossing time is final.
pub(super) const LEVEL_DONE: f64 = 1e-6;
/// Most Newton steps of a crossing.
pub(super) const NEWTON_STEPS: usize = 3;
/// Decay exponent u/β beyond which e^(−u/β) (< 1e-13) is taken as 0.
pub(super) const DECAY_NEGLIGIBLE: f64 = 30.0;
/// Latest crossing time, as a fraction of the step (keeps an event inside its step).
pub(super) const LAST_CROSSING_U: f64 = 1.0 - 1e-9;

impl Trajectory {
    /// The trajectory of a lane with output `lp0` at the step start, input from `l0` to `l1`,
    /// cutoff `beta` = τ/h and `alpha` = e^(−1/β), transient coupling `coupling`.
    #[inline]
    pub(super) fn of_lane(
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
        let decay = if x > DECAY_NEGLIGIBLE { 0.0 } else { exp(-x) };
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
        let decay = if x > DECAY_NEGLIGIBLE { 0.0 } else { exp(-x) };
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
        // `lo` is at most 1 by construction (a release time inside the step); the bounds are
        // nevertheless ordered explicitly, because `f64::clamp` panics on lo > hi.
        let lo_1 = lo.min(1.0);
        let mut u = (lo + (1.0 - lo) * (-fa) / (fb - fa)).clamp(lo_1, 1.0);
        for _ in 0..NEWTON_STEPS {
            let (v, d) = self.y_and_slope(u);
            let f = v - level;
            if f.abs() < LEVEL_DONE || d == 0.0 {
                break;
            }
            let newton = f / d;
            let next = u - newton;
            if !next.is_finite() {
                break;
            }
            u = next.clamp(lo_1, 1.0);
            // Newton converges quadratically: after a correction of under NEWTON_DONE_US the
            // error left is orders of magnitude below the 1 µs timestamp resolution.
            if newton.abs() * self.h_us < NEWTON_DONE_US {
                break;
            }
        }
        // A release within 1e-9 of the step end (or exactly at it) can put `lo` past the last
        // crossing time; the event then goes at that time, < 1 ps before its release.
        u.clamp(lo.min(LAST_CROSSING_U), LAST_CROSSING_U)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// y(u) = u − 0.001 (no decay term, no kick) over a 2 ms step.
    fn ramp() -> Trajectory {
        Trajectory {
            l0: 0.0,
            dl: 1.0,
            beta: 1e-3,
            inv_beta: 1e3,
            a0: 0.0,
            kick: 0.0,
            kick_rate: 0.0,
            alpha: 0.0,
            kick_decay: 0.0,
            h_us: 2000.0,
        }
    }

    #[test]
    fn set_lanes_visits_the_set_bits_of_a_group_lowest_first() {
        assert_eq!(set_lanes(0b1010_0101).collect::<Vec<_>>(), [0, 2, 5, 7]);
        assert_eq!(set_lanes(0).count(), 0);
        assert_eq!(
            set_lanes(0x1FF).count(),
            8,
            "bits above the group's 8 lanes are ignored"
        );
    }

    #[test]
    fn crossing_is_found_on_the_exact_trajectory() {
        let t = ramp();
        let u = t.crossing(0.0, t.y(0.0), t.y_end(), 0.499, true);
        assert!((u - 0.5).abs() < 1e-9, "{u}");
        assert_eq!(t.crossing(0.2, t.y(0.2), t.y_end(), 0.1, true), 0.2);
    }

    #[test]
    fn a_release_at_the_step_end_does_not_panic_and_stays_inside_the_step() {
        let t = ramp();
        for lo in [1.0 - 1e-10, 1.0] {
            let level = t.y(lo) + 1e-13;
            let u = t.crossing(lo, t.y(lo), t.y_end() + 1e-12, level, true);
            assert_eq!(u, LAST_CROSSING_U, "lo = {lo}");
        }
    }
}

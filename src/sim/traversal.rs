//! One drive along the route: the speed profile (with stops) that gives the ground-truth
//! position at every timestamp, and the slow lighting flicker of the corridor lamps.

use super::rng::Rng;

/// How the camera's speed varies during a traversal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum SpeedProfile {
    /// Exactly the nominal speed from t = 0 to the route end (calibration, tests).
    Constant,
    /// A robot's drive: cruise segments of 2–6 s at 80–120 % of nominal speed, ramps at
    /// 0.4 m/s², and stops of 1–3 s (about one every 25 s), all drawn from the noise seed.
    #[default]
    Varied,
}

/// Acceleration of speed changes in the varied profile, m/s².
pub const ACCEL_MPS2: f64 = 0.4;

/// One phase of constant acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Phase {
    t0_s: f64,
    s0_m: f64,
    v0_mps: f64,
    a_mps2: f64,
}

/// The ground-truth motion of one traversal: position along the route at any time.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    phases: Vec<Phase>,
    end_s: f64,
    end_m: f64,
}

impl Trajectory {
    /// A drive from `start_m` to `end_m` at nominal `speed_mps` (> 0), varied by `profile`
    /// with randomness from `rng`.
    pub fn new(
        start_m: f64,
        end_m: f64,
        speed_mps: f64,
        profile: SpeedProfile,
        rng: &mut Rng,
    ) -> Self {
        let mut b = Builder {
            phases: Vec::new(),
            t: 0.0,
            s: start_m,
            v: 0.0,
            end_m,
        };
        match profile {
            SpeedProfile::Constant => {
                b.v = speed_mps;
                b.cruise(f64::INFINITY);
            }
            SpeedProfile::Varied => {
                let mut first = true;
                while b.s < end_m {
                    if !first && rng.chance(0.15) {
                        b.ramp_to(0.0);
                        b.cruise(rng.range(1.0, 3.0));
                    }
                    first = false;
                    b.ramp_to(speed_mps * rng.range(0.8, 1.2));
                    b.cruise(rng.range(2.0, 6.0));
                }
            }
        }
        let end_s = b.t;
        Self {
            phases: b.phases,
            end_s,
            end_m,
        }
    }

    /// Position along the route at `t_us`, metres (the route end once reached).
    pub fn position_m(&self, t_us: u64) -> f64 {
        let t = t_us as f64 * 1e-6;
        if t >= self.end_s {
            return self.end_m;
        }
        let i = self
            .phases
            .partition_point(|p| p.t0_s <= t)
            .saturating_sub(1);
        match self.phases.get(i) {
            Some(p) => {
                let d = t - p.t0_s;
                (p.s0_m + p.v0_mps * d + 0.5 * p.a_mps2 * d * d).min(self.end_m)
            }
            None => self.end_m,
        }
    }

    /// Speed at `t_us`, m/s.
    pub fn speed_mps(&self, t_us: u64) -> f64 {
        let t = t_us as f64 * 1e-6;
        if t >= self.end_s {
            return 0.0;
        }
        let i = self
            .phases
            .partition_point(|p| p.t0_s <= t)
            .saturating_sub(1);
        self.phases
            .get(i)
            .map(|p| p.v0_mps + p.a_mps2 * (t - p.t0_s))
            .unwrap_or(0.0)
    }

    /// Camera time at which the route end is reached, µs.
    pub fn end_us(&self) -> u64 {
        (self.end_s * 1e6).ceil() as u64
    }
}

struct Builder {
    phases: Vec<Phase>,
    t: f64,
    s: f64,
    v: f64,
    end_m: f64,
}

impl Builder {
    /// Adds a phase of acceleration `a` lasting `dur` s, cut short where the route ends.
    fn phase(&mut self, a: f64, dur: f64) {
        if self.s >= self.end_m || dur <= 0.0 {
            return;
        }
        let remaining = self.end_m - self.s;
        // Time to cover `remaining` in this phase (solve s = v t + a t²/2).
        let t_end = if a.abs() < 1e-12 {
            if self.v > 0.0 {
                remaining / self.v
            } else {
                f64::INFINITY
            }
        } else {
            let disc = self.v * self.v + 2.0 * a * remaining;
            if disc >= 0.0 {
                let r = (-self.v + disc.sqrt()) / a;
                if r > 0.0 { r } else { f64::INFINITY }
            } else {
                f64::INFINITY
            }
        };
        let d = dur.min(t_end);
        self.phases.push(Phase {
            t0_s: self.t,
            s0_m: self.s,
            v0_mps: self.v,
            a_mps2: a,
        });
        self.t += d;
        self.s = if d >= t_end {
            self.end_m
        } else {
            self.s + self.v * d + 0.5 * a * d * d
        };
        self.v = (self.v + a * d).max(0.0);
    }

    fn ramp_to(&mut self, v: f64) {
        let dv = v - self.v;
        let a = ACCEL_MPS2.copysign(dv);
        self.phase(a, dv.abs() / ACCEL_MPS2);
        self.v = v;
    }

    fn cruise(&mut self, dur: f64) {
        self.phase(0.0, dur);
    }
}

/// Slow brightness variation of the corridor lamps (log-intensity offset common to all pixels):
/// three sinusoids of 0.5–2 % amplitude at 0.05–0.5 Hz, plus an optional mains flicker at
/// 100 Hz (amplitude 0 by default: LED corridor lighting).
#[derive(Debug, Clone, PartialEq)]
pub struct Lighting {
    terms: [(f64, f64, f64); 3],
    mains_amplitude: f64,
}

impl Lighting {
    /// Lighting drawn from `rng`; `mains_amplitude` is the 100 Hz ripple in ln units.
    pub fn new(rng: &mut Rng, enabled: bool, mains_amplitude: f64) -> Self {
        let mut term = || {
            let amp = if enabled { rng.range(0.005, 0.02) } else { 0.0 };
            (
                amp,
                rng.range(0.05, 0.5),
                rng.range(0.0, core::f64::consts::TAU),
            )
        };
        Self {
            terms: [term(), term(), term()],
            mains_amplitude,
        }
    }

    /// Log-intensity offset at `t_us`, ln units.
    pub fn log_offset(&self, t_us: f64) -> f64 {
        let t = t_us * 1e-6;
        let slow: f64 = self
            .terms
            .iter()
            .map(|&(a, f, ph)| a * (core::f64::consts::TAU * f * t + ph).sin())
            .sum();
        slow + self.mains_amplitude * (core::f64::consts::TAU * 100.0 * t).sin()
    }

    /// Largest |offset| possible, ln units.
    pub fn max_abs_offset(&self) -> f64 {
        self.terms.iter().map(|t| t.0).sum::<f64>() + self.mains_amplitude.abs()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_profile_is_exact() {
        let t = Trajectory::new(5.0, 25.0, 2.0, SpeedProfile::Constant, &mut Rng::new(1));
        assert_eq!(t.position_m(0), 5.0);
        assert!((t.position_m(1_500_000) - 8.0).abs() < 1e-9);
        assert_eq!(t.position_m(20_000_000), 25.0);
        assert_eq!(t.end_us(), 10_000_000);
        assert_eq!(t.speed_mps(1_000), 2.0);
    }

    #[test]
    fn varied_profile_reaches_the_end_monotonically_with_stops() {
        let t = Trajectory::new(0.0, 100.0, 1.0, SpeedProfile::Varied, &mut Rng::new(3));
        let mut last = 0.0;
        let mut stopped_ms = 0;
        for ms in 0..t.end_us() / 1000 {
            let p = t.position_m(ms * 1000);
            assert!(p >= last - 1e-9, "{ms} ms: {p} < {last}");
            if t.speed_mps(ms * 1000) < 1e-6 {
                stopped_ms += 1;
            }
            last = p;
        }
        assert!((t.position_m(t.end_us()) - 100.0).abs() < 1e-9);
        let dur = t.end_us() as f64 * 1e-6;
        assert!(dur > 80.0 && dur < 160.0, "{dur} s");
        assert!(stopped_ms > 500, "stops: {stopped_ms} ms");
        // Another noise seed drives differently.
        let u = Trajectory::new(0.0, 100.0, 1.0, SpeedProfile::Varied, &mut Rng::new(4));
        assert_ne!(t, u);
    }

    #[test]
    fn lighting_is_small_and_bounded() {
        let l = Lighting::new(&mut Rng::new(9), true, 0.0);
        let m = l.max_abs_offset();
        assert!(m > 0.0 && m <= 0.06);
        for k in 0..1000 {
            assert!(l.log_offset(k as f64 * 7_000.0).abs() <= m + 1e-12);
        }
        assert_eq!(
            Lighting::new(&mut Rng::new(9), false, 0.0).max_abs_offset(),
            0.0
        );
    }
}

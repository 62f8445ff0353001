//! A built-in synthetic [`EventSource`]: a bar sweeping across the sensor at a set event rate,
//! so the emulated camera works standalone (the bias-aware simulator plugs in instead).

use crate::davis346::bias::{BiasAddress, BiasSet};
use crate::events::{Event, HEIGHT, Polarity, WIDTH};
use crate::source::EventSource;

/// Highest event rate of the [`SyntheticSource`], events/s: the DAVIS346's maximum event
/// bandwidth (12 M events/s, iniVation's datasheet), so the emulated camera never produces more
/// than the real one could. Higher configured rates are clamped to it.
pub const MAX_RATE_HZ: u64 = 12_000_000;

/// Settings of the [`SyntheticSource`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticConfig {
    /// Events per second of camera time (events are evenly spaced in time), at most
    /// [`MAX_RATE_HZ`] (higher values are clamped to it).
    pub rate_hz: u64,
    /// Horizontal speed of the bar, pixels per second.
    pub bar_speed_px_per_s: f64,
    /// Width of the bar, pixels (events fall uniformly inside it).
    pub bar_width_px: u16,
    /// Seed of the pseudo-random pixel choice.
    pub seed: u64,
}

impl Default for SyntheticConfig {
    /// 1 M events/s, a 12-pixel bar crossing the sensor in about a second.
    fn default() -> Self {
        Self {
            rate_hz: 1_000_000,
            bar_speed_px_per_s: 346.0,
            bar_width_px: 12,
            seed: 0x5EED_DA15,
        }
    }
}

/// A vertical bar moving right (wrapping around): ON events on its leading half, OFF on its
/// trailing half, rows uniform. Deterministic for a given config. It records the bias words it
/// is told about ([`SyntheticSource::biases`]) but its output does not depend on them.
#[derive(Debug, Clone)]
pub struct SyntheticSource {
    config: SyntheticConfig,
    next: u64,
    rng: u64,
    biases: BiasSet,
    bias_updates: u64,
}

impl SyntheticSource {
    /// A source with `config` (its rate clamped to [`MAX_RATE_HZ`]).
    pub fn new(mut config: SyntheticConfig) -> Self {
        config.rate_hz = config.rate_hz.min(MAX_RATE_HZ);
        Self {
            config,
            next: 0,
            rng: config.seed | 1,
            biases: BiasSet::libcaer_defaults(),
            bias_updates: 0,
        }
    }

    /// The bias words applied so far (starting from libcaer's defaults).
    pub fn biases(&self) -> &BiasSet {
        &self.biases
    }

    /// Number of [`EventSource::apply_bias`] calls received.
    pub fn bias_updates(&self) -> u64 {
        self.bias_updates
    }

    /// Camera time of event `k`, µs.
    #[inline]
    fn time_of(&self, k: u64) -> u64 {
        ((k as u128 * 1_000_000) / self.config.rate_hz.max(1) as u128) as u64
    }

    #[inline]
    fn next_random(&mut self) -> u64 {
        // xorshift64*: fast, deterministic, good enough for pixel positions.
        let mut x = self.rng;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.rng = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

impl EventSource for SyntheticSource {
    fn produce(&mut self, until_us: u64, out: &mut Vec<Event>) -> bool {
        if self.config.rate_hz == 0 {
            return true;
        }
        let width = self.config.bar_width_px.max(1) as u64;
        loop {
            let t = self.time_of(self.next);
            if t >= until_us {
                return true;
            }
            let r = self.next_random();
            let bar_x = (t as f64 * self.config.bar_speed_px_per_s * 1e-6) as u64;
            let offset = (r >> 40) % width;
            let x = ((bar_x + offset) % WIDTH as u64) as u16;
            let y = ((r >> 16) % HEIGHT as u64) as u16;
            let polarity = if offset * 2 >= width {
                Polarity::On
            } else {
                Polarity::Off
            };
            out.push(Event::new(t, x, y, polarity));
            self.next += 1;
        }
    }

    fn apply_bias(&mut self, _t_us: u64, bias: BiasAddress, word: u16) {
        // A word the set refuses is still counted; the set keeps the last legal one.
        let _ = self.biases.set_word(bias, word);
        self.bias_updates += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_is_clamped_to_the_sensor_maximum() {
        let mut s = SyntheticSource::new(SyntheticConfig {
            rate_hz: u64::MAX,
            ..Default::default()
        });
        let mut ev = Vec::new();
        assert!(s.produce(1_000, &mut ev));
        assert_eq!(ev.len() as u64, MAX_RATE_HZ / 1_000);
    }

    #[test]
    fn rate_and_bounds() {
        let mut s = SyntheticSource::new(SyntheticConfig {
            rate_hz: 2_000_000,
            ..Default::default()
        });
        let mut ev = Vec::new();
        assert!(s.produce(10_000, &mut ev));
        assert_eq!(ev.len(), 20_000);
        assert!(ev.windows(2).all(|w| w[0].t_us <= w[1].t_us));
        assert!(
            ev.iter()
                .all(|e| e.x < WIDTH && e.y < HEIGHT && e.t_us < 10_000)
        );
        let n = ev.len();
        s.produce(10_000, &mut ev);
        assert_eq!(ev.len(), n, "no event twice");
        s.produce(10_001, &mut ev);
        assert_eq!(ev.len(), n + 2);
    }

    #[test]
    fn deterministic() {
        let run = || {
            let mut s = SyntheticSource::new(SyntheticConfig::default());
            let mut ev = Vec::new();
            s.produce(5_000, &mut ev);
            ev
        };
        assert_eq!(run(), run());
    }
}

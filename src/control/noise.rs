//! A spatio-temporal correlation noise estimate, the measurement jAER's LimitNoise goal needs.
//!
//! An event counts as *signal* when at least `must_be_correlated` of its 8 neighbours fired
//! within the last `correlation_us`; otherwise it counts as *noise* (isolated background
//! activity). Defaults follow jAER 1.9.5's SpatioTemporalCorrelationFilter as used by
//! DVSBiasController: 25 ms, 5 of 8 neighbours (a strict test: in sparse scenes many signal
//! events count as noise, as they would in jAER). The pixel's own earlier events do not count, so
//! a hot pixel stays noise.
//!
//! The per-pixel timestamp map (89,960 × 8 bytes) is allocated once, at construction; feeding
//! events does not allocate. Cost: 9 map reads per event.

use crate::events::{Event, HEIGHT, PIXELS, WIDTH};

const NEVER: u64 = u64::MAX;

/// Counts noise events in a stream by spatio-temporal correlation.
#[derive(Debug, Clone)]
pub struct CorrelationNoiseEstimator {
    last_us: Vec<u64>,
    correlation_us: u64,
    must_be_correlated: u8,
    noise: u64,
    seen: u64,
}

impl CorrelationNoiseEstimator {
    /// jAER's defaults: 25 ms correlation time, 5 correlated neighbours.
    pub fn new() -> Self {
        Self::with_params(25_000, 5)
    }

    /// Correlation time `correlation_us` µs; `must_be_correlated` of 8 neighbours (clamped to
    /// 1..=8).
    pub fn with_params(correlation_us: u64, must_be_correlated: u8) -> Self {
        Self {
            last_us: vec![NEVER; PIXELS],
            correlation_us,
            must_be_correlated: must_be_correlated.clamp(1, 8),
            noise: 0,
            seen: 0,
        }
    }

    /// Classifies `events` (time-ordered) and remembers them for the next ones.
    pub fn feed(&mut self, events: &[Event]) {
        for e in events {
            self.seen += 1;
            if e.x >= WIDTH || e.y >= HEIGHT {
                // Off-array coordinates cannot be correlated: count them as noise.
                self.noise += 1;
                continue;
            }
            if self.correlated_neighbours(e) < self.must_be_correlated {
                self.noise += 1;
            }
            if let Some(slot) = self.last_us.get_mut(e.pixel_index()) {
                *slot = e.t_us;
            }
        }
    }

    fn correlated_neighbours(&self, e: &Event) -> u8 {
        let (x, y) = (e.x as i32, e.y as i32);
        let mut n = 0u8;
        for dy in -1..=1i32 {
            for dx in -1..=1i32 {
                let (nx, ny) = (x + dx, y + dy);
                if (dx == 0 && dy == 0)
                    || nx < 0
                    || ny < 0
                    || nx >= WIDTH as i32
                    || ny >= HEIGHT as i32
                {
                    continue;
                }
                let last = self.last_us[ny as usize * WIDTH as usize + nx as usize];
                // A timestamp from the future (after a reset) is not a correlation.
                if last != NEVER && e.t_us >= last && e.t_us - last <= self.correlation_us {
                    n += 1;
                }
            }
        }
        n
    }

    /// Noise events counted since the last call, and resets the count.
    pub fn take_noise(&mut self) -> u64 {
        core::mem::take(&mut self.noise)
    }

    /// Events classified since construction.
    pub fn seen(&self) -> u64 {
        self.seen
    }
}

impl Default for CorrelationNoiseEstimator {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Polarity;

    #[test]
    fn isolated_events_are_noise_and_clustered_ones_signal() {
        let mut n = CorrelationNoiseEstimator::with_params(25_000, 2);
        // Isolated events far apart in space.
        let isolated: Vec<Event> = (0..10)
            .map(|i| Event::new(i * 1000, (i * 30) as u16, 100, Polarity::On))
            .collect();
        n.feed(&isolated);
        assert_eq!(n.take_noise(), 10);
        // A 3×3 block firing in quick succession: the centre, fired last, sees 8 neighbours.
        let mut block = Vec::new();
        for (k, (dx, dy)) in (-1..=1)
            .flat_map(|dy| (-1..=1).map(move |dx| (dx, dy)))
            .filter(|&d| d != (0, 0))
            .enumerate()
        {
            block.push(Event::new(
                20_000 + k as u64,
                (200 + dx) as u16,
                (50 + dy) as u16,
                Polarity::Off,
            ));
        }
        block.push(Event::new(20_100, 200, 50, Polarity::Off));
        n.feed(&block);
        // First two ring events have < 2 correlated neighbours; the centre has 8.
        let noise = n.take_noise();
        assert!((2..9).contains(&noise), "noise {noise}");
        assert_eq!(n.seen(), 19);
    }

    #[test]
    fn correlation_expires_and_future_stamps_do_not_count() {
        let mut n = CorrelationNoiseEstimator::with_params(1_000, 1);
        n.feed(&[Event::new(10_000, 10, 10, Polarity::On)]);
        n.take_noise();
        n.feed(&[Event::new(10_500, 11, 10, Polarity::On)]);
        assert_eq!(n.take_noise(), 0, "neighbour 500 µs ago");
        n.feed(&[Event::new(12_000, 12, 10, Polarity::On)]);
        assert_eq!(n.take_noise(), 1, "neighbour 1.5 ms ago");
        n.feed(&[Event::new(5, 13, 10, Polarity::On)]);
        assert_eq!(n.take_noise(), 1, "after a reset");
        n.feed(&[Event::new(6, 400, 10, Polarity::On)]);
        assert_eq!(n.take_noise(), 1, "off-array");
    }
}

//! [`ReplaySource`]: pre-generated events replayed in an endless loop, shifted in time by the
//! loop length each pass — how the latency benchmark sustains rates (12 M events/s) that live
//! simulation cannot. Event files are streamed by [`super::file_source::FileSource`].

use std::sync::Arc;

use crate::davis346::bias::BiasAddress;
use crate::events::Event;
use crate::source::EventSource;

/// Events of `[0, loop_us)` replayed as `[k·loop_us, (k+1)·loop_us)` for k = 0, 1, …
/// (or once, when not looping). Bias writes are counted but do not change the events: a replay
/// cannot react to the controller.
#[derive(Debug, Clone)]
pub struct ReplaySource {
    events: Arc<Vec<Event>>,
    loop_us: u64,
    looping: bool,
    pass: u64,
    next: usize,
    bias_writes: u64,
}

impl ReplaySource {
    /// Replays `events` (timestamps non-decreasing from about 0), one pass lasting `loop_us`
    /// (raised to just past the last event). `looping = false` plays them once.
    pub fn new(events: Arc<Vec<Event>>, loop_us: u64, looping: bool) -> Self {
        let last = events.last().map_or(0, |e| e.t_us + 1);
        Self {
            events,
            loop_us: loop_us.max(last).max(1),
            looping,
            pass: 0,
            next: 0,
            bias_writes: 0,
        }
    }

    /// `events` with time compressed so that they arrive at `rate_hz` events/s on average:
    /// timestamps are rescaled (the scene plays faster), the order is kept.
    pub fn compressed_to_rate(events: &[Event], rate_hz: f64) -> (Vec<Event>, u64) {
        let (Some(first), Some(last)) = (events.first(), events.last()) else {
            return (Vec::new(), 1);
        };
        let span = (last.t_us - first.t_us).max(1) as f64;
        let target_span = events.len() as f64 / rate_hz.max(1.0) * 1e6;
        let scale = (target_span / span).min(1.0);
        let out: Vec<Event> = events
            .iter()
            .map(|e| Event {
                t_us: ((e.t_us - first.t_us) as f64 * scale) as u64,
                ..*e
            })
            .collect();
        let loop_us = (target_span.ceil() as u64).max(out.last().map_or(1, |e| e.t_us + 1));
        (out, loop_us)
    }

    /// Passes started so far (0 during the first).
    pub fn passes(&self) -> u64 {
        self.pass
    }

    /// Bias writes the replay was told about (and ignored).
    pub fn bias_writes(&self) -> u64 {
        self.bias_writes
    }

    /// Length of one pass, µs.
    pub fn loop_us(&self) -> u64 {
        self.loop_us
    }
}

impl EventSource for ReplaySource {
    fn produce(&mut self, until_us: u64, out: &mut Vec<Event>) -> bool {
        loop {
            let base = self.pass * self.loop_us;
            let rest = self.events.get(self.next..).unwrap_or(&[]);
            let limit = until_us.saturating_sub(base);
            let n = rest.partition_point(|e| e.t_us < limit);
            out.extend(rest[..n].iter().map(|e| Event {
                t_us: e.t_us + base,
                ..*e
            }));
            self.next += n;
            if self.next < self.events.len() || until_us < base + self.loop_us {
                return true;
            }
            if !self.looping {
                return false;
            }
            self.pass += 1;
            self.next = 0;
        }
    }

    fn apply_bias(&mut self, _t_us: u64, _bias: BiasAddress, _word: u16) {
        self.bias_writes += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Polarity;

    #[test]
    fn loops_shifted_by_the_loop_length() {
        let ev: Vec<Event> = [0u64, 10, 20]
            .iter()
            .map(|&t| Event::new(t, 1, 2, Polarity::On))
            .collect();
        let mut r = ReplaySource::new(Arc::new(ev), 30, true);
        let mut out = Vec::new();
        assert!(r.produce(15, &mut out));
        assert!(r.produce(75, &mut out));
        let t: Vec<u64> = out.iter().map(|e| e.t_us).collect();
        assert_eq!(t, vec![0, 10, 20, 30, 40, 50, 60, 70]);
        assert_eq!(r.passes(), 2);
    }

    #[test]
    fn compression_reaches_the_rate() {
        let ev: Vec<Event> = (0..1000u64)
            .map(|i| Event::new(i * 1000, 0, 0, Polarity::Off))
            .collect();
        let (c, loop_us) = ReplaySource::compressed_to_rate(&ev, 1e6);
        assert_eq!(c.len(), 1000);
        assert!((999..=1001).contains(&loop_us), "{loop_us}");
        let mut once = ReplaySource::new(Arc::new(c), loop_us, false);
        let mut out = Vec::new();
        assert!(!once.produce(10_000, &mut out));
        assert_eq!(out.len(), 1000);
    }
}

//! Event frames: per-polarity event counts over non-overlapping time windows at 346 × 260.
//!
//! [`FrameBuilder`] builds frames incrementally from event batches (online, no allocation after
//! construction); [`reference_frames`] reproduces the reference pipeline's offline windowing
//! (t0 = first event, last incomplete window dropped, frame time = window start).

use crate::events::{Event, HEIGHT, PIXELS, Polarity, WIDTH};

/// The reference's window length: 66 ms.
pub const DEFAULT_WINDOW_US: u64 = 66_000;

/// What a pixel count does past 255.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum CountMode {
    /// Counts stop at 255 (the default: no information flips to "no events").
    #[default]
    Saturate,
    /// Counts wrap modulo 256, as the reference's uint8 frame image does (parity option:
    /// 256 events ⇒ 0).
    Wrap,
}

/// Frame-building settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameConfig {
    /// Window length, µs (non-overlapping windows).
    pub window_us: u64,
    /// Saturating or wrapping u8 counts.
    pub count_mode: CountMode,
    /// A time jump longer than this many windows skips ahead instead of emitting every empty
    /// window in between (the skipped windows are counted).
    pub max_gap_windows: u64,
}

impl Default for FrameConfig {
    fn default() -> Self {
        Self {
            window_us: DEFAULT_WINDOW_US,
            count_mode: CountMode::Saturate,
            max_gap_windows: 1000,
        }
    }
}

/// One window of per-polarity u8 event counts, row-major 260 × 346 planes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EventFrame {
    /// Window start, µs (same clock as the events).
    pub start_us: u64,
    /// Window length, µs.
    pub window_us: u64,
    /// Events counted into this frame (including those lost to saturation or wrap).
    pub events: u64,
    off: Vec<u8>,
    on: Vec<u8>,
}

impl EventFrame {
    /// An empty frame for the window starting at `start_us`.
    pub fn new(start_us: u64, window_us: u64) -> Self {
        Self {
            start_us,
            window_us,
            events: 0,
            off: vec![0; PIXELS],
            on: vec![0; PIXELS],
        }
    }

    /// OFF counts, index `y · 346 + x`.
    pub fn off(&self) -> &[u8] {
        &self.off
    }

    /// ON counts, index `y · 346 + x`.
    pub fn on(&self) -> &[u8] {
        &self.on
    }

    /// Both planes mutably (OFF, ON), e.g. for a hot-pixel filter.
    pub fn planes_mut(&mut self) -> (&mut [u8], &mut [u8]) {
        (&mut self.off, &mut self.on)
    }

    /// The count plane of `polarity`.
    pub fn plane(&self, polarity: Polarity) -> &[u8] {
        match polarity {
            Polarity::Off => &self.off,
            Polarity::On => &self.on,
        }
    }

    /// Adds one event (the caller has checked the coordinates).
    #[inline]
    fn add(&mut self, index: usize, polarity: Polarity, mode: CountMode) {
        let plane = match polarity {
            Polarity::Off => &mut self.off,
            Polarity::On => &mut self.on,
        };
        if let Some(c) = plane.get_mut(index) {
            *c = match mode {
                CountMode::Saturate => c.saturating_add(1),
                CountMode::Wrap => c.wrapping_add(1),
            };
        }
        self.events += 1;
    }

    /// Clears the counts and moves the frame to the window starting at `start_us`.
    pub fn reset(&mut self, start_us: u64) {
        self.off.fill(0);
        self.on.fill(0);
        self.events = 0;
        self.start_us = start_us;
    }

    /// Pixels with at least one OFF and ON event: (nnz OFF, nnz ON).
    pub fn nonzero_counts(&self) -> (usize, usize) {
        let nnz = |p: &[u8]| p.iter().filter(|&&v| v != 0).count();
        (nnz(&self.off), nnz(&self.on))
    }

    /// Writes the reference's uint8 frame image, shape (260, 346, 3): channel 0 = OFF counts,
    /// channel 1 = 0, channel 2 = ON counts. `out` must hold 3 · 89,960 bytes; returns false
    /// (writing nothing) when it does not.
    pub fn write_reference_image(&self, out: &mut [u8]) -> bool {
        if out.len() != 3 * PIXELS {
            return false;
        }
        for ((px, &off), &on) in out.chunks_exact_mut(3).zip(&self.off).zip(&self.on) {
            px.copy_from_slice(&[off, 0, on]);
        }
        true
    }

    /// A frame from the reference image layout (260, 346, 3) (channel 1 must be handled by the
    /// caller; it is ignored here). Returns `None` when `image` is not 3 · 89,960 bytes.
    pub fn from_reference_image(image: &[u8], start_us: u64, window_us: u64) -> Option<Self> {
        if image.len() != 3 * PIXELS {
            return None;
        }
        let mut f = Self::new(start_us, window_us);
        for ((px, off), on) in image.chunks_exact(3).zip(&mut f.off).zip(&mut f.on) {
            *off = px[0];
            *on = px[2];
        }
        f.events = f.off.iter().chain(&f.on).map(|&v| u64::from(v)).sum();
        Some(f)
    }
}

/// Counters of events the frame builder did not count, and windows it skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FrameStats {
    /// Frames emitted.
    pub frames: u64,
    /// Events counted into frames.
    pub events: u64,
    /// Events with x ≥ 346 or y ≥ 260.
    pub dropped_out_of_bounds: u64,
    /// Events older than the current window (out of order).
    pub dropped_late: u64,
    /// Empty windows not emitted because of a time jump longer than `max_gap_windows`.
    pub skipped_windows: u64,
}

/// Builds frames online: feed event batches in time order, get each window when it completes.
#[derive(Debug, Clone)]
pub struct FrameBuilder {
    config: FrameConfig,
    frame: EventFrame,
    started: bool,
    stats: FrameStats,
}

impl FrameBuilder {
    /// A builder; the first event fixes t0 (window k = [t0 + k·w, t0 + (k+1)·w)). A zero window
    /// length is raised to 1 µs.
    pub fn new(mut config: FrameConfig) -> Self {
        config.window_us = config.window_us.max(1);
        Self {
            frame: EventFrame::new(0, config.window_us),
            config,
            started: false,
            stats: FrameStats::default(),
        }
    }

    /// The settings.
    pub fn config(&self) -> FrameConfig {
        self.config
    }

    /// Counters so far.
    pub fn stats(&self) -> FrameStats {
        self.stats
    }

    /// The window being filled (incomplete).
    pub fn current(&self) -> &EventFrame {
        &self.frame
    }

    /// Counts `events`; calls `on_frame` for every window that an event proves complete (an
    /// event at or after its end), empty windows included, in order.
    pub fn push_events(&mut self, events: &[Event], mut on_frame: impl FnMut(&EventFrame)) {
        for e in events {
            if !self.started {
                self.started = true;
                self.frame.reset(e.t_us);
            }
            if e.t_us < self.frame.start_us {
                self.stats.dropped_late += 1;
                continue;
            }
            let w = self.config.window_us;
            if e.t_us - self.frame.start_us >= w {
                self.advance_to(e.t_us, &mut on_frame);
            }
            if e.x >= WIDTH || e.y >= HEIGHT {
                self.stats.dropped_out_of_bounds += 1;
                continue;
            }
            self.frame
                .add(e.pixel_index(), e.polarity, self.config.count_mode);
            self.stats.events += 1;
        }
    }

    /// Emits the current window and the empty ones up to the window holding `t_us`.
    fn advance_to(&mut self, t_us: u64, on_frame: &mut impl FnMut(&EventFrame)) {
        let w = self.config.window_us;
        let behind = (t_us - self.frame.start_us) / w;
        on_frame(&self.frame);
        self.stats.frames += 1;
        let mut emitted = 1;
        if behind > self.config.max_gap_windows {
            self.stats.skipped_windows += behind - 1;
        } else {
            while emitted < behind {
                let next = self.frame.start_us + w;
                self.frame.reset(next);
                on_frame(&self.frame);
                self.stats.frames += 1;
                emitted += 1;
            }
        }
        let start = self
            .frame
            .start_us
            .max(t_us - (t_us - self.frame.start_us) % w);
        self.frame.reset(start);
    }
}

/// The reference's offline windowing (tonic `SliceByTime`): t0 = the first event's time, window
/// k = [t0 + k·w, t0 + (k+1)·w), n = max(1, ⌊(t_last − t0 − w)/w⌋ + 1) windows (the last
/// incomplete window is dropped), frame `start_us` = window start. Events before t0 or outside
/// the sensor are skipped and counted in the returned stats.
pub fn reference_frames(
    events: &[Event],
    window_us: u64,
    count_mode: CountMode,
) -> (Vec<EventFrame>, FrameStats) {
    let w = window_us.max(1);
    let mut stats = FrameStats::default();
    let (Some(first), Some(last)) = (events.first(), events.last()) else {
        return (Vec::new(), stats);
    };
    let t0 = first.t_us;
    let span = last.t_us.saturating_sub(t0);
    let n = if span < w { 1 } else { (span - w) / w + 1 };
    let mut frames: Vec<EventFrame> = (0..n).map(|k| EventFrame::new(t0 + k * w, w)).collect();
    for e in events {
        if e.t_us < t0 {
            stats.dropped_late += 1;
            continue;
        }
        if e.x >= WIDTH || e.y >= HEIGHT {
            stats.dropped_out_of_bounds += 1;
            continue;
        }
        let k = (e.t_us - t0) / w;
        if let Some(f) = usize::try_from(k).ok().and_then(|k| frames.get_mut(k)) {
            f.add(e.pixel_index(), e.polarity, count_mode);
            stats.events += 1;
        }
    }
    stats.frames = n;
    (frames, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ev(t: u64, x: u16, y: u16, on: bool) -> Event {
        Event::new(t, x, y, if on { Polarity::On } else { Polarity::Off })
    }

    #[test]
    fn builder_emits_complete_windows_with_counts() {
        let mut b = FrameBuilder::new(FrameConfig {
            window_us: 100,
            ..FrameConfig::default()
        });
        let events = [
            ev(1000, 1, 2, true),
            ev(1050, 1, 2, true),
            ev(1099, 3, 0, false),
            ev(1100, 5, 5, true),  // opens window 2
            ev(1350, 0, 0, false), // windows 2 and 3 complete (3 empty)
        ];
        let mut got = Vec::new();
        b.push_events(&events, |f| {
            got.push((f.start_us, f.events, f.on()[2 * 346 + 1], f.off()[3]))
        });
        assert_eq!(got, vec![(1000, 3, 2, 1), (1100, 1, 0, 0), (1200, 0, 0, 0)]);
        assert_eq!(b.current().start_us, 1300);
        assert_eq!(b.stats().frames, 3);
    }

    #[test]
    fn split_batches_give_the_same_frames() {
        let events: Vec<Event> = (0..1000)
            .map(|i| ev(i * 37, (i % 346) as u16, (i % 260) as u16, i % 3 == 0))
            .collect();
        let cfg = FrameConfig {
            window_us: 1000,
            ..FrameConfig::default()
        };
        let collect = |chunks: &[&[Event]]| {
            let mut b = FrameBuilder::new(cfg);
            let mut out = Vec::new();
            for c in chunks {
                b.push_events(c, |f| out.push(f.clone()));
            }
            out
        };
        let whole = collect(&[&events]);
        let split = collect(&[&events[..1], &events[1..500], &events[500..]]);
        assert_eq!(whole, split);
        assert_eq!(whole.len(), 36);
    }

    #[test]
    fn saturate_and_wrap_modes() {
        for (mode, want) in [(CountMode::Saturate, 255u8), (CountMode::Wrap, 44)] {
            let events: Vec<Event> = (0..300)
                .map(|i| ev(i, 7, 7, false))
                .chain([ev(1000, 0, 0, true)])
                .collect();
            let mut b = FrameBuilder::new(FrameConfig {
                window_us: 1000,
                count_mode: mode,
                ..FrameConfig::default()
            });
            let mut got = None;
            b.push_events(&events, |f| got = Some((f.off()[7 * 346 + 7], f.events)));
            assert_eq!(got, Some((want, 300)));
        }
    }

    #[test]
    fn bad_events_are_counted_not_lost_silently() {
        let mut b = FrameBuilder::new(FrameConfig::default());
        b.push_events(
            &[
                ev(500, 0, 0, true),
                ev(400, 0, 0, true),
                ev(600, 346, 0, true),
                ev(700, 0, 260, false),
            ],
            |_| {},
        );
        let s = b.stats();
        assert_eq!(
            (s.events, s.dropped_late, s.dropped_out_of_bounds),
            (1, 1, 2)
        );
    }

    #[test]
    fn long_gap_is_skipped_and_counted() {
        let mut b = FrameBuilder::new(FrameConfig {
            window_us: 10,
            max_gap_windows: 5,
            count_mode: CountMode::Saturate,
        });
        let mut n = 0;
        b.push_events(&[ev(0, 0, 0, true), ev(1005, 0, 0, true)], |_| n += 1);
        assert_eq!(n, 1);
        assert_eq!(b.stats().skipped_windows, 99);
        assert_eq!(b.current().start_us, 1000);
        assert_eq!(b.current().events, 1);
    }

    #[test]
    fn reference_windowing_drops_last_incomplete_window() {
        // t0 = 10; span 250 with w = 100 ⇒ n = ⌊150/100⌋ + 1 = 2 windows; the event at 260 is dropped.
        let events = [
            ev(10, 0, 0, true),
            ev(109, 0, 0, false),
            ev(110, 1, 0, true),
            ev(260, 2, 0, true),
        ];
        let (frames, stats) = reference_frames(&events, 100, CountMode::Wrap);
        assert_eq!(frames.len(), 2);
        assert_eq!((frames[0].start_us, frames[0].events), (10, 2));
        assert_eq!((frames[1].start_us, frames[1].events), (110, 1));
        assert_eq!(stats.events, 3);
        // Shorter than one window ⇒ still one frame.
        let (frames, _) = reference_frames(&events[..2], 100, CountMode::Wrap);
        assert_eq!(frames.len(), 1);
        assert!(reference_frames(&[], 100, CountMode::Wrap).0.is_empty());
    }

    #[test]
    fn reference_image_layout_round_trip() {
        let (frames, _) = reference_frames(
            &[ev(0, 3, 1, true), ev(1, 3, 1, false), ev(2, 3, 1, false)],
            100,
            CountMode::Wrap,
        );
        let mut img = vec![9u8; 3 * PIXELS];
        assert!(frames[0].write_reference_image(&mut img));
        let i = 3 * (346 + 3);
        assert_eq!(&img[i..i + 3], &[2, 0, 1]);
        assert_eq!(img.iter().map(|&v| u32::from(v)).sum::<u32>(), 3);
        let back = EventFrame::from_reference_image(&img, 0, 100).unwrap();
        assert_eq!(back, frames[0]);
        assert!(!frames[0].write_reference_image(&mut img[1..]));
    }
}

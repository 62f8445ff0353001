//! Back-to-back event-rate windows in camera time: R = count / span.
//!
//! # How a window closes
//!
//! Windows are `window_us` long (τ = 300 ms for the paper) and back to back in **camera time**
//! (event timestamps): window k covers `[t0 + k·τ, t0 + (k+1)·τ)`, where `t0` is the timestamp of
//! the first event seen. A window closes in one of four ways ([`WindowClose`]):
//!
//! - [`WindowClose::Camera`]: the first event at or after the window's end arrives. The event is
//!   *not* counted in the closing window (the paper's half-open `[t − τ, t)`; the reference code
//!   counts it in the old window). Span = τ, so R = count / τ exactly as in the paper.
//! - [`WindowClose::Gap`]: the next event lies one or more whole windows later and the open window
//!   is empty: one report covers the whole empty stretch (span = k·τ, count 0) instead of k
//!   reports, so a burst of zero-rate windows cannot flood the controller.
//! - [`WindowClose::Deadline`]: no event closed the window by the host-clock deadline
//!   (`deadline_us` after the window opened on the host clock, default 2·τ). This keeps the
//!   control loop alive when the stream stops (dark scene, USB stall — the reference code's
//!   bug 6). R = count / (host time elapsed since the window opened). The camera time base is
//!   dropped: the next event starts a fresh window at its own timestamp.
//! - [`WindowClose::Flush`]: the caller asked ([`RateWindow::flush`]); R = count / camera span
//!   seen so far.
//!
//! # Timestamp resets and discontinuities
//!
//! An event earlier than the last one seen (a device timestamp reset, a decoder restart), or a
//! forward jump larger than `max_jump_us` (default 10 s; a corrupt timestamp, the reference code's
//! bug 5), does not close the window: the camera time already spent in the open window is carried
//! over and the window continues on the new time base (its end moves to `new t + τ − elapsed`).
//! No count is lost. Resets are detected at batch boundaries and, when a batch ends earlier than
//! it starts, inside it (linear scan, rare); a reset hidden inside a batch whose last timestamp is
//! still ≥ its first cannot be seen in O(1) — decoders start a new batch at a reset event, or
//! call [`RateWindow::note_timestamp_reset`].
//!
//! # Undercount
//!
//! Events dropped before they reached the window (decoder over budget, FPGA FIFO overflow,
//! a full ring buffer) are reported with [`RateWindow::note_dropped`]; the open window then
//! reports `dropped > 0` and [`WindowReport::undercounted`], so the controller knows its rate is
//! a lower bound.
//!
//! # Cost
//!
//! A batch that lies wholly inside the open window is counted with two comparisons (first and last
//! timestamp, batches are time-ordered); a batch straddling the end is split with a binary search.
//! No allocation, ever.

use crate::events::Event;

/// The paper's rate window τ = 300 ms, in µs.
pub const PAPER_WINDOW_US: u64 = 300_000;

/// Why a window closed (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WindowClose {
    /// An event at or after the window's end arrived; span = τ.
    Camera,
    /// An empty stretch of one or more whole windows; span = k·τ, count 0.
    Gap,
    /// Host-clock deadline passed with no closing event; span = host time elapsed.
    Deadline,
    /// Closed on request; span = camera time seen so far.
    Flush,
}

/// One closed window: what the controller sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowReport {
    /// Windows closed before this one (0 for the first).
    pub index: u64,
    /// Camera time of the window's start in µs (on the time base in force when it closed).
    pub start_us: u64,
    /// Time the rate is divided by, in µs (τ for a camera close).
    pub span_us: u64,
    /// DVS events counted in the window.
    pub count: u64,
    /// Events known to have been dropped before counting during the window.
    pub dropped: u64,
    /// Event rate in events/s: `count / span`.
    pub rate_hz: f64,
    /// Noise events/s in the window, when a noise estimate runs (the harness fills it in for
    /// controllers that ask for it, see [`crate::control::CorrelationNoiseEstimator`]).
    pub noise_rate_hz: Option<f64>,
    /// How the window closed.
    pub closed_by: WindowClose,
}

impl WindowReport {
    /// A report for a window of `span_us` µs holding `count` events (used by tests and by
    /// callers with their own counting); rate = count / span, 0 for a zero span.
    pub fn new(index: u64, start_us: u64, span_us: u64, count: u64, dropped: u64) -> Self {
        Self {
            index,
            start_us,
            span_us,
            count,
            dropped,
            rate_hz: rate_hz(count, span_us),
            noise_rate_hz: None,
            closed_by: WindowClose::Camera,
        }
    }

    /// A τ = 300 ms camera-closed window whose count makes `rate_hz` (rounded to whole events).
    pub fn at_rate(index: u64, rate_hz: f64) -> Self {
        let count = (rate_hz.max(0.0) * PAPER_WINDOW_US as f64 / 1e6).round() as u64;
        let mut r = Self::new(index, index * PAPER_WINDOW_US, PAPER_WINDOW_US, count, 0);
        // Keep the exact rate asked for: the laws are tested at exact rates.
        r.rate_hz = rate_hz.max(0.0);
        r
    }

    /// True when events were dropped before counting, so `rate_hz` is only a lower bound.
    #[inline]
    pub fn undercounted(&self) -> bool {
        self.dropped > 0
    }

    /// Camera time of the window's end in µs (`start_us + span_us`).
    #[inline]
    pub fn end_us(&self) -> u64 {
        self.start_us.saturating_add(self.span_us)
    }
}

/// Events per second of `count` events in `span_us` µs (0 when the span is 0).
#[inline]
pub fn rate_hz(count: u64, span_us: u64) -> f64 {
    if span_us == 0 {
        0.0
    } else {
        count as f64 * 1e6 / span_us as f64
    }
}

/// Result of one [`RateWindow::push`]: how many leading events were taken, and the window that
/// closed, if one did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pushed {
    /// Leading events of the slice counted into the open window (or used to close it).
    pub consumed: usize,
    /// The window that closed before the rest of the slice, if any.
    pub closed: Option<WindowReport>,
}

/// Back-to-back event-rate windows over a time-ordered event stream (see the module docs).
#[derive(Debug, Clone)]
pub struct RateWindow {
    window_us: u64,
    deadline_us: u64,
    max_jump_us: u64,
    /// Camera start of the open window on the current time base; `None` until an event fixes it.
    start_us: Option<u64>,
    /// Camera time of the open window spent on earlier time bases (before resets).
    carried_us: u64,
    last_t_us: Option<u64>,
    count: u64,
    dropped: u64,
    host_open_us: Option<u64>,
    index: u64,
    resets: u64,
}

impl RateWindow {
    /// Windows of `window_us` µs (τ), host deadline 2·τ, discontinuity threshold 10 s.
    pub fn new(window_us: u64) -> Self {
        let window_us = window_us.max(1);
        Self {
            window_us,
            deadline_us: window_us.saturating_mul(2),
            max_jump_us: 10_000_000,
            start_us: None,
            carried_us: 0,
            last_t_us: None,
            count: 0,
            dropped: 0,
            host_open_us: None,
            index: 0,
            resets: 0,
        }
    }

    /// The paper's τ = 300 ms windows.
    pub fn paper() -> Self {
        Self::new(PAPER_WINDOW_US)
    }

    /// Sets the host-clock deadline in µs after a window opens (clamped to ≥ τ).
    pub fn with_deadline_us(mut self, deadline_us: u64) -> Self {
        self.deadline_us = deadline_us.max(self.window_us);
        self
    }

    /// Sets the forward timestamp jump (µs) treated as a discontinuity rather than a gap.
    pub fn with_max_jump_us(mut self, max_jump_us: u64) -> Self {
        self.max_jump_us = max_jump_us.max(self.window_us);
        self
    }

    /// Window length τ in µs.
    #[inline]
    pub fn window_us(&self) -> u64 {
        self.window_us
    }

    /// Events counted in the open window so far.
    #[inline]
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Timestamp resets and discontinuities absorbed so far.
    #[inline]
    pub fn resets(&self) -> u64 {
        self.resets
    }

    /// Records `n` events dropped before counting; the open window will report itself
    /// undercounted.
    #[inline]
    pub fn note_dropped(&mut self, n: u64) {
        self.dropped = self.dropped.saturating_add(n);
    }

    /// The next event starts a new camera time base (the decoder saw a timestamp reset); the open
    /// window keeps its count and the camera time it has already spanned.
    pub fn note_timestamp_reset(&mut self) {
        if let (Some(start), Some(last)) = (self.start_us, self.last_t_us) {
            self.carried_us = (self.carried_us + last.saturating_sub(start)).min(self.window_us);
            self.start_us = None;
            self.last_t_us = None;
            self.resets += 1;
        }
    }

    /// Camera end of the open window, when a time base is known.
    #[inline]
    fn end_us(&self) -> Option<u64> {
        self.start_us
            .map(|s| s + self.window_us.saturating_sub(self.carried_us).max(1))
    }

    /// Counts the leading events of `events` that belong to the open window, or closes it.
    ///
    /// Call in a loop until the slice is used up (or use [`RateWindow::push_all`]); each call
    /// either consumes at least one event or closes a window, so the loop terminates.
    /// `host_now_us` is the host clock (µs, any origin) used only for the deadline.
    pub fn push(&mut self, events: &[Event], host_now_us: u64) -> Pushed {
        let (Some(first), Some(last)) = (events.first(), events.last()) else {
            return Pushed {
                consumed: 0,
                closed: None,
            };
        };
        self.host_open_us.get_or_insert(host_now_us);
        // A batch that runs backwards holds a reset: handle only the part before it now.
        if last.t_us < first.t_us {
            let split = events
                .windows(2)
                .position(|w| w[1].t_us < w[0].t_us)
                .map_or(events.len(), |i| i + 1);
            let head = self.push(&events[..split], host_now_us);
            if head.closed.is_some() || head.consumed < split {
                return head;
            }
            self.note_timestamp_reset();
            return head;
        }
        if let Some(prev) = self.last_t_us {
            let backwards = first.t_us < prev;
            let leap = first.t_us - prev.min(first.t_us) > self.max_jump_us;
            if backwards || leap {
                self.note_timestamp_reset();
            }
        }
        let start = *self.start_us.get_or_insert(first.t_us);
        let end = self.end_us().unwrap_or(start + self.window_us);
        if last.t_us < end {
            // Fast path: the whole batch is inside the open window.
            self.count += events.len() as u64;
            self.last_t_us = Some(last.t_us);
            return Pushed {
                consumed: events.len(),
                closed: None,
            };
        }
        let inside = events.partition_point(|e| e.t_us < end);
        if inside > 0 {
            self.count += inside as u64;
            self.last_t_us = events.get(inside - 1).map(|e| e.t_us);
        }
        let next_t = events.get(inside).map_or(end, |e| e.t_us);
        let closed = self.close_at(end, next_t, host_now_us);
        Pushed {
            consumed: inside,
            closed: Some(closed),
        }
    }

    /// Pushes a whole slice, calling `on_close` for every window that closes, in order.
    pub fn push_all(
        &mut self,
        mut events: &[Event],
        host_now_us: u64,
        mut on_close: impl FnMut(&WindowReport),
    ) {
        while !events.is_empty() {
            let p = self.push(events, host_now_us);
            events = events.get(p.consumed..).unwrap_or(&[]);
            if let Some(r) = p.closed {
                on_close(&r);
            }
        }
    }

    /// Closes the open window because an event at `next_t ≥ end` arrived.
    fn close_at(&mut self, end: u64, next_t: u64, host_now_us: u64) -> WindowReport {
        let start_on_base = end - self.window_us.saturating_sub(self.carried_us).max(1);
        let whole_gap = next_t >= end + self.window_us;
        let (span, next_start, how) = if whole_gap && self.count == 0 && self.dropped == 0 {
            // Merge the empty stretch into one report ending at the window holding `next_t`.
            let k = (next_t - start_on_base) / self.window_us;
            let next_start = start_on_base + k * self.window_us;
            (
                next_start - start_on_base + self.carried_us,
                next_start,
                WindowClose::Gap,
            )
        } else {
            (self.window_us, end, WindowClose::Camera)
        };
        let report = self.report(start_on_base, span, how);
        self.start_us = Some(next_start);
        self.host_open_us = Some(host_now_us);
        report
    }

    /// Closes the open window if camera time `watermark_us` has reached its end. Only for a
    /// caller that knows every event before `watermark_us` has been pushed (a simulator, or a
    /// replayed file read to its end), never for a live camera, whose late events it would
    /// misfile. The report is the one the next event would have closed ([`WindowClose::Camera`],
    /// span τ). `None` when no window is open or it ends after the watermark.
    pub fn close_through(&mut self, watermark_us: u64, host_now_us: u64) -> Option<WindowReport> {
        let end = self.end_us()?;
        (watermark_us >= end).then(|| self.close_at(end, end, host_now_us))
    }

    /// Closes the open window if the host clock has passed its deadline; call periodically
    /// (the harness calls it after every produced chunk).
    pub fn poll_deadline(&mut self, host_now_us: u64) -> Option<WindowReport> {
        let opened = *self.host_open_us.get_or_insert(host_now_us);
        let elapsed = host_now_us.saturating_sub(opened);
        if elapsed < self.deadline_us {
            return None;
        }
        let start = self.start_us.unwrap_or(self.last_t_us.unwrap_or(0));
        let report = self.report(start, elapsed, WindowClose::Deadline);
        // The camera time base is stale after a stall: the next event starts a fresh window.
        self.start_us = None;
        self.last_t_us = None;
        self.host_open_us = Some(host_now_us);
        Some(report)
    }

    /// Closes the open window now with the camera span seen so far (end of a replayed file).
    /// Returns `None` when nothing was seen in it.
    pub fn flush(&mut self) -> Option<WindowReport> {
        let start = self.start_us?;
        let seen = self.last_t_us.map_or(0, |l| l.saturating_sub(start) + 1) + self.carried_us;
        if self.count == 0 && self.dropped == 0 {
            return None;
        }
        let report = self.report(start, seen.min(self.window_us), WindowClose::Flush);
        self.start_us = None;
        self.last_t_us = None;
        Some(report)
    }

    fn report(&mut self, start_us: u64, span_us: u64, closed_by: WindowClose) -> WindowReport {
        let mut r = WindowReport::new(self.index, start_us, span_us, self.count, self.dropped);
        r.closed_by = closed_by;
        self.index += 1;
        self.count = 0;
        self.dropped = 0;
        self.carried_us = 0;
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Polarity;

    fn ev(t: u64) -> Event {
        Event::new(t, 1, 2, Polarity::On)
    }

    #[test]
    fn close_through_closes_only_a_complete_window() {
        let mut w = RateWindow::new(300_000);
        assert_eq!(w.close_through(1_000_000, 0), None, "nothing open");
        // Closes [0, 300 ms) and leaves [300, 600 ms) open with 300 events.
        assert_eq!(collect(&mut w, &evenly(0, 600_000, 1000), 0).len(), 1);
        assert_eq!(
            w.close_through(599_999, 0),
            None,
            "the watermark is short of the end"
        );
        let r = w
            .close_through(600_000, 0)
            .expect("complete at the watermark");
        assert_eq!((r.start_us, r.span_us, r.count), (300_000, 300_000, 300));
        assert_eq!(r.closed_by, WindowClose::Camera);
        assert_eq!(
            w.close_through(600_000, 0),
            None,
            "the next window has not ended"
        );
    }

    fn evenly(from_us: u64, to_us: u64, step_us: u64) -> Vec<Event> {
        (from_us..to_us).step_by(step_us as usize).map(ev).collect()
    }

    fn collect(w: &mut RateWindow, events: &[Event], host: u64) -> Vec<WindowReport> {
        let mut out = Vec::new();
        w.push_all(events, host, |r| out.push(*r));
        out
    }

    #[test]
    fn single_events_and_equal_timestamps_count_as_one_batch_would() {
        let mut w = RateWindow::new(300_000);
        assert_eq!(w.window_us(), 300_000);
        assert_eq!(RateWindow::new(0).window_us(), 1, "τ is at least 1 µs");
        for t in [0, 10, 10, 10] {
            assert!(collect(&mut w, &[ev(t)], 0).is_empty());
        }
        assert!(collect(&mut w, &[ev(20), ev(20), ev(20)], 0).is_empty());
        assert_eq!(w.count(), 7);
        assert_eq!(w.resets(), 0);
    }

    #[test]
    fn a_backwards_batch_notes_one_reset_at_its_backwards_step() {
        // Equal timestamps before the step back are not a reset; the step back is one. The
        // head ends inside the window (no close), so the reset is noted in the same call.
        let mut w = RateWindow::new(300_000);
        let batch = [ev(100), ev(100), ev(200), ev(5), ev(5)];
        assert!(collect(&mut w, &batch, 0).is_empty());
        assert_eq!(w.resets(), 1);
        assert_eq!(w.count(), 5);
    }

    #[test]
    fn a_jump_of_exactly_the_limit_is_not_a_reset() {
        let mut w = RateWindow::new(300_000).with_max_jump_us(1_000_000);
        collect(&mut w, &[ev(0)], 0);
        collect(&mut w, &[ev(1_000_000)], 0);
        assert_eq!(
            w.resets(),
            0,
            "a jump of max_jump_us is still continuous time"
        );
        collect(&mut w, &[ev(2_000_001)], 0);
        assert_eq!(w.resets(), 1, "one more µs is a discontinuity");
    }

    #[test]
    fn flush_reports_the_open_window_with_the_span_seen() {
        let mut w = RateWindow::new(300_000);
        assert_eq!(w.flush(), None, "nothing open");
        collect(&mut w, &[ev(1_000), ev(1_099)], 0);
        let r = w.flush().expect("an open window with events");
        assert_eq!((r.start_us, r.span_us, r.count), (1_000, 100, 2));
        assert_eq!(r.closed_by, WindowClose::Flush);
        assert_eq!(w.flush(), None, "flushed windows are not reported twice");
    }

    #[test]
    fn every_timestamp_reset_is_counted() {
        let mut w = RateWindow::new(300_000);
        for _ in 0..2 {
            collect(&mut w, &evenly(0, 1_000, 10), 0);
            w.note_timestamp_reset();
        }
        assert_eq!(w.resets(), 2);
        assert_eq!(
            w.count(),
            200,
            "the open window keeps its count across resets"
        );
    }

    #[test]
    fn counts_back_to_back_windows_of_tau() {
        let mut w = RateWindow::paper();
        // 1 event per 2 µs for 0.9 s = 150 000 per window = 500 kEv/s.
        let events = evenly(0, 900_001, 2);
        let reports = collect(&mut w, &events, 0);
        assert_eq!(reports.len(), 3);
        for (i, r) in reports.iter().enumerate() {
            assert_eq!(r.index, i as u64);
            assert_eq!(r.start_us, i as u64 * 300_000);
            assert_eq!(r.span_us, 300_000);
            assert_eq!(r.count, 150_000);
            assert_eq!(r.rate_hz, 5e5);
            assert_eq!(r.closed_by, WindowClose::Camera);
            assert!(!r.undercounted());
        }
        // The event at exactly 900 000 µs opened window 3.
        assert_eq!(w.count(), 1);
    }

    #[test]
    fn batch_splitting_does_not_change_counts() {
        let events = evenly(0, 1_000_000, 7);
        let mut whole = RateWindow::paper();
        let a = collect(&mut whole, &events, 0);
        let mut pieces = RateWindow::paper();
        let mut b = Vec::new();
        for chunk in events.chunks(333) {
            b.extend(collect(&mut pieces, chunk, 0));
        }
        assert_eq!(a, b);
        assert_eq!(whole.count(), pieces.count());
    }

    #[test]
    fn empty_stretch_is_one_gap_report() {
        let mut w = RateWindow::paper();
        let mut events = evenly(0, 300_000, 10);
        events.push(ev(1_000_000)); // next event 700 ms after window 0 ended
        let r = collect(&mut w, &events, 0);
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].count, 30_000);
        assert_eq!(r[0].closed_by, WindowClose::Camera);
        assert_eq!(r[1].closed_by, WindowClose::Gap);
        assert_eq!(r[1].count, 0);
        assert_eq!(r[1].start_us, 300_000);
        assert_eq!(r[1].span_us, 600_000);
        assert_eq!(r[1].rate_hz, 0.0);
        // Window 2 is [900 000, 1 200 000) and holds the late event.
        assert_eq!(w.count(), 1);
        let r = collect(&mut w, &[ev(1_200_000)], 0);
        assert_eq!(r[0].start_us, 900_000);
        assert_eq!(r[0].count, 1);
    }

    #[test]
    fn timestamp_reset_carries_the_open_window() {
        let mut w = RateWindow::paper();
        // 100 ms at 1 event / 10 µs, then the device resets to 0 and runs 250 ms more.
        let before = evenly(5_000_000, 5_100_000, 10);
        let after = evenly(0, 250_000, 10);
        assert!(collect(&mut w, &before, 0).is_empty());
        let r = collect(&mut w, &after, 0);
        assert_eq!(r.len(), 1, "closes after 300 ms of camera time in total");
        // 10 000 before (carrying 99 990 µs), then events 0..=200 000 µs of the new base.
        assert_eq!(r[0].count, 10_000 + 20_001);
        assert_eq!(r[0].span_us, 300_000);
        assert_eq!(w.resets(), 1);
    }

    #[test]
    fn reset_inside_a_batch_is_found() {
        let mut w = RateWindow::paper();
        let mut events = evenly(1_000_000, 1_100_000, 10);
        events.extend(evenly(0, 50_000, 10));
        assert!(collect(&mut w, &events, 0).is_empty());
        assert_eq!(w.count(), 15_000);
        assert_eq!(w.resets(), 1);
    }

    #[test]
    fn huge_forward_jump_is_a_discontinuity_not_a_gap() {
        let mut w = RateWindow::paper();
        assert!(collect(&mut w, &evenly(0, 100_000, 10), 0).is_empty());
        let jump = 1u64 << 32; // the reference code's reset artefact
        assert!(collect(&mut w, &evenly(jump, jump + 150_000, 10), 0).is_empty());
        let r = collect(&mut w, &[ev(jump + 210_000)], 0);
        assert_eq!(r.len(), 1);
        assert_eq!(r[0].count, 25_000);
        assert_eq!(w.resets(), 1);
    }

    #[test]
    fn deadline_closes_a_silent_window_with_host_span() {
        let mut w = RateWindow::paper();
        assert!(collect(&mut w, &evenly(0, 100_000, 100), 1_000).is_empty());
        assert_eq!(w.poll_deadline(500_000), None);
        let r = w.poll_deadline(601_000).unwrap();
        assert_eq!(r.closed_by, WindowClose::Deadline);
        assert_eq!(r.count, 1_000);
        assert_eq!(r.span_us, 600_000);
        assert!((r.rate_hz - 1_000.0 / 0.6).abs() < 1e-9);
        // Silence continues: another deadline window with no events.
        let r2 = w.poll_deadline(1_201_000).unwrap();
        assert_eq!((r2.count, r2.rate_hz), (0, 0.0));
        // Events resume at an arbitrary camera time: a fresh window starts there.
        assert!(collect(&mut w, &evenly(7_000_000, 7_200_000, 100), 1_300_000).is_empty());
        let r3 = collect(&mut w, &[ev(7_300_000)], 1_600_000);
        assert_eq!(r3[0].start_us, 7_000_000);
        assert_eq!(r3[0].count, 2_000);
    }

    #[test]
    fn drops_mark_only_their_window_undercounted() {
        let mut w = RateWindow::paper();
        w.note_dropped(42);
        let r = collect(&mut w, &evenly(0, 600_001, 1_000), 0);
        assert_eq!(r.len(), 2);
        assert!(r[0].undercounted());
        assert_eq!(r[0].dropped, 42);
        assert!(!r[1].undercounted());
    }

    #[test]
    fn a_window_with_drops_is_not_merged_into_a_gap() {
        let mut w = RateWindow::paper();
        collect(&mut w, &[ev(0)], 0);
        // Close window 0 without counting the closing event yet.
        let p = w.push(&[ev(300_000)], 0);
        assert_eq!(p.consumed, 0);
        assert_eq!(p.closed.map(|r| r.count), Some(1));
        w.note_dropped(5);
        let r = collect(&mut w, &[ev(2_000_000)], 0);
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].closed_by, WindowClose::Camera);
        assert_eq!((r[0].count, r[0].dropped, r[0].span_us), (0, 5, 300_000));
        assert_eq!(r[1].closed_by, WindowClose::Gap);
        assert_eq!((r[1].start_us, r[1].span_us), (600_000, 1_200_000));
    }

    #[test]
    fn flush_uses_the_span_seen() {
        let mut w = RateWindow::paper();
        collect(&mut w, &evenly(0, 100_000, 10), 0);
        let r = w.flush().unwrap();
        assert_eq!(r.closed_by, WindowClose::Flush);
        assert_eq!(r.span_us, 99_991);
        assert_eq!(r.count, 10_000);
        assert_eq!(w.flush(), None);
    }

    #[test]
    fn at_rate_keeps_the_exact_rate() {
        let r = WindowReport::at_rate(3, 2.4623e6);
        assert_eq!(r.rate_hz, 2.4623e6);
        assert_eq!(r.count, 738_690);
        assert_eq!(r.end_us(), 1_200_000);
    }
}

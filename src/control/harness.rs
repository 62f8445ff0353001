//! The closed loop: an [`EventSource`] feeds a [`ControlLoop`] (rate window, noise estimate,
//! controller), and its writes go back to the source through `apply_bias`.
//!
//! Time runs in chunks of `step_us` (10 ms by default) of camera time: each chunk is produced,
//! counted, and the writes of every window that closed in it land at the chunk's end (a write
//! latency of at most one chunk, about a USB round trip). The host clock of the window deadline is
//! the simulated time, so a silent source still closes windows.
//!
//! Besides the controller's own windows (300 ms, or 50 ms sub-windows for the jAER baselines),
//! the harness counts fixed 300 ms *record* windows: one [`LoopRecord`] each, with the biases in
//! force at its end and whether its rate was in the controller's band. These drive the CLI's CSV,
//! the plot and the in-band statistics, the same for every controller.

use crate::davis346::bias::BiasSet;
use crate::events::Event;
use crate::source::EventSource;

use super::window::RateWindow;
use super::{BiasWrites, ControlLoop, Controller, Decision, WindowReport};

/// One 300 ms record of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopRecord {
    /// Camera time at the record window's end, µs.
    pub t_us: u64,
    /// Event rate in the record window, events/s.
    pub rate_hz: f64,
    /// The biases on the device at the window's end.
    pub biases: BiasSet,
    /// The controller's band at that time, events/s.
    pub band_hz: Option<(f64, f64)>,
    /// The rate was inside the band (false when there is no band).
    pub in_band: bool,
}

/// Totals over a run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LoopSummary {
    /// Record windows.
    pub windows: u64,
    /// Record windows whose rate was in band.
    pub in_band: u64,
    /// Controller windows.
    pub control_windows: u64,
    /// Bias writes applied.
    pub writes: u64,
    /// Writes refused as illegal words (a controller bug; always 0 for this module's controllers).
    pub rejected_writes: u64,
    /// Events produced.
    pub events: u64,
}

impl LoopSummary {
    /// Fraction of record windows in band (0 when there were none).
    pub fn fraction_in_band(&self) -> f64 {
        if self.windows == 0 {
            0.0
        } else {
            self.in_band as f64 / self.windows as f64
        }
    }
}

/// A controller in closed loop with an event source.
pub struct ClosedLoop<S: EventSource> {
    source: S,
    control: ControlLoop,
    device: BiasSet,
    record_window: RateWindow,
    buf: Vec<Event>,
    now_us: u64,
    step_us: u64,
    summary: LoopSummary,
    started: bool,
}

impl<S: EventSource> ClosedLoop<S> {
    /// A loop of `controller` on `source`, whose device currently holds `device`.
    pub fn new(source: S, controller: Box<dyn Controller + Send>, device: BiasSet) -> Self {
        Self {
            source,
            control: ControlLoop::new(controller, device),
            device,
            record_window: RateWindow::paper(),
            buf: Vec::new(),
            now_us: 0,
            step_us: 10_000,
            summary: LoopSummary::default(),
            started: false,
        }
    }

    /// Sets the chunk length in µs (clamped to 100 µs .. 100 ms).
    pub fn with_step_us(mut self, step_us: u64) -> Self {
        self.step_us = step_us.clamp(100, 100_000);
        self
    }

    /// Swaps the controller at run time: the new one starts from the biases now on the device.
    pub fn set_controller(&mut self, controller: Box<dyn Controller + Send>) {
        // Its start-up writes are issued at the next run, like a new loop's.
        self.control = ControlLoop::new(controller, self.device);
        self.started = false;
    }

    /// The biases on the device now.
    pub fn device(&self) -> &BiasSet {
        &self.device
    }

    /// The controller.
    pub fn controller(&self) -> &dyn Controller {
        self.control.controller()
    }

    /// The source (e.g. to change the simulated scene).
    pub fn source_mut(&mut self) -> &mut S {
        &mut self.source
    }

    /// Camera time reached, µs.
    pub fn now_us(&self) -> u64 {
        self.now_us
    }

    /// Totals so far.
    pub fn summary(&self) -> LoopSummary {
        self.summary
    }

    fn apply(&mut self, writes: &BiasWrites) {
        for &(bias, word) in writes {
            if self.device.set_word(bias, word).is_ok() {
                self.source.apply_bias(self.now_us, bias, word);
                self.summary.writes += 1;
            } else {
                self.summary.rejected_writes += 1;
            }
        }
    }

    /// Runs `duration_us` µs of camera time, calling `on_record` for every 300 ms record.
    /// Returns `false` if the source ended.
    pub fn run_for(&mut self, duration_us: u64, on_record: impl FnMut(&LoopRecord)) -> bool {
        self.run_for_with_events(duration_us, on_record, |_| {})
    }

    /// As [`ClosedLoop::run_for`], and hands every produced chunk of events to `on_events`
    /// (before the controller sees it), so one pass can also build frames for place recognition.
    pub fn run_for_with_events(
        &mut self,
        duration_us: u64,
        mut on_record: impl FnMut(&LoopRecord),
        mut on_events: impl FnMut(&[Event]),
    ) -> bool {
        if !self.started {
            let w = self.control.start();
            self.control.commit(&w);
            self.apply(&w);
            self.started = true;
        }
        let until = self.now_us.saturating_add(duration_us);
        while self.now_us < until {
            let next = (self.now_us + self.step_us).min(until);
            self.buf.clear();
            let alive = self.source.produce(next, &mut self.buf);
            self.now_us = next;
            self.summary.events += self.buf.len() as u64;
            on_events(&self.buf);
            self.feed_records(&mut on_record);
            self.feed_control();
            if !alive {
                return false;
            }
        }
        true
    }

    /// Ends a run: emits the record window that ends exactly at the camera time reached, which
    /// otherwise waits for the next event (so `run_for(1.2 s)` reports four 300 ms windows, not
    /// three). Sound because the source has produced every event before `now_us`; a window
    /// that ends later stays open. Call once after the last `run_for`.
    pub fn finish(&mut self, mut on_record: impl FnMut(&LoopRecord)) {
        if let Some(r) = self.record_window.close_through(self.now_us, self.now_us) {
            self.emit_record(&r, &mut on_record);
        }
    }

    fn emit_record(&mut self, r: &WindowReport, on_record: &mut impl FnMut(&LoopRecord)) {
        Self::record(
            self.control.controller().band_hz(),
            self.device,
            &mut self.summary,
            r,
            on_record,
        );
    }

    /// Counts one record window in `summary` and hands it to `on_record`.
    fn record(
        band: Option<(f64, f64)>,
        device: BiasSet,
        summary: &mut LoopSummary,
        r: &WindowReport,
        on_record: &mut impl FnMut(&LoopRecord),
    ) {
        let in_band = band.is_some_and(|(lo, hi)| r.rate_hz >= lo && r.rate_hz <= hi);
        summary.windows += 1;
        summary.in_band += in_band as u64;
        on_record(&LoopRecord {
            t_us: r.end_us(),
            rate_hz: r.rate_hz,
            biases: device,
            band_hz: band,
            in_band,
        });
    }

    fn feed_records(&mut self, on_record: &mut impl FnMut(&LoopRecord)) {
        let band = self.control.controller().band_hz();
        let device = self.device;
        let summary = &mut self.summary;
        let mut emit = |r: &WindowReport| Self::record(band, device, summary, r, on_record);
        self.record_window
            .push_all(&self.buf, self.now_us, &mut emit);
        if let Some(r) = self.record_window.poll_deadline(self.now_us) {
            emit(&r);
        }
    }

    /// Runs the chunk through the control loop; the writes of every window that closed in it
    /// reach the source together at the chunk's end (each decision already sees the earlier
    /// ones in the loop's device view).
    fn feed_control(&mut self) {
        let mut pending = BiasWrites::new();
        let summary = &mut self.summary;
        let mut take = |d: &Decision| {
            summary.control_windows += 1;
            for &(b, w) in &d.writes {
                pending.push(b, w);
            }
            true
        };
        self.control.push(&self.buf, self.now_us, &mut take);
        self.control.poll_deadline(self.now_us, &mut take);
        self.apply(&pending);
    }
}

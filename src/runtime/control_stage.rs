//! The controller stage: event batches → [`RateWindow`] → [`Controller`] → bias writes, sent to
//! the ingest thread (which owns device control) over a wait-free queue.
//!
//! The controller keeps its own view of the device's bias words, updated when it enqueues
//! writes. Events the ingest thread had to drop for this stage are added to the open window with
//! [`RateWindow::note_dropped`], so the controller sees the window as undercounted.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rtrb::{Consumer, Producer};

use crate::control::{Controller, CorrelationNoiseEstimator, RateWindow, WindowReport, rate_hz};
use crate::davis346::bias::BiasSet;
use crate::events::Event;

use super::SteadyHook;
use super::ingest::{BiasCommand, micros};
use super::latency::LatencyHistogram;
use super::pool::BatchReceiver;
use super::stats::{ControlUpdate, Counters, Stage};

/// How long the controller sleeps when its queue is empty (it must not spin on a shared core).
pub const IDLE_SLEEP: Duration = Duration::from_micros(50);

/// The controller thread's histograms.
#[derive(Debug, Clone)]
pub struct ControllerHistograms {
    /// Window close (closing event decoded) → bias write enqueued, µs.
    pub window_close_to_enqueue: LatencyHistogram,
    /// Batch decoded → batch taken by the controller, µs.
    pub queue_wait: LatencyHistogram,
}

pub(crate) struct ControlStage {
    pub controller: Box<dyn Controller + Send>,
    pub device: BiasSet,
    pub batches: BatchReceiver,
    pub bias_tx: Producer<BiasCommand>,
    pub swaps: Consumer<Box<dyn Controller + Send>>,
    pub updates: Producer<ControlUpdate>,
    pub counters: Arc<Counters>,
    pub stop: Arc<AtomicBool>,
    pub hook: Option<SteadyHook>,
    pub epoch: Instant,
    pub deadline: bool,
    pub warmup_windows: u64,
}

struct Loop {
    window: RateWindow,
    noise: Option<CorrelationNoiseEstimator>,
}

impl ControlStage {
    fn fresh_loop(&self) -> Loop {
        let mut window = RateWindow::new(self.controller.window_us());
        if !self.deadline {
            window = window.with_deadline_us(u64::MAX / 4);
        }
        Loop {
            window,
            noise: self
                .controller
                .needs_noise_estimate()
                .then(CorrelationNoiseEstimator::new),
        }
    }

    /// Runs until `stop`; returns the histograms and the controller (for inspection).
    pub fn run(mut self) -> (ControllerHistograms, Box<dyn Controller + Send>) {
        let mut h = ControllerHistograms {
            window_close_to_enqueue: LatencyHistogram::new("window_close_to_bias_enqueue"),
            queue_wait: LatencyHistogram::new("decode_to_controller"),
        };
        let mut lp = self.fresh_loop();
        let start = self.controller.start(&self.device);
        self.enqueue(start, Instant::now(), false, &mut h);
        let mut windows = 0u64;
        let mut steady = false;
        while !self.stop.load(Ordering::Acquire) {
            if !steady && windows >= self.warmup_windows {
                steady = true;
                if let Some(hook) = &self.hook {
                    hook(Stage::Controller, true);
                }
            }
            if let Ok(next) = self.swaps.pop() {
                // The old controller is dropped here: a deallocation, never an allocation.
                self.controller = next;
                lp = self.fresh_loop();
                let w = self.controller.start(&self.device);
                self.enqueue(w, Instant::now(), false, &mut h);
            }
            let Some(batch) = self.batches.pop() else {
                if let Some(r) = lp.window.poll_deadline(self.host_us(Instant::now())) {
                    windows += 1;
                    self.decide(r, &mut lp, Instant::now(), &mut h);
                }
                if self.batches.is_abandoned() {
                    break;
                }
                std::thread::sleep(IDLE_SLEEP);
                continue;
            };
            h.queue_wait.record_us(micros(batch.decoded_at.elapsed()));
            if batch.dropped_before > 0 {
                lp.window.note_dropped(batch.dropped_before);
            }
            let host = self.host_us(batch.decoded_at);
            let mut rest: &[Event] = batch.events.as_slice();
            while !rest.is_empty() {
                let p = lp.window.push(rest, host);
                let (head, tail) = rest.split_at(p.consumed.min(rest.len()));
                if let Some(n) = lp.noise.as_mut() {
                    n.feed(head);
                }
                rest = tail;
                if let Some(r) = p.closed {
                    windows += 1;
                    self.decide(r, &mut lp, batch.decoded_at, &mut h);
                }
            }
            self.batches.recycle(batch);
        }
        if steady && let Some(hook) = &self.hook {
            hook(Stage::Controller, false);
        }
        (h, self.controller)
    }

    fn host_us(&self, at: Instant) -> u64 {
        micros(at.saturating_duration_since(self.epoch))
    }

    fn decide(
        &mut self,
        mut r: WindowReport,
        lp: &mut Loop,
        closed_at: Instant,
        h: &mut ControllerHistograms,
    ) {
        if let Some(n) = lp.noise.as_mut() {
            r.noise_rate_hz = Some(rate_hz(n.take_noise(), r.span_us));
        }
        Counters::add(&self.counters.windows, 1);
        if r.undercounted() {
            Counters::add(&self.counters.undercounted_windows, 1);
        }
        self.counters
            .last_rate_hz_bits
            .store(r.rate_hz.to_bits(), Ordering::Relaxed);
        let writes = self.controller.on_window(&r, &self.device);
        let n = writes.len();
        self.enqueue(writes, closed_at, true, h);
        let update = ControlUpdate {
            window: r,
            biases: self.device,
            writes: n,
        };
        if self.updates.push(update).is_err() {
            Counters::add(&self.counters.control_updates_dropped, 1);
        }
    }

    /// Queues `writes` for the device; on success the local device view takes them.
    fn enqueue(
        &mut self,
        writes: crate::control::BiasWrites,
        closed_at: Instant,
        from_window: bool,
        h: &mut ControllerHistograms,
    ) {
        if writes.is_empty() {
            return;
        }
        let cmd = BiasCommand {
            writes,
            window_closed_at: closed_at,
            enqueued_at: Instant::now(),
            from_window,
        };
        if self.bias_tx.push(cmd).is_err() {
            Counters::add(&self.counters.bias_commands_dropped, 1);
            return;
        }
        Counters::add(&self.counters.bias_commands, 1);
        if from_window {
            h.window_close_to_enqueue
                .record_us(micros(cmd.enqueued_at.saturating_duration_since(closed_at)));
        }
        for &(b, w) in writes.as_slice() {
            let _ = self.device.set_word(b, w);
        }
    }
}

//! The ingest stage: owns the [`Driver`], decodes transfers, fans the events out to the
//! controller and matcher queues, and — between transfers — sends the controller's bias writes
//! to the device.
//!
//! Nothing here waits on a consumer: a full queue costs counted drops. The only blocking call is
//! the driver's own wait for the next transfer (bounded by [`POLL_TIMEOUT`], so a bias write
//! never waits longer than that for an idle camera).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rtrb::Consumer;

use crate::control::BiasWrites;
use crate::davis346::usb::{Driver, Transport};
use crate::davis346::wire::Sideband;
use crate::events::Event;

use super::SteadyHook;
use super::latency::LatencyHistogram;
use super::pool::BatchSender;
use super::stats::{Counters, ErrorSlot, PipelineError, Stage};

/// Longest wait for a transfer before the bias-write queue is looked at again.
pub const POLL_TIMEOUT: Duration = Duration::from_micros(500);

/// Bias writes for one window, from the controller stage to the device owner.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BiasCommand {
    pub writes: BiasWrites,
    /// Host time the event that closed the window was decoded.
    pub window_closed_at: Instant,
    /// Host time the command entered the queue.
    pub enqueued_at: Instant,
    /// False for a controller's start-up writes (no window closed; not a latency sample).
    pub from_window: bool,
}

/// The ingest thread's histograms.
#[derive(Debug, Clone)]
pub struct IngestHistograms {
    /// Window close → device acknowledged the bias write, µs.
    pub window_close_to_ack: LatencyHistogram,
    /// Bias write enqueued → device acknowledged it, µs.
    pub enqueue_to_ack: LatencyHistogram,
    /// Control-transfer duration (the `write_biases` call), µs.
    pub control_transfer: LatencyHistogram,
    /// Batches waiting in the controller queue at each send.
    pub controller_queue_depth: LatencyHistogram,
    /// Batches waiting in the matcher queue at each send.
    pub matcher_queue_depth: LatencyHistogram,
}

impl IngestHistograms {
    fn new() -> Self {
        Self {
            window_close_to_ack: LatencyHistogram::new("window_close_to_device_ack"),
            enqueue_to_ack: LatencyHistogram::new("bias_enqueue_to_device_ack"),
            control_transfer: LatencyHistogram::new("control_transfer"),
            controller_queue_depth: LatencyHistogram::new("controller_queue_depth_batches"),
            matcher_queue_depth: LatencyHistogram::new("matcher_queue_depth_batches"),
        }
    }
}

pub(crate) struct Ingest {
    pub driver: Driver<Box<dyn Transport>>,
    pub to_controller: BatchSender,
    pub to_matcher: BatchSender,
    pub bias_rx: Consumer<BiasCommand>,
    pub counters: Arc<Counters>,
    pub errors: Arc<ErrorSlot>,
    pub stop: Arc<AtomicBool>,
    pub hook: Option<SteadyHook>,
    pub warmup: Duration,
    pub scratch_events: usize,
}

impl Ingest {
    /// Runs until `stop` is set or an error; then stops the camera. Returns the histograms.
    pub fn run(mut self) -> IngestHistograms {
        let mut h = IngestHistograms::new();
        let mut events: Vec<Event> = Vec::with_capacity(self.scratch_events);
        let mut side = Sideband::with_capacity(4096, 4096);
        let started = Instant::now();
        let mut steady = false;
        let mut acked_any = false;
        while !self.stop.load(Ordering::Acquire) {
            if !steady && acked_any && started.elapsed() >= self.warmup {
                steady = true;
                if let Some(hook) = &self.hook {
                    hook(Stage::Ingest, true);
                }
            }
            if let Err(e) = self.send_bias_writes(&mut h, &mut acked_any) {
                self.fail(e);
                break;
            }
            events.clear();
            side.clear();
            match self
                .driver
                .next_events(POLL_TIMEOUT, &mut events, &mut side)
            {
                Ok(Some(_)) => {
                    let decoded_at = Instant::now();
                    self.fan_out(&events, decoded_at, &mut h);
                }
                Ok(None) => {}
                Err(source) => {
                    self.fail(PipelineError::Driver {
                        stage: Stage::Ingest,
                        source,
                    });
                    break;
                }
            }
        }
        if steady && let Some(hook) = &self.hook {
            hook(Stage::Ingest, false);
        }
        if let Err(source) = self.driver.stop() {
            // A camera already gone (unplugged) cannot be stopped; only report a live failure.
            if !self.errors.is_set() {
                self.errors.set(PipelineError::Driver {
                    stage: Stage::Ingest,
                    source,
                });
            }
        }
        h
    }

    fn fail(&self, e: PipelineError) {
        self.errors.set(e);
        self.stop.store(true, Ordering::Release);
    }

    fn fan_out(&mut self, events: &[Event], decoded_at: Instant, h: &mut IngestHistograms) {
        let c = &self.counters;
        Counters::add(&c.transfers, 1);
        Counters::add(&c.events, events.len() as u64);
        c.device_time_us
            .store(self.driver.device_time_us(), Ordering::Relaxed);
        if events.is_empty() {
            return;
        }
        h.controller_queue_depth
            .record_count(self.to_controller.depth() as u64);
        h.matcher_queue_depth
            .record_count(self.to_matcher.depth() as u64);
        let lost = self.to_controller.send(events, decoded_at);
        Counters::add(&c.controller_dropped_events, lost);
        let lost = self.to_matcher.send(events, decoded_at);
        Counters::add(&c.matcher_dropped_events, lost);
    }

    fn send_bias_writes(
        &mut self,
        h: &mut IngestHistograms,
        acked_any: &mut bool,
    ) -> Result<(), PipelineError> {
        while let Ok(cmd) = self.bias_rx.pop() {
            if cmd.writes.is_empty() {
                continue;
            }
            let sent = Instant::now();
            self.driver
                .write_biases(cmd.writes.as_slice())
                .map_err(|source| PipelineError::Driver {
                    stage: Stage::Ingest,
                    source,
                })?;
            let acked = Instant::now();
            h.control_transfer.record_us(micros(acked - sent));
            Counters::add(&self.counters.bias_writes_acked, cmd.writes.len() as u64);
            *acked_any = true;
            if !cmd.from_window {
                continue;
            }
            h.enqueue_to_ack
                .record_us(micros(acked.saturating_duration_since(cmd.enqueued_at)));
            h.window_close_to_ack.record_us(micros(
                acked.saturating_duration_since(cmd.window_closed_at),
            ));
        }
        Ok(())
    }
}

/// Whole µs of `d`, saturating.
#[inline]
pub(crate) fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

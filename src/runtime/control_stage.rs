//! The controller stage: event batches → [`ControlLoop`] (rate window, noise estimate,
//! controller) → bias writes, sent to the camera from this thread through its
//! [`DeviceControl`], so that a decision reaches the device without waiting for the ingest
//! thread and ingest never waits on a control transfer.
//!
//! The loop keeps the controller's view of the device's bias words, updated when a write is
//! acknowledged. Events lost before this stage — dropped by the ingest thread for this stage's
//! queue, or lost upstream (the camera's FIFO, the host's USB ring, the decoder) — are added to
//! the open window with [`ControlLoop::note_dropped`], so the controller sees the window as
//! undercounted.
//!
//! This stage also reads the camera's drop statistics (every [`DEVICE_DROPS_PERIOD`] by default,
//! right after a window's bias writes so that the read does not delay the next window's); an
//! increase is counted and handed to ingest, which notes it on both stage queues with the other
//! upstream losses.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rtrb::{Consumer, Producer};

use crate::control::{BiasWrites, ControlLoop, Controller, Decision};
use crate::davis346::bias::BiasSet;
use crate::davis346::usb::DeviceControl;

use super::SteadyHook;
use super::ingest::micros;
use super::latency::LatencyHistogram;
use super::pool::BatchReceiver;
use super::stats::{ControlUpdate, Counters, ErrorSlot, PipelineError, Stage};

/// How long the controller sleeps when its queue is empty (it must not spin on a shared core).
pub const IDLE_SLEEP: Duration = Duration::from_micros(50);

/// Default interval between reads of the camera's drop statistics (one 300 ms rate window). A
/// read (nine control transfers: three 64-bit counters, §2.5) is made right after a window's
/// bias writes once half of this has passed since the previous read began, or regardless once
/// twice this has passed; a drop is noted on the window open when ingest passes it on, up to
/// this long after it happened. Timing reads from their start keeps them next to the writes:
/// timed from their end they would slide later by one read's duration every window until one
/// delayed a window's bias write.
pub const DEVICE_DROPS_PERIOD: Duration = Duration::from_millis(300);

/// The controller thread's histograms.
#[derive(Debug, Clone)]
pub struct ControllerHistograms {
    /// Window close (closing event decoded) → the device acknowledged the window's bias
    /// write, µs.
    pub window_close_to_ack: LatencyHistogram,
    /// Window close → the controller decided (its writes ready to send), µs.
    pub window_close_to_decision: LatencyHistogram,
    /// Control-transfer duration (the `write_biases` call), µs.
    pub control_transfer: LatencyHistogram,
    /// Batch decoded → batch taken by the controller, µs.
    pub queue_wait: LatencyHistogram,
}

impl ControllerHistograms {
    fn new() -> Self {
        Self {
            window_close_to_ack: LatencyHistogram::new("window_close_to_device_ack"),
            window_close_to_decision: LatencyHistogram::new("window_close_to_bias_decision"),
            control_transfer: LatencyHistogram::new("control_transfer"),
            queue_wait: LatencyHistogram::new("decode_to_controller"),
        }
    }
}

pub(crate) struct ControlStage {
    pub controller: Box<dyn Controller + Send>,
    pub device: BiasSet,
    pub control: Arc<DeviceControl>,
    pub batches: BatchReceiver,
    pub swaps: Consumer<Box<dyn Controller + Send>>,
    pub updates: Producer<ControlUpdate>,
    pub counters: Arc<Counters>,
    pub errors: Arc<ErrorSlot>,
    pub stop: Arc<AtomicBool>,
    pub hook: Option<SteadyHook>,
    pub epoch: Instant,
    pub deadline: bool,
    pub warmup_windows: u64,
    /// Interval between reads of the camera's drop statistics; `None`: never read.
    pub device_drops_period: Option<Duration>,
}

impl ControlStage {
    /// Runs until `stop` or a failed bias write; returns the histograms and the controller
    /// (for inspection).
    pub fn run(self) -> (ControllerHistograms, Box<dyn Controller + Send>) {
        let ControlStage {
            controller,
            device,
            control,
            mut batches,
            mut swaps,
            updates,
            counters,
            errors,
            stop,
            hook,
            epoch,
            deadline,
            warmup_windows,
            device_drops_period,
        } = self;
        let mut h = ControllerHistograms::new();
        let mut lp = ControlLoop::new(controller, device);
        if !deadline {
            lp = lp.without_deadline();
        }
        let mut out = Outbox {
            control,
            updates,
            counters,
            errors,
            stop: Arc::clone(&stop),
            windows_written: 0,
            drops: DeviceDropReader::default(),
        };
        // The baseline of the camera's cumulative counters: losses count from here.
        if device_drops_period.is_some() {
            out.read_device_drops();
        }
        let start = lp.start();
        if out.write(start, Instant::now(), false, &mut h) {
            lp.commit(&start);
        }
        let host_us = |at: Instant| micros(at.saturating_duration_since(epoch));
        let mut windows = 0u64;
        let mut steady = false;
        let mut last_device_read = Instant::now();
        while !stop.load(Ordering::Acquire) {
            if !steady && windows >= warmup_windows {
                steady = true;
                if let Some(hook) = &hook {
                    hook(Stage::Controller, true);
                }
            }
            if let Some(period) = device_drops_period {
                let since = last_device_read.elapsed();
                if (out.windows_written > 0 && since >= period / 2) || since >= 2 * period {
                    last_device_read = Instant::now();
                    out.read_device_drops();
                    out.windows_written = 0;
                }
            }
            if let Ok(next) = swaps.pop() {
                // The old controller is dropped here: a deallocation, never an allocation.
                let (start, _old) = lp.swap(next);
                if out.write(start, Instant::now(), false, &mut h) {
                    lp.commit(&start);
                }
            }
            let Some(batch) = batches.pop() else {
                let now = Instant::now();
                lp.poll_deadline(host_us(now), |d| {
                    windows += 1;
                    out.decided(d, now, &mut h)
                });
                if batches.is_abandoned() {
                    break;
                }
                std::thread::sleep(IDLE_SLEEP);
                continue;
            };
            h.queue_wait.record_us(micros(batch.decoded_at.elapsed()));
            if batch.follows_loss() {
                lp.note_dropped(
                    batch
                        .dropped_before
                        .saturating_add(batch.upstream_lost_before),
                );
            }
            lp.push(batch.events.as_slice(), host_us(batch.decoded_at), |d| {
                windows += 1;
                out.decided(d, batch.decoded_at, &mut h)
            });
            batches.recycle(batch);
        }
        if steady && let Some(hook) = &hook {
            hook(Stage::Controller, false);
        }
        (h, lp.into_controller())
    }
}

/// The last camera drop totals seen, to turn the cumulative counters into increments.
#[derive(Debug, Default)]
struct DeviceDropReader {
    dvs: Option<u64>,
    base_dvs: u64,
    base_extinput: u64,
}

/// Where the controller thread's decisions go: bias writes to the camera, updates to the
/// embedder.
struct Outbox {
    control: Arc<DeviceControl>,
    updates: Producer<ControlUpdate>,
    counters: Arc<Counters>,
    errors: Arc<ErrorSlot>,
    stop: Arc<AtomicBool>,
    /// Windows whose writes were sent since the last statistics read.
    windows_written: u64,
    drops: DeviceDropReader,
}

impl Outbox {
    /// Counts window `d`, writes its biases and queues its update (with the device view once
    /// the writes landed); true when the writes were acknowledged (they then enter the loop's
    /// view).
    fn decided(&mut self, d: &Decision, closed_at: Instant, h: &mut ControllerHistograms) -> bool {
        let r = &d.window;
        Counters::add(&self.counters.windows, 1);
        if r.undercounted() {
            Counters::add(&self.counters.undercounted_windows, 1);
        }
        self.counters
            .last_rate_hz_bits
            .store(r.rate_hz.to_bits(), Ordering::Relaxed);
        let sent = self.write(d.writes, closed_at, true, h);
        let update = ControlUpdate {
            window: *r,
            biases: if sent { d.device_after() } else { d.device },
            writes: d.writes.len(),
        };
        if self.updates.push(update).is_err() {
            Counters::add(&self.counters.control_updates_dropped, 1);
        }
        sent
    }

    /// Writes `writes` to the device; true when the device acknowledged them (or there were
    /// none). A failed write stops the pipeline with the error.
    fn write(
        &mut self,
        writes: BiasWrites,
        closed_at: Instant,
        from_window: bool,
        h: &mut ControllerHistograms,
    ) -> bool {
        if writes.is_empty() {
            return true;
        }
        if self.stop.load(Ordering::Acquire) {
            return false;
        }
        let sent = Instant::now();
        if from_window {
            h.window_close_to_decision
                .record_us(micros(sent.saturating_duration_since(closed_at)));
        }
        Counters::add(&self.counters.bias_commands, 1);
        if let Err(source) = self.control.write_biases(writes.as_slice()) {
            self.errors.set(PipelineError::Driver {
                stage: Stage::Controller,
                source,
            });
            self.stop.store(true, Ordering::Release);
            return false;
        }
        let acked = Instant::now();
        h.control_transfer.record_us(micros(acked - sent));
        Counters::add(&self.counters.bias_writes_acked, writes.len() as u64);
        if from_window {
            self.windows_written += 1;
            h.window_close_to_ack
                .record_us(micros(acked.saturating_duration_since(closed_at)));
        }
        true
    }

    /// Reads the camera's drop statistics; an increase is counted and handed to ingest to
    /// note as a loss. The first read sets the baseline. A failed read is counted and
    /// otherwise ignored (a camera that is gone ends the stream, which reports it).
    fn read_device_drops(&mut self) {
        let c = &self.counters;
        let d = match self.control.device_drops() {
            Ok(d) => d,
            Err(_) => {
                Counters::add(&c.device_stats_failures, 1);
                return;
            }
        };
        Counters::add(&c.device_stats_reads, 1);
        let dvs = d.mux_dvs_dropped.unwrap_or(0) + d.dvs_dropped.unwrap_or(0);
        let ext = d.extinput_dropped.unwrap_or(0);
        let s = &mut self.drops;
        let prev = match s.dvs {
            Some(prev) => prev,
            None => {
                s.base_dvs = dvs;
                s.base_extinput = ext;
                dvs
            }
        };
        s.dvs = Some(dvs);
        c.device_dropped_events
            .store(dvs.saturating_sub(s.base_dvs), Ordering::Relaxed);
        c.device_extinput_dropped
            .store(ext.saturating_sub(s.base_extinput), Ordering::Relaxed);
        Counters::add(&c.device_loss_pending, dvs.saturating_sub(prev));
    }
}

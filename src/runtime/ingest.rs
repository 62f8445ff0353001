//! The ingest stage: owns the [`Driver`], decodes transfers, fans the events out to the
//! controller and matcher queues, and — between transfers — sends the controller's bias writes
//! to the device.
//!
//! Nothing here waits on a consumer: a full queue costs counted drops. The blocking calls are
//! the driver's own wait for the next transfer (bounded by [`POLL_TIMEOUT`], so a bias write
//! never waits longer than that for an idle camera), the bias writes, and the periodic read of
//! the camera's drop statistics (every [`DEVICE_DROPS_PERIOD`] by default, done right after a
//! window's bias writes so that it does not delay the next window's).
//!
//! Every loss upstream of the stages is accounted here: transfers the host ring could not
//! take ([`crate::davis346::usb::BulkStats`]), the camera's own drop counters, and the events the
//! decoder dropped or discarded while resynchronising. Each is counted in
//! [`crate::runtime::PipelineStats`] and noted on both stage queues
//! ([`super::pool::BatchSender::note_upstream_loss`]), so the controller marks the open window
//! undercounted and the matcher flags the frames it overlaps.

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

/// Default interval between reads of the camera's drop statistics (one 300 ms rate window). A
/// read is made right after a window's bias writes once this has passed, or regardless once
/// twice this has passed; a drop is noted on the window open at the read, up to this long after
/// it happened.
pub const DEVICE_DROPS_PERIOD: Duration = Duration::from_millis(300);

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
    /// Interval between reads of the camera's drop statistics; `None`: never read.
    pub device_drops_period: Option<Duration>,
}

/// Loss bookkeeping of the ingest thread: the last totals seen, to turn them into increments.
#[derive(Debug, Default)]
struct LossTotals {
    decoder_dropped: u64,
    device_dvs: Option<u64>,
    device_extinput: Option<u64>,
    device_base_dvs: u64,
    device_base_extinput: u64,
}

impl Ingest {
    /// Runs until `stop` is set or an error; then stops the camera. Returns the histograms.
    pub fn run(mut self) -> IngestHistograms {
        let mut h = IngestHistograms::new();
        let mut events: Vec<Event> = Vec::with_capacity(self.scratch_events);
        let mut side = Sideband::with_capacity(4096, 4096);
        // Room for the APS frames of one transfer (a frame spans many transfers).
        side.frames.reserve(4);
        let started = Instant::now();
        let mut steady = false;
        let mut acked_any = false;
        let mut losses = LossTotals::default();
        // The baseline of the camera's cumulative counters: losses count from here.
        if self.device_drops_period.is_some() {
            self.read_device_drops(&mut losses);
        }
        let mut last_device_read = Instant::now();
        while !self.stop.load(Ordering::Acquire) {
            if !steady && acked_any && started.elapsed() >= self.warmup {
                steady = true;
                if let Some(hook) = &self.hook {
                    hook(Stage::Ingest, true);
                }
            }
            let windows_acked = match self.send_bias_writes(&mut h, &mut acked_any) {
                Ok(n) => n,
                Err(e) => {
                    self.fail(e);
                    break;
                }
            };
            if let Some(period) = self.device_drops_period {
                let since = last_device_read.elapsed();
                if (windows_acked > 0 && since >= period) || since >= 2 * period {
                    self.read_device_drops(&mut losses);
                    last_device_read = Instant::now();
                }
            }
            events.clear();
            side.clear();
            let received = match self.driver.next_transfer(POLL_TIMEOUT) {
                Ok(Some(t)) => {
                    let gap = t.gap();
                    t.decode(&mut events, &mut side);
                    Ok(Some(gap))
                }
                Ok(None) => Ok(None),
                Err(e) => Err(e),
            };
            match received {
                Ok(Some(gap)) => {
                    let decoded_at = Instant::now();
                    Counters::add(&self.counters.imu_samples, side.imu.len() as u64);
                    Counters::add(&self.counters.aps_frames, side.frames.len() as u64);
                    // The pipeline does not use frames: their pixel buffers go straight back.
                    for frame in side.frames.drain(..) {
                        self.driver.recycle_frame(frame);
                    }
                    self.account_transfer(gap, &mut losses);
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

    /// Counts what was lost around one decoded transfer (a host-ring gap before it, events the
    /// decoder dropped in it) and notes it on both stage queues.
    fn account_transfer(
        &mut self,
        gap: Option<crate::davis346::wire::StreamGap>,
        losses: &mut LossTotals,
    ) {
        let c = &self.counters;
        let ds = *self.driver.decode_stats();
        let decoder_dropped = ds.invalid_x + ds.resync_discarded_events;
        let mut lost = decoder_dropped.saturating_sub(losses.decoder_dropped);
        losses.decoder_dropped = decoder_dropped;
        if let Some(g) = gap {
            lost = lost.saturating_add(g.bytes / 2);
            c.decoder_resyncs.store(ds.gaps, Ordering::Relaxed);
            c.decoder_uncertain_resyncs
                .store(ds.resync_uncertain, Ordering::Relaxed);
        }
        c.decoder_dropped_events
            .store(decoder_dropped, Ordering::Relaxed);
        if let Some(b) = self.driver.bulk_stats() {
            c.host_dropped_transfers
                .store(b.dropped_transfers, Ordering::Relaxed);
            c.host_dropped_bytes
                .store(b.dropped_bytes, Ordering::Relaxed);
        }
        self.note_upstream_loss(lost);
    }

    fn note_upstream_loss(&mut self, events: u64) {
        if events > 0 {
            self.to_controller.note_upstream_loss(events);
            self.to_matcher.note_upstream_loss(events);
        }
    }

    /// Reads the camera's drop statistics; an increase is counted and noted as a loss. The
    /// first read sets the baseline. A failed read is counted and otherwise ignored (a camera
    /// that is gone ends the stream, which reports it).
    fn read_device_drops(&mut self, losses: &mut LossTotals) {
        let c = Arc::clone(&self.counters);
        let d = match self.driver.device_drops() {
            Ok(d) => d,
            Err(_) => {
                Counters::add(&c.device_stats_failures, 1);
                return;
            }
        };
        Counters::add(&c.device_stats_reads, 1);
        let dvs = d.mux_dvs_dropped.unwrap_or(0) + d.dvs_dropped.unwrap_or(0);
        let ext = d.extinput_dropped.unwrap_or(0);
        let prev_dvs = match (losses.device_dvs, losses.device_extinput) {
            (Some(a), Some(_)) => a,
            _ => {
                losses.device_base_dvs = dvs;
                losses.device_base_extinput = ext;
                dvs
            }
        };
        losses.device_dvs = Some(dvs);
        losses.device_extinput = Some(ext);
        c.device_dropped_events.store(
            dvs.saturating_sub(losses.device_base_dvs),
            Ordering::Relaxed,
        );
        c.device_extinput_dropped.store(
            ext.saturating_sub(losses.device_base_extinput),
            Ordering::Relaxed,
        );
        self.note_upstream_loss(dvs.saturating_sub(prev_dvs));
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

    /// Sends every queued bias command; returns how many came from closed windows.
    fn send_bias_writes(
        &mut self,
        h: &mut IngestHistograms,
        acked_any: &mut bool,
    ) -> Result<usize, PipelineError> {
        let mut windows = 0;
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
            windows += 1;
            h.enqueue_to_ack
                .record_us(micros(acked.saturating_duration_since(cmd.enqueued_at)));
            h.window_close_to_ack.record_us(micros(
                acked.saturating_duration_since(cmd.window_closed_at),
            ));
        }
        Ok(windows)
    }
}

/// Whole µs of `d`, saturating.
#[inline]
pub(crate) fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

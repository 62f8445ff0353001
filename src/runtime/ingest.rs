//! The ingest stage: owns the camera's [`EventStream`], decodes transfers and fans the events
//! out to the controller and matcher queues. It never makes a control request: the controller
//! stage writes its biases and reads the camera's drop statistics itself through the
//! [`crate::davis346::usb::DeviceControl`].
//!
//! Nothing here waits on a consumer: a full queue costs counted drops. The one blocking call is
//! the stream's own wait for the next transfer (bounded by [`POLL_TIMEOUT`], so a stop request
//! is seen within that time on an idle camera).
//!
//! Every loss upstream of the stages is accounted here: transfers the host ring could not
//! take ([`crate::davis346::usb::BulkStats`]), the camera's own drop counters (an increase the
//! controller stage read, handed over through an atomic), and the events the decoder dropped
//! or discarded while resynchronising. Each is counted in [`crate::runtime::PipelineStats`] and
//! noted on both stage queues ([`super::pool::BatchSender::note_upstream_loss`]), so the
//! controller marks the open window undercounted and the matcher flags the frames it overlaps.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use crate::davis346::usb::EventStream;
use crate::davis346::wire::Sideband;
use crate::events::Event;

use super::SteadyHook;
use super::latency::LatencyHistogram;
use super::pool::BatchSender;
use super::stats::{Counters, ErrorSlot, PipelineError, Stage};

/// Longest wait for a transfer before the stop flag is looked at again.
pub const POLL_TIMEOUT: Duration = Duration::from_micros(500);

/// The ingest thread's histograms.
#[derive(Debug, Clone)]
pub struct IngestHistograms {
    /// Time between two consecutive transfers taken from the host ring, µs: how long ingest
    /// left the ring unserved (its maximum is the longest ingest gap of the run).
    pub transfer_gap: LatencyHistogram,
    /// Transfers waiting in the host ring when ingest took one (including it).
    pub host_ring_depth: LatencyHistogram,
    /// Batches waiting in the controller queue at each send.
    pub controller_queue_depth: LatencyHistogram,
    /// Batches waiting in the matcher queue at each send.
    pub matcher_queue_depth: LatencyHistogram,
}

impl IngestHistograms {
    fn new() -> Self {
        Self {
            transfer_gap: LatencyHistogram::new("ingest_transfer_gap"),
            host_ring_depth: LatencyHistogram::new("host_ring_depth_transfers"),
            controller_queue_depth: LatencyHistogram::new("controller_queue_depth_batches"),
            matcher_queue_depth: LatencyHistogram::new("matcher_queue_depth_batches"),
        }
    }
}

pub(crate) struct Ingest {
    pub stream: EventStream,
    pub to_controller: BatchSender,
    pub to_matcher: BatchSender,
    pub counters: Arc<Counters>,
    pub errors: Arc<ErrorSlot>,
    pub stop: Arc<AtomicBool>,
    pub hook: Option<SteadyHook>,
    pub warmup: Duration,
    pub scratch_events: usize,
    /// The source waits for the pipeline (a file replayed as fast as possible): a full stage
    /// queue makes ingest wait instead of dropping events.
    pub lossless: bool,
}

impl Ingest {
    /// Runs until `stop` is set or the stream fails. Returns the histograms; the camera is
    /// stopped by its [`crate::davis346::usb::DeviceControl`] owner.
    pub fn run(mut self) -> IngestHistograms {
        let mut h = IngestHistograms::new();
        let mut events: Vec<Event> = Vec::with_capacity(self.scratch_events);
        let mut side = Sideband::with_capacity(4096, 4096);
        // Room for the APS frames of one transfer (a frame spans many transfers).
        side.frames.reserve(4);
        let started = Instant::now();
        let mut steady = false;
        let mut last_taken: Option<Instant> = None;
        let mut decoder_dropped = 0u64;
        while !self.stop.load(Ordering::Acquire) {
            if !steady && last_taken.is_some() && started.elapsed() >= self.warmup {
                steady = true;
                if let Some(hook) = &self.hook {
                    hook(Stage::Ingest, true);
                }
            }
            events.clear();
            side.clear();
            let waiting = self.stream.waiting_transfers();
            let received = match self.stream.next_transfer(POLL_TIMEOUT) {
                Ok(Some(t)) => {
                    let taken = Instant::now();
                    if let Some(prev) = last_taken {
                        h.transfer_gap.record_us(micros(taken - prev));
                    }
                    last_taken = Some(taken);
                    // A transfer that arrived during the wait was not waiting before it.
                    h.host_ring_depth.record_count(waiting.max(1) as u64);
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
                        self.stream.recycle_frame(frame);
                    }
                    self.account_transfer(gap, &mut decoder_dropped);
                    self.fan_out(&events, decoded_at, &mut h);
                }
                Ok(None) => {
                    // Camera drops the controller stage read while the camera is idle.
                    self.account_device_drops();
                }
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
        h
    }

    /// Counts what was lost around one decoded transfer (a host-ring gap before it, events the
    /// decoder dropped in it, camera drops read since the last transfer) and notes it on both
    /// stage queues.
    fn account_transfer(
        &mut self,
        gap: Option<crate::davis346::wire::StreamGap>,
        last_decoder_dropped: &mut u64,
    ) {
        let c = &self.counters;
        let ds = *self.stream.decode_stats();
        let decoder_dropped = ds.invalid_x + ds.resync_discarded_events;
        let mut lost = decoder_dropped.saturating_sub(*last_decoder_dropped);
        *last_decoder_dropped = decoder_dropped;
        if let Some(g) = gap {
            lost = lost.saturating_add(g.bytes / 2);
            c.decoder_resyncs.store(ds.gaps, Ordering::Relaxed);
            c.decoder_uncertain_resyncs
                .store(ds.resync_uncertain, Ordering::Relaxed);
        }
        c.decoder_dropped_events
            .store(decoder_dropped, Ordering::Relaxed);
        let b = self.stream.bulk_stats();
        c.host_dropped_transfers
            .store(b.dropped_transfers, Ordering::Relaxed);
        c.host_dropped_bytes
            .store(b.dropped_bytes, Ordering::Relaxed);
        lost = lost.saturating_add(c.device_loss_pending.swap(0, Ordering::Relaxed));
        self.note_upstream_loss(lost);
    }

    /// Notes the camera drops the controller stage read and ingest has not yet passed on.
    fn account_device_drops(&mut self) {
        let lost = self.counters.device_loss_pending.swap(0, Ordering::Relaxed);
        self.note_upstream_loss(lost);
    }

    fn note_upstream_loss(&mut self, events: u64) {
        if events > 0 {
            self.to_controller.note_upstream_loss(events);
            self.to_matcher.note_upstream_loss(events);
        }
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
            .store(self.stream.device_time_us(), Ordering::Relaxed);
        if events.is_empty() {
            return;
        }
        h.controller_queue_depth
            .record_count(self.to_controller.depth() as u64);
        h.matcher_queue_depth
            .record_count(self.to_matcher.depth() as u64);
        let (to_controller, to_matcher) = if self.lossless {
            let stop = &*self.stop;
            (
                self.to_controller.send_lossless(events, decoded_at, stop),
                self.to_matcher.send_lossless(events, decoded_at, stop),
            )
        } else {
            (
                self.to_controller.send(events, decoded_at),
                self.to_matcher.send(events, decoded_at),
            )
        };
        Counters::add(&c.controller_dropped_events, to_controller);
        Counters::add(&c.matcher_dropped_events, to_matcher);
    }
}

/// Whole µs of `d`, saturating.
#[inline]
pub(crate) fn micros(d: Duration) -> u64 {
    u64::try_from(d.as_micros()).unwrap_or(u64::MAX)
}

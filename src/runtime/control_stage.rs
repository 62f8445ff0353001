//! The controller stage: event batches → [`ControlLoop`] (rate window, noise estimate,
//! controller) → bias writes, sent to the ingest thread (which owns device control) over a
//! wait-free queue.
//!
//! The loop keeps the controller's view of the device's bias words, updated when a write is
//! queued. Events lost before this stage — dropped by the ingest thread for this stage's queue,
//! or lost upstream (the camera's FIFO, the host's USB ring, the decoder) — are added to the
//! open window with [`ControlLoop::note_dropped`], so the controller sees the window as
//! undercounted.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rtrb::{Consumer, Producer};

use crate::control::{BiasWrites, ControlLoop, Controller, Decision};
use crate::davis346::bias::BiasSet;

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

impl ControlStage {
    /// Runs until `stop`; returns the histograms and the controller (for inspection).
    pub fn run(self) -> (ControllerHistograms, Box<dyn Controller + Send>) {
        let ControlStage {
            controller,
            device,
            mut batches,
            bias_tx,
            mut swaps,
            updates,
            counters,
            stop,
            hook,
            epoch,
            deadline,
            warmup_windows,
        } = self;
        let mut h = ControllerHistograms {
            window_close_to_enqueue: LatencyHistogram::new("window_close_to_bias_enqueue"),
            queue_wait: LatencyHistogram::new("decode_to_controller"),
        };
        let mut lp = ControlLoop::new(controller, device);
        if !deadline {
            lp = lp.without_deadline();
        }
        let mut out = Outbox {
            bias_tx,
            updates,
            counters,
        };
        let start = lp.start();
        if out.enqueue(start, Instant::now(), false, &mut h) {
            lp.commit(&start);
        }
        let host_us = |at: Instant| micros(at.saturating_duration_since(epoch));
        let mut windows = 0u64;
        let mut steady = false;
        while !stop.load(Ordering::Acquire) {
            if !steady && windows >= warmup_windows {
                steady = true;
                if let Some(hook) = &hook {
                    hook(Stage::Controller, true);
                }
            }
            if let Ok(next) = swaps.pop() {
                // The old controller is dropped here: a deallocation, never an allocation.
                let (start, _old) = lp.swap(next);
                if out.enqueue(start, Instant::now(), false, &mut h) {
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

/// Where the controller thread's decisions go: bias writes to ingest, updates to the embedder.
struct Outbox {
    bias_tx: Producer<BiasCommand>,
    updates: Producer<ControlUpdate>,
    counters: Arc<Counters>,
}

impl Outbox {
    /// Counts window `d`, queues its writes and its update (with the device view once the
    /// queued writes land); true when the writes were queued (they then enter the loop's view).
    fn decided(&mut self, d: &Decision, closed_at: Instant, h: &mut ControllerHistograms) -> bool {
        let r = &d.window;
        Counters::add(&self.counters.windows, 1);
        if r.undercounted() {
            Counters::add(&self.counters.undercounted_windows, 1);
        }
        self.counters
            .last_rate_hz_bits
            .store(r.rate_hz.to_bits(), Ordering::Relaxed);
        let sent = self.enqueue(d.writes, closed_at, true, h);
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

    /// Queues `writes` for the device; true when they were queued (or there were none).
    fn enqueue(
        &mut self,
        writes: BiasWrites,
        closed_at: Instant,
        from_window: bool,
        h: &mut ControllerHistograms,
    ) -> bool {
        if writes.is_empty() {
            return true;
        }
        let cmd = BiasCommand {
            writes,
            window_closed_at: closed_at,
            enqueued_at: Instant::now(),
            from_window,
        };
        if self.bias_tx.push(cmd).is_err() {
            Counters::add(&self.counters.bias_commands_dropped, 1);
            return false;
        }
        Counters::add(&self.counters.bias_commands, 1);
        if from_window {
            h.window_close_to_enqueue
                .record_us(micros(cmd.enqueued_at.saturating_duration_since(closed_at)));
        }
        true
    }
}

//! The emulated camera's device thread: runs camera time, pulls events from the source, encodes
//! them into the bulk stream, and applies bias writes at the time they land.
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError};
use std::thread;
use std::time::{Duration, Instant};

use super::{Faults, Pacing, Shared, Unplug};
use crate::davis346::bias::BiasAddress;
use crate::davis346::usb::{BulkSender, UsbError};
use crate::davis346::wire::{ApsFrame, ApsRoi, DecoderConfig, Encoder, ImuRaw};
use crate::events::Event;
use crate::source::EventSource;

/// Bits of the run flags the §6.3 start sequence sets.
pub(super) mod run_flags {
    /// MUX RUN (0/0).
    pub const MUX_RUN: u64 = 1;
    /// MUX TIMESTAMP_RUN (0/1).
    pub const TIMESTAMP_RUN: u64 = 2;
    /// USB RUN (9/0).
    pub const USB_RUN: u64 = 4;
    /// MUX RUN_CHIP (0/3).
    pub const CHIP_RUN: u64 = 8;
    /// DVS RUN (1/3).
    pub const DVS_RUN: u64 = 16;
    /// APS RUN (2/4).
    pub const APS_RUN: u64 = 32;
    /// IMU accelerometer RUN (3/2).
    pub const IMU_RUN: u64 = 64;
    /// All of them: DVS data flows.
    pub const STREAMING: u64 = MUX_RUN | TIMESTAMP_RUN | USB_RUN | CHIP_RUN | DVS_RUN;
    /// The timestamp counter runs.
    pub const CLOCK: u64 = MUX_RUN | TIMESTAMP_RUN;
}

/// 2^15 µs: the span of one 15-bit timestamp window.
const WRAP_US: u64 = 1 << 15;
/// Sleep of an idle device thread.
const IDLE_SLEEP: Duration = Duration::from_micros(500);
/// Sleep while waiting for a free host buffer (as-fast-as-possible pacing).
const BUFFER_WAIT: Duration = Duration::from_micros(20);

/// Messages from the control path to the device thread. Dropping the sender shuts it down.
pub(super) enum Command {
    /// The host submitted its bulk transfers.
    Attach {
        sender: BulkSender,
        transfer_bytes: usize,
        /// Transfers the host keeps in flight.
        transfers: usize,
    },
    /// The host cancelled them; acknowledge once the sender is dropped.
    Detach(SyncSender<()>),
    /// A bias write lands at camera time `t_us`.
    Bias {
        t_us: u64,
        bias: BiasAddress,
        word: u16,
    },
    /// A timestamp-reset impulse.
    TimestampReset,
}

pub(super) struct Device {
    shared: Arc<Shared>,
    source: Box<dyn EventSource>,
    rx: Receiver<Command>,
    pacing: Pacing,
    unplug_at_us: Option<u64>,
    encoder: Encoder,
    bulk: Option<(BulkSender, usize)>,
    events: Vec<Event>,
    fifo: Vec<u8>,
    now_us: u64,
    /// Camera time of the last timestamp reset: device time = now − epoch.
    epoch_us: u64,
    pending: VecDeque<(u64, BiasAddress, u16)>,
    /// Real-time anchor: (host instant, camera time) when the clock (re)started.
    anchor: Option<(Instant, u64)>,
    /// Run flags at the latest step.
    flags: u64,
    /// [`Faults::drop_transfer_every`] (0: never).
    drop_every: u64,
    /// Transfers committed to the host so far.
    committed: u64,
    /// Bytes the device FIFO holds (real-time pacing).
    fifo_capacity: usize,
    /// Transfers the host has in flight, ready to take data (real-time pacing).
    in_flight: usize,
    /// Completed transfers the host has not resubmitted yet (during a resubmit stall).
    unresubmitted: usize,
    /// [`Faults::resubmit_stall`] as (start, end) camera time, µs.
    resubmit_stall: Option<(u64, u64)>,
    /// APS frame period and the frame sent (built once), with the camera time of the next one.
    aps: Option<(u64, ApsFrame)>,
    next_aps_us: u64,
    /// IMU sample period, µs, and the camera time of the next one.
    imu_us: Option<u64>,
    next_imu_us: u64,
    /// The source reported its end ([`EventSource::produce`] returned `false`).
    exhausted: bool,
}

/// The frame the emulated camera sends: the full array, a grey ramp along x.
fn ramp_frame() -> ApsFrame {
    let config = DecoderConfig::default();
    let roi = ApsRoi::full(&config);
    let (w, h) = (config.aps_size_x, config.aps_size_y);
    ApsFrame {
        roi,
        width: w,
        height: h,
        global_shutter: true,
        pixels: (0..w as usize * h as usize)
            .map(|i| ((i % w as usize) as u16 * 2) << 6)
            .collect(),
        ..ApsFrame::default()
    }
}

impl Device {
    pub(super) fn new(
        shared: Arc<Shared>,
        source: Box<dyn EventSource>,
        rx: Receiver<Command>,
        pacing: Pacing,
        faults: Faults,
        (aps_interval, imu_interval): (Option<Duration>, Option<Duration>),
        fifo_capacity: usize,
    ) -> Self {
        let us = |d: Duration| (d.as_micros() as u64).max(1);
        Self {
            shared,
            source,
            rx,
            pacing,
            unplug_at_us: match faults.unplug {
                Unplug::Never => None,
                Unplug::AtCameraTimeUs(t) => Some(t),
            },
            encoder: Encoder::default(),
            bulk: None,
            events: Vec::with_capacity(1 << 16),
            fifo: Vec::with_capacity(1 << 20),
            now_us: 0,
            epoch_us: 0,
            pending: VecDeque::new(),
            anchor: None,
            drop_every: faults.drop_transfer_every.unwrap_or(0),
            committed: 0,
            fifo_capacity: fifo_capacity.max(2),
            in_flight: 0,
            unresubmitted: 0,
            resubmit_stall: faults
                .resubmit_stall
                .map(|r| (r.start_us, r.start_us.saturating_add(r.duration_us))),
            aps: aps_interval.map(|d| (us(d), ramp_frame())),
            next_aps_us: 0,
            imu_us: imu_interval.map(us),
            next_imu_us: 0,
            flags: 0,
            exhausted: false,
        }
    }

    /// The thread body; returns when the transport is dropped.
    pub(super) fn run(mut self) {
        while self.handle_commands() {
            if self.shared.unplugged.load(Ordering::Acquire) {
                self.disconnect();
                thread::sleep(IDLE_SLEEP);
                continue;
            }
            let flags = self.shared.run_flags.load(Ordering::Acquire);
            let streaming =
                flags & run_flags::STREAMING == run_flags::STREAMING && self.bulk.is_some();
            let clock_runs = flags & run_flags::CLOCK == run_flags::CLOCK;
            let advance = match self.pacing {
                Pacing::RealTime => clock_runs,
                // Once an exhausted source's last bytes are out, camera time has nothing left
                // to carry: racing it on would only send timestamp-wrap words at full speed.
                Pacing::AsFastAsPossible => streaming && !(self.exhausted && self.fifo.is_empty()),
            };
            if !advance {
                self.anchor = None;
                thread::sleep(IDLE_SLEEP);
                continue;
            }
            let step = self.shared.early_packet_us.load(Ordering::Acquire).max(1);
            let target = self.now_us + step;
            if self.pacing == Pacing::RealTime {
                let (host, cam) = *self.anchor.get_or_insert((Instant::now(), self.now_us));
                let due = host + Duration::from_micros(target - cam);
                let now = Instant::now();
                if due > now {
                    thread::sleep(due - now);
                }
            }
            self.flags = flags;
            self.advance_to(target, streaming);
            if streaming {
                self.flush();
            }
        }
    }

    /// Applies queued commands; `false` once the transport is gone.
    fn handle_commands(&mut self) -> bool {
        loop {
            match self.rx.try_recv() {
                Ok(Command::Attach {
                    sender,
                    transfer_bytes,
                    transfers,
                }) => {
                    self.fifo.clear();
                    self.bulk = Some((sender, transfer_bytes.max(2)));
                    self.in_flight = transfers.max(1);
                    self.unresubmitted = 0;
                }
                Ok(Command::Detach(ack)) => {
                    self.bulk = None;
                    self.fifo.clear();
                    let _ = ack.send(());
                }
                Ok(Command::Bias { t_us, bias, word }) => {
                    // Writes arrive in order and their times never decrease.
                    self.pending.push_back((t_us, bias, word));
                }
                Ok(Command::TimestampReset) => self.timestamp_reset(),
                Err(TryRecvError::Empty) => return true,
                Err(TryRecvError::Disconnected) => return false,
            }
        }
    }

    fn timestamp_reset(&mut self) {
        let device_now = self.now_us - self.epoch_us;
        if self.bulk.is_some() {
            // The encoder only fails on time going backwards, which cannot happen here.
            let _ = self
                .encoder
                .encode_timestamp_reset(device_now, &mut self.fifo);
        } else {
            self.encoder = Encoder::default();
        }
        self.epoch_us = self.now_us;
    }

    fn disconnect(&mut self) {
        if let Some((sender, _)) = self.bulk.take() {
            sender.end(UsbError::NoDevice);
        }
        self.fifo.clear();
    }

    /// Runs camera time to `target`, in segments that end at bias landings, timestamp wraps
    /// and the unplug time.
    fn advance_to(&mut self, target: u64, streaming: bool) {
        while self.now_us < target {
            self.apply_due_biases();
            let device_now = self.now_us - self.epoch_us;
            let wrap_at = self.epoch_us + (device_now / WRAP_US + 1) * WRAP_US;
            let mut seg_end = target.min(wrap_at);
            if let Some(&(t, _, _)) = self.pending.front() {
                seg_end = seg_end.min(t);
            }
            if let Some(u) = self.unplug_at_us {
                if u <= self.now_us {
                    self.shared.unplug();
                    self.disconnect();
                    return;
                }
                seg_end = seg_end.min(u);
            }
            self.events.clear();
            self.exhausted |= !self.source.produce(seg_end, &mut self.events);
            if streaming {
                self.encode_segment();
            }
            self.now_us = seg_end;
            self.shared.camera_us.store(seg_end, Ordering::Release);
            if streaming {
                self.encode_aps_imu();
            }
            if streaming && seg_end == wrap_at {
                // The counter overflows even without events: the device sends the wrap word.
                let _ = self
                    .encoder
                    .encode_time(wrap_at - self.epoch_us, &mut self.fifo);
            }
        }
        self.apply_due_biases();
    }

    /// Sends the APS frame and IMU sample that are due at the current camera time, if those
    /// producers run and the emulated camera has them; a frame that would not fit the host's
    /// free buffers (real-time pacing) is skipped.
    fn encode_aps_imu(&mut self) {
        let device_now = self.now_us - self.epoch_us;
        if let Some(period) = self.imu_us
            && self.flags & run_flags::IMU_RUN != 0
            && self.now_us >= self.next_imu_us
        {
            self.next_imu_us = self.now_us + period;
            let raw = ImuRaw {
                accel: [0, 0, 16384],
                temp: 0,
                gyro: [0, 0, 0],
                accel_scale: 0,
                gyro_scale: 0,
            };
            let _ = self.encoder.encode_imu(device_now, &raw, &mut self.fifo);
        }
        let Some((period, frame)) = self.aps.as_mut() else {
            return;
        };
        if self.flags & run_flags::APS_RUN == 0 || self.now_us < self.next_aps_us {
            return;
        }
        self.next_aps_us = self.now_us + *period;
        if self.pacing == Pacing::RealTime
            && let Some((sender, transfer_bytes)) = self.bulk.as_ref()
            && (self.in_flight == 0
                || sender.free_buffers() * transfer_bytes
                    < self.fifo.len() + frame.pixels.len() * 5)
        {
            return;
        }
        frame.start_us = device_now;
        frame.end_us = device_now;
        let _ = self.encoder.encode_aps_frame(frame, &mut self.fifo);
    }

    fn apply_due_biases(&mut self) {
        while let Some(&(t, bias, word)) = self.pending.front() {
            if t > self.now_us {
                break;
            }
            self.pending.pop_front();
            self.source.apply_bias(self.now_us.max(t), bias, word);
        }
    }

    /// Encodes the events of the current segment into the device FIFO, or drops them (counted)
    /// when real-time pacing finds no room at the host.
    fn encode_segment(&mut self) {
        if self.events.is_empty() {
            return;
        }
        let Some((sender, transfer_bytes)) = self.bulk.as_ref() else {
            return;
        };
        if self.pacing == Pacing::RealTime {
            // What fits in the FIFO and the transfers in flight that have a host buffer to
            // complete into (at most 6 bytes an event: row, column, time words) is kept; the
            // FPGA drops the rest and counts it.
            let in_flight = self.in_flight.min(sender.free_buffers()) * transfer_bytes;
            let room = (self.fifo_capacity + in_flight).saturating_sub(self.fifo.len()) / 6;
            if room < self.events.len() {
                let lost = (self.events.len() - room) as u64;
                self.shared.dvs_dropped.fetch_add(lost, Ordering::AcqRel);
                self.events.truncate(room);
                if self.events.is_empty() {
                    return;
                }
            }
        }
        let n = self.events.len() as u64;
        if self.epoch_us > 0 {
            let epoch = self.epoch_us;
            self.events
                .iter_mut()
                .for_each(|e| e.t_us = e.t_us.saturating_sub(epoch));
        }
        match self.encoder.encode_events(&self.events, &mut self.fifo) {
            Ok(()) => {
                self.shared.dvs_events.fetch_add(n, Ordering::AcqRel);
            }
            // A source that breaks its contract (time backwards, off-sensor coordinate):
            // nothing was written; the events are counted as dropped.
            Err(_) => {
                self.shared.dvs_dropped.fetch_add(n, Ordering::AcqRel);
            }
        }
    }

    /// Commits the FIFO: full transfers, then the short remainder (early-packet commit). In
    /// real-time pacing only into the transfers in flight: what they cannot take stays in the
    /// FIFO for the next step.
    fn flush(&mut self) {
        if self.pacing == Pacing::RealTime {
            self.resubmit();
        }
        let mut pos = 0;
        while pos < self.fifo.len() {
            let Some((sender, transfer_bytes)) = self.bulk.as_mut() else {
                break;
            };
            let end = (pos + *transfer_bytes).min(self.fifo.len());
            match self.pacing {
                Pacing::AsFastAsPossible if sender.free_buffers() == 0 => {
                    // Lossless pacing: wait for the consumer, but stay responsive to the host.
                    thread::sleep(BUFFER_WAIT);
                    if !self.handle_commands() || self.shared.unplugged.load(Ordering::Acquire) {
                        break;
                    }
                    continue;
                }
                // No transfer in flight, or no host buffer for one to complete into: the data
                // waits in the FIFO.
                Pacing::RealTime if self.in_flight == 0 || sender.free_buffers() == 0 => break,
                _ => {}
            }
            if let Some(chunk) = self.fifo.get(pos..end) {
                // Stamped with camera time: what a real-time host's clock would read.
                self.committed += 1;
                if self.drop_every > 0 && self.committed.is_multiple_of(self.drop_every) {
                    sender.discard(chunk);
                } else {
                    sender.send_at(chunk, self.now_us);
                }
            }
            if self.pacing == Pacing::RealTime {
                self.in_flight -= 1;
                self.unresubmitted += 1;
                self.resubmit();
            }
            pos = end;
        }
        if pos >= self.fifo.len() {
            self.fifo.clear();
        } else {
            // No transfer in flight: the rest waits in the FIFO (a move, not an allocation).
            self.fifo.drain(..pos);
        }
    }

    /// The host resubmits its completed transfers, unless a resubmit stall is in force.
    fn resubmit(&mut self) {
        let stalled = self
            .resubmit_stall
            .is_some_and(|(start, end)| self.now_us >= start && self.now_us < end);
        if !stalled {
            self.in_flight += core::mem::take(&mut self.unresubmitted);
        }
    }
}

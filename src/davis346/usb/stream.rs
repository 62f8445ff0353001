//! Delivery of bulk-IN buffers from the USB side to the consumer, wait-free and allocation-free.
//!
//! A [`crate::recycle`] channel connects the thread that completes USB transfers (libusb's event
//! thread, or the emulated camera's device thread) with the consumer (the driver's caller). All
//! [`BulkBuffer`]s are allocated once, at [`bulk_channel`]; they circulate between the two
//! rings. The USB side copies a completed transfer into a free buffer and pushes it to the filled
//! ring; the consumer pops it, reads it, and returns it. Neither side ever blocks the other: when
//! the consumer falls behind and no free buffer is left, the USB side drops that transfer and
//! counts it ([`BulkStats::dropped_transfers`]) instead of waiting.
//!
//! No loss is silent to the consumer either: every delivered [`BulkBuffer`] carries the
//! transfers and bytes lost since the previous delivered one ([`BulkBuffer::lost_before`]) and
//! the time it completed ([`BulkBuffer::arrival_us`]), so the decoder can resynchronise its time
//! base across the gap ([`crate::davis346::wire::Decoder::note_loss`]).
//!
//! The end of the stream (unplug, stall, transfer error, or a host stop) is published once through
//! [`BulkSender::end`]; the consumer sees it as a typed [`UsbError`] after it has drained every
//! buffer delivered before the end, so no data is lost at the tail.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::davis346::wire::StreamGap;

use super::error::UsbError;
use crate::recycle::{self, Drainer, Filler};

/// How long the consumer sleeps between looks at an empty ring, µs. Short against a transfer
/// period (8 KiB at 12 M events/s ≈ 300 µs), long enough not to spin.
pub const RECV_POLL_US: u64 = 100;

/// One pre-allocated bulk buffer: the bytes of one USB transfer, with what was lost before it.
#[derive(Debug)]
pub struct BulkBuffer {
    data: Box<[u8]>,
    len: usize,
    lost_transfers: u64,
    lost_bytes: u64,
    arrival_us: u64,
}

impl BulkBuffer {
    /// An empty buffer holding up to `capacity` bytes.
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            data: vec![0u8; capacity].into_boxed_slice(),
            len: 0,
            lost_transfers: 0,
            lost_bytes: 0,
            arrival_us: 0,
        }
    }

    /// What the stream lost between the previous delivered buffer and this one (transfers the
    /// consumer had no free buffer for, bytes cut from oversized transfers): `None` when nothing
    /// was lost. `elapsed_us` is left `None`; the driver fills it in from arrival times.
    #[inline]
    pub fn lost_before(&self) -> Option<StreamGap> {
        (self.lost_transfers > 0 || self.lost_bytes > 0).then_some(StreamGap {
            transfers: self.lost_transfers,
            bytes: self.lost_bytes,
            elapsed_us: None,
        })
    }

    /// When the transfer completed, µs on the sender's clock: host time since the stream was
    /// created for a real camera, camera time for the emulated one. Only differences between
    /// buffers of one stream mean anything.
    #[inline]
    pub fn arrival_us(&self) -> u64 {
        self.arrival_us
    }

    /// The transfer's bytes.
    #[inline]
    pub fn bytes(&self) -> &[u8] {
        self.data.get(..self.len).unwrap_or(&[])
    }

    /// Bytes the buffer can hold (the transfer size).
    #[inline]
    pub fn capacity(&self) -> usize {
        self.data.len()
    }

    /// Replaces the contents with `src`; returns the bytes that did not fit (0 normally).
    #[inline]
    pub fn fill_from(&mut self, src: &[u8]) -> usize {
        let n = src.len().min(self.data.len());
        if let (Some(dst), Some(s)) = (self.data.get_mut(..n), src.get(..n)) {
            dst.copy_from_slice(s);
        }
        self.len = n;
        src.len() - n
    }
}

/// Counters of a bulk stream, readable from both sides at any time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct BulkStats {
    /// Transfers delivered to the consumer.
    pub delivered_transfers: u64,
    /// Bytes delivered to the consumer.
    pub delivered_bytes: u64,
    /// Transfers dropped because the consumer had no free buffer left (host-side overrun).
    pub dropped_transfers: u64,
    /// Bytes of those dropped transfers.
    pub dropped_bytes: u64,
}

#[derive(Debug)]
struct Shared {
    /// Start of the stream's host clock ([`BulkBuffer::arrival_us`]).
    created: Instant,
    ended: AtomicBool,
    /// Written once when the stream ends; only touched off the steady-state path.
    end: Mutex<Option<UsbError>>,
    delivered_transfers: AtomicU64,
    delivered_bytes: AtomicU64,
    dropped_transfers: AtomicU64,
    dropped_bytes: AtomicU64,
}

impl Shared {
    fn stats(&self) -> BulkStats {
        BulkStats {
            delivered_transfers: self.delivered_transfers.load(Ordering::Relaxed),
            delivered_bytes: self.delivered_bytes.load(Ordering::Relaxed),
            dropped_transfers: self.dropped_transfers.load(Ordering::Relaxed),
            dropped_bytes: self.dropped_bytes.load(Ordering::Relaxed),
        }
    }
}

/// The USB side of a bulk stream (held by the transfer-completion code).
#[derive(Debug)]
pub struct BulkSender {
    ring: Filler<BulkBuffer>,
    shared: Arc<Shared>,
    /// Losses not yet reported to the consumer (attached to the next delivered buffer).
    pending_lost_transfers: u64,
    pending_lost_bytes: u64,
}

/// The consumer side of a bulk stream.
#[derive(Debug)]
pub struct BulkReceiver {
    ring: Drainer<BulkBuffer>,
    shared: Arc<Shared>,
}

/// A bulk stream of `buffers` recycled buffers of `transfer_bytes` each (both at least 1).
pub fn bulk_channel(buffers: usize, transfer_bytes: usize) -> (BulkSender, BulkReceiver) {
    let buffer = || BulkBuffer::with_capacity(transfer_bytes.max(2));
    let (filler, drainer) = recycle::channel((0..buffers).map(|_| buffer()).collect(), buffer);
    let shared = Arc::new(Shared {
        created: Instant::now(),
        ended: AtomicBool::new(false),
        end: Mutex::new(None),
        delivered_transfers: AtomicU64::new(0),
        delivered_bytes: AtomicU64::new(0),
        dropped_transfers: AtomicU64::new(0),
        dropped_bytes: AtomicU64::new(0),
    });
    (
        BulkSender {
            ring: filler,
            shared: Arc::clone(&shared),
            pending_lost_transfers: 0,
            pending_lost_bytes: 0,
        },
        BulkReceiver {
            ring: drainer,
            shared,
        },
    )
}

impl BulkSender {
    /// Delivers one completed transfer: copies `bytes` into a free buffer and publishes it,
    /// stamped with the host time since the stream was created. Returns `false`, counting a
    /// drop, when the consumer has no free buffer left. Wait-free, no allocation.
    #[inline]
    pub fn send(&mut self, bytes: &[u8]) -> bool {
        let now = micros_since(self.shared.created);
        self.send_at(bytes, now)
    }

    /// [`BulkSender::send`] with the completion time given, µs on the sender's own clock (the
    /// emulated camera passes camera time, so that a consumer's loss recovery sees the times a
    /// real-time host would).
    #[inline]
    pub fn send_at(&mut self, bytes: &[u8], arrival_us: u64) -> bool {
        let Some(mut buf) = self.ring.take_free() else {
            self.count_drop(1, bytes.len());
            return false;
        };
        let lost = buf.fill_from(bytes);
        buf.lost_transfers = core::mem::take(&mut self.pending_lost_transfers);
        buf.lost_bytes = core::mem::take(&mut self.pending_lost_bytes);
        buf.arrival_us = arrival_us;
        let len = buf.len;
        match self.ring.submit(buf) {
            Ok(()) => {
                self.shared
                    .delivered_transfers
                    .fetch_add(1, Ordering::Relaxed);
                self.shared
                    .delivered_bytes
                    .fetch_add(len as u64, Ordering::Relaxed);
                if lost > 0 {
                    // The cut tail was lost after this buffer: reported with the next one.
                    self.count_drop(1, lost);
                }
                true
            }
            // Cannot happen (the ring holds every buffer); counted rather than lost silently.
            Err(b) => {
                self.pending_lost_transfers += b.lost_transfers;
                self.pending_lost_bytes += b.lost_bytes;
                self.count_drop(1, bytes.len());
                false
            }
        }
    }

    /// Counts a completed transfer as lost without delivering it, as [`BulkSender::send`] does
    /// when no buffer is free: for fault injection (the emulated camera's
    /// [`crate::davis346::emulated::Faults::drop_transfer_every`]).
    pub fn discard(&mut self, bytes: &[u8]) {
        self.count_drop(1, bytes.len());
    }

    fn count_drop(&mut self, transfers: u64, bytes: usize) {
        self.pending_lost_transfers += transfers;
        self.pending_lost_bytes += bytes as u64;
        self.shared
            .dropped_transfers
            .fetch_add(transfers, Ordering::Relaxed);
        self.shared
            .dropped_bytes
            .fetch_add(bytes as u64, Ordering::Relaxed);
    }

    /// Free buffers the consumer has handed back, i.e. transfers that can be delivered now.
    #[inline]
    pub fn free_buffers(&self) -> usize {
        self.ring.free_items()
    }

    /// Ends the stream with `reason`; the first reason wins. The consumer sees it after it has
    /// drained the buffers delivered before.
    pub fn end(&self, reason: UsbError) {
        if let Ok(mut slot) = self.shared.end.lock()
            && slot.is_none()
        {
            *slot = Some(reason);
        }
        self.shared.ended.store(true, Ordering::Release);
    }

    /// True once [`BulkSender::end`] was called.
    pub fn is_ended(&self) -> bool {
        self.shared.ended.load(Ordering::Acquire)
    }

    /// The stream's counters.
    pub fn stats(&self) -> BulkStats {
        self.shared.stats()
    }
}

/// Whole µs since `t0`, saturating.
#[inline]
fn micros_since(t0: Instant) -> u64 {
    u64::try_from(t0.elapsed().as_micros()).unwrap_or(u64::MAX)
}

impl Drop for BulkSender {
    /// A sender that disappears without a reason ends the stream as stopped, so the consumer
    /// never waits for data that cannot come.
    fn drop(&mut self) {
        self.end(UsbError::StreamStopped);
    }
}

impl BulkReceiver {
    /// The next delivered transfer, waiting up to `timeout` (sleeping, not spinning).
    ///
    /// `Ok(None)` on timeout; `Err` once the stream has ended and every buffer delivered before
    /// the end has been taken. Give the buffer back with [`BulkReceiver::recycle`].
    pub fn recv(&mut self, timeout: Duration) -> Result<Option<BulkBuffer>, UsbError> {
        let mut deadline: Option<Instant> = None;
        loop {
            if let Some(buf) = self.ring.pop() {
                return Ok(Some(buf));
            }
            if self.shared.ended.load(Ordering::Acquire) {
                // A buffer may have been pushed between the pop and the flag; look once more.
                if let Some(buf) = self.ring.pop() {
                    return Ok(Some(buf));
                }
                return Err(self.end_reason());
            }
            let now = Instant::now();
            let until = *deadline.get_or_insert(now + timeout);
            if now >= until {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_micros(RECV_POLL_US).min(until - now));
        }
    }

    /// Completed transfers waiting in the ring for the consumer (the host ring's occupancy).
    #[inline]
    pub fn waiting_transfers(&self) -> usize {
        self.ring.waiting()
    }

    /// Hands a buffer back for reuse. Wait-free.
    #[inline]
    pub fn recycle(&mut self, buf: BulkBuffer) {
        self.ring.recycle(buf);
    }

    /// Why the stream ended, if it has.
    pub fn end_reason(&self) -> UsbError {
        self.shared
            .end
            .lock()
            .ok()
            .and_then(|s| s.clone())
            .unwrap_or(UsbError::StreamStopped)
    }

    /// True once the stream has ended (buffers may still be waiting).
    pub fn is_ended(&self) -> bool {
        self.shared.ended.load(Ordering::Acquire)
    }

    /// The stream's counters.
    pub fn stats(&self) -> BulkStats {
        self.shared.stats()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_circulate_without_loss() {
        let (mut tx, mut rx) = bulk_channel(2, 8);
        assert!(tx.send(&[1, 2, 3]));
        assert!(tx.send(&[4]));
        // Both buffers are with the consumer: the third transfer is dropped and counted.
        assert!(!tx.send(&[5, 6]));
        let a = rx.recv(Duration::ZERO).unwrap().unwrap();
        assert_eq!(a.bytes(), &[1, 2, 3]);
        rx.recycle(a);
        assert!(tx.send(&[7; 10])); // truncated to the 8-byte capacity, the rest counted
        let s = rx.stats();
        assert_eq!(s.delivered_transfers, 3);
        assert_eq!(s.dropped_transfers, 2);
        assert_eq!(s.dropped_bytes, 2 + 2);
        let b = rx.recv(Duration::ZERO).unwrap().unwrap();
        assert_eq!((b.bytes(), b.lost_before()), (&[4u8][..], None));
        rx.recycle(b);
        let b = rx.recv(Duration::ZERO).unwrap().unwrap();
        assert_eq!(b.bytes(), &[7; 8]);
        // The consumer learns of the dropped transfer with the next buffer it gets.
        let gap = b.lost_before().unwrap();
        assert_eq!((gap.transfers, gap.bytes), (1, 2));
        assert!(rx.recv(Duration::from_millis(1)).unwrap().is_none());
        rx.recycle(b);
        // The truncated tail of [7; 10] is reported with the buffer after it.
        assert!(tx.send_at(&[8], 1234));
        let b = rx.recv(Duration::ZERO).unwrap().unwrap();
        let gap = b.lost_before().unwrap();
        assert_eq!((gap.transfers, gap.bytes, b.arrival_us()), (1, 2, 1234));
    }

    #[test]
    fn discarded_transfers_are_counted_and_reported_in_order() {
        let (mut tx, mut rx) = bulk_channel(4, 8);
        assert!(tx.send_at(&[1, 1], 10));
        tx.discard(&[2, 2, 2, 2]);
        tx.discard(&[3, 3]);
        assert!(tx.send_at(&[4, 4], 40));
        let a = rx.recv(Duration::ZERO).unwrap().unwrap();
        assert_eq!((a.lost_before(), a.arrival_us()), (None, 10));
        let b = rx.recv(Duration::ZERO).unwrap().unwrap();
        let gap = b.lost_before().unwrap();
        assert_eq!((gap.transfers, gap.bytes, b.arrival_us()), (2, 6, 40));
        let s = rx.stats();
        assert_eq!(
            (s.delivered_transfers, s.dropped_transfers, s.dropped_bytes),
            (2, 2, 6)
        );
    }

    #[test]
    fn end_is_seen_after_the_tail_is_drained() {
        let (mut tx, mut rx) = bulk_channel(4, 8);
        assert!(tx.send(&[9, 9]));
        tx.end(UsbError::NoDevice);
        tx.end(UsbError::Stall); // first reason wins
        assert_eq!(rx.recv(Duration::ZERO).unwrap().unwrap().bytes(), &[9, 9]);
        assert_eq!(rx.recv(Duration::ZERO).unwrap_err(), UsbError::NoDevice);
    }

    #[test]
    fn dropped_sender_ends_as_stopped() {
        let (tx, mut rx) = bulk_channel(1, 8);
        drop(tx);
        assert_eq!(
            rx.recv(Duration::ZERO).unwrap_err(),
            UsbError::StreamStopped
        );
    }
}

//! Pre-allocated event batches recycled between the ingest thread and one consumer.
//!
//! Each consumer owns a [`crate::recycle`] channel of batches: every batch is allocated once, at
//! [`batch_channel`], and then only travels between ingest and the consumer, so the steady state
//! neither allocates nor locks. When the consumer is slow the free ring runs dry and the ingest
//! thread drops the events instead of waiting: the count is kept, attached to the next batch
//! that does get through ([`Batch::dropped_before`]) and summed in [`BatchSender::dropped_events`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long [`BatchSender::send_lossless`] sleeps between looks for a free batch, so that a
/// waiting ingest thread leaves the cores to the consumers it waits for.
pub const LOSSLESS_WAIT: Duration = Duration::from_micros(50);

use crate::events::{Event, EventBatch};
use crate::recycle::{self, Drainer, Filler};

/// One batch of decoded events in flight, stamped with the host time it was decoded.
#[derive(Debug)]
pub struct Batch {
    /// The events, oldest first.
    pub events: EventBatch,
    /// Host time at which the transfer holding these events was decoded.
    pub decoded_at: Instant,
    /// Events this consumer lost to backpressure since the previous delivered batch.
    pub dropped_before: u64,
    /// Events lost before ingest could hand them on (the camera's FIFO, the host's USB ring,
    /// the decoder), since the previous delivered batch. For raw transfers lost whole the count
    /// is an upper bound: one event per lost 16-bit word.
    pub upstream_lost_before: u64,
}

impl Batch {
    /// True when events were lost just before this batch, anywhere upstream of the consumer.
    pub fn follows_loss(&self) -> bool {
        self.dropped_before > 0 || self.upstream_lost_before > 0
    }
}

/// The ingest side of a consumer's pair of rings.
pub struct BatchSender {
    ring: Filler<Batch>,
    pending_dropped: u64,
    pending_upstream: u64,
    dropped_events: u64,
    dropped_batches: u64,
}

/// The consumer side of a pair of rings.
pub struct BatchReceiver {
    ring: Drainer<Batch>,
}

/// `batches` batches of `batch_events` events each, all initially free.
pub fn batch_channel(batches: usize, batch_events: usize) -> (BatchSender, BatchReceiver) {
    let now = Instant::now();
    let batch = || Batch {
        events: EventBatch::with_capacity(batch_events),
        decoded_at: now,
        dropped_before: 0,
        upstream_lost_before: 0,
    };
    let (filler, drainer) = recycle::channel((0..batches).map(|_| batch()).collect(), batch);
    (
        BatchSender {
            ring: filler,
            pending_dropped: 0,
            pending_upstream: 0,
            dropped_events: 0,
            dropped_batches: 0,
        },
        BatchReceiver { ring: drainer },
    )
}

impl BatchSender {
    /// Copies `events` to the consumer in as many batches as needed, stamped `decoded_at`.
    /// Never blocks and never allocates: when no free batch is left, the remaining events are
    /// dropped and counted. Returns the number of events dropped by this call.
    pub fn send(&mut self, events: &[Event], decoded_at: Instant) -> u64 {
        let rest = self.fill_free(events, decoded_at);
        self.drop_events(rest.len() as u64)
    }

    /// [`BatchSender::send`] without loss, for a source that can wait (a file replayed as fast
    /// as possible): when no free batch is left it sleeps [`LOSSLESS_WAIT`] and tries again,
    /// until the consumer frees one or `stop` is set (then the rest is dropped and counted, as
    /// `send` would). Not for a live camera, whose FIFO does not wait. Returns the number of
    /// events dropped (0 unless stopped).
    pub fn send_lossless(
        &mut self,
        mut events: &[Event],
        decoded_at: Instant,
        stop: &AtomicBool,
    ) -> u64 {
        loop {
            events = self.fill_free(events, decoded_at);
            if events.is_empty() {
                return 0;
            }
            if stop.load(Ordering::Acquire) {
                return self.drop_events(events.len() as u64);
            }
            std::thread::sleep(LOSSLESS_WAIT);
        }
    }

    /// Copies the head of `events` into free batches and submits them; returns what did not
    /// fit (no free batch left).
    fn fill_free<'e>(&mut self, mut events: &'e [Event], decoded_at: Instant) -> &'e [Event] {
        while !events.is_empty() {
            let Some(mut batch) = self.ring.take_free() else {
                break;
            };
            batch.events.clear();
            let n = events.len().min(batch.events.capacity());
            let (head, tail) = events.split_at(n);
            batch.events.as_mut_vec().extend_from_slice(head);
            events = tail;
            batch.decoded_at = decoded_at;
            batch.dropped_before = core::mem::take(&mut self.pending_dropped);
            batch.upstream_lost_before = core::mem::take(&mut self.pending_upstream);
            if let Err(b) = self.ring.submit(batch) {
                // Unreachable while every batch is in one of the two rings; kept lossless anyway.
                self.drop_events(b.events.len() as u64);
                self.pending_dropped += b.dropped_before;
                self.pending_upstream += b.upstream_lost_before;
                drop(b);
            }
        }
        events
    }

    /// Counts `dropped` events lost to backpressure; returns `dropped`.
    fn drop_events(&mut self, dropped: u64) -> u64 {
        if dropped > 0 {
            self.dropped_batches += 1;
            self.pending_dropped += dropped;
            self.dropped_events += dropped;
        }
        dropped
    }

    /// Records `events` lost upstream of this queue (camera, USB ring, decoder); the count is
    /// attached to the next batch that is sent ([`Batch::upstream_lost_before`]).
    pub fn note_upstream_loss(&mut self, events: u64) {
        self.pending_upstream = self.pending_upstream.saturating_add(events);
    }

    /// Events dropped because the consumer had no free batch, since creation.
    pub fn dropped_events(&self) -> u64 {
        self.dropped_events
    }

    /// Times a send found no free batch.
    pub fn dropped_batches(&self) -> u64 {
        self.dropped_batches
    }

    /// Filled batches waiting for the consumer (the queue depth).
    pub fn depth(&self) -> usize {
        self.ring.depth()
    }
}

impl BatchReceiver {
    /// The oldest filled batch, if any. Give it back with [`BatchReceiver::recycle`].
    pub fn pop(&mut self) -> Option<Batch> {
        self.ring.pop()
    }

    /// Returns a batch to the ingest thread for reuse. Wait-free.
    pub fn recycle(&mut self, batch: Batch) {
        self.ring.recycle(batch);
    }

    /// True when the ingest side has gone away and nothing is left to read.
    pub fn is_abandoned(&self) -> bool {
        self.ring.is_abandoned()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Polarity;

    fn events(n: usize) -> Vec<Event> {
        (0..n as u64)
            .map(|t| Event::new(t, 1, 1, Polarity::On))
            .collect()
    }

    #[test]
    fn splits_into_batches_and_recycles() {
        let (mut tx, mut rx) = batch_channel(4, 10);
        assert_eq!(tx.send(&events(25), Instant::now()), 0);
        assert_eq!(tx.depth(), 3);
        let mut total = 0;
        while let Some(b) = rx.pop() {
            total += b.events.len();
            rx.recycle(b);
        }
        assert_eq!(total, 25);
        assert_eq!(tx.depth(), 0);
    }

    #[test]
    fn lossless_send_waits_for_a_slow_consumer() {
        let (mut tx, mut rx) = batch_channel(2, 10);
        let stop = AtomicBool::new(false);
        let sent = std::sync::Arc::new(AtomicBool::new(false));
        let done = sent.clone();
        // The consumer drains until the sender has returned and the ring is empty, so a send
        // that dropped events fails the comparison below instead of hanging the test.
        let consumer = std::thread::spawn(move || {
            let mut seen = Vec::new();
            loop {
                match rx.pop() {
                    Some(b) => {
                        seen.extend(b.events.as_slice().iter().map(|e| e.t_us));
                        std::thread::sleep(Duration::from_millis(1));
                        rx.recycle(b);
                    }
                    None if done.load(Ordering::Acquire) => break,
                    None => std::thread::yield_now(),
                }
            }
            seen
        });
        assert_eq!(tx.send_lossless(&events(95), Instant::now(), &stop), 0);
        sent.store(true, Ordering::Release);
        let seen = consumer.join().unwrap();
        assert_eq!(seen, (0..95).collect::<Vec<u64>>());
        assert_eq!(tx.dropped_events(), 0);
    }

    #[test]
    fn lossless_send_gives_up_counted_when_stopped() {
        let (mut tx, _rx) = batch_channel(2, 10);
        let stop = AtomicBool::new(true);
        assert_eq!(tx.send_lossless(&events(27), Instant::now(), &stop), 7);
        assert_eq!(tx.dropped_events(), 7);
        assert_eq!(tx.depth(), 2);
    }

    #[test]
    fn a_slow_consumer_costs_counted_drops_not_waits() {
        let (mut tx, mut rx) = batch_channel(2, 10);
        assert_eq!(tx.send(&events(20), Instant::now()), 0);
        assert_eq!(tx.send(&events(7), Instant::now()), 7);
        assert_eq!(tx.dropped_events(), 7);
        assert_eq!(tx.dropped_batches(), 1);
        let b = rx.pop().unwrap();
        assert_eq!(b.dropped_before, 0);
        rx.recycle(b);
        assert_eq!(tx.send(&events(3), Instant::now()), 0);
        let _ = rx.pop().unwrap();
        let b = rx.pop().unwrap();
        assert_eq!(
            b.dropped_before, 7,
            "the drop is reported with the next batch"
        );
        assert!(b.follows_loss() && b.upstream_lost_before == 0);
    }

    #[test]
    fn upstream_losses_ride_on_the_next_batch_sent() {
        let (mut tx, mut rx) = batch_channel(4, 10);
        tx.note_upstream_loss(5);
        assert_eq!(tx.send(&[], Instant::now()), 0); // nothing to send: the note waits
        tx.note_upstream_loss(2);
        assert_eq!(tx.send(&events(12), Instant::now()), 0);
        let a = rx.pop().unwrap();
        let b = rx.pop().unwrap();
        assert_eq!((a.upstream_lost_before, a.dropped_before), (7, 0));
        assert!(a.follows_loss() && !b.follows_loss());
        assert_eq!(
            tx.dropped_events(),
            0,
            "upstream losses are not queue drops"
        );
    }
}

//! Buffers allocated once and recycled between one producer and one consumer.
//!
//! A recycling channel is a pair of wait-free single-producer/single-consumer `rtrb` rings:
//!
//! ```text
//!   producer  --full ring-->  consumer
//!   producer  <--free ring--  consumer
//! ```
//!
//! Every item is created at [`channel`] and put in the free ring; afterwards items only travel
//! around the two rings, so the steady state neither allocates nor locks. The producer takes a
//! free item ([`Filler::take_free`]), fills it and submits it ([`Filler::submit`]); the consumer
//! pops it ([`Drainer::pop`]), reads it and gives it back ([`Drainer::recycle`]). When the
//! consumer falls behind, the free ring runs dry and `take_free` says so at once: the producer
//! decides what to drop and counts it, it never waits.
//!
//! Invariant: every item is in exactly one of the two rings or held by one side, and each ring
//! has room for all of them — so a submit or a recycle never finds its ring full.

use rtrb::{Consumer, Producer, RingBuffer};

/// The producer side of a recycling channel.
#[derive(Debug)]
pub struct Filler<T> {
    free: Consumer<T>,
    full: Producer<T>,
    capacity: usize,
}

/// The consumer side of a recycling channel.
#[derive(Debug)]
pub struct Drainer<T> {
    full: Consumer<T>,
    free: Producer<T>,
}

/// A recycling channel of `items` (at least one: an empty list gets `fallback()` as its only
/// item), all initially free.
pub fn channel<T>(mut items: Vec<T>, fallback: impl FnOnce() -> T) -> (Filler<T>, Drainer<T>) {
    if items.is_empty() {
        items.push(fallback());
    }
    let capacity = items.len();
    let (mut free_tx, free_rx) = RingBuffer::new(capacity);
    let (full_tx, full_rx) = RingBuffer::new(capacity);
    for item in items {
        // Cannot fail: the ring holds exactly `capacity` slots.
        let _ = free_tx.push(item);
    }
    (
        Filler {
            free: free_rx,
            full: full_tx,
            capacity,
        },
        Drainer {
            full: full_rx,
            free: free_tx,
        },
    )
}

impl<T> Filler<T> {
    /// A free item to fill, or `None` when the consumer holds or has not yet read every item.
    /// Wait-free.
    #[inline]
    pub fn take_free(&mut self) -> Option<T> {
        self.free.pop().ok()
    }

    /// Hands a filled item to the consumer. Wait-free. By the channel's invariant this cannot
    /// fail; should it, the item is given back rather than lost silently.
    #[inline]
    pub fn submit(&mut self, item: T) -> Result<(), T> {
        self.full
            .push(item)
            .map_err(|rtrb::PushError::Full(item)| item)
    }

    /// Free items the consumer has handed back, i.e. what can be filled now.
    #[inline]
    pub fn free_items(&self) -> usize {
        self.free.slots()
    }

    /// Filled items waiting for the consumer (the queue depth).
    #[inline]
    pub fn depth(&self) -> usize {
        self.capacity - self.full.slots()
    }

    /// Items in the channel.
    pub fn capacity(&self) -> usize {
        self.capacity
    }
}

impl<T> Drainer<T> {
    /// The oldest filled item, if any. Wait-free; give it back with [`Drainer::recycle`].
    #[inline]
    pub fn pop(&mut self) -> Option<T> {
        self.full.pop().ok()
    }

    /// Returns an item to the producer for reuse. Wait-free.
    #[inline]
    pub fn recycle(&mut self, item: T) {
        // Cannot fail: the free ring has room for every item of the channel.
        let _ = self.free.push(item);
    }

    /// Filled items waiting to be read. Wait-free.
    #[inline]
    pub fn waiting(&self) -> usize {
        self.full.slots()
    }

    /// True when the producer has gone away and nothing is left to read.
    pub fn is_abandoned(&self) -> bool {
        self.full.is_abandoned() && self.full.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn items_circulate_and_a_dry_free_ring_says_so() {
        let items: Vec<Vec<u8>> = (0..2).map(|_| Vec::with_capacity(4)).collect();
        let (mut fill, mut drain) = channel(items, Vec::new);
        assert_eq!(fill.capacity(), 2);
        let mut a = fill.take_free().unwrap();
        a.push(1);
        fill.submit(a).unwrap();
        let mut b = fill.take_free().unwrap();
        b.push(2);
        fill.submit(b).unwrap();
        assert_eq!(fill.depth(), 2);
        // Both items are with the consumer: nothing to fill until one comes back.
        assert!(fill.take_free().is_none());
        let first = drain.pop().unwrap();
        assert_eq!(first, [1]);
        drain.recycle(first);
        assert_eq!(fill.free_items(), 1);
        assert_eq!(fill.depth(), 1);
        // The recycled item keeps its allocation: reuse never allocates.
        let again = fill.take_free().unwrap();
        assert!(again.capacity() >= 4);
    }

    #[test]
    fn an_empty_list_still_gets_one_item_and_abandonment_is_seen() {
        let (mut fill, mut drain) = channel(Vec::new(), || 7u32);
        assert_eq!(fill.capacity(), 1);
        let x = fill.take_free().unwrap();
        fill.submit(x).unwrap();
        drop(fill);
        assert!(!drain.is_abandoned(), "an item is still waiting");
        assert_eq!(drain.pop(), Some(7));
        assert!(drain.is_abandoned());
    }
}

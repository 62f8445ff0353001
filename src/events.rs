//! Polarity events and the reusable batches they travel in.
//!
//! # Memory layout
//!
//! [`Event`] is a 16-byte, 8-byte-aligned `#[repr(C)]` record (array of structures): a `u64`
//! timestamp in µs, then `x`, `y` and the polarity. Every consumer downstream of the decoder reads
//! all four fields of each event together — the rate window counts them, the frame builder scatters
//! `(polarity, y, x)` into a count image — so one record per event touches one quarter of a cache
//! line and streams linearly. The SIMD work of the project (patch normalisation, SAD) runs on dense
//! frames and descriptors, never on events, so a structure-of-arrays layout would buy nothing and
//! would cost four write streams in the decoder. 16 bytes keep 4 events per 64-byte line exactly,
//! with no event straddling two lines.
//!
//! Coordinates follow the DAVIS USB convention: origin at the top-left pixel, `x` the column
//! (0..[`WIDTH`]), `y` the row (0..[`HEIGHT`]).

/// Pixel columns of the DAVIS346 DVS array.
pub const WIDTH: u16 = 346;
/// Pixel rows of the DAVIS346 DVS array.
pub const HEIGHT: u16 = 260;
/// Pixels of the DAVIS346 DVS array (346 × 260 = 89,960).
pub const PIXELS: usize = WIDTH as usize * HEIGHT as usize;

/// Direction of the brightness change that fired an event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default)]
#[repr(u8)]
pub enum Polarity {
    /// Darker: log intensity fell by the OFF threshold (wire code 2, `p = 0`).
    #[default]
    Off = 0,
    /// Brighter: log intensity rose by the ON threshold (wire code 3, `p = 1`).
    On = 1,
}

impl Polarity {
    /// The polarity of a wire/CSV bit: 1 is ON, 0 is OFF (only bit 0 is looked at).
    #[inline]
    pub const fn from_bit(bit: u8) -> Self {
        if bit & 1 == 1 { Self::On } else { Self::Off }
    }

    /// 1 for ON, 0 for OFF: the `p` column of the CSV outputs and the channel index of frames.
    #[inline]
    pub const fn bit(self) -> u8 {
        self as u8
    }
}

/// One DVS polarity event.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[repr(C, align(8))]
pub struct Event {
    /// Camera time in µs, 64-bit and monotonic across timestamp wraps.
    pub t_us: u64,
    /// Column, 0..[`WIDTH`].
    pub x: u16,
    /// Row, 0..[`HEIGHT`].
    pub y: u16,
    /// ON or OFF.
    pub polarity: Polarity,
}

const _: () = assert!(core::mem::size_of::<Event>() == 16);

impl Event {
    /// An event at `t_us` µs, pixel (`x`, `y`), with `polarity`.
    #[inline]
    pub const fn new(t_us: u64, x: u16, y: u16, polarity: Polarity) -> Self {
        Self {
            t_us,
            x,
            y,
            polarity,
        }
    }

    /// Row-major pixel index `y · 346 + x`, the offset of this pixel in a frame.
    #[inline]
    pub const fn pixel_index(&self) -> usize {
        self.y as usize * WIDTH as usize + self.x as usize
    }
}

/// A reusable, pre-allocated run of events.
///
/// A batch never grows past the capacity it was created with: [`EventBatch::push`] refuses an
/// event when full, so a real-time producer cannot allocate by accident. Batches are recycled
/// (`clear`, refill) rather than dropped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EventBatch {
    events: Vec<Event>,
}

impl EventBatch {
    /// An empty batch that holds up to `capacity` events (the only allocation it ever makes).
    pub fn with_capacity(capacity: usize) -> Self {
        Self {
            events: Vec::with_capacity(capacity),
        }
    }

    /// Appends `event`; returns `false` (and stores nothing) when the batch is full.
    #[inline]
    pub fn push(&mut self, event: Event) -> bool {
        if self.events.len() == self.events.capacity() {
            return false;
        }
        self.events.push(event);
        true
    }

    /// Events held now.
    #[inline]
    pub fn len(&self) -> usize {
        self.events.len()
    }

    /// True when the batch holds no event.
    #[inline]
    pub fn is_empty(&self) -> bool {
        self.events.is_empty()
    }

    /// Events the batch can hold without allocating.
    #[inline]
    pub fn capacity(&self) -> usize {
        self.events.capacity()
    }

    /// Room left before the batch is full.
    #[inline]
    pub fn remaining(&self) -> usize {
        self.events.capacity() - self.events.len()
    }

    /// Forgets all events, keeping the allocation.
    #[inline]
    pub fn clear(&mut self) {
        self.events.clear();
    }

    /// The events, oldest first.
    #[inline]
    pub fn as_slice(&self) -> &[Event] {
        &self.events
    }

    /// Direct access for producers that fill the batch in bulk (a decoder writing many events
    /// per call). Pushing past [`EventBatch::capacity`] through this vector allocates; real-time
    /// producers check [`EventBatch::remaining`] first.
    #[inline]
    pub fn as_mut_vec(&mut self) -> &mut Vec<Event> {
        &mut self.events
    }

    /// Timestamp of the first and last event in µs, or `None` when empty.
    pub fn time_span_us(&self) -> Option<(u64, u64)> {
        Some((self.events.first()?.t_us, self.events.last()?.t_us))
    }
}

impl Default for EventBatch {
    /// A batch of 4,096 events (64 KiB): about 0.3 ms of data at the sensor's 12 M events/s.
    fn default() -> Self {
        Self::with_capacity(4096)
    }
}

impl<'a> IntoIterator for &'a EventBatch {
    type Item = &'a Event;
    type IntoIter = core::slice::Iter<'a, Event>;
    fn into_iter(self) -> Self::IntoIter {
        self.events.iter()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_is_16_bytes_and_8_aligned() {
        assert_eq!(core::mem::size_of::<Event>(), 16);
        assert_eq!(core::mem::align_of::<Event>(), 8);
    }

    #[test]
    fn polarity_bit_round_trip() {
        assert_eq!(Polarity::from_bit(1), Polarity::On);
        assert_eq!(Polarity::from_bit(0), Polarity::Off);
        assert_eq!(Polarity::from_bit(3), Polarity::On);
        assert_eq!(Polarity::On.bit(), 1);
        assert_eq!(Polarity::Off.bit(), 0);
    }

    #[test]
    fn pixel_index_is_row_major() {
        assert_eq!(Event::new(0, 0, 0, Polarity::On).pixel_index(), 0);
        assert_eq!(
            Event::new(0, 345, 259, Polarity::On).pixel_index(),
            PIXELS - 1
        );
        assert_eq!(
            Event::new(0, 1, 2, Polarity::Off).pixel_index(),
            2 * 346 + 1
        );
    }

    #[test]
    fn batch_refuses_past_capacity_without_growing() {
        let mut b = EventBatch::with_capacity(2);
        let cap = b.capacity();
        for i in 0..cap {
            assert!(b.push(Event::new(i as u64, 0, 0, Polarity::On)));
        }
        assert!(!b.push(Event::new(99, 0, 0, Polarity::On)));
        assert_eq!(b.len(), cap);
        assert_eq!(b.capacity(), cap);
        assert_eq!(b.remaining(), 0);
        assert_eq!(b.time_span_us(), Some((0, cap as u64 - 1)));
        b.clear();
        assert!(b.is_empty());
        assert_eq!(b.capacity(), cap);
        assert_eq!(b.time_span_us(), None);
    }
}

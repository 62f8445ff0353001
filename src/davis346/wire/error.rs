//! Errors of the wire codec. Decoding never fails on data (bad words are counted in
//! [`super::DecodeStats`]); these errors report caller mistakes.

use thiserror::Error;

/// A wire-codec call that could not be carried out; nothing was written.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum WireError {
    /// The event batch cannot hold the worst case of one event per word of the transfer.
    #[error(
        "event batch too small: transfer may hold {needed} events, batch has room for {remaining}"
    )]
    BatchTooSmall {
        /// Events the transfer may hold (its word count).
        needed: usize,
        /// Room left in the batch.
        remaining: usize,
    },
    /// An item to encode is earlier than the encoder's current device time.
    #[error("item {index}: time {t_us} µs is before the encoder's current time {now_us} µs")]
    TimeWentBackwards {
        /// Position of the item in the input (0 for single items).
        index: usize,
        /// Its time, µs.
        t_us: u64,
        /// The encoder's device time, µs.
        now_us: u64,
    },
    /// An event coordinate does not fit in the 12 data bits of a word.
    #[error("event {index}: coordinate ({x}, {y}) does not fit in 12 bits")]
    CoordinateTooLarge {
        /// Position of the event in the input.
        index: usize,
        /// Its x.
        x: u16,
        /// Its y.
        y: u16,
    },
    /// An APS frame cannot be encoded as given.
    #[error("APS frame not encodable: {0}")]
    InvalidFrame(&'static str),
}

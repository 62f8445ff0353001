//! The DAVIS346 event-word stream (bulk endpoint 0x82): decoder and encoder.
//!
//! The stream is 16-bit little-endian words (protocol reference §5): timestamp words (bit 15),
//! Y/X address words, special events, APS samples, misc-8/misc-10 words and timestamp wraps.
//!
//! - [`Decoder`] turns transfers into [`Event`](crate::events::Event)s (into a caller-owned
//!   vector or [`EventBatch`](crate::events::EventBatch)) plus a [`Sideband`] of
//!   [`SpecialEvent`]s, [`ImuSample`]s and [`ApsFrame`]s, and counts every dropped or invalid
//!   word in [`DecodeStats`]. Its module documentation states the time rules (64-bit, no 2^31
//!   artefacts, [`TimeBase`] across resets).
//! - [`Encoder`] is the inverse, for tests and the emulated camera.
//!
//! ```
//! use fastslow::davis346::wire::{Decoder, Encoder, Sideband};
//! use fastslow::events::{Event, Polarity};
//!
//! let events = [Event::new(5, 10, 20, Polarity::On), Event::new(40_000, 11, 20, Polarity::Off)];
//! let mut bytes = Vec::new();
//! Encoder::default().encode_events(&events, &mut bytes).unwrap();
//! let (mut decoded, mut side) = (Vec::new(), Sideband::default());
//! Decoder::default().decode(&bytes, &mut decoded, &mut side);
//! assert_eq!(decoded, events);
//! ```

mod aps;
mod config;
mod decode;
mod encode;
mod error;
#[doc(hidden)] // a test and benchmark fixture, not API
pub mod example;
mod imu;
mod special;
mod stats;
pub mod words;

pub use aps::{ApsFrame, ApsRoi, pixel_value};
pub use config::{DecoderConfig, ImuType, TimeBase};
pub use decode::{Decoder, RESYNC_TOLERANCE_US, Sideband, StreamGap};
pub use encode::Encoder;
pub use error::WireError;
pub use imu::{
    IMU_SAMPLE_BYTES, ImuRaw, ImuSample, accel_lsb_per_g, gyro_lsb_per_dps, temperature_c,
};
pub use special::{SpecialEvent, SpecialKind};
pub use stats::DecodeStats;

//! The iniVation DAVIS346: its wire protocol, configuration map and bias generator.
//!
//! - [`wire`]: the 16-bit event-word stream of bulk endpoint 0x82 (decoder and encoder);
//! - [`config`]: module/parameter addresses and the 0xBF / 0xC2 vendor requests;
//! - [`bias`]: bias addresses, the three bias-word formats and the current models;
//! - [`usb`]: the transport seam, the libusb backend and the driver;
//! - [`emulated`]: an emulated DAVIS346 that speaks the same protocol, for tests and demos.

pub mod bias;
pub mod config;
pub mod emulated;
pub mod usb;
pub mod wire;

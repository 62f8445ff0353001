//! The transport seam: the few USB operations the DAVIS346 driver needs.
//!
//! Everything protocol-level (open sequence, version gate, configuration, start/stop, bias writes,
//! stream supervision) lives in [`super::Driver`], written once above this trait. Below it sit two
//! implementations: [`super::RusbTransport`] (real hardware through libusb) and
//! [`crate::davis346::emulated::EmulatedTransport`] (the emulated camera).

use core::fmt;
use std::time::Duration;

use super::error::UsbError;
use super::stream::BulkReceiver;
use crate::davis346::config::ControlSetup;

/// iniVation's (Thesycon-allocated) USB vendor ID.
pub const VENDOR_ID: u16 = 0x152A;
/// Product ID of FX3-based DAVIS cameras (DAVIS346).
pub const PRODUCT_ID_FX3: u16 = 0x841A;
/// Product ID of FX2-based DAVIS cameras.
pub const PRODUCT_ID_FX2: u16 = 0x841B;
/// The bulk-IN endpoint that carries event data.
pub const DATA_ENDPOINT: u8 = 0x82;

/// Negotiated link speed of a USB device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum LinkSpeed {
    /// The OS does not know.
    #[default]
    Unknown,
    /// USB 1 low speed, 1.5 Mbit/s.
    Low,
    /// USB 1 full speed, 12 Mbit/s (a DAVIS is limited to ≈ 300 k events/s here).
    Full,
    /// USB 2 high speed, 480 Mbit/s.
    High,
    /// USB 3 SuperSpeed, 5 Gbit/s.
    Super,
    /// USB 3 SuperSpeed+, 10 Gbit/s.
    SuperPlus,
}

impl fmt::Display for LinkSpeed {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            LinkSpeed::Unknown => "unknown",
            LinkSpeed::Low => "low (1.5 Mbit/s)",
            LinkSpeed::Full => "full (12 Mbit/s)",
            LinkSpeed::High => "high (480 Mbit/s)",
            LinkSpeed::Super => "super (5 Gbit/s)",
            LinkSpeed::SuperPlus => "super+ (10 Gbit/s)",
        })
    }
}

/// Which camera a transport talks to: what the USB descriptors say, before any vendor request.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct DeviceIdentity {
    /// USB vendor ID (0x152A).
    pub vendor_id: u16,
    /// USB product ID ([`PRODUCT_ID_FX3`] or [`PRODUCT_ID_FX2`]).
    pub product_id: u16,
    /// Serial number, at most 8 ASCII characters (or a session-only `TMPnnnnn`).
    pub serial: String,
    /// USB bus number.
    pub bus: u8,
    /// Device address on the bus.
    pub address: u8,
    /// Negotiated link speed.
    pub speed: LinkSpeed,
    /// Firmware version: low byte of the device descriptor's `bcdDevice`.
    pub firmware_version: u8,
}

impl DeviceIdentity {
    /// True for an FX3-based camera (a DAVIS346 normally is).
    pub fn is_fx3(&self) -> bool {
        self.product_id == PRODUCT_ID_FX3
    }
}

/// How the bulk-IN stream is run on the host.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BulkConfig {
    /// Endpoint address ([`DATA_ENDPOINT`]).
    pub endpoint: u8,
    /// Transfers kept in flight at once (libcaer: 8; at least 4 recommended).
    pub transfers: usize,
    /// Bytes per transfer (libcaer: 8,192; a multiple of 512).
    pub transfer_bytes: usize,
    /// Recycled buffers between the USB side and the consumer; when all are with the consumer,
    /// completed transfers are dropped and counted.
    pub ring_buffers: usize,
}

/// The event rate the default buffering is sized for: the DAVIS346's maximum, events/s.
pub const SIZING_RATE_HZ: u64 = 12_000_000;
/// Bytes per event of a dense DVS stream the default buffering is sized for (an X word per
/// event, row and timestamp words shared by a few events).
pub const SIZING_BYTES_PER_EVENT: f64 = 4.2;
/// The shortest stall the default buffering rides out at [`SIZING_RATE_HZ`], on either side: a
/// host that stops resubmitting (transfers in flight) or a consumer that stops reading (ring):
/// longer than a matcher query plus a bias write.
pub const SIZING_STALL: Duration = Duration::from_millis(10);

impl Default for BulkConfig {
    /// 16 transfers of 32 KiB in flight (512 KiB: 10.4 ms at 12 M events/s and 4.2 B/event,
    /// against libcaer's 8 × 8 KiB, 1.3 ms) and a ring of 64 buffers (2 MiB, 41.6 ms) for the
    /// consumer.
    fn default() -> Self {
        Self {
            endpoint: DATA_ENDPOINT,
            transfers: 16,
            transfer_bytes: 32 * 1024,
            ring_buffers: 64,
        }
    }
}

impl BulkConfig {
    /// How long the transfers in flight hold the stream at `rate_hz` events/s and
    /// `bytes_per_event`: what the camera can send while the host does not resubmit.
    pub fn in_flight_duration(&self, rate_hz: u64, bytes_per_event: f64) -> Duration {
        bytes_duration(
            self.transfers * self.transfer_bytes,
            rate_hz,
            bytes_per_event,
        )
    }

    /// How long the ring holds the stream at `rate_hz` and `bytes_per_event`: how long the
    /// consumer may stop reading before transfers are dropped.
    pub fn ring_duration(&self, rate_hz: u64, bytes_per_event: f64) -> Duration {
        bytes_duration(
            self.ring_buffers * self.transfer_bytes,
            rate_hz,
            bytes_per_event,
        )
    }

    /// Checks the sizes: ≥ 1 transfer, transfer size a non-zero multiple of 512 bytes, at least
    /// as many ring buffers as transfers.
    pub fn validate(&self) -> Result<(), UsbError> {
        if self.transfers == 0 {
            return Err(UsbError::InvalidBulkConfig(
                "at least one transfer is needed",
            ));
        }
        if self.transfer_bytes == 0 || !self.transfer_bytes.is_multiple_of(512) {
            return Err(UsbError::InvalidBulkConfig(
                "transfer size must be a non-zero multiple of 512 bytes",
            ));
        }
        if self.transfer_bytes > i32::MAX as usize {
            return Err(UsbError::InvalidBulkConfig("transfer size too large"));
        }
        if self.ring_buffers < self.transfers {
            return Err(UsbError::InvalidBulkConfig(
                "ring buffers must be at least the number of transfers",
            ));
        }
        Ok(())
    }
}

fn bytes_duration(bytes: usize, rate_hz: u64, bytes_per_event: f64) -> Duration {
    let per_s = rate_hz as f64 * bytes_per_event;
    if per_s <= 0.0 {
        return Duration::MAX;
    }
    Duration::try_from_secs_f64(bytes as f64 / per_s).unwrap_or(Duration::MAX)
}

/// What the driver needs from USB.
///
/// Implementations: [`super::RusbTransport`] (hardware) and
/// [`crate::davis346::emulated::EmulatedTransport`]. All calls are made from the driver's thread;
/// bulk data arrives on another thread and is delivered through the [`BulkReceiver`].
pub trait Transport: Send {
    /// The camera's USB identity (descriptor data, read at open).
    fn identity(&self) -> &DeviceIdentity;

    /// A vendor control OUT request on EP0: `setup` plus `data` (`wLength = data.len()`).
    fn control_out(&mut self, setup: &ControlSetup, data: &[u8]) -> Result<(), UsbError>;

    /// A vendor control IN request on EP0 asking for `buf.len()` bytes; returns the bytes
    /// received.
    fn control_in(&mut self, setup: &ControlSetup, buf: &mut [u8]) -> Result<usize, UsbError>;

    /// Clears a halt condition on `endpoint` (standard CLEAR_FEATURE(ENDPOINT_HALT)).
    fn clear_halt(&mut self, endpoint: u8) -> Result<(), UsbError>;

    /// Starts the bulk-IN stream: submits `config.transfers` transfers, each resubmitted on
    /// completion, and returns the consumer side. Only one stream at a time.
    fn start_bulk(&mut self, config: &BulkConfig) -> Result<BulkReceiver, UsbError>;

    /// Stops the bulk stream: cancels every transfer and returns once all have come back. A
    /// no-op when not streaming.
    fn stop_bulk(&mut self) -> Result<(), UsbError>;

    /// Where the transport's own USB event thread runs, if it has one (the hardware
    /// transport's libusb pump); `None` by default.
    fn event_thread_placement(&self) -> Option<&crate::runtime::PlacementOutcome> {
        None
    }
}

impl<T: Transport + ?Sized> Transport for Box<T> {
    fn identity(&self) -> &DeviceIdentity {
        (**self).identity()
    }
    fn control_out(&mut self, setup: &ControlSetup, data: &[u8]) -> Result<(), UsbError> {
        (**self).control_out(setup, data)
    }
    fn control_in(&mut self, setup: &ControlSetup, buf: &mut [u8]) -> Result<usize, UsbError> {
        (**self).control_in(setup, buf)
    }
    fn clear_halt(&mut self, endpoint: u8) -> Result<(), UsbError> {
        (**self).clear_halt(endpoint)
    }
    fn start_bulk(&mut self, config: &BulkConfig) -> Result<BulkReceiver, UsbError> {
        (**self).start_bulk(config)
    }
    fn stop_bulk(&mut self) -> Result<(), UsbError> {
        (**self).stop_bulk()
    }
    fn event_thread_placement(&self) -> Option<&crate::runtime::PlacementOutcome> {
        (**self).event_thread_placement()
    }
}

/// The 8 setup bytes of the standard CLEAR_FEATURE(ENDPOINT_HALT) request on `endpoint`
/// (`bmRequestType` 0x02, `bRequest` 1, `wValue` 0, `wIndex` = endpoint, `wLength` 0), as the
/// emulated camera logs it.
pub const fn clear_halt_setup(endpoint: u8) -> [u8; 8] {
    [0x02, 0x01, 0x00, 0x00, endpoint, 0x00, 0x00, 0x00]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_buffering_rides_out_ten_ms_at_the_maximum_rate() {
        let c = BulkConfig::default();
        let in_flight = c.in_flight_duration(SIZING_RATE_HZ, SIZING_BYTES_PER_EVENT);
        let ring = c.ring_duration(SIZING_RATE_HZ, SIZING_BYTES_PER_EVENT);
        assert!(in_flight >= SIZING_STALL, "{in_flight:?}");
        assert!(ring >= SIZING_STALL && ring >= in_flight, "{ring:?}");
        // libcaer's 8 × 8 KiB would not.
        let libcaer = BulkConfig {
            transfers: 8,
            transfer_bytes: 8192,
            ..c
        };
        let t = libcaer.in_flight_duration(SIZING_RATE_HZ, SIZING_BYTES_PER_EVENT);
        assert!(t < Duration::from_millis(2), "{t:?}");
    }

    #[test]
    fn bulk_config_validation() {
        assert!(BulkConfig::default().validate().is_ok());
        let bad = |f: fn(&mut BulkConfig)| {
            let mut c = BulkConfig::default();
            f(&mut c);
            c.validate().is_err()
        };
        assert!(bad(|c| c.transfers = 0));
        assert!(bad(|c| c.transfer_bytes = 1000));
        assert!(bad(|c| c.transfer_bytes = 0));
        assert!(bad(|c| c.ring_buffers = 2));
    }
}

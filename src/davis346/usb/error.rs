//! Typed USB errors shared by both transports (real hardware and the emulated camera).

use thiserror::Error;

/// Why a USB operation (control request, clear-halt, bulk stream) failed or ended.
///
/// Both transports report the same variants so that the driver, and the tests that run it
/// against the emulated camera, handle real failures exactly as they would on hardware.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum UsbError {
    /// The device refused the request (a STALL handshake / `LIBUSB_ERROR_PIPE`).
    #[error("device stalled the request (it refused it)")]
    Stall,
    /// The device is gone (unplugged, or reset by the host).
    #[error("camera disconnected (no such device)")]
    NoDevice,
    /// A control transfer did not complete within its timeout.
    #[error("USB transfer timed out after {timeout_ms} ms")]
    Timeout {
        /// The timeout that expired, ms.
        timeout_ms: u64,
    },
    /// The OS refused access to the device.
    #[error(
        "permission denied opening the camera; install udev/65-fastslow-davis346.rules (see the comment at its top)"
    )]
    Access,
    /// Another program holds the device's interface.
    #[error("camera busy: another program has claimed its interface")]
    Busy,
    /// The device sent more data than the buffer holds.
    #[error("bulk transfer overflow: the camera sent more bytes than the buffer holds")]
    Overflow,
    /// A bulk transfer on `endpoint` ended with a failure status other than the ones above.
    #[error("bulk transfer on endpoint {endpoint:#04x} failed: {status}")]
    Transfer {
        /// The endpoint address (0x82 for DAVIS data).
        endpoint: u8,
        /// libusb's transfer status, in words.
        status: &'static str,
    },
    /// A control IN request returned a different number of bytes than asked for.
    #[error("control request returned {actual} bytes, expected {expected}")]
    ShortControl {
        /// Bytes asked for.
        expected: usize,
        /// Bytes received.
        actual: usize,
    },
    /// The bulk stream was stopped by the host (not an error of the device).
    #[error("bulk stream stopped")]
    StreamStopped,
    /// The bulk stream is already running.
    #[error("bulk stream already running")]
    AlreadyStreaming,
    /// The bulk configuration is unusable.
    #[error("invalid bulk configuration: {0}")]
    InvalidBulkConfig(&'static str),
    /// No connected camera matches the request.
    #[error("no DAVIS camera found{0}")]
    NoCamera(String),
    /// Any other libusb error, in libusb's words.
    #[error("USB error: {0}")]
    Other(String),
}

impl UsbError {
    /// True for the errors after which the device cannot be used any more (unplug).
    pub fn is_disconnect(&self) -> bool {
        matches!(self, UsbError::NoDevice)
    }
}

impl From<rusb::Error> for UsbError {
    fn from(e: rusb::Error) -> Self {
        match e {
            rusb::Error::Pipe => UsbError::Stall,
            rusb::Error::NoDevice => UsbError::NoDevice,
            rusb::Error::Access => UsbError::Access,
            rusb::Error::Busy => UsbError::Busy,
            rusb::Error::Overflow => UsbError::Overflow,
            // The timeout value is not carried by rusb's error; callers that know it use
            // `UsbError::Timeout` directly.
            rusb::Error::Timeout => UsbError::Timeout { timeout_ms: 0 },
            other => UsbError::Other(other.to_string()),
        }
    }
}

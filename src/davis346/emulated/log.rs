//! The emulated camera's log of every USB request it received.

use crate::davis346::usb::UsbError;

/// How the emulated device answered a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum RequestOutcome {
    /// Accepted.
    Ok,
    /// Refused with a STALL, for this reason.
    Stalled(&'static str),
    /// Not answered: the device was unplugged.
    NoDevice,
}

impl RequestOutcome {
    /// The error the transport returned for this outcome, if any.
    pub fn error(self) -> Option<UsbError> {
        match self {
            RequestOutcome::Ok => None,
            RequestOutcome::Stalled(_) => Some(UsbError::Stall),
            RequestOutcome::NoDevice => Some(UsbError::NoDevice),
        }
    }
}

/// One request as the device saw it.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct LoggedRequest {
    /// The 8 setup bytes as on the wire (`wLength` included).
    pub setup: [u8; 8],
    /// OUT: the payload sent; IN: the bytes answered (empty when refused).
    pub data: Vec<u8>,
    /// The answer.
    pub outcome: RequestOutcome,
}

impl LoggedRequest {
    /// True for a device-to-host request (`bmRequestType` bit 7).
    pub fn is_in(&self) -> bool {
        self.setup[0] & 0x80 != 0
    }
}

/// Every request in arrival order.
pub type RequestLog = Vec<LoggedRequest>;

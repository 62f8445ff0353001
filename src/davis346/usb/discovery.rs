//! Finding DAVIS cameras on the USB bus (protocol reference §1.1, §1.5).
//!
//! Listing opens each matching device only to read its serial string and logic version; it never
//! claims the interface, so it works while another program streams from the camera.
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use std::time::Duration;

use rusb::{Context, Device, DeviceHandle, UsbContext};

use super::error::UsbError;
use super::rusb_transport::{RusbOptions, RusbTransport};
use super::transport::{DeviceIdentity, LinkSpeed, PRODUCT_ID_FX2, PRODUCT_ID_FX3, VENDOR_ID};
use crate::davis346::config::{self, module, sysinfo};

/// Longest serial number a DAVIS reports.
pub const MAX_SERIAL_LEN: usize = 8;

/// Which camera to open: every field that is set must match (bus, then address, then serial).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Default)]
pub struct CameraFilter {
    /// Serial number (compared on up to 8 characters).
    pub serial: Option<String>,
    /// USB bus number.
    pub bus: Option<u8>,
    /// Device address on the bus.
    pub address: Option<u8>,
}

impl CameraFilter {
    fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(s) = &self.serial {
            parts.push(format!("serial {s}"));
        }
        if let Some(b) = self.bus {
            parts.push(format!("bus {b}"));
        }
        if let Some(a) = self.address {
            parts.push(format!("address {a}"));
        }
        if parts.is_empty() {
            String::new()
        } else {
            format!(" matching {}", parts.join(", "))
        }
    }

    fn serial_matches(&self, serial: &str) -> bool {
        self.serial.as_deref().is_none_or(|want| {
            let cut = |s: &str| s.chars().take(MAX_SERIAL_LEN).collect::<String>();
            cut(want) == cut(serial)
        })
    }
}

/// One camera seen on the bus.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CameraListing {
    /// What its descriptors say.
    pub identity: DeviceIdentity,
    /// Logic version from SYSINFO 0, when it could be read.
    pub logic_version: Option<u32>,
    /// Why the camera could not be fully inspected (permissions, busy …), if so.
    pub problem: Option<String>,
}

fn is_davis(vendor: u16, product: u16) -> bool {
    vendor == VENDOR_ID && (product == PRODUCT_ID_FX3 || product == PRODUCT_ID_FX2)
}

fn link_speed(s: rusb::Speed) -> LinkSpeed {
    match s {
        rusb::Speed::Low => LinkSpeed::Low,
        rusb::Speed::Full => LinkSpeed::Full,
        rusb::Speed::High => LinkSpeed::High,
        rusb::Speed::Super => LinkSpeed::Super,
        rusb::Speed::SuperPlus => LinkSpeed::SuperPlus,
        _ => LinkSpeed::Unknown,
    }
}

/// Identity of `device`; reads the serial through `handle` (§1.5: ≤ 8 characters, `TMPnnnnn`
/// when the device has none).
fn identity(
    device: &Device<Context>,
    handle: Option<&DeviceHandle<Context>>,
) -> Result<DeviceIdentity, UsbError> {
    let desc = device.device_descriptor()?;
    let v = desc.device_version();
    let firmware_version = (v.minor() << 4) | v.sub_minor();
    let (bus, address) = (device.bus_number(), device.address());
    let serial = match (desc.serial_number_string_index(), handle) {
        (None, _) => format!("TMP{:05}", ((bus as u32) << 8) | address as u32),
        (Some(_), None) => String::from("?"),
        (Some(_), Some(h)) => {
            let s = h.read_serial_number_string_ascii(&desc)?;
            if s.len() > MAX_SERIAL_LEN {
                return Err(UsbError::Other(format!(
                    "serial number '{s}' longer than {MAX_SERIAL_LEN} characters"
                )));
            }
            s
        }
    };
    Ok(DeviceIdentity {
        vendor_id: desc.vendor_id(),
        product_id: desc.product_id(),
        serial,
        bus,
        address,
        speed: link_speed(device.speed()),
        firmware_version,
    })
}

fn read_logic_version(handle: &DeviceHandle<Context>) -> Result<u32, UsbError> {
    let s = config::read_request(module::SYSINFO, sysinfo::LOGIC_VERSION);
    let mut buf = [0u8; 4];
    let n = handle.read_control(
        s.request_type,
        s.request,
        s.value,
        s.index,
        &mut buf,
        Duration::from_millis(500),
    )?;
    config::parse_read_response(buf.get(..n).unwrap_or(&buf))
        .map_err(|e| UsbError::Other(e.to_string()))
}

/// Every DAVIS camera on the bus (VID 0x152A, PID 0x841A or 0x841B), without claiming any.
pub fn list_cameras() -> Result<Vec<CameraListing>, UsbError> {
    let context = Context::new()?;
    let mut out = Vec::new();
    for device in context.devices()?.iter() {
        let Ok(desc) = device.device_descriptor() else {
            continue;
        };
        if !is_davis(desc.vendor_id(), desc.product_id()) {
            continue;
        }
        let listing = match device.open() {
            Ok(handle) => match identity(&device, Some(&handle)) {
                Ok(identity) => {
                    let logic = read_logic_version(&handle);
                    CameraListing {
                        identity,
                        logic_version: logic.as_ref().ok().copied(),
                        problem: logic.err().map(|e| e.to_string()),
                    }
                }
                Err(e) => CameraListing {
                    identity: identity(&device, None)?,
                    logic_version: None,
                    problem: Some(e.to_string()),
                },
            },
            Err(e) => CameraListing {
                identity: identity(&device, None)?,
                logic_version: None,
                problem: Some(UsbError::from(e).to_string()),
            },
        };
        out.push(listing);
    }
    Ok(out)
}

/// Opens the first camera that matches `filter` (§6.1 steps 1–4): its own libusb context,
/// configuration 1, interface 0 claimed. Version checks and info reads follow in
/// [`super::Driver::open`].
pub fn open_camera(filter: &CameraFilter, options: RusbOptions) -> Result<RusbTransport, UsbError> {
    let context = Context::new()?;
    let mut last_error: Option<UsbError> = None;
    for device in context.devices()?.iter() {
        let Ok(desc) = device.device_descriptor() else {
            continue;
        };
        if !is_davis(desc.vendor_id(), desc.product_id())
            || filter.bus.is_some_and(|b| b != device.bus_number())
            || filter.address.is_some_and(|a| a != device.address())
        {
            continue;
        }
        let handle = match device.open() {
            Ok(h) => h,
            Err(e) => {
                last_error = Some(e.into());
                continue;
            }
        };
        let id = match identity(&device, Some(&handle)) {
            Ok(id) => id,
            Err(e) => {
                last_error = Some(e);
                continue;
            }
        };
        if !filter.serial_matches(&id.serial) {
            continue;
        }
        return RusbTransport::from_handle(handle, id, options);
    }
    Err(last_error.unwrap_or_else(|| UsbError::NoCamera(filter.describe())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serial_filter_compares_eight_characters() {
        let f = CameraFilter {
            serial: Some("00000123XYZ".into()),
            ..Default::default()
        };
        assert!(f.serial_matches("00000123"));
        assert!(!f.serial_matches("00000124"));
        assert!(CameraFilter::default().serial_matches("anything"));
        assert_eq!(f.describe(), " matching serial 00000123XYZ".to_string());
    }

    #[test]
    fn only_davis_ids_match() {
        assert!(is_davis(0x152A, 0x841A));
        assert!(is_davis(0x152A, 0x841B));
        assert!(!is_davis(0x152A, 0x8400));
        assert!(!is_davis(0x04B4, 0x841A));
    }
}

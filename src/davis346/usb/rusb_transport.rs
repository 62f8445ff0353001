//! The hardware transport: a DAVIS camera through libusb (`rusb`, vendored libusb).
//!
//! Kept thin on purpose: everything that can be tested without a camera is in the driver above
//! the [`Transport`] seam. Control requests are rusb's synchronous calls with a finite timeout;
//! bulk data uses libusb's asynchronous transfers ([`super::ffi`]), and one pump thread calls
//! `libusb_handle_events_timeout` with a 10 ms timeout for as long as the device is open (§1.3).
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::{self, JoinHandle};
use std::time::Duration;

use rusb::{Context, DeviceHandle, UsbContext};

use super::error::UsbError;
use super::ffi::BulkTransfers;
use super::stream::{BulkReceiver, bulk_channel};
use super::transport::{BulkConfig, DeviceIdentity, Transport};
use crate::davis346::config::ControlSetup;

/// How long the pump thread blocks in one `handle_events` call.
pub const EVENT_PUMP_TIMEOUT: Duration = Duration::from_millis(10);
/// How long shutdown waits for cancelled transfers to come back before giving up (and leaking
/// them rather than freeing memory libusb may still use).
pub const CANCEL_TIMEOUT: Duration = Duration::from_secs(2);

/// Options of the hardware transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RusbOptions {
    /// Timeout of every control transfer (libcaer waits forever; a robot must not).
    pub control_timeout: Duration,
}

impl Default for RusbOptions {
    /// 500 ms control timeout.
    fn default() -> Self {
        Self {
            control_timeout: Duration::from_millis(500),
        }
    }
}

struct EventPump {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl EventPump {
    fn start(context: Context) -> Result<Self, UsbError> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let thread = thread::Builder::new()
            .name("davis346-usb".into())
            .spawn(move || {
                while !flag.load(Ordering::Acquire) {
                    if context.handle_events(Some(EVENT_PUMP_TIMEOUT)).is_err() {
                        // Interrupted or a transient error: do not spin on it.
                        thread::sleep(EVENT_PUMP_TIMEOUT);
                    }
                }
            })
            .map_err(|e| UsbError::Other(format!("cannot start the USB event thread: {e}")))?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }
}

impl Drop for EventPump {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A DAVIS camera opened through libusb: configuration 1 set, interface 0 claimed, event
/// thread running. Made by [`super::open_camera`].
pub struct RusbTransport {
    // Field order is drop order after `Drop::drop`: transfers, pump, handle, context.
    bulk: Option<BulkTransfers>,
    pump: Option<EventPump>,
    handle: DeviceHandle<Context>,
    identity: DeviceIdentity,
    options: RusbOptions,
}

impl RusbTransport {
    /// Wraps an opened handle: ensures configuration 1, claims interface 0, starts the event
    /// pump (§6.1 step 4).
    pub(super) fn from_handle(
        handle: DeviceHandle<Context>,
        identity: DeviceIdentity,
        options: RusbOptions,
    ) -> Result<Self, UsbError> {
        if handle.active_configuration()? != 1 {
            handle.set_active_configuration(1)?;
        }
        handle.claim_interface(0)?;
        let pump = EventPump::start(handle.context().clone())?;
        Ok(Self {
            bulk: None,
            pump: Some(pump),
            handle,
            identity,
            options,
        })
    }

    fn timeout_error(&self, e: rusb::Error) -> UsbError {
        match e {
            rusb::Error::Timeout => UsbError::Timeout {
                timeout_ms: self.options.control_timeout.as_millis() as u64,
            },
            other => other.into(),
        }
    }
}

impl Transport for RusbTransport {
    fn identity(&self) -> &DeviceIdentity {
        &self.identity
    }

    fn control_out(&mut self, setup: &ControlSetup, data: &[u8]) -> Result<(), UsbError> {
        let n = self
            .handle
            .write_control(
                setup.request_type,
                setup.request,
                setup.value,
                setup.index,
                data,
                self.options.control_timeout,
            )
            .map_err(|e| self.timeout_error(e))?;
        if n != data.len() {
            return Err(UsbError::ShortControl {
                expected: data.len(),
                actual: n,
            });
        }
        Ok(())
    }

    fn control_in(&mut self, setup: &ControlSetup, buf: &mut [u8]) -> Result<usize, UsbError> {
        self.handle
            .read_control(
                setup.request_type,
                setup.request,
                setup.value,
                setup.index,
                buf,
                self.options.control_timeout,
            )
            .map_err(|e| self.timeout_error(e))
    }

    fn clear_halt(&mut self, endpoint: u8) -> Result<(), UsbError> {
        self.handle
            .clear_halt(endpoint)
            .map_err(|e| self.timeout_error(e))
    }

    fn start_bulk(&mut self, config: &BulkConfig) -> Result<BulkReceiver, UsbError> {
        config.validate()?;
        if self.bulk.is_some() {
            return Err(UsbError::AlreadyStreaming);
        }
        let (sender, receiver) = bulk_channel(config.ring_buffers, config.transfer_bytes);
        self.bulk = Some(BulkTransfers::submit(self.handle.as_raw(), config, sender)?);
        Ok(receiver)
    }

    fn stop_bulk(&mut self) -> Result<(), UsbError> {
        let Some(mut bulk) = self.bulk.take() else {
            return Ok(());
        };
        match bulk.shutdown(CANCEL_TIMEOUT) {
            0 => Ok(()),
            stuck => Err(UsbError::Other(format!(
                "{stuck} bulk transfers did not return after cancellation"
            ))),
        }
    }
}

impl Drop for RusbTransport {
    fn drop(&mut self) {
        // Transfers first (needs the pump running), then the pump, then the interface.
        let _ = self.stop_bulk();
        self.pump.take();
        let _ = self.handle.release_interface(0);
    }
}

//! The hardware transport: a DAVIS camera through libusb (`rusb`, vendored libusb).
//!
//! Kept thin on purpose: everything that can be tested without a camera is in the driver above
//! the [`Transport`] seam. Control requests are rusb's synchronous calls with a finite timeout;
//! bulk data uses libusb's asynchronous transfers ([`super::ffi`]), and one pump thread calls
//! `libusb_handle_events_timeout` with a 10 ms timeout for as long as the device is open (§1.3).
//!
//! The pump thread completes and resubmits every bulk transfer and completes the control
//! transfers too, so it runs where the pipeline's stages cannot starve it:
//! [`RusbOptions::event_thread`] pins it and raises it to `SCHED_FIFO` above the pipeline's
//! stages (default: core 0, priority 70, above the controller's 60 and ingest's 50), with the
//! pipeline's fallback — unpinned or normal priority where refused, with the reason in
//! [`Transport::event_thread_placement`].
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::{self, JoinHandle};
use std::time::Duration;

use rusb::{Context, DeviceHandle, UsbContext};

use crate::runtime::{PlacementOutcome, ThreadPlacement, apply_to_current_thread};

use super::error::UsbError;
use super::ffi::BulkTransfers;
use super::stream::{BulkReceiver, bulk_channel};
use super::transport::{BulkConfig, DeviceIdentity, Transport};
use crate::davis346::config::ControlSetup;

/// How long the pump thread blocks in one `handle_events` call.
pub const EVENT_PUMP_TIMEOUT: Duration = Duration::from_millis(10);
/// How long shutdown waits for the next cancelled transfer to come back before giving up (and
/// leaking the rest rather than freeing memory libusb may still use): the bound restarts with
/// every transfer that returns.
pub const CANCEL_TIMEOUT: Duration = Duration::from_secs(2);

/// Placement of the libusb event thread by default: core 0 (with ingest and the controller),
/// `SCHED_FIFO` 70, above every pipeline stage, so that a transfer is always resubmitted and a
/// control transfer always completed however busy the stages are.
pub const EVENT_THREAD_PLACEMENT: ThreadPlacement = ThreadPlacement::realtime(0, 70);

/// Options of the hardware transport.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct RusbOptions {
    /// Timeout of every control transfer (libcaer waits forever; a robot must not).
    pub control_timeout: Duration,
    /// Where the libusb event (pump) thread runs ([`EVENT_THREAD_PLACEMENT`] by default;
    /// [`ThreadPlacement::unpinned`] for a shared machine).
    pub event_thread: ThreadPlacement,
}

impl Default for RusbOptions {
    /// 500 ms control timeout, event thread at [`EVENT_THREAD_PLACEMENT`].
    fn default() -> Self {
        Self {
            control_timeout: Duration::from_millis(500),
            event_thread: EVENT_THREAD_PLACEMENT,
        }
    }
}

struct EventPump {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    placement: PlacementOutcome,
}

/// Longest wait for the event thread to report its placement.
const PLACEMENT_REPORT_TIMEOUT: Duration = Duration::from_secs(1);

impl EventPump {
    fn start(context: Context, placement: ThreadPlacement) -> Result<Self, UsbError> {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = Arc::clone(&stop);
        let (report_tx, report_rx) = std::sync::mpsc::sync_channel(1);
        let thread = thread::Builder::new()
            .name("davis346-usb".into())
            .spawn(move || {
                let _ = report_tx.send(apply_to_current_thread(placement));
                while !flag.load(Ordering::Acquire) {
                    if context.handle_events(Some(EVENT_PUMP_TIMEOUT)).is_err() {
                        // Interrupted or a transient error: do not spin on it.
                        thread::sleep(EVENT_PUMP_TIMEOUT);
                    }
                }
            })
            .map_err(|e| UsbError::Other(format!("cannot start the USB event thread: {e}")))?;
        let placement = report_rx
            .recv_timeout(PLACEMENT_REPORT_TIMEOUT)
            .unwrap_or_else(|_| PlacementOutcome {
                pinned_core: None,
                realtime: false,
                warnings: vec!["the USB event thread did not report its placement".into()],
            });
        Ok(Self {
            stop,
            thread: Some(thread),
            placement,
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
        let pump = EventPump::start(handle.context().clone(), options.event_thread)?;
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

    /// The placement the libusb event thread got (pinned core, `SCHED_FIFO` or not, and why
    /// not).
    fn event_thread_placement(&self) -> Option<&PlacementOutcome> {
        self.pump.as_ref().map(|p| &p.placement)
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

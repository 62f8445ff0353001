//! libusb asynchronous bulk transfers: the only `unsafe` code of the USB backend.
//!
//! `rusb`'s safe API has only blocking bulk reads; keeping several transfers in flight (protocol
//! reference §7.5) needs libusb's asynchronous API, reached through `rusb::ffi` (libusb1-sys).
//!
//! Ownership: [`BulkTransfers`] owns the libusb transfers, their buffers and the
//! [`CallbackState`] their `user_data` points to. A transfer is *in flight* from a successful
//! `libusb_submit_transfer` until its callback has finished; `in_flight` counts them, and
//! nothing is freed while it is non-zero. Shutdown cancels repeatedly until it reaches zero
//! (§7.2: "one cancel pass is not enough"); if transfers never come back, everything is leaked
//! rather than freed under libusb's feet.
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use std::cell::UnsafeCell;
use std::ffi::{c_int, c_void};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use rusb::constants::{
    LIBUSB_ERROR_ACCESS, LIBUSB_ERROR_BUSY, LIBUSB_ERROR_NO_DEVICE, LIBUSB_ERROR_OVERFLOW,
    LIBUSB_ERROR_PIPE, LIBUSB_ERROR_TIMEOUT, LIBUSB_TRANSFER_CANCELLED, LIBUSB_TRANSFER_COMPLETED,
    LIBUSB_TRANSFER_ERROR, LIBUSB_TRANSFER_NO_DEVICE, LIBUSB_TRANSFER_OVERFLOW,
    LIBUSB_TRANSFER_STALL, LIBUSB_TRANSFER_TIMED_OUT,
};
use rusb::ffi::{self, libusb_device_handle, libusb_transfer};

use super::error::UsbError;
use super::stream::BulkSender;
use super::transport::BulkConfig;

/// State shared by all transfers of one stream, reached from the callback through `user_data`.
struct CallbackState {
    /// Touched only inside callbacks, which libusb serialises under its event lock, and by
    /// the owner once `in_flight` is zero.
    sender: UnsafeCell<BulkSender>,
    in_flight: AtomicUsize,
    stopping: AtomicBool,
    endpoint: u8,
}

/// The in-flight bulk transfers of one stream.
pub(super) struct BulkTransfers {
    transfers: Vec<*mut libusb_transfer>,
    buffers: Vec<Box<[u8]>>,
    state: *mut CallbackState,
    released: bool,
}

// SAFETY: the raw pointers are owned by this value and only dereferenced by it (after all
// callbacks have returned) or by libusb callbacks (serialised by libusb's event lock); moving the
// owner to another thread does not change that.
unsafe impl Send for BulkTransfers {}

impl BulkTransfers {
    /// Allocates `config.transfers` transfers of `config.transfer_bytes` on `config.endpoint`
    /// and submits them all. On failure everything already submitted is cancelled again.
    pub(super) fn submit(
        handle: *mut libusb_device_handle,
        config: &BulkConfig,
        sender: BulkSender,
    ) -> Result<Self, UsbError> {
        let state = Box::into_raw(Box::new(CallbackState {
            sender: UnsafeCell::new(sender),
            in_flight: AtomicUsize::new(0),
            stopping: AtomicBool::new(false),
            endpoint: config.endpoint,
        }));
        let mut this = Self {
            transfers: Vec::with_capacity(config.transfers),
            buffers: Vec::with_capacity(config.transfers),
            state,
            released: false,
        };
        let length = c_int::try_from(config.transfer_bytes)
            .map_err(|_| UsbError::InvalidBulkConfig("transfer size too large"))?;
        for _ in 0..config.transfers {
            // SAFETY: plain allocation call; a null return is handled.
            let t = unsafe { ffi::libusb_alloc_transfer(0) };
            if t.is_null() {
                this.shutdown(Duration::from_secs(2));
                return Err(UsbError::Other("libusb_alloc_transfer failed".into()));
            }
            let mut buf = vec![0u8; config.transfer_bytes].into_boxed_slice();
            // SAFETY: `t` is a fresh transfer; the buffer (heap data of a Box kept in
            // `this.buffers`, never moved) and `state` outlive it (freed only after in_flight
            // is zero).
            unsafe {
                ffi::libusb_fill_bulk_transfer(
                    t,
                    handle,
                    config.endpoint,
                    buf.as_mut_ptr(),
                    length,
                    on_complete,
                    state.cast::<c_void>(),
                    0, // no timeout: the stream runs until cancelled (as libcaer)
                );
            }
            this.transfers.push(t);
            this.buffers.push(buf);
        }
        for i in 0..this.transfers.len() {
            let Some(&t) = this.transfers.get(i) else {
                break;
            };
            this.state().in_flight.fetch_add(1, Ordering::AcqRel);
            // SAFETY: `t` was filled above and is not in flight.
            let rc = unsafe { ffi::libusb_submit_transfer(t) };
            if rc != 0 {
                this.state().in_flight.fetch_sub(1, Ordering::AcqRel);
                this.shutdown(Duration::from_secs(2));
                return Err(error_from_code(rc));
            }
        }
        Ok(this)
    }

    fn state(&self) -> &CallbackState {
        // SAFETY: `state` comes from Box::into_raw and is freed only in `release`, after which
        // `released` is set and this is never called again.
        unsafe { &*self.state }
    }

    /// Transfers still in flight.
    pub(super) fn in_flight(&self) -> usize {
        self.state().in_flight.load(Ordering::Acquire)
    }

    /// Stops resubmitting, cancels until every transfer has returned, then frees everything.
    /// Gives up once no transfer has come back for `timeout` (a transfer still returning is not
    /// stuck: on a loaded host the cancellations complete slowly but do complete). Returns the
    /// number of transfers that never came back (leaked; 0 when clean). Needs libusb events to
    /// be handled meanwhile (the transport's pump thread).
    pub(super) fn shutdown(&mut self, timeout: Duration) -> usize {
        if self.released {
            return 0;
        }
        self.state().stopping.store(true, Ordering::Release);
        let mut start = Instant::now();
        let mut left = self.in_flight();
        while self.in_flight() > 0 {
            let now_left = self.in_flight();
            if now_left < left {
                // Progress: the bound counts from the latest transfer that came back.
                left = now_left;
                start = Instant::now();
            }
            for &t in &self.transfers {
                // SAFETY: `t` is a live transfer we own; cancelling one that is not in flight
                // returns LIBUSB_ERROR_NOT_FOUND, which is expected and ignored.
                let _ = unsafe { ffi::libusb_cancel_transfer(t) };
            }
            if start.elapsed() > timeout {
                // Transfers still owned by libusb: leak them and their memory (never free
                // what libusb may still write).
                let stuck = self.in_flight();
                self.released = true;
                self.buffers.drain(..).for_each(|b| {
                    Box::leak(b);
                });
                return stuck;
            }
            thread::sleep(Duration::from_millis(1));
        }
        self.release();
        0
    }

    fn release(&mut self) {
        for t in self.transfers.drain(..) {
            // SAFETY: no transfer is in flight (checked by the caller), so libusb no longer
            // references `t`.
            unsafe { ffi::libusb_free_transfer(t) };
        }
        self.buffers.clear();
        // SAFETY: no callback can run any more; we own the state box exclusively. Dropping it
        // drops the sender, which ends the stream as stopped unless an error ended it first.
        drop(unsafe { Box::from_raw(self.state) });
        self.released = true;
    }
}

impl Drop for BulkTransfers {
    fn drop(&mut self) {
        self.shutdown(Duration::from_secs(2));
    }
}

/// libusb's completion callback: deliver the data, resubmit on COMPLETED, end the stream on any
/// other status (§7.1).
extern "system" fn on_complete(t: *mut libusb_transfer) {
    // SAFETY: libusb hands back a transfer we filled; its `user_data` is our CallbackState,
    // alive while this transfer is in flight (it is until the `fetch_sub` at the end). Callbacks
    // are serialised by libusb's event lock, so the `&mut BulkSender` is unique.
    let (status, actual, buffer, state) = unsafe {
        (
            (*t).status,
            (*t).actual_length,
            (*t).buffer,
            &*((*t).user_data as *const CallbackState),
        )
    };
    // SAFETY: see above — callbacks never run concurrently, and the owner touches the sender
    // only once no transfer is in flight.
    let sender = unsafe { &mut *state.sender.get() };
    let len = usize::try_from(actual).unwrap_or(0);
    if len > 0 && !buffer.is_null() {
        // SAFETY: libusb wrote `actual_length` ≤ `length` bytes into our buffer.
        let data = unsafe { std::slice::from_raw_parts(buffer, len) };
        sender.send(data);
    }
    let stopping = state.stopping.load(Ordering::Acquire);
    match status {
        LIBUSB_TRANSFER_COMPLETED if !stopping && !sender.is_ended() => {
            // SAFETY: the transfer has completed and is ours to resubmit.
            let rc = unsafe { ffi::libusb_submit_transfer(t) };
            if rc == 0 {
                return; // still in flight
            }
            sender.end(error_from_code(rc));
        }
        LIBUSB_TRANSFER_COMPLETED => {}
        LIBUSB_TRANSFER_CANCELLED if stopping => {}
        other => sender.end(status_error(other, state.endpoint)),
    }
    // Last touch of `state`: after this the owner may free it.
    state.in_flight.fetch_sub(1, Ordering::AcqRel);
}

fn status_error(status: c_int, endpoint: u8) -> UsbError {
    match status {
        LIBUSB_TRANSFER_STALL => UsbError::Stall,
        LIBUSB_TRANSFER_NO_DEVICE => UsbError::NoDevice,
        LIBUSB_TRANSFER_OVERFLOW => UsbError::Overflow,
        LIBUSB_TRANSFER_TIMED_OUT => UsbError::Transfer {
            endpoint,
            status: "timed out",
        },
        // macOS reports an unplug as one error and the rest cancelled (§7.1).
        LIBUSB_TRANSFER_CANCELLED => UsbError::Transfer {
            endpoint,
            status: "cancelled by the system (device lost?)",
        },
        LIBUSB_TRANSFER_ERROR => UsbError::Transfer {
            endpoint,
            status: "error",
        },
        _ => UsbError::Transfer {
            endpoint,
            status: "unknown status",
        },
    }
}

fn error_from_code(rc: c_int) -> UsbError {
    match rc {
        LIBUSB_ERROR_NO_DEVICE => UsbError::NoDevice,
        LIBUSB_ERROR_PIPE => UsbError::Stall,
        LIBUSB_ERROR_BUSY => UsbError::Busy,
        LIBUSB_ERROR_ACCESS => UsbError::Access,
        LIBUSB_ERROR_OVERFLOW => UsbError::Overflow,
        LIBUSB_ERROR_TIMEOUT => UsbError::Timeout { timeout_ms: 0 },
        other => UsbError::Other(format!("libusb error code {other}")),
    }
}

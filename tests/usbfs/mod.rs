//! The usbfs testbed: an emulated DAVIS346 registered in a umockdev testbed, so that the real
//! `rusb`/libusb backend of fastslow enumerates it through sysfs, opens `/dev/bus/usb/001/002`
//! and talks to it with the usbfs ioctls, unmodified.
//!
//! - sysfs: vendor 152A, product 841A, serial, speed 5000 (SuperSpeed), `bConfigurationValue`,
//!   and a `descriptors` file (device, configuration 1, interface 0, bulk IN 0x82);
//! - ioctls, answered by [`Camera`] on umockdev's worker thread: control URBs (libusb sends
//!   every control transfer as a `SUBMITURB` of type CONTROL) go to the emulated camera's
//!   [`EmulatedTransport`] (vendor requests: its register file, validation and request log) or
//!   are answered here (standard GET_DESCRIPTOR); bulk URBs on 0x82 are filled, at reap time,
//!   from the emulated camera's bulk stream (its event source through the wire encoder);
//!   `DISCARDURB` completes a pending URB as cancelled (`-ENOENT`); faults: unplug (pending URBs
//!   reaped with `-ENODEV`, every later ioctl fails with `ENODEV`) and stall (`-EPIPE`).
//!
//! A test runs in a child process of the test binary started with
//! `LD_PRELOAD=libumockdev-preload.so.0` ([`run`]): the preload must be in place before the
//! vendored libusb inside rusb makes its first call. Where umockdev is missing, [`run`] prints
//! `SKIPPED: <reason>` and returns.
#![allow(dead_code)]

pub mod umockdev;

use std::collections::{BTreeMap, VecDeque};
use std::ffi::{c_int, c_void};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};
use std::time::{Duration, Instant};

use fastslow::davis346::config::ControlSetup;
use fastslow::davis346::emulated::{EmulatedTransport, EmulatorConfig, EmulatorHandle, emulate};
use fastslow::davis346::usb::{BulkConfig, BulkReceiver, Transport, UsbError};
use fastslow::source::EventSource;

use umockdev::{Api, IoctlData, Testbed};

/// The device node libusb opens.
pub const DEVNODE: &str = "/dev/bus/usb/001/002";

const CHILD_ENV: &str = "FASTSLOW_USBFS_CHILD";

const fn ioc(dir: u32, nr: u32, size: u32) -> u32 {
    (dir << 30) | (size << 16) | ((b'U' as u32) << 8) | nr
}
const R: u32 = 2; // _IOC_READ
const W: u32 = 1; // _IOC_WRITE

/// usbfs request numbers (asm-generic encoding: x86-64 and aarch64), struct sizes of 64-bit.
pub mod nr {
    use super::{R, W, ioc};
    pub const CONTROL: u32 = ioc(R | W, 0, 24);
    pub const SETCONFIGURATION: u32 = ioc(R, 5, 4);
    pub const GETDRIVER: u32 = ioc(W, 8, 260);
    pub const SUBMITURB: u32 = ioc(R, 10, 56);
    pub const DISCARDURB: u32 = ioc(0, 11, 0);
    pub const REAPURB: u32 = ioc(W, 12, 8);
    pub const REAPURBNDELAY: u32 = ioc(W, 13, 8);
    pub const CLAIMINTERFACE: u32 = ioc(R, 15, 4);
    pub const RELEASEINTERFACE: u32 = ioc(R, 16, 4);
    pub const CLEAR_HALT: u32 = ioc(R, 21, 4);
    pub const GET_CAPABILITIES: u32 = ioc(R, 26, 4);
}

/// The usbfs name of a request number (by its `nr` field).
pub fn ioctl_name(request: u32) -> String {
    let names = [
        (0, "USBDEVFS_CONTROL"),
        (2, "USBDEVFS_BULK"),
        (3, "USBDEVFS_RESETEP"),
        (4, "USBDEVFS_SETINTERFACE"),
        (5, "USBDEVFS_SETCONFIGURATION"),
        (8, "USBDEVFS_GETDRIVER"),
        (10, "USBDEVFS_SUBMITURB"),
        (11, "USBDEVFS_DISCARDURB"),
        (12, "USBDEVFS_REAPURB"),
        (13, "USBDEVFS_REAPURBNDELAY"),
        (15, "USBDEVFS_CLAIMINTERFACE"),
        (16, "USBDEVFS_RELEASEINTERFACE"),
        (17, "USBDEVFS_CONNECTINFO"),
        (18, "USBDEVFS_IOCTL"),
        (20, "USBDEVFS_RESET"),
        (21, "USBDEVFS_CLEAR_HALT"),
        (26, "USBDEVFS_GET_CAPABILITIES"),
        (27, "USBDEVFS_DISCONNECT_CLAIM"),
        (31, "USBDEVFS_GET_SPEED"),
        (32, "USBDEVFS_CONNINFO_EX"),
    ];
    let (ty, n) = ((request >> 8) & 0xFF, request & 0xFF);
    match names.iter().find(|(k, _)| ty == u32::from(b'U') && *k == n) {
        Some((_, name)) => name.to_string(),
        None => format!("ioctl {request:#010x}"),
    }
}

// struct usbdevfs_urb (64-bit) offsets.
const URB_SIZE: usize = 56;
const URB_TYPE: usize = 0;
const URB_ENDPOINT: usize = 1;
const URB_STATUS: usize = 4;
const URB_BUFFER: usize = 16;
const URB_BUFFER_LENGTH: usize = 24;
const URB_ACTUAL_LENGTH: usize = 28;
const URB_TYPE_CONTROL: u8 = 2;
const URB_TYPE_BULK: u8 = 3;

/// Standard descriptors of the emulated camera: device, configuration 1, interface 0 (vendor
/// class), bulk IN 0x82 (1024-byte packets).
pub fn descriptors(firmware: u8) -> Vec<u8> {
    let device = [
        18, 1, 0x00, 0x03, 0, 0, 0, 9, 0x2A, 0x15, 0x1A, 0x84, firmware, 0x00, 1, 2, 3, 1,
    ];
    let config = [9, 2, 25, 0, 1, 1, 0, 0x80, 50];
    let interface = [9, 4, 0, 0, 1, 0xFF, 0, 0, 0];
    let endpoint = [7, 5, 0x82, 0x02, 0x00, 0x04, 0];
    [&device[..], &config, &interface, &endpoint].concat()
}

fn string_descriptor(s: &str) -> Vec<u8> {
    let mut d = vec![0u8, 3];
    for u in s.encode_utf16() {
        d.extend_from_slice(&u.to_le_bytes());
    }
    d[0] = d.len() as u8;
    d
}

struct Urb {
    /// Client address of the `struct usbdevfs_urb` (what libusb submitted and reaps).
    client_addr: u64,
    data: *mut IoctlData,
    buffer: *mut IoctlData,
    endpoint: u8,
    status: i32,
    actual: i32,
}

// SAFETY: the GObject pointers are only used on umockdev's worker thread (under the mutex).
unsafe impl Send for Urb {}

/// Counts of what the backend did, for the tests and the report.
#[derive(Debug, Clone, Default)]
pub struct Counters {
    /// Every ioctl by name.
    pub ioctls: BTreeMap<String, u64>,
    /// Bulk URBs submitted / reaped with data / reaped cancelled / reaped with an error.
    pub bulk_submitted: u64,
    pub bulk_completed: u64,
    pub bulk_cancelled: u64,
    pub bulk_failed: u64,
    /// Control URBs submitted / reaped.
    pub control_submitted: u64,
    pub control_reaped: u64,
    /// Bytes delivered in bulk URBs.
    pub bulk_bytes: u64,
    /// Standard requests answered by the harness (setup bytes).
    pub standard_requests: Vec<[u8; 8]>,
    /// Interfaces claimed minus released.
    pub claimed: i64,
}

impl Counters {
    /// Bulk URBs still owned by the "kernel" (submitted, not reaped).
    pub fn bulk_outstanding(&self) -> i64 {
        self.bulk_submitted as i64
            - (self.bulk_completed + self.bulk_cancelled + self.bulk_failed) as i64
    }
}

struct State {
    transport: EmulatedTransport,
    rx: Option<BulkReceiver>,
    pending: VecDeque<Urb>,
    completed: VecDeque<Urb>,
    unplugged: bool,
    stall_next_bulk: bool,
    counters: Counters,
    serial: String,
}

/// The usbfs-level DAVIS346: the emulated camera behind umockdev's ioctl handler.
pub struct Camera {
    api: &'static Api,
    state: Mutex<State>,
    emulator: EmulatorHandle,
}

impl Camera {
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The emulated camera's handle (request log, counters).
    pub fn emulator(&self) -> &EmulatorHandle {
        &self.emulator
    }

    /// A copy of the counters.
    pub fn counters(&self) -> Counters {
        self.lock().counters.clone()
    }

    /// Unplugs the camera now (the emulated device ends its stream with `NoDevice`; pending
    /// URBs are reaped with `-ENODEV`).
    pub fn unplug(&self) {
        self.emulator.unplug();
    }

    /// The next bulk URB reaped completes with `-EPIPE` (endpoint halted).
    pub fn stall_next_bulk(&self) {
        self.lock().stall_next_bulk = true;
    }

    fn handle(&self, request: u32, arg: *mut IoctlData) -> (i64, i32) {
        let mut st = self.lock();
        *st.counters.ioctls.entry(ioctl_name(request)).or_default() += 1;
        if st.unplugged || self.emulator.unplugged_at().is_some() {
            st.unplugged = true;
            if request == nr::REAPURBNDELAY || request == nr::REAPURB {
                return self.reap(&mut st, arg);
            }
            return (-1, libc::ENODEV);
        }
        match request {
            nr::SUBMITURB => self.submit(&mut st, arg),
            nr::REAPURB | nr::REAPURBNDELAY => self.reap(&mut st, arg),
            nr::DISCARDURB => {
                // SAFETY: the argument is the urb pointer itself, 8 bytes of `arg.data`.
                let addr = unsafe { read_u64(arg, 0) };
                match st.pending.iter().position(|u| u.client_addr == addr) {
                    Some(i) => {
                        if let Some(mut u) = st.pending.remove(i) {
                            u.status = -libc::ENOENT;
                            u.actual = 0;
                            st.completed.push_back(u);
                        }
                        if st.pending.is_empty() {
                            st.rx = None;
                            let _ = st.transport.stop_bulk();
                        }
                        (0, 0)
                    }
                    None => (-1, libc::EINVAL),
                }
            }
            nr::CLAIMINTERFACE => {
                st.counters.claimed += 1;
                (0, 0)
            }
            nr::RELEASEINTERFACE => {
                st.counters.claimed -= 1;
                (0, 0)
            }
            nr::SETCONFIGURATION => (0, 0),
            nr::GET_CAPABILITIES => {
                // USBFS_CAP_NO_PACKET_SIZE_LIM: one URB per libusb transfer.
                // SAFETY: the argument points to a u32 in the client.
                unsafe { self.write_through(arg, &4u32.to_ne_bytes()) };
                (0, 0)
            }
            nr::GETDRIVER => (-1, libc::ENODATA),
            nr::CLEAR_HALT => {
                // SAFETY: the argument points to the endpoint number (u32).
                let ep = unsafe { self.read_through(arg, 4) };
                let ep = ep.first().copied().unwrap_or(0);
                match st.transport.clear_halt(ep) {
                    Ok(()) => (0, 0),
                    Err(e) => (-1, errno_of(&e)),
                }
            }
            nr::CONTROL => self.sync_control(&mut st, arg),
            _ => (-1, libc::ENOTTY),
        }
    }

    /// Resolves the pointer argument as `len` bytes and returns a copy.
    unsafe fn read_through(&self, arg: *mut IoctlData, len: usize) -> Vec<u8> {
        let child = unsafe { (self.api.data_resolve)(arg, 0, len, std::ptr::null_mut()) };
        if child.is_null() {
            return Vec::new();
        }
        let v = unsafe { slice(child) }.to_vec();
        unsafe { (self.api.object_unref)(child.cast()) };
        v
    }

    /// Resolves the pointer argument and overwrites its first bytes (synced at completion).
    unsafe fn write_through(&self, arg: *mut IoctlData, bytes: &[u8]) {
        let child = unsafe { (self.api.data_resolve)(arg, 0, bytes.len(), std::ptr::null_mut()) };
        if child.is_null() {
            return;
        }
        if let Some(d) = unsafe { slice_mut(child) }.get_mut(..bytes.len()) {
            d.copy_from_slice(bytes);
        }
        unsafe { (self.api.object_unref)(child.cast()) };
    }

    fn submit(&self, st: &mut State, arg: *mut IoctlData) -> (i64, i32) {
        // SAFETY: SUBMITURB's argument points to a struct usbdevfs_urb; its buffer field to
        // `buffer_length` bytes. Both resolved copies are kept (referenced) until reaped.
        unsafe {
            let client_addr = read_u64(arg, 0);
            let urb = (self.api.data_resolve)(arg, 0, URB_SIZE, std::ptr::null_mut());
            if urb.is_null() {
                return (-1, libc::EFAULT);
            }
            let (kind, endpoint, length) = {
                let u = slice(urb);
                (
                    u[URB_TYPE],
                    u[URB_ENDPOINT],
                    i32::from_ne_bytes(
                        u[URB_BUFFER_LENGTH..URB_BUFFER_LENGTH + 4]
                            .try_into()
                            .unwrap(),
                    ),
                )
            };
            let length = length.max(0) as usize;
            let buffer = (self.api.data_resolve)(urb, URB_BUFFER, length, std::ptr::null_mut());
            if buffer.is_null() && length > 0 {
                return (-1, libc::EFAULT);
            }
            let mut u = Urb {
                client_addr,
                data: urb,
                buffer,
                endpoint,
                status: 0,
                actual: 0,
            };
            match (kind, endpoint) {
                (URB_TYPE_CONTROL, 0) => {
                    st.counters.control_submitted += 1;
                    let buf = if buffer.is_null() {
                        &mut [][..]
                    } else {
                        slice_mut(buffer)
                    };
                    let (status, actual) = self.control(st, buf);
                    u.status = status;
                    u.actual = actual;
                    st.completed.push_back(u);
                    (0, 0)
                }
                (URB_TYPE_BULK, 0x82) => {
                    if st.rx.is_none() {
                        let config = BulkConfig {
                            transfer_bytes: length,
                            ..BulkConfig::default()
                        };
                        match st.transport.start_bulk(&config) {
                            Ok(rx) => st.rx = Some(rx),
                            Err(e) => return (-1, errno_of(&e)),
                        }
                    }
                    st.counters.bulk_submitted += 1;
                    st.pending.push_back(u);
                    (0, 0)
                }
                _ => (-1, libc::EINVAL),
            }
        }
    }

    /// A control transfer: `buf` is the 8 setup bytes then the data stage. Returns the URB
    /// status and the data bytes transferred.
    fn control(&self, st: &mut State, buf: &mut [u8]) -> (i32, i32) {
        let Some(setup) = buf.get(..8) else {
            return (-libc::EINVAL, 0);
        };
        let setup: [u8; 8] = setup.try_into().unwrap();
        let len = u16::from_le_bytes([setup[6], setup[7]]) as usize;
        let cs = ControlSetup {
            request_type: setup[0],
            request: setup[1],
            value: u16::from_le_bytes([setup[2], setup[3]]),
            index: u16::from_le_bytes([setup[4], setup[5]]),
        };
        let data = &mut buf[8..];
        let len = len.min(data.len());
        if setup[0] & 0x60 == 0x40 {
            let r = if setup[0] & 0x80 != 0 {
                st.transport.control_in(&cs, &mut data[..len])
            } else {
                st.transport.control_out(&cs, &data[..len]).map(|()| len)
            };
            return match r {
                Ok(n) => (0, n as i32),
                Err(e) => (-errno_of(&e), 0),
            };
        }
        st.counters.standard_requests.push(setup);
        let answer = match (setup[0], setup[1], cs.value >> 8, cs.value & 0xFF) {
            (0x80, 6, 1, _) => descriptors(6)[..18].to_vec(),
            (0x80, 6, 2, _) => descriptors(6)[18..].to_vec(),
            (0x80, 6, 3, 0) => vec![4, 3, 0x09, 0x04],
            (0x80, 6, 3, 1) => string_descriptor("iniVation"),
            (0x80, 6, 3, 2) => string_descriptor("DAVIS FX3"),
            (0x80, 6, 3, 3) => string_descriptor(&st.serial),
            (0x80, 8, _, _) => vec![1],
            _ => return (-libc::EPIPE, 0),
        };
        let n = answer.len().min(len);
        data[..n].copy_from_slice(&answer[..n]);
        (0, n as i32)
    }

    /// The old synchronous USBDEVFS_CONTROL (libusb uses it only without sysfs).
    fn sync_control(&self, st: &mut State, arg: *mut IoctlData) -> (i64, i32) {
        // SAFETY: the argument points to a struct usbdevfs_ctrltransfer (24 bytes), whose
        // data pointer (offset 16) points to wLength bytes.
        unsafe {
            let ct = (self.api.data_resolve)(arg, 0, 24, std::ptr::null_mut());
            if ct.is_null() {
                return (-1, libc::EFAULT);
            }
            let s = slice(ct).to_vec();
            let len = u16::from_le_bytes([s[6], s[7]]) as usize;
            let mut buf = s[..8].to_vec();
            let data = (self.api.data_resolve)(ct, 16, len, std::ptr::null_mut());
            if !data.is_null() {
                buf.extend_from_slice(slice(data));
            } else {
                buf.resize(8 + len, 0);
            }
            let (status, n) = self.control(st, &mut buf);
            if !data.is_null() {
                slice_mut(data).copy_from_slice(&buf[8..8 + len]);
                (self.api.object_unref)(data.cast());
            }
            (self.api.object_unref)(ct.cast());
            if status < 0 {
                (-1, -status)
            } else {
                (n as i64, 0)
            }
        }
    }

    fn reap(&self, st: &mut State, arg: *mut IoctlData) -> (i64, i32) {
        let urb = match st.completed.pop_front() {
            Some(u) => Some(u),
            None => self.complete_bulk(st),
        };
        let Some(u) = urb else {
            return if st.unplugged {
                (-1, libc::ENODEV)
            } else {
                (-1, libc::EAGAIN)
            };
        };
        if u.endpoint == 0 {
            st.counters.control_reaped += 1;
        } else if u.status == 0 {
            st.counters.bulk_completed += 1;
            st.counters.bulk_bytes += u.actual as u64;
        } else if u.status == -libc::ENOENT {
            st.counters.bulk_cancelled += 1;
        } else {
            st.counters.bulk_failed += 1;
        }
        // SAFETY: REAPURB's argument points to the client's `void *`; it is made to point to
        // the reaped urb, whose status and length are set here and synced back at completion.
        unsafe {
            let u_bytes = slice_mut(u.data);
            u_bytes[URB_STATUS..URB_STATUS + 4].copy_from_slice(&u.status.to_ne_bytes());
            u_bytes[URB_ACTUAL_LENGTH..URB_ACTUAL_LENGTH + 4]
                .copy_from_slice(&u.actual.to_ne_bytes());
            let ptr = (self.api.data_resolve)(arg, 0, 8, std::ptr::null_mut());
            if ptr.is_null() {
                return (-1, libc::EFAULT);
            }
            (self.api.data_set_ptr)(ptr, 0, u.data);
            (self.api.object_unref)(ptr.cast());
            if !u.buffer.is_null() {
                (self.api.object_unref)(u.buffer.cast());
            }
            (self.api.object_unref)(u.data.cast());
        }
        (0, 0)
    }

    /// Completes the oldest pending bulk URB when the emulated camera has data (waiting a
    /// little for it), or fails it on unplug / stall.
    fn complete_bulk(&self, st: &mut State) -> Option<Urb> {
        st.pending.front()?;
        if st.stall_next_bulk {
            st.stall_next_bulk = false;
            let mut u = st.pending.pop_front()?;
            u.status = -libc::EPIPE;
            return Some(u);
        }
        let rx = st.rx.as_mut()?;
        match rx.recv(Duration::from_micros(200)) {
            Ok(Some(buf)) => {
                let mut u = st.pending.pop_front()?;
                // SAFETY: the buffer copy has buffer_length bytes; the emulator's transfers are
                // at most that (its transfer size is the URB's).
                let dst = unsafe { slice_mut(u.buffer) };
                let n = buf.bytes().len().min(dst.len());
                dst[..n].copy_from_slice(&buf.bytes()[..n]);
                rx.recycle(buf);
                u.status = 0;
                u.actual = n as i32;
                Some(u)
            }
            Ok(None) => None,
            Err(e) => {
                if e == UsbError::NoDevice {
                    st.unplugged = true;
                }
                let mut u = st.pending.pop_front()?;
                u.status = -errno_of(&e);
                Some(u)
            }
        }
    }
}

fn errno_of(e: &UsbError) -> i32 {
    match e {
        UsbError::NoDevice => libc::ENODEV,
        UsbError::Stall => libc::EPIPE,
        UsbError::Timeout { .. } => libc::ETIMEDOUT,
        UsbError::Busy => libc::EBUSY,
        _ => libc::EIO,
    }
}

unsafe fn slice<'a>(d: *mut IoctlData) -> &'a [u8] {
    let d = unsafe { &*d };
    if d.data.is_null() || d.data_len <= 0 {
        return &[];
    }
    unsafe { std::slice::from_raw_parts(d.data, d.data_len as usize) }
}

unsafe fn slice_mut<'a>(d: *mut IoctlData) -> &'a mut [u8] {
    let d = unsafe { &*d };
    if d.data.is_null() || d.data_len <= 0 {
        return &mut [];
    }
    unsafe { std::slice::from_raw_parts_mut(d.data, d.data_len as usize) }
}

unsafe fn read_u64(d: *mut IoctlData, offset: usize) -> u64 {
    let s = unsafe { slice(d) };
    s.get(offset..offset + 8)
        .map(|b| u64::from_ne_bytes(b.try_into().unwrap()))
        .unwrap_or(0)
}

unsafe extern "C" fn on_ioctl(_base: *mut c_void, client: *mut c_void, user: *mut c_void) -> c_int {
    // SAFETY: `user` is the leaked `Camera` given at attach time.
    let cam = unsafe { &*(user as *const Camera) };
    // SAFETY: `client` is the live client of this signal emission.
    let (request, arg) = unsafe {
        (
            (cam.api.client_get_request)(client) as u32,
            (cam.api.client_get_arg)(client),
        )
    };
    let (res, errno) = cam.handle(request, arg);
    // SAFETY: completes this request once.
    unsafe { (cam.api.client_complete)(client, res as _, errno) };
    1
}

static API: OnceLock<Result<Api, String>> = OnceLock::new();

fn api() -> Result<&'static Api, String> {
    API.get_or_init(Api::load).as_ref().map_err(|e| e.clone())
}

/// Registers an emulated DAVIS346 (configured by `config`, fed by `source`) in a new testbed
/// and returns it. Only in the child process that [`run`] started.
pub fn plug(config: EmulatorConfig, source: Box<dyn EventSource>) -> Arc<Camera> {
    let api = api().expect("libumockdev loaded by run()");
    let tb = Testbed::new(api);
    let serial = config.identity.serial.clone();
    let firmware = config.identity.firmware_version;
    let hex: String = descriptors(firmware)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    tb.add_from_string(&format!(
        "P: /devices/pci0000:00/0000:00:14.0/usb1/1-1\n\
         N: bus/usb/001/002\n\
         E: SUBSYSTEM=usb\n\
         E: DEVNAME=/dev/bus/usb/001/002\n\
         E: DEVTYPE=usb_device\n\
         E: BUSNUM=001\n\
         E: DEVNUM=002\n\
         E: PRODUCT=152a/841a/{firmware}\n\
         A: idVendor=152a\n\
         A: idProduct=841a\n\
         A: serial={serial}\n\
         A: busnum=1\n\
         A: devnum=2\n\
         A: speed=5000\n\
         A: bConfigurationValue=1\n\
         A: bNumConfigurations=1\n\
         A: dev=189:1\n\
         H: descriptors={hex}\n"
    ));
    let (transport, emulator) = emulate(config, source);
    let cam = Arc::new(Camera {
        api,
        state: Mutex::new(State {
            transport,
            rx: None,
            pending: VecDeque::new(),
            completed: VecDeque::new(),
            unplugged: false,
            stall_next_bulk: false,
            counters: Counters::default(),
            serial,
        }),
        emulator,
    });
    // The handler and testbed live until the process ends.
    let user = Arc::into_raw(Arc::clone(&cam)) as *mut c_void;
    tb.attach_ioctl(DEVNODE, on_ioctl, user);
    // The testbed (UMOCKDEV_DIR) is never freed: it lives until the process ends.
    let _ = tb;
    cam
}

/// Runs `body` against the usbfs testbed: in a child process of this test binary under
/// `LD_PRELOAD=libumockdev-preload.so.0` (the child runs only `test_name`). Prints the line
/// saying where it ran, or `SKIPPED: <reason>` when umockdev is not available.
pub fn run(test_name: &str, body: impl FnOnce()) {
    if std::env::var_os(CHILD_ENV).is_some() {
        if let Err(e) = api() {
            panic!("umockdev not loadable in the child: {e}");
        }
        body();
        return;
    }
    if !cfg!(target_os = "linux") {
        println!("{test_name}: SKIPPED: umockdev exists only on Linux");
        return;
    }
    if let Err(e) = api() {
        println!("{test_name}: SKIPPED: {e} (install umockdev / libumockdev0)");
        return;
    }
    let exe = std::env::current_exe().expect("test binary path");
    let start = Instant::now();
    let out = std::process::Command::new(exe)
        .args([test_name, "--exact", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, "1")
        .env("LD_PRELOAD", umockdev::PRELOAD)
        .output()
        .expect("start the test binary under the umockdev preload");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success() && stdout.contains("1 passed"),
        "{test_name} under the usbfs testbed failed after {:?}:\n{stdout}\n{stderr}",
        start.elapsed()
    );
    println!(
        "{test_name}: ran against the usbfs testbed (umockdev; real rusb/libusb backend) in {:.2} s",
        start.elapsed().as_secs_f64()
    );
    for line in stdout
        .lines()
        .filter_map(|l| l.find("usbfs: ").map(|i| &l[i + 7..]))
    {
        println!("{test_name}: {line}");
    }
}

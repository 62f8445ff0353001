//! A minimal binding of libumockdev (0.17), loaded at run time with `dlopen` so that the test
//! binaries link and run (as SKIPPED) on machines without umockdev.
//!
//! Only what the usbfs harness needs: a testbed, one device with sysfs attributes and a node,
//! and an ioctl handler (`UMockdevIoctlBase` with a `handle-ioctl` signal handler) whose client
//! requests are answered through `UMockdevIoctlClient` / `UMockdevIoctlData`.

use std::ffi::{CStr, CString, c_char, c_int, c_long, c_ulong, c_void};
use std::ptr;

/// The shared library with the testbed API.
pub const LIBUMOCKDEV: &str = "libumockdev.so.0";
/// The library that must be preloaded so that `open`/`ioctl`/sysfs go to the testbed.
pub const PRELOAD: &str = "libumockdev-preload.so.0";

/// `UMockdevIoctlData` as laid out by the C header (GObject, then the public fields).
#[repr(C)]
pub struct IoctlData {
    _g_type_instance: *mut c_void,
    _ref_count: u32,
    _qdata: *mut c_void,
    /// Local copy of the client's memory.
    pub data: *mut u8,
    /// Its length, bytes.
    pub data_len: c_int,
    /// Where it lives in the client.
    pub client_addr: c_ulong,
    _priv: *mut c_void,
}

type GErrorPtr = *mut *mut c_void;
type HandleIoctl = unsafe extern "C" fn(*mut c_void, *mut c_void, *mut c_void) -> c_int;

/// The resolved entry points.
pub struct Api {
    pub testbed_new: unsafe extern "C" fn() -> *mut c_void,
    pub add_devicev: unsafe extern "C" fn(
        *mut c_void,
        *const c_char,
        *const c_char,
        *const c_char,
        *const *const c_char,
        *const *const c_char,
    ) -> *mut c_char,
    pub set_attribute_binary:
        unsafe extern "C" fn(*mut c_void, *const c_char, *const c_char, *const u8, c_int),
    pub add_from_string: unsafe extern "C" fn(*mut c_void, *const c_char, GErrorPtr) -> c_int,
    pub attach_ioctl:
        unsafe extern "C" fn(*mut c_void, *const c_char, *mut c_void, GErrorPtr) -> c_int,
    pub ioctl_base_new: unsafe extern "C" fn() -> *mut c_void,
    pub client_get_request: unsafe extern "C" fn(*mut c_void) -> c_ulong,
    pub client_get_arg: unsafe extern "C" fn(*mut c_void) -> *mut IoctlData,
    pub client_complete: unsafe extern "C" fn(*mut c_void, c_long, c_int),
    pub data_resolve:
        unsafe extern "C" fn(*mut IoctlData, usize, usize, GErrorPtr) -> *mut IoctlData,
    pub data_set_ptr: unsafe extern "C" fn(*mut IoctlData, usize, *mut IoctlData) -> c_int,
    pub signal_connect_data: unsafe extern "C" fn(
        *mut c_void,
        *const c_char,
        *const c_void,
        *mut c_void,
        *const c_void,
        c_int,
    ) -> c_ulong,
    pub object_ref: unsafe extern "C" fn(*mut c_void) -> *mut c_void,
    pub object_unref: unsafe extern "C" fn(*mut c_void),
}

// SAFETY: plain function pointers into a library that stays loaded for the process lifetime.
unsafe impl Send for Api {}
unsafe impl Sync for Api {}

fn sym<T: Copy>(lib: *mut c_void, name: &str) -> Result<T, String> {
    let c = CString::new(name).map_err(|e| e.to_string())?;
    // SAFETY: `lib` is a live dlopen handle; the name is NUL-terminated.
    let p = unsafe { libc::dlsym(lib, c.as_ptr()) };
    if p.is_null() {
        return Err(format!("{LIBUMOCKDEV} has no symbol {name}"));
    }
    assert_eq!(std::mem::size_of::<T>(), std::mem::size_of::<*mut c_void>());
    // SAFETY: T is a function pointer type of the symbol's C signature (same size checked).
    Ok(unsafe { std::mem::transmute_copy::<*mut c_void, T>(&p) })
}

impl Api {
    /// Loads libumockdev (and, through it, GLib/GObject); the error says why not.
    pub fn load() -> Result<Api, String> {
        let name = CString::new(LIBUMOCKDEV).map_err(|e| e.to_string())?;
        // SAFETY: dlopen of a system library by name; never closed.
        let lib = unsafe { libc::dlopen(name.as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) };
        if lib.is_null() {
            // SAFETY: dlerror returns a thread-local message or null.
            let err = unsafe { libc::dlerror() };
            let msg = if err.is_null() {
                String::from("unknown error")
            } else {
                // SAFETY: non-null NUL-terminated string from dlerror.
                unsafe { CStr::from_ptr(err) }
                    .to_string_lossy()
                    .into_owned()
            };
            return Err(format!("cannot load {LIBUMOCKDEV}: {msg}"));
        }
        Ok(Api {
            testbed_new: sym(lib, "umockdev_testbed_new")?,
            add_devicev: sym(lib, "umockdev_testbed_add_devicev")?,
            set_attribute_binary: sym(lib, "umockdev_testbed_set_attribute_binary")?,
            add_from_string: sym(lib, "umockdev_testbed_add_from_string")?,
            attach_ioctl: sym(lib, "umockdev_testbed_attach_ioctl")?,
            ioctl_base_new: sym(lib, "umockdev_ioctl_base_new")?,
            client_get_request: sym(lib, "umockdev_ioctl_client_get_request")?,
            client_get_arg: sym(lib, "umockdev_ioctl_client_get_arg")?,
            client_complete: sym(lib, "umockdev_ioctl_client_complete")?,
            data_resolve: sym(lib, "umockdev_ioctl_data_resolve")?,
            data_set_ptr: sym(lib, "umockdev_ioctl_data_set_ptr")?,
            signal_connect_data: sym(lib, "g_signal_connect_data")?,
            object_ref: sym(lib, "g_object_ref")?,
            object_unref: sym(lib, "g_object_unref")?,
        })
    }
}

/// A testbed (the process's `UMOCKDEV_DIR`).
pub struct Testbed {
    pub api: &'static Api,
    pub raw: *mut c_void,
}

impl Testbed {
    /// Creates the testbed; from now on sysfs and /dev lookups of this process go to it.
    pub fn new(api: &'static Api) -> Testbed {
        // SAFETY: plain constructor.
        let raw = unsafe { (api.testbed_new)() };
        assert!(!raw.is_null(), "umockdev_testbed_new failed");
        Testbed { api, raw }
    }

    /// Adds a device; returns its sysfs path.
    pub fn add_device(
        &self,
        subsystem: &str,
        name: &str,
        attributes: &[(&str, &str)],
        properties: &[(&str, &str)],
    ) -> String {
        let keep: Vec<CString> = attributes
            .iter()
            .chain(properties.iter())
            .flat_map(|(k, v)| [CString::new(*k).unwrap(), CString::new(*v).unwrap()])
            .collect();
        let na = attributes.len() * 2;
        let mut attrs: Vec<*const c_char> = keep[..na].iter().map(|c| c.as_ptr()).collect();
        attrs.push(ptr::null());
        let mut props: Vec<*const c_char> = keep[na..].iter().map(|c| c.as_ptr()).collect();
        props.push(ptr::null());
        let (s, n) = (
            CString::new(subsystem).unwrap(),
            CString::new(name).unwrap(),
        );
        // SAFETY: NULL-terminated arrays of NUL-terminated strings, alive for the call.
        let path = unsafe {
            (self.api.add_devicev)(
                self.raw,
                s.as_ptr(),
                n.as_ptr(),
                ptr::null(),
                attrs.as_ptr(),
                props.as_ptr(),
            )
        };
        assert!(!path.is_null(), "umockdev_testbed_add_devicev failed");
        // SAFETY: a newly allocated C string (leaked: a few bytes per test process).
        unsafe { CStr::from_ptr(path) }
            .to_string_lossy()
            .into_owned()
    }

    /// Adds devices from umockdev's text description (`P:`, `N:`, `E:`, `A:`, `H:` lines);
    /// unlike [`Testbed::add_device`] this also creates the device node.
    pub fn add_from_string(&self, description: &str) {
        let d = CString::new(description).unwrap();
        let mut err: *mut c_void = ptr::null_mut();
        // SAFETY: valid testbed and NUL-terminated description.
        let ok = unsafe { (self.api.add_from_string)(self.raw, d.as_ptr(), &mut err) };
        assert!(
            ok != 0 && err.is_null(),
            "umockdev_testbed_add_from_string failed"
        );
    }

    /// Sets a binary sysfs attribute (`descriptors`).
    pub fn set_attribute_binary(&self, devpath: &str, name: &str, value: &[u8]) {
        let (d, n) = (CString::new(devpath).unwrap(), CString::new(name).unwrap());
        // SAFETY: valid strings and buffer for the call.
        unsafe {
            (self.api.set_attribute_binary)(
                self.raw,
                d.as_ptr(),
                n.as_ptr(),
                value.as_ptr(),
                value.len() as c_int,
            )
        };
    }

    /// Attaches an ioctl handler to the device node `dev`; `callback(user_data, client)` answers
    /// every request (it runs on umockdev's worker thread).
    pub fn attach_ioctl(&self, dev: &str, callback: HandleIoctl, user_data: *mut c_void) {
        // SAFETY: constructor; the handler object lives as long as the testbed (never freed).
        let base = unsafe { (self.api.ioctl_base_new)() };
        assert!(!base.is_null());
        let signal = CString::new("handle-ioctl").unwrap();
        // SAFETY: connects a C callback with the signal's signature (instance, client, data).
        unsafe {
            (self.api.signal_connect_data)(
                base,
                signal.as_ptr(),
                callback as *const c_void,
                user_data,
                ptr::null(),
                0,
            )
        };
        let d = CString::new(dev).unwrap();
        let mut err: *mut c_void = ptr::null_mut();
        // SAFETY: valid testbed, device node string and handler.
        let ok = unsafe { (self.api.attach_ioctl)(self.raw, d.as_ptr(), base, &mut err) };
        assert!(
            ok != 0 && err.is_null(),
            "umockdev_testbed_attach_ioctl({dev}) failed"
        );
    }
}

//! Status codes, the thread-local last-error message, the panic guard and the pointer checks
//! every entry point uses.

use std::cell::RefCell;
use std::ffi::{CStr, CString, c_char};
use std::panic::{AssertUnwindSafe, catch_unwind};

use crate::runtime::PipelineError;

/// What a C API call did. Zero and the positive values are outcomes, the negative ones errors
/// (each with a message for [`fs_last_error`]).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FsStatus {
    /// Done; an output struct or handle was written.
    FsOk = 0,
    /// Nothing to return: no result was waiting (poll) or none came in time (wait).
    FsNone = 1,
    /// The pipeline has stopped (a stage failed, the replayed file ended, or it was stopped) and
    /// nothing is left in the queue.
    FsStopped = 2,
    /// A required pointer argument was null.
    FsErrNull = -1,
    /// An argument is out of range or malformed (unknown name or constant, bad UTF-8, a
    /// database of the wrong descriptor length).
    FsErrInvalidArgument = -2,
    /// A file could not be opened, read or written, or its contents are not what they claim.
    FsErrIo = -3,
    /// No camera matched, or the camera (real or emulated) refused a request.
    FsErrCamera = -4,
    /// A controller preset is unknown or its configuration is invalid.
    FsErrController = -5,
    /// A pipeline stage failed while running (the message names the stage).
    FsErrPipeline = -6,
    /// The call does not fit the handle's state (e.g. taking the database of a running
    /// pipeline, stopping a stopped one, no event source configured).
    FsErrState = -7,
    /// A steering queue was full (a previous swap or mode change is still pending); retry.
    FsErrBusy = -8,
    /// The library was built without what the call needs (e.g. the simulator).
    FsErrUnsupported = -9,
    /// A Rust panic (a bug in fastslow) was caught at the boundary; the handle it happened on
    /// should be freed.
    FsErrPanic = -10,
}

/// An error on its way to the C caller: a status and its one-line message.
#[derive(Debug)]
pub(crate) struct CapiError {
    pub status: FsStatus,
    pub message: String,
}

impl CapiError {
    pub fn new(status: FsStatus, message: impl Into<String>) -> Self {
        Self {
            status,
            message: message.into(),
        }
    }

    pub fn invalid(message: impl Into<String>) -> Self {
        Self::new(FsStatus::FsErrInvalidArgument, message)
    }

    pub fn state(message: impl Into<String>) -> Self {
        Self::new(FsStatus::FsErrState, message)
    }
}

impl From<PipelineError> for CapiError {
    fn from(e: PipelineError) -> Self {
        let status = match &e {
            PipelineError::Usb(_) | PipelineError::Driver { .. } => FsStatus::FsErrCamera,
            PipelineError::Control(_) => FsStatus::FsErrController,
            PipelineError::Recording(_) => FsStatus::FsErrIo,
            PipelineError::Config(m) if m.starts_with("replay file") => FsStatus::FsErrIo,
            PipelineError::Config(_) => FsStatus::FsErrInvalidArgument,
            PipelineError::Panicked(_) => FsStatus::FsErrPanic,
            _ => FsStatus::FsErrPipeline,
        };
        Self::new(status, e.to_string())
    }
}

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// Stores `message` as this thread's last error (interior NULs become spaces).
pub(crate) fn set_last_error(message: &str) {
    let bytes: Vec<u8> = message
        .bytes()
        .map(|b| if b == 0 { b' ' } else { b })
        .collect();
    let text = CString::new(bytes).unwrap_or_default();
    // During thread teardown the slot may be gone: the message is then dropped, never a panic
    // (this runs outside the panic guard).
    let _ = LAST_ERROR.try_with(|slot| {
        if let Ok(mut slot) = slot.try_borrow_mut() {
            *slot = text;
        }
    });
}

/// Runs `body`, turning an error into its status (and this thread's last error) and a panic
/// into [`FsStatus::FsErrPanic`]. Successful calls leave the last error as it was.
pub(crate) fn guard(body: impl FnOnce() -> Result<FsStatus, CapiError>) -> FsStatus {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(status)) => status,
        Ok(Err(e)) => {
            set_last_error(&e.message);
            e.status
        }
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown payload".into());
            set_last_error(&format!("internal error (panic caught): {what}"));
            FsStatus::FsErrPanic
        }
    }
}

/// `p` as a shared reference, or [`FsStatus::FsErrNull`] naming `what`.
///
/// # Safety
/// `p` is null or points to a live, properly aligned `T` that nothing mutates for `'a`.
pub(crate) unsafe fn arg_ref<'a, T>(p: *const T, what: &str) -> Result<&'a T, CapiError> {
    // SAFETY: the caller guarantees `p` is null or valid for reads for 'a; `as_ref` maps null
    // to `None`.
    unsafe { p.as_ref() }
        .ok_or_else(|| CapiError::new(FsStatus::FsErrNull, format!("{what} is null")))
}

/// `p` as an exclusive reference, or [`FsStatus::FsErrNull`] naming `what`.
///
/// # Safety
/// `p` is null or points to a live, properly aligned `T` that nothing else accesses for `'a`.
pub(crate) unsafe fn arg_mut<'a, T>(p: *mut T, what: &str) -> Result<&'a mut T, CapiError> {
    // SAFETY: the caller guarantees `p` is null or valid and unaliased for 'a; `as_mut` maps
    // null to `None`.
    unsafe { p.as_mut() }
        .ok_or_else(|| CapiError::new(FsStatus::FsErrNull, format!("{what} is null")))
}

/// `p` as a UTF-8 string, or an error naming `what`.
///
/// # Safety
/// `p` is null or points to a NUL-terminated string that stays unchanged for `'a`.
pub(crate) unsafe fn arg_str<'a>(p: *const c_char, what: &str) -> Result<&'a str, CapiError> {
    if p.is_null() {
        return Err(CapiError::new(
            FsStatus::FsErrNull,
            format!("{what} is null"),
        ));
    }
    // SAFETY: `p` is non-null and, by the caller's guarantee, NUL-terminated and unchanged
    // for 'a.
    let text = unsafe { CStr::from_ptr(p) };
    text.to_str()
        .map_err(|_| CapiError::invalid(format!("{what} is not valid UTF-8")))
}

/// Writes `value` through `out`, or fails with [`FsStatus::FsErrNull`] naming `what`.
///
/// # Safety
/// `out` is null or valid for writing one `T` (it need not be initialised).
pub(crate) unsafe fn write_out<T>(out: *mut T, value: T, what: &str) -> Result<(), CapiError> {
    if out.is_null() {
        return Err(CapiError::new(
            FsStatus::FsErrNull,
            format!("{what} is null"),
        ));
    }
    // SAFETY: `out` is non-null and, by the caller's guarantee, valid for a write of one `T`;
    // `write` does not read or drop the old contents.
    unsafe { out.write(value) };
    Ok(())
}

/// The message of the last failing C API call on the calling thread, as one line of UTF-8 (an
/// empty string if no call on this thread has failed). Successful calls do not clear it.
///
/// Ownership: the string belongs to the library; it stays valid until the next failing call on
/// the same thread. Copy it to keep it. Never returns null. Thread safety: per thread.
#[unsafe(no_mangle)]
pub extern "C" fn fs_last_error() -> *const c_char {
    LAST_ERROR
        .try_with(|slot| slot.try_borrow().map(|s| s.as_ptr()).ok())
        .ok()
        .flatten()
        .unwrap_or(c"".as_ptr())
}

/// A static name for a status code (`"FS_OK"`, `"FS_ERR_NULL"`, …; `"FS_UNKNOWN_STATUS"` for a
/// value that is none of them).
///
/// Ownership: a static string; never freed, never null. Thread safety: any thread.
#[unsafe(no_mangle)]
pub extern "C" fn fs_status_name(status: i32) -> *const c_char {
    let name: &'static CStr = match status {
        0 => c"FS_OK",
        1 => c"FS_NONE",
        2 => c"FS_STOPPED",
        -1 => c"FS_ERR_NULL",
        -2 => c"FS_ERR_INVALID_ARGUMENT",
        -3 => c"FS_ERR_IO",
        -4 => c"FS_ERR_CAMERA",
        -5 => c"FS_ERR_CONTROLLER",
        -6 => c"FS_ERR_PIPELINE",
        -7 => c"FS_ERR_STATE",
        -8 => c"FS_ERR_BUSY",
        -9 => c"FS_ERR_UNSUPPORTED",
        -10 => c"FS_ERR_PANIC",
        _ => c"FS_UNKNOWN_STATUS",
    };
    name.as_ptr()
}

/// The library's version (the fastslow crate version, e.g. `"0.1.0"`).
///
/// Ownership: a static string; never freed, never null. Thread safety: any thread.
#[unsafe(no_mangle)]
pub extern "C" fn fs_version() -> *const c_char {
    const VERSION: &CStr =
        match CStr::from_bytes_with_nul(concat!(env!("CARGO_PKG_VERSION"), "\0").as_bytes()) {
            Ok(v) => v,
            Err(_) => c"unknown",
        };
    VERSION.as_ptr()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn last() -> String {
        // SAFETY: fs_last_error never returns null and its string lives until the next failing
        // call on this thread.
        unsafe { CStr::from_ptr(fs_last_error()) }
            .to_string_lossy()
            .into_owned()
    }

    #[test]
    fn a_panic_becomes_a_status_and_a_message() {
        let status = guard(|| panic!("boom"));
        assert_eq!(status, FsStatus::FsErrPanic);
        assert!(last().contains("boom"), "{}", last());
    }

    #[test]
    fn errors_set_the_message_and_successes_keep_it() {
        assert_eq!(
            guard(|| Err(CapiError::invalid("bad\0thing"))),
            FsStatus::FsErrInvalidArgument
        );
        assert_eq!(last(), "bad thing");
        assert_eq!(guard(|| Ok(FsStatus::FsOk)), FsStatus::FsOk);
        assert_eq!(last(), "bad thing");
    }

    #[test]
    fn status_names_cover_every_code() {
        for s in [
            FsStatus::FsOk,
            FsStatus::FsNone,
            FsStatus::FsStopped,
            FsStatus::FsErrNull,
            FsStatus::FsErrInvalidArgument,
            FsStatus::FsErrIo,
            FsStatus::FsErrCamera,
            FsStatus::FsErrController,
            FsStatus::FsErrPipeline,
            FsStatus::FsErrState,
            FsStatus::FsErrBusy,
            FsStatus::FsErrUnsupported,
            FsStatus::FsErrPanic,
        ] {
            // SAFETY: fs_status_name returns a static NUL-terminated string.
            let name = unsafe { CStr::from_ptr(fs_status_name(s as i32)) };
            assert_ne!(name.to_bytes(), b"FS_UNKNOWN_STATUS", "{s:?}");
        }
        // SAFETY: as above.
        let unknown = unsafe { CStr::from_ptr(fs_status_name(42)) };
        assert_eq!(unknown.to_bytes(), b"FS_UNKNOWN_STATUS");
        // SAFETY: fs_version returns a static NUL-terminated string.
        let version = unsafe { CStr::from_ptr(fs_version()) };
        assert_eq!(version.to_str().unwrap(), env!("CARGO_PKG_VERSION"));
    }
}

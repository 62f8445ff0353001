//! Bias names, addresses and currents, for reading [`super::FsControlUpdate::bias_words`].

use std::ffi::{CString, c_char};
use std::sync::OnceLock;

use crate::davis346::bias::{BiasAddress, BiasSet, CurrentModel};

use super::error::{CapiError, FsStatus, arg_str, guard, write_out};

/// NUL-terminated copies of every bias name, indexed by address.
fn names() -> &'static [Option<CString>] {
    static NAMES: OnceLock<Vec<Option<CString>>> = OnceLock::new();
    NAMES.get_or_init(|| {
        (0..super::FS_BIAS_WORDS)
            .map(|a| {
                u8::try_from(a)
                    .ok()
                    .and_then(BiasAddress::from_addr)
                    .and_then(|b| CString::new(b.name()).ok())
            })
            .collect()
    })
}

/// Writes the parameter address of the bias called `name` (as libcaer and jAER spell it,
/// ignoring ASCII case: `"RefrBp"`, `"OnBn"`, `"OffBn"`, `"PrBp"`, …) to `*out_address`; the
/// address indexes `FsControlUpdate.bias_words`.
///
/// Returns `FS_OK`, `FS_ERR_NULL` or `FS_ERR_INVALID_ARGUMENT` (no DAVIS346 bias of that name).
/// Thread safety: any thread.
///
/// # Safety
/// `name` is null or a NUL-terminated string; `out_address` is null or valid for one write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_bias_address(name: *const c_char, out_address: *mut u32) -> FsStatus {
    guard(|| {
        // SAFETY: `name` is null or NUL-terminated by the caller's guarantee.
        let name = unsafe { arg_str(name, "bias name") }?;
        let bias = BiasAddress::from_name(name)
            .ok_or_else(|| CapiError::invalid(format!("no DAVIS346 bias is called {name:?}")))?;
        // SAFETY: `out_address` is null or valid for one write by the caller's guarantee.
        unsafe { write_out(out_address, u32::from(bias.addr()), "out_address") }?;
        Ok(FsStatus::FsOk)
    })
}

/// The name of the bias at parameter `address` (`"RefrBp"` for 16, …), or null when the DAVIS346
/// has no bias there.
///
/// Ownership: a static string owned by the library; never freed. Thread safety: any thread.
#[unsafe(no_mangle)]
pub extern "C" fn fs_bias_name(address: u32) -> *const c_char {
    let mut out = std::ptr::null();
    guard(|| {
        if let Some(Some(name)) = usize::try_from(address).ok().and_then(|a| names().get(a)) {
            out = name.as_ptr();
        }
        Ok(FsStatus::FsOk)
    });
    out
}

/// Writes the current in amperes that the bias word `word` programs at parameter `address`
/// (jAER's current model, the one of the paper's figures; 0 for a disabled bias) to
/// `*out_amperes`.
///
/// Returns `FS_OK`, `FS_ERR_NULL` or `FS_ERR_INVALID_ARGUMENT` (no bias at `address`, a voltage
/// or shifted-source bias, or a word that is not legal for that bias).
///
/// # Safety
/// `out_amperes` is null or valid for one write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_bias_current_amperes(
    address: u32,
    word: u16,
    out_amperes: *mut f64,
) -> FsStatus {
    guard(|| {
        if out_amperes.is_null() {
            return Err(CapiError::new(FsStatus::FsErrNull, "out_amperes is null"));
        }
        let bias = u8::try_from(address)
            .ok()
            .and_then(BiasAddress::from_addr)
            .ok_or_else(|| CapiError::invalid(format!("no DAVIS346 bias at address {address}")))?;
        let mut set = BiasSet::jaer_defaults();
        set.set_word(bias, word)
            .map_err(|e| CapiError::invalid(format!("{}: {e}", bias.name())))?;
        let amperes = set
            .current_amperes(bias, CurrentModel::Jaer)
            .ok_or_else(|| CapiError::invalid(format!("{} is not a current bias", bias.name())))?;
        // SAFETY: `out_amperes` is null or valid for one write by the caller's guarantee.
        unsafe { write_out(out_amperes, amperes, "out_amperes") }?;
        Ok(FsStatus::FsOk)
    })
}

//! [`FsDatabase`]: a reference database (map) made, loaded, saved and freed from C.

use std::ffi::c_char;
use std::path::Path;

use crate::vpr::SEED_DESCRIPTOR_LEN;
use crate::vpr::database::{Database, DatabaseError};

use super::error::{CapiError, FsStatus, arg_ref, arg_str, guard, write_out};

/// Opaque: a reference database of place descriptors (5,590 values each). Created by
/// [`fs_database_new`], [`fs_database_load`] or [`super::fs_pipeline_take_database`]; freed by
/// [`fs_database_free`].
pub struct FsDatabase {
    pub(crate) db: Database,
}

impl FsDatabase {
    pub(crate) fn into_raw(db: Database) -> *mut FsDatabase {
        Box::into_raw(Box::new(FsDatabase { db }))
    }
}

fn io_error(e: DatabaseError) -> CapiError {
    CapiError::new(FsStatus::FsErrIo, format!("database {e}"))
}

/// Writes a new, empty database (for the pipeline's 5,590-value descriptors) to `*out`.
///
/// Ownership: the caller owns `*out` and frees it with [`fs_database_free`]. Returns `FS_OK`
/// or `FS_ERR_NULL`. Thread safety: any thread.
///
/// # Safety
/// `out` is null or valid for writing one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_database_new(out: *mut *mut FsDatabase) -> FsStatus {
    guard(|| {
        if out.is_null() {
            return Err(CapiError::new(FsStatus::FsErrNull, "out is null"));
        }
        let db = FsDatabase::into_raw(Database::new(SEED_DESCRIPTOR_LEN));
        // SAFETY: `out` is non-null and valid for one write by the caller's guarantee.
        unsafe { write_out(out, db, "out") }?;
        Ok(FsStatus::FsOk)
    })
}

/// Loads a database file written by [`fs_database_save`] (or the Rust `Database::save`) and
/// writes its handle to `*out`; `*out` is left unchanged on error.
///
/// Ownership: the caller owns `*out` and frees it with [`fs_database_free`]. Returns `FS_OK`,
/// `FS_ERR_NULL`, `FS_ERR_INVALID_ARGUMENT` (path not UTF-8) or `FS_ERR_IO` (missing,
/// unreadable, malformed or truncated file; the message names the file and the problem).
///
/// # Safety
/// `path` is null or a NUL-terminated string; `out` is null or valid for writing one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_database_load(
    path: *const c_char,
    out: *mut *mut FsDatabase,
) -> FsStatus {
    guard(|| {
        // SAFETY: `path` is null or NUL-terminated by the caller's guarantee.
        let path = unsafe { arg_str(path, "path") }?;
        if out.is_null() {
            return Err(CapiError::new(FsStatus::FsErrNull, "out is null"));
        }
        let db = Database::load(Path::new(path)).map_err(io_error)?;
        // SAFETY: `out` is non-null and valid for one write by the caller's guarantee.
        unsafe { write_out(out, FsDatabase::into_raw(db), "out") }?;
        Ok(FsStatus::FsOk)
    })
}

/// Saves `database` to the file `path` (created or replaced).
///
/// Returns `FS_OK`, `FS_ERR_NULL`, `FS_ERR_INVALID_ARGUMENT` (path not UTF-8) or `FS_ERR_IO`.
///
/// # Safety
/// `database` is null or a live handle; `path` is null or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_database_save(
    database: *const FsDatabase,
    path: *const c_char,
) -> FsStatus {
    guard(|| {
        // SAFETY: `database` is null or a live handle by the caller's guarantee.
        let database = unsafe { arg_ref(database, "database") }?;
        // SAFETY: `path` is null or NUL-terminated by the caller's guarantee.
        let path = unsafe { arg_str(path, "path") }?;
        database.db.save(Path::new(path)).map_err(io_error)?;
        Ok(FsStatus::FsOk)
    })
}

/// Writes the number of references in `database` to `*out_len`.
///
/// Returns `FS_OK` or `FS_ERR_NULL`.
///
/// # Safety
/// `database` is null or a live handle; `out_len` is null or valid for one write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_database_len(
    database: *const FsDatabase,
    out_len: *mut u64,
) -> FsStatus {
    guard(|| {
        // SAFETY: `database` is null or a live handle by the caller's guarantee.
        let database = unsafe { arg_ref(database, "database") }?;
        // SAFETY: `out_len` is null or valid for one write by the caller's guarantee.
        unsafe { write_out(out_len, database.db.len() as u64, "out_len") }?;
        Ok(FsStatus::FsOk)
    })
}

/// Writes the descriptor length of `database` (values per reference; 5,590 for the pipeline's
/// descriptors) to `*out_dim`.
///
/// Returns `FS_OK` or `FS_ERR_NULL`.
///
/// # Safety
/// `database` is null or a live handle; `out_dim` is null or valid for one write.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_database_dim(
    database: *const FsDatabase,
    out_dim: *mut u64,
) -> FsStatus {
    guard(|| {
        // SAFETY: `database` is null or a live handle by the caller's guarantee.
        let database = unsafe { arg_ref(database, "database") }?;
        // SAFETY: `out_dim` is null or valid for one write by the caller's guarantee.
        unsafe { write_out(out_dim, database.db.dim() as u64, "out_dim") }?;
        Ok(FsStatus::FsOk)
    })
}

/// Frees a database. Null is ignored.
///
/// # Safety
/// `database` is null or a handle from this library not yet freed; it must not be used after.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_database_free(database: *mut FsDatabase) {
    guard(|| {
        if !database.is_null() {
            // SAFETY: a non-null handle came from Box::into_raw (FsDatabase::into_raw) and is
            // freed once, by the caller's guarantee.
            drop(unsafe { Box::from_raw(database) });
        }
        Ok(FsStatus::FsOk)
    });
}

//! [`FsConfig`]: what a pipeline will run on, with which controller, matcher settings and map.

use std::ffi::c_char;
use std::path::PathBuf;

use crate::control::ControllerKind;
use crate::davis346::emulated::Pacing;
use crate::davis346::usb::CameraFilter;
use crate::runtime::{MAX_TOP_K, MatcherMode, MatcherSettings};
use crate::vpr::SEED_DESCRIPTOR_LEN;
use crate::vpr::database::Database;

use super::database::FsDatabase;
use super::error::{CapiError, FsStatus, arg_mut, arg_ref, arg_str, guard, write_out};

/// Pacing of an emulated camera: camera time follows the host clock (a slow consumer makes
/// the device drop events, as a real camera would).
pub const FS_PACING_REAL_TIME: u32 = 0;
/// Pacing of an emulated camera: camera time advances as fast as the pipeline takes events,
/// nothing is dropped (tests, map building from a file, a simulator slower than real time).
pub const FS_PACING_AS_FAST_AS_POSSIBLE: u32 = 1;
/// Matcher mode: store each frame's descriptor as a new reference (a mapping traversal).
pub const FS_MODE_BUILD: u32 = 0;
/// Matcher mode: match each frame against the references.
pub const FS_MODE_QUERY: u32 = 1;
/// Simulated light level: aperture open (a mid-grey wall gives 125 fA).
pub const FS_SIM_BRIGHTNESS_HIGH: u32 = 0;
/// Simulated light level: three stops less light than high.
pub const FS_SIM_BRIGHTNESS_MEDIUM: u32 = 1;
/// Simulated light level: seven stops less light than high (the paper's dark condition).
pub const FS_SIM_BRIGHTNESS_LOW: u32 = 2;

/// Settings of the built-in DAVIS346 simulator driving down a procedural corridor (fill with
/// [`fs_sim_options_default`], then change fields).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FsSimOptions {
    /// Seed of the corridor's appearance; equal seeds give the same places (default 1).
    pub world_seed: u64,
    /// Seed of this traversal's nuisance (speed profile, lateral offset, flicker, noise);
    /// another value is another drive through the same corridor (default 1).
    pub noise_seed: u64,
    /// Light level: `FS_SIM_BRIGHTNESS_HIGH`, `_MEDIUM` or `_LOW` (default high).
    pub brightness: u32,
    /// Route length, metres (default 100; the robot stays at the end once there).
    pub route_length_m: f64,
    /// Nominal speed, m/s, in (0, 20] (default 1).
    pub speed_mps: f64,
}

/// Matcher settings (fill with [`fs_matcher_options_default`], then change fields).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FsMatcherOptions {
    /// Starting mode: `FS_MODE_BUILD` or `FS_MODE_QUERY` (default query).
    pub mode: u32,
    /// Matches reported per query frame, 1..=`FS_MAX_TOP_K` (default 5).
    pub top_k: u32,
    /// References that build mode has room for (reserved at start; frames past it are counted
    /// as rejected). Default 10,000 (11 minutes of 66 ms frames).
    pub max_references: u64,
    /// Nonzero: query a u8-quantised copy of the references (4× less memory traffic; distances
    /// within rounding of the exact ones). Default 0 (exact f32 distances).
    pub quantized: u8,
}

#[derive(Debug, Clone)]
pub(crate) enum SourceDesc {
    Camera(CameraFilter),
    Synthetic { rate_hz: u64, pacing: Pacing },
    Simulator(FsSimOptions, Pacing),
    File(PathBuf, Pacing),
}

/// Opaque: how to build a pipeline. Created by [`fs_config_new`], freed by [`fs_config_free`];
/// a config can start any number of pipelines (each gets its own copy of everything in it).
pub struct FsConfig {
    pub(crate) source: Option<SourceDesc>,
    pub(crate) controller: ControllerKind,
    pub(crate) database: Option<Database>,
    pub(crate) matcher: MatcherSettings,
    pub(crate) unpinned: bool,
}

fn pacing(value: u32) -> Result<Pacing, CapiError> {
    match value {
        FS_PACING_REAL_TIME => Ok(Pacing::RealTime),
        FS_PACING_AS_FAST_AS_POSSIBLE => Ok(Pacing::AsFastAsPossible),
        other => Err(CapiError::invalid(format!(
            "pacing {other} is neither FS_PACING_REAL_TIME (0) nor FS_PACING_AS_FAST_AS_POSSIBLE (1)"
        ))),
    }
}

pub(crate) fn mode(value: u32) -> Result<MatcherMode, CapiError> {
    match value {
        FS_MODE_BUILD => Ok(MatcherMode::Build),
        FS_MODE_QUERY => Ok(MatcherMode::Query),
        other => Err(CapiError::invalid(format!(
            "matcher mode {other} is neither FS_MODE_BUILD (0) nor FS_MODE_QUERY (1)"
        ))),
    }
}

pub(crate) fn controller_kind(name: &str) -> Result<ControllerKind, CapiError> {
    let kind: ControllerKind = name
        .parse()
        .map_err(|e| CapiError::new(FsStatus::FsErrController, format!("{e}")))?;
    kind.build(None).map_err(|e| {
        CapiError::new(FsStatus::FsErrController, format!("controller {name}: {e}"))
    })?;
    Ok(kind)
}

/// A new configuration: no event source yet, the paper's fast-and-slow controller, the default
/// matcher settings (query mode, top 5), an empty reference database, pinned real-time threads
/// (ingest and controller on core 0, matcher on core 1, `SCHED_FIFO` where permitted).
///
/// Ownership: the caller owns the handle and frees it with [`fs_config_free`]. Returns null
/// only if the library failed internally (see [`fs_last_error`]). Thread safety: any thread.
#[unsafe(no_mangle)]
pub extern "C" fn fs_config_new() -> *mut FsConfig {
    let mut out = std::ptr::null_mut();
    guard(|| {
        out = Box::into_raw(Box::new(FsConfig {
            source: None,
            controller: ControllerKind::FastSlow,
            database: None,
            matcher: MatcherSettings::default(),
            unpinned: false,
        }));
        Ok(FsStatus::FsOk)
    });
    out
}

/// Frees a configuration (pipelines started from it are not affected). Null is ignored.
///
/// # Safety
/// `config` is null or a handle from [`fs_config_new`] not yet freed; it must not be used after.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_config_free(config: *mut FsConfig) {
    guard(|| {
        if !config.is_null() {
            // SAFETY: a non-null `config` came from Box::into_raw in fs_config_new and is freed
            // once, by the caller's guarantee.
            drop(unsafe { Box::from_raw(config) });
        }
        Ok(FsStatus::FsOk)
    });
}

/// Source: the first DAVIS346 on USB whose serial number starts with `serial` (compared on up to
/// 8 characters), or the first DAVIS346 found when `serial` is null or empty. The camera is
/// opened by [`fs_pipeline_start`].
///
/// Returns `FS_OK`, `FS_ERR_NULL` (config) or `FS_ERR_INVALID_ARGUMENT` (serial not UTF-8).
///
/// # Safety
/// `config` is null or a live handle; `serial` is null or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_config_source_camera(
    config: *mut FsConfig,
    serial: *const c_char,
) -> FsStatus {
    guard(|| {
        // SAFETY: by the caller's guarantee `config` is null or a live, unaliased handle.
        let config = unsafe { arg_mut(config, "config") }?;
        let serial = if serial.is_null() {
            None
        } else {
            // SAFETY: non-null `serial` is NUL-terminated by the caller's guarantee.
            let s = unsafe { arg_str(serial, "serial") }?;
            (!s.is_empty()).then(|| s.to_owned())
        };
        config.source = Some(SourceDesc::Camera(CameraFilter {
            serial,
            ..CameraFilter::default()
        }));
        Ok(FsStatus::FsOk)
    })
}

/// Source: the emulated DAVIS346 fed by a synthetic pattern (a bar of events sweeping the
/// sensor) at `rate_hz` events/s of camera time (1..=the emulator's cap; 0 means 1,000,000),
/// with `pacing` `FS_PACING_REAL_TIME` or `FS_PACING_AS_FAST_AS_POSSIBLE`. Needs no hardware.
///
/// Returns `FS_OK`, `FS_ERR_NULL` or `FS_ERR_INVALID_ARGUMENT` (pacing).
///
/// # Safety
/// `config` is null or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_config_source_synthetic(
    config: *mut FsConfig,
    rate_hz: u64,
    pacing_mode: u32,
) -> FsStatus {
    guard(|| {
        // SAFETY: by the caller's guarantee `config` is null or a live, unaliased handle.
        let config = unsafe { arg_mut(config, "config") }?;
        let pacing = pacing(pacing_mode)?;
        let rate_hz = if rate_hz == 0 { 1_000_000 } else { rate_hz };
        config.source = Some(SourceDesc::Synthetic { rate_hz, pacing });
        Ok(FsStatus::FsOk)
    })
}

/// Writes the simulator's defaults into `*out` (world 1, traversal 1, high brightness, 100 m
/// at 1 m/s).
///
/// Returns `FS_OK` or `FS_ERR_NULL`.
///
/// # Safety
/// `out` is null or valid for writing one `FsSimOptions`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_sim_options_default(out: *mut FsSimOptions) -> FsStatus {
    guard(|| {
        let defaults = FsSimOptions {
            world_seed: 1,
            noise_seed: 1,
            brightness: FS_SIM_BRIGHTNESS_HIGH,
            route_length_m: 100.0,
            speed_mps: 1.0,
        };
        // SAFETY: by the caller's guarantee `out` is null or valid for one write.
        unsafe { write_out(out, defaults, "out") }?;
        Ok(FsStatus::FsOk)
    })
}

/// Source: the emulated DAVIS346 fed by the bias-aware simulator with `options` (null: the
/// defaults of [`fs_sim_options_default`]), paced by `pacing`. The simulator is checked (and
/// its corridor built) by [`fs_pipeline_start`]. The simulator runs at about one to two times
/// real time per core, so `FS_PACING_AS_FAST_AS_POSSIBLE` is the usual choice.
///
/// Returns `FS_OK`, `FS_ERR_NULL`, `FS_ERR_INVALID_ARGUMENT` (pacing, brightness) or
/// `FS_ERR_UNSUPPORTED` (library built without the `sim` feature).
///
/// # Safety
/// `config` is null or a live handle; `options` is null or points to a readable
/// `FsSimOptions`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_config_source_simulator(
    config: *mut FsConfig,
    options: *const FsSimOptions,
    pacing_mode: u32,
) -> FsStatus {
    guard(|| {
        // SAFETY: by the caller's guarantee `config` is null or a live, unaliased handle.
        let config = unsafe { arg_mut(config, "config") }?;
        let pacing = pacing(pacing_mode)?;
        let options = if options.is_null() {
            let mut d = std::mem::MaybeUninit::<FsSimOptions>::uninit();
            // SAFETY: `d` is valid for one write.
            unsafe { fs_sim_options_default(d.as_mut_ptr()) };
            // SAFETY: fs_sim_options_default wrote every field.
            unsafe { d.assume_init() }
        } else {
            // SAFETY: non-null `options` is readable by the caller's guarantee.
            *unsafe { arg_ref(options, "options") }?
        };
        if options.brightness > FS_SIM_BRIGHTNESS_LOW {
            return Err(CapiError::invalid(format!(
                "simulator brightness {} is not FS_SIM_BRIGHTNESS_HIGH (0), _MEDIUM (1) or _LOW (2)",
                options.brightness
            )));
        }
        if !cfg!(feature = "sim") {
            return Err(CapiError::new(
                FsStatus::FsErrUnsupported,
                "this library was built without the simulator (the `sim` feature)",
            ));
        }
        config.source = Some(SourceDesc::Simulator(options, pacing));
        Ok(FsStatus::FsOk)
    })
}

/// Source: an event file (jAER AEDAT 2.0, DV AEDAT 4.0 or a fastslow recording from `fastslow
/// record`, detected by signature; anything else is refused) streamed once through the emulated
/// camera with `pacing`. When it has all been played the pipeline stops (polls then return
/// `FS_STOPPED`). The file must exist now; its format is checked by [`fs_pipeline_start`].
///
/// Returns `FS_OK`, `FS_ERR_NULL`, `FS_ERR_INVALID_ARGUMENT` (pacing, path not UTF-8) or
/// `FS_ERR_IO` (no such file).
///
/// # Safety
/// `config` is null or a live handle; `path` is null or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_config_source_file(
    config: *mut FsConfig,
    path: *const c_char,
    pacing_mode: u32,
) -> FsStatus {
    guard(|| {
        // SAFETY: by the caller's guarantee `config` is null or a live, unaliased handle.
        let config = unsafe { arg_mut(config, "config") }?;
        // SAFETY: `path` is null or NUL-terminated by the caller's guarantee.
        let path = PathBuf::from(unsafe { arg_str(path, "path") }?);
        let pacing = pacing(pacing_mode)?;
        if let Err(e) = std::fs::metadata(&path) {
            return Err(CapiError::new(
                FsStatus::FsErrIo,
                format!("replay file {}: {e}", path.display()),
            ));
        }
        config.source = Some(SourceDesc::File(path, pacing));
        Ok(FsStatus::FsOk)
    })
}

/// The bias controller by preset name, as the command line's `--controller`: `fast-slow` (the
/// paper's, the default), `fast-slow-code`, `fast-slow-robust`, `fast`, `slow`, `constant`,
/// `default` (jAER's biases, no control), `rfpr`, `pxbw`, `pxth`, their `-paper-band`
/// variants, or `nN` (the paper's controller with N consecutive windows).
///
/// Returns `FS_OK`, `FS_ERR_NULL`, `FS_ERR_INVALID_ARGUMENT` (not UTF-8) or
/// `FS_ERR_CONTROLLER` (unknown name); the config is unchanged on error.
///
/// # Safety
/// `config` is null or a live handle; `name` is null or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_config_set_controller(
    config: *mut FsConfig,
    name: *const c_char,
) -> FsStatus {
    guard(|| {
        // SAFETY: by the caller's guarantee `config` is null or a live, unaliased handle.
        let config = unsafe { arg_mut(config, "config") }?;
        // SAFETY: `name` is null or NUL-terminated by the caller's guarantee.
        let name = unsafe { arg_str(name, "controller name") }?;
        config.controller = controller_kind(name)?;
        Ok(FsStatus::FsOk)
    })
}

/// Writes the default matcher settings into `*out` (query mode, top 5, room for 10,000
/// references, exact f32 distances).
///
/// Returns `FS_OK` or `FS_ERR_NULL`.
///
/// # Safety
/// `out` is null or valid for writing one `FsMatcherOptions`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_matcher_options_default(out: *mut FsMatcherOptions) -> FsStatus {
    guard(|| {
        let d = MatcherSettings::default();
        let options = FsMatcherOptions {
            mode: FS_MODE_QUERY,
            top_k: d.top_k as u32,
            max_references: d.max_references as u64,
            quantized: u8::from(d.quantized),
        };
        // SAFETY: by the caller's guarantee `out` is null or valid for one write.
        unsafe { write_out(out, options, "out") }?;
        Ok(FsStatus::FsOk)
    })
}

/// Sets the matcher's mode, top-k, reference room and quantisation from `*options`.
///
/// Returns `FS_OK`, `FS_ERR_NULL` or `FS_ERR_INVALID_ARGUMENT` (mode, top_k outside
/// 1..=`FS_MAX_TOP_K`, max_references 0 or above 10,000,000); the config is unchanged on error.
///
/// # Safety
/// `config` is null or a live handle; `options` is null or points to a readable
/// `FsMatcherOptions`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_config_set_matcher(
    config: *mut FsConfig,
    options: *const FsMatcherOptions,
) -> FsStatus {
    guard(|| {
        // SAFETY: by the caller's guarantee `config` is null or a live, unaliased handle.
        let config = unsafe { arg_mut(config, "config") }?;
        // SAFETY: `options` is null or readable by the caller's guarantee.
        let options = *unsafe { arg_ref(options, "options") }?;
        let mode = mode(options.mode)?;
        if !(1..=MAX_TOP_K as u32).contains(&options.top_k) {
            return Err(CapiError::invalid(format!(
                "top_k {} is outside 1..={MAX_TOP_K}",
                options.top_k
            )));
        }
        if !(1..=10_000_000).contains(&options.max_references) {
            return Err(CapiError::invalid(format!(
                "max_references {} is outside 1..=10000000",
                options.max_references
            )));
        }
        config.matcher = MatcherSettings {
            mode,
            top_k: options.top_k as usize,
            max_references: options.max_references as usize,
            quantized: options.quantized != 0,
            ..config.matcher
        };
        Ok(FsStatus::FsOk)
    })
}

/// The reference database (map) to match against: the config keeps its own copy, so the caller
/// still owns `database` and may free it at once.
///
/// Returns `FS_OK`, `FS_ERR_NULL` or `FS_ERR_INVALID_ARGUMENT` (descriptors of another length
/// than the matcher's 5,590 values).
///
/// # Safety
/// `config` is null or a live handle; `database` is null or a live database handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_config_set_database(
    config: *mut FsConfig,
    database: *const FsDatabase,
) -> FsStatus {
    guard(|| {
        // SAFETY: by the caller's guarantee `config` is null or a live, unaliased handle.
        let config = unsafe { arg_mut(config, "config") }?;
        // SAFETY: `database` is null or a live handle by the caller's guarantee.
        let database = unsafe { arg_ref(database, "database") }?;
        if database.db.dim() != SEED_DESCRIPTOR_LEN {
            return Err(CapiError::invalid(format!(
                "database holds {}-value descriptors, the matcher makes {SEED_DESCRIPTOR_LEN}",
                database.db.dim()
            )));
        }
        config.database = Some(database.db.clone());
        Ok(FsStatus::FsOk)
    })
}

/// Thread placement: nonzero `unpinned` runs the three pipeline threads unpinned at normal
/// priority (shared machines, CI); zero (the default) pins them with `SCHED_FIFO` where
/// permitted, falling back to normal priority with a warning on standard error.
///
/// Returns `FS_OK` or `FS_ERR_NULL`.
///
/// # Safety
/// `config` is null or a live handle.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_config_set_unpinned(config: *mut FsConfig, unpinned: bool) -> FsStatus {
    guard(|| {
        // SAFETY: by the caller's guarantee `config` is null or a live, unaliased handle.
        let config = unsafe { arg_mut(config, "config") }?;
        config.unpinned = unpinned;
        Ok(FsStatus::FsOk)
    })
}

//! The C API: the [`crate::Pipeline`] behind opaque handles, for C and C++ control processes.
//!
//! Every function is `extern "C"` and returns an [`FsStatus`] (or a pointer documented as
//! such); a failing call also leaves a one-line message for [`fs_last_error`] on the calling
//! thread. No Rust panic crosses the boundary: one is caught and returned as
//! [`FsStatus::FsErrPanic`]. Every pointer argument is checked for null.
//!
//! The handles, all created by this library and freed by it:
//!
//! - [`FsConfig`] ([`fs_config_new`] … [`fs_config_free`]): the event source (a DAVIS346 on USB
//!   chosen by serial, the emulated camera fed by the simulator or a synthetic pattern, or an
//!   event file replayed), the controller, the matcher settings and the reference database;
//! - [`FsPipeline`] ([`fs_pipeline_start`] … [`fs_pipeline_free`]): the running pipeline,
//!   polled for [`FsMatchResult`]s and [`FsControlUpdate`]s into caller-owned structs, read for
//!   [`FsStats`], steered (controller swap, build/query mode), stopped;
//! - [`FsDatabase`] ([`fs_database_new`], [`fs_database_load`], [`fs_pipeline_take_database`]
//!   … [`fs_database_free`]): a reference database (a map), saved and loaded as files.
//!
//! Thread safety: functions on different handles may run on different threads at once; calls
//! on one handle must not overlap (a handle may move between threads). The polling calls do not
//! allocate, lock or make system calls beyond reading the clock (the waits sleep).
//!
//! The C header `include/fastslow.h` is generated from this module by cbindgen
//! (`capi/tests/header.rs` checks that the committed one is current).

mod bias;
mod config;
mod database;
mod error;
mod pipeline;

pub use bias::{fs_bias_address, fs_bias_current_amperes, fs_bias_name};
pub use config::{
    FS_MODE_BUILD, FS_MODE_QUERY, FS_PACING_AS_FAST_AS_POSSIBLE, FS_PACING_REAL_TIME,
    FS_SIM_BRIGHTNESS_HIGH, FS_SIM_BRIGHTNESS_LOW, FS_SIM_BRIGHTNESS_MEDIUM, FsConfig,
    FsMatcherOptions, FsSimOptions, fs_config_free, fs_config_new, fs_config_set_controller,
    fs_config_set_database, fs_config_set_matcher, fs_config_set_unpinned, fs_config_source_camera,
    fs_config_source_file, fs_config_source_simulator, fs_config_source_synthetic,
    fs_matcher_options_default, fs_sim_options_default,
};
pub use database::{
    FsDatabase, fs_database_dim, fs_database_free, fs_database_len, fs_database_load,
    fs_database_new, fs_database_save,
};
pub use error::{FsStatus, fs_last_error, fs_status_name, fs_version};
pub use pipeline::{
    FS_BIAS_WORDS, FS_CLOSED_BY_CAMERA, FS_CLOSED_BY_DEADLINE, FS_CLOSED_BY_FLUSH,
    FS_CLOSED_BY_GAP, FS_MAX_TIMEOUT_US, FS_MAX_TOP_K, FsCandidate, FsControlUpdate, FsMatchResult,
    FsPipeline, FsStats, fs_pipeline_free, fs_pipeline_poll_control, fs_pipeline_poll_match,
    fs_pipeline_set_mode, fs_pipeline_start, fs_pipeline_state, fs_pipeline_stats,
    fs_pipeline_stop, fs_pipeline_swap_controller, fs_pipeline_take_database,
    fs_pipeline_wait_control, fs_pipeline_wait_match,
};

//! [`FsPipeline`]: start, poll, wait, read, steer, stop and free the running pipeline.

use std::ffi::c_char;
use std::time::Duration;

use crate::control::WindowClose;
use crate::davis346::emulated::{EmulatorConfig, SyntheticConfig, SyntheticSource};
use crate::runtime::{
    ControlUpdate, MAX_TOP_K, MatchResult, MatcherOutput, Pipeline, PipelineStats, Placements,
};

use super::config::{FsConfig, SourceDesc, controller_kind, mode};
use super::database::FsDatabase;
use super::error::{CapiError, FsStatus, arg_mut, arg_ref, arg_str, guard, write_out};

/// Most candidates one [`FsMatchResult`] carries.
pub const FS_MAX_TOP_K: usize = 8;
/// Entries of [`FsControlUpdate::bias_words`]: one per DAVIS346 bias parameter address
/// (0..=36; addresses without a bias hold 0).
pub const FS_BIAS_WORDS: usize = 37;
/// [`FsControlUpdate::closed_by`]: an event at or after the window's end arrived (span = 300 ms).
pub const FS_CLOSED_BY_CAMERA: u32 = 0;
/// [`FsControlUpdate::closed_by`]: an empty stretch of whole windows (count 0).
pub const FS_CLOSED_BY_GAP: u32 = 1;
/// [`FsControlUpdate::closed_by`]: the host-clock deadline passed with no closing event.
pub const FS_CLOSED_BY_DEADLINE: u32 = 2;
/// [`FsControlUpdate::closed_by`]: closed on request (span = camera time seen so far).
pub const FS_CLOSED_BY_FLUSH: u32 = 3;

const _: () = assert!(FS_MAX_TOP_K == MAX_TOP_K);

/// One reference a query frame matched.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FsCandidate {
    /// Index of the reference in the database (0-based, in the order references were added).
    pub reference: u64,
    /// Mean absolute difference between the descriptors (smaller is closer).
    pub distance: f32,
}

/// What the matcher made of one 66 ms event frame. Written by the poll and wait calls into a
/// struct the caller owns.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FsMatchResult {
    /// Camera time of the frame's start, µs.
    pub frame_start_us: u64,
    /// Events counted into the frame.
    pub frame_events: u64,
    /// Host time from the frame's close to this result's hand-over to the caller, µs.
    pub age_us: u64,
    /// Build mode: the index the frame's descriptor was stored at; query mode: -1.
    pub stored_as: i64,
    /// Valid entries of `top` (0 in build mode and against an empty database).
    pub len: u32,
    /// True when the frame overlapped a loss before the matcher (camera FIFO, host ring,
    /// decoder resync or matcher queue): matched from part of its events. A caller that wants
    /// only complete frames skips these results.
    pub incomplete: bool,
    /// The closest references, closest first (`top[0..len]`).
    pub top: [FsCandidate; FS_MAX_TOP_K],
}

/// The controller's state after one 300 ms rate window. Written by the poll and wait calls into
/// a struct the caller owns.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FsControlUpdate {
    /// Windows closed before this one (0 for the first).
    pub window_index: u64,
    /// Camera time of the window's start, µs.
    pub window_start_us: u64,
    /// Time the rate is divided by, µs (300,000 for a window closed by the camera).
    pub window_span_us: u64,
    /// DVS events counted in the window.
    pub window_events: u64,
    /// Events known to have been dropped before counting during the window.
    pub window_dropped: u64,
    /// Event rate of the window, events/s.
    pub rate_hz: f64,
    /// Noise events/s in the window when the controller runs a noise estimate, NaN otherwise.
    pub noise_rate_hz: f64,
    /// How the window closed: `FS_CLOSED_BY_CAMERA`, `_GAP`, `_DEADLINE` or `_FLUSH`.
    pub closed_by: u32,
    /// Bias writes the controller issued for this window.
    pub writes: u32,
    /// The bias words on the device once this window's writes land, indexed by parameter
    /// address (see `fs_bias_address`, `fs_bias_current_amperes`).
    pub bias_words: [u16; FS_BIAS_WORDS],
}

/// The pipeline's counters (a snapshot; every drop, per stage).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FsStats {
    /// Bulk transfers received.
    pub transfers: u64,
    /// Events decoded.
    pub events: u64,
    /// Events the controller stage missed because its queue was full (windows undercounted).
    pub controller_dropped_events: u64,
    /// Events the matcher stage missed because its queue was full.
    pub matcher_dropped_events: u64,
    /// Rate windows closed.
    pub windows: u64,
    /// Windows closed with dropped events (rate undercounted).
    pub undercounted_windows: u64,
    /// Bias-write requests the controller stage sent to the camera (one per window with a
    /// change, plus a controller's start-up writes).
    pub bias_commands: u64,
    /// Bias-write decisions never sent. Always 0: the controller stage writes to the camera
    /// itself and a failed write stops the pipeline instead (kept so that every stage boundary
    /// has a loss counter).
    pub bias_commands_dropped: u64,
    /// Bias writes the device acknowledged.
    pub bias_writes_acked: u64,
    /// Frames closed.
    pub frames: u64,
    /// Frames rejected by the occupancy rule (too empty or too full to describe) or past the
    /// room for references.
    pub frames_rejected: u64,
    /// Query frames matched against the reference database.
    pub matches: u64,
    /// Descriptors stored as references (build mode).
    pub references_stored: u64,
    /// Match results lost because the caller did not drain its queue (1,024 entries).
    pub match_results_dropped: u64,
    /// Controller updates lost because the caller did not drain its queue (1,024 entries).
    pub control_updates_dropped: u64,
    /// Event rate of the last closed window, events/s.
    pub last_rate_hz: f64,
    /// Camera time of the latest decoded data, µs.
    pub device_time_us: u64,
    /// Bulk transfers the host's USB ring could not take (no free buffer): raw bytes lost before
    /// decoding.
    pub host_dropped_transfers: u64,
    /// Bytes of those transfers.
    pub host_dropped_bytes: u64,
    /// DVS events the camera dropped itself on full FIFOs, as of the latest read of its counters.
    pub device_dropped_events: u64,
    /// External-input events the camera dropped, as of the latest read.
    pub device_extinput_dropped: u64,
    /// Reads of the camera's drop counters made.
    pub device_stats_reads: u64,
    /// Reads of the camera's drop counters that failed (the next read catches up).
    pub device_stats_failures: u64,
    /// Events the decoder dropped (out-of-range X words, words discarded while resynchronising).
    pub decoder_dropped_events: u64,
    /// Resynchronisations of the decoder's time base after a host-side loss.
    pub decoder_resyncs: u64,
    /// Of those, the ones whose timestamp-wrap count was a guess.
    pub decoder_uncertain_resyncs: u64,
    /// Frames that overlapped a loss before the matcher: matched anyway and flagged
    /// (`FsMatchResult::incomplete`).
    pub incomplete_frames: u64,
    /// APS frames decoded (only with APS on).
    pub aps_frames: u64,
    /// IMU samples decoded (only with the IMU on).
    pub imu_samples: u64,
}

impl From<PipelineStats> for FsStats {
    fn from(s: PipelineStats) -> Self {
        // Destructured so that a counter added to PipelineStats fails to compile here.
        let PipelineStats {
            transfers,
            events,
            controller_dropped_events,
            matcher_dropped_events,
            windows,
            undercounted_windows,
            bias_commands,
            bias_commands_dropped,
            bias_writes_acked,
            frames,
            frames_rejected,
            matches,
            references_stored,
            match_results_dropped,
            control_updates_dropped,
            last_rate_hz,
            device_time_us,
            host_dropped_transfers,
            host_dropped_bytes,
            device_dropped_events,
            device_extinput_dropped,
            device_stats_reads,
            device_stats_failures,
            decoder_dropped_events,
            decoder_resyncs,
            decoder_uncertain_resyncs,
            incomplete_frames,
            aps_frames,
            imu_samples,
        } = s;
        Self {
            transfers,
            events,
            controller_dropped_events,
            matcher_dropped_events,
            windows,
            undercounted_windows,
            bias_commands,
            bias_commands_dropped,
            bias_writes_acked,
            frames,
            frames_rejected,
            matches,
            references_stored,
            match_results_dropped,
            control_updates_dropped,
            last_rate_hz,
            device_time_us,
            host_dropped_transfers,
            host_dropped_bytes,
            device_dropped_events,
            device_extinput_dropped,
            device_stats_reads,
            device_stats_failures,
            decoder_dropped_events,
            decoder_resyncs,
            decoder_uncertain_resyncs,
            incomplete_frames,
            aps_frames,
            imu_samples,
        }
    }
}

impl From<&MatchResult> for FsMatchResult {
    fn from(m: &MatchResult) -> Self {
        let mut top = [FsCandidate::default(); FS_MAX_TOP_K];
        let found = m.matches();
        for (slot, c) in top.iter_mut().zip(found) {
            *slot = FsCandidate {
                reference: c.reference as u64,
                distance: c.distance,
            };
        }
        Self {
            frame_start_us: m.frame_start_us,
            frame_events: m.frame_events,
            age_us: u64::try_from(m.closed_at.elapsed().as_micros()).unwrap_or(u64::MAX),
            stored_as: m.stored_as.map_or(-1, |i| i as i64),
            len: found.len() as u32,
            incomplete: m.incomplete,
            top,
        }
    }
}

impl From<&ControlUpdate> for FsControlUpdate {
    fn from(u: &ControlUpdate) -> Self {
        let mut bias_words = [0u16; FS_BIAS_WORDS];
        for (bias, word) in u.biases.iter() {
            if let Some(slot) = bias_words.get_mut(usize::from(bias.addr())) {
                *slot = word;
            }
        }
        let w = &u.window;
        Self {
            window_index: w.index,
            window_start_us: w.start_us,
            window_span_us: w.span_us,
            window_events: w.count,
            window_dropped: w.dropped,
            rate_hz: w.rate_hz,
            noise_rate_hz: w.noise_rate_hz.unwrap_or(f64::NAN),
            closed_by: match w.closed_by {
                WindowClose::Camera => FS_CLOSED_BY_CAMERA,
                WindowClose::Gap => FS_CLOSED_BY_GAP,
                WindowClose::Deadline => FS_CLOSED_BY_DEADLINE,
                WindowClose::Flush => FS_CLOSED_BY_FLUSH,
            },
            writes: u32::try_from(u.writes).unwrap_or(u32::MAX),
            bias_words,
        }
    }
}

/// Opaque: a running (or stopped) pipeline. Created by [`fs_pipeline_start`], freed by
/// [`fs_pipeline_free`].
pub struct FsPipeline {
    running: Option<Pipeline>,
    final_stats: PipelineStats,
    output: Option<MatcherOutput>,
}

impl FsPipeline {
    fn running(&mut self) -> Result<&mut Pipeline, CapiError> {
        self.running
            .as_mut()
            .ok_or_else(|| CapiError::state("the pipeline has been stopped"))
    }
}

fn builder_for(config: &FsConfig) -> Result<crate::PipelineBuilder, CapiError> {
    let mut b = Pipeline::builder()
        .controller(config.controller)
        .matcher(config.matcher);
    if let Some(db) = &config.database {
        b = b.reference_database(db.clone());
    }
    if config.unpinned {
        b = b.placements(Placements::unpinned());
    }
    let source = config.source.as_ref().ok_or_else(|| {
        CapiError::state(
            "no event source: call fs_config_source_camera, _synthetic, _simulator or _file",
        )
    })?;
    Ok(match source {
        SourceDesc::Camera(filter) => b.camera(filter.clone()),
        SourceDesc::Synthetic { rate_hz, pacing } => {
            let camera = SyntheticSource::new(SyntheticConfig {
                rate_hz: *rate_hz,
                ..SyntheticConfig::default()
            });
            let emulator = EmulatorConfig {
                pacing: *pacing,
                ..EmulatorConfig::default()
            };
            b.emulated(emulator, Box::new(camera))
        }
        SourceDesc::Simulator(options, pacing) => {
            let emulator = EmulatorConfig {
                pacing: *pacing,
                ..EmulatorConfig::default()
            };
            b.emulated(emulator, simulator(options)?)
        }
        SourceDesc::File(path, pacing) => b.replay_file_paced(path, *pacing),
    })
}

#[cfg(feature = "sim")]
fn simulator(
    o: &super::config::FsSimOptions,
) -> Result<Box<dyn crate::source::EventSource>, CapiError> {
    use crate::sim::{Brightness, SimConfig, Simulator};
    let brightness = match o.brightness {
        super::config::FS_SIM_BRIGHTNESS_HIGH => Brightness::High,
        super::config::FS_SIM_BRIGHTNESS_MEDIUM => Brightness::Medium,
        _ => Brightness::Low,
    };
    let config = SimConfig {
        world_seed: o.world_seed,
        noise_seed: o.noise_seed,
        brightness,
        route_length_m: o.route_length_m,
        speed_mps: o.speed_mps,
        ..SimConfig::default()
    };
    let sim = Simulator::new(config).map_err(|e| CapiError::invalid(format!("simulator: {e}")))?;
    Ok(Box::new(sim))
}

#[cfg(not(feature = "sim"))]
fn simulator(
    _: &super::config::FsSimOptions,
) -> Result<Box<dyn crate::source::EventSource>, CapiError> {
    Err(CapiError::new(
        FsStatus::FsErrUnsupported,
        "this library was built without the simulator (the `sim` feature)",
    ))
}

/// Starts a pipeline as `config` describes: opens the camera (or sets up the emulated one),
/// sends the default configuration, starts streaming and spawns the ingest, controller and
/// matcher threads. Writes the handle to `*out` (left unchanged on error). `config` is only
/// read; it can be changed or freed afterwards.
///
/// Ownership: the caller owns `*out` and frees it with [`fs_pipeline_free`]. Returns `FS_OK`,
/// `FS_ERR_NULL`, `FS_ERR_STATE` (no source), `FS_ERR_INVALID_ARGUMENT` (simulator options),
/// `FS_ERR_IO` (event file unreadable or of an unknown format), `FS_ERR_CAMERA` (no camera
/// matched, or it refused a request), `FS_ERR_CONTROLLER` or `FS_ERR_PIPELINE`. Blocks until
/// the threads run (up to a few seconds for a camera; building a simulated corridor takes about
/// a second). Thread safety: any thread.
///
/// # Safety
/// `config` is null or a live handle not used by another thread during the call; `out` is null
/// or valid for writing one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_start(
    config: *const FsConfig,
    out: *mut *mut FsPipeline,
) -> FsStatus {
    guard(|| {
        // SAFETY: `config` is null or a live handle by the caller's guarantee.
        let config = unsafe { arg_ref(config, "config") }?;
        if out.is_null() {
            return Err(CapiError::new(FsStatus::FsErrNull, "out is null"));
        }
        let pipeline = builder_for(config)?.start()?;
        let handle = Box::into_raw(Box::new(FsPipeline {
            running: Some(pipeline),
            final_stats: PipelineStats::default(),
            output: None,
        }));
        // SAFETY: `out` is non-null and valid for one write by the caller's guarantee.
        unsafe { write_out(out, handle, "out") }?;
        Ok(FsStatus::FsOk)
    })
}

/// Longest wait a wait call honours, µs (about 11.6 days; longer timeouts are cut to it).
pub const FS_MAX_TIMEOUT_US: u64 = 1_000_000_000_000;

/// `timeout_us` as a duration, cut to [`FS_MAX_TIMEOUT_US`] so that no deadline overflows.
fn timeout(timeout_us: u64) -> Duration {
    Duration::from_micros(timeout_us.min(FS_MAX_TIMEOUT_US))
}

/// The status a poll returns when its queue is empty.
fn empty(p: &Pipeline) -> FsStatus {
    if p.is_stopped() {
        FsStatus::FsStopped
    } else {
        FsStatus::FsNone
    }
}

/// The shared body of the poll and wait calls: takes one item from the running pipeline with
/// `recv` and writes it to `*out` as `O`; `FS_NONE`/`FS_STOPPED` when there was none.
///
/// # Safety
/// As the calls it serves: `pipeline` is null or a live, unaliased handle, `out` is null or
/// valid for writing one `O`.
unsafe fn deliver<T, O>(
    pipeline: *mut FsPipeline,
    out: *mut O,
    recv: impl FnOnce(&mut Pipeline) -> Option<T>,
) -> FsStatus
where
    O: for<'a> From<&'a T>,
{
    guard(|| {
        // SAFETY: `pipeline` is null or a live, unaliased handle by the caller's guarantee.
        let p = unsafe { arg_mut(pipeline, "pipeline") }?.running()?;
        if out.is_null() {
            return Err(CapiError::new(FsStatus::FsErrNull, "out is null"));
        }
        match recv(p) {
            Some(item) => {
                // SAFETY: `out` is non-null and valid for one write by the caller's guarantee.
                unsafe { write_out(out, O::from(&item), "out") }?;
                Ok(FsStatus::FsOk)
            }
            None => Ok(empty(p)),
        }
    })
}

/// Takes the next match result, if one is waiting, into `*out` (a struct the caller owns).
/// Never blocks, allocates or locks.
///
/// Returns `FS_OK` (written), `FS_NONE` (nothing waiting), `FS_STOPPED` (the pipeline stopped
/// and nothing is left), `FS_ERR_NULL`, or `FS_ERR_STATE` (after [`fs_pipeline_stop`]).
///
/// # Safety
/// `pipeline` is null or a live handle not used by another thread during the call; `out` is
/// null or valid for writing one `FsMatchResult`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_poll_match(
    pipeline: *mut FsPipeline,
    out: *mut FsMatchResult,
) -> FsStatus {
    // SAFETY: the caller's guarantees on `pipeline` and `out` are `deliver`'s.
    unsafe { deliver(pipeline, out, |p| p.try_recv_match()) }
}

/// Waits up to `timeout_us` µs (at most `FS_MAX_TIMEOUT_US`) for the next match result and
/// writes it to `*out`. The wait
/// sleeps in 200 µs steps (for the caller's thread, not a real-time one); it ends early when
/// the pipeline stops.
///
/// Returns `FS_OK` (written), `FS_NONE` (timed out), `FS_STOPPED`, `FS_ERR_NULL` or
/// `FS_ERR_STATE` (after [`fs_pipeline_stop`]).
///
/// # Safety
/// As [`fs_pipeline_poll_match`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_wait_match(
    pipeline: *mut FsPipeline,
    timeout_us: u64,
    out: *mut FsMatchResult,
) -> FsStatus {
    // SAFETY: the caller's guarantees on `pipeline` and `out` are `deliver`'s.
    unsafe { deliver(pipeline, out, |p| p.recv_match_timeout(timeout(timeout_us))) }
}

/// Takes the next controller update (one per closed 300 ms window), if one is waiting, into
/// `*out`. Never blocks, allocates or locks.
///
/// Returns `FS_OK`, `FS_NONE`, `FS_STOPPED`, `FS_ERR_NULL` or `FS_ERR_STATE`, as
/// [`fs_pipeline_poll_match`].
///
/// # Safety
/// `pipeline` is null or a live handle not used by another thread during the call; `out` is
/// null or valid for writing one `FsControlUpdate`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_poll_control(
    pipeline: *mut FsPipeline,
    out: *mut FsControlUpdate,
) -> FsStatus {
    // SAFETY: the caller's guarantees on `pipeline` and `out` are `deliver`'s.
    unsafe { deliver(pipeline, out, |p| p.try_recv_control()) }
}

/// Waits up to `timeout_us` µs (at most `FS_MAX_TIMEOUT_US`) for the next controller update
/// and writes it to `*out` (as
/// [`fs_pipeline_wait_match`]).
///
/// Returns `FS_OK`, `FS_NONE` (timed out), `FS_STOPPED`, `FS_ERR_NULL` or `FS_ERR_STATE`.
///
/// # Safety
/// As [`fs_pipeline_poll_control`].
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_wait_control(
    pipeline: *mut FsPipeline,
    timeout_us: u64,
    out: *mut FsControlUpdate,
) -> FsStatus {
    // SAFETY: the caller's guarantees on `pipeline` and `out` are `deliver`'s.
    unsafe {
        deliver(pipeline, out, |p| {
            p.recv_control_timeout(timeout(timeout_us))
        })
    }
}

/// Writes the pipeline's counters to `*out`: live while it runs, the final ones after
/// [`fs_pipeline_stop`]. Never blocks, allocates or locks.
///
/// Returns `FS_OK` or `FS_ERR_NULL`.
///
/// # Safety
/// `pipeline` is null or a live handle not used by another thread during the call; `out` is
/// null or valid for writing one `FsStats`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_stats(
    pipeline: *const FsPipeline,
    out: *mut FsStats,
) -> FsStatus {
    guard(|| {
        // SAFETY: `pipeline` is null or a live handle by the caller's guarantee.
        let p = unsafe { arg_ref(pipeline, "pipeline") }?;
        let stats = p.running.as_ref().map_or(p.final_stats, Pipeline::stats);
        // SAFETY: `out` is null or valid for one write by the caller's guarantee.
        unsafe { write_out(out, FsStats::from(stats), "out") }?;
        Ok(FsStatus::FsOk)
    })
}

/// Whether the pipeline runs: `FS_OK` while it does; `FS_STOPPED` once a stage failed, it was
/// stopped, or (for an event file) the whole file has been handed to the camera — results of
/// the last frames may still arrive through the polls until they return `FS_NONE`.
/// `FS_ERR_NULL` for a null handle.
///
/// # Safety
/// `pipeline` is null or a live handle not used by another thread during the call.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_state(pipeline: *const FsPipeline) -> FsStatus {
    guard(|| {
        // SAFETY: `pipeline` is null or a live handle by the caller's guarantee.
        let p = unsafe { arg_ref(pipeline, "pipeline") }?;
        Ok(match &p.running {
            Some(r) if !r.is_stopped() && !r.replay_status().is_some_and(|s| s.is_finished()) => {
                FsStatus::FsOk
            }
            _ => FsStatus::FsStopped,
        })
    })
}

/// Replaces the running controller by the preset `name` (names as
/// [`super::fs_config_set_controller`]); the new one starts from the biases on the device at
/// the next window. Allocates the controller on the calling thread; the hand-over to the
/// controller thread is wait-free.
///
/// Returns `FS_OK`, `FS_ERR_NULL`, `FS_ERR_INVALID_ARGUMENT` (not UTF-8), `FS_ERR_CONTROLLER`
/// (unknown name), `FS_ERR_BUSY` (four swaps still pending; retry later) or `FS_ERR_STATE`
/// (stopped).
///
/// # Safety
/// `pipeline` is null or a live handle not used by another thread during the call; `name` is
/// null or a NUL-terminated string.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_swap_controller(
    pipeline: *mut FsPipeline,
    name: *const c_char,
) -> FsStatus {
    guard(|| {
        // SAFETY: `pipeline` is null or a live, unaliased handle by the caller's guarantee.
        let p = unsafe { arg_mut(pipeline, "pipeline") }?.running()?;
        // SAFETY: `name` is null or NUL-terminated by the caller's guarantee.
        let name = unsafe { arg_str(name, "controller name") }?;
        let controller = controller_kind(name)?
            .build(None)
            .map_err(|e| CapiError::new(FsStatus::FsErrController, format!("{e}")))?;
        p.swap_controller(controller).map_err(|_| {
            CapiError::new(FsStatus::FsErrBusy, "the controller swap queue is full")
        })?;
        Ok(FsStatus::FsOk)
    })
}

/// Switches the matcher between building references (`FS_MODE_BUILD`) and querying them
/// (`FS_MODE_QUERY`) from the next frame on; references built so far are matched against.
/// Switching to query mode copies (and, with quantisation, quantises) the references on the
/// matcher thread.
///
/// Returns `FS_OK`, `FS_ERR_NULL`, `FS_ERR_INVALID_ARGUMENT` (mode), `FS_ERR_BUSY` (four
/// switches pending) or `FS_ERR_STATE` (stopped).
///
/// # Safety
/// `pipeline` is null or a live handle not used by another thread during the call.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_set_mode(
    pipeline: *mut FsPipeline,
    matcher_mode: u32,
) -> FsStatus {
    guard(|| {
        // SAFETY: `pipeline` is null or a live, unaliased handle by the caller's guarantee.
        let p = unsafe { arg_mut(pipeline, "pipeline") }?.running()?;
        let m = mode(matcher_mode)?;
        if !p.set_matcher_mode(m) {
            return Err(CapiError::new(
                FsStatus::FsErrBusy,
                "the matcher mode queue is full",
            ));
        }
        Ok(FsStatus::FsOk)
    })
}

/// Stops the pipeline: joins its threads, stops the camera, and keeps the final counters (for
/// [`fs_pipeline_stats`], and in `*out_stats` unless it is null) and the reference database
/// (for [`fs_pipeline_take_database`]). Results still queued are discarded. Blocks for up to
/// a few hundred ms.
///
/// Returns `FS_OK`, `FS_ERR_NULL`, `FS_ERR_STATE` (already stopped), or the first error a stage
/// hit while running (`FS_ERR_CAMERA`, `FS_ERR_PIPELINE`, …; the counters are kept all the same,
/// the database is then lost).
///
/// # Safety
/// `pipeline` is null or a live handle not used by another thread during the call; `out_stats`
/// is null or valid for writing one `FsStats`.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_stop(
    pipeline: *mut FsPipeline,
    out_stats: *mut FsStats,
) -> FsStatus {
    guard(|| {
        // SAFETY: `pipeline` is null or a live, unaliased handle by the caller's guarantee.
        let handle = unsafe { arg_mut(pipeline, "pipeline") }?;
        let running = handle
            .running
            .take()
            .ok_or_else(|| CapiError::state("the pipeline is already stopped"))?;
        handle.final_stats = running.stats();
        let result = running.shutdown();
        if let Ok(report) = &result {
            handle.final_stats = report.stats;
        }
        if !out_stats.is_null() {
            // SAFETY: `out_stats` is non-null and valid for one write by the caller's guarantee.
            unsafe { write_out(out_stats, FsStats::from(handle.final_stats), "out_stats") }?;
        }
        handle.output = Some(result?.matcher);
        Ok(FsStatus::FsOk)
    })
}

/// Hands over the reference database of a stopped pipeline (the one it was given plus every
/// reference built in build mode, in the order stored) as a new handle in `*out`, e.g. to save
/// it with [`super::fs_database_save`]. Works once per pipeline.
///
/// Ownership: the caller owns `*out` and frees it with [`super::fs_database_free`]. Returns
/// `FS_OK`, `FS_ERR_NULL`, or `FS_ERR_STATE` (still running, already taken, or lost to a stage
/// error).
///
/// # Safety
/// `pipeline` is null or a live handle not used by another thread during the call; `out` is
/// null or valid for writing one pointer.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_take_database(
    pipeline: *mut FsPipeline,
    out: *mut *mut FsDatabase,
) -> FsStatus {
    guard(|| {
        // SAFETY: `pipeline` is null or a live, unaliased handle by the caller's guarantee.
        let handle = unsafe { arg_mut(pipeline, "pipeline") }?;
        if out.is_null() {
            return Err(CapiError::new(FsStatus::FsErrNull, "out is null"));
        }
        if handle.running.is_some() {
            return Err(CapiError::state(
                "the pipeline is running: stop it with fs_pipeline_stop first",
            ));
        }
        let output = handle.output.take().ok_or_else(|| {
            CapiError::state("the database was already taken or lost to a stage error")
        })?;
        // SAFETY: `out` is non-null and valid for one write by the caller's guarantee.
        unsafe { write_out(out, FsDatabase::into_raw(output.database), "out") }?;
        Ok(FsStatus::FsOk)
    })
}

/// Stops the pipeline if it still runs (errors are then dropped; call [`fs_pipeline_stop`]
/// first to see them) and frees the handle. Null is ignored.
///
/// # Safety
/// `pipeline` is null or a handle from [`fs_pipeline_start`] not yet freed and not in use by
/// another thread; it must not be used after.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fs_pipeline_free(pipeline: *mut FsPipeline) {
    guard(|| {
        if !pipeline.is_null() {
            // SAFETY: a non-null handle came from Box::into_raw in fs_pipeline_start and is
            // freed once, by the caller's guarantee. Dropping it joins the threads.
            drop(unsafe { Box::from_raw(pipeline) });
        }
        Ok(FsStatus::FsOk)
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_longest_timeout_makes_a_deadline_without_overflow() {
        let deadline = std::time::Instant::now().checked_add(timeout(u64::MAX));
        assert!(deadline.is_some());
        assert_eq!(timeout(5), Duration::from_micros(5));
    }

    #[test]
    fn stats_copy_every_counter() {
        let s = PipelineStats {
            transfers: 1,
            events: 2,
            controller_dropped_events: 3,
            matcher_dropped_events: 4,
            windows: 5,
            undercounted_windows: 6,
            bias_commands: 7,
            bias_commands_dropped: 8,
            bias_writes_acked: 9,
            frames: 10,
            frames_rejected: 11,
            matches: 12,
            references_stored: 13,
            match_results_dropped: 14,
            control_updates_dropped: 15,
            last_rate_hz: 16.5,
            device_time_us: 17,
            host_dropped_transfers: 18,
            host_dropped_bytes: 19,
            device_dropped_events: 20,
            device_extinput_dropped: 21,
            device_stats_reads: 22,
            device_stats_failures: 23,
            decoder_dropped_events: 24,
            decoder_resyncs: 25,
            decoder_uncertain_resyncs: 26,
            incomplete_frames: 27,
            aps_frames: 28,
            imu_samples: 29,
        };
        let c = FsStats::from(s);
        assert_eq!(
            [
                c.transfers,
                c.events,
                c.controller_dropped_events,
                c.matcher_dropped_events,
                c.windows,
                c.undercounted_windows,
                c.bias_commands,
                c.bias_commands_dropped,
                c.bias_writes_acked,
                c.frames,
                c.frames_rejected,
                c.matches,
                c.references_stored,
                c.match_results_dropped,
                c.control_updates_dropped,
                c.device_time_us,
                c.host_dropped_transfers,
                c.host_dropped_bytes,
                c.device_dropped_events,
                c.device_extinput_dropped,
                c.device_stats_reads,
                c.device_stats_failures,
                c.decoder_dropped_events,
                c.decoder_resyncs,
                c.decoder_uncertain_resyncs,
                c.incomplete_frames,
                c.aps_frames,
                c.imu_samples,
            ],
            [
                1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 17, 18, 19, 20, 21, 22, 23, 24,
                25, 26, 27, 28, 29
            ]
        );
        assert_eq!(c.last_rate_hz, 16.5);
    }
}

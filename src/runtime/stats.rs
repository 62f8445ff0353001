//! What the pipeline tells its embedder: live counters, typed errors, and the messages it sends
//! (controller state, match results).

use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use thiserror::Error;

use crate::control::{ControlError, WindowReport};
use crate::davis346::bias::BiasSet;
use crate::davis346::usb::{DriverError, UsbError};
use crate::formats::recording::RecordingError;
use crate::vpr::database::DatabaseError;
use crate::vpr::descriptor::DescriptorError;
use crate::vpr::matcher::{Match, MatchError};

/// Most matches one [`MatchResult`] carries (the `top_k` of the matcher stage).
pub const MAX_TOP_K: usize = 8;

/// Which pipeline thread.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Owns the event stream: receives and decodes transfers, fans them out.
    Ingest,
    /// Rate windows → controller → bias writes to the camera (owns its control side).
    Controller,
    /// Frames → descriptors → matches.
    Matcher,
}

impl Stage {
    /// Lower-case name, for messages and reports.
    pub fn name(self) -> &'static str {
        match self {
            Stage::Ingest => "ingest",
            Stage::Controller => "controller",
            Stage::Matcher => "matcher",
        }
    }
}

/// Why the pipeline could not start or stopped.
#[derive(Debug, Error)]
pub enum PipelineError {
    /// The camera (real or emulated) refused a request or its stream ended.
    #[error("{stage} stage: camera: {source}", stage = stage.name())]
    Driver {
        /// Where it happened.
        stage: Stage,
        /// The driver's error.
        source: DriverError,
    },
    /// No camera could be opened.
    #[error("opening the camera: {0}")]
    Usb(#[from] UsbError),
    /// A controller preset or configuration is invalid.
    #[error("controller: {0}")]
    Control(#[from] ControlError),
    /// The matcher was given mismatched descriptors.
    #[error("matcher: {0}")]
    Match(#[from] MatchError),
    /// A frame could not be turned into a descriptor.
    #[error("matcher: descriptor: {0}")]
    Descriptor(#[from] DescriptorError),
    /// The reference database was refused.
    #[error("matcher: database: {0}")]
    Database(#[from] DatabaseError),
    /// A fastslow recording to replay could not be read.
    #[error("recording: {0}")]
    Recording(#[from] RecordingError),
    /// The matcher's place-recognition chain stopped on an earlier failure.
    #[error("matcher: stopped by an earlier failure")]
    MatcherStopped,
    /// The builder was given no event source or an inconsistent setting.
    #[error("pipeline configuration: {0}")]
    Config(String),
    /// A stage thread panicked (a bug); the pipeline stopped.
    #[error("{} stage thread panicked", .0.name())]
    Panicked(Stage),
    /// A stage thread could not be spawned.
    #[error("spawning the {} thread: {source}", stage.name())]
    Spawn {
        /// Which thread.
        stage: Stage,
        /// The operating system's refusal.
        source: std::io::Error,
    },
}

/// Counters every stage updates (relaxed atomics, read at any time with
/// [`crate::runtime::Pipeline::stats`]).
#[derive(Debug, Default)]
pub(crate) struct Counters {
    pub transfers: AtomicU64,
    pub events: AtomicU64,
    pub controller_dropped_events: AtomicU64,
    pub matcher_dropped_events: AtomicU64,
    pub windows: AtomicU64,
    pub undercounted_windows: AtomicU64,
    pub bias_commands: AtomicU64,
    pub bias_commands_dropped: AtomicU64,
    pub bias_writes_acked: AtomicU64,
    pub frames: AtomicU64,
    pub frames_rejected: AtomicU64,
    pub matches: AtomicU64,
    pub references_stored: AtomicU64,
    pub match_results_dropped: AtomicU64,
    pub control_updates_dropped: AtomicU64,
    pub last_rate_hz_bits: AtomicU64,
    pub device_time_us: AtomicU64,
    pub host_dropped_transfers: AtomicU64,
    pub host_dropped_bytes: AtomicU64,
    pub device_dropped_events: AtomicU64,
    pub device_extinput_dropped: AtomicU64,
    pub device_stats_reads: AtomicU64,
    pub device_stats_failures: AtomicU64,
    pub decoder_dropped_events: AtomicU64,
    pub decoder_resyncs: AtomicU64,
    pub decoder_uncertain_resyncs: AtomicU64,
    pub incomplete_frames: AtomicU64,
    pub aps_frames: AtomicU64,
    pub imu_samples: AtomicU64,
    /// Camera drops the controller stage read that ingest has not yet noted on the stage
    /// queues (not a snapshot field: the total is `device_dropped_events`).
    pub device_loss_pending: AtomicU64,
}

impl Counters {
    #[inline]
    pub fn add(c: &AtomicU64, n: u64) {
        c.fetch_add(n, Ordering::Relaxed);
    }

    pub fn snapshot(&self) -> PipelineStats {
        let g = |c: &AtomicU64| c.load(Ordering::Relaxed);
        PipelineStats {
            transfers: g(&self.transfers),
            events: g(&self.events),
            controller_dropped_events: g(&self.controller_dropped_events),
            matcher_dropped_events: g(&self.matcher_dropped_events),
            windows: g(&self.windows),
            undercounted_windows: g(&self.undercounted_windows),
            bias_commands: g(&self.bias_commands),
            bias_commands_dropped: g(&self.bias_commands_dropped),
            bias_writes_acked: g(&self.bias_writes_acked),
            frames: g(&self.frames),
            frames_rejected: g(&self.frames_rejected),
            matches: g(&self.matches),
            references_stored: g(&self.references_stored),
            match_results_dropped: g(&self.match_results_dropped),
            control_updates_dropped: g(&self.control_updates_dropped),
            last_rate_hz: f64::from_bits(g(&self.last_rate_hz_bits)),
            device_time_us: g(&self.device_time_us),
            host_dropped_transfers: g(&self.host_dropped_transfers),
            host_dropped_bytes: g(&self.host_dropped_bytes),
            device_dropped_events: g(&self.device_dropped_events),
            device_extinput_dropped: g(&self.device_extinput_dropped),
            device_stats_reads: g(&self.device_stats_reads),
            device_stats_failures: g(&self.device_stats_failures),
            decoder_dropped_events: g(&self.decoder_dropped_events),
            decoder_resyncs: g(&self.decoder_resyncs),
            decoder_uncertain_resyncs: g(&self.decoder_uncertain_resyncs),
            incomplete_frames: g(&self.incomplete_frames),
            aps_frames: g(&self.aps_frames),
            imu_samples: g(&self.imu_samples),
        }
    }
}

/// A snapshot of the pipeline's counters. Every loss is here, where it happened: the camera's
/// own FIFOs (`device_*`, read every [`crate::runtime::DEVICE_DROPS_PERIOD`] by default), the
/// host's USB ring (`host_*`), the decoder (`decoder_*`), the queues between stages
/// (`controller_dropped_events`, `matcher_dropped_events`, `bias_commands_dropped`) and the
/// queues to the embedder. Each loss before the stages also marks the rate window open when it
/// is noticed as undercounted (`undercounted_windows`) and every frame it overlaps as
/// incomplete (`incomplete_frames`, [`MatchResult::incomplete`]). [`PipelineStats::lost_any`]
/// tells whether anything was lost at all.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PipelineStats {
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
    /// Bias-write requests the controller decided but never sent. Always 0 with a camera the
    /// controller stage writes to itself (a failed write stops the pipeline instead); kept so
    /// that every stage boundary has a loss counter.
    pub bias_commands_dropped: u64,
    /// Bias writes the device acknowledged.
    pub bias_writes_acked: u64,
    /// Frames closed.
    pub frames: u64,
    /// Frames rejected by the occupancy rule (too empty or too full to describe).
    pub frames_rejected: u64,
    /// Queries matched against the reference database.
    pub matches: u64,
    /// Descriptors stored as references (build mode).
    pub references_stored: u64,
    /// Match results lost because the embedder did not drain its queue.
    pub match_results_dropped: u64,
    /// Controller updates lost because the embedder did not drain its queue.
    pub control_updates_dropped: u64,
    /// Event rate of the last closed window, events/s.
    pub last_rate_hz: f64,
    /// Device time of the latest decoded data, µs.
    pub device_time_us: u64,
    /// Bulk transfers the host's USB ring could not take (no free buffer): whole transfers of
    /// raw bytes lost before decoding.
    pub host_dropped_transfers: u64,
    /// Bytes of those transfers (at most one event per 2 bytes).
    pub host_dropped_bytes: u64,
    /// DVS events the camera dropped itself on full FIFOs since the pipeline started (its MUX
    /// and DVS drop statistics, §2.5, summed), as of the latest read.
    pub device_dropped_events: u64,
    /// External-input events the camera dropped (MUX statistic 81), as of the latest read.
    pub device_extinput_dropped: u64,
    /// Reads of the camera's drop statistics made.
    pub device_stats_reads: u64,
    /// Reads of the camera's drop statistics that failed (the run goes on; the next read
    /// catches up, as the counters are cumulative).
    pub device_stats_failures: u64,
    /// Events the decoder dropped: X words out of range, and X words discarded while it
    /// resynchronised after a loss (their time or row was unknown).
    pub decoder_dropped_events: u64,
    /// Resynchronisations of the decoder's time base after a host-side loss.
    pub decoder_resyncs: u64,
    /// Of those, the ones whose wrap count was a guess (see
    /// [`crate::davis346::wire::DecodeStats::resync_uncertain`]).
    pub decoder_uncertain_resyncs: u64,
    /// Frames that overlapped a loss anywhere before the matcher (camera, host ring, decoder,
    /// matcher queue): matched anyway, with [`MatchResult::incomplete`] set.
    pub incomplete_frames: u64,
    /// APS frames decoded (only with APS on, see
    /// [`crate::runtime::PipelineBuilder::producers`]; recycled, not passed on).
    pub aps_frames: u64,
    /// IMU samples decoded (only with the IMU on; not passed on).
    pub imu_samples: u64,
}

impl PipelineStats {
    /// True when any data was lost before or between the stages (camera, host ring, decoder,
    /// stage queues, bias commands); the embedder's own queues are not counted.
    pub fn lost_any(&self) -> bool {
        self.host_dropped_transfers > 0
            || self.device_dropped_events > 0
            || self.device_extinput_dropped > 0
            || self.decoder_dropped_events > 0
            || self.controller_dropped_events > 0
            || self.matcher_dropped_events > 0
            || self.bias_commands_dropped > 0
    }
}

/// The controller's state after one window: sent to the embedder.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControlUpdate {
    /// The window that closed.
    pub window: WindowReport,
    /// The bias words on the device once this window's writes land.
    pub biases: BiasSet,
    /// Writes issued for this window.
    pub writes: usize,
}

/// What the matcher made of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchResult {
    /// Camera time of the frame's start, µs.
    pub frame_start_us: u64,
    /// Events counted into the frame.
    pub frame_events: u64,
    /// Host time the frame closed (the event proving it complete was decoded just before).
    pub closed_at: Instant,
    /// In build mode: the index the frame's descriptor was stored at.
    pub stored_as: Option<usize>,
    /// In query mode: the closest references, closest first (`top[..len]`).
    pub top: [Match; MAX_TOP_K],
    /// Valid entries of `top`.
    pub len: usize,
    /// True when events of this frame were lost before the matcher (the camera's FIFO, the
    /// host's USB ring, the decoder's resynchronisation or the matcher's queue): the frame was
    /// still described and matched, but from part of its events. An embedder that wants only
    /// complete frames skips these results.
    pub incomplete: bool,
}

impl MatchResult {
    /// The closest references, closest first.
    pub fn matches(&self) -> &[Match] {
        &self.top[..self.len.min(MAX_TOP_K)]
    }
}

/// The first error of any stage, kept for the embedder (the lock is taken only on error paths
/// and at shutdown).
#[derive(Debug, Default)]
pub(crate) struct ErrorSlot(Mutex<Option<PipelineError>>);

impl ErrorSlot {
    pub fn set(&self, e: PipelineError) {
        if let Ok(mut slot) = self.0.lock()
            && slot.is_none()
        {
            *slot = Some(e);
        }
    }

    pub fn take(&self) -> Option<PipelineError> {
        self.0.lock().ok().and_then(|mut s| s.take())
    }

    pub fn is_set(&self) -> bool {
        self.0.lock().map(|s| s.is_some()).unwrap_or(true)
    }
}

impl From<crate::vpr::recognizer::RecognizerError> for PipelineError {
    fn from(e: crate::vpr::recognizer::RecognizerError) -> Self {
        use crate::vpr::recognizer::RecognizerError as R;
        match e {
            R::Descriptor(e) => Self::Descriptor(e),
            R::Match(e) => Self::Match(e),
            R::Database(e) => Self::Database(e),
            R::Stopped => Self::MatcherStopped,
        }
    }
}

//! The embedding API: build, start, observe, steer and stop the real-time pipeline.
//!
//! ```
//! use fastslow::control::ControllerKind;
//! use fastslow::davis346::emulated::{EmulatorConfig, SyntheticConfig, SyntheticSource};
//! use fastslow::runtime::Pipeline;
//! use fastslow::vpr::database::Database;
//! use fastslow::vpr::SEED_DESCRIPTOR_LEN;
//!
//! // A robot would load its map; here: two random-ish references.
//! let mut db = Database::new(SEED_DESCRIPTOR_LEN);
//! for r in 0..2 {
//!     let row: Vec<f32> = (0..SEED_DESCRIPTOR_LEN).map(|i| ((i * (r + 3)) % 7) as f32).collect();
//!     db.push(&row)?;
//! }
//! let source = SyntheticSource::new(SyntheticConfig::default());
//! let mut pipeline = Pipeline::builder()
//!     .emulated(EmulatorConfig::default(), Box::new(source))
//!     .controller(ControllerKind::FastSlow)
//!     .reference_database(db)
//!     .start()?;
//! std::thread::sleep(std::time::Duration::from_millis(400));
//! while let Some(m) = pipeline.try_recv_match() {
//!     assert!(m.matches().len() <= 2);
//! }
//! while let Some(u) = pipeline.try_recv_control() {
//!     println!("window {} rate {:.0} ev/s", u.window.index, u.window.rate_hz);
//! }
//! let report = pipeline.shutdown()?; // threads joined, camera stopped
//! assert!(report.stats.events > 0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use rtrb::{Consumer, Producer, RingBuffer};

use crate::control::{Controller, ControllerKind};
use crate::davis346::bias::BiasSet;
use crate::davis346::emulated::{EmulatorConfig, EmulatorHandle, Pacing, emulate};
use crate::davis346::usb::{
    CameraFilter, DeviceControl, Driver, DriverOptions, EVENT_THREAD_PLACEMENT, Producers,
    RusbOptions, StartSleeps, Transport, open_camera,
};
use crate::source::EventSource;
use crate::vpr::SEED_DESCRIPTOR_LEN;
use crate::vpr::database::Database;

use super::SteadyHook;
use super::control_stage::{ControlStage, ControllerHistograms, DEVICE_DROPS_PERIOD};
use super::file_source::{FileSource, ReplayStatus};
use super::ingest::{Ingest, IngestHistograms};
use super::match_stage::{
    MatchCallback, MatchStage, MatcherHistograms, MatcherMode, MatcherOutput, MatcherSettings,
};
use super::placement::{PlacementOutcome, ThreadPlacement, apply_to_current_thread};
use super::pool::batch_channel;
use super::stats::{
    ControlUpdate, Counters, ErrorSlot, MatchResult, PipelineError, PipelineStats, Stage,
};

/// Where each pipeline thread runs. Default: ingest and controller on core 0, matcher on core 1,
/// all `SCHED_FIFO` (controller 60 above ingest 50 so a closed window preempts decoding;
/// matcher 40), and a real camera's libusb event thread on core 0 at 70, above them all;
/// each falls back to unpinned or normal priority with a warning where not permitted (see
/// [`PipelineReport::placements`] and [`PipelineReport::usb_event_thread`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Placements {
    /// The ingest thread (the camera's event stream).
    pub ingest: ThreadPlacement,
    /// The controller thread (the camera's control side: bias writes, statistics reads).
    pub controller: ThreadPlacement,
    /// The matcher thread.
    pub matcher: ThreadPlacement,
    /// A real camera's USB event thread (libusb's, which completes and resubmits every bulk
    /// transfer and completes the control transfers): used by [`PipelineBuilder::camera`]
    /// ([`crate::davis346::usb::RusbOptions::event_thread`]); the emulated camera and
    /// recordings have none.
    pub usb_event: ThreadPlacement,
}

impl Default for Placements {
    fn default() -> Self {
        Self {
            ingest: ThreadPlacement::realtime(0, 50),
            controller: ThreadPlacement::realtime(0, 60),
            matcher: ThreadPlacement::realtime(1, 40),
            usb_event: EVENT_THREAD_PLACEMENT,
        }
    }
}

impl Placements {
    /// Every thread unpinned at normal priority (tests, shared machines).
    pub const fn unpinned() -> Self {
        Self {
            ingest: ThreadPlacement::unpinned(),
            controller: ThreadPlacement::unpinned(),
            matcher: ThreadPlacement::unpinned(),
            usb_event: ThreadPlacement::unpinned(),
        }
    }
}

enum SourceSpec {
    Transport(
        Box<dyn Transport>,
        DriverOptions,
        Option<EmulatorHandle>,
        bool,
    ),
    Camera(CameraFilter),
    File(PathBuf, Pacing),
}

enum ControllerSpec {
    Kind(ControllerKind),
    Boxed(Box<dyn Controller + Send>),
}

/// Builds a [`Pipeline`]: choose a source, a controller, a reference database, then `start`.
pub struct PipelineBuilder {
    source: Option<SourceSpec>,
    controller: ControllerSpec,
    database: Option<Database>,
    matcher: MatcherSettings,
    placements: Placements,
    batch_events: usize,
    batches: usize,
    callback: Option<MatchCallback>,
    hook: Option<SteadyHook>,
    warmup: Duration,
    device_drops_period: Option<Duration>,
    producers: Producers,
}

/// Per-path latency histograms of a run (µs, queue depths in batches).
#[derive(Debug, Clone)]
pub struct PipelineHistograms {
    /// The ingest thread's: gaps between consumed transfers, host ring and queue depths.
    pub ingest: IngestHistograms,
    /// The controller thread's: window close → decision → device ack, control-transfer time,
    /// queue wait.
    pub controller: ControllerHistograms,
    /// The matcher thread's: decode → frame close → match.
    pub matcher: MatcherHistograms,
}

/// What a finished run leaves behind.
pub struct PipelineReport {
    /// Final counters.
    pub stats: PipelineStats,
    /// Latency histograms, per path.
    pub histograms: PipelineHistograms,
    /// The placement each thread actually got: ingest, controller, matcher.
    pub placements: [PlacementOutcome; 3],
    /// The placement the camera's USB event thread got (a real camera only).
    pub usb_event_thread: Option<PlacementOutcome>,
    /// The reference database (with anything built) and reference frame times.
    pub matcher: MatcherOutput,
    /// The controller in force at the end.
    pub controller: Box<dyn Controller + Send>,
    /// Wall-clock run time.
    pub elapsed: Duration,
}

/// Longest wait for the matcher to size its buffers before ingest starts anyway.
const MATCHER_READY_TIMEOUT: Duration = Duration::from_secs(10);

/// A stage thread returning `R` and the placement it got.
type StageHandle<R> = JoinHandle<(R, PlacementOutcome)>;

/// A running pipeline. Dropping it stops the threads and the camera (errors are then lost; call
/// [`Pipeline::shutdown`] to see them).
pub struct Pipeline {
    counters: Arc<Counters>,
    errors: Arc<ErrorSlot>,
    stop: Arc<AtomicBool>,
    matches: Consumer<MatchResult>,
    updates: Consumer<ControlUpdate>,
    swaps: Producer<Box<dyn Controller + Send>>,
    modes: Producer<MatcherMode>,
    ingest: Option<StageHandle<IngestHistograms>>,
    controller: Option<StageHandle<(ControllerHistograms, Box<dyn Controller + Send>)>>,
    matcher: Option<StageHandle<(MatcherHistograms, MatcherOutput)>>,
    emulator: Option<EmulatorHandle>,
    replay: Option<Arc<ReplayStatus>>,
    usb_event_thread: Option<PlacementOutcome>,
    /// The camera's control side, shared with the controller thread; stops the camera once
    /// every thread is joined.
    control: Arc<DeviceControl>,
    started: Instant,
}

impl Default for PipelineBuilder {
    fn default() -> Self {
        Self {
            source: None,
            controller: ControllerSpec::Kind(ControllerKind::FastSlow),
            database: None,
            matcher: MatcherSettings::default(),
            placements: Placements::default(),
            batch_events: 8192,
            batches: 256,
            callback: None,
            hook: None,
            warmup: Duration::from_millis(500),
            device_drops_period: Some(DEVICE_DROPS_PERIOD),
            producers: Producers::DVS_ONLY,
        }
    }
}

impl PipelineBuilder {
    /// Events from an emulated DAVIS346 fed by `source` (the simulator, a replay, a pattern).
    /// With [`Pacing::AsFastAsPossible`] the rate windows close on camera time only, and
    /// ingest waits for the stages instead of dropping events (nothing is lost).
    pub fn emulated(mut self, config: EmulatorConfig, source: Box<dyn EventSource>) -> Self {
        let realtime = config.pacing == Pacing::RealTime;
        let (t, handle) = emulate(config, source);
        let options = DriverOptions {
            sleeps: StartSleeps::NONE,
            ..DriverOptions::default()
        };
        self.source = Some(SourceSpec::Transport(
            Box::new(t),
            options,
            Some(handle),
            realtime,
        ));
        self
    }

    /// Events from the first DAVIS346 on the USB bus matching `filter`. Its USB event thread
    /// runs where [`Placements::usb_event`] says (set with [`PipelineBuilder::placements`]).
    pub fn camera(mut self, filter: CameraFilter) -> Self {
        self.source = Some(SourceSpec::Camera(filter));
        self
    }

    /// Any transport (an opened camera, a custom emulator), with driver `options`.
    pub fn transport(mut self, transport: Box<dyn Transport>, options: DriverOptions) -> Self {
        self.source = Some(SourceSpec::Transport(transport, options, None, true));
        self
    }

    /// Events of a file — jAER AEDAT 2.0, DV AEDAT 4.0 or a fastslow recording (`fastslow
    /// record`), detected by signature ([`crate::runtime::FileSource`]) — streamed once through
    /// the emulated camera in real time. Bias writes reach the emulated device but cannot
    /// change a file.
    pub fn replay_file(self, path: impl Into<PathBuf>) -> Self {
        self.replay_file_paced(path, Pacing::RealTime)
    }

    /// [`PipelineBuilder::replay_file`] with a choice of pacing: [`Pacing::RealTime`] plays the
    /// file at its own speed, [`Pacing::AsFastAsPossible`] as fast as the pipeline takes it
    /// (nothing dropped: the emulated camera waits for free USB buffers and ingest for free
    /// stage batches; rate windows close on camera time only, and camera time stops at the
    /// file's end). Watch the replay with [`Pipeline::replay_status`].
    pub fn replay_file_paced(mut self, path: impl Into<PathBuf>, pacing: Pacing) -> Self {
        self.source = Some(SourceSpec::File(path.into(), pacing));
        self
    }

    /// The controller preset (default: the paper's fast-and-slow controller).
    pub fn controller(mut self, kind: ControllerKind) -> Self {
        self.controller = ControllerSpec::Kind(kind);
        self
    }

    /// A controller instance (custom bounds, a configuration of your own).
    pub fn controller_boxed(mut self, controller: Box<dyn Controller + Send>) -> Self {
        self.controller = ControllerSpec::Boxed(controller);
        self
    }

    /// The references to match against (5,590-value fast descriptors).
    pub fn reference_database(mut self, db: Database) -> Self {
        self.database = Some(db);
        self
    }

    /// Matcher settings (frame window, top-k, build or query mode, capacity).
    pub fn matcher(mut self, settings: MatcherSettings) -> Self {
        self.matcher = settings;
        self
    }

    /// Called on the matcher thread with every result, besides the queue.
    pub fn on_match(mut self, callback: impl FnMut(&MatchResult) + Send + 'static) -> Self {
        self.callback = Some(Box::new(callback));
        self
    }

    /// Thread placement.
    pub fn placements(mut self, placements: Placements) -> Self {
        self.placements = placements;
        self
    }

    /// Batch size (events) and batches per consumer queue.
    pub fn queues(mut self, batch_events: usize, batches: usize) -> Self {
        self.batch_events = batch_events.max(64);
        self.batches = batches.max(2);
        self
    }

    /// Which of the camera's producers to switch on (default [`Producers::DVS_ONLY`]: the
    /// pipeline uses DVS events only, and APS frames and IMU samples would cost USB bandwidth
    /// and ingest time for nothing). Applies to [`PipelineBuilder::camera`],
    /// [`PipelineBuilder::emulated`] and replayed files; [`PipelineBuilder::transport`] uses the
    /// producers of the options it is given. APS frames and IMU samples that arrive are decoded
    /// and recycled on the ingest thread without allocating, and counted
    /// ([`PipelineStats::aps_frames`], [`PipelineStats::imu_samples`]).
    pub fn producers(mut self, producers: Producers) -> Self {
        self.producers = producers;
        self
    }

    /// How often the camera's own drop statistics are read (default [`DEVICE_DROPS_PERIOD`]);
    /// `None` never reads them, so [`PipelineStats::device_dropped_events`] stays 0.
    pub fn device_drops_period(mut self, period: Option<Duration>) -> Self {
        self.device_drops_period = period.filter(|p| !p.is_zero());
        self
    }

    /// Instrumentation: `hook(stage, true)` is called on each stage's thread when it enters its
    /// steady state (after `warmup`, a first bias write / window / matched frame), and
    /// `hook(stage, false)` when it leaves its loop. Used by the no-allocation test.
    pub fn steady_state_hook(
        mut self,
        warmup: Duration,
        hook: impl Fn(Stage, bool) + Send + Sync + 'static,
    ) -> Self {
        self.warmup = warmup;
        self.hook = Some(Arc::new(hook));
        self
    }

    /// Opens the camera, starts streaming and spawns the three threads.
    pub fn start(self) -> Result<Pipeline, PipelineError> {
        let source = self.source.ok_or_else(|| {
            PipelineError::Config("no event source (camera, emulated or file)".into())
        })?;
        let mut replay_status = None;
        let producers = self.producers;
        let (transport, options, emulator, deadline, lossless) = match source {
            SourceSpec::Transport(t, mut o, h, rt) => {
                // The emulated camera (the one with a handle) follows the builder's producers;
                // a caller's own transport keeps the options it came with.
                if h.is_some() {
                    o.producers = producers;
                }
                // Only the emulated camera paced as fast as possible waits for the pipeline.
                (t, o, h, rt, !rt)
            }
            SourceSpec::Camera(filter) => {
                let usb = RusbOptions {
                    event_thread: self.placements.usb_event,
                    ..RusbOptions::default()
                };
                let t = open_camera(&filter, usb)?;
                (
                    Box::new(t) as Box<dyn Transport>,
                    DriverOptions {
                        producers,
                        ..DriverOptions::default()
                    },
                    None,
                    true,
                    false,
                )
            }
            SourceSpec::File(path, pacing) => {
                let replay = FileSource::open(&path)
                    .map_err(|e| PipelineError::Config(format!("replay file {e}")))?;
                replay_status = Some(replay.status());
                let config = EmulatorConfig {
                    pacing,
                    ..EmulatorConfig::default()
                };
                let (t, h) = emulate(config, Box::new(replay));
                let o = DriverOptions {
                    sleeps: StartSleeps::NONE,
                    producers,
                    ..DriverOptions::default()
                };
                let realtime = pacing == Pacing::RealTime;
                (
                    Box::new(t) as Box<dyn Transport>,
                    o,
                    Some(h),
                    realtime,
                    !realtime,
                )
            }
        };
        let controller = match self.controller {
            ControllerSpec::Kind(k) => k.build(None)?,
            ControllerSpec::Boxed(c) => c,
        };
        let database = self
            .database
            .unwrap_or_else(|| Database::new(SEED_DESCRIPTOR_LEN));
        if database.dim() != SEED_DESCRIPTOR_LEN {
            return Err(PipelineError::Config(format!(
                "reference database holds {}-value descriptors, the matcher makes {SEED_DESCRIPTOR_LEN}",
                database.dim()
            )));
        }
        let scratch_events = options.bulk.transfer_bytes / 2 + 64;
        let usb_event_thread = transport.event_thread_placement().cloned();
        let mut driver =
            Driver::open(transport, options).map_err(|source| PipelineError::Driver {
                stage: Stage::Ingest,
                source,
            })?;
        let drv = |source| PipelineError::Driver {
            stage: Stage::Ingest,
            source,
        };
        driver.send_default_config().map_err(drv)?;
        driver.start().map_err(drv)?;
        let device: BiasSet = driver.biases().unwrap_or(options.biases);
        let (control, stream) = driver.split().map_err(drv)?;
        let control = Arc::new(control);

        let counters = Arc::new(Counters::default());
        let errors = Arc::new(ErrorSlot::default());
        let stop = Arc::new(AtomicBool::new(false));
        let (to_controller, controller_rx) = batch_channel(self.batches, self.batch_events);
        let (to_matcher, matcher_rx) = batch_channel(self.batches, self.batch_events);
        let (swaps_tx, swaps_rx) = RingBuffer::new(4);
        let (modes_tx, modes_rx) = RingBuffer::new(4);
        let (updates_tx, updates_rx) = RingBuffer::new(1024);
        let (matches_tx, matches_rx) = RingBuffer::new(1024);
        let epoch = Instant::now();
        let ready = Arc::new(AtomicBool::new(false));

        let ingest = Ingest {
            stream,
            to_controller,
            to_matcher,
            counters: counters.clone(),
            errors: errors.clone(),
            stop: stop.clone(),
            hook: self.hook.clone(),
            warmup: self.warmup,
            scratch_events,
            lossless,
        };
        let control_stage = ControlStage {
            controller,
            device,
            control: Arc::clone(&control),
            batches: controller_rx,
            swaps: swaps_rx,
            updates: updates_tx,
            counters: counters.clone(),
            errors: errors.clone(),
            stop: stop.clone(),
            hook: self.hook.clone(),
            epoch,
            deadline,
            warmup_windows: 2,
            device_drops_period: self.device_drops_period,
        };
        let matcher = MatchStage {
            settings: self.matcher,
            reference_times_us: vec![None; database.len()],
            database,
            batches: matcher_rx,
            results: matches_tx,
            callback: self.callback,
            modes: modes_rx,
            counters: counters.clone(),
            errors: errors.clone(),
            stop: stop.clone(),
            hook: self.hook,
            warmup_frames: 3,
            ready: ready.clone(),
        };
        let p = self.placements;
        let mut pipeline = Pipeline {
            counters,
            errors,
            stop,
            matches: matches_rx,
            updates: updates_rx,
            swaps: swaps_tx,
            modes: modes_tx,
            ingest: None,
            controller: None,
            matcher: None,
            emulator,
            replay: replay_status,
            usb_event_thread,
            control,
            started: epoch,
        };
        pipeline.controller = Some(spawn(Stage::Controller, p.controller, move || {
            control_stage.run()
        })?);
        pipeline.matcher = Some(spawn(Stage::Matcher, p.matcher, move || matcher.run())?);
        // The matcher sizes its buffers (and may quantise thousands of references) before the
        // first batch; ingest waits for it so that start-up costs no drops.
        let waited = Instant::now();
        while !ready.load(Ordering::Acquire) && waited.elapsed() < MATCHER_READY_TIMEOUT {
            std::thread::sleep(Duration::from_millis(1));
        }
        pipeline.ingest = Some(spawn(Stage::Ingest, p.ingest, move || ingest.run())?);
        Ok(pipeline)
    }
}

fn spawn<R: Send + 'static>(
    stage: Stage,
    placement: ThreadPlacement,
    body: impl FnOnce() -> R + Send + 'static,
) -> Result<StageHandle<R>, PipelineError> {
    std::thread::Builder::new()
        .name(format!("fastslow-{}", stage.name()))
        .spawn(move || {
            let outcome = apply_to_current_thread(placement);
            (body(), outcome)
        })
        .map_err(|source| PipelineError::Spawn { stage, source })
}

/// How often [`Pipeline::recv_match_timeout`] and [`Pipeline::recv_control_timeout`] look at
/// their queue while waiting: 200 µs, short against a 66 ms frame and a 300 ms window.
pub const RECV_POLL_INTERVAL: Duration = Duration::from_micros(200);

/// Pops from `queue`, sleeping [`RECV_POLL_INTERVAL`] between tries, until an item comes,
/// `timeout` passes or `stop` is set (a last try is made then, so nothing already queued is
/// missed).
fn recv_polling<T>(queue: &mut Consumer<T>, stop: &AtomicBool, timeout: Duration) -> Option<T> {
    let deadline = Instant::now() + timeout;
    loop {
        if let Ok(item) = queue.pop() {
            return Some(item);
        }
        let now = Instant::now();
        if now >= deadline || stop.load(Ordering::Acquire) {
            return queue.pop().ok();
        }
        std::thread::sleep(RECV_POLL_INTERVAL.min(deadline - now));
    }
}

impl Pipeline {
    /// A builder with the defaults (fast-and-slow controller, two-core placement, no source).
    pub fn builder() -> PipelineBuilder {
        PipelineBuilder::default()
    }

    /// The next match result, if one is waiting.
    pub fn try_recv_match(&mut self) -> Option<MatchResult> {
        self.matches.pop().ok()
    }

    /// The next controller update (one per closed window), if one is waiting.
    pub fn try_recv_control(&mut self) -> Option<ControlUpdate> {
        self.updates.pop().ok()
    }

    /// The next match result, waiting up to `timeout` for one; `None` if none came in time or
    /// the pipeline stopped. For the embedder's thread, not a real-time one: the wait polls the
    /// wait-free queue every [`RECV_POLL_INTERVAL`] (the stages never block on the embedder).
    pub fn recv_match_timeout(&mut self, timeout: Duration) -> Option<MatchResult> {
        recv_polling(&mut self.matches, &self.stop, timeout)
    }

    /// The next controller update, waiting up to `timeout` for one (as
    /// [`Pipeline::recv_match_timeout`]).
    pub fn recv_control_timeout(&mut self, timeout: Duration) -> Option<ControlUpdate> {
        recv_polling(&mut self.updates, &self.stop, timeout)
    }

    /// Live counters (drops per stage, rate, windows, matches).
    pub fn stats(&self) -> PipelineStats {
        self.counters.snapshot()
    }

    /// Replaces the controller (e.g. one with new bounds); it starts from the biases on the
    /// device. Gives the controller back if the swap queue is full.
    pub fn swap_controller(
        &mut self,
        controller: Box<dyn Controller + Send>,
    ) -> Result<(), Box<dyn Controller + Send>> {
        self.swaps
            .push(controller)
            .map_err(|rtrb::PushError::Full(c)| c)
    }

    /// Switches the matcher between building references and querying them.
    pub fn set_matcher_mode(&mut self, mode: MatcherMode) -> bool {
        self.modes.push(mode).is_ok()
    }

    /// True once a stage failed or stopped the pipeline.
    pub fn is_stopped(&self) -> bool {
        self.stop.load(Ordering::Acquire)
    }

    /// Progress of the replayed file (events handed to the camera, finished, read error);
    /// `None` unless the source is [`PipelineBuilder::replay_file`].
    pub fn replay_status(&self) -> Option<&ReplayStatus> {
        self.replay.as_deref()
    }

    /// The placement the camera's USB event thread got (pinned, `SCHED_FIFO`, or why not):
    /// `None` unless the source is a real camera.
    pub fn usb_event_thread_placement(&self) -> Option<&PlacementOutcome> {
        self.usb_event_thread.as_ref()
    }

    /// The camera's control side (the one the controller stage writes its biases through):
    /// read the tracked biases, read registers or the camera's drop counters from the
    /// embedder's thread. A request from here waits for a bias write in progress and delays
    /// the next one by its own duration; it never delays the event stream.
    pub fn device_control(&self) -> &Arc<DeviceControl> {
        &self.control
    }

    /// The emulated camera's handle, when the source is emulated.
    pub fn emulator(&self) -> Option<&EmulatorHandle> {
        self.emulator.as_ref()
    }

    /// Stops every thread, stops the camera, and returns the run's report — or the first error
    /// any stage hit.
    pub fn shutdown(mut self) -> Result<PipelineReport, PipelineError> {
        let report = self.join();
        if let Some(e) = self.errors.take() {
            return Err(e);
        }
        report
    }

    fn join(&mut self) -> Result<PipelineReport, PipelineError> {
        self.stop.store(true, Ordering::Release);
        let ingest = self.ingest.take().map(|h| h.join());
        let controller = self.controller.take().map(|h| h.join());
        let matcher = self.matcher.take().map(|h| h.join());
        if let Err(source) = self.control.stop() {
            // A camera already gone (unplugged) cannot be stopped; only report a live failure.
            if !self.errors.is_set() {
                self.errors.set(PipelineError::Driver {
                    stage: Stage::Controller,
                    source,
                });
            }
        }
        let (Some(Ok((ih, ip))), Some(Ok(((ch, ctrl), cp))), Some(Ok(((mh, mo), mp)))) =
            (ingest, controller, matcher)
        else {
            return Err(PipelineError::Panicked(Stage::Ingest));
        };
        Ok(PipelineReport {
            stats: self.counters.snapshot(),
            histograms: PipelineHistograms {
                ingest: ih,
                controller: ch,
                matcher: mh,
            },
            placements: [ip, cp, mp],
            usb_event_thread: self.usb_event_thread.clone(),
            matcher: mo,
            controller: ctrl,
            elapsed: self.started.elapsed(),
        })
    }
}

impl Drop for Pipeline {
    fn drop(&mut self) {
        if self.ingest.is_some() {
            let _ = self.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::runtime::Priority;

    #[test]
    fn the_usb_event_thread_placement_is_part_of_the_placements() {
        let d = Placements::default();
        assert_eq!(d.usb_event, EVENT_THREAD_PLACEMENT);
        // Above every stage, on the core of ingest and the controller.
        let Priority::RealtimeFifo(usb) = d.usb_event.priority else {
            panic!("{d:?}")
        };
        for stage in [d.ingest, d.controller, d.matcher] {
            let Priority::RealtimeFifo(p) = stage.priority else {
                panic!("{d:?}")
            };
            assert!(usb > p, "{d:?}");
        }
        assert_eq!(d.usb_event.core, d.ingest.core);
        assert_eq!(
            Placements::unpinned().usb_event,
            ThreadPlacement::unpinned()
        );
    }

    #[test]
    fn polling_receive_returns_what_is_queued_and_times_out_on_nothing() {
        let (mut tx, mut rx) = RingBuffer::<u32>::new(4);
        let stop = AtomicBool::new(false);
        tx.push(7).unwrap();
        assert_eq!(recv_polling(&mut rx, &stop, Duration::ZERO), Some(7));
        let t0 = Instant::now();
        assert_eq!(
            recv_polling(&mut rx, &stop, Duration::from_millis(20)),
            None
        );
        assert!(t0.elapsed() >= Duration::from_millis(20));
    }

    #[test]
    fn polling_receive_waits_for_a_late_item_and_stops_with_the_pipeline() {
        let (mut tx, mut rx) = RingBuffer::<u32>::new(4);
        let stop = Arc::new(AtomicBool::new(false));
        let producer = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(10));
            tx.push(3).unwrap();
            tx
        });
        assert_eq!(
            recv_polling(&mut rx, &stop, Duration::from_secs(10)),
            Some(3)
        );
        let _tx = producer.join().unwrap();
        // A stopped pipeline ends the wait long before the timeout.
        let flag = Arc::clone(&stop);
        let stopper = std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(10));
            flag.store(true, Ordering::Release);
        });
        let t0 = Instant::now();
        assert_eq!(recv_polling(&mut rx, &stop, Duration::from_secs(10)), None);
        assert!(t0.elapsed() < Duration::from_secs(5));
        stopper.join().unwrap();
    }
}

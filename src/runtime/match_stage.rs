//! The matcher stage: event batches → [`PlaceRecognizer`] (frames, occupancy rule, fast
//! descriptors) → top-k matches against the reference [`Database`] (query mode), or → new
//! references (build mode).
//!
//! Every buffer is sized at start: the descriptor row, the top-k list, the distance scratch
//! (grown by the first query), and in build mode the database and its frame-time list
//! (reserved for [`MatcherSettings::max_references`]; past that, frames are counted as rejected
//! instead of growing the database on the real-time path).
//!
//! A batch that follows a loss ([`super::pool::Batch::follows_loss`]: events dropped for this
//! queue, or lost upstream in the camera, the USB ring or the decoder) marks the camera-time
//! span between the last event before it and its first event as lost. Every frame overlapping
//! such a span is still described and matched, and its result is **flagged**
//! ([`MatchResult::incomplete`], counted in
//! [`crate::runtime::PipelineStats::incomplete_frames`]); it is not skipped.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rtrb::{Consumer, Producer};

use crate::vpr::SEED_DESCRIPTOR_LEN;
use crate::vpr::database::{Database, Quantizer};
use crate::vpr::filters::OccupancyRule;
use crate::vpr::frames::FrameConfig;
use crate::vpr::matcher::Match;
use crate::vpr::recognizer::{Descriptor, DescriptorMode, Outcome, Place, PlaceRecognizer, Role};

use super::SteadyHook;
use super::ingest::micros;
use super::latency::LatencyHistogram;
use super::pool::BatchReceiver;
use super::stats::{Counters, ErrorSlot, MAX_TOP_K, MatchResult, PipelineError, Stage};

/// What the matcher does with each frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MatcherMode {
    /// Store its descriptor as a new reference (a mapping traversal).
    Build,
    /// Match it against the references.
    Query,
}

/// Matcher-stage settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatcherSettings {
    /// Frame windows.
    pub frames: FrameConfig,
    /// Matches reported per query (1..=[`MAX_TOP_K`]).
    pub top_k: usize,
    /// Starting mode.
    pub mode: MatcherMode,
    /// Room reserved for references built in build mode.
    pub max_references: usize,
    /// Frames the occupancy rule rejects are not described.
    pub occupancy: OccupancyRule,
    /// Query a u8-quantised copy of the references (4× less memory traffic per query; the
    /// distances are estimates within rounding of the f32 ones). The copy is made at start and
    /// on every switch to query mode (an allocation outside the steady state).
    pub quantized: bool,
    /// In query mode, also keep every matched frame's descriptor (and its camera time) as a
    /// second database, returned in [`MatcherOutput::queries`]: a query traversal can then serve
    /// as the map of the reverse pair. Room for `max_references` rows is reserved at start, so
    /// recording does not allocate in steady state; frames past that room are counted in
    /// [`crate::runtime::PipelineStats::frames_rejected`] for recording only (they are still
    /// matched).
    pub record_queries: bool,
}

impl Default for MatcherSettings {
    fn default() -> Self {
        Self {
            frames: FrameConfig::default(),
            top_k: 5,
            mode: MatcherMode::Query,
            max_references: 10_000,
            occupancy: OccupancyRule::default(),
            quantized: false,
            record_queries: false,
        }
    }
}

/// Called on the matcher thread with every result (keep it short and allocation-free).
pub type MatchCallback = Box<dyn FnMut(&MatchResult) + Send>;

/// The matcher thread's histograms.
#[derive(Debug, Clone)]
pub struct MatcherHistograms {
    /// Batch holding the frame-closing event decoded → frame closed, µs.
    pub decode_to_frame_close: LatencyHistogram,
    /// Frame closed → match result out (descriptor, match and delivery), µs.
    pub frame_close_to_match: LatencyHistogram,
    /// Batch decoded → match result out, µs.
    pub decode_to_match: LatencyHistogram,
}

/// What the matcher hands back at shutdown.
#[derive(Debug)]
pub struct MatcherOutput {
    /// The reference database (the given one plus any built references).
    pub database: Database,
    /// Camera time (µs) of each reference's frame start; `None` entries for references given
    /// by the embedder.
    pub reference_times_us: Vec<Option<u64>>,
    /// The query frames' descriptors, with [`MatcherSettings::record_queries`] (empty
    /// otherwise).
    pub queries: Database,
    /// Camera time (µs) of each recorded query frame's start.
    pub query_times_us: Vec<u64>,
}

pub(crate) struct MatchStage {
    pub settings: MatcherSettings,
    pub database: Database,
    pub reference_times_us: Vec<Option<u64>>,
    pub batches: BatchReceiver,
    pub results: Producer<MatchResult>,
    pub callback: Option<MatchCallback>,
    pub modes: Consumer<MatcherMode>,
    pub counters: Arc<Counters>,
    pub errors: Arc<ErrorSlot>,
    pub stop: Arc<AtomicBool>,
    pub hook: Option<SteadyHook>,
    pub warmup_frames: u64,
    /// Set once the buffers are sized (and the references quantised), before the first batch.
    pub ready: Arc<AtomicBool>,
}

struct Work {
    places: PlaceRecognizer,
    frames_done: u64,
    decoded_at: Instant,
    error: Option<PipelineError>,
    queries: Database,
    query_times_us: Vec<u64>,
    /// Camera time of the last event pushed, µs.
    last_t_us: u64,
    /// Camera-time span `[from, to]` (µs) in which events were lost and no frame after it has
    /// closed yet.
    loss: Option<(u64, u64)>,
}

impl MatchStage {
    /// Runs until `stop`; returns the histograms and the database.
    pub fn run(mut self) -> (MatcherHistograms, MatcherOutput) {
        let mut h = MatcherHistograms {
            decode_to_frame_close: LatencyHistogram::new("decode_to_frame_close"),
            frame_close_to_match: LatencyHistogram::new("frame_close_to_match"),
            decode_to_match: LatencyHistogram::new("decode_to_match"),
        };
        let settings = self.settings;
        let database = std::mem::replace(&mut self.database, Database::new(SEED_DESCRIPTOR_LEN));
        let building = settings.mode == MatcherMode::Build || database.is_empty();
        let mut places =
            PlaceRecognizer::new(settings.frames, settings.occupancy, DescriptorMode::Fast)
                .with_references(
                    database,
                    settings.top_k.clamp(1, MAX_TOP_K),
                    settings.quantized.then(Quantizer::default),
                );
        if building {
            places.reserve_references(settings.max_references);
            self.reference_times_us.reserve(settings.max_references);
        } else {
            places.set_reference_limit(settings.max_references);
        }
        let mut queries = Database::new(SEED_DESCRIPTOR_LEN);
        let mut query_times_us = Vec::new();
        if settings.record_queries {
            queries.reserve(settings.max_references);
            query_times_us.reserve(settings.max_references);
        }
        places.set_role(role_of(settings.mode));
        let mut w = Work {
            places,
            frames_done: 0,
            decoded_at: Instant::now(),
            error: None,
            queries,
            query_times_us,
            last_t_us: 0,
            loss: None,
        };
        self.ready.store(true, Ordering::Release);
        let mut steady = false;
        while !self.stop.load(Ordering::Acquire) {
            if !steady && w.frames_done >= self.warmup_frames {
                steady = true;
                if let Some(hook) = &self.hook {
                    hook(Stage::Matcher, true);
                }
            }
            if let Ok(mode) = self.modes.pop() {
                w.places.set_role(role_of(mode));
            }
            let Some(batch) = self.batches.pop() else {
                if self.batches.is_abandoned() {
                    break;
                }
                std::thread::sleep(Duration::from_micros(100));
                continue;
            };
            w.decoded_at = batch.decoded_at;
            if batch.follows_loss() {
                let to = batch
                    .events
                    .as_slice()
                    .first()
                    .map_or(w.last_t_us, |e| e.t_us);
                let from = w.loss.map_or(w.last_t_us, |(f, _)| f.min(w.last_t_us));
                w.loss = Some((from, to.max(from)));
            }
            if let Some(e) = batch.events.as_slice().last() {
                w.last_t_us = e.t_us;
            }
            let Work {
                places,
                frames_done,
                decoded_at,
                error,
                queries,
                query_times_us,
                loss,
                ..
            } = &mut w;
            let mut out = Outputs {
                stage: &mut self,
                queries,
                query_times_us,
                decoded_at: *decoded_at,
                frames_done,
                error,
                loss,
                h: &mut h,
            };
            let pushed = places.push_events(batch.events.as_slice(), |p| out.on_place(p));
            if let Err(e) = pushed {
                w.error.get_or_insert(e.into());
            }
            self.batches.recycle(batch);
            if let Some(e) = w.error.take() {
                self.errors.set(e);
                self.stop.store(true, Ordering::Release);
                break;
            }
        }
        if steady && let Some(hook) = &self.hook {
            hook(Stage::Matcher, false);
        }
        (
            h,
            MatcherOutput {
                database: w.places.into_references(),
                reference_times_us: self.reference_times_us,
                queries: w.queries,
                query_times_us: w.query_times_us,
            },
        )
    }
}

fn role_of(mode: MatcherMode) -> Role {
    match mode {
        MatcherMode::Build => Role::Build,
        MatcherMode::Query => Role::Query,
    }
}

/// Where the matcher thread's places go: counters, histograms, the recorded queries, the
/// embedder's callback and queue.
struct Outputs<'a> {
    stage: &'a mut MatchStage,
    queries: &'a mut Database,
    query_times_us: &'a mut Vec<u64>,
    decoded_at: Instant,
    frames_done: &'a mut u64,
    error: &'a mut Option<PipelineError>,
    loss: &'a mut Option<(u64, u64)>,
    h: &'a mut MatcherHistograms,
}

impl Outputs<'_> {
    fn on_place(&mut self, p: &Place<'_>) {
        // Stamped by the recogniser when the frame closed, before its descriptor and match.
        let closed_at = p.closed_at;
        let stage = &mut *self.stage;
        let c = &stage.counters;
        Counters::add(&c.frames, 1);
        self.h
            .decode_to_frame_close
            .record_us(micros(closed_at.saturating_duration_since(self.decoded_at)));
        let start = p.frame.start_us;
        let end = start.saturating_add(p.frame.window_us);
        let incomplete = match *self.loss {
            Some((from, to)) => {
                if start > to {
                    // This frame and every later one begin after the lost span.
                    *self.loss = None;
                }
                end > from && start <= to
            }
            None => false,
        };
        if incomplete {
            Counters::add(&c.incomplete_frames, 1);
        }
        if self.error.is_some() {
            Counters::add(&c.frames_rejected, 1);
            return;
        }
        let mut result = MatchResult {
            incomplete,
            frame_start_us: p.frame.start_us,
            frame_events: p.frame.events,
            closed_at,
            stored_as: None,
            top: [Match {
                reference: 0,
                distance: 0.0,
            }; MAX_TOP_K],
            len: 0,
        };
        match p.outcome {
            Outcome::Rejected | Outcome::NoRoom | Outcome::Described => {
                Counters::add(&c.frames_rejected, 1);
                return;
            }
            Outcome::Stored { index } => {
                stage.reference_times_us.push(Some(p.frame.start_us));
                result.stored_as = Some(index);
                Counters::add(&c.references_stored, 1);
            }
            Outcome::Matched([]) => {}
            Outcome::Matched(top) => {
                for (slot, m) in result.top.iter_mut().zip(top) {
                    *slot = *m;
                }
                result.len = top.len();
                Counters::add(&c.matches, 1);
                if stage.settings.record_queries {
                    self.record_query(p);
                }
            }
        }
        let stage = &mut *self.stage;
        if let Some(cb) = stage.callback.as_mut() {
            cb(&result);
        }
        if stage.results.push(result).is_err() {
            Counters::add(&stage.counters.match_results_dropped, 1);
        }
        let done = Instant::now();
        self.h
            .frame_close_to_match
            .record_us(micros(done.saturating_duration_since(closed_at)));
        self.h
            .decode_to_match
            .record_us(micros(done.saturating_duration_since(self.decoded_at)));
        *self.frames_done += 1;
    }

    /// Keeps a matched frame's descriptor, within the room reserved for it.
    fn record_query(&mut self, p: &Place<'_>) {
        let Some(Descriptor::Fast(d)) = p.descriptor else {
            return;
        };
        if self.queries.len() >= self.stage.settings.max_references {
            Counters::add(&self.stage.counters.frames_rejected, 1);
            return;
        }
        match self.queries.push(d) {
            Ok(_) => self.query_times_us.push(p.frame.start_us),
            Err(e) => *self.error = Some(e.into()),
        }
    }
}

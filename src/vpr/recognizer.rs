//! The place-recognition stage's core, threadless: events in, places out.
//!
//! [`PlaceRecognizer`] joins, in the reference pipeline's order, what every user of the VPR
//! chain needs: the [`FrameBuilder`] that cuts events into 66 ms frames, the occupancy keep rule
//! (step 3), the descriptor (seed mode, bit-exact f64, or fast mode, f32), and — when it holds a
//! reference [`Database`] — storing each place as a reference ([`Role::Build`]) or matching it
//! against them ([`Role::Query`]). The runtime's matcher thread, the evaluation's traversals (of
//! the simulator and of replayed files) drive this one type; a robot with its own threads and event
//! source can drive it directly.
//!
//! Every buffer is sized at construction or by [`PlaceRecognizer::reserve_references`] and
//! [`PlaceRecognizer::set_role`]: in steady state pushing events allocates nothing, as long as a
//! building recognizer stays within the room it reserved (past its limit, places are reported
//! [`Outcome::NoRoom`] instead of growing the database).

use std::time::Instant;

use crate::events::Event;

use super::SEED_DESCRIPTOR_LEN;
use super::database::{Database, DatabaseError, QuantizedDatabase, Quantizer};
use super::descriptor::{DescriptorError, DescriptorExtractor, FramePlanes};
use super::filters::OccupancyRule;
use super::frames::{EventFrame, FrameBuilder, FrameConfig, FrameStats};
use super::kernels::Kernels;
use super::matcher::{Match, MatchError, Matcher, top_k_of};
use crate::simd::Isa;

/// Which descriptor a recognizer computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DescriptorMode {
    /// The reference's 5,590 f64 values, bit-exact (the evaluation's descriptors).
    Seed,
    /// The same definition in f32, within about 1e-6 of seed mode (the real-time matcher's).
    Fast,
}

/// What a recognizer does with each place.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Describe it only (the caller keeps or scores the descriptors).
    Describe,
    /// Store its fast descriptor as a new reference (a mapping traversal).
    Build,
    /// Match its fast descriptor against the references.
    Query,
}

/// A frame's descriptor, as computed in the recognizer's [`DescriptorMode`].
#[derive(Debug, Clone, Copy)]
pub enum Descriptor<'a> {
    /// Seed mode, f64.
    Seed(&'a [f64]),
    /// Fast mode, f32 (the first 5,590 values of a padded row).
    Fast(&'a [f32]),
}

/// What became of one frame.
#[derive(Debug, Clone, Copy)]
pub enum Outcome<'a> {
    /// The occupancy rule rejected it: not a place.
    Rejected,
    /// Described ([`Role::Describe`]).
    Described,
    /// Stored as reference `index` ([`Role::Build`]).
    Stored {
        /// Its index in the references.
        index: usize,
    },
    /// A building recognizer had no room left for it (see
    /// [`PlaceRecognizer::reserve_references`]); it was described, not stored.
    NoRoom,
    /// Matched ([`Role::Query`]): the closest references, closest first (empty when there
    /// are none).
    Matched(&'a [Match]),
}

/// One frame as the recognizer hands it on.
#[derive(Debug, Clone, Copy)]
pub struct Place<'a> {
    /// The frame (its start time, counts and planes).
    pub frame: &'a EventFrame,
    /// Its descriptor; `None` when the frame was rejected.
    pub descriptor: Option<Descriptor<'a>>,
    /// What became of it.
    pub outcome: Outcome<'a>,
    /// Host time the frame closed, before it was described and matched: the start of the
    /// describe-and-match latency.
    pub closed_at: Instant,
}

/// A failure of the chain; the recognizer stops describing once one occurred.
#[derive(Debug, thiserror::Error)]
pub enum RecognizerError {
    /// Computing a descriptor.
    #[error("descriptor: {0}")]
    Descriptor(#[from] DescriptorError),
    /// Matching against the references.
    #[error("matching: {0}")]
    Match(#[from] MatchError),
    /// Storing a reference.
    #[error("database: {0}")]
    Database(#[from] DatabaseError),
    /// An earlier failure stopped the recognizer (it describes nothing more).
    #[error("stopped by an earlier failure")]
    Stopped,
}

/// Frames → occupancy rule → descriptor → store or match (see the module doc).
pub struct PlaceRecognizer {
    builder: FrameBuilder,
    occupancy: OccupancyRule,
    mode: DescriptorMode,
    role: Role,
    extractor: DescriptorExtractor,
    seed: Vec<f64>,
    fast: Vec<f32>,
    references: Database,
    room: usize,
    quantizer: Option<Quantizer>,
    quantized: Option<QuantizedDatabase>,
    matcher: Matcher,
    scores: Vec<f32>,
    top: Vec<Match>,
    top_k: usize,
    error: Option<RecognizerError>,
    stopped: bool,
}

impl PlaceRecognizer {
    /// A recognizer cutting frames with `frames`, keeping those `occupancy` keeps, describing
    /// them in `mode` with the fastest kernels of this CPU, in [`Role::Describe`] with no
    /// references.
    pub fn new(frames: FrameConfig, occupancy: OccupancyRule, mode: DescriptorMode) -> Self {
        Self::with_kernels(frames, occupancy, mode, Kernels::detect())
    }

    /// [`PlaceRecognizer::new`] on the kernels of `isa` (for tests and benchmarks; every
    /// instruction set gives the same places and descriptors).
    pub fn with_isa(
        frames: FrameConfig,
        occupancy: OccupancyRule,
        mode: DescriptorMode,
        isa: Isa,
    ) -> Self {
        Self::with_kernels(frames, occupancy, mode, Kernels::new(isa))
    }

    fn with_kernels(
        frames: FrameConfig,
        occupancy: OccupancyRule,
        mode: DescriptorMode,
        kernels: Kernels,
    ) -> Self {
        Self {
            builder: FrameBuilder::new(frames),
            occupancy,
            mode,
            role: Role::Describe,
            extractor: DescriptorExtractor::with_kernels(kernels),
            seed: vec![
                0.0;
                if mode == DescriptorMode::Seed {
                    SEED_DESCRIPTOR_LEN
                } else {
                    0
                }
            ],
            fast: vec![
                0.0;
                if mode == DescriptorMode::Fast {
                    SEED_DESCRIPTOR_LEN
                } else {
                    0
                }
            ],
            references: Database::new(SEED_DESCRIPTOR_LEN),
            room: 0,
            quantizer: None,
            quantized: None,
            matcher: Matcher::with_kernels(kernels),
            scores: Vec::new(),
            top: Vec::new(),
            top_k: 1,
            error: None,
            stopped: false,
        }
    }

    /// Matches against `references` (fast-mode rows), reporting the `top_k` closest (at
    /// least 1); with `quantizer`, against a u8-quantised copy (4× less memory traffic,
    /// distances within rounding of the f32 ones).
    pub fn with_references(
        mut self,
        references: Database,
        top_k: usize,
        quantizer: Option<Quantizer>,
    ) -> Self {
        self.references = references;
        self.top_k = top_k.max(1);
        self.top = Vec::with_capacity(self.top_k);
        self.quantizer = quantizer;
        self
    }

    /// Sets the most references a building recognizer holds in all (given plus built);
    /// places past it are reported [`Outcome::NoRoom`]. Without a limit it stores none.
    pub fn set_reference_limit(&mut self, total: usize) {
        self.room = total;
    }

    /// Reserves room for `total` references in all and makes that the limit (an allocation,
    /// outside the steady state).
    pub fn reserve_references(&mut self, total: usize) {
        self.references
            .reserve(total.saturating_sub(self.references.len()));
        self.room = total;
    }

    /// Switches role. Entering [`Role::Query`] sizes the distance scratch and, with a
    /// quantizer, quantises the references: an allocation, outside the steady state.
    pub fn set_role(&mut self, role: Role) {
        self.role = role;
        if role == Role::Query {
            self.scores.resize(self.references.len(), 0.0);
            self.quantized = self.quantizer.map(|q| self.references.quantize(q));
        }
    }

    /// The role in force.
    pub fn role(&self) -> Role {
        self.role
    }

    /// The references (those given plus those built).
    pub fn references(&self) -> &Database {
        &self.references
    }

    /// Gives the references back.
    pub fn into_references(self) -> Database {
        self.references
    }

    /// The frame builder's counters (frames, skipped windows, bad events).
    pub fn frame_stats(&self) -> FrameStats {
        self.builder.stats()
    }

    /// Feeds `events` (camera-time ordered), calling `on_place` for every frame they close.
    /// After a failure no further frame is described: the failure is returned, and every later
    /// call returns [`RecognizerError::Stopped`].
    pub fn push_events(
        &mut self,
        events: &[Event],
        mut on_place: impl FnMut(&Place<'_>),
    ) -> Result<(), RecognizerError> {
        if self.stopped {
            return Err(RecognizerError::Stopped);
        }
        let Self {
            builder,
            occupancy,
            mode,
            role,
            extractor,
            seed,
            fast,
            references,
            room,
            quantized,
            matcher,
            scores,
            top,
            top_k,
            error,
            ..
        } = self;
        builder.push_events(events, |frame| {
            if error.is_some() {
                return;
            }
            let closed_at = Instant::now();
            if !occupancy.keeps(frame) {
                on_place(&Place {
                    frame,
                    descriptor: None,
                    outcome: Outcome::Rejected,
                    closed_at,
                });
                return;
            }
            let planes = FramePlanes::from_frame(frame);
            let described = match mode {
                DescriptorMode::Seed => extractor.seed(planes, seed),
                DescriptorMode::Fast => extractor.fast(planes, fast),
            };
            if let Err(e) = described {
                *error = Some(e.into());
                return;
            }
            let outcome = match (*role, *mode) {
                (Role::Describe, _) => Ok(Outcome::Described),
                (Role::Build, DescriptorMode::Fast) if references.len() >= *room => {
                    Ok(Outcome::NoRoom)
                }
                (Role::Build, DescriptorMode::Fast) => references
                    .push(fast)
                    .map(|index| Outcome::Stored { index })
                    .map_err(RecognizerError::from),
                (Role::Query, DescriptorMode::Fast) if references.is_empty() => {
                    top.clear();
                    Ok(Outcome::Matched(&[]))
                }
                (Role::Query, DescriptorMode::Fast) => {
                    let k = *top_k;
                    match quantized {
                        Some(q) => matcher
                            .distances_quantized(q, fast, scores)
                            .map(|()| top_k_of(scores, k, top)),
                        None => matcher.top_k(references, fast, k, top),
                    }
                    .map(|()| Outcome::Matched(top.as_slice()))
                    .map_err(RecognizerError::from)
                }
                // Seed descriptors are not stored or matched here: the database holds f32 rows.
                (Role::Build | Role::Query, DescriptorMode::Seed) => Ok(Outcome::Described),
            };
            match outcome {
                Ok(outcome) => on_place(&Place {
                    frame,
                    descriptor: Some(match mode {
                        DescriptorMode::Seed => Descriptor::Seed(seed),
                        DescriptorMode::Fast => Descriptor::Fast(fast),
                    }),
                    outcome,
                    closed_at,
                }),
                Err(e) => *error = Some(e),
            }
        });
        match self.error.take() {
            Some(e) => {
                self.stopped = true;
                Err(e)
            }
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Polarity;
    use crate::vpr::frames::DEFAULT_WINDOW_US;

    /// `frames` frames of 66 ms; frame `i` has events on a pattern that depends on `i % 3`.
    fn events(frames: u64) -> Vec<Event> {
        let mut v = Vec::new();
        for f in 0..frames {
            let t0 = f * DEFAULT_WINDOW_US;
            for k in 0..4000u64 {
                let x = ((k * 7 + (f % 3) * 101) % 346) as u16;
                let y = ((k * 13 + (f % 3) * 37) % 260) as u16;
                let p = if k % 2 == 0 {
                    Polarity::On
                } else {
                    Polarity::Off
                };
                v.push(Event::new(t0 + k * 10, x, y, p));
            }
        }
        // One more event to close the last frame.
        v.push(Event::new(frames * DEFAULT_WINDOW_US, 0, 0, Polarity::Off));
        v
    }

    fn recognizer(mode: DescriptorMode) -> PlaceRecognizer {
        PlaceRecognizer::with_isa(
            FrameConfig::default(),
            OccupancyRule::default(),
            mode,
            Isa::Scalar,
        )
    }

    #[test]
    fn describe_gives_the_extractors_descriptor_for_every_kept_frame() {
        let ev = events(3);
        let mut r = recognizer(DescriptorMode::Seed);
        let mut extractor = DescriptorExtractor::with_isa(Isa::Scalar);
        let mut n = 0;
        r.push_events(&ev, |p| {
            let Some(Descriptor::Seed(d)) = p.descriptor else {
                panic!("a seed descriptor for every kept frame");
            };
            let mut expected = vec![0.0; SEED_DESCRIPTOR_LEN];
            extractor
                .seed(FramePlanes::from_frame(p.frame), &mut expected)
                .unwrap();
            assert_eq!(d, &expected[..]);
            assert!(matches!(p.outcome, Outcome::Described));
            n += 1;
        })
        .unwrap();
        assert_eq!(n, 3);
    }

    #[test]
    fn a_map_built_then_queried_finds_each_frame_itself() {
        let ev = events(3);
        let mut map = recognizer(DescriptorMode::Fast);
        map.reserve_references(2);
        map.set_role(Role::Build);
        let mut outcomes = Vec::new();
        map.push_events(&ev, |p| {
            outcomes.push(match p.outcome {
                Outcome::Stored { index } => Some(index),
                Outcome::NoRoom => None,
                o => panic!("{o:?}"),
            })
        })
        .unwrap();
        // Room for two: the third place is described but not stored.
        assert_eq!(outcomes, [Some(0), Some(1), None]);
        let refs = map.into_references();
        let mut query = recognizer(DescriptorMode::Fast).with_references(refs, 2, None);
        query.set_role(Role::Query);
        let mut best = Vec::new();
        let mut stamps = Vec::new();
        let before = Instant::now();
        query
            .push_events(&ev, |p| {
                let Outcome::Matched(m) = p.outcome else {
                    panic!("{:?}", p.outcome)
                };
                assert_eq!(m.len(), 2);
                best.push((m[0].reference, m[0].distance));
                // Stamps are ordered and taken within the call (where the stamp sits relative
                // to the descriptor is shown by the latency reports, not checked here).
                stamps.push((p.closed_at, Instant::now()));
            })
            .unwrap();
        let mut last = before;
        for (closed, reported) in stamps {
            assert!(last <= closed && closed <= reported);
            last = reported;
        }
        // Frames 0 and 1 are references 0 and 1 (distance 0); frame 2's pattern is neither's,
        // so it is further from both.
        assert_eq!(best[0], (0, 0.0));
        assert_eq!(best[1], (1, 0.0));
        assert!(best[2].1 > 0.0);
    }

    #[test]
    fn rejected_frames_are_reported_without_a_descriptor() {
        // One event per frame: the occupancy rule rejects such an empty frame.
        let ev: Vec<Event> = (0..4)
            .map(|f| Event::new(f * DEFAULT_WINDOW_US, 5, 5, Polarity::On))
            .collect();
        let mut r = recognizer(DescriptorMode::Fast);
        let mut rejected = 0;
        r.push_events(&ev, |p| {
            assert!(p.descriptor.is_none());
            assert!(matches!(p.outcome, Outcome::Rejected));
            rejected += 1;
        })
        .unwrap();
        assert_eq!(rejected, 3);
    }
}

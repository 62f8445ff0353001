//! The real-time runtime: pinned threads, wait-free queues, latency histograms.
//!
//! ```text
//!  ingest thread (owns the Driver)          controller thread            matcher thread
//!  transfer → decode → copy ──rtrb──▶ RateWindow → Controller     FrameBuilder → descriptor
//!        ▲               └───────────────────────rtrb──────────────────▶ → top-k → embedder
//!        └── write_biases ◀──rtrb── bias writes
//! ```
//!
//! - [`placement`]: pin a thread to a core and raise it to `SCHED_FIFO`, or say why not;
//! - [`latency`]: allocation-free µs histograms and their `.hgrm` / Markdown reports;
//! - [`pool`]: recycled, pre-allocated event batches (free ring + full ring per consumer);
//! - [`pipeline`]: the embedding API ([`Pipeline::builder`]);
//! - [`replay`]: pre-generated events looped in time (benchmarks);
//! - [`file_source`]: AEDAT 2.0 / AEDAT 4.0 files and fastslow recordings streamed into the
//!   emulated camera;
//! - [`report`]: the latency report written to `latency-reports/`.

pub mod control_stage;
pub mod file_source;
pub mod ingest;
pub mod latency;
pub mod match_stage;
pub mod pipeline;
pub mod placement;
pub mod pool;
pub mod replay;
#[doc(hidden)] // the latency-report writer of the bench example, not API
pub mod report;
pub mod stats;

use std::sync::Arc;

pub use control_stage::DEVICE_DROPS_PERIOD;
pub use file_source::{FileSource, FileSourceError, ReplayStatus};
pub use latency::LatencyHistogram;
pub use match_stage::{MatcherMode, MatcherOutput, MatcherSettings};
pub use pipeline::{Pipeline, PipelineBuilder, PipelineHistograms, PipelineReport, Placements};
pub use placement::{PlacementOutcome, Priority, ThreadPlacement, apply_to_current_thread};
pub use replay::ReplaySource;
pub use stats::{ControlUpdate, MAX_TOP_K, MatchResult, PipelineError, PipelineStats, Stage};

/// A stage's steady-state notification: `(stage, entering)`, called on the stage's own thread.
pub type SteadyHook = Arc<dyn Fn(Stage, bool) + Send + Sync>;

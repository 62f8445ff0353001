//! The real-time runtime: thread placement and latency instrumentation.
//!
//! - [`placement`]: pin a thread to a core and raise it to `SCHED_FIFO`, or say why not;
//! - [`latency`]: allocation-free µs histograms and their `.hgrm` / Markdown reports.

pub mod latency;
pub mod placement;

pub use latency::LatencyHistogram;
pub use placement::{PlacementOutcome, Priority, ThreadPlacement, apply_to_current_thread};

//! Visual place recognition (VPR) on event frames: the paper's evaluation pipeline, fast.
//!
//! Data flow (the reference pipeline of the paper's Python evaluation, step by step):
//!
//! 1. [`frames`]: events → non-overlapping windows (66 ms by default) of per-polarity counts at
//!    346 × 260, built incrementally without per-event allocation.
//! 2. [`filters`]: the reference's occupancy keep rule, burst-frame rejection, a learned hot-pixel
//!    filter and stationary-frame rejection.
//! 3. [`descriptor`]: histogram equalisation, grey conversion, 4× area downsampling and 8 × 8 patch
//!    normalisation — a bit-exact *seed* mode (f64, 5,590 values) and a fast f32 mode.
//! 4. [`database`] + [`matcher`]: a padded, 64-byte-aligned reference database and SIMD
//!    mean-absolute-difference matching (top-1, top-k, batched, optional u8 quantisation);
//!    [`sequence`] adds SeqSLAM-style diagonal matching.
//! 5. [`metrics`] + [`plot`]: Recall@N, the reference's precision–recall curve, recall at 99 %
//!    precision, and a PNG plot. NumPy arrays for interop are [`crate::formats::npy`].
//!
//! [`recognizer`] is steps 1, 3, 4 (and the occupancy rule of 2) as one threadless core, events
//! in and places out, driven by the runtime's matcher thread and the evaluation alike.
//!
//! SIMD kernels live in [`kernels`]; see its docs for how AVX2 is selected on x86-64.
//!
//! Section numbers (§) are those of the VPR reference, `docs/reference/vpr-pipeline.md`.

pub mod aligned;
pub mod database;
pub mod descriptor;
pub mod filters;
pub mod frames;
pub mod kernels;
pub mod matcher;
pub mod metrics;
#[cfg(feature = "plots")]
pub mod plot;
pub mod recognizer;
pub mod sequence;

/// Columns of the downsampled (quarter-resolution) grey image: cvRound-free 346 / 4 → 86.
pub const SMALL_WIDTH: usize = 86;
/// Rows of the downsampled grey image: 260 / 4 = 65.
pub const SMALL_HEIGHT: usize = 65;
/// Side of the square patches of patch normalisation, pixels.
pub const PATCH_SIDE: usize = 8;
/// Length of a seed-mode descriptor: 65 × 86 = 5,590 values.
pub const SEED_DESCRIPTOR_LEN: usize = SMALL_WIDTH * SMALL_HEIGHT;
/// Descriptors the reference drops at the start of every traversal (§3 step 6.6); applied by
/// dataset-level tooling, not by the descriptor functions.
pub const REFERENCE_DROPPED_LEADING_DESCRIPTORS: usize = 200;
/// The reference's ground-truth tolerance, metres (strict `<`).
pub const DEFAULT_TOLERANCE_M: f64 = 5.0;

//! # fastslow
//!
//! Fast-and-slow adaptive biasing of an iniVation DAVIS346 event camera, in real time, with visual
//! place recognition (VPR) on the adapted stream — after Nair, Milford and Fischer, "Enhancing
//! Visual Place Recognition via Fast and Slow Adaptive Biasing in Event Cameras", IROS 2024.
//!
//! ## Embedding
//!
//! A robot starts from a [`Pipeline`]: it opens the camera ([`CameraFilter`] picks which), runs
//! USB ingest, the bias controller ([`ControllerKind`]) and the place matcher on pinned threads
//! joined by wait-free queues, and hands back [`MatchResult`]s against a reference
//! [`Database`], [`ControlUpdate`]s (one per 300 ms window) and live [`PipelineStats`].
//!
//! ```
//! use std::time::Duration;
//! use fastslow::{ControllerKind, Database, Pipeline};
//! use fastslow::davis346::emulated::{EmulatorConfig, SyntheticConfig, SyntheticSource};
//!
//! let map = Database::new(fastslow::vpr::SEED_DESCRIPTOR_LEN); // a robot loads its own map
//! let camera = SyntheticSource::new(SyntheticConfig::default()); // `.camera(CameraFilter::default())` for a real DAVIS346
//! let mut pipeline = Pipeline::builder()
//!     .emulated(EmulatorConfig::default(), Box::new(camera))
//!     .controller(ControllerKind::FastSlow)
//!     .reference_database(map)
//!     .start()?;
//! let update = pipeline.recv_control_timeout(Duration::from_secs(5)).expect("a 300 ms window");
//! println!("rate {:.0} events/s, RefrBp word {:#06x}", update.window.rate_hz,
//!          update.biases.word(fastslow::davis346::bias::BiasAddress::RefrBp));
//! let report = pipeline.shutdown()?; // threads joined, camera stopped
//! assert!(report.stats.events > 0);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Layout, along the data flow
//!
//! - camera → events: [`davis346`] (USB driver, wire codec, bias words, configuration
//!   requests, the emulated camera), [`events`] (the event record and batches), [`formats`]
//!   (every file read or written: the fastslow recording, AEDAT 2.0 / 4.0, `.npy`, the
//!   reference database, ROS1 bags and ground-truth CSV; one format enum, one detector);
//! - events → rate → controller → biases: [`control`];
//! - events → frames → descriptors → matches: [`vpr`];
//! - the threads, queues and latency histograms that join them: [`runtime`].
//!
//! ## Features
//!
//! The core above needs no feature. `sim` adds the bias-aware DAVIS346 simulator, `plots` the
//! PR-curve and trace plots, `groundtruth` the ROS1 bag and CSV ground-truth readers (`formats::groundtruth`), `eval` the
//! paper's evaluation (all three), `cli` (a default) the `fastslow` command-line tool, and `capi`
//! (a default) the C API ([`capi`]; the C libraries are built by the `fastslow-capi` crate).
//! A robot depends on `fastslow = { version = "0.1", default-features = false }`.
#![forbid(unsafe_op_in_unsafe_fn)]
#![warn(missing_docs)]

#[cfg(feature = "capi")]
pub mod capi;
pub mod control;
pub mod davis346;
#[cfg(feature = "eval")]
pub mod eval;
pub mod events;
pub mod formats;
pub mod recycle;
pub mod runtime;
#[cfg(feature = "sim")]
pub mod sim;
pub mod simd;
pub mod source;
pub mod vpr;

pub use control::ControllerKind;
pub use davis346::usb::CameraFilter;
pub use runtime::{
    ControlUpdate, MatchResult, MatcherMode, MatcherSettings, Pipeline, PipelineBuilder,
    PipelineReport, PipelineStats,
};
pub use vpr::database::Database;

/// The README's Rust snippets, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
pub struct ReadmeDoctests;

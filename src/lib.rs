//! # fastslow
//!
//! Fast-and-slow adaptive biasing of an iniVation DAVIS346 event camera, in real time, with visual
//! place recognition (VPR) on the adapted stream — after Nair, Milford and Fischer, "Enhancing
//! Visual Place Recognition via Fast and Slow Adaptive Biasing in Event Cameras", IROS 2024.
//!
//! The crate is laid out along the data flow:
//!
//! - camera → events: [`davis346`] (wire codec, bias words, configuration requests) and
//!   [`events`] (the event record and batches);
//! - events → rate → controller → biases: the controller modules;
//! - events → frames → descriptors → matches: the place-recognition modules.
#![forbid(unsafe_op_in_unsafe_fn)]
#![warn(missing_docs)]

pub mod aedat;
pub mod control;
pub mod davis346;
pub mod eval;
pub mod events;
pub mod groundtruth;
pub mod recording;
pub mod runtime;
pub mod sim;
pub mod source;
pub mod vpr;

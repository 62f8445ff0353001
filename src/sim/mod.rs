//! A physically grounded, bias-aware DAVIS346 simulator: the camera when none is attached.
//!
//! A camera drives down a procedurally generated corridor (or one papered with a PNG); every one
//! of the 346 × 260 pixels integrates its log photocurrent through a photoreceptor whose
//! bandwidth follows light and the PrBp/PrSFBp currents, fires ON/OFF events at thresholds set
//! by OnBn/OffBn relative to DiffBn, is held refractory for a time set by RefrBp, and adds shot
//! noise, leak and hot-pixel events at the published rates. The simulator takes the same 16-bit
//! bias words a controller writes to a device. See [`physics`] for every constant and its source.
//!
//! Two ways in:
//! - the [`crate::source::EventSource`] trait (how the emulated USB camera carries it);
//! - the direct API: [`Simulator::run_until`], [`Simulator::set_biases`],
//!   [`Simulator::position_m`], for fast offline evaluation.
//!
//! Time advances in fixed steps ([`SimConfig::step_us`], default 2 ms) on a grid starting at 0.
//! Within a step every pixel's input is a straight line and its photoreceptor is integrated in
//! closed form, with event times interpolated on the exact trajectory, so the step sets the
//! cost, not the timestamp accuracy; 2 ms is short against the fastest pixel's intensity changes
//! at walking speed (pixels whose input changes more are sub-stepped).
//! A bias write takes effect at the first step boundary at or after its time (the real bias
//! generator needs milliseconds to settle anyway), so the event stream does not depend on how
//! callers chunk their `produce`/`run_until` calls. The same configuration and the same
//! sequence of bias writes give a bit-identical event stream.

pub mod camera;
pub mod exp;
pub mod lanes;
#[cfg(target_arch = "x86_64")]
// Crate-private: the AVX-512 event path's lanes (see its module doc).
pub(crate) mod lanes64;
pub mod noise;
pub mod order;
pub mod physics;
pub mod pixel;
pub mod rng;
pub mod scene;
pub mod traversal;
pub mod world;

mod config;
mod simulator;

pub use config::{Brightness, SimConfig, SimError, WorldSource};
pub use simulator::{CUTOFF_REFRESH_US, MAX_DRAWN_LATERAL_M, SimStats, Simulator};

//! Event-rate feedback control of the DAVIS346 biases: the fast-and-slow controller of Nair,
//! Milford and Fischer (IROS 2024), its ablations, and the Delbruck 2021 baselines as jAER's
//! `DVSBiasController` implements them.
//!
//! Data flow: events → [`RateWindow`] (back-to-back τ windows, R = count / span) →
//! [`WindowReport`] → a [`Controller`] (one call per closed window, given the biases on the
//! device) → [`BiasWrites`] (a fixed-capacity list of `(bias, word)`) → the device.
//! [`ControlLoop`] is that chain, threadless (events in, writes out); the runtime's controller
//! thread and the [`ClosedLoop`] harness (which wires it to any
//! [`crate::source::EventSource`]) both drive it.
//!
//! Controllers are trait objects (`Box<dyn Controller + Send>`) so they can be swapped at run
//! time; [`ControllerKind`] names every preset for the CLI. Nothing in the per-window path
//! allocates.

mod bounds;
mod control_loop;
mod fast_slow;
mod harness;
mod jaer;
mod noise;
mod presets;
mod window;
mod writes;

pub use bounds::{BiasBounds, CONTROLLED, SafetyBounds, clamp_code, code_for_current};
pub use control_loop::{ControlLoop, Decision};
pub use fast_slow::{
    Ablation, Calibration, DEFAULT_SLEW_RUNGS, FastLaw, FastSlow, FastSlowConfig,
    PAPER_RATE_HIGH_HZ, PAPER_RATE_LOW_HZ, Saturation, SlowLoop, SlowStep, reference_fine,
};
pub use harness::{ClosedLoop, LoopRecord, LoopSummary};
pub use jaer::{
    JAER_HYSTERESIS, JAER_RATE_HIGH_HZ, JAER_RATE_LOW_HZ, JaerConfig, JaerController, JaerFidelity,
    JaerGoal, RateEstimator, Tweaks, tweak_biases,
};
pub use noise::CorrelationNoiseEstimator;
pub use presets::{ControllerKind, Hold};
pub use window::{PAPER_WINDOW_US, Pushed, RateWindow, WindowClose, WindowReport, rate_hz};
pub use writes::{BiasWrites, MAX_WRITES};

use thiserror::Error;

use crate::davis346::bias::{BiasAddress, BiasSet};

/// A bias controller driven by closed rate windows.
///
/// Contract: [`Controller::start`] is called once before the first window; then
/// [`Controller::on_window`] once per closed window of [`Controller::window_us`], in order. Both
/// receive the words currently on the device and return the writes to issue; every returned word
/// is legal for its bias and inside the controller's safety bounds. Neither call allocates.
pub trait Controller: Send {
    /// Preset name, e.g. `fast-slow` or `rfpr`.
    fn name(&self) -> &str;

    /// Length of the windows this controller wants, µs (the paper's 300 ms by default).
    fn window_us(&self) -> u64 {
        PAPER_WINDOW_US
    }

    /// True when reports must carry a noise-rate estimate ([`WindowReport::noise_rate_hz`]).
    fn needs_noise_estimate(&self) -> bool {
        false
    }

    /// The event-rate band the controller aims for, events/s, if it has one.
    fn band_hz(&self) -> Option<(f64, f64)>;

    /// Writes to issue before the first window (the controller's initial biases).
    fn start(&mut self, device: &BiasSet) -> BiasWrites;

    /// Writes to issue after window `report`, given the biases now on the device.
    fn on_window(&mut self, report: &WindowReport, device: &BiasSet) -> BiasWrites;
}

/// What can be wrong with a controller configuration or name.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControlError {
    /// The rate band is not `0 ≤ low < high`, finite.
    #[error("rate band [{low_hz}, {high_hz}] events/s is not 0 <= low < high")]
    BadBand {
        /// Lower bound, events/s.
        low_hz: f64,
        /// Upper bound, events/s.
        high_hz: f64,
    },
    /// A safety bound holds no programmable code.
    #[error("safety bounds for {bias} [{min_amperes:e}, {max_amperes:e}] A hold no bias code")]
    EmptyBounds {
        /// The bias.
        bias: BiasAddress,
        /// Lower bound, A.
        min_amperes: f64,
        /// Upper bound, A.
        max_amperes: f64,
    },
    /// Another out-of-range parameter.
    #[error("bad controller parameter: {0}")]
    BadParameter(&'static str),
    /// No controller preset has this name.
    #[error(
        "unknown controller '{0}' (expected fast-slow, fast-slow-code, fast-slow-robust, fast, \
         slow, constant, n2, n5, n7, n10, default, rfpr, pxbw, pxth, rfpr-paper-band, \
         pxbw-paper-band or pxth-paper-band)"
    )]
    UnknownController(String),
}

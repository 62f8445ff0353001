//! The simulator's configuration: light level, world, route, biases, step and noise.

use std::sync::Arc;

use thiserror::Error;

use crate::davis346::bias::{BiasError, BiasSet, CurrentModel};

use super::traversal::SpeedProfile;
use super::world::WallImage;

/// What can go wrong building or driving a simulator.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    /// A configuration value out of range.
    #[error("simulator configuration: {0}")]
    Config(String),
    /// A wall image that cannot be used.
    #[error("wall image {path}: {reason}")]
    Image {
        /// File name.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// A bias word that is not legal for its bias.
    #[error(transparent)]
    Bias(#[from] BiasError),
}

/// Scene light level: the paper's aperture settings, as a gain on every photocurrent.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Brightness {
    /// Aperture open: gain 1 (a mid-grey wall gives 125 fA).
    #[default]
    High,
    /// Three stops closed: gain 1/8.
    Medium,
    /// Seven stops closed: gain 1/128. A mid-grey wall gives 1 fA, dark surfaces approach the
    /// 0.5 fA dark current (their contrast is compressed), and the photoreceptor bandwidth is
    /// photocurrent-limited (≈ 10 Hz at mid-grey with jAER's defaults). The anchors of this
    /// choice are the paper's Fig. 2: with its initial biases and RefrBp at the top of its range
    /// the rate stays below R− = 5e5 events/s, so the slow loop steps repeatedly (about ten times
    /// in the first 17 s of a 100 m traversal, until the rate reaches the band), while in high
    /// light it steps only when the robot stops (`tests/control_closed_loop.rs`); jAER's defaults
    /// give ≈ 0.2 M events/s, below the paper's band and inside jAER's own (1e5–1e6).
    Low,
    /// Any other gain (> 0).
    Gain(f64),
}

impl Brightness {
    /// The light gain relative to high brightness.
    pub fn gain(self) -> f64 {
        match self {
            Brightness::High => 1.0,
            Brightness::Medium => 1.0 / 8.0,
            Brightness::Low => 1.0 / 128.0,
            Brightness::Gain(g) => g,
        }
    }
}

impl core::str::FromStr for Brightness {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "high" => Ok(Self::High),
            "medium" => Ok(Self::Medium),
            "low" => Ok(Self::Low),
            _ => match s.parse::<f64>() {
                Ok(g) if g.is_finite() && g > 0.0 && g <= 1e4 => Ok(Self::Gain(g)),
                _ => Err(SimError::Config(format!(
                    "unknown brightness '{s}' (expected high, medium, low or a light gain in \
                     (0, 1e4])"
                ))),
            },
        }
    }
}

/// Where the corridor's appearance comes from.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum WorldSource {
    /// Generated from [`SimConfig::world_seed`].
    #[default]
    Procedural,
    /// Walls papered with an image; floor and ceiling still from the world seed.
    Image(Arc<WallImage>),
}

/// One traversal: the world, the drive, the light, the sensor and its initial biases.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// Seed of the corridor's appearance; equal seeds give the same places.
    pub world_seed: u64,
    /// Seed of this traversal's nuisance: speed profile, lateral offset, flicker, noise.
    pub noise_seed: u64,
    /// Seed of the sensor's fixed pattern (threshold mismatch, hot pixels): one physical camera.
    pub sensor_seed: u64,
    /// Light level.
    pub brightness: Brightness,
    /// Nominal speed, m/s (> 0).
    pub speed_mps: f64,
    /// How the speed varies.
    pub speed_profile: SpeedProfile,
    /// Route (and world) length, metres.
    pub route_length_m: f64,
    /// Where along the route the traversal starts, metres.
    pub start_m: f64,
    /// Camera offset from the corridor centre, metres (positive = right); `None` draws it
    /// uniformly in ±[`MAX_DRAWN_LATERAL_M`](super::MAX_DRAWN_LATERAL_M) from the noise seed.
    pub lateral_offset_m: Option<f64>,
    /// Slow lamp brightness variation on/off.
    pub flicker: bool,
    /// 100 Hz mains ripple of the lamps, ln units (0 = LED lighting).
    pub mains_flicker: f64,
    /// Biases at t = 0.
    pub biases: BiasSet,
    /// How bias codes become currents.
    pub current_model: CurrentModel,
    /// Integration step, µs (100..=10000; default 2000).
    pub step_us: u32,
    /// Shot noise, leak and hot pixels on/off (off isolates signal events).
    pub noise: bool,
    /// Photoreceptor shot noise on/off, with `noise` on (off: leak and hot pixels only, so a
    /// gain that survives it comes from signal events).
    pub shot_noise: bool,
    /// The corridor's appearance.
    pub world: WorldSource,
}

impl Default for SimConfig {
    /// World 1, traversal 1, high brightness, 1 m/s varied drive over 100 m, jAER default biases,
    /// 2 ms steps.
    fn default() -> Self {
        Self {
            world_seed: 1,
            noise_seed: 1,
            sensor_seed: 346,
            brightness: Brightness::High,
            speed_mps: 1.0,
            speed_profile: SpeedProfile::Varied,
            route_length_m: 100.0,
            start_m: 0.0,
            lateral_offset_m: None,
            flicker: true,
            mains_flicker: 0.0,
            biases: BiasSet::jaer_defaults(),
            current_model: CurrentModel::Jaer,
            step_us: 2000,
            noise: true,
            shot_noise: true,
            world: WorldSource::Procedural,
        }
    }
}

/// Checks every value of `c` against its documented range.
pub(super) fn validate(c: &SimConfig) -> Result<(), SimError> {
    let bad = |m: String| Err(SimError::Config(m));
    if !(c.speed_mps > 0.0 && c.speed_mps <= 20.0) {
        return bad(format!("speed {} m/s is outside (0, 20]", c.speed_mps));
    }
    if !(100..=10_000).contains(&c.step_us) {
        return bad(format!("step {} µs is outside 100..=10000", c.step_us));
    }
    let g = c.brightness.gain();
    if !(g > 0.0 && g <= 1e4) {
        return bad(format!("brightness gain {g} is outside (0, 1e4]"));
    }
    if !(0.0..c.route_length_m).contains(&c.start_m) {
        return bad(format!(
            "start {} m is outside the route 0..{} m",
            c.start_m, c.route_length_m
        ));
    }
    if !c.mains_flicker.is_finite() || c.mains_flicker.abs() > 1.0 {
        return bad(format!(
            "mains flicker {} is outside ±1 ln unit",
            c.mains_flicker
        ));
    }
    Ok(())
}

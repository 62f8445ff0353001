//! The Delbruck et al. 2021 baselines as jAER's `DVSBiasController` (1.9.5) runs them: bang-bang
//! tweaks of ±0.01 on jAER's "threshold", "bandwidth" and "max firing rate" sliders, driven by a
//! low-passed event rate (and noise rate) through hysteretic LOW/MEDIUM/HIGH states.
//!
//! | Baseline | Goal | Knob |
//! | --- | --- | --- |
//! | RfPr | [`JaerGoal::LimitEventRate`] | refractory: RefrBp × 8^t (t > 0) or × 100^t (t < 0) |
//! | PxBw | [`JaerGoal::LimitNoise`] | bandwidth: PrSFBp × 30^t and PrBp × 30^t (1.9.5) |
//! | PxTh | [`JaerGoal::BoundEventRate`] | thresholds: OnBn × 10^t, OffBn × 10^−t |
//!
//! Tweaks scale the *preferred* (start-up) current and are re-quantised with
//! [`CurrentModel::Jaer`]'s `coarse_fine_for` (which re-picks the coarse), then clamped into the
//! safety bounds.
//!
//! **Timing.** jAER evaluates per event packet; here the controller runs on 50 ms sub-windows
//! (`sub_window_us`), low-passes the rate with τ = 100 ms (`1 − e^(−Δt/τ)` per sub-window, capped
//! at 10 MEv/s), issues a command at most every 300 ms of camera time, and ignores the sub-windows
//! that start within 100 ms after a command (the bias-change transient).
//!
//! **Noise** (PxBw): the rate of events the [`super::CorrelationNoiseEstimator`] classes as
//! uncorrelated, per pixel, against 0.2 Hz/pixel with the same hysteresis. Without a noise
//! estimate in the report the noise state does not move and LimitNoise issues nothing.
//!
//! **jAER's missing `break`.** In 1.9.5 the BoundEventRate case falls through into
//! LimitEventRate, so PxTh also moves the refractory tweak. The intended behaviour (thresholds
//! only) is the default; [`JaerConfig::fall_through`] reproduces the quirk.

use crate::davis346::bias::{BiasAddress, BiasSet, CurrentModel};
use crate::events::PIXELS;

use super::bounds::{SafetyBounds, clamp_code};
use super::fast_slow::initial_writes;
use super::{BiasWrites, ControlError, Controller, WindowReport};

/// DVSBiasController's goals (TargetSNR is not offered: no baseline of the paper uses it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JaerGoal {
    /// No control.
    None,
    /// Keep the rate in [low, high] with the thresholds (PxTh).
    BoundEventRate,
    /// Keep the rate below high with the refractory period (RfPr).
    LimitEventRate,
    /// Keep the noise rate per pixel below the limit with the bandwidth (PxBw).
    LimitNoise,
}

/// DVSBiasController's parameters, with jAER's defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct JaerConfig {
    /// Preset name.
    pub name: &'static str,
    /// The goal.
    pub goal: JaerGoal,
    /// eventRateLowHz, events/s (1e5).
    pub rate_low_hz: f64,
    /// eventRateHighHz, events/s (1e6).
    pub rate_high_hz: f64,
    /// hysteresisFactor (1.3, clamped to 1..5).
    pub hysteresis: f64,
    /// tweakStepAmount (0.01); tweaks stay in [−1, 1].
    pub tweak_step: f64,
    /// minCommandIntervalMs (300 ms), µs.
    pub min_command_interval_us: u64,
    /// ignoreEventsAfterBiasChangeMs (100 ms), µs.
    pub ignore_after_change_us: u64,
    /// eventRateTauMs (100 ms), µs.
    pub rate_tau_us: u64,
    /// noiseLimitHzPerPixel (0.2 Hz).
    pub noise_limit_hz_per_pixel: f64,
    /// Reproduce jAER 1.9.5's BoundEventRate → LimitEventRate fall-through.
    pub fall_through: bool,
    /// Sub-window the controller runs on, µs (50 ms).
    pub sub_window_us: u64,
    /// Preferred biases the tweaks scale (jAER's DAVIS346 defaults), written at start.
    pub preferred: BiasSet,
    /// Safety bounds.
    pub bounds: SafetyBounds,
    /// Current model for the ratios (jAER's).
    pub model: CurrentModel,
}

impl JaerConfig {
    /// `goal` with jAER's defaults.
    pub fn new(name: &'static str, goal: JaerGoal) -> Self {
        Self {
            name,
            goal,
            rate_low_hz: 1e5,
            rate_high_hz: 1e6,
            hysteresis: 1.3,
            tweak_step: 0.01,
            min_command_interval_us: 300_000,
            ignore_after_change_us: 100_000,
            rate_tau_us: 100_000,
            noise_limit_hz_per_pixel: 0.2,
            fall_through: false,
            sub_window_us: 50_000,
            preferred: BiasSet::jaer_defaults(),
            bounds: SafetyBounds::full(CurrentModel::Jaer),
            model: CurrentModel::Jaer,
        }
    }

    /// RfPr: refractory-period control (LimitEventRate).
    pub fn rfpr() -> Self {
        Self::new("rfpr", JaerGoal::LimitEventRate)
    }

    /// PxBw: bandwidth control (LimitNoise).
    pub fn pxbw() -> Self {
        Self::new("pxbw", JaerGoal::LimitNoise)
    }

    /// PxTh: threshold control (BoundEventRate).
    pub fn pxth() -> Self {
        Self::new("pxth", JaerGoal::BoundEventRate)
    }

    /// Checks band, hysteresis, step and timing.
    pub fn validate(&self) -> Result<(), ControlError> {
        if !(self.rate_low_hz.is_finite()
            && self.rate_high_hz.is_finite()
            && self.rate_low_hz >= 0.0
            && self.rate_low_hz < self.rate_high_hz)
        {
            return Err(ControlError::BadBand {
                low_hz: self.rate_low_hz,
                high_hz: self.rate_high_hz,
            });
        }
        if !(self.tweak_step > 0.0 && self.tweak_step <= 1.0) {
            return Err(ControlError::BadParameter("tweak step must be in (0, 1]"));
        }
        if !self.hysteresis.is_finite() || self.sub_window_us == 0 || self.rate_tau_us == 0 {
            return Err(ControlError::BadParameter(
                "hysteresis must be finite and sub-window and rate tau non-zero",
            ));
        }
        self.bounds.validate(self.model)
    }
}

/// jAER's slider positions, each in [−1, 1]; 0 = the preferred biases.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tweaks {
    /// Threshold tweak: OnBn × 10^t, OffBn × 10^−t (t > 0 raises both thresholds).
    pub threshold: f64,
    /// Bandwidth tweak: PrSFBp × 30^t, PrBp × 30^t.
    pub bandwidth: f64,
    /// Max-firing-rate tweak: RefrBp × 8^t for t > 0, × 100^t for t < 0.
    pub max_firing_rate: f64,
}

/// The (coarse, fine) codes the tweaks give each affected bias, from the `preferred` currents,
/// re-quantised with `model` (before any safety bound).
pub fn tweak_biases(
    preferred: &BiasSet,
    tweaks: Tweaks,
    model: CurrentModel,
) -> [(BiasAddress, (u8, u8)); 5] {
    let t = tweaks;
    let refr_ratio = if t.max_firing_rate > 0.0 {
        8f64.powf(t.max_firing_rate)
    } else {
        100f64.powf(t.max_firing_rate)
    };
    let scaled = |bias: BiasAddress, ratio: f64| {
        let cf = preferred
            .coarse_fine(bias)
            .map_or((0, 1), |c| (c.coarse, c.fine));
        if ratio == 1.0 {
            // An untouched slider leaves the preferred code as loaded (re-quantising could
            // pick another coarse for the same current).
            return (bias, cf);
        }
        let amps = model.current_amperes(cf.0, cf.1) * ratio;
        let code = model
            .coarse_fine_for(amps.min(model.max_current_amperes()))
            .unwrap_or(cf);
        (bias, (code.0, code.1.max(1)))
    };
    [
        scaled(BiasAddress::OnBn, 10f64.powf(t.threshold)),
        scaled(BiasAddress::OffBn, 10f64.powf(-t.threshold)),
        scaled(BiasAddress::PrSFBp, 30f64.powf(t.bandwidth)),
        scaled(BiasAddress::PrBp, 30f64.powf(t.bandwidth)),
        scaled(BiasAddress::RefrBp, refr_ratio),
    ]
}

/// A hysteretic LOW / MEDIUM / HIGH state (DVSBiasController's rate and noise states).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Level {
    Low,
    Medium,
    High,
}

impl Level {
    /// One transition at most per update, as jAER: MEDIUM→LOW below low/h, LOW→MEDIUM above
    /// low·h, MEDIUM→HIGH above high·h, HIGH→MEDIUM below high/h.
    fn update(self, value: f64, low: f64, high: f64, h: f64) -> Level {
        match self {
            Level::Medium if value > high * h => Level::High,
            Level::Medium if value < low / h => Level::Low,
            Level::Low if value > low * h => Level::Medium,
            Level::High if value < high / h => Level::Medium,
            s => s,
        }
    }
}

/// A jAER DVSBiasController baseline (see the module docs).
#[derive(Debug, Clone)]
pub struct JaerController {
    config: JaerConfig,
    tweaks: Tweaks,
    rate_lp_hz: Option<f64>,
    noise_lp_hz: Option<f64>,
    rate_state: Level,
    noise_state: Level,
    last_command_us: Option<u64>,
    ignore_until_us: u64,
    commands: u64,
}

/// jAER's EventRateEstimator cap, events/s.
const MAX_RATE_HZ: f64 = 1e7;

impl JaerController {
    /// A controller for a validated `config`.
    pub fn new(config: JaerConfig) -> Result<Self, ControlError> {
        config.validate()?;
        Ok(Self {
            config,
            tweaks: Tweaks::default(),
            rate_lp_hz: None,
            noise_lp_hz: None,
            rate_state: Level::Medium,
            noise_state: Level::Medium,
            last_command_us: None,
            ignore_until_us: 0,
            commands: 0,
        })
    }

    /// The present slider positions.
    pub fn tweaks(&self) -> Tweaks {
        self.tweaks
    }

    /// The low-passed event rate, events/s (`None` before the first counted sub-window).
    pub fn filtered_rate_hz(&self) -> Option<f64> {
        self.rate_lp_hz
    }

    /// Commands (tweak changes) issued so far.
    pub fn commands(&self) -> u64 {
        self.commands
    }

    fn low_pass(state: &mut Option<f64>, value: f64, span_us: u64, tau_us: u64) -> f64 {
        let v = value.clamp(0.0, MAX_RATE_HZ);
        let alpha = 1.0 - (-(span_us as f64) / tau_us as f64).exp();
        let next = state.map_or(v, |s| s + alpha * (v - s));
        *state = Some(next);
        next
    }

    /// The goal's bang-bang action on the tweaks.
    fn act(&mut self) {
        let step = self.config.tweak_step;
        let t = &mut self.tweaks;
        let limit_event_rate = |t: &mut Tweaks, state: Level| match state {
            Level::High => t.max_firing_rate -= step,
            // Relax back toward the preferred refractory period, never above it.
            Level::Medium | Level::Low if t.max_firing_rate < 0.0 => {
                t.max_firing_rate = (t.max_firing_rate + step).min(0.0);
            }
            _ => {}
        };
        match self.config.goal {
            JaerGoal::None => {}
            JaerGoal::BoundEventRate => {
                match self.rate_state {
                    Level::Low => t.threshold -= step,
                    Level::High => t.threshold += step,
                    Level::Medium => {}
                }
                if self.config.fall_through {
                    limit_event_rate(t, self.rate_state);
                }
            }
            JaerGoal::LimitEventRate => limit_event_rate(t, self.rate_state),
            JaerGoal::LimitNoise => match self.noise_state {
                Level::High => t.bandwidth -= step,
                Level::Low => t.bandwidth += step,
                Level::Medium => {}
            },
        }
        t.threshold = t.threshold.clamp(-1.0, 1.0);
        t.bandwidth = t.bandwidth.clamp(-1.0, 1.0);
        t.max_firing_rate = t.max_firing_rate.clamp(-1.0, 1.0);
    }

    fn writes_for_tweaks(&self, device: &BiasSet) -> BiasWrites {
        let m = self.config.model;
        let mut out = BiasWrites::new();
        for (bias, (c, f)) in tweak_biases(&self.config.preferred, self.tweaks, m) {
            let (c, f) = clamp_code(c, f, self.config.bounds.get(bias, m), m);
            if let Some(mut cf) = device.coarse_fine(bias) {
                cf.coarse = c;
                cf.fine = f;
                cf.enabled = true;
                let word = cf.to_word();
                if word != device.word(bias) {
                    out.push(bias, word);
                }
            }
        }
        out
    }
}

impl Controller for JaerController {
    fn name(&self) -> &str {
        self.config.name
    }

    fn window_us(&self) -> u64 {
        self.config.sub_window_us
    }

    fn needs_noise_estimate(&self) -> bool {
        self.config.goal == JaerGoal::LimitNoise
    }

    fn band_hz(&self) -> Option<(f64, f64)> {
        Some((self.config.rate_low_hz, self.config.rate_high_hz))
    }

    fn start(&mut self, device: &BiasSet) -> BiasWrites {
        initial_writes(
            &self.config.preferred,
            device,
            &self.config.bounds,
            self.config.model,
        )
    }

    fn on_window(&mut self, report: &WindowReport, device: &BiasSet) -> BiasWrites {
        let c = &self.config;
        if report.start_us < self.ignore_until_us {
            return BiasWrites::new();
        }
        let h = c.hysteresis.clamp(1.0, 5.0);
        let (span, tau) = (report.span_us, c.rate_tau_us);
        let rate = Self::low_pass(&mut self.rate_lp_hz, report.rate_hz, span, tau);
        self.rate_state = self
            .rate_state
            .update(rate, c.rate_low_hz, c.rate_high_hz, h);
        if let Some(noise_hz) = report.noise_rate_hz {
            let per_pixel =
                Self::low_pass(&mut self.noise_lp_hz, noise_hz, span, tau) / PIXELS as f64;
            let limit = self.config.noise_limit_hz_per_pixel;
            self.noise_state = self.noise_state.update(per_pixel, limit, limit, h);
        }
        let now = report.end_us();
        let due = self
            .last_command_us
            .is_none_or(|t| now.saturating_sub(t) >= self.config.min_command_interval_us);
        if !due {
            return BiasWrites::new();
        }
        let before = self.tweaks;
        self.act();
        if self.tweaks == before {
            return BiasWrites::new();
        }
        self.commands += 1;
        self.last_command_us = Some(now);
        self.ignore_until_us = now + self.config.ignore_after_change_us;
        self.writes_for_tweaks(device)
    }
}

#[cfg(test)]
mod tests;

//! What a fast-and-slow controller is configured with: the fast law, the slow loop, the band,
//! the start-up calibration and the ablations, with the paper's and the reference code's presets.

use crate::davis346::bias::{BiasAddress, BiasSet, CurrentModel};

use super::super::ControlError;
use super::super::bounds::{SafetyBounds, fine_range_at};

/// How the fast loop turns a rate into a RefrBp code.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FastLaw {
    /// The paper's Eqs. 3–4 in amperes, rounded to the nearest fine at `coarse`.
    Current {
        /// B_r−: RefrBp current at high rates (longest refractory period), A.
        min_amperes: f64,
        /// B_r+: RefrBp current at low rates (shortest refractory period), A.
        max_amperes: f64,
        /// Wire coarse code the sweep runs at.
        coarse: u8,
    },
    /// The reference code: the same line on fine codes (`f32`, truncated toward zero), at the
    /// coarse the device already holds.
    FineCode {
        /// Fine code at high rates.
        fine_min: u8,
        /// Fine code at low rates.
        fine_max: u8,
    },
}

impl FastLaw {
    /// The paper's range: 759.37 pA – 10.25 nA at wire coarse 4 (fine 4..54).
    pub const PAPER: FastLaw = FastLaw::Current {
        min_amperes: 759.37e-12,
        max_amperes: 10.25e-9,
        coarse: 4,
    };
    /// The reference code's range: fine 4..57.
    pub const REFERENCE_CODE: FastLaw = FastLaw::FineCode {
        fine_min: 4,
        fine_max: 57,
    };
}

/// The size of one slow step on each of the four slow biases.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SlowStep {
    /// Fine codes at the bias's present coarse (paper and reference code: 5 each).
    FineCodes {
        /// PrBp step, fine codes.
        pr_bp: u8,
        /// PrSFBp step, fine codes.
        pr_sf_bp: u8,
        /// OnBn step, fine codes.
        on_bn: u8,
        /// OffBn step, fine codes.
        off_bn: u8,
    },
    /// Currents, re-quantised with the controller's model after each step.
    Currents {
        /// ΔB_pr, A.
        pr_bp: f64,
        /// ΔB_sf, A.
        pr_sf_bp: f64,
        /// ΔB_on, A.
        on_bn: f64,
        /// ΔB_off, A.
        off_bn: f64,
    },
}

impl SlowStep {
    /// ±5 fine codes on every slow bias.
    pub const FIVE_FINE: SlowStep = SlowStep::FineCodes {
        pr_bp: 5,
        pr_sf_bp: 5,
        on_bn: 5,
        off_bn: 5,
    };
    /// The paper's ΔB as currents: 1.85 pA, 0.23 pA, 60.55 nA, 14.84 pA.
    pub const PAPER_CURRENTS: SlowStep = SlowStep::Currents {
        pr_bp: 1.85e-12,
        pr_sf_bp: 0.23e-12,
        on_bn: 60.55e-9,
        off_bn: 14.84e-12,
    };
}

/// The slow loop's parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlowLoop {
    /// N: consecutive saturated windows before a step (paper 5, reference code 2).
    pub n_windows: u32,
    /// Step sizes.
    pub step: SlowStep,
    /// A window saturated on the opposite rail resets the other counter (paper: yes; reference
    /// code: no).
    pub reset_on_opposite: bool,
}

/// Start-up calibration of the rate band (EventLAB notes; pixel-model reference §6.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Windows measured before control starts (4 ≈ 1.2 s).
    pub windows: u32,
    /// Below this mean rate (events/s) the band is left alone (1 kEv/s).
    pub min_rate_hz: f64,
    /// Ratio R+ / R− of the re-centred band (5, as the paper's band).
    pub span_ratio: f64,
}

impl Default for Calibration {
    fn default() -> Self {
        Self {
            windows: 4,
            min_rate_hz: 1e3,
            span_ratio: 5.0,
        }
    }
}

/// Everything that defines one fast-and-slow controller.
#[derive(Debug, Clone, PartialEq)]
pub struct FastSlowConfig {
    /// Name shown in logs and the CLI.
    pub name: &'static str,
    /// R−, events/s.
    pub rate_low_hz: f64,
    /// R+, events/s.
    pub rate_high_hz: f64,
    /// Fast loop, `None` = RefrBp held at its initial value.
    pub fast: Option<FastLaw>,
    /// Slow loop, `None` = bandwidth and thresholds held.
    pub slow: Option<SlowLoop>,
    /// Biases written at start for the controlled biases (only those that differ).
    pub initial: BiasSet,
    /// Per-bias safety bounds every written word respects.
    pub bounds: SafetyBounds,
    /// Current model for laws, steps and bounds (jAER's, the paper's).
    pub model: CurrentModel,
    /// Maximum RefrBp move per window in ladder rungs (`None` = unlimited).
    pub slew_limit_rungs: Option<u16>,
    /// Start-up band calibration.
    pub calibration: Option<Calibration>,
    /// Undercounted windows may only throttle.
    pub undercount_throttle_only: bool,
}

/// The paper's band R− = 5·10^5 events/s.
pub const PAPER_RATE_LOW_HZ: f64 = 5e5;
/// The paper's band R+ = 2.5·10^6 events/s.
pub const PAPER_RATE_HIGH_HZ: f64 = 2.5e6;
/// The slew limit used when it is switched on, ladder rungs per window.
pub const DEFAULT_SLEW_RUNGS: u16 = 16;

/// The four published ablations of the controller (paper §V; repository README).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Ablation {
    /// Initial biases only, no control.
    Constant,
    /// Fast loop only.
    Fast,
    /// Slow loop only (RefrBp held).
    Slow,
    /// Both loops (the full controller).
    FastSlow,
}

impl FastSlowConfig {
    /// The controller exactly as published: band 0.5–2.5 MEv/s, RefrBp 759.37 pA – 10.25 nA,
    /// N = 5, ±5-fine slow steps, the paper's initial biases, no extras.
    pub fn paper() -> Self {
        let model = CurrentModel::Jaer;
        Self {
            name: "fast-slow",
            rate_low_hz: PAPER_RATE_LOW_HZ,
            rate_high_hz: PAPER_RATE_HIGH_HZ,
            fast: Some(FastLaw::PAPER),
            slow: Some(SlowLoop {
                n_windows: 5,
                step: SlowStep::FIVE_FINE,
                reset_on_opposite: true,
            }),
            initial: BiasSet::paper_initial(),
            bounds: SafetyBounds::full(model),
            model,
            slew_limit_rungs: None,
            calibration: None,
            undercount_throttle_only: false,
        }
    }

    /// The public reference code's behaviour (N = 2, fine 4..57 truncated, ±5 fine, opposite
    /// rail does not reset the other counter) without its bugs (fines clamped, counters start at
    /// 0).
    pub fn reference_code() -> Self {
        let mut c = Self::paper();
        c.name = "fast-slow-code";
        c.fast = Some(FastLaw::REFERENCE_CODE);
        c.slow = Some(SlowLoop {
            n_windows: 2,
            step: SlowStep::FIVE_FINE,
            reset_on_opposite: false,
        });
        c
    }

    /// The paper's controller with every extra on: slew limit 16 rungs, start-up calibration,
    /// undercounted windows only throttle.
    pub fn robust() -> Self {
        let mut c = Self::paper();
        c.name = "fast-slow-robust";
        c.slew_limit_rungs = Some(DEFAULT_SLEW_RUNGS);
        c.calibration = Some(Calibration::default());
        c.undercount_throttle_only = true;
        c
    }

    /// The paper's controller with loops removed as in ablation `a`.
    pub fn ablation(a: Ablation) -> Self {
        let mut c = Self::paper();
        match a {
            Ablation::Constant => {
                c.name = "constant";
                c.fast = None;
                c.slow = None;
            }
            Ablation::Fast => {
                c.name = "fast";
                c.slow = None;
            }
            Ablation::Slow => {
                c.name = "slow";
                c.fast = None;
            }
            Ablation::FastSlow => {}
        }
        c
    }

    /// The same controller with N = `n` consecutive windows before a slow step.
    pub fn with_n(mut self, n: u32) -> Self {
        if let Some(s) = self.slow.as_mut() {
            s.n_windows = n;
        }
        self
    }

    /// Checks the configuration: an ordered positive band, N ≥ 1, non-empty bounds, a fast-law
    /// range that meets the RefrBp bounds.
    pub fn validate(&self) -> Result<(), ControlError> {
        let band_ok = self.rate_low_hz.is_finite()
            && self.rate_high_hz.is_finite()
            && self.rate_low_hz >= 0.0
            && self.rate_low_hz < self.rate_high_hz;
        if !band_ok {
            return Err(ControlError::BadBand {
                low_hz: self.rate_low_hz,
                high_hz: self.rate_high_hz,
            });
        }
        if let Some(s) = &self.slow
            && s.n_windows == 0
        {
            return Err(ControlError::BadParameter("slow-loop N must be at least 1"));
        }
        self.bounds.validate(self.model)?;
        match self.fast {
            Some(FastLaw::Current {
                min_amperes,
                max_amperes,
                coarse,
            }) => {
                let ok = coarse <= 7
                    && min_amperes.is_finite()
                    && max_amperes.is_finite()
                    && min_amperes > 0.0
                    && min_amperes < max_amperes;
                if !ok {
                    return Err(ControlError::BadParameter(
                        "fast-law RefrBp range must be 0 < min < max at a coarse 0..=7",
                    ));
                }
                let refr = self.bounds.get(BiasAddress::RefrBp, self.model);
                if fine_range_at(coarse, refr, self.model).is_none() {
                    return Err(ControlError::BadParameter(
                        "RefrBp safety bounds hold no fine code at the fast law's coarse",
                    ));
                }
            }
            Some(FastLaw::FineCode { fine_min, fine_max })
                if fine_min == 0 || fine_min >= fine_max =>
            {
                return Err(ControlError::BadParameter(
                    "fast-law fine range must be 1 <= min < max",
                ));
            }
            Some(FastLaw::FineCode { .. }) => {}
            None => {}
        }
        if let Some(c) = &self.calibration {
            let ok = c.windows >= 1 && c.span_ratio > 1.0 && c.min_rate_hz >= 0.0;
            if !ok {
                return Err(ControlError::BadParameter(
                    "calibration needs windows >= 1 and span ratio > 1",
                ));
            }
        }
        Ok(())
    }
}

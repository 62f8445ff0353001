//! The fast-and-slow bias controller (Nair, Milford, Fischer, IROS 2024, §III–IV), its
//! reference-code variant, and the paper's ablations.
//!
//! # Fast loop (Eqs. 3–4)
//!
//! Every window, RefrBp follows a decreasing linear map of the event rate R, clamped:
//! `B_r = B_r+ − (B_r+ − B_r−)/(R+ − R−) · (R − R−)`, clamped to `[B_r−, B_r+]`.
//!
//! **Quantisation** ([`FastLaw::Current`], the paper preset): the current is computed in
//! amperes and rounded to the nearest fine code at a *fixed* coarse (wire 4), so the whole range
//! is one coarse range. The bounds 759.37 pA and 10.25 nA round to fine 4 and 54 at coarse 4
//! (51 levels of 190 pA). A fixed coarse is deliberate: the jAER/libcaer inverse would pick coarse
//! 3 for 759.37 pA, and a coarse switch inside the sweep would make the fast loop jump.
//! [`FastLaw::FineCode`] (the reference-code preset) applies the same line to fine codes in
//! `f32`, truncated toward zero, at whatever coarse the device holds, which makes its rails
//! asymmetric (top rail iff R ≤ R−, bottom rail from ≈ 2.4623 MEv/s).
//!
//! # Slow loop (Eqs. 5–6)
//!
//! When the fast loop is saturated for `N` consecutive windows — the rate is out of band *and*
//! RefrBp is on the rail the law asks for — one step is applied to the four slow biases:
//! too few events ⇒ PrBp +, PrSFBp +, OnBn −, OffBn + (more bandwidth, lower thresholds), too many
//! ⇒ the opposite. On the wire the threshold step is −OnBn / +OffBn because more OffBn current
//! means a smaller |θ_OFF|. The counter restarts after a step; an unsaturated window resets both
//! counters; a window on the opposite rail resets the other counter unless
//! [`SlowLoop::reset_on_opposite`] is off (the reference code's behaviour).
//!
//! **Quantisation** ([`SlowStep::FineCodes`], both presets): ±5 fine codes at the coarse each
//! bias currently has, clamped to 1..=255 and to the safety bounds. At the start-up coarses these
//! are the paper's ΔB (1.855 pA, 0.232 pA, 60.78 nA, 14.84 pA). [`SlowStep::Currents`] steps the
//! current instead and re-quantises (coarse re-picked, at least one ladder rung per step).
//!
//! # Beyond the paper (all off in the paper and reference presets)
//!
//! - [`FastSlowConfig::slew_limit_rungs`]: RefrBp moves at most this many ladder rungs per
//!   window (16 when on), against the limit cycle on the flat-then-steep RefrBp response.
//! - [`FastSlowConfig::calibration`]: the first windows hold the biases and measure the rate;
//!   the band is then re-centred on it, `[R/√5, R·√5]`, unless the rate was below 1 kEv/s.
//! - [`FastSlowConfig::undercount_throttle_only`]: an undercounted window (events dropped before
//!   counting) may only throttle — RefrBp never rises and a "too few events" window is not
//!   counted toward an opening slow step.
//!
//! The "hunting" state of the EventLAB notes is not implemented.
//!
//! # State and bounds
//!
//! The controller keeps no copy of the biases: each call starts from the device words passed in,
//! so clamping at a safety bound cannot wind up. Unchanged words are not re-sent (the reference
//! code re-sends RefrBp every window).

use crate::davis346::bias::{
    BiasAddress, BiasSet, CoarseFine, CurrentModel, ladder_index, ladder_rung,
};

use super::bounds::{
    BiasBounds, CONTROLLED, SafetyBounds, clamp_code, code_for_current, fine_range_at, word_for,
};
use super::{BiasWrites, ControlError, Controller, WindowReport};

mod config;

pub use config::{
    Ablation, Calibration, DEFAULT_SLEW_RUNGS, FastLaw, FastSlowConfig, PAPER_RATE_HIGH_HZ,
    PAPER_RATE_LOW_HZ, SlowLoop, SlowStep,
};

/// The four slow biases with the sign of their step when the sensor must open up
/// (too few events): PrBp +, PrSFBp +, OnBn −, OffBn +.
const SLOW_BIASES: [(BiasAddress, i8); 4] = [
    (BiasAddress::PrBp, 1),
    (BiasAddress::PrSFBp, 1),
    (BiasAddress::OnBn, -1),
    (BiasAddress::OffBn, 1),
];

/// Which way the fast loop is railed after a window.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Saturation {
    /// Too few events and RefrBp at its largest current: the sensor must open up.
    Low,
    /// Too many events and RefrBp at its smallest current: the sensor must throttle.
    High,
}

/// The fast-and-slow controller (see the module docs).
#[derive(Debug, Clone)]
pub struct FastSlow {
    config: FastSlowConfig,
    band_hz: (f64, f64),
    low_run: u32,
    high_run: u32,
    calibration_left: u32,
    calibration_sum_hz: f64,
    calibration_n: u32,
    slow_steps: u64,
}

impl FastSlow {
    /// A controller for a validated `config`.
    pub fn new(config: FastSlowConfig) -> Result<Self, ControlError> {
        config.validate()?;
        Ok(Self {
            band_hz: (config.rate_low_hz, config.rate_high_hz),
            low_run: 0,
            high_run: 0,
            calibration_left: config.calibration.map_or(0, |c| c.windows),
            calibration_sum_hz: 0.0,
            calibration_n: 0,
            slow_steps: 0,
            config,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &FastSlowConfig {
        &self.config
    }

    /// Consecutive windows railed low / high so far (the slow loop's counters).
    pub fn counters(&self) -> (u32, u32) {
        (self.low_run, self.high_run)
    }

    /// Slow steps taken so far.
    pub fn slow_steps(&self) -> u64 {
        self.slow_steps
    }

    fn bounds(&self, bias: BiasAddress) -> BiasBounds {
        self.config.bounds.get(bias, self.config.model)
    }

    /// The fast loop: the RefrBp code to apply and whether the law asks for a rail.
    fn fast_update(
        &self,
        law: FastLaw,
        report: &WindowReport,
        refr: CoarseFine,
    ) -> (u8, u8, Option<Saturation>) {
        let m = self.config.model;
        let (lo_hz, hi_hz) = self.band_hz;
        let rate = report.rate_hz;
        let (coarse, law_lo, law_hi, target, wants) = match law {
            FastLaw::Current {
                min_amperes,
                max_amperes,
                coarse,
            } => {
                let x = ((rate - lo_hz) / (hi_hz - lo_hz)).clamp(0.0, 1.0);
                let amps = max_amperes - x * (max_amperes - min_amperes);
                let lo = nearest_fine(coarse, min_amperes, m);
                let hi = nearest_fine(coarse, max_amperes, m);
                let f = nearest_fine(coarse, amps, m).clamp(lo, hi);
                let wants = if rate < lo_hz {
                    Some(Saturation::Low)
                } else if rate > hi_hz {
                    Some(Saturation::High)
                } else {
                    None
                };
                (coarse, lo, hi, f, wants)
            }
            FastLaw::FineCode { fine_min, fine_max } => {
                let s = reference_fine(rate, self.band_hz, fine_min, fine_max);
                let wants = if s == fine_max {
                    Some(Saturation::Low)
                } else if s == fine_min {
                    Some(Saturation::High)
                } else {
                    None
                };
                (refr.coarse, fine_min, fine_max, s, wants)
            }
        };
        // Intersect the law's range with the safety bounds at this coarse.
        let (lo, hi) = match fine_range_at(coarse, self.bounds(BiasAddress::RefrBp), m) {
            Some((b_lo, b_hi)) if b_lo <= law_hi && b_hi >= law_lo => {
                (law_lo.max(b_lo), law_hi.min(b_hi))
            }
            Some(r) => r,
            None => (law_lo, law_hi),
        };
        let mut fine = target.clamp(lo, hi);
        if let Some(limit) = self.config.slew_limit_rungs
            && refr.coarse == coarse
            && refr.fine >= 1
        {
            fine = slew_limited(refr.fine, fine, coarse, limit).clamp(lo, hi);
        }
        // Bounds that exclude this whole coarse range move the code to another coarse.
        let (coarse, fine_out) = clamp_code(coarse, fine, self.bounds(BiasAddress::RefrBp), m);
        let mut wants = wants;
        if self.config.undercount_throttle_only && report.undercounted() {
            // The true rate is at least the measured one: never open the sensor up on it.
            let now = m.current_amperes(refr.coarse, refr.fine);
            if m.current_amperes(coarse, fine_out) > now {
                return (refr.coarse, refr.fine, None);
            }
            if wants == Some(Saturation::Low) {
                wants = None;
            }
        }
        let at_rail = match wants {
            Some(Saturation::Low) => fine == hi,
            Some(Saturation::High) => fine == lo,
            None => false,
        };
        (coarse, fine_out, if at_rail { wants } else { None })
    }

    /// Saturation without a fast loop: the rate alone (Eqs. 5–6).
    fn rate_saturation(&self, report: &WindowReport) -> Option<Saturation> {
        let (lo, hi) = self.band_hz;
        if report.rate_hz < lo {
            if self.config.undercount_throttle_only && report.undercounted() {
                return None;
            }
            Some(Saturation::Low)
        } else if report.rate_hz > hi {
            Some(Saturation::High)
        } else {
            None
        }
    }

    /// Advances the counters; returns the direction of a slow step due now.
    fn count_saturation(&mut self, sat: Option<Saturation>, slow: SlowLoop) -> Option<Saturation> {
        match sat {
            None => {
                self.low_run = 0;
                self.high_run = 0;
                None
            }
            Some(Saturation::Low) => {
                self.low_run += 1;
                if slow.reset_on_opposite {
                    self.high_run = 0;
                }
                (self.low_run >= slow.n_windows).then(|| {
                    self.low_run = 0;
                    Saturation::Low
                })
            }
            Some(Saturation::High) => {
                self.high_run += 1;
                if slow.reset_on_opposite {
                    self.low_run = 0;
                }
                (self.high_run >= slow.n_windows).then(|| {
                    self.high_run = 0;
                    Saturation::High
                })
            }
        }
    }

    /// One slow step in direction `dir` on the four slow biases.
    fn slow_step(&self, dir: Saturation, step: SlowStep, device: &BiasSet, out: &mut BiasWrites) {
        let m = self.config.model;
        for (i, &(bias, open_sign)) in SLOW_BIASES.iter().enumerate() {
            let Some(cf) = device.coarse_fine(bias) else {
                continue;
            };
            let sign = match dir {
                Saturation::Low => open_sign,
                Saturation::High => -open_sign,
            };
            let b = self.bounds(bias);
            let (c, f) = match step {
                SlowStep::FineCodes {
                    pr_bp,
                    pr_sf_bp,
                    on_bn,
                    off_bn,
                } => {
                    let size = [pr_bp, pr_sf_bp, on_bn, off_bn][i] as i16;
                    let fine = (cf.fine as i16 + sign as i16 * size).clamp(1, 255) as u8;
                    clamp_code(cf.coarse, fine, b, m)
                }
                SlowStep::Currents {
                    pr_bp,
                    pr_sf_bp,
                    on_bn,
                    off_bn,
                } => {
                    let size = [pr_bp, pr_sf_bp, on_bn, off_bn][i];
                    let now = m.current_amperes(cf.coarse, cf.fine);
                    let (c, f) = code_for_current(now + sign as f64 * size, b, m);
                    if (c, f) == (cf.coarse, cf.fine) {
                        // A step smaller than half a code must still move one rung.
                        let i = ladder_index(c, f) as i32 + sign as i32;
                        let (c2, f2) = ladder_rung(i.clamp(1, 2040) as u16);
                        clamp_code(c2, f2, b, m)
                    } else {
                        (c, f)
                    }
                }
            };
            push_if_changed(device, bias, c, f, out);
        }
    }

    /// Start-up calibration; returns true while it still holds the biases.
    fn calibrate(&mut self, report: &WindowReport) -> bool {
        let Some(cal) = self.config.calibration else {
            return false;
        };
        if self.calibration_left == 0 {
            return false;
        }
        if !report.undercounted() {
            self.calibration_sum_hz += report.rate_hz;
            self.calibration_n += 1;
        }
        self.calibration_left -= 1;
        if self.calibration_left == 0 && self.calibration_n > 0 {
            let mean = self.calibration_sum_hz / self.calibration_n as f64;
            if mean >= cal.min_rate_hz && mean > 0.0 {
                let half = cal.span_ratio.sqrt();
                self.band_hz = (mean / half, mean * half);
            }
        }
        true
    }
}

/// The fine code at `coarse` whose current is nearest `amperes` (1..=255).
fn nearest_fine(coarse: u8, amperes: f64, model: CurrentModel) -> u8 {
    let unit = model.current_amperes(coarse, 255) / 255.0;
    let guess = (amperes / unit).round().clamp(1.0, 255.0) as i32;
    let err = |f: i32| (model.current_amperes(coarse, f as u8) - amperes).abs();
    let mut best = guess;
    for f in [guess - 1, guess + 1] {
        if (1..=255).contains(&f) && err(f) < err(best) {
            best = f;
        }
    }
    best as u8
}

/// The reference code's fast law: `trunc(max − (max − min)·(R − R−)/(R+ − R−))` in `f32`,
/// clamped to `[min, max]`.
pub fn reference_fine(rate_hz: f64, band_hz: (f64, f64), fine_min: u8, fine_max: u8) -> u8 {
    let (lo, hi) = (band_hz.0 as f32, band_hz.1 as f32);
    let span = (fine_max - fine_min) as f32;
    let s = fine_max as f32 - span * (rate_hz as f32 - lo) / (hi - lo);
    let s = if s.is_finite() { s.trunc() } else { 0.0 };
    s.clamp(fine_min as f32, fine_max as f32) as u8
}

/// The fine at `coarse` nearest `target` whose ladder rung is within `limit` rungs of the
/// present fine, moving at least one fine code toward the target.
fn slew_limited(present: u8, target: u8, coarse: u8, limit: u16) -> u8 {
    let from = ladder_index(coarse, present);
    let mut f = target;
    while f != present && ladder_index(coarse, f).abs_diff(from) > limit {
        f = if target > present { f - 1 } else { f + 1 };
    }
    if f == present && target != present {
        // A limit smaller than one fine code of this coarse: step one code anyway.
        return if target > present {
            present + 1
        } else {
            present - 1
        };
    }
    f
}

fn push_if_changed(
    device: &BiasSet,
    bias: BiasAddress,
    coarse: u8,
    fine: u8,
    out: &mut BiasWrites,
) {
    if let Some(word) = word_for(device, bias, coarse, fine)
        && word != device.word(bias)
    {
        out.push(bias, word);
    }
}

/// Start-up writes shared by every controller: the controlled biases of `initial`, clamped into
/// `bounds`, where they differ from the device.
pub(crate) fn initial_writes(
    initial: &BiasSet,
    device: &BiasSet,
    bounds: &SafetyBounds,
    model: CurrentModel,
) -> BiasWrites {
    let mut out = BiasWrites::new();
    for bias in CONTROLLED {
        if let Some(cf) = initial.coarse_fine(bias) {
            let (c, f) = clamp_code(cf.coarse, cf.fine, bounds.get(bias, model), model);
            push_if_changed(device, bias, c, f, &mut out);
        }
    }
    out
}

impl Controller for FastSlow {
    fn name(&self) -> &str {
        self.config.name
    }

    fn band_hz(&self) -> Option<(f64, f64)> {
        Some(self.band_hz)
    }

    fn start(&mut self, device: &BiasSet) -> BiasWrites {
        initial_writes(
            &self.config.initial,
            device,
            &self.config.bounds,
            self.config.model,
        )
    }

    fn on_window(&mut self, report: &WindowReport, device: &BiasSet) -> BiasWrites {
        let mut out = BiasWrites::new();
        if self.calibrate(report) {
            return out;
        }
        let mut refr_code = None;
        let sat = match (self.config.fast, device.coarse_fine(BiasAddress::RefrBp)) {
            (Some(law), Some(refr)) => {
                let (c, f, sat) = self.fast_update(law, report, refr);
                refr_code = Some((c, f));
                sat
            }
            _ => self.rate_saturation(report),
        };
        if let Some(slow) = self.config.slow
            && let Some(dir) = self.count_saturation(sat, slow)
        {
            self.slow_steps += 1;
            self.slow_step(dir, slow.step, device, &mut out);
        }
        // The reference code sends the slow step first, then RefrBp.
        if let Some((c, f)) = refr_code {
            push_if_changed(device, BiasAddress::RefrBp, c, f, &mut out);
        }
        out
    }
}

#[cfg(test)]
mod tests;

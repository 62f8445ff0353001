//! Bias currents → pixel physics: contrast thresholds, refractory period, photoreceptor
//! bandwidth, noise rates and bias-change transients.
//!
//! Every constant below names its source. "jAER" = `DavisConfig.java` (pixel-model reference
//! §4.2); "v2e" = SensorsINI/v2e (§1); "calibrated" = chosen for this simulator so that the
//! published *shapes* (θ ∝ ln of a current ratio, T_refr ∝ 1/I, f3dB ∝ I, noise = f3dB·G(θ/σn))
//! give the event rates of the fast-and-slow paper (0.5–2.5 M events/s at high brightness with
//! jAER's defaults, < 0.5 M events/s in low light) and the hardware lessons of §6.
//!
//! Units: log intensities are natural-log units ("ln units") of photocurrent relative to 1 fA;
//! currents in amperes; times in µs unless the name says otherwise; rates in Hz (events/s).
//!
//! Section numbers (§) are those of the pixel-model reference,
//! `docs/reference/pixel-model-and-bias-physics.md`.

use crate::davis346::bias::{BiasAddress, BiasSet, CurrentModel};

/// jAER's threshold factor (κn/κp²)/(C1/C2) with κn = κp = 0.7 and C1/C2 = 20: θ in ln units per
/// ln unit of the OnBn/DiffBn (or OffBn/DiffBn) current ratio.
pub const THR_FAC: f64 = (0.7 / (0.7 * 0.7)) / 20.0;

/// Per-pixel threshold mismatch, 1σ in ln units (v2e's `sigma_thres` default 0.03). Additive:
/// it models transistor V_T mismatch in the comparator, which shifts ln(I_on/I_diff) by a fixed
/// amount per pixel whatever the bias.
pub const THETA_MISMATCH_SIGMA: f64 = 0.03;

/// Smallest contrast threshold a pixel can have, ln units (v2e clamps at 0.01 as well).
pub const THETA_MIN: f64 = 0.01;

/// Elementary charge in coulombs (for photocurrent shot noise).
pub const ELECTRON_CHARGE_C: f64 = 1.602_176_634e-19;

/// Photocurrent-limited input pole of the photoreceptor per ampere of photocurrent, Hz/A
/// (calibrated: the law is published, the scale is fixed by the noise anchor below).
///
/// The DVS front end is Delbruck's adaptive photoreceptor (Delbruck & Mead 1994): the photodiode
/// node is charged by the photocurrent through the feedback transistor, so its time constant is
/// C·U_T/I_ph divided by the loop gain, and the amplifier output (∝ PrBp) and the source follower
/// (∝ PrSFBp) add poles set by bias currents. In dim light the input pole is by far the slowest
/// and the bandwidth is **proportional to the photocurrent**, whatever the biases: v2e scales its
/// cutoff by the pixel intensity, IEBCS makes τ ∝ 1/lux, and Graça, McReynolds & Delbruck 2023
/// ("Shining light on the DVS pixel", CVPRW) describe the DAVIS bandwidth as photocurrent-limited
/// at low illumination and bias-limited at high illumination. We treat the three poles as first
/// order in series (time constants add, see [`cutoff_hz`]), so raising PrBp or PrSFBp widens the
/// bandwidth of bright pixels and barely moves dark ones.
///
/// The same pole filters the photocurrent's own shot noise, so in the dark the RMS noise is
/// σn = √(π·q·K_in) whatever the light ([`shot_noise_sigma`]): the scale of K_in is the scale of
/// the dark-light noise. 8e15 Hz/A gives σn ≈ 0.063 ln units and, with jAER's default biases in
/// low light, ≈ 0.4 shot-noise events/s per pixel, twice jAER's DVSBiasController noise limit
/// (`noiseLimitHzPerPixel` = 0.2 Hz, the background rate its authors treat as the border of a
/// noisy DAVIS346; `tests/sim_calibration.rs`). A mid-grey wall (125 fA) in high light then has a
/// 1 kHz input pole and, with jAER's defaults, a 62.5 Hz cutoff (in series with the 200 Hz
/// amplifier and the 100 Hz source follower); in low light ([`crate::sim::Brightness::Low`],
/// 1 fA plus the 0.5 fA dark current) its cutoff is 10 Hz.
pub const PHOTO_POLE_HZ_PER_A: f64 = 8e15;

/// Amplifier pole per ampere of PrBp, Hz/A (calibrated, linear in the bias current as every
/// subthreshold pole): 200 Hz at jAER's default 17.8 pA, 495 Hz at the paper's 44.16 pA.
pub const PR_POLE_HZ_PER_A: f64 = 1.12e13;

/// Bandwidth per ampere of PrSFBp (source follower), Hz/A (calibrated). jAER's formula
/// f3dB = I/(2π·U_T·C1) with C1 = 131 fF gives 4.85e13 Hz/A, i.e. 4.5 Hz for jAER's own default
/// PrSFBp (0.093 pA) — a camera that cannot see a walking person, contradicting the paper's
/// default-parameter results at high brightness. We keep the linear law but use an effective
/// load of 5.9 fF (1.08e15 Hz/A): 100 Hz at jAER's default, 1.6 kHz at the paper's 1.48 pA.
/// In bright light this pole limits the bandwidth, as jAER's formula assumes.
pub const SF_POLE_HZ_PER_A: f64 = 1.08e15;

/// Excess factor of the photoreceptor noise over pure photocurrent shot noise. 1: the model
/// assumes no noise beyond the photocurrent's own shot noise, so that the only noise scale is the
/// input pole's ([`PHOTO_POLE_HZ_PER_A`]). σn² = E·π·q·f3dB/I stops growing in the dark
/// (f3dB ∝ I there), and the noise event rate f3dB·G(θ/σn) (v2e's fit to Graça & Delbruck 2021,
/// [`noise_cubic`]) is then set by the thresholds: lowering them costs noise steeply.
pub const NOISE_EXCESS_FACTOR: f64 = 1.0;

/// Effective charge the refractory transistor must deliver before the pixel leaves reset, in
/// coulombs (calibrated): T_refr = Q / I_RefrBp. jAER's guesstimate C·V = 20 fF · 0.8 V = 16 fC
/// gives µs refractory periods, which make the event rate independent of RefrBp — contrary to
/// hardware (§6.1), where RefrBp moves the rate strongly. Q = 8 pC (≈ 500× jAER's; equivalently
/// the in-pixel refractory transistor carries ≈ 1/500 of the programmed bias) puts the reference
/// controller's range (coarse 4, fine 4..57 = 0.76–10.8 nA) at T_refr = 10.5 ms … 0.74 ms and
/// jAER's default (4.75 nA) at 1.7 ms: long periods cap the bursts along strong edges (the flat
/// low end of the response), short ones leave the reset incomplete ([`RESET_SETTLE_US`]) and let
/// edges burst (the steep top).
pub const REFRACTORY_CHARGE_C: f64 = 8e-12;

/// Settling time constant of the differencing amplifier's reset, µs (calibrated). During the
/// refractory period the reset switch pulls the memorised level onto the signal; it settles as
/// e^(−t/τ). A refractory period of a few τ resets fully; a shorter one leaves part of the last
/// step on the capacitor, so the next event of the same polarity comes early and an edge fires a
/// burst. This is what makes short refractory periods (high RefrBp) expensive on hardware: the
/// rate is flat over most of the RefrBp range and climbs steeply at its top (§6.1). With
/// [`REFRACTORY_CHARGE_C`], the controller's range leaves 0.5 % (fine 4), 43 % (jAER's fine 25)
/// and 69 % (fine 57) of the step behind.
pub const RESET_SETTLE_US: f64 = 2000.0;

/// Largest residual a reset can leave (a minimal reset pulse always removes a tenth), so that a
/// vanishing refractory period makes a pixel ring at its refractory rate instead of forever.
pub const RESET_RESIDUAL_MAX: f64 = 0.9;

/// Fraction of an event's threshold step still on the differencing capacitor when a refractory
/// period of `refractory_us` ends, for a reset settling with `settle_us` (0 = ideal reset).
#[inline]
pub fn reset_residual(refractory_us: f64, settle_us: f64) -> f64 {
    if settle_us <= 0.0 {
        return 0.0;
    }
    (-refractory_us / settle_us).exp().min(RESET_RESIDUAL_MAX)
}

/// Leakage that keeps the refractory period finite when RefrBp is off, amperes (calibrated,
/// junction-leakage scale): T_refr ≤ Q / 1 pA = 24 s.
pub const REFRACTORY_LEAK_A: f64 = 1e-12;

/// Per-pixel refractory mismatch, 1σ of ln(T) (calibrated, transistor mismatch scale).
pub const REFRACTORY_MISMATCH_SIGMA: f64 = 0.1;

/// ON leak events per pixel per second at full (high-brightness) light, at θ_ON = 0.2 (v2e CLI:
/// 0.01 Hz at normal illumination; the noisy preset 0.1 Hz). Leak grows with light (parasitic
/// photocurrent, Nozaki & Delbruck 2017), hence the split into a floor and a light-proportional
/// part.
pub const LEAK_HZ_FLOOR: f64 = 0.01;
/// Light-proportional part of the leak rate at light gain 1, Hz per pixel (see [`LEAK_HZ_FLOOR`]).
pub const LEAK_HZ_PER_GAIN: f64 = 0.09;
/// The ON threshold at which the leak rates above hold, ln units. Leak is a fixed drift of the
/// memorised level in ln units per second, so its event rate scales as this over θ_ON.
pub const LEAK_THETA_REF: f64 = 0.2;
/// Per-pixel spread of the leak rate in decades, 1σ (v2e `noise_rate_cov_decades` = 0.1).
pub const LEAK_SPREAD_DECADES: f64 = 0.1;

/// How strongly a bias change kicks every pixel's differencing node, ln units per ln unit of the
/// current ratio I_new/I_old (calibrated; no published value). The bias generator's outputs are
/// shared by all pixels and settle with a transient; coupled onto the floating differencing
/// node it makes "a short period of noise events across all pixels" (paper). 0.3 turns one
/// 5-fine-code PrSFBp step of the controller (ratio 37/32) into a kick of 0.044 ln units, which
/// fires the ~10 % of pixels that sit that close to a threshold within a millisecond.
pub const TRANSIENT_COUPLING: f64 = 0.3;
/// Settling time constant of a bias-change transient, µs (calibrated, bias-buffer scale).
pub const TRANSIENT_SETTLE_US: f64 = 3_000.0;
/// Per-pixel spread of the transient coupling, 1σ relative (capacitor mismatch).
pub const TRANSIENT_COUPLING_SPREAD: f64 = 0.5;

/// The physical parameters of the array implied by one bias setting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelPhysics {
    /// Nominal ON threshold, ln units (> 0).
    pub theta_on: f64,
    /// Nominal OFF threshold magnitude, ln units (> 0).
    pub theta_off: f64,
    /// Nominal refractory period, µs.
    pub refractory_us: f64,
    /// Reset settling time constant, µs ([`RESET_SETTLE_US`]).
    pub reset_settle_us: f64,
    /// Source-follower (PrSFBp) pole, Hz.
    pub sf_pole_hz: f64,
    /// Photoreceptor amplifier (PrBp) pole, Hz.
    pub pr_pole_hz: f64,
    /// PrBp current, amperes.
    pub pr_a: f64,
    /// PrSFBp current, amperes.
    pub sf_a: f64,
    /// DiffBn current, amperes.
    pub diff_a: f64,
    /// OnBn current, amperes.
    pub on_a: f64,
    /// OffBn current, amperes.
    pub off_a: f64,
    /// RefrBp current, amperes.
    pub refr_a: f64,
}

/// A current that is never zero (a disabled bias leaks a little), so that logs and ratios stay
/// finite.
fn floor_current(a: f64) -> f64 {
    a.max(1e-15)
}

impl PixelPhysics {
    /// The physics of `biases` under current `model`.
    pub fn from_biases(biases: &BiasSet, model: CurrentModel) -> Self {
        let cur = |b: BiasAddress| floor_current(biases.current_amperes(b, model).unwrap_or(0.0));
        let diff_a = cur(BiasAddress::DiffBn);
        let on_a = cur(BiasAddress::OnBn);
        let off_a = cur(BiasAddress::OffBn);
        let pr_a = cur(BiasAddress::PrBp);
        let sf_a = cur(BiasAddress::PrSFBp);
        let refr_a = biases
            .current_amperes(BiasAddress::RefrBp, model)
            .unwrap_or(0.0);
        Self {
            theta_on: theta_on(on_a, diff_a),
            theta_off: theta_off(off_a, diff_a),
            refractory_us: refractory_us(refr_a),
            reset_settle_us: RESET_SETTLE_US,
            sf_pole_hz: SF_POLE_HZ_PER_A * sf_a,
            pr_pole_hz: PR_POLE_HZ_PER_A * pr_a,
            pr_a,
            sf_a,
            diff_a,
            on_a,
            off_a,
            refr_a,
        }
    }

    /// The combined cutoff of a pixel with photocurrent `photo_a` amperes, Hz.
    #[inline]
    pub fn cutoff_hz(&self, photo_a: f64) -> f64 {
        cutoff_hz(photo_a, self.pr_pole_hz, self.sf_pole_hz)
    }

    /// Bandwidth of a pixel in bright light (photocurrent → ∞ would leave only the source
    /// follower; this is the value at 1 pA), Hz — a summary figure for logs.
    pub fn bright_cutoff_hz(&self) -> f64 {
        self.cutoff_hz(1e-12)
    }

    /// Size of the kick all pixels receive when the biases change from `self` to `new`, ln
    /// units (a magnitude: each changed bias adds TRANSIENT_COUPLING · |ln(I_new/I_old)|; the
    /// kick rises at once and settles over [`TRANSIENT_SETTLE_US`], firing ON then OFF events).
    /// RefrBp only gates the reset and does not couple.
    pub fn transient_kick(&self, new: &PixelPhysics) -> f64 {
        let l = |a: f64, b: f64| (b / a).ln().abs();
        TRANSIENT_COUPLING
            * (l(self.pr_a, new.pr_a)
                + l(self.sf_a, new.sf_a)
                + l(self.on_a, new.on_a)
                + l(self.off_a, new.off_a)
                + l(self.diff_a, new.diff_a))
    }
}

/// θ_ON = THR_FAC · ln(I_OnBn / I_DiffBn), clamped to ≥ [`THETA_MIN`] (jAER).
pub fn theta_on(on_a: f64, diff_a: f64) -> f64 {
    (THR_FAC * (floor_current(on_a) / floor_current(diff_a)).ln()).max(THETA_MIN)
}

/// |θ_OFF| = −THR_FAC · ln(I_OffBn / I_DiffBn), clamped to ≥ [`THETA_MIN`] (jAER): more OffBn
/// current, smaller OFF threshold.
pub fn theta_off(off_a: f64, diff_a: f64) -> f64 {
    (-THR_FAC * (floor_current(off_a) / floor_current(diff_a)).ln()).max(THETA_MIN)
}

/// T_refr = Q / (I_RefrBp + I_leak) in µs ([`REFRACTORY_CHARGE_C`]).
pub fn refractory_us(refr_a: f64) -> f64 {
    REFRACTORY_CHARGE_C / (refr_a.max(0.0) + REFRACTORY_LEAK_A) * 1e6
}

/// Combined first-order cutoff of a pixel with photocurrent `photo_a`: the photocurrent-limited
/// input pole K_in·I_ph ([`PHOTO_POLE_HZ_PER_A`]) in series with the amplifier pole
/// `pr_pole_hz` and the source follower `sf_pole_hz` (time constants add), Hz.
#[inline]
pub fn cutoff_hz(photo_a: f64, pr_pole_hz: f64, sf_pole_hz: f64) -> f64 {
    let input_hz = PHOTO_POLE_HZ_PER_A * photo_a.max(1e-18);
    1.0 / (1.0 / input_hz + 1.0 / pr_pole_hz.max(1e-9) + 1.0 / sf_pole_hz.max(1e-9))
}

/// RMS photoreceptor noise in ln units: photocurrent shot noise 2q·B/I over the first-order
/// noise bandwidth B = (π/2)·f3dB, times [`NOISE_EXCESS_FACTOR`]. σn rises as light falls and
/// saturates where the bandwidth becomes photocurrent-limited (f3dB ∝ I); at a given light, more
/// bandwidth means more noise.
#[inline]
pub fn shot_noise_sigma(photo_a: f64, cutoff_hz: f64) -> f64 {
    (NOISE_EXCESS_FACTOR * core::f64::consts::PI * ELECTRON_CHARGE_C * cutoff_hz
        / photo_a.max(1e-18))
    .sqrt()
}

/// The v2e cubic fit to Graça & Delbruck 2021 Fig. 3: log10(θ/σn) as a function of
/// x = log10(R_n / f3dB), where R_n is the noise rate of one polarity.
#[inline]
pub fn noise_cubic(x: f64) -> f64 {
    -0.0026 * x * x * x - 0.036 * x * x - 0.1949 * x + 0.321
}

/// Noise events per second of one polarity for one pixel: f3dB · G(θ/σn), where G inverts
/// [`noise_cubic`]. Capped at f3dB (θ/σn ≤ 2.09: a pixel cannot fire noise faster than its
/// bandwidth) and taken as 0 below 10^-12 · f3dB.
pub fn noise_rate_hz(theta: f64, sigma: f64, cutoff_hz: f64) -> f64 {
    if sigma <= 0.0 || theta <= 0.0 {
        return if theta <= 0.0 { cutoff_hz } else { 0.0 };
    }
    let y = (theta / sigma).log10();
    if y <= noise_cubic(0.0) {
        return cutoff_hz;
    }
    const X_MIN: f64 = -12.0;
    if y >= noise_cubic(X_MIN) {
        return 0.0;
    }
    // noise_cubic is strictly decreasing (its derivative has no real root), so bisect.
    let (mut lo, mut hi) = (X_MIN, 0.0);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if noise_cubic(mid) > y {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    cutoff_hz * 10f64.powf(0.5 * (lo + hi))
}

/// Shot-noise events per second of one polarity for a pixel with photocurrent `photo_a` and
/// threshold `theta` under `phys`.
pub fn shot_noise_rate_hz(phys: &PixelPhysics, photo_a: f64, theta: f64) -> f64 {
    let f = phys.cutoff_hz(photo_a);
    noise_rate_hz(theta, shot_noise_sigma(photo_a, f), f)
}

/// A tabulated [`noise_rate_hz`] over θ/σn, for the per-candidate acceptance test (the bisection
/// is too slow to run per noise candidate).
#[derive(Debug, Clone)]
pub struct NoiseTable {
    /// G(θ/σn) = R_n / f3dB at y = log10(θ/σn) = `Y0 + i · DY`.
    g: Vec<f64>,
}

impl NoiseTable {
    const Y0: f64 = 0.3;
    const DY: f64 = 0.002;
    const N: usize = 600;

    /// Builds the table (a few hundred bisections).
    pub fn new() -> Self {
        let g = (0..Self::N)
            .map(|i| noise_rate_hz(10f64.powf(Self::Y0 + i as f64 * Self::DY), 1.0, 1.0))
            .collect();
        Self { g }
    }

    /// G(θ/σn), linearly interpolated in y.
    pub fn g(&self, theta_over_sigma: f64) -> f64 {
        if theta_over_sigma <= 0.0 {
            return 1.0;
        }
        let u = (theta_over_sigma.log10() - Self::Y0) / Self::DY;
        if u <= 0.0 {
            return self.g.first().copied().unwrap_or(1.0);
        }
        let i = u as usize;
        match (self.g.get(i), self.g.get(i + 1)) {
            (Some(&a), Some(&b)) => a + (b - a) * (u - i as f64),
            _ => 0.0,
        }
    }

    /// Shot-noise rate of one polarity, Hz, as [`shot_noise_rate_hz`].
    pub fn rate_hz(&self, phys: &PixelPhysics, photo_a: f64, theta: f64) -> f64 {
        let f = phys.cutoff_hz(photo_a);
        f * self.g(theta / shot_noise_sigma(photo_a, f))
    }
}

impl Default for NoiseTable {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn libcaer_default_thresholds_match_reference() {
        let p = PixelPhysics::from_biases(&BiasSet::libcaer_defaults(), CurrentModel::Libcaer);
        assert!((p.theta_on - 0.283).abs() < 0.002, "{}", p.theta_on);
        assert!((p.theta_off - 0.262).abs() < 0.002, "{}", p.theta_off);
    }

    #[test]
    fn thresholds_follow_bias_directions() {
        let d = 26e-9;
        assert!(theta_on(600e-9, d) > theta_on(500e-9, d));
        // More OffBn current → smaller OFF threshold.
        assert!(theta_off(0.7e-9, d) < theta_off(0.5e-9, d));
        assert!(theta_on(1e-9, d) >= THETA_MIN);
    }

    #[test]
    fn refractory_is_inverse_in_current() {
        let a = refractory_us(0.76e-9);
        let b = refractory_us(10.8e-9);
        assert!(a > 9_000.0 && a < 12_000.0, "{a}");
        assert!(b > 600.0 && b < 900.0, "{b}");
        assert!((a / b - 10.8 / 0.76).abs() < 0.1);
        // Long periods reset fully, short ones leave a residual, never more than the cap.
        assert!(reset_residual(a, RESET_SETTLE_US) < 0.01);
        assert!(reset_residual(b, RESET_SETTLE_US) > 0.6);
        assert_eq!(reset_residual(0.0, RESET_SETTLE_US), RESET_RESIDUAL_MAX);
        assert_eq!(reset_residual(0.0, 0.0), 0.0);
        assert!(refractory_us(0.0).is_finite());
    }

    #[test]
    fn bandwidth_follows_bias_currents_and_dark_pixels_are_photocurrent_limited() {
        let p = PixelPhysics::from_biases(&BiasSet::jaer_defaults(), CurrentModel::Jaer);
        assert!((p.sf_pole_hz - 100.0).abs() < 1.0, "{}", p.sf_pole_hz);
        assert!((p.pr_pole_hz - 200.0).abs() < 2.0, "{}", p.pr_pole_hz);
        // Mid-grey wall, high light: input pole 1 kHz in series with 200 Hz and 100 Hz.
        assert!(
            (p.cutoff_hz(125e-15) - 62.5).abs() < 0.5,
            "{}",
            p.cutoff_hz(125e-15)
        );
        // Dark: proportional to the photocurrent (halving I halves the cutoff within 1 %).
        let (a, b) = (p.cutoff_hz(0.1e-15), p.cutoff_hz(0.05e-15));
        assert!(rel(a / b, 2.0) < 0.01, "{a} {b}");
        assert!((a - PHOTO_POLE_HZ_PER_A * 0.1e-15).abs() < 0.02 * a, "{a}");
        // Bright light: the bias poles in series limit.
        let bias_limit = 1.0 / (1.0 / p.pr_pole_hz + 1.0 / p.sf_pole_hz);
        assert!(p.cutoff_hz(1e-9) > 0.99 * bias_limit && p.cutoff_hz(1e-9) < bias_limit);
        // More PrBp and PrSFBp speed up bright pixels and barely move dark ones.
        let fast = |f_pr: f64, f_sf: f64, i: f64| cutoff_hz(i, f_pr, f_sf);
        let (pr, sf) = (p.pr_pole_hz, p.sf_pole_hz);
        assert!(fast(2.0 * pr, 2.0 * sf, 1e-12) > 1.9 * p.cutoff_hz(1e-12));
        assert!(fast(2.0 * pr, 2.0 * sf, 0.1e-15) < 1.01 * p.cutoff_hz(0.1e-15));
        // Poles are linear in their bias currents.
        let q = PixelPhysics::from_biases(&BiasSet::paper_initial(), CurrentModel::Jaer);
        assert!(rel(q.sf_pole_hz / p.sf_pole_hz, q.sf_a / p.sf_a) < 1e-9);
    }

    #[test]
    fn noise_law_reproduces_v2e_points() {
        // (θ/σn, R/f3dB) from the reference's derived table.
        for (ratio, g) in [
            (2.09, 1.0f64),
            (3.04, 0.1),
            (3.87, 0.01),
            (4.49, 1e-3),
            (4.91, 1e-4),
        ] {
            let r = noise_rate_hz(ratio, 1.0, 1.0);
            assert!((r.log10() - g.log10()).abs() < 0.06, "θ/σ {ratio}: {r}");
        }
        assert_eq!(noise_rate_hz(1.0, 1.0, 100.0), 100.0);
        // Noise scales linearly with bandwidth at fixed θ/σn, falls steeply with θ.
        assert!(
            rel(
                noise_rate_hz(3.5, 1.0, 200.0),
                2.0 * noise_rate_hz(3.5, 1.0, 100.0)
            ) < 1e-9
        );
        assert!(noise_rate_hz(4.0, 1.0, 1.0) < 0.1 * noise_rate_hz(3.0, 1.0, 1.0));
        let t = NoiseTable::new();
        for ratio in [2.5, 3.0, 3.7, 4.4, 5.5] {
            let exact = noise_rate_hz(ratio, 1.0, 1.0);
            assert!(rel(t.g(ratio), exact) < 0.02, "{ratio}");
        }
    }

    #[test]
    fn shot_noise_rises_as_light_falls_and_its_rms_saturates_in_the_dark() {
        let p = PixelPhysics::from_biases(&BiasSet::jaer_defaults(), CurrentModel::Jaer);
        let th = 0.25;
        let bright = shot_noise_rate_hz(&p, 100e-15, th);
        let dim = shot_noise_rate_hz(&p, 5e-15, th);
        assert!(dim > 100.0 * bright.max(1e-12), "dim {dim} bright {bright}");
        // σn² = E·π·q·f/I: with f ∝ I in the dark it stops growing (the input pole filters the
        // photocurrent's own shot noise), while in bright light the bias poles cap f and σn falls.
        let sigma = |i: f64| shot_noise_sigma(i, p.cutoff_hz(i));
        let dark_limit =
            (NOISE_EXCESS_FACTOR * core::f64::consts::PI * ELECTRON_CHARGE_C * PHOTO_POLE_HZ_PER_A)
                .sqrt();
        assert!(rel(sigma(0.1e-15), dark_limit) < 0.01, "{}", sigma(0.1e-15));
        assert!(sigma(1e-15) < dark_limit && sigma(100e-15) < 0.6 * sigma(1e-15));
        // More bandwidth → more noise at the same light.
        let mut wide = p;
        wide.pr_pole_hz *= 4.0;
        assert!(shot_noise_rate_hz(&wide, 5e-15, th) > dim);
    }

    #[test]
    fn transient_kick_ignores_refractory() {
        let a = PixelPhysics::from_biases(&BiasSet::jaer_defaults(), CurrentModel::Jaer);
        let mut s = BiasSet::jaer_defaults();
        let mut cf = s.coarse_fine(BiasAddress::RefrBp).unwrap();
        cf.fine = 50;
        s.set_coarse_fine(BiasAddress::RefrBp, cf).unwrap();
        let b = PixelPhysics::from_biases(&s, CurrentModel::Jaer);
        assert_eq!(a.transient_kick(&b), 0.0);
        assert!(b.refractory_us < a.refractory_us);
        let c = PixelPhysics::from_biases(&BiasSet::paper_initial(), CurrentModel::Jaer);
        assert!(a.transient_kick(&c) > 0.1);
    }
}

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

/// Photoreceptor pole per ampere of photocurrent, Hz/A (calibrated). The adaptive photoreceptor's
/// input pole is I_ph·A/(2π·C_pd·U_T); with C_pd ≈ 10 fF, U_T = 25 mV and a loop gain A ≈ 25 this
/// is 1.6e16 Hz/A: 2 kHz for a mid-grey wall in high light (125 fA), 31 Hz in low light.
/// This is the "dark pixels are slow" pole.
pub const PHOTO_POLE_HZ_PER_A: f64 = 1.6e16;

/// Bandwidth per ampere of PrSFBp (source follower), Hz/A (calibrated). jAER's formula
/// f3dB = I/(2π·U_T·C1) with C1 = 131 fF gives 4.85e13 Hz/A, i.e. 4.5 Hz for jAER's own default
/// PrSFBp (0.093 pA) — a camera that cannot see a walking person, contradicting the paper's
/// default-parameter results at high brightness. We keep the linear law but use an effective
/// load of 5.9 fF (1.08e15 Hz/A): 100 Hz at jAER's default, 1.6 kHz at the paper's 1.48 pA.
pub const SF_POLE_HZ_PER_A: f64 = 1.08e15;

/// Bandwidth per ampere of PrBp (photoreceptor amplifier output), Hz/A (calibrated, same linear
/// law): 200 Hz at jAER's default 17.8 pA, 495 Hz at the paper's 44.16 pA.
pub const PR_POLE_HZ_PER_A: f64 = 1.12e13;

/// Effective charge the refractory transistor must deliver before the pixel leaves reset, in
/// coulombs (calibrated): T_refr = Q / I_RefrBp. jAER's guesstimate C·V = 20 fF · 0.8 V = 16 fC
/// gives µs refractory periods, which make the event rate independent of RefrBp — contrary to
/// hardware (§6.1), where RefrBp moves the rate strongly. Q = 24 pC puts the reference controller's
/// range (coarse 4, fine 4..57 = 0.76–10.8 nA) at T_refr = 32 ms … 2.2 ms and jAER's default
/// (4.75 nA) at 5 ms, the scale of the inter-event intervals along moving edges, so the fast loop
/// can move the rate several-fold. (Equivalently: the in-pixel refractory transistor is a ≈1/1500
/// copy of the programmed bias.) Because T ∝ 1/I, the rate rises ∝ I in the refractory-limited
/// regime: on the current-ordered ladder (dense at low current) this is flat over most rungs and
/// steep near the top — the shape of §6.1.
pub const REFRACTORY_CHARGE_C: f64 = 24e-12;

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
    /// Bias-limited bandwidth (PrBp and PrSFBp poles in series), Hz.
    pub bias_bandwidth_hz: f64,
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
            bias_bandwidth_hz: bias_bandwidth_hz(pr_a, sf_a),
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
        cutoff_hz(photo_a, self.bias_bandwidth_hz)
    }

    /// Size of the kick all pixels receive when the biases change from `self` to `new`, ln
    /// units (signed). RefrBp only gates the reset and does not couple.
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

/// Bias-limited bandwidth: the PrBp and PrSFBp poles in series (time constants add), Hz.
pub fn bias_bandwidth_hz(pr_a: f64, sf_a: f64) -> f64 {
    let f_pr = PR_POLE_HZ_PER_A * floor_current(pr_a);
    let f_sf = SF_POLE_HZ_PER_A * floor_current(sf_a);
    1.0 / (1.0 / f_pr + 1.0 / f_sf)
}

/// Combined first-order cutoff: photoreceptor pole (∝ photocurrent) in series with the
/// bias-limited bandwidth, Hz.
#[inline]
pub fn cutoff_hz(photo_a: f64, bias_bandwidth_hz: f64) -> f64 {
    let f_ph = PHOTO_POLE_HZ_PER_A * photo_a.max(1e-18);
    1.0 / (1.0 / f_ph + 1.0 / bias_bandwidth_hz)
}

/// RMS photoreceptor noise in ln units: photocurrent shot noise 2q·B/I over the first-order
/// noise bandwidth B = (π/2)·f3dB. With a bias-limited f3dB it rises as light falls (the DVS
/// "noise paradox", Graça & Delbruck 2021); once the photoreceptor pole dominates
/// (f3dB ∝ I) it saturates.
#[inline]
pub fn shot_noise_sigma(photo_a: f64, cutoff_hz: f64) -> f64 {
    (core::f64::consts::PI * ELECTRON_CHARGE_C * cutoff_hz / photo_a.max(1e-18)).sqrt()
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
        assert!(a > 20_000.0 && a < 40_000.0, "{a}");
        assert!(b > 1_500.0 && b < 3_000.0, "{b}");
        assert!(refractory_us(0.0).is_finite());
    }

    #[test]
    fn bandwidth_is_proportional_to_current_and_photo_pole_slows_dark_pixels() {
        let f1 = bias_bandwidth_hz(1e-9, 1e-9);
        let f2 = bias_bandwidth_hz(2e-9, 2e-9);
        assert!(rel(f2, 2.0 * f1) < 1e-9);
        let b = 500.0;
        assert!(cutoff_hz(1e-15, b) < cutoff_hz(1e-13, b));
        assert!(cutoff_hz(1e-9, b) < b && cutoff_hz(1e-9, b) > 0.99 * b);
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
    fn shot_noise_rises_in_the_dark_until_photo_pole_dominates() {
        let p = PixelPhysics::from_biases(&BiasSet::jaer_defaults(), CurrentModel::Jaer);
        let th = 0.25;
        let bright = shot_noise_rate_hz(&p, 100e-15, th);
        let dim = shot_noise_rate_hz(&p, 5e-15, th);
        assert!(dim > 100.0 * bright.max(1e-12), "dim {dim} bright {bright}");
        // More bandwidth → more noise at the same light.
        let mut wide = p;
        wide.bias_bandwidth_hz *= 4.0;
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

//! e^x in f64 for the event path's crossing-time solver: inlined, branch-free, the same bits on
//! every platform and libm.
//!
//! x = (64·k + j)·ln2/64 + r with |r| ≤ ln2/128, e^x = 2^k · 2^(j/64) · e^r: a 64-entry table
//! (built at compile time) and the degree-5 Taylor polynomial of e^r, whose truncation error is
//! below r⁶/720 < 4e-17. With the rounding of the reduction, table and products the relative
//! error is below 1e-15 (a few ulp; the unit test checks it against `f64::exp`): far below what
//! the solver needs (threshold levels to 1e-6 ln units, timestamps to 1 µs). It replaces a libm
//! call that was the largest single cost of an event.

use core::ops::{Add, Mul, Sub};

/// Table size: 2^(j/64) for j in 0..64.
pub(crate) const N: usize = 64;

/// 2^(j/N), each to within an ulp or two: the Taylor series of e^(j·ln2/N) summed from its
/// smallest term (a `const fn`, so the table is fixed at compile time).
pub(crate) const TWO_POW_J_N: [f64; N] = {
    let mut t = [0.0; N];
    let mut j = 0;
    while j < N {
        let y = j as f64 * core::f64::consts::LN_2 / N as f64;
        // y ≤ ln 2: 24 terms reach y²⁴/24! < 1e-27.
        let mut terms = [0.0; 25];
        let mut k = 0;
        let mut term = 1.0;
        while k < 25 {
            terms[k] = term;
            term = term * y / (k + 1) as f64;
            k += 1;
        }
        let mut sum = 0.0;
        let mut k = 25;
        while k > 0 {
            k -= 1;
            sum += terms[k];
        }
        t[j] = sum;
        j += 1;
    }
    t
};

/// ln 2 / N in two parts: the high part has 21 trailing zero bits, so n · high is exact for
/// the |n| < 2^17 that arguments in [−708, 709] give.
pub(crate) const LN2_N_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000) / N as f64;
pub(crate) const LN2_N_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76) / N as f64;

/// 1.5 · 2^52: adding it rounds to an integer held in the low mantissa bits.
pub(crate) const SHIFT: f64 = 6_755_399_441_055_744.0;
/// N / ln 2: x times this is x in units of ln2/N.
pub(crate) const N_OVER_LN2: f64 = N as f64 / core::f64::consts::LN_2;

/// What the steps of [`exp`] need of a number type: `f64` itself, and the AVX-512 f64 lanes of
/// the event path (`sim::lanes64`), so that the steps are written once ([`exp_steps`]) and
/// every lane gives the scalar bits.
pub(crate) trait ExpLanes:
    Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self>
{
    /// `c` in every lane, of the same lane type as `self`.
    fn splat_like(self, c: f64) -> Self;
    /// `f64::clamp(lo, hi)` per lane (NaN stays NaN).
    fn clamp_to(self, lo: f64, hi: f64) -> Self;
    /// `2^(j/N) · p · 2^k` per lane (in that order), where the mantissa of `t` holds 2^51 + n
    /// and n = N·k + j with 0 ≤ j < N.
    fn table_times_scale(t: Self, p: Self) -> Self;
}

impl ExpLanes for f64 {
    #[inline(always)]
    fn splat_like(self, c: f64) -> f64 {
        c
    }
    #[inline(always)]
    fn clamp_to(self, lo: f64, hi: f64) -> f64 {
        self.clamp(lo, hi)
    }
    #[inline(always)]
    fn table_times_scale(t: f64, p: f64) -> f64 {
        let n = (t.to_bits() & ((1 << 52) - 1)) as i64 - (1 << 51);
        let j = (n & (N as i64 - 1)) as usize;
        let k = n >> 6;
        let scale = f64::from_bits(((k + 1023) as u64) << 52);
        TWO_POW_J_N[j] * p * scale
    }
}

/// The steps of [`exp`] on any [`ExpLanes`] type.
#[inline(always)]
pub(crate) fn exp_steps<V: ExpLanes>(x: V) -> V {
    let s = |c: f64| x.splat_like(c);
    let x = x.clamp_to(-708.0, 709.0);
    let t = x * s(N_OVER_LN2) + s(SHIFT);
    let n_f = t - s(SHIFT);
    let r = (x - n_f * s(LN2_N_HI)) - n_f * s(LN2_N_LO);
    let r2 = r * r;
    let p = ((s(1.0) + r) + r2 * (s(0.5) + r * s(1.0 / 6.0)))
        + (r2 * r2) * (s(1.0 / 24.0) + r * s(1.0 / 120.0));
    V::table_times_scale(t, p)
}

/// e^x, relative error < 1e-15 for x in [−708, 709]; arguments outside are clamped to that
/// range (the simulator only evaluates decays e^(−x) with 0 ≤ x ≤ 30 and transients).
/// The AVX-512 event path runs the same steps ([`exp_steps`]) on eight lanes.
#[inline(always)]
pub fn exp(x: f64) -> f64 {
    exp_steps(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_is_two_to_the_j_over_64() {
        for (j, &v) in TWO_POW_J_N.iter().enumerate() {
            let want = (j as f64 / N as f64).exp2();
            assert!(
                (v - want).abs() <= 2.0 * f64::EPSILON * want,
                "{j}: {v} vs {want}"
            );
        }
    }

    #[test]
    fn ln2_split_is_exact_enough() {
        let hi = LN2_N_HI * N as f64;
        assert_eq!(hi.to_bits().trailing_zeros(), 21);
        assert!(((hi + LN2_N_LO * N as f64) - core::f64::consts::LN_2).abs() < 1e-17);
    }

    #[test]
    fn exp_is_accurate_to_1e_15() {
        let mut worst = 0.0f64;
        let mut check = |x: f64| {
            let (got, want) = (exp(x), x.exp());
            let rel = ((got - want) / want).abs();
            worst = worst.max(rel);
            assert!(rel < 1e-15, "exp({x}) = {got}, want {want} (rel {rel:e})");
        };
        // Dense over the solver's range, then the whole domain, then edge points.
        for k in 0..=300_000 {
            check(-(k as f64) * 1e-4);
        }
        for k in -7080..=7089 {
            check(k as f64 * 0.1 + 0.0123);
        }
        for x in [
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            1.0,
            -1.0,
            708.9,
            -707.9,
            0.5 * LN2_N_HI,
        ] {
            check(x);
        }
        assert!(worst > 0.0, "compared something");
        assert_eq!(exp(0.0), 1.0);
        // Clamped outside the domain, never infinite or zero.
        assert!(exp(-1e6) > 0.0 && exp(-1e6) < 1e-307);
        assert!(exp(1e6).is_finite());
    }
}

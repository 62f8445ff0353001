//! f64 lanes in AVX-512 registers for the event path's crossing-time solver
//! (`pixel/events_avx512.rs`), which runs many flagged pixels at once instead of one after the
//! other: the solver is a chain of dependent divisions and exponentials, so independent chains
//! side by side cost little more than one. [`F64x8`] is one register; [`F64x16`] two, whose
//! independent halves keep the core busy while either waits for a division.
//!
//! Every operation is the IEEE operation the scalar path performs (no fused multiply-add, the
//! same order of operations, Rust's `min`/`max`/`clamp` conventions), and [`F64Lanes::exp`]
//! runs the steps of [`crate::sim::exp::exp`] themselves ([`crate::sim::exp::exp_steps`]), so
//! results are bit-identical to the scalar path; the unit tests here and in `pixel/tests.rs`
//! check that.
//!
//! Every value carries the [`Avx512`] token it was made with, and every way to make one from
//! nothing takes that token, which only CPU detection mints: holding lanes proves that the CPU
//! has AVX-512 F. That is the safety argument of every `unsafe` block here. Every method is
//! `#[inline(always)]`; the event path runs them inlined into a function compiled with
//! `#[target_feature(enable = "avx512f")]`.

use core::arch::x86_64::*;
use core::ops::{Add, Div, Mul, Neg, Sub};

use super::exp::{ExpLanes, N, TWO_POW_J_N, exp_steps};
use crate::simd::Avx512;

/// A set of lanes: bit `i` = lane `i`.
pub type Mask = u32;

/// f64 lanes: what the vector event path needs. Comparisons give the [`Mask`] of lanes where
/// they hold (false where either side is NaN, as for scalars).
pub trait F64Lanes:
    Copy
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
{
    /// Number of lanes (≤ 32).
    const LANES: usize;
    /// The token this value was made with.
    fn token(self) -> Avx512;
    /// All lanes `x`.
    fn splat(t: Avx512, x: f64) -> Self;
    /// Lanes from the first [`F64Lanes::LANES`] values of `v`.
    fn from_slice(t: Avx512, v: &[f64]) -> Self;
    /// Lanes into the first [`F64Lanes::LANES`] values of `v`.
    fn write_to(self, v: &mut [f64]);
    /// `self < rhs`.
    fn lt(self, rhs: Self) -> Mask;
    /// `self > rhs`.
    fn gt(self, rhs: Self) -> Mask;
    /// `self ≥ rhs`.
    fn ge(self, rhs: Self) -> Mask;
    /// `self == rhs`.
    fn eq(self, rhs: Self) -> Mask;
    /// Lanes that are NaN.
    fn is_nan(self) -> Mask;
    /// `a` in the lanes of `m`, `b` elsewhere.
    fn select(m: Mask, a: Self, b: Self) -> Self;
    /// |x| (clears the sign bit, as `f64::abs`).
    fn abs(self) -> Self;
    /// [`crate::sim::exp::exp`] per lane, bit for bit.
    fn exp(self) -> Self;

    /// Lanes that are finite (`f64::is_finite`).
    #[inline(always)]
    fn is_finite(self) -> Mask {
        self.abs().lt(Self::splat(self.token(), f64::INFINITY))
    }

    /// `f64::min` per lane: a NaN lane of either side gives the other side; between equal
    /// values (±0) `self`, as the x86-64 lowering of `f64::min` does (a unit test checks it).
    #[inline(always)]
    fn min(self, rhs: Self) -> Self {
        let m = Self::select(rhs.lt(self), rhs, self);
        Self::select(self.is_nan(), rhs, m)
    }

    /// `f64::max` per lane, with the conventions of [`F64Lanes::min`].
    #[inline(always)]
    fn max(self, rhs: Self) -> Self {
        let m = Self::select(rhs.gt(self), rhs, self);
        Self::select(self.is_nan(), rhs, m)
    }

    /// `f64::clamp` per lane for `lo ≤ hi` (NaN stays NaN); callers order the bounds, as the
    /// scalar `clamp` requires (it panics otherwise).
    #[inline(always)]
    fn clamp(self, lo: Self, hi: Self) -> Self {
        let x = Self::select(self.lt(lo), lo, self);
        Self::select(x.gt(hi), hi, x)
    }
}

/// Eight f64 lanes, with the token that proves AVX-512 (see the module doc).
#[derive(Clone, Copy, Debug)]
pub struct F64x8(__m512d, Avx512);

impl Add for F64x8 {
    type Output = Self;
    #[inline(always)]
    fn add(self, rhs: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        Self(unsafe { _mm512_add_pd(self.0, rhs.0) }, self.1)
    }
}

impl Sub for F64x8 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, rhs: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        Self(unsafe { _mm512_sub_pd(self.0, rhs.0) }, self.1)
    }
}

impl Mul for F64x8 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, rhs: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        Self(unsafe { _mm512_mul_pd(self.0, rhs.0) }, self.1)
    }
}

impl Div for F64x8 {
    type Output = Self;
    #[inline(always)]
    fn div(self, rhs: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        Self(unsafe { _mm512_div_pd(self.0, rhs.0) }, self.1)
    }
}

impl Neg for F64x8 {
    type Output = Self;
    /// Flips the sign bit, as scalar negation does (`0 − x` would differ at ±0).
    #[inline(always)]
    fn neg(self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        let v = unsafe {
            _mm512_castsi512_pd(_mm512_xor_si512(
                _mm512_castpd_si512(self.0),
                _mm512_set1_epi64(i64::MIN),
            ))
        };
        Self(v, self.1)
    }
}

impl F64Lanes for F64x8 {
    const LANES: usize = 8;
    #[inline(always)]
    fn token(self) -> Avx512 {
        self.1
    }
    #[inline(always)]
    fn splat(t: Avx512, x: f64) -> Self {
        // SAFETY: the token proves AVX-512 (module doc).
        Self(unsafe { _mm512_set1_pd(x) }, t)
    }
    #[inline(always)]
    fn from_slice(t: Avx512, v: &[f64]) -> Self {
        let v = &v[..8];
        // SAFETY: the token proves AVX-512; `v` is 8 readable f64 (unaligned load).
        Self(unsafe { _mm512_loadu_pd(v.as_ptr()) }, t)
    }
    #[inline(always)]
    fn write_to(self, v: &mut [f64]) {
        let v = &mut v[..8];
        // SAFETY: a value exists, so the CPU has AVX-512; `v` is 8 writable f64 (unaligned store).
        unsafe { _mm512_storeu_pd(v.as_mut_ptr(), self.0) }
    }
    #[inline(always)]
    fn lt(self, rhs: Self) -> Mask {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        unsafe { _mm512_cmp_pd_mask::<_CMP_LT_OQ>(self.0, rhs.0) }.into()
    }
    #[inline(always)]
    fn gt(self, rhs: Self) -> Mask {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        unsafe { _mm512_cmp_pd_mask::<_CMP_GT_OQ>(self.0, rhs.0) }.into()
    }
    #[inline(always)]
    fn ge(self, rhs: Self) -> Mask {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        unsafe { _mm512_cmp_pd_mask::<_CMP_GE_OQ>(self.0, rhs.0) }.into()
    }
    #[inline(always)]
    fn eq(self, rhs: Self) -> Mask {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        unsafe { _mm512_cmp_pd_mask::<_CMP_EQ_OQ>(self.0, rhs.0) }.into()
    }
    #[inline(always)]
    fn is_nan(self) -> Mask {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        unsafe { _mm512_cmp_pd_mask::<_CMP_UNORD_Q>(self.0, self.0) }.into()
    }
    #[inline(always)]
    fn select(m: Mask, a: Self, b: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        Self(unsafe { _mm512_mask_blend_pd(m as u8, b.0, a.0) }, a.1)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc).
        Self(unsafe { _mm512_abs_pd(self.0) }, self.1)
    }
    #[inline(always)]
    fn exp(self) -> Self {
        exp_steps(self)
    }
}

/// Twice the lanes of `T`: `T`'s lanes, then another `T`'s (two independent halves, so
/// while one waits for a division the other computes).
#[derive(Clone, Copy, Debug)]
pub struct Pair<T>(T, T);

/// Sixteen f64 lanes in two AVX-512 registers (lanes 0..8 in the first).
pub type F64x16 = Pair<F64x8>;

macro_rules! pairwise {
    ($($op:ident $f:ident),*) => {$(
        impl<T: F64Lanes> $op for Pair<T> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, rhs: Self) -> Self {
                Self(self.0.$f(rhs.0), self.1.$f(rhs.1))
            }
        }
    )*};
}
pairwise!(Add add, Sub sub, Mul mul, Div div);

impl<T: F64Lanes> Neg for Pair<T> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Self(-self.0, -self.1)
    }
}

impl<T: F64Lanes> Pair<T> {
    /// The mask of both halves' masks.
    #[inline(always)]
    fn join(lo: Mask, hi: Mask) -> Mask {
        lo | hi << T::LANES
    }

    /// The halves of a mask.
    #[inline(always)]
    fn split(m: Mask) -> (Mask, Mask) {
        let low = (1u64 << T::LANES) as Mask;
        (m & low.wrapping_sub(1), m >> T::LANES)
    }
}

impl<T: F64Lanes> F64Lanes for Pair<T> {
    const LANES: usize = 2 * T::LANES;
    #[inline(always)]
    fn token(self) -> Avx512 {
        self.0.token()
    }
    #[inline(always)]
    fn splat(t: Avx512, x: f64) -> Self {
        Self(T::splat(t, x), T::splat(t, x))
    }
    #[inline(always)]
    fn from_slice(t: Avx512, v: &[f64]) -> Self {
        Self(
            T::from_slice(t, &v[..T::LANES]),
            T::from_slice(t, &v[T::LANES..]),
        )
    }
    #[inline(always)]
    fn write_to(self, v: &mut [f64]) {
        self.0.write_to(&mut v[..T::LANES]);
        self.1.write_to(&mut v[T::LANES..]);
    }
    #[inline(always)]
    fn lt(self, rhs: Self) -> Mask {
        Self::join(self.0.lt(rhs.0), self.1.lt(rhs.1))
    }
    #[inline(always)]
    fn gt(self, rhs: Self) -> Mask {
        Self::join(self.0.gt(rhs.0), self.1.gt(rhs.1))
    }
    #[inline(always)]
    fn ge(self, rhs: Self) -> Mask {
        Self::join(self.0.ge(rhs.0), self.1.ge(rhs.1))
    }
    #[inline(always)]
    fn eq(self, rhs: Self) -> Mask {
        Self::join(self.0.eq(rhs.0), self.1.eq(rhs.1))
    }
    #[inline(always)]
    fn is_nan(self) -> Mask {
        Self::join(self.0.is_nan(), self.1.is_nan())
    }
    #[inline(always)]
    fn select(m: Mask, a: Self, b: Self) -> Self {
        let (lo, hi) = Self::split(m);
        Self(T::select(lo, a.0, b.0), T::select(hi, a.1, b.1))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Self(self.0.abs(), self.1.abs())
    }
    #[inline(always)]
    fn exp(self) -> Self {
        Self(self.0.exp(), self.1.exp())
    }
}

impl ExpLanes for F64x8 {
    #[inline(always)]
    fn splat_like(self, c: f64) -> Self {
        Self::splat(self.1, c)
    }
    #[inline(always)]
    fn clamp_to(self, lo: f64, hi: f64) -> Self {
        self.clamp(self.splat_like(lo), self.splat_like(hi))
    }
    #[inline(always)]
    fn table_times_scale(t: Self, p: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX-512 (module doc); the gather reads
        // TWO_POW_J_N[j] with j = n & (N − 1) < N, inside the table.
        unsafe {
            // The mantissa of t holds 2^51 + n.
            let n = _mm512_sub_epi64(
                _mm512_and_si512(_mm512_castpd_si512(t.0), _mm512_set1_epi64((1 << 52) - 1)),
                _mm512_set1_epi64(1 << 51),
            );
            let j = _mm512_and_si512(n, _mm512_set1_epi64(N as i64 - 1));
            let k = _mm512_srai_epi64::<6>(n);
            let scale = F64x8(
                _mm512_castsi512_pd(_mm512_slli_epi64::<52>(_mm512_add_epi64(
                    k,
                    _mm512_set1_epi64(1023),
                ))),
                t.1,
            );
            let table = F64x8(_mm512_i64gather_pd::<8>(j, TWO_POW_J_N.as_ptr()), t.1);
            table * p * scale
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::hint::black_box;

    /// Every operation of `V` on the first `V::LANES` values of `a` and `b`, as bits.
    #[inline(always)]
    fn lanes_ops<V: F64Lanes>(t: Avx512, a: &[f64], b: &[f64]) -> Vec<u64> {
        let n = V::LANES;
        let (x, y) = (V::from_slice(t, a), V::from_slice(t, b));
        let mut r = Vec::new();
        let mut buf = [0f64; 32];
        for v in [
            x + y,
            x - y,
            x * y,
            x / y,
            -x,
            x.abs(),
            x.min(y),
            x.max(y),
            x.clamp(V::splat(t, -1.0), V::splat(t, 2.0)),
            x.exp(),
            (-x.abs() * V::splat(t, 9.0)).exp(),
            V::select(0xA5A6_5AA6, x, y),
        ] {
            v.write_to(&mut buf);
            r.extend(buf[..n].iter().map(|v| v.to_bits()));
        }
        r.extend(
            [
                x.lt(y),
                x.gt(y),
                x.ge(y),
                x.eq(y),
                x.is_nan(),
                x.is_finite(),
            ]
            .map(u64::from),
        );
        r
    }

    #[target_feature(enable = "avx512f")]
    fn ops8(t: Avx512, a: &[f64], b: &[f64]) -> Vec<u64> {
        lanes_ops::<F64x8>(t, a, b)
    }

    #[target_feature(enable = "avx512f")]
    fn ops16(t: Avx512, a: &[f64], b: &[f64]) -> Vec<u64> {
        lanes_ops::<F64x16>(t, a, b)
    }

    /// The same operations as [`lanes_ops`], one lane at a time with scalar f64.
    fn scalar_ops(a: &[f64], b: &[f64]) -> Vec<u64> {
        let e = crate::sim::exp::exp;
        let n = a.len();
        let lanes = |f: &dyn Fn(f64, f64) -> f64| -> Vec<u64> {
            (0..n)
                .map(|i| f(black_box(a[i]), black_box(b[i])).to_bits())
                .collect()
        };
        let mask = |f: &dyn Fn(f64, f64) -> bool| -> u64 {
            (0..n).map(|i| (f(a[i], b[i]) as u64) << i).sum()
        };
        let select = 0xA5A6_5AA6u32;
        let mut r = Vec::new();
        for v in [
            lanes(&|x, y| x + y),
            lanes(&|x, y| x - y),
            lanes(&|x, y| x * y),
            lanes(&|x, y| x / y),
            lanes(&|x, _| -x),
            lanes(&|x, _| x.abs()),
            lanes(&|x, y| x.min(y)),
            lanes(&|x, y| x.max(y)),
            lanes(&|x, _| x.clamp(-1.0, 2.0)),
            lanes(&|x, _| e(x)),
            lanes(&|x, _| e(-x.abs() * 9.0)),
            (0..n)
                .map(|i| if select >> i & 1 == 1 { a[i] } else { b[i] }.to_bits())
                .collect(),
        ] {
            r.extend(v);
        }
        r.extend([
            mask(&|x, y| x < y),
            mask(&|x, y| x > y),
            mask(&|x, y| x >= y),
            mask(&|x, y| x == y),
            mask(&|x, _| x.is_nan()),
            mask(&|x, _| x.is_finite()),
        ]);
        r
    }

    #[test]
    fn avx512_lanes_are_bit_identical_to_scalar_f64() {
        eprintln!(
            "avx512_lanes_are_bit_identical_to_scalar_f64: {}",
            crate::simd::coverage_summary()
        );
        let Some(t) = Avx512::new() else {
            eprintln!(
                "avx512_lanes_are_bit_identical_to_scalar_f64: SKIPPED, no AVX-512 on this CPU"
            );
            return;
        };
        let special = [
            0.0,
            -0.0,
            1.0,
            -1.0,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e-310,
            -707.5,
            708.7,
            -1e4,
            1e4,
            30.0,
            2.0,
        ];
        let mut x = 0x9e37_79b9_7f4a_7c15u64;
        let mut draw = |k: usize| -> [f64; 16] {
            core::array::from_fn(|i| {
                x = x
                    .wrapping_mul(6_364_136_223_846_793_005)
                    .wrapping_add(1_442_695_040_888_963_407);
                if (k + i).is_multiple_of(4) {
                    special[(x >> 33) as usize % special.len()]
                } else {
                    ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 80.0
                }
            })
        };
        let check = |a: &[f64; 16], b: &[f64; 16]| {
            // SAFETY: the token proves AVX-512.
            let (got8, got16) = unsafe { (ops8(t, a, b), ops16(t, a, b)) };
            assert_eq!(got8, scalar_ops(&a[..8], &b[..8]), "{a:?} {b:?}");
            assert_eq!(got16, scalar_ops(a, b), "{a:?} {b:?}");
        };
        for k in 0..2000 {
            check(&draw(k), &draw(k + 1));
        }
        // ±0 in both orders, NaN on either side.
        for (p, q) in [(0.0, -0.0), (-0.0, 0.0), (f64::NAN, 1.0), (1.0, f64::NAN)] {
            check(&[p; 16], &[q; 16]);
        }
    }
}

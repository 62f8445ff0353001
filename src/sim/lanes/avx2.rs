//! The AVX2 lanes of [`super::Lanes`]. Every value carries the [`Avx2`] token it was made
//! with, and every way to make one from nothing takes that token, which only CPU detection
//! mints: holding lanes proves that the CPU has AVX2. That is the safety argument of every
//! `unsafe` block here (the intrinsics need AVX/AVX2 and touch no memory except through
//! references, or through pointers into slices they have bounds-checked). Every method is
//! `#[inline(always)]`; the pass runs them inlined into a function compiled with
//! `#[target_feature(enable = "avx2")]`.

use super::Lanes;
use crate::simd::Avx2;
use core::arch::x86_64::*;
use core::ops::{Add, Mul, Sub};

/// Eight f32 lanes in one AVX register, with the token that proves AVX2.
#[derive(Clone, Copy, Debug)]
pub struct Avx2F32x8(__m256, Avx2);

/// Eight i32 lanes in one AVX register, with the token that proves AVX2.
#[derive(Clone, Copy, Debug)]
pub struct Avx2I32x8(__m256i, Avx2);

impl Add for Avx2F32x8 {
    type Output = Self;
    #[inline(always)]
    fn add(self, rhs: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        Self(unsafe { _mm256_add_ps(self.0, rhs.0) }, self.1)
    }
}

impl Sub for Avx2F32x8 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, rhs: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        Self(unsafe { _mm256_sub_ps(self.0, rhs.0) }, self.1)
    }
}

impl Mul for Avx2F32x8 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, rhs: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        Self(unsafe { _mm256_mul_ps(self.0, rhs.0) }, self.1)
    }
}

/// Bitmask of a comparison result (`t` proves AVX2).
#[inline(always)]
fn mask(_t: Avx2, v: __m256) -> u32 {
    // SAFETY: the token proves AVX2 (module doc).
    unsafe { _mm256_movemask_ps(v) as u32 }
}

impl Lanes for Avx2F32x8 {
    type Int = Avx2I32x8;
    type Token = Avx2;
    #[inline(always)]
    fn token(self) -> Avx2 {
        self.1
    }
    #[inline(always)]
    fn splat(t: Avx2, x: f32) -> Self {
        // SAFETY: the token proves AVX2 (module doc).
        Self(unsafe { _mm256_set1_ps(x) }, t)
    }
    #[inline(always)]
    fn load(t: Avx2, v: &[f32; 8]) -> Self {
        // SAFETY: the token proves AVX2; `v` is 8 readable f32 (unaligned load).
        Self(unsafe { _mm256_loadu_ps(v.as_ptr()) }, t)
    }
    #[inline(always)]
    fn store(self, v: &mut [f32; 8]) {
        // SAFETY: a value exists, so the CPU has AVX2; `v` is 8 writable f32 (unaligned store).
        unsafe { _mm256_storeu_ps(v.as_mut_ptr(), self.0) }
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        let mut a = [0f32; 8];
        self.store(&mut a);
        a
    }
    #[inline(always)]
    fn mul_add(self, m: Self, a: Self) -> Self {
        // `wide` fuses only when the build enables FMA; do exactly what it does.
        #[cfg(target_feature = "fma")]
        {
            // SAFETY: a value exists, so the CPU has AVX2; FMA is enabled for the whole build.
            Self(unsafe { _mm256_fmadd_ps(self.0, m.0, a.0) }, self.1)
        }
        #[cfg(not(target_feature = "fma"))]
        {
            self * m + a
        }
    }
    #[inline(always)]
    fn abs(self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        let v = unsafe { _mm256_and_ps(self.0, _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX))) };
        Self(v, self.1)
    }
    #[inline(always)]
    fn max(self, rhs: Self) -> Self {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        let v = unsafe {
            // `maxps` returns its second operand when either is NaN; `wide` returns `self`
            // when `rhs` is NaN.
            let m = _mm256_max_ps(self.0, rhs.0);
            let rhs_nan = _mm256_cmp_ps::<_CMP_UNORD_Q>(rhs.0, rhs.0);
            _mm256_blendv_ps(m, self.0, rhs_nan)
        };
        Self(v, self.1)
    }
    #[inline(always)]
    fn gt(self, rhs: Self) -> u32 {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        mask(self.1, unsafe {
            _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, rhs.0)
        })
    }
    #[inline(always)]
    fn ge(self, rhs: Self) -> u32 {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        mask(self.1, unsafe {
            _mm256_cmp_ps::<_CMP_GE_OQ>(self.0, rhs.0)
        })
    }
    #[inline(always)]
    fn lt(self, rhs: Self) -> u32 {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        mask(self.1, unsafe {
            _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, rhs.0)
        })
    }
    #[inline(always)]
    fn le(self, rhs: Self) -> u32 {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        mask(self.1, unsafe {
            _mm256_cmp_ps::<_CMP_LE_OQ>(self.0, rhs.0)
        })
    }
    #[inline(always)]
    fn trunc_int(self) -> Avx2I32x8 {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        let v = unsafe {
            // wide's sequence: NaN lanes become 0, lanes ≥ 2³¹ flip the "integer
            // indefinite" 0x8000_0000 to i32::MAX.
            let not_nan = _mm256_cmp_ps::<_CMP_EQ_OQ>(self.0, self.0);
            let clean = _mm256_and_ps(self.0, not_nan);
            let big = _mm256_cmp_ps::<_CMP_GE_OQ>(self.0, _mm256_set1_ps(2147483648.0));
            _mm256_xor_si256(_mm256_castps_si256(big), _mm256_cvttps_epi32(clean))
        };
        Avx2I32x8(v, self.1)
    }
    #[inline(always)]
    fn int_to_float(i: Avx2I32x8) -> Self {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        Self(unsafe { _mm256_cvtepi32_ps(i.0) }, i.1)
    }
    #[inline(always)]
    fn load_int(t: Avx2, v: &[i32; 8]) -> Avx2I32x8 {
        // SAFETY: the token proves AVX2; `v` is 8 readable i32 (unaligned load).
        Avx2I32x8(unsafe { _mm256_loadu_si256(v.as_ptr().cast()) }, t)
    }
    #[inline(always)]
    fn int_to_array(i: Avx2I32x8) -> [i32; 8] {
        let mut a = [0i32; 8];
        // SAFETY: a value exists, so the CPU has AVX2; `a` is 8 writable i32 (unaligned store).
        unsafe { _mm256_storeu_si256(a.as_mut_ptr().cast(), i.0) };
        a
    }
    #[inline(always)]
    fn int_add(a: Avx2I32x8, b: Avx2I32x8) -> Avx2I32x8 {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        Avx2I32x8(unsafe { _mm256_add_epi32(a.0, b.0) }, a.1)
    }
    #[inline(always)]
    fn int_all_eq(a: Avx2I32x8, b: Avx2I32x8) -> bool {
        // SAFETY: a value exists, so the CPU has AVX2 (module doc).
        unsafe { _mm256_movemask_epi8(_mm256_cmpeq_epi32(a.0, b.0)) == -1 }
    }
    #[inline(always)]
    fn int_splat(t: Avx2, x: i32) -> Avx2I32x8 {
        // SAFETY: the token proves AVX2 (module doc).
        Avx2I32x8(unsafe { _mm256_set1_epi32(x) }, t)
    }
    #[inline(always)]
    fn load_uint_bits(t: Avx2, v: &[u32; 8]) -> Avx2I32x8 {
        // SAFETY: the token proves AVX2; `v` is 8 readable u32 (unaligned load).
        Avx2I32x8(unsafe { _mm256_loadu_si256(v.as_ptr().cast()) }, t)
    }
    const HAS_GATHER: bool = true;
    #[inline(always)]
    fn gather(table: &[f32], idx: Avx2I32x8) -> Self {
        let len = i32::try_from(table.len()).unwrap_or(i32::MAX);
        // SAFETY: a value exists, so the CPU has AVX2. Only lanes with 0 ≤ idx < len
        // (≤ table.len()) are loaded (the others are masked off and read 0), so every load is
        // inside `table`.
        let v = unsafe {
            let inside = _mm256_andnot_si256(
                _mm256_cmpgt_epi32(_mm256_setzero_si256(), idx.0),
                _mm256_cmpgt_epi32(_mm256_set1_epi32(len), idx.0),
            );
            _mm256_mask_i32gather_ps::<4>(
                _mm256_setzero_ps(),
                table.as_ptr(),
                idx.0,
                _mm256_castsi256_ps(inside),
            )
        };
        Self(v, idx.1)
    }
    /// Where every lane's pair lies in the 16 elements from lane 0's index (the common case
    /// of the scene lookup: neighbouring slots read neighbouring texels), two loads and
    /// four in-register permutes instead of two gathers, each of which costs eight loads;
    /// otherwise the gathers.
    #[inline(always)]
    fn gather_pair(t: Avx2, table: &[f32], idx: Avx2I32x8) -> (Self, Self) {
        // SAFETY: the token proves AVX2. The two loads read table[first..first + 16], inside
        // `table` by the check before them.
        unsafe {
            let first = _mm256_cvtsi256_si32(idx.0);
            let d = _mm256_sub_epi32(idx.0, _mm256_set1_epi32(first));
            // Every lane at offset 0..=14 from lane 0, so it and its neighbour are in the
            // window.
            let outside = _mm256_or_si256(
                _mm256_cmpgt_epi32(d, _mm256_set1_epi32(14)),
                _mm256_cmpgt_epi32(_mm256_setzero_si256(), d),
            );
            let fits = usize::try_from(first)
                .is_ok_and(|f| f.checked_add(16).is_some_and(|end| end <= table.len()));
            if !fits || _mm256_testz_si256(outside, outside) == 0 {
                return (
                    Self::gather(table, idx),
                    Self::gather(table, Self::int_add(idx, Self::int_splat(t, 1))),
                );
            }
            let lo = _mm256_loadu_ps(table.as_ptr().add(first as usize));
            let hi = _mm256_loadu_ps(table.as_ptr().add(first as usize + 8));
            // A permute uses the low 3 bits of each offset; offsets 8..=15 take `hi`.
            let pick = |d: __m256i| {
                let from_hi = _mm256_castsi256_ps(_mm256_cmpgt_epi32(d, _mm256_set1_epi32(7)));
                Self(
                    _mm256_blendv_ps(
                        _mm256_permutevar8x32_ps(lo, d),
                        _mm256_permutevar8x32_ps(hi, d),
                        from_hi,
                    ),
                    t,
                )
            };
            (pick(d), pick(_mm256_add_epi32(d, _mm256_set1_epi32(1))))
        }
    }
}

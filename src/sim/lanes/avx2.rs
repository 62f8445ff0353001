//! The AVX2 lanes of [`super::Lanes`]. Every method is `#[inline(always)]` and only ever runs
//! inlined into a function compiled with `#[target_feature(enable = "avx2")]` that the
//! dispatcher calls after `is_x86_feature_detected!("avx2")`; that is the safety argument of
//! every `unsafe` block here (the intrinsics need AVX/AVX2 and touch no memory except through
//! references, or through pointers into slices they have bounds-checked).

use super::Lanes;
use core::arch::x86_64::*;
use core::ops::{Add, Mul, Sub};

/// Eight f32 lanes in one AVX register. Construct only inside AVX2 code (see the module
/// doc).
#[derive(Clone, Copy, Debug)]
pub struct Avx2F32x8(__m256);

impl Add for Avx2F32x8 {
    type Output = Self;
    #[inline(always)]
    fn add(self, rhs: Self) -> Self {
        // SAFETY: AVX code only (module doc).
        Self(unsafe { _mm256_add_ps(self.0, rhs.0) })
    }
}

impl Sub for Avx2F32x8 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, rhs: Self) -> Self {
        // SAFETY: AVX code only (module doc).
        Self(unsafe { _mm256_sub_ps(self.0, rhs.0) })
    }
}

impl Mul for Avx2F32x8 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, rhs: Self) -> Self {
        // SAFETY: AVX code only (module doc).
        Self(unsafe { _mm256_mul_ps(self.0, rhs.0) })
    }
}

/// Bitmask of a comparison result.
#[inline(always)]
fn mask(v: __m256) -> u32 {
    // SAFETY: AVX code only (module doc).
    unsafe { _mm256_movemask_ps(v) as u32 }
}

impl Lanes for Avx2F32x8 {
    type Int = __m256i;
    #[inline(always)]
    fn splat(x: f32) -> Self {
        // SAFETY: AVX code only (module doc).
        Self(unsafe { _mm256_set1_ps(x) })
    }
    #[inline(always)]
    fn load(v: &[f32; 8]) -> Self {
        // SAFETY: AVX code only; `v` is 8 readable f32 (unaligned load).
        Self(unsafe { _mm256_loadu_ps(v.as_ptr()) })
    }
    #[inline(always)]
    fn store(self, v: &mut [f32; 8]) {
        // SAFETY: AVX code only; `v` is 8 writable f32 (unaligned store).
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
            // SAFETY: AVX code only; FMA is enabled for the whole build here.
            Self(unsafe { _mm256_fmadd_ps(self.0, m.0, a.0) })
        }
        #[cfg(not(target_feature = "fma"))]
        {
            self * m + a
        }
    }
    #[inline(always)]
    fn abs(self) -> Self {
        // SAFETY: AVX code only (module doc).
        Self(unsafe { _mm256_and_ps(self.0, _mm256_castsi256_ps(_mm256_set1_epi32(i32::MAX))) })
    }
    #[inline(always)]
    fn max(self, rhs: Self) -> Self {
        // SAFETY: AVX code only (module doc).
        unsafe {
            // `maxps` returns its second operand when either is NaN; `wide` returns `self`
            // when `rhs` is NaN.
            let m = _mm256_max_ps(self.0, rhs.0);
            let rhs_nan = _mm256_cmp_ps::<_CMP_UNORD_Q>(rhs.0, rhs.0);
            Self(_mm256_blendv_ps(m, self.0, rhs_nan))
        }
    }
    #[inline(always)]
    fn gt(self, rhs: Self) -> u32 {
        // SAFETY: AVX code only (module doc).
        mask(unsafe { _mm256_cmp_ps::<_CMP_GT_OQ>(self.0, rhs.0) })
    }
    #[inline(always)]
    fn ge(self, rhs: Self) -> u32 {
        // SAFETY: AVX code only (module doc).
        mask(unsafe { _mm256_cmp_ps::<_CMP_GE_OQ>(self.0, rhs.0) })
    }
    #[inline(always)]
    fn lt(self, rhs: Self) -> u32 {
        // SAFETY: AVX code only (module doc).
        mask(unsafe { _mm256_cmp_ps::<_CMP_LT_OQ>(self.0, rhs.0) })
    }
    #[inline(always)]
    fn le(self, rhs: Self) -> u32 {
        // SAFETY: AVX code only (module doc).
        mask(unsafe { _mm256_cmp_ps::<_CMP_LE_OQ>(self.0, rhs.0) })
    }
    #[inline(always)]
    fn trunc_int(self) -> __m256i {
        // SAFETY: AVX/AVX2 code only (module doc).
        unsafe {
            // wide's sequence: NaN lanes become 0, lanes ≥ 2³¹ flip the "integer
            // indefinite" 0x8000_0000 to i32::MAX.
            let not_nan = _mm256_cmp_ps::<_CMP_EQ_OQ>(self.0, self.0);
            let clean = _mm256_and_ps(self.0, not_nan);
            let big = _mm256_cmp_ps::<_CMP_GE_OQ>(self.0, _mm256_set1_ps(2147483648.0));
            _mm256_xor_si256(_mm256_castps_si256(big), _mm256_cvttps_epi32(clean))
        }
    }
    #[inline(always)]
    fn int_to_float(i: __m256i) -> Self {
        // SAFETY: AVX code only (module doc).
        Self(unsafe { _mm256_cvtepi32_ps(i) })
    }
    #[inline(always)]
    fn load_int(v: &[i32; 8]) -> __m256i {
        // SAFETY: AVX code only; `v` is 8 readable i32 (unaligned load).
        unsafe { _mm256_loadu_si256(v.as_ptr().cast()) }
    }
    #[inline(always)]
    fn int_to_array(i: __m256i) -> [i32; 8] {
        let mut a = [0i32; 8];
        // SAFETY: AVX code only; `a` is 8 writable i32 (unaligned store).
        unsafe { _mm256_storeu_si256(a.as_mut_ptr().cast(), i) };
        a
    }
    #[inline(always)]
    fn int_add(a: __m256i, b: __m256i) -> __m256i {
        // SAFETY: AVX2 code only (module doc).
        unsafe { _mm256_add_epi32(a, b) }
    }
    #[inline(always)]
    fn int_all_eq(a: __m256i, b: __m256i) -> bool {
        // SAFETY: AVX2 code only (module doc).
        unsafe { _mm256_movemask_epi8(_mm256_cmpeq_epi32(a, b)) == -1 }
    }
    #[inline(always)]
    fn int_splat(x: i32) -> __m256i {
        // SAFETY: AVX code only (module doc).
        unsafe { _mm256_set1_epi32(x) }
    }
    #[inline(always)]
    fn load_uint_bits(v: &[u32; 8]) -> __m256i {
        // SAFETY: AVX code only; `v` is 8 readable u32 (unaligned load).
        unsafe { _mm256_loadu_si256(v.as_ptr().cast()) }
    }
    const HAS_GATHER: bool = true;
    #[inline(always)]
    fn gather(table: &[f32], idx: __m256i) -> Self {
        let len = i32::try_from(table.len()).unwrap_or(i32::MAX);
        // SAFETY: AVX2 code only. Only lanes with 0 ≤ idx < len (≤ table.len()) are
        // loaded (the others are masked off and read 0), so every load is inside `table`.
        unsafe {
            let inside = _mm256_andnot_si256(
                _mm256_cmpgt_epi32(_mm256_setzero_si256(), idx),
                _mm256_cmpgt_epi32(_mm256_set1_epi32(len), idx),
            );
            Self(_mm256_mask_i32gather_ps::<4>(
                _mm256_setzero_ps(),
                table.as_ptr(),
                idx,
                _mm256_castsi256_ps(inside),
            ))
        }
    }
    /// Where every lane's pair lies in the 16 elements from lane 0's index (the common case
    /// of the scene lookup: neighbouring slots read neighbouring texels), two loads and
    /// four in-register permutes instead of two gathers, each of which costs eight loads;
    /// otherwise the gathers.
    #[inline(always)]
    fn gather_pair(table: &[f32], idx: __m256i) -> (Self, Self) {
        // SAFETY: AVX2 code only. The two loads read table[first..first + 16], inside
        // `table` by the check before them.
        unsafe {
            let first = _mm256_cvtsi256_si32(idx);
            let d = _mm256_sub_epi32(idx, _mm256_set1_epi32(first));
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
                    Self::gather(table, _mm256_add_epi32(idx, _mm256_set1_epi32(1))),
                );
            }
            let lo = _mm256_loadu_ps(table.as_ptr().add(first as usize));
            let hi = _mm256_loadu_ps(table.as_ptr().add(first as usize + 8));
            // A permute uses the low 3 bits of each offset; offsets 8..=15 take `hi`.
            let pick = |d: __m256i| {
                let from_hi = _mm256_castsi256_ps(_mm256_cmpgt_epi32(d, _mm256_set1_epi32(7)));
                Self(_mm256_blendv_ps(
                    _mm256_permutevar8x32_ps(lo, d),
                    _mm256_permutevar8x32_ps(hi, d),
                    from_hi,
                ))
            };
            (pick(d), pick(_mm256_add_epi32(d, _mm256_set1_epi32(1))))
        }
    }
}

//! Eight f32 lanes for the simulator's per-step pixel pass, with two implementations: the
//! portable `wide::f32x8` (two SSE2 halves in a default x86-64 build, NEON on aarch64) and, on
//! x86-64 CPUs that have it, 256-bit AVX2 (`#[target_feature]`, so a default build carries it).
//! Which one runs is resolved once, when the [`crate::sim::pixel::PixelState`] (and so the
//! [`crate::sim::Simulator`]) is built, by [`crate::simd::Dispatch`].
//!
//! The AVX2 lanes perform exactly the IEEE operations the portable ones do — separate multiply
//! and add where `wide` does (a fused multiply-add only in builds where `wide` fuses too), the
//! same truncation and NaN conventions — so both kernels give a **bit-identical** event stream;
//! `tests/` and the unit tests here check that. The pass is written once, generic over
//! [`Lanes`], and compiled for each kernel.
//!
//! Every way to make lanes from nothing takes the lane type's [`Lanes::Token`]: `()` for the
//! portable lanes, a [`crate::simd::Avx2`] for the AVX2 ones, which only CPU detection mints.
//! A lane value therefore proves that its instructions run on this CPU, and the safe methods
//! of the AVX2 lanes are sound by construction.

use core::ops::{Add, Mul, Sub};

use wide::{f32x8, i32x8};

/// Eight f32 lanes: what the pixel pass needs of a SIMD type. Comparisons return the lane
/// bitmask (bit `i` = lane `i`); comparisons with a NaN are false, as in `wide`.
pub trait Lanes: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> {
    /// Eight i32 lanes.
    type Int: Copy;
    /// What it takes to make lanes from nothing: proof that the CPU runs this lane type's
    /// instructions (`()` where every CPU does).
    type Token: Copy;
    /// The token this value was made with.
    fn token(self) -> Self::Token;
    /// All lanes `x`.
    fn splat(t: Self::Token, x: f32) -> Self;
    /// Lanes from memory.
    fn load(t: Self::Token, v: &[f32; 8]) -> Self;
    /// Lanes to memory.
    fn store(self, v: &mut [f32; 8]);
    /// Lanes as an array.
    fn to_array(self) -> [f32; 8];
    /// `self · m + a`, fused exactly where `wide::f32x8::mul_add` is in this build.
    fn mul_add(self, m: Self, a: Self) -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// max(self, rhs) with `wide`'s NaN convention (a NaN `rhs` gives `self`).
    fn max(self, rhs: Self) -> Self;
    /// Bitmask of `self > rhs`.
    fn gt(self, rhs: Self) -> u32;
    /// Bitmask of `self ≥ rhs`.
    fn ge(self, rhs: Self) -> u32;
    /// Bitmask of `self < rhs`.
    fn lt(self, rhs: Self) -> u32;
    /// Bitmask of `self ≤ rhs`.
    fn le(self, rhs: Self) -> u32;
    /// Truncation toward zero as `wide::f32x8::trunc_int` does it (NaN → 0, ≥ 2³¹ → i32::MAX,
    /// below −2³¹ → i32::MIN).
    fn trunc_int(self) -> Self::Int;
    /// i32 lanes converted to f32 (round to nearest).
    fn int_to_float(i: Self::Int) -> Self;
    /// i32 lanes from memory.
    fn load_int(t: Self::Token, v: &[i32; 8]) -> Self::Int;
    /// i32 lanes as an array.
    fn int_to_array(i: Self::Int) -> [i32; 8];
    /// i32 lanes `a + b` (wrapping).
    fn int_add(a: Self::Int, b: Self::Int) -> Self::Int;
    /// Whether every lane of `a` equals the lane of `b`.
    fn int_all_eq(a: Self::Int, b: Self::Int) -> bool;
    /// All i32 lanes `x`.
    fn int_splat(t: Self::Token, x: i32) -> Self::Int;
    /// u32 lanes from memory, reinterpreted as i32 (`as i32`).
    fn load_uint_bits(t: Self::Token, v: &[u32; 8]) -> Self::Int;
    /// Whether [`Lanes::gather`] is one instruction (then a direct table lookup beats a cache
    /// of it).
    const HAS_GATHER: bool;
    /// `table[idx]` per lane; a lane whose index is outside `table` reads 0.
    fn gather(table: &[f32], idx: Self::Int) -> Self;
    /// `(table[idx], table[idx + 1])` per lane, as two [`Lanes::gather`]s give them (0 outside
    /// `table`).
    #[inline(always)]
    fn gather_pair(t: Self::Token, table: &[f32], idx: Self::Int) -> (Self, Self) {
        (
            Self::gather(table, idx),
            Self::gather(table, Self::int_add(idx, Self::int_splat(t, 1))),
        )
    }
}

/// Bitmask of all eight lanes.
pub const ALL_LANES: u32 = 0xFF;

impl Lanes for f32x8 {
    type Int = i32x8;
    type Token = ();
    #[inline(always)]
    fn token(self) {}
    #[inline(always)]
    fn splat((): (), x: f32) -> Self {
        f32x8::splat(x)
    }
    #[inline(always)]
    fn load((): (), v: &[f32; 8]) -> Self {
        f32x8::new(*v)
    }
    #[inline(always)]
    fn store(self, v: &mut [f32; 8]) {
        *v = f32x8::to_array(self);
    }
    #[inline(always)]
    fn to_array(self) -> [f32; 8] {
        f32x8::to_array(self)
    }
    #[inline(always)]
    fn mul_add(self, m: Self, a: Self) -> Self {
        f32x8::mul_add(self, m, a)
    }
    #[inline(always)]
    fn abs(self) -> Self {
        f32x8::abs(self)
    }
    #[inline(always)]
    fn max(self, rhs: Self) -> Self {
        f32x8::max(self, rhs)
    }
    #[inline(always)]
    fn gt(self, rhs: Self) -> u32 {
        self.simd_gt(rhs).to_bitmask()
    }
    #[inline(always)]
    fn ge(self, rhs: Self) -> u32 {
        self.simd_ge(rhs).to_bitmask()
    }
    #[inline(always)]
    fn lt(self, rhs: Self) -> u32 {
        self.simd_lt(rhs).to_bitmask()
    }
    #[inline(always)]
    fn le(self, rhs: Self) -> u32 {
        self.simd_le(rhs).to_bitmask()
    }
    #[inline(always)]
    fn trunc_int(self) -> i32x8 {
        f32x8::trunc_int(self)
    }
    #[inline(always)]
    fn int_to_float(i: i32x8) -> Self {
        i.round_float()
    }
    #[inline(always)]
    fn load_int((): (), v: &[i32; 8]) -> i32x8 {
        i32x8::new(*v)
    }
    #[inline(always)]
    fn int_to_array(i: i32x8) -> [i32; 8] {
        i.to_array()
    }
    #[inline(always)]
    fn int_add(a: i32x8, b: i32x8) -> i32x8 {
        a + b
    }
    #[inline(always)]
    fn int_all_eq(a: i32x8, b: i32x8) -> bool {
        a.simd_eq(b).all()
    }
    #[inline(always)]
    fn int_splat((): (), x: i32) -> i32x8 {
        i32x8::splat(x)
    }
    #[inline(always)]
    fn load_uint_bits((): (), v: &[u32; 8]) -> i32x8 {
        i32x8::new(v.map(|x| x as i32))
    }
    const HAS_GATHER: bool = false;
    #[inline(always)]
    fn gather(table: &[f32], idx: i32x8) -> Self {
        let idx = idx.to_array();
        f32x8::new(core::array::from_fn(|i| {
            usize::try_from(idx[i])
                .ok()
                .and_then(|k| table.get(k))
                .copied()
                .unwrap_or(0.0)
        }))
    }
}

#[cfg(target_arch = "x86_64")]
pub use avx2::{Avx2F32x8, Avx2I32x8};

#[cfg(target_arch = "x86_64")]
mod avx2;

/// Eight lanes of `v` from `o` (callers keep `o + 8 ≤ v.len()`: slot groups of the array).
#[inline(always)]
pub fn load<V: Lanes>(t: V::Token, v: &[f32], o: usize) -> V {
    V::load(t, lanes_of(v, o))
}

/// Stores `x` into the eight lanes of `v` from `o`.
#[inline(always)]
pub fn store<V: Lanes>(v: &mut [f32], o: usize, x: V) {
    let chunk: &mut [f32; 8] = (&mut v[o..o + 8])
        .try_into()
        .expect("a slice of 8 is an array of 8");
    x.store(chunk);
}

/// The eight elements of `v` from `o`.
#[inline(always)]
pub fn lanes_of<T>(v: &[T], o: usize) -> &[T; 8] {
    (&v[o..o + 8])
        .try_into()
        .expect("a slice of 8 is an array of 8")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values that exercise rounding, signs, NaN, infinities and the i32 range.
    fn probes() -> Vec<[f32; 8]> {
        let special = [
            0.0,
            -0.0,
            1.5,
            -2.5,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            3.0e9,
            -3.0e9,
            2147483648.0,
            -2147483648.0,
            1e-40,
            0.49999997,
            7.25,
        ];
        let mut v = Vec::new();
        let mut x = 0x1234_5678u32;
        for k in 0..400 {
            let mut a = [0f32; 8];
            for (i, l) in a.iter_mut().enumerate() {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                *l = if (k + i) % 5 == 0 {
                    special[(x >> 8) as usize % special.len()]
                } else {
                    ((x >> 8) as f32 / (1u32 << 24) as f32 - 0.5) * 64.0
                };
            }
            v.push(a);
        }
        v
    }

    /// Every operation of `V` on `a` and `b`, as bits.
    #[cfg(target_arch = "x86_64")]
    fn ops<V: Lanes>(t: V::Token, a: [f32; 8], b: [f32; 8]) -> Vec<u32> {
        let (x, y) = (V::load(t, &a), V::load(t, &b));
        let mut r = Vec::new();
        for v in [
            x + y,
            x - y,
            x * y,
            x.mul_add(y, x),
            x.abs(),
            x.max(y),
            V::int_to_float(x.trunc_int()),
        ] {
            r.extend(v.to_array().map(f32::to_bits));
        }
        r.extend([x.gt(y), x.ge(y), x.lt(y), x.le(y), V::splat(t, a[0]).ge(x)]);
        let i = x.trunc_int();
        r.extend(V::int_to_array(i).map(|v| v as u32));
        r.extend(
            V::int_to_array(V::int_add(i, V::load_int(t, &[7, -3, 0, 1, 2, 3, 4, 5])))
                .map(|v| v as u32),
        );
        r.push(V::int_all_eq(i, i) as u32);
        r.push(V::int_all_eq(i, V::load_int(t, &[0; 8])) as u32);
        r.extend(V::int_to_array(V::int_splat(t, -9)).map(|v| v as u32));
        let bits = [0, 1, u32::MAX, 1 << 31, 77, 5, 6, 7];
        r.extend(V::int_to_array(V::load_uint_bits(t, &bits)).map(|v| v as u32));
        // Gathers inside, at both ends of and outside a table.
        let table: Vec<f32> = (0..40).map(|k| k as f32 * 0.5 - 3.0).collect();
        for idx in [
            [0, 1, 39, 40, -1, i32::MIN, i32::MAX, 17],
            V::int_to_array(i),
        ] {
            r.extend(
                V::gather(&table, V::load_int(t, &idx))
                    .to_array()
                    .map(f32::to_bits),
            );
        }
        r.extend(
            V::gather(&[], V::int_splat(t, 0))
                .to_array()
                .map(f32::to_bits),
        );
        // Pairs: inside one window (in and out of order), spread wider, at the table's ends,
        // outside it.
        for idx in [
            [3, 4, 4, 5, 9, 12, 16, 17],
            [10, 8, 11, 24, 9, 10, 23, 12],
            [0, 14, 1, 2, 3, 13, 7, 0],
            [0, 15, 1, 2, 3, 13, 7, 0],
            [24, 25, 26, 30, 31, 32, 38, 38],
            [25, 26, 27, 30, 31, 32, 38, 39],
            [30, 31, 32, 36, 37, 38, 39, 40],
            [-1, 0, 1, 2, 3, 4, 5, 6],
            [0, 1, 39, 40, -1, i32::MIN, i32::MAX, 17],
            V::int_to_array(i),
        ] {
            let (a, b) = V::gather_pair(t, &table, V::load_int(t, &idx));
            r.extend(a.to_array().map(f32::to_bits));
            r.extend(b.to_array().map(f32::to_bits));
        }
        let (a, b) = V::gather_pair(t, &table[..12], V::int_splat(t, 2));
        r.extend(
            a.to_array()
                .into_iter()
                .chain(b.to_array())
                .map(f32::to_bits),
        );
        r
    }

    #[test]
    fn portable_lanes_match_scalar_definitions() {
        for a in probes() {
            let x = f32x8::new(a);
            let sum = (x + x).to_array();
            for i in 0..8 {
                assert_eq!(sum[i].to_bits(), (a[i] + a[i]).to_bits());
            }
            let m = x.gt(<f32x8 as Lanes>::splat((), 0.0));
            for (i, &v) in a.iter().enumerate() {
                assert_eq!(m >> i & 1 == 1, v > 0.0, "{v}");
            }
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_lanes_are_bit_identical_to_portable_lanes() {
        eprintln!(
            "avx2_lanes_are_bit_identical_to_portable_lanes: {}",
            crate::simd::coverage_summary()
        );
        let Some(t) = crate::simd::Avx2::new() else {
            eprintln!(
                "avx2_lanes_are_bit_identical_to_portable_lanes: SKIPPED, no AVX2 on this CPU"
            );
            return;
        };
        #[target_feature(enable = "avx2")]
        fn avx2_ops(t: crate::simd::Avx2, a: [f32; 8], b: [f32; 8]) -> Vec<u32> {
            ops::<Avx2F32x8>(t, a, b)
        }
        let p = probes();
        for (a, b) in p.iter().zip(p.iter().skip(1)) {
            let want = ops::<f32x8>((), *a, *b);
            // SAFETY: the token proves AVX2.
            let got = unsafe { avx2_ops(t, *a, *b) };
            assert_eq!(got, want, "{a:?} {b:?}");
        }
    }
}

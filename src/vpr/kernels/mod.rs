//! SIMD kernels behind one safe API: sum of absolute differences (SAD) and 8 × 8 patch
//! normalisation.
//!
//! # Kernels and how AVX2 / AVX-512 are selected
//!
//! A [`Kernels`] value holds an instruction set resolved once against the running CPU (see
//! [`crate::simd`]); its methods run that code:
//!
//! - [`Isa::Scalar`]: plain loops, the definition the others are tested against.
//! - [`Isa::Portable`]: the `wide` crate, whose instruction set is fixed at compile time (SSE2
//!   on a default x86-64 build, NEON on aarch64, AVX2 with `RUSTFLAGS="-C target-cpu=native"`
//!   on an AVX2 machine).
//! - [`Isa::Avx2`]: hand-written `std::arch::x86_64` SAD kernels compiled with
//!   `#[target_feature(enable = "avx2")]`, so a **default build** uses AVX2 at run time on a
//!   CPU that has it, and the same for patch normalisation (integer tile statistics, vector
//!   conversion and true division). Without AVX2 (or off x86-64) the portable code runs.
//! - [`Isa::Avx512`]: hand-written AVX-512 (F, BW, DQ, VL) SAD kernels and f64 patch
//!   normalisation; on CPUs without AVX-512 the AVX2 kernels run when the CPU has AVX2, else
//!   the portable code. Kernels it has no AVX-512 version of (four-query SAD) run the AVX2
//!   code; f64 SAD runs the portable code, as it does for `Avx2`. The two-reference u8 kernel
//!   also needs AVX-512 VNNI (its VPDPWSSD accumulation); without it, it runs as two
//!   one-reference calls. The f64 patch normalisation stays bit-identical to the definition
//!   (certified reciprocal quotients, see `x86_512.rs`); the f32 one is bit-identical to the
//!   AVX2 kernel.
//!
//! [`Kernels::detect`] (and `Default`) picks the fastest kernels of the running CPU;
//! [`Kernels::new`] runs a given instruction set, for tests and benchmarks.
//!
//! Lengths: SAD functions compare the common prefix of their inputs (the shorter length);
//! patch normalisation reports short buffers as [`KernelError`].

use crate::simd::{Dispatch, Isa};

mod portable;
mod scalar;
#[cfg(target_arch = "x86_64")]
mod x86;
#[cfg(target_arch = "x86_64")]
mod x86_512;

/// `TERM` of the multi-query f32 kernels: sum |r − q| per element pair (their SAD).
const TERM_ABS_DIFF: u8 = 0;
/// `TERM` of the multi-query f32 kernels: sum min(r, q) (see [`Kernels::min_sum_f32_x8_prefetch`]).
const TERM_MIN: u8 = 1;

/// The VPR kernels with their instruction set resolved once (see [`crate::simd`]): built by
/// the matcher, the descriptor extractor and the quantiser, and passed to nothing else.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kernels {
    dispatch: Dispatch,
}

impl Default for Kernels {
    /// [`Kernels::detect`].
    fn default() -> Self {
        Self::detect()
    }
}

impl Kernels {
    /// The default kernels: the fastest the running CPU supports, or the `FASTSLOW_ISA`
    /// choice capped at it ([`Isa::detect`]).
    pub fn detect() -> Self {
        Self::new(Isa::detect())
    }

    /// The kernels of `isa` (for tests and benchmarks): where the CPU lacks it, the code
    /// [`Dispatch::new`] falls back to.
    pub fn new(isa: Isa) -> Self {
        Self {
            dispatch: Dispatch::new(isa),
        }
    }

    /// The kernels of every instruction set, in [`Isa::ALL`] order (for tests and benchmarks).
    pub fn all() -> [Self; 4] {
        Isa::ALL.map(Self::new)
    }

    /// The instruction set whose code runs.
    pub fn isa(self) -> Isa {
        self.dispatch.isa()
    }

    /// Short name of the code that runs, for reports (see [`Isa::name`]).
    pub fn name(self) -> &'static str {
        self.dispatch.name()
    }

    /// The resolved dispatch (for the descriptor's own AVX2 code).
    #[cfg(target_arch = "x86_64")]
    pub(crate) fn dispatch(self) -> Dispatch {
        self.dispatch
    }
}

/// Hints the CPU to fetch `data` into cache ahead of use (one prefetch per 64-byte line; a
/// no-op off x86-64). For streaming the next reference rows while the current ones are compared.
#[inline]
pub fn prefetch<T>(data: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        let p = data.as_ptr().cast::<i8>();
        for off in (0..std::mem::size_of_val(data)).step_by(64) {
            // SAFETY: prefetch never faults and `off` stays inside `data`.
            unsafe {
                std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.add(off))
            };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = data;
}

/// A buffer handed to a kernel is smaller than the image it must hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum KernelError {
    /// The input image has fewer than `width · height` pixels.
    #[error("input image holds {got} pixels, {needed} needed")]
    ShortInput {
        /// Pixels needed.
        needed: usize,
        /// Pixels given.
        got: usize,
    },
    /// The output has fewer than `width · height` elements.
    #[error("output holds {got} values, {needed} needed")]
    ShortOutput {
        /// Values needed.
        needed: usize,
        /// Values given.
        got: usize,
    },
}

// SAFETY (every `unsafe` block of the methods below): an `Avx2` or `Avx512` token in the
// dispatch, which only detection mints (see `crate::simd`), proves the CPU has the features the
// called kernel is compiled with; the kernels themselves read and write only through the slices
// they are given.
impl Kernels {
    /// Sum of |a − b| over the common prefix, f32 accumulators (order differs per kernel).
    #[inline]
    pub fn sad_f32(self, a: &[f32], b: &[f32]) -> f32 {
        match self.dispatch {
            Dispatch::Scalar => scalar::sad_f32(a, b),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX-512 token (see above).
            Dispatch::Avx512(_) => unsafe { x86_512::sad_f32(a, b) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX2 token (see above).
            Dispatch::Avx2(_) => unsafe { x86::sad_f32(a, b) },
            _ => portable::sad_f32(a, b),
        }
    }

    /// SAD of one reference `r` against four queries at once (one load of `r` per four
    /// comparisons); compares the common prefix of all five slices.
    #[inline]
    pub fn sad_f32_x4(self, r: &[f32], q: [&[f32]; 4]) -> [f32; 4] {
        match self.dispatch {
            Dispatch::Scalar => q.map(|q| scalar::sad_f32(r, q)),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX2 or AVX-512 token, which implies AVX2 (see above).
            Dispatch::Avx2(_) | Dispatch::Avx512(_) => unsafe { x86::sad_f32_x4(r, q) },
            _ => portable::sums_f32_x4::<TERM_ABS_DIFF>(r, q),
        }
    }

    /// SAD of one reference `r` against eight queries at once (one load of `r` per eight
    /// comparisons); compares the common prefix of all nine slices.
    #[inline]
    pub fn sad_f32_x8(self, r: &[f32], q: [&[f32]; 8]) -> [f32; 8] {
        self.sums_f32_x8::<TERM_ABS_DIFF>(r, q, &[])
    }

    /// Σ min(r, q_j) over the common prefix of one reference and eight queries (f32
    /// accumulators, order differs per kernel), prefetching `next` (the reference data compared
    /// after this call).
    ///
    /// This is the batched matcher's f32 kernel. Per element |r − q| = r + q − 2 min(r, q), so
    /// SAD(r, q) = Σr + Σq − 2 Σmin(r, q): with the row sums known, one min and one add per
    /// element pair replace a subtract, an absolute value and an add. The identity is exact in
    /// real arithmetic; in f32 its rounding error scales with Σ|r| + Σ|q| rather than with the
    /// SAD.
    #[inline]
    pub fn min_sum_f32_x8_prefetch(self, r: &[f32], q: [&[f32]; 8], next: &[f32]) -> [f32; 8] {
        self.sums_f32_x8::<TERM_MIN>(r, q, next)
    }

    /// The eight-query f32 kernels' dispatch, for either `TERM`.
    #[inline]
    fn sums_f32_x8<const TERM: u8>(self, r: &[f32], q: [&[f32]; 8], next: &[f32]) -> [f32; 8] {
        match self.dispatch {
            Dispatch::Scalar => q.map(|q| scalar::sums_f32::<TERM>(r, q)),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX-512 token (see above).
            Dispatch::Avx512(_) => unsafe { x86_512::sums_f32_x8::<TERM>(r, q, next) },
            #[cfg(target_arch = "x86_64")]
            Dispatch::Avx2(_) => {
                prefetch(next);
                // SAFETY: an AVX2 token (see above).
                unsafe { x86::sums_f32_x8::<TERM>(r, q) }
            }
            _ => {
                prefetch(next);
                let lo = portable::sums_f32_x4::<TERM>(r, [q[0], q[1], q[2], q[3]]);
                let hi = portable::sums_f32_x4::<TERM>(r, [q[4], q[5], q[6], q[7]]);
                std::array::from_fn(|i| if i < 4 { lo[i] } else { hi[i - 4] })
            }
        }
    }

    /// [`Kernels::min_sum_f32_x8_prefetch`] for two references at once:
    /// `[[Σmin(r[i], q[j]); 8]; 2]` over the common prefix of all ten slices, prefetching both
    /// `next` slices. On AVX-512 each query vector is loaded once per two comparisons; other
    /// kernels run two eight-query calls.
    #[inline]
    pub fn min_sum_f32_2x8_prefetch(
        self,
        r: [&[f32]; 2],
        q: [&[f32]; 8],
        next: [&[f32]; 2],
    ) -> [[f32; 8]; 2] {
        #[cfg(target_arch = "x86_64")]
        if let Dispatch::Avx512(_) = self.dispatch {
            // SAFETY: an AVX-512 token (see above).
            return unsafe { x86_512::min_sum_f32_2x8(r, q, next) };
        }
        let n = r[0].len().min(r[1].len());
        [0, 1].map(|i| self.min_sum_f32_x8_prefetch(&r[i][..n], q, next[i]))
    }

    /// Sum of |a − b| over the common prefix in f64 (for the parity path).
    #[inline]
    pub fn sad_f64(self, a: &[f64], b: &[f64]) -> f64 {
        match self.dispatch {
            Dispatch::Scalar => scalar::sad_f64(a, b),
            _ => portable::sad_f64(a, b),
        }
    }

    /// Sum of |a − b| over the common prefix of two u8 vectors (exact).
    #[inline]
    pub fn sad_u8(self, a: &[u8], b: &[u8]) -> u64 {
        match self.dispatch {
            Dispatch::Scalar => scalar::sad_u8(a, b),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX-512 token (see above).
            Dispatch::Avx512(_) => unsafe { x86_512::sad_u8(a, b) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX2 token (see above).
            Dispatch::Avx2(_) => unsafe { x86::sad_u8(a, b) },
            _ => portable::sad_u8(a, b),
        }
    }

    /// u8 SAD of one reference against four queries at once (exact).
    #[inline]
    pub fn sad_u8_x4(self, r: &[u8], q: [&[u8]; 4]) -> [u64; 4] {
        match self.dispatch {
            Dispatch::Scalar => q.map(|q| scalar::sad_u8(r, q)),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX2 or AVX-512 token, which implies AVX2 (see above).
            Dispatch::Avx2(_) | Dispatch::Avx512(_) => unsafe { x86::sad_u8_x4(r, q) },
            _ => q.map(|q| portable::sad_u8(r, q)),
        }
    }

    /// u8 SAD of one reference against eight queries at once (exact).
    #[inline]
    pub fn sad_u8_x8(self, r: &[u8], q: [&[u8]; 8]) -> [u64; 8] {
        self.sad_u8_x8_prefetch(r, q, &[])
    }

    /// [`Kernels::sad_u8_x8`] that also prefetches `next` (the reference data compared after
    /// this call) into cache; the AVX-512 kernel spreads those prefetches over its loop.
    #[inline]
    pub fn sad_u8_x8_prefetch(self, r: &[u8], q: [&[u8]; 8], next: &[u8]) -> [u64; 8] {
        match self.dispatch {
            Dispatch::Scalar => q.map(|q| scalar::sad_u8(r, q)),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX-512 token (see above).
            Dispatch::Avx512(_) => unsafe { x86_512::sad_u8_x8(r, q, next) },
            #[cfg(target_arch = "x86_64")]
            Dispatch::Avx2(_) => {
                prefetch(next);
                // SAFETY: an AVX2 token (see above).
                unsafe { x86::sad_u8_x8(r, q) }
            }
            _ => {
                prefetch(next);
                q.map(|q| portable::sad_u8(r, q))
            }
        }
    }

    /// [`Kernels::sad_u8_x8_prefetch`] for two references at once: `[[SAD(r[i], q[j]); 8]; 2]`
    /// over the common prefix of all ten slices (exact), prefetching both `next` slices. On
    /// AVX-512 with VNNI, and up to 16 MiB per slice, each query vector is loaded once per two
    /// comparisons; otherwise this runs two eight-query calls.
    #[inline]
    pub fn sad_u8_2x8_prefetch(
        self,
        r: [&[u8]; 2],
        q: [&[u8]; 8],
        next: [&[u8]; 2],
    ) -> [[u64; 8]; 2] {
        let n = r[0].len().min(r[1].len());
        #[cfg(target_arch = "x86_64")]
        if let Some(_vnni) = self.dispatch.avx512().and_then(|t| t.vnni())
            && n <= x86_512::SAD_U8_2X8_MAX_LEN
        {
            // SAFETY: an AVX-512 VNNI token (see above).
            return unsafe { x86_512::sad_u8_2x8(r, q, next) };
        }
        [0, 1].map(|i| self.sad_u8_x8_prefetch(&r[i][..n], q, next[i]))
    }

    /// The u8 quantiser's codes of `src` into `dst` (the shorter length):
    /// clamp(offset + round_half_away(scale · v), 0, 255), NaN → 0, where round_half_away is
    /// `f32::round` (exactly, below 2^30 in magnitude; larger values saturate to the same
    /// codes). Every kernel gives the same codes; the AVX-512 one takes 16 values per step.
    #[inline]
    pub fn quantize_u8(self, src: &[f32], dst: &mut [u8], scale: f32, offset: f32) {
        match self.dispatch {
            Dispatch::Scalar => scalar::quantize_u8(src, dst, scale, offset),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX-512 token (see above).
            Dispatch::Avx512(_) => unsafe { x86_512::quantize_u8(src, dst, scale, offset) },
            _ => portable::quantize_u8(src, dst, scale, offset),
        }
    }

    /// 8 × 8 patch normalisation of a row-major `width × height` u8 image into f64, the
    /// reference definition: each full tile becomes (v − mean)/std (population std, true
    /// division; a constant tile becomes 0.0); pixels outside full tiles keep their raw value.
    /// `out[row · width + col]`. Every kernel gives bit-identical results (all sums before the
    /// square root are exact).
    pub fn patch_norm_f64(
        self,
        image: &[u8],
        width: usize,
        height: usize,
        out: &mut [f64],
    ) -> Result<(), KernelError> {
        check_shape(image.len(), out.len(), width, height)?;
        copy_border(image, width, height, out);
        match self.dispatch {
            Dispatch::Scalar => scalar::patch_norm_tiles_f64(image, width, height, out),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX-512 token (see above).
            Dispatch::Avx512(_) => unsafe {
                x86_512::patch_norm_tiles_f64(image, width, height, out)
            },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX2 token (see above).
            Dispatch::Avx2(_) => unsafe { x86::patch_norm_tiles_f64(image, width, height, out) },
            _ => portable::patch_norm_tiles_f64(image, width, height, out),
        }
        Ok(())
    }

    /// [`Kernels::patch_norm_f64`] in f32 (results within a few ulp of the f64 definition).
    pub fn patch_norm_f32(
        self,
        image: &[u8],
        width: usize,
        height: usize,
        out: &mut [f32],
    ) -> Result<(), KernelError> {
        check_shape(image.len(), out.len(), width, height)?;
        copy_border(image, width, height, out);
        match self.dispatch {
            Dispatch::Scalar => scalar::patch_norm_tiles_f32(image, width, height, out),
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX-512 token (see above).
            Dispatch::Avx512(_) => unsafe {
                x86_512::patch_norm_tiles_f32(image, width, height, out)
            },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: an AVX2 token (see above).
            Dispatch::Avx2(_) => unsafe { x86::patch_norm_tiles_f32(image, width, height, out) },
            _ => portable::patch_norm_tiles_f32(image, width, height, out),
        }
        Ok(())
    }
}

pub(crate) use scalar::round_half_away;

fn check_shape(
    input: usize,
    output: usize,
    width: usize,
    height: usize,
) -> Result<(), KernelError> {
    let needed = width * height;
    if input < needed {
        return Err(KernelError::ShortInput { needed, got: input });
    }
    if output < needed {
        return Err(KernelError::ShortOutput {
            needed,
            got: output,
        });
    }
    Ok(())
}

/// Copies the pixels outside full 8 × 8 tiles (right columns, bottom rows) unchanged.
fn copy_border<T: From<u8> + Copy>(image: &[u8], width: usize, height: usize, out: &mut [T]) {
    let tiled_w = width / 8 * 8;
    let tiled_h = height / 8 * 8;
    for (row, (src, dst)) in image
        .chunks_exact(width)
        .zip(out.chunks_exact_mut(width))
        .take(height)
        .enumerate()
    {
        let from = if row < tiled_h { tiled_w } else { 0 };
        for (d, &s) in dst[from..].iter_mut().zip(&src[from..]) {
            *d = T::from(s);
        }
    }
}

#[cfg(test)]
mod tests;

//! SIMD kernels behind one safe API: sum of absolute differences (SAD) and 8 × 8 patch
//! normalisation.
//!
//! # Kernels and how AVX2 / AVX-512 are selected
//!
//! Every function takes a [`Kernel`]:
//!
//! - [`Kernel::Scalar`]: plain loops, the definition the others are tested against.
//! - [`Kernel::Portable`]: the `wide` crate. `wide` picks its instruction set **at compile time**
//!   from the enabled target features: a default x86-64 build gets SSE2 (a `f32x8` is two 128-bit
//!   halves), aarch64 gets NEON (baseline there), and `RUSTFLAGS="-C target-cpu=native"` on an
//!   AVX2 machine makes it use AVX2.
//! - [`Kernel::Avx2`]: hand-written `std::arch::x86_64` SAD kernels compiled with
//!   `#[target_feature(enable = "avx2")]`, so a **default build** uses AVX2 at run time when
//!   `is_x86_feature_detected!("avx2")` says the CPU has it, and the same for patch
//!   normalisation (integer tile statistics, vector conversion and true division). On other
//!   architectures, or on x86 CPUs without AVX2, `Kernel::Avx2` falls back to the portable
//!   path, so every kernel value is safe to pass everywhere.
//! - [`Kernel::Avx512`]: hand-written AVX-512 (F, BW, DQ, VL) SAD kernels and f64 patch
//!   normalisation, selected at run time the same way; on CPUs without AVX-512 it runs the AVX2
//!   kernels when the CPU has AVX2, else the portable path. Kernels it has no AVX-512 version of
//!   (four-query SAD) run the AVX2 code; f64 SAD runs the portable
//!   path, as it does for `Avx2`. The two-reference u8 kernel also needs AVX-512 VNNI (its
//!   VPDPWSSD accumulation); without it, it runs as two one-reference calls. The f64 patch
//!   normalisation stays bit-identical to the definition (certified reciprocal quotients, see
//!   `x86_512.rs`); the f32 one is bit-identical to the AVX2 kernel.
//!
//! [`Kernel::detect`] returns the fastest kernel available on the running CPU. No
//! `.cargo/config.toml` changes the build; users who want `wide` itself on AVX2/AVX-512 build
//! with `RUSTFLAGS="-C target-cpu=native"`.
//!
//! Lengths: SAD functions compare the common prefix of their inputs (the shorter length);
//! patch normalisation reports short buffers as [`KernelError`].

mod portable;
mod scalar;
#[cfg(target_arch = "x86_64")]
mod x86;
#[cfg(target_arch = "x86_64")]
mod x86_512;

/// `TERM` of the multi-query f32 kernels: sum |r − q| per element pair (their SAD).
const TERM_ABS_DIFF: u8 = 0;
/// `TERM` of the multi-query f32 kernels: sum min(r, q) (see [`min_sum_f32_x8_prefetch`]).
const TERM_MIN: u8 = 1;

/// Which implementation of the kernels to run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kernel {
    /// Plain scalar loops: the reference definitions.
    Scalar,
    /// `wide` SIMD (SSE2 on a default x86-64 build, NEON on aarch64).
    Portable,
    /// AVX2 intrinsics chosen at run time (x86-64 with AVX2 only; else the portable path).
    Avx2,
    /// AVX-512 intrinsics chosen at run time (x86-64 with AVX-512 F/BW/DQ/VL only; else the
    /// AVX2 path, else the portable one).
    Avx512,
}

impl Kernel {
    /// The fastest kernel the running CPU supports.
    pub fn detect() -> Self {
        if Self::Avx512.is_native() {
            Self::Avx512
        } else if Self::Avx2.is_native() {
            Self::Avx2
        } else {
            Self::Portable
        }
    }

    /// True when this kernel runs its own code on this CPU (false for `Avx2` without AVX2,
    /// which then runs the portable path).
    pub fn is_native(self) -> bool {
        match self {
            Self::Scalar | Self::Portable => true,
            Self::Avx2 => avx2_available(),
            Self::Avx512 => avx512_available(),
        }
    }

    /// Short name for reports and benchmark labels: `scalar`, `wide-sse2`, `wide-neon`,
    /// `wide-avx2`, `avx2`, `avx2-fallback`, `avx512` or `avx512-fallback`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Scalar => "scalar",
            Self::Portable => portable_name(),
            Self::Avx2 if avx2_available() => "avx2",
            Self::Avx2 => "avx2-fallback",
            Self::Avx512 if avx512_available() => "avx512",
            Self::Avx512 => "avx512-fallback",
        }
    }

    /// All kernels, for tests and benchmarks.
    pub const ALL: [Kernel; 4] = [Self::Scalar, Self::Portable, Self::Avx2, Self::Avx512];
}

const fn portable_name() -> &'static str {
    if cfg!(target_feature = "avx2") {
        "wide-avx2"
    } else if cfg!(target_arch = "aarch64") {
        "wide-neon"
    } else if cfg!(target_feature = "sse2") {
        "wide-sse2"
    } else {
        "wide-scalar"
    }
}

#[inline]
fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[inline]
fn avx512_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// One line naming the VPR kernels that run their own code on this CPU and those that cannot
/// run here, with the code they run instead, for test output and CI logs, e.g.
/// `VPR kernels: ran scalar, wide-sse2, avx2; NOT RUN on this CPU: avx512 (untested here;
/// Kernel::Avx512 ran the avx2 code instead)`. Where AVX-512 runs but VNNI is missing, the two-reference u8 kernel
/// is named as not run.
pub fn coverage_summary() -> String {
    // Only x86-64 adds to the lists after this (the VNNI line).
    #[cfg_attr(not(target_arch = "x86_64"), allow(unused_mut))]
    let mut ran: Vec<String> = Kernel::ALL
        .into_iter()
        .filter(|k| k.is_native())
        .map(|k| k.name().to_string())
        .collect();
    #[cfg_attr(not(target_arch = "x86_64"), allow(unused_mut))]
    let mut not_run: Vec<String> = Kernel::ALL
        .into_iter()
        .filter(|k| !k.is_native())
        .map(|k| {
            let instead = match k {
                Kernel::Avx512 if Kernel::Avx2.is_native() => Kernel::Avx2,
                _ => Kernel::Portable,
            };
            let bare = k.name().trim_end_matches("-fallback");
            format!(
                "{bare} (untested here; Kernel::{k:?} ran the {} code instead)",
                instead.name()
            )
        })
        .collect();
    #[cfg(target_arch = "x86_64")]
    if Kernel::Avx512.is_native() {
        if avx512_vnni_available() {
            ran.push("avx512-vnni".into());
        } else {
            not_run.push(
                "avx512-vnni (the two-reference u8 kernel ran as two one-reference calls)".into(),
            );
        }
    }
    if not_run.is_empty() {
        not_run.push("none".into());
    }
    format!(
        "VPR kernels: ran {}; NOT RUN on this CPU: {}",
        ran.join(", "),
        not_run.join(", ")
    )
}

/// AVX-512 with VNNI (VPDPWSSD), which the two-reference u8 kernel also needs.
#[cfg(target_arch = "x86_64")]
#[inline]
fn avx512_vnni_available() -> bool {
    avx512_available() && std::arch::is_x86_feature_detected!("avx512vnni")
}

/// True when `kernel` should run AVX2 code: `Avx2` on an AVX2 CPU, or `Avx512` on a CPU with
/// AVX2 but not AVX-512 (or for kernels without an AVX-512 version).
#[cfg(target_arch = "x86_64")]
#[inline]
fn runs_avx2(kernel: Kernel) -> bool {
    matches!(kernel, Kernel::Avx2 | Kernel::Avx512) && avx2_available()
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

/// Sum of |a − b| over the common prefix, f32 accumulators (order differs per kernel).
#[inline]
pub fn sad_f32(kernel: Kernel, a: &[f32], b: &[f32]) -> f32 {
    match kernel {
        Kernel::Scalar => scalar::sad_f32(a, b),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 if avx512_available() => {
            // SAFETY: the CPU supports AVX-512 F/BW/DQ/VL and FMA (checked just above).
            unsafe { x86_512::sad_f32(a, b) }
        }
        #[cfg(target_arch = "x86_64")]
        _ if runs_avx2(kernel) => {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { x86::sad_f32(a, b) }
        }
        _ => portable::sad_f32(a, b),
    }
}

/// SAD of one reference `r` against four queries at once (one load of `r` per four
/// comparisons); compares the common prefix of all five slices.
#[inline]
pub fn sad_f32_x4(kernel: Kernel, r: &[f32], q: [&[f32]; 4]) -> [f32; 4] {
    match kernel {
        Kernel::Scalar => q.map(|q| scalar::sad_f32(r, q)),
        #[cfg(target_arch = "x86_64")]
        _ if runs_avx2(kernel) => {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { x86::sad_f32_x4(r, q) }
        }
        _ => portable::sums_f32_x4::<TERM_ABS_DIFF>(r, q),
    }
}

/// SAD of one reference `r` against eight queries at once (one load of `r` per eight
/// comparisons); compares the common prefix of all nine slices.
#[inline]
pub fn sad_f32_x8(kernel: Kernel, r: &[f32], q: [&[f32]; 8]) -> [f32; 8] {
    sums_f32_x8::<TERM_ABS_DIFF>(kernel, r, q, &[])
}

/// Σ min(r, q_j) over the common prefix of one reference and eight queries (f32 accumulators,
/// order differs per kernel), prefetching `next` (the reference data compared after this call).
///
/// This is the batched matcher's f32 kernel. Per element |r − q| = r + q − 2 min(r, q), so
/// SAD(r, q) = Σr + Σq − 2 Σmin(r, q): with the row sums known, one min and one add per element
/// pair replace a subtract, an absolute value and an add. The identity is exact in real
/// arithmetic; in f32 its rounding error scales with Σ|r| + Σ|q| rather than with the SAD.
#[inline]
pub fn min_sum_f32_x8_prefetch(
    kernel: Kernel,
    r: &[f32],
    q: [&[f32]; 8],
    next: &[f32],
) -> [f32; 8] {
    sums_f32_x8::<TERM_MIN>(kernel, r, q, next)
}

/// The eight-query f32 kernels' dispatch, for either `TERM`.
#[inline]
fn sums_f32_x8<const TERM: u8>(
    kernel: Kernel,
    r: &[f32],
    q: [&[f32]; 8],
    next: &[f32],
) -> [f32; 8] {
    match kernel {
        Kernel::Scalar => q.map(|q| scalar::sums_f32::<TERM>(r, q)),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 if avx512_available() => {
            // SAFETY: the CPU supports AVX-512 F/BW/DQ/VL and FMA (checked just above).
            unsafe { x86_512::sums_f32_x8::<TERM>(r, q, next) }
        }
        #[cfg(target_arch = "x86_64")]
        _ if runs_avx2(kernel) => {
            prefetch(next);
            // SAFETY: the CPU supports AVX2 (checked just above).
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

/// [`min_sum_f32_x8_prefetch`] for two references at once: `[[Σmin(r[i], q[j]); 8]; 2]` over
/// the common prefix of all ten slices, prefetching both `next` slices. On AVX-512 each query
/// vector is loaded once per two comparisons; other kernels run two eight-query calls.
#[inline]
pub fn min_sum_f32_2x8_prefetch(
    kernel: Kernel,
    r: [&[f32]; 2],
    q: [&[f32]; 8],
    next: [&[f32]; 2],
) -> [[f32; 8]; 2] {
    #[cfg(target_arch = "x86_64")]
    if kernel == Kernel::Avx512 && avx512_available() {
        // SAFETY: the CPU supports AVX-512 F/BW/DQ/VL and FMA (checked just above).
        return unsafe { x86_512::min_sum_f32_2x8(r, q, next) };
    }
    let n = r[0].len().min(r[1].len());
    [0, 1].map(|i| min_sum_f32_x8_prefetch(kernel, &r[i][..n], q, next[i]))
}

/// Sum of |a − b| over the common prefix in f64 (for the parity path).
#[inline]
pub fn sad_f64(kernel: Kernel, a: &[f64], b: &[f64]) -> f64 {
    match kernel {
        Kernel::Scalar => scalar::sad_f64(a, b),
        _ => portable::sad_f64(a, b),
    }
}

/// Sum of |a − b| over the common prefix of two u8 vectors (exact).
#[inline]
pub fn sad_u8(kernel: Kernel, a: &[u8], b: &[u8]) -> u64 {
    match kernel {
        Kernel::Scalar => scalar::sad_u8(a, b),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 if avx512_available() => {
            // SAFETY: the CPU supports AVX-512 F/BW/DQ/VL and FMA (checked just above).
            unsafe { x86_512::sad_u8(a, b) }
        }
        #[cfg(target_arch = "x86_64")]
        _ if runs_avx2(kernel) => {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { x86::sad_u8(a, b) }
        }
        _ => portable::sad_u8(a, b),
    }
}

/// u8 SAD of one reference against four queries at once (exact).
#[inline]
pub fn sad_u8_x4(kernel: Kernel, r: &[u8], q: [&[u8]; 4]) -> [u64; 4] {
    match kernel {
        Kernel::Scalar => q.map(|q| scalar::sad_u8(r, q)),
        #[cfg(target_arch = "x86_64")]
        _ if runs_avx2(kernel) => {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { x86::sad_u8_x4(r, q) }
        }
        _ => q.map(|q| portable::sad_u8(r, q)),
    }
}

/// u8 SAD of one reference against eight queries at once (exact).
#[inline]
pub fn sad_u8_x8(kernel: Kernel, r: &[u8], q: [&[u8]; 8]) -> [u64; 8] {
    sad_u8_x8_prefetch(kernel, r, q, &[])
}

/// [`sad_u8_x8`] that also prefetches `next` (the reference data compared after this call)
/// into cache; the AVX-512 kernel spreads those prefetches over its loop.
#[inline]
pub fn sad_u8_x8_prefetch(kernel: Kernel, r: &[u8], q: [&[u8]; 8], next: &[u8]) -> [u64; 8] {
    match kernel {
        Kernel::Scalar => q.map(|q| scalar::sad_u8(r, q)),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 if avx512_available() => {
            // SAFETY: the CPU supports AVX-512 F/BW/DQ/VL and FMA (checked just above).
            unsafe { x86_512::sad_u8_x8(r, q, next) }
        }
        #[cfg(target_arch = "x86_64")]
        _ if runs_avx2(kernel) => {
            prefetch(next);
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { x86::sad_u8_x8(r, q) }
        }
        _ => {
            prefetch(next);
            q.map(|q| portable::sad_u8(r, q))
        }
    }
}

/// [`sad_u8_x8_prefetch`] for two references at once: `[[SAD(r[i], q[j]); 8]; 2]` over the
/// common prefix of all ten slices (exact), prefetching both `next` slices. On AVX-512 with
/// VNNI, and up to 16 MiB per slice, each query vector is loaded once per two comparisons;
/// otherwise this runs two eight-query calls.
#[inline]
pub fn sad_u8_2x8_prefetch(
    kernel: Kernel,
    r: [&[u8]; 2],
    q: [&[u8]; 8],
    next: [&[u8]; 2],
) -> [[u64; 8]; 2] {
    let n = r[0].len().min(r[1].len());
    #[cfg(target_arch = "x86_64")]
    if kernel == Kernel::Avx512 && avx512_vnni_available() && n <= x86_512::SAD_U8_2X8_MAX_LEN {
        // SAFETY: the CPU supports AVX-512 F/BW/VNNI (checked just above).
        return unsafe { x86_512::sad_u8_2x8(r, q, next) };
    }
    [0, 1].map(|i| sad_u8_x8_prefetch(kernel, &r[i][..n], q, next[i]))
}

/// The u8 quantiser's codes of `src` into `dst` (the shorter length):
/// clamp(offset + round_half_away(scale · v), 0, 255), NaN → 0, where round_half_away is
/// `f32::round` (exactly, below 2^30 in magnitude; larger values saturate to the same codes).
/// Every kernel gives the same codes; the AVX-512 one takes 16 values per step.
#[inline]
pub fn quantize_u8(kernel: Kernel, src: &[f32], dst: &mut [u8], scale: f32, offset: f32) {
    match kernel {
        Kernel::Scalar => scalar::quantize_u8(src, dst, scale, offset),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 if avx512_available() => {
            // SAFETY: the CPU supports AVX-512 F/BW/DQ/VL and FMA (checked just above).
            unsafe { x86_512::quantize_u8(src, dst, scale, offset) }
        }
        _ => portable::quantize_u8(src, dst, scale, offset),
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

/// 8 × 8 patch normalisation of a row-major `width × height` u8 image into f64, the reference
/// definition: each full tile becomes (v − mean)/std (population std, true division; a constant
/// tile becomes 0.0); pixels outside full tiles keep their raw value. `out[row · width + col]`.
/// Every kernel gives bit-identical results (all sums before the square root are exact).
pub fn patch_norm_f64(
    kernel: Kernel,
    image: &[u8],
    width: usize,
    height: usize,
    out: &mut [f64],
) -> Result<(), KernelError> {
    check_shape(image.len(), out.len(), width, height)?;
    copy_border(image, width, height, out);
    match kernel {
        Kernel::Scalar => scalar::patch_norm_tiles_f64(image, width, height, out),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 if avx512_available() => {
            // SAFETY: the CPU supports AVX-512 F/BW/DQ/VL and FMA (checked just above).
            unsafe { x86_512::patch_norm_tiles_f64(image, width, height, out) }
        }
        #[cfg(target_arch = "x86_64")]
        _ if runs_avx2(kernel) => {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { x86::patch_norm_tiles_f64(image, width, height, out) }
        }
        _ => portable::patch_norm_tiles_f64(image, width, height, out),
    }
    Ok(())
}

/// [`patch_norm_f64`] in f32 (results within a few ulp of the f64 definition).
pub fn patch_norm_f32(
    kernel: Kernel,
    image: &[u8],
    width: usize,
    height: usize,
    out: &mut [f32],
) -> Result<(), KernelError> {
    check_shape(image.len(), out.len(), width, height)?;
    copy_border(image, width, height, out);
    match kernel {
        Kernel::Scalar => scalar::patch_norm_tiles_f32(image, width, height, out),
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 if avx512_available() => {
            // SAFETY: the CPU supports AVX-512 F/BW/DQ/VL and FMA (checked just above).
            unsafe { x86_512::patch_norm_tiles_f32(image, width, height, out) }
        }
        #[cfg(target_arch = "x86_64")]
        _ if runs_avx2(kernel) => {
            // SAFETY: the CPU supports AVX2 (checked just above).
            unsafe { x86::patch_norm_tiles_f32(image, width, height, out) }
        }
        _ => portable::patch_norm_tiles_f32(image, width, height, out),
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

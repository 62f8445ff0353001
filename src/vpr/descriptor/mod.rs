//! Frame descriptors: histogram equalisation, grey conversion, 4× area downsampling and 8 × 8
//! patch normalisation.
//!
//! - *Seed* mode ([`DescriptorExtractor::seed`]) reproduces the reference pipeline bit for bit
//!   (VPR reference §8): 5,590 f64 values, z-scores in full tiles and 470 raw border values.
//! - *Fast* mode ([`DescriptorExtractor::fast`]) computes the same definition in f32, straight
//!   into a database row; [`DescriptorExtractor::fast_full_resolution`] skips the downsampling
//!   (89,960 values).
//!
//! Input planes are row-major 260 × 346 u8 images: B = OFF counts, G = the reference's unused
//! channel (normally zero), R = ON counts.
//!
//! Section numbers (§) are those of the VPR reference, `docs/reference/vpr-pipeline.md`.

mod seed;
#[cfg(target_arch = "x86_64")]
mod seed_x86;

pub use seed::{bgr_to_gray, equalize_hist, equalize_lut, histogram, resize_quarter_area};

use crate::events::{HEIGHT, PIXELS, WIDTH};
use crate::simd::Isa;
use crate::vpr::kernels::{self, Kernels};
use crate::vpr::{SEED_DESCRIPTOR_LEN, SMALL_HEIGHT, SMALL_WIDTH};

/// Length of a full-resolution fast descriptor: 260 × 346 = 89,960.
pub const FULL_DESCRIPTOR_LEN: usize = PIXELS;

/// The three colour planes of a frame image in OpenCV's BGR order.
#[derive(Debug, Clone, Copy)]
pub struct FramePlanes<'a> {
    /// Blue = channel 0 = OFF counts, 89,960 bytes.
    pub b: &'a [u8],
    /// Green = channel 1 (zero in the reference frames); `None` means all zero.
    pub g: Option<&'a [u8]>,
    /// Red = channel 2 = ON counts, 89,960 bytes.
    pub r: &'a [u8],
}

impl<'a> FramePlanes<'a> {
    /// The planes of an event frame (G all zero).
    pub fn from_frame(frame: &'a crate::vpr::frames::EventFrame) -> Self {
        Self {
            b: frame.off(),
            g: None,
            r: frame.on(),
        }
    }
}

/// A descriptor input or output buffer has the wrong size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DescriptorError {
    /// A colour plane is not 346 × 260 bytes.
    #[error("plane {plane} holds {got} bytes, {needed} needed (260 × 346)")]
    PlaneSize {
        /// Which plane: "B", "G" or "R".
        plane: &'static str,
        /// Bytes given.
        got: usize,
        /// Bytes needed.
        needed: usize,
    },
    /// An interleaved image is not 260 × 346 × 3 bytes.
    #[error("frame image holds {got} bytes, {needed} needed (260 × 346 × 3)")]
    ImageSize {
        /// Bytes given.
        got: usize,
        /// Bytes needed.
        needed: usize,
    },
    /// The output slice is too short.
    #[error("descriptor output holds {got} values, {needed} needed")]
    ShortOutput {
        /// Values given.
        got: usize,
        /// Values needed.
        needed: usize,
    },
}

impl From<kernels::KernelError> for DescriptorError {
    fn from(e: kernels::KernelError) -> Self {
        match e {
            kernels::KernelError::ShortOutput { needed, got }
            | kernels::KernelError::ShortInput { needed, got } => Self::ShortOutput { got, needed },
        }
    }
}

/// Computes descriptors with pre-allocated scratch (no allocation per frame).
#[derive(Debug, Clone)]
pub struct DescriptorExtractor {
    kernels: Kernels,
    small: Vec<u8>,
    gray: Vec<u8>,
    planes: [Vec<u8>; 3],
}

impl Default for DescriptorExtractor {
    /// [`DescriptorExtractor::new`].
    fn default() -> Self {
        Self::new()
    }
}

impl DescriptorExtractor {
    /// An extractor running the fastest kernels of this CPU ([`Kernels::detect`]).
    pub fn new() -> Self {
        Self::with_kernels(Kernels::detect())
    }

    /// An extractor running the kernels of `isa` (for tests and benchmarks; see
    /// [`Kernels::new`]). Every instruction set gives the same descriptors.
    pub fn with_isa(isa: Isa) -> Self {
        Self::with_kernels(Kernels::new(isa))
    }

    /// An extractor running `kernels`.
    pub(crate) fn with_kernels(kernels: Kernels) -> Self {
        Self {
            kernels,
            small: vec![0; SEED_DESCRIPTOR_LEN],
            gray: Vec::new(),
            planes: [Vec::new(), Vec::new(), Vec::new()],
        }
    }

    /// The kernels in use.
    pub fn kernels(&self) -> Kernels {
        self.kernels
    }

    /// The 86 × 65 grey image after equalisation, grey conversion and INTER_AREA downsampling.
    pub fn small_image(&mut self, planes: FramePlanes<'_>) -> Result<&[u8], DescriptorError> {
        let luts = luts(self.kernels, planes)?;
        match planes.g {
            #[cfg(target_arch = "x86_64")]
            None if self.kernels.dispatch().avx2().is_some() => {
                // SAFETY: the dispatch holds an AVX2 token (checked just above), which only
                // detection mints.
                unsafe { seed_x86::gray_resize_quarter(planes.b, planes.r, &luts, &mut self.small) }
            }
            _ => seed::gray_resize_quarter(planes, &luts, &mut self.small),
        }
        Ok(&self.small)
    }

    /// Seed-mode descriptor: the reference's 5,590 f64 values, bit-exact. `out` must hold at
    /// least 5,590 values; only the first 5,590 are written.
    pub fn seed(
        &mut self,
        planes: FramePlanes<'_>,
        out: &mut [f64],
    ) -> Result<(), DescriptorError> {
        check_out(out.len(), SEED_DESCRIPTOR_LEN)?;
        self.small_image(planes)?;
        self.kernels
            .patch_norm_f64(&self.small, SMALL_WIDTH, SMALL_HEIGHT, out)?;
        Ok(())
    }

    /// Fast-mode descriptor: the seed definition in f32 (within ~1e-6 of seed mode), 5,590
    /// values written to the start of `out` (e.g. a padded database row).
    pub fn fast(
        &mut self,
        planes: FramePlanes<'_>,
        out: &mut [f32],
    ) -> Result<(), DescriptorError> {
        check_out(out.len(), SEED_DESCRIPTOR_LEN)?;
        self.small_image(planes)?;
        self.kernels
            .patch_norm_f32(&self.small, SMALL_WIDTH, SMALL_HEIGHT, out)?;
        Ok(())
    }

    /// Fast mode at full resolution (no downsampling): 89,960 f32 values, patch-normalised in
    /// 8 × 8 tiles (32 × 43 full tiles; rows 256–259 and columns 344–345 stay raw grey).
    pub fn fast_full_resolution(
        &mut self,
        planes: FramePlanes<'_>,
        out: &mut [f32],
    ) -> Result<(), DescriptorError> {
        check_out(out.len(), FULL_DESCRIPTOR_LEN)?;
        let luts = luts(self.kernels, planes)?;
        self.gray.resize(PIXELS, 0);
        seed::gray_full(planes, &luts, &mut self.gray);
        self.kernels
            .patch_norm_f32(&self.gray, WIDTH as usize, HEIGHT as usize, out)?;
        Ok(())
    }

    /// Seed-mode descriptor of an interleaved (260, 346, 3) uint8 image, the reference layout
    /// (channel 0 = OFF, channel 1 = G, channel 2 = ON).
    pub fn seed_from_image(
        &mut self,
        image: &[u8],
        out: &mut [f64],
    ) -> Result<(), DescriptorError> {
        if image.len() != 3 * PIXELS {
            return Err(DescriptorError::ImageSize {
                got: image.len(),
                needed: 3 * PIXELS,
            });
        }
        let mut planes = std::mem::take(&mut self.planes);
        for p in &mut planes {
            p.resize(PIXELS, 0);
        }
        let [b, g, r] = &mut planes;
        for (((px, b), g), r) in image
            .chunks_exact(3)
            .zip(b.iter_mut())
            .zip(g.iter_mut())
            .zip(r.iter_mut())
        {
            (*b, *g, *r) = (px[0], px[1], px[2]);
        }
        let result = self.seed(FramePlanes { b, g: Some(g), r }, out);
        self.planes = planes;
        result
    }
}

fn check_out(got: usize, needed: usize) -> Result<(), DescriptorError> {
    if got < needed {
        return Err(DescriptorError::ShortOutput { got, needed });
    }
    Ok(())
}

fn check_plane(plane: &'static str, p: &[u8]) -> Result<(), DescriptorError> {
    if p.len() != PIXELS {
        return Err(DescriptorError::PlaneSize {
            plane,
            got: p.len(),
            needed: PIXELS,
        });
    }
    Ok(())
}

/// [`histogram`] on `kernels` (the AVX2 version gives the identical counts).
fn histogram_on(kernels: Kernels, src: &[u8]) -> [u32; 256] {
    #[cfg(target_arch = "x86_64")]
    if kernels.dispatch().avx2().is_some() {
        // SAFETY: the dispatch holds an AVX2 token (checked just above), which only detection
        // mints.
        return unsafe { seed_x86::histogram(src) };
    }
    let _ = kernels;
    histogram(src)
}

/// Equalisation LUTs of the B, G, R planes (G identity when absent).
fn luts(kernels: Kernels, planes: FramePlanes<'_>) -> Result<[[u8; 256]; 3], DescriptorError> {
    check_plane("B", planes.b)?;
    check_plane("R", planes.r)?;
    let g = match planes.g {
        Some(g) => {
            check_plane("G", g)?;
            equalize_lut(&histogram_on(kernels, g), g.len())
        }
        None => std::array::from_fn(|i| i as u8),
    };
    let b = equalize_lut(&histogram_on(kernels, planes.b), PIXELS);
    let r = equalize_lut(&histogram_on(kernels, planes.r), PIXELS);
    Ok([b, g, r])
}

#[cfg(test)]
mod tests;

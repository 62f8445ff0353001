//! What every pixel's photodiode receives at camera position `s`: the world's reflectance turned
//! into log photocurrent for one traversal's light level, looked up through the camera geometry.
//!
//! Photocurrent I = gain · [`WHITE_PHOTOCURRENT_A`] · reflectance + [`DARK_CURRENT_A`]. The
//! per-traversal texture holds ln(I / 1 fA) for every texel of every mip level, so a step costs
//! two loads and a lerp per pixel: `L(p, s) = tex[surface, level](s + ahead_p, across_p)`, linear
//! along the route, nearest across (the across coordinate of a pixel never changes, so nearest
//! sampling there causes no temporal artefacts).

use super::camera::CameraGeometry;
use super::world::{MIP_LEVELS, World};
use crate::events::PIXELS;

/// Photocurrent of a white (reflectance 1) surface at light gain 1 ("high" brightness), amperes.
/// Indoor DVS photocurrents are tens to hundreds of fA (Graça & Delbruck 2021); 250 fA puts a
/// mid-grey wall at 125 fA.
pub const WHITE_PHOTOCURRENT_A: f64 = 250e-15;
/// Photodiode dark current, amperes (fA scale). It compresses contrast and adds shot noise when
/// the photocurrent becomes comparable — one reason low light loses signal.
pub const DARK_CURRENT_A: f64 = 0.5e-15;

/// The log-photocurrent lookup of one traversal.
#[derive(Debug, Clone)]
pub struct SceneSampler {
    tex: Vec<f32>,
    ahead_texels: Vec<f32>,
    base: Vec<u32>,
    stride: Vec<u32>,
    level: Vec<u8>,
    inv_texel_m: [f64; MIP_LEVELS],
    max_i0: [usize; MIP_LEVELS],
    min_log: f32,
    max_log: f32,
}

impl SceneSampler {
    /// The sampler for `world` seen through `geometry` at light `gain`.
    pub fn new(world: &World, geometry: &CameraGeometry, gain: f64) -> Self {
        let scale = gain * WHITE_PHOTOCURRENT_A / 1e-15;
        let dark = DARK_CURRENT_A / 1e-15;
        let mut tex = Vec::new();
        // Offset of slab (surface, level) in `tex`.
        let mut slab = [[0usize; MIP_LEVELS]; 4];
        let mut inv_texel_m = [0.0; MIP_LEVELS];
        let mut max_i0 = [usize::MAX; MIP_LEVELS];
        let (mut min_log, mut max_log) = (f32::INFINITY, f32::NEG_INFINITY);
        for (si, levels) in world.surfaces.iter().enumerate() {
            for (l, t) in levels.iter().enumerate().take(MIP_LEVELS) {
                slab[si][l] = tex.len();
                inv_texel_m[l] = 1.0 / t.texel_m;
                max_i0[l] = max_i0[l].min(t.along.saturating_sub(2));
                for &r in &t.data {
                    let v = (scale * r as f64 + dark).ln() as f32;
                    min_log = min_log.min(v);
                    max_log = max_log.max(v);
                    tex.push(v);
                }
            }
        }
        let mut ahead_texels = Vec::with_capacity(PIXELS);
        let mut base = Vec::with_capacity(PIXELS);
        let mut stride = Vec::with_capacity(PIXELS);
        let mut level = Vec::with_capacity(PIXELS);
        for v in &geometry.views {
            let si = v.surface as usize;
            let l = (v.level as usize).min(MIP_LEVELS - 1);
            let t = &world.surfaces[si][l];
            ahead_texels.push((v.ahead_m * inv_texel_m[l]) as f32);
            let j = ((v.across_m * inv_texel_m[l]) as usize).min(t.across - 1);
            base.push((slab[si][l] + j) as u32);
            stride.push(t.across as u32);
            level.push(l as u8);
        }
        Self {
            tex,
            ahead_texels,
            base,
            stride,
            level,
            inv_texel_m,
            max_i0,
            min_log,
            max_log,
        }
    }

    /// Writes every pixel's log photocurrent ln(I / 1 fA) at camera position `s_m` plus the
    /// common lighting offset `offset` into `out` (length [`PIXELS`]).
    pub fn sample(&self, s_m: f64, offset: f32, out: &mut [f32]) {
        let mut s_tex = [0f32; MIP_LEVELS];
        for (l, v) in s_tex.iter_mut().enumerate() {
            *v = (s_m.max(0.0) * self.inv_texel_m[l]) as f32;
        }
        let n = out.len().min(self.level.len());
        for p in 0..n {
            let l = self.level[p] as usize;
            let u = s_tex[l] + self.ahead_texels[p];
            let i0 = (u as usize).min(self.max_i0[l]);
            let f = (u - i0 as f32).clamp(0.0, 1.0);
            let st = self.stride[p] as usize;
            let idx = self.base[p] as usize + i0 * st;
            let a = self.tex[idx];
            let b = self.tex[idx + st];
            out[p] = a + f * (b - a) + offset;
        }
    }

    /// Smallest and largest log photocurrent of the texture, ln(I / 1 fA).
    pub fn log_range(&self) -> (f32, f32) {
        (self.min_log, self.max_log)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn brightness_shifts_log_intensity_and_motion_moves_the_image() {
        let world = World::procedural(3, 20.0).unwrap();
        let geo = CameraGeometry::new(0.0);
        let hi = SceneSampler::new(&world, &geo, 1.0);
        let lo = SceneSampler::new(&world, &geo, 1.0 / 64.0);
        let mut a = vec![0.0; PIXELS];
        let mut b = vec![0.0; PIXELS];
        hi.sample(5.0, 0.0, &mut a);
        lo.sample(5.0, 0.0, &mut b);
        let mean = |v: &[f32]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        // 64× less light is ln 64 = 4.16 lower, a little less where dark current matters.
        let d = mean(&a) - mean(&b);
        assert!(d > 3.5 && d < 4.17, "{d}");
        // Moving 0.5 m changes the image; returning restores it exactly.
        let mut c = vec![0.0; PIXELS];
        hi.sample(5.5, 0.0, &mut c);
        let changed = a
            .iter()
            .zip(&c)
            .filter(|(x, y)| (*x - *y).abs() > 0.05)
            .count();
        assert!(changed > PIXELS / 4, "{changed}");
        hi.sample(5.0, 0.0, &mut c);
        assert_eq!(a, c);
    }
}

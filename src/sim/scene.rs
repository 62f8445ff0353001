//! What every pixel's photodiode receives at camera position `s`: the world's reflectance turned
//! into log photocurrent for one traversal's light level, looked up through the camera geometry.
//!
//! Photocurrent I = gain · [`WHITE_PHOTOCURRENT_A`] · reflectance + [`DARK_CURRENT_A`]. The
//! per-traversal texture holds ln(I / 1 fA) for every texel of every mip level, so a step costs
//! two loads and a lerp per pixel: `L(p, s) = tex[surface, level](s + ahead_p, across_p)`, linear
//! along the route, nearest across (the across coordinate of a pixel never changes, so nearest
//! sampling there causes no temporal artefacts).

use super::camera::CameraGeometry;
use super::lanes::{self, Lanes};
use super::pixel::GroupInput;
use super::world::{MIP_LEVELS, World};
use wide::f32x8;

#[cfg(test)]
use crate::events::PIXELS;

/// Photocurrent of a white (reflectance 1) surface at light gain 1 ("high" brightness), amperes.
/// Indoor DVS photocurrents are tens to hundreds of fA (Graça & Delbruck 2021); 250 fA puts a
/// mid-grey wall at 125 fA.
pub const WHITE_PHOTOCURRENT_A: f64 = 250e-15;
/// Photodiode dark current, amperes (fA scale). It compresses contrast and adds shot noise when
/// the photocurrent becomes comparable — one reason low light loses signal.
pub const DARK_CURRENT_A: f64 = 0.5e-15;

/// The log-photocurrent lookup of one traversal.
///
/// Texels are stored across-major, along-route innermost (`tex[slab + j · along + i]`), so the
/// two texels of a lerp share a cache line and a pixel keeps reading the same line for many
/// steps while the camera moves. Pixels are visited in *slot* order — sorted by the texel they
/// read — rather than raster order, so one step sweeps the visible texture almost sequentially
/// (the order stays sorted as the camera moves, since every pixel of a mip level advances by
/// the same number of texels). [`SceneSampler::slot_pixels`] maps slots to pixels.
#[derive(Debug, Clone)]
pub struct SceneSampler {
    tex: Vec<f32>,
    slot_pixel: Vec<u32>,
    ahead_texels: Vec<f32>,
    inv_texel: Vec<f32>,
    base: Vec<u32>,
    min_log: f32,
    max_log: f32,
}

/// Camera position along the route in metres, as the sampler wants it.
pub type Position = f32;

impl SceneSampler {
    /// The sampler for `world` seen through `geometry` at light `gain`.
    pub fn new(world: &World, geometry: &CameraGeometry, gain: f64) -> Self {
        let scale = gain * WHITE_PHOTOCURRENT_A / 1e-15;
        let dark = DARK_CURRENT_A / 1e-15;
        let mut tex = Vec::new();
        // Offset of slab (surface, level) in `tex`.
        let mut slab = [[0usize; MIP_LEVELS]; 4];
        let mut inv_texel_m = [0.0; MIP_LEVELS];
        let (mut min_log, mut max_log) = (f32::INFINITY, f32::NEG_INFINITY);
        for (si, levels) in world.surfaces.iter().enumerate() {
            for (l, t) in levels.iter().enumerate().take(MIP_LEVELS) {
                slab[si][l] = tex.len();
                inv_texel_m[l] = 1.0 / t.texel_m;
                for j in 0..t.across {
                    for i in 0..t.along {
                        let r = t.data[i * t.across + j];
                        let v = (scale * r as f64 + dark).ln() as f32;
                        min_log = min_log.min(v);
                        max_log = max_log.max(v);
                        tex.push(v);
                    }
                }
            }
        }
        // (texel row start, ahead in texels, inverse texel size) of every pixel, raster order.
        let lookups: Vec<(u32, f32, f32)> = geometry
            .views
            .iter()
            .map(|v| {
                let si = v.surface as usize;
                let l = (v.level as usize).min(MIP_LEVELS - 1);
                let t = &world.surfaces[si][l];
                let j = ((v.across_m * inv_texel_m[l]) as usize).min(t.across - 1);
                (
                    (slab[si][l] + j * t.along) as u32,
                    (v.ahead_m * inv_texel_m[l]) as f32,
                    inv_texel_m[l] as f32,
                )
            })
            .collect();
        let mut slot_pixel: Vec<u32> = (0..lookups.len() as u32).collect();
        slot_pixel.sort_by(|&a, &b| {
            let (x, y) = (lookups[a as usize], lookups[b as usize]);
            x.0.cmp(&y.0).then(x.1.total_cmp(&y.1)).then(a.cmp(&b))
        });
        let ahead_texels = slot_pixel.iter().map(|&p| lookups[p as usize].1).collect();
        let base = slot_pixel.iter().map(|&p| lookups[p as usize].0).collect();
        let inv_texel = slot_pixel.iter().map(|&p| lookups[p as usize].2).collect();
        Self {
            tex,
            slot_pixel,
            ahead_texels,
            inv_texel,
            base,
            min_log,
            max_log,
        }
    }

    /// The pixel (`y · 346 + x`) of every slot; slots are the order in which the sampler (and
    /// the pixel state) store pixels.
    pub fn slot_pixels(&self) -> &[u32] {
        &self.slot_pixel
    }

    /// The camera position `s_m` as [`SceneSampler::sample_group`] takes it.
    pub fn position(&self, s_m: f64) -> Position {
        s_m.max(0.0) as f32
    }

    /// Log photocurrent ln(I / 1 fA) of the 8 slots from `o` at `pos`, plus the common lighting
    /// offset `offset`. Texel coordinates are computed 8-wide; only the texel loads are scalar.
    #[inline]
    pub fn sample_group(&self, o: usize, pos: &Position, offset: f32, out: &mut [f32; 8]) {
        let inv = load(&self.inv_texel, o);
        let ahead = load(&self.ahead_texels, o);
        let u = f32x8::splat(*pos).mul_add(inv, ahead);
        let i0 = u.trunc_int();
        let f = u - i0.round_float();
        let idx = (wide::i32x8::new(load_i(&self.base, o)) + i0).to_array();
        let mut a = [0f32; 8];
        let mut b = [0f32; 8];
        for lane in 0..8 {
            // In bounds by construction (the texture covers route + view distance); `get`
            // keeps a bad geometry from panicking.
            let k = idx[lane] as usize;
            a[lane] = self.tex.get(k).copied().unwrap_or(0.0);
            b[lane] = self.tex.get(k + 1).copied().unwrap_or(0.0);
        }
        let a = f32x8::new(a);
        let b = f32x8::new(b);
        *out = ((b - a).mul_add(f, a) + f32x8::splat(offset)).to_array();
    }

    /// Like [`SceneSampler::sample_group`], bit for bit, but reads the two texels of each slot's
    /// lerp from `cache` and touches the texture only for slots whose texel index changed since
    /// the cache was filled. A slot keeps reading the same texel pair for many steps (the camera
    /// moves a fraction of a texel per step), so this turns one random texture access per pixel
    /// and step into three sequential streams.
    #[inline(always)]
    pub fn sample_group_cached<V: Lanes>(
        &self,
        t: V::Token,
        cache: &mut TexelCache,
        o: usize,
        pos: &Position,
        offset: f32,
    ) -> V {
        let (i0, f) = self.texel_coordinate::<V>(t, o, pos);
        if !V::int_all_eq(i0, V::load_int(t, lanes::lanes_of(&cache.along, o))) {
            cache.fill(self, o, &V::int_to_array(i0));
        }
        let a: V = lanes::load(t, &cache.first, o);
        let d: V = lanes::load(t, &cache.slope, o);
        d.mul_add(f, a) + V::splat(t, offset)
    }

    /// The along-route texel coordinate of the 8 slots from `o` at `pos`: its integer part
    /// (relative to each slot's line) and its fraction, as the vector lookups lerp them.
    #[inline(always)]
    fn texel_coordinate<V: Lanes>(&self, t: V::Token, o: usize, pos: &Position) -> (V::Int, V) {
        let inv: V = lanes::load(t, &self.inv_texel, o);
        let ahead: V = lanes::load(t, &self.ahead_texels, o);
        let u = V::splat(t, *pos).mul_add(inv, ahead);
        let i0 = u.trunc_int();
        (i0, u - V::int_to_float(i0))
    }

    /// Like [`SceneSampler::sample_group`], bit for bit, with the texel loads as two gathers
    /// (one instruction each where [`Lanes::HAS_GATHER`]).
    #[inline(always)]
    pub fn sample_group_gather<V: Lanes>(
        &self,
        t: V::Token,
        o: usize,
        pos: &Position,
        offset: f32,
    ) -> V {
        let (i0, f) = self.texel_coordinate::<V>(t, o, pos);
        let k = V::int_add(V::load_uint_bits(t, lanes::lanes_of(&self.base, o)), i0);
        let (a, b) = V::gather_pair(t, &self.tex, k);
        (b - a).mul_add(f, a) + V::splat(t, offset)
    }

    /// Texel at `k` of the log texture (0 outside: unreachable by construction).
    #[inline]
    fn texel(&self, k: i64) -> f32 {
        usize::try_from(k)
            .ok()
            .and_then(|k| self.tex.get(k))
            .copied()
            .unwrap_or(0.0)
    }

    /// Writes every slot's log photocurrent at camera position `s_m` plus `offset` into `out`
    /// (length [`crate::events::PIXELS`], slot order).
    pub fn sample(&self, s_m: f64, offset: f32, out: &mut [f32]) {
        let pos = self.position(s_m);
        let mut buf = [0f32; 8];
        for (g, chunk) in out.chunks_exact_mut(8).enumerate() {
            self.sample_group(g * 8, &pos, offset, &mut buf);
            chunk.copy_from_slice(&buf);
        }
    }

    /// Smallest and largest log photocurrent of the texture, ln(I / 1 fA).
    pub fn log_range(&self) -> (f32, f32) {
        (self.min_log, self.max_log)
    }
}

/// The scene as the pixel pass's input at one camera position and lighting offset: the
/// texture read by gathers where the lanes have a gather instruction
/// ([`SceneSampler::sample_group_gather`]: it keeps the visible texels hot instead of streaming a
/// 12-byte cache entry per slot), else through the texel cache
/// ([`SceneSampler::sample_group_cached`]); the two give the same bits.
#[derive(Debug)]
pub struct SceneInput<'a> {
    /// The traversal's lookup.
    pub sampler: &'a SceneSampler,
    /// Its texel cache.
    pub cache: &'a mut TexelCache,
    /// Camera position.
    pub pos: Position,
    /// Common lighting offset, ln units.
    pub offset: f32,
}

impl GroupInput for SceneInput<'_> {
    #[inline(always)]
    fn group<V: Lanes>(&mut self, t: V::Token, o: usize) -> V {
        if V::HAS_GATHER {
            self.sampler
                .sample_group_gather(t, o, &self.pos, self.offset)
        } else {
            self.sampler
                .sample_group_cached(t, self.cache, o, &self.pos, self.offset)
        }
    }
}

/// The texel pair each slot's lerp last read: along-route texel index (relative to the slot's
/// texel row), first texel and difference to the next. See
/// [`SceneSampler::sample_group_cached`].
#[derive(Debug, Clone)]
pub struct TexelCache {
    along: Vec<i32>,
    first: Vec<f32>,
    slope: Vec<f32>,
}

impl TexelCache {
    /// An empty cache for `slots` slots (the first sample of every group fills it).
    pub fn new(slots: usize) -> Self {
        Self {
            along: vec![i32::MIN; slots],
            first: vec![0.0; slots],
            slope: vec![0.0; slots],
        }
    }

    /// Reloads those of the 8 slots from `o` whose along-route texel index `i0` changed.
    #[inline(never)]
    fn fill(&mut self, s: &SceneSampler, o: usize, i0: &[i32; 8]) {
        for (lane, &i) in i0.iter().enumerate() {
            let q = o + lane;
            let (Some(&row), Some(along), Some(first), Some(slope)) = (
                s.base.get(q),
                self.along.get_mut(q),
                self.first.get_mut(q),
                self.slope.get_mut(q),
            ) else {
                return;
            };
            if *along == i {
                continue;
            }
            let k = row as i64 + i as i64;
            let (a, b) = (s.texel(k), s.texel(k + 1));
            *along = i;
            *first = a;
            *slope = b - a;
        }
    }
}

#[inline]
fn load(v: &[f32], o: usize) -> f32x8 {
    let mut a = [0f32; 8];
    a.copy_from_slice(&v[o..o + 8]);
    f32x8::new(a)
}

#[inline]
fn load_i(v: &[u32], o: usize) -> [i32; 8] {
    let mut a = [0i32; 8];
    for (x, &y) in a.iter_mut().zip(&v[o..o + 8]) {
        *x = y as i32;
    }
    a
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

    #[test]
    fn cached_lookup_matches_the_direct_one_bit_for_bit() {
        let world = World::procedural(4, 30.0).unwrap();
        let geo = CameraGeometry::new(0.03);
        let s = SceneSampler::new(&world, &geo, 1.0);
        let mut cache = TexelCache::new(PIXELS);
        let mut direct = [0f32; 8];
        // Small steps forward (the cache is reused), a jump ahead, a jump back, a stop.
        let mut positions: Vec<f32> = (0..40).map(|k| 5.0 + k as f32 * 0.002).collect();
        positions.extend([9.0, 9.0005, 2.5, 2.5, 2.5011]);
        let mut reloaded = 0;
        #[cfg(target_arch = "x86_64")]
        let avx2 = crate::simd::Avx2::new();
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn gather_avx2(t: crate::simd::Avx2, s: &SceneSampler, o: usize, pos: f32) -> [f32; 8] {
            s.sample_group_gather::<super::super::lanes::Avx2F32x8>(t, o, &pos, 0.01)
                .to_array()
        }
        for pos in positions {
            let before = cache.along.clone();
            for o in (0..PIXELS).step_by(8) {
                s.sample_group(o, &pos, 0.01, &mut direct);
                let cached = s
                    .sample_group_cached::<f32x8>((), &mut cache, o, &pos, 0.01)
                    .to_array();
                assert_eq!(
                    direct.map(f32::to_bits),
                    cached.map(f32::to_bits),
                    "slot {o} at {pos}"
                );
                let gathered = s.sample_group_gather::<f32x8>((), o, &pos, 0.01).to_array();
                assert_eq!(direct.map(f32::to_bits), gathered.map(f32::to_bits));
                #[cfg(target_arch = "x86_64")]
                if let Some(t) = avx2 {
                    // SAFETY: the token proves AVX2.
                    let g = unsafe { gather_avx2(t, &s, o, pos) };
                    assert_eq!(direct.map(f32::to_bits), g.map(f32::to_bits), "avx2");
                }
            }
            reloaded += before
                .iter()
                .zip(&cache.along)
                .filter(|(a, b)| a != b)
                .count();
        }
        // The cache does its job: most lookups of a slowly moving camera are not reloads.
        assert!(reloaded < 45 * PIXELS / 4, "{reloaded} reloads");
    }
}

//! The corridor the camera drives through: four textured surfaces (two walls, floor, ceiling)
//! whose reflectance is a function of the along-route position `s` (metres from the route start)
//! and an across coordinate (height on a wall, lateral position on floor and ceiling).
//!
//! The default world is generated from a seed, sequentially along the route, so the same seed
//! always gives the same corridor and a longer world starts with the same first metres. Content
//! is unique per place at the scale of metres (doors, posters, notice boards, windows, lights,
//! paint sections, floor tape), which is what 5 m-tolerance place recognition needs. A grey-scale
//! or colour PNG can replace the wall content.
//!
//! Texture values are linear reflectance (1 = white paper under the corridor light); light
//! sources and windows are > 1. Each surface is stored as a mip pyramid (2×2 box filter), so a
//! pixel whose footprint covers many texels sees their average, as a real lens and pixel would.

use std::path::Path;

use super::SimError;
use super::rng::{Rng, hash3, unit_f64};

/// Corridor width between the walls, metres (the paper's lab corridor scale).
pub const CORRIDOR_WIDTH_M: f64 = 2.4;
/// Corridor height floor to ceiling, metres.
pub const CORRIDOR_HEIGHT_M: f64 = 2.7;
/// Texel size of mip level 0, metres.
pub const TEXEL_M: f64 = 0.02;
/// Mip levels (level l has texels of `TEXEL_M · 2^l`).
pub const MIP_LEVELS: usize = 7;
/// How far ahead the camera sees before distant corridor merges into one patch, metres; the
/// world texture extends this far beyond the route end.
pub const VIEW_DISTANCE_M: f64 = 30.0;

/// One of the corridor's four surfaces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Surface {
    /// Wall on the camera's left; across coordinate = height above the floor.
    LeftWall = 0,
    /// Wall on the camera's right; across coordinate = height above the floor.
    RightWall = 1,
    /// Floor; across coordinate = distance from the left wall.
    Floor = 2,
    /// Ceiling; across coordinate = distance from the left wall.
    Ceiling = 3,
}

impl Surface {
    /// All surfaces, in index order.
    pub const ALL: [Surface; 4] = [
        Surface::LeftWall,
        Surface::RightWall,
        Surface::Floor,
        Surface::Ceiling,
    ];

    /// Extent of the across coordinate, metres.
    pub const fn across_m(self) -> f64 {
        match self {
            Surface::LeftWall | Surface::RightWall => CORRIDOR_HEIGHT_M,
            Surface::Floor | Surface::Ceiling => CORRIDOR_WIDTH_M,
        }
    }
}

/// One mip level of one surface: reflectance texels, along-route major (`data[i_along · across +
/// i_across]`), so pixels of one image column on a wall read neighbouring memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    /// Texels along the route.
    pub along: usize,
    /// Texels across.
    pub across: usize,
    /// Texel size, metres.
    pub texel_m: f64,
    /// Reflectance values.
    pub data: Vec<f32>,
}

impl Texture {
    fn new(length_m: f64, across_m: f64, texel_m: f64, value: f32) -> Self {
        let along = (length_m / texel_m).ceil() as usize + 2;
        let across = (across_m / texel_m).ceil().max(1.0) as usize;
        Self {
            along,
            across,
            texel_m,
            data: vec![value; along * across],
        }
    }

    /// Reflectance at texel (`i`, `j`), clamped to the texture.
    pub fn at(&self, i: usize, j: usize) -> f32 {
        let i = i.min(self.along - 1);
        let j = j.min(self.across - 1);
        self.data[i * self.across + j]
    }

    /// The next mip level: 2×2 box average (edge texels repeat).
    fn downsample(&self) -> Self {
        let along = self.along.div_ceil(2).max(2);
        let across = self.across.div_ceil(2).max(1);
        let mut data = Vec::with_capacity(along * across);
        for i in 0..along {
            for j in 0..across {
                let (i0, j0) = (2 * i, 2 * j);
                let sum = self.at(i0, j0)
                    + self.at(i0 + 1, j0)
                    + self.at(i0, j0 + 1)
                    + self.at(i0 + 1, j0 + 1);
                data.push(0.25 * sum);
            }
        }
        Self {
            along,
            across,
            texel_m: self.texel_m * 2.0,
            data,
        }
    }

    /// Blends `value` into the rectangle [s0, s1) × [a0, a1) (metres), weighting edge texels by
    /// their covered fraction so thin lines do not alias.
    fn fill(&mut self, s0: f64, s1: f64, a0: f64, a1: f64, value: f32) {
        self.paint(s0, s1, a0, a1, |_, _| value);
    }

    /// Like [`Texture::fill`] with a value that depends on the texel centre (s, a) in metres.
    fn paint(&mut self, s0: f64, s1: f64, a0: f64, a1: f64, value: impl Fn(f64, f64) -> f32) {
        if s1 <= s0 || a1 <= a0 {
            return;
        }
        let t = self.texel_m;
        let i_lo = (s0 / t).floor().max(0.0) as usize;
        let i_hi = ((s1 / t).ceil().max(0.0) as usize).min(self.along);
        let j_lo = (a0 / t).floor().max(0.0) as usize;
        let j_hi = ((a1 / t).ceil().max(0.0) as usize).min(self.across);
        for i in i_lo..i_hi {
            let x0 = i as f64 * t;
            let cs = ((s1.min(x0 + t) - s0.max(x0)) / t).clamp(0.0, 1.0);
            for j in j_lo..j_hi {
                let y0 = j as f64 * t;
                let ca = ((a1.min(y0 + t) - a0.max(y0)) / t).clamp(0.0, 1.0);
                let cov = (cs * ca) as f32;
                if cov <= 0.0 {
                    continue;
                }
                let v = value(x0 + 0.5 * t, y0 + 0.5 * t);
                let cell = &mut self.data[i * self.across + j];
                *cell += cov * (v - *cell);
            }
        }
    }

    /// Multiplies every texel by `f(s, a)` (texel centre in metres).
    fn modulate(&mut self, f: impl Fn(f64, f64) -> f64) {
        let t = self.texel_m;
        for i in 0..self.along {
            for j in 0..self.across {
                let v = f((i as f64 + 0.5) * t, (j as f64 + 0.5) * t);
                self.data[i * self.across + j] *= v as f32;
            }
        }
    }
}

/// A grey-scale image that replaces the wall content (see [`World::from_image`]).
#[derive(Debug, Clone, PartialEq)]
pub struct WallImage {
    /// Columns.
    pub width: usize,
    /// Rows.
    pub height: usize,
    /// Linear luminance 0..1, row-major.
    pub luminance: Vec<f32>,
}

impl WallImage {
    /// Decodes a PNG (grey, grey+alpha, RGB or RGBA; 8 or 16 bits; palettes expanded) into
    /// linear luminance (sRGB decoded, Rec. 709 weights).
    pub fn load_png(path: &Path) -> Result<Self, SimError> {
        let bad = |reason: String| SimError::Image {
            path: path.display().to_string(),
            reason,
        };
        let file = std::fs::File::open(path).map_err(|e| bad(e.to_string()))?;
        let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
        decoder.set_transformations(png::Transformations::EXPAND);
        let mut reader = decoder.read_info().map_err(|e| bad(e.to_string()))?;
        let size = reader
            .output_buffer_size()
            .ok_or_else(|| bad("image too large".into()))?;
        let mut buf = vec![0u8; size];
        let info = reader
            .next_frame(&mut buf)
            .map_err(|e| bad(e.to_string()))?;
        let (w, h) = (info.width as usize, info.height as usize);
        if w < 2 || h < 2 {
            return Err(bad(format!("image is {w}×{h}; need at least 2×2")));
        }
        let channels = info.color_type.samples();
        let bytes_per_sample = match info.bit_depth {
            png::BitDepth::Sixteen => 2,
            png::BitDepth::Eight => 1,
            other => {
                return Err(bad(format!(
                    "unsupported bit depth {other:?} after expansion"
                )));
            }
        };
        let sample = |idx: usize| -> f32 {
            let o = idx * bytes_per_sample;
            match bytes_per_sample {
                2 => u16::from_be_bytes([buf[o], buf[o + 1]]) as f32 / 65535.0,
                _ => buf[o] as f32 / 255.0,
            }
        };
        let srgb = |v: f32| {
            if v <= 0.04045 {
                v / 12.92
            } else {
                ((v + 0.055) / 1.055).powf(2.4)
            }
        };
        let line = info.line_size;
        let mut luminance = Vec::with_capacity(w * h);
        for y in 0..h {
            for x in 0..w {
                let base = (y * line) / bytes_per_sample + x * channels;
                let lum = if channels >= 3 {
                    0.2126 * srgb(sample(base))
                        + 0.7152 * srgb(sample(base + 1))
                        + 0.0722 * srgb(sample(base + 2))
                } else {
                    srgb(sample(base))
                };
                luminance.push(lum);
            }
        }
        Ok(Self {
            width: w,
            height: h,
            luminance,
        })
    }

    /// Bilinear luminance at fractional pixel (`x`, `y`), `x` wrapping, `y` clamped.
    fn sample(&self, x: f64, y: f64) -> f32 {
        let w = self.width as f64;
        let x = x.rem_euclid(w);
        let y = y.clamp(0.0, self.height as f64 - 1.0);
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
        let xi = x0 as usize % self.width;
        let xj = (xi + 1) % self.width;
        let yi = y0 as usize;
        let yj = (yi + 1).min(self.height - 1);
        let p = |xx: usize, yy: usize| self.luminance[yy * self.width + xx];
        let top = p(xi, yi) + fx * (p(xj, yi) - p(xi, yi));
        let bot = p(xi, yj) + fx * (p(xj, yj) - p(xi, yj));
        top + fy * (bot - top)
    }
}

/// The corridor: reflectance pyramids of its four surfaces.
#[derive(Debug, Clone, PartialEq)]
pub struct World {
    /// Route length the world was made for, metres (textures extend [`VIEW_DISTANCE_M`] further).
    pub length_m: f64,
    /// `surfaces[surface][level]`.
    pub surfaces: [Vec<Texture>; 4],
}

/// Streams of the world seed, one per kind of content.
mod stream {
    pub const LEFT: u64 = 1;
    pub const RIGHT: u64 = 2;
    pub const FLOOR: u64 = 3;
    pub const CEILING: u64 = 4;
    pub const MOTTLE: u64 = 5;
    pub const GRAIN: u64 = 200;
}

/// Relative amplitude of the fine grain of wall paint/plaster (3 cm cells). Surfaces are not
/// smooth: grain at the centimetre scale is what most DVS events of a moving camera come from
/// (near surfaces sweep past at tens of pixels per second), and what a slow photoreceptor
/// filters away first in dim light.
pub const WALL_GRAIN: f64 = 0.45;
/// Relative amplitude of the floor's grain (terrazzo/carpet speckle, 2.5 cm cells).
pub const FLOOR_GRAIN: f64 = 0.6;
/// Relative amplitude of the ceiling tiles' perforation texture (2 cm cells).
pub const CEILING_GRAIN: f64 = 0.4;

impl World {
    /// A procedural corridor of `length_m` metres from `seed`.
    pub fn procedural(seed: u64, length_m: f64) -> Result<Self, SimError> {
        let total = checked_length(length_m)?;
        let left = wall(seed, stream::LEFT, total);
        let right = wall(seed, stream::RIGHT, total);
        let floor = floor(seed, total);
        let ceiling = ceiling(seed, total);
        Ok(Self::from_base(length_m, [left, right, floor, ceiling]))
    }

    /// A corridor whose walls show `image` (scaled so its height spans the wall, repeated along
    /// the route; the right wall shows it shifted by half its length), with the procedural floor
    /// and ceiling of `seed`.
    pub fn from_image(image: &WallImage, seed: u64, length_m: f64) -> Result<Self, SimError> {
        let total = checked_length(length_m)?;
        let mut walls = [
            Texture::new(total, CORRIDOR_HEIGHT_M, TEXEL_M, 0.0),
            Texture::new(total, CORRIDOR_HEIGHT_M, TEXEL_M, 0.0),
        ];
        let px_per_m = image.height as f64 / CORRIDOR_HEIGHT_M;
        for (k, tex) in walls.iter_mut().enumerate() {
            let shift = k as f64 * 0.5 * image.width as f64;
            let (across, t) = (tex.across, tex.texel_m);
            for i in 0..tex.along {
                let x = (i as f64 + 0.5) * t * px_per_m + shift;
                for j in 0..across {
                    // Row 0 of the image is the top of the wall.
                    let y = (CORRIDOR_HEIGHT_M - (j as f64 + 0.5) * t) * px_per_m;
                    tex.data[i * across + j] = image.sample(x, y).max(0.005);
                }
            }
        }
        let [left, right] = walls;
        Ok(Self::from_base(
            length_m,
            [left, right, floor(seed, total), ceiling(seed, total)],
        ))
    }

    fn from_base(length_m: f64, base: [Texture; 4]) -> Self {
        let surfaces = base.map(|t| {
            let mut levels = vec![t];
            while levels.len() < MIP_LEVELS {
                let next = levels[levels.len() - 1].downsample();
                levels.push(next);
            }
            levels
        });
        Self { length_m, surfaces }
    }

    /// Reflectance of `surface` at along-route `s_m`, across `a_m`, mip `level` (nearest texel).
    pub fn reflectance(&self, surface: Surface, level: usize, s_m: f64, a_m: f64) -> f32 {
        let levels = &self.surfaces[surface as usize];
        let tex = &levels[level.min(levels.len() - 1)];
        let i = (s_m / tex.texel_m).max(0.0) as usize;
        let j = (a_m / tex.texel_m).max(0.0) as usize;
        tex.at(i, j)
    }

    /// Smallest and largest reflectance anywhere in the world (level 0).
    pub fn reflectance_range(&self) -> (f32, f32) {
        let mut lo = f32::INFINITY;
        let mut hi = 0.0f32;
        for levels in &self.surfaces {
            for &v in &levels[0].data {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        (lo, hi)
    }
}

fn checked_length(length_m: f64) -> Result<f64, SimError> {
    if !(1.0..=10_000.0).contains(&length_m) {
        return Err(SimError::Config(format!(
            "route length {length_m} m is outside 1..=10000 m"
        )));
    }
    Ok(length_m + VIEW_DISTANCE_M + 1.0)
}

/// Smooth value noise in [-1, 1] with lattice spacing `cell_m`: bilinear between hashed lattice
/// values (cheap, seeded, and identical for any world length).
fn value_noise(seed: u64, stream: u64, s: f64, a: f64, cell_m: f64) -> f64 {
    let (x, y) = (s / cell_m, a / cell_m);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (fx, fy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let v = |i: f64, j: f64| {
        let key = ((i as i64 as u64) << 20) ^ (j as i64 as u64);
        2.0 * unit_f64(hash3(seed, stream, key)) - 1.0
    };
    let top = v(x0, y0) + fx * (v(x0 + 1.0, y0) - v(x0, y0));
    let bot = v(x0, y0 + 1.0) + fx * (v(x0 + 1.0, y0 + 1.0) - v(x0, y0 + 1.0));
    top + fy * (bot - top)
}

/// Lines of "text": dark bars of random length inside a box, for posters, signs and notices.
fn text_block(tex: &mut Texture, rng: &mut Rng, s0: f64, s1: f64, a0: f64, a1: f64, ink: f32) {
    let line_h = rng.range(0.012, 0.035);
    let gap = line_h * rng.range(0.6, 1.2);
    let mut a = a1 - gap;
    while a - line_h > a0 {
        let mut s = s0 + rng.range(0.0, 0.04);
        while s < s1 {
            let word = rng.range(0.02, 0.12).min(s1 - s);
            tex.fill(s, s + word, a - line_h, a, ink);
            s += word + rng.range(0.01, 0.03);
        }
        a -= line_h + gap;
    }
}

fn wall(seed: u64, which: u64, total: f64) -> Texture {
    let mut rng = Rng::for_stream(seed, which);
    let mut tex = Texture::new(total, CORRIDOR_HEIGHT_M, TEXEL_M, 0.6);
    // Paint sections of distinct tone, each with its own skirting board and cable tray.
    let mut s = 0.0;
    while s < total {
        let len = rng.range(6.0, 15.0);
        let paint = rng.range(0.4, 0.8) as f32;
        tex.fill(s, s + len, 0.0, CORRIDOR_HEIGHT_M, paint);
        tex.fill(s, s + len, 0.0, 0.1, rng.range(0.06, 0.2) as f32);
        if rng.chance(0.5) {
            let h = rng.range(2.35, 2.5);
            tex.fill(s, s + len, h, h + 0.1, rng.range(0.15, 0.35) as f32);
        }
        if rng.chance(0.3) {
            // A dado rail.
            tex.fill(s, s + len, 0.95, 1.0, rng.range(0.1, 0.3) as f32);
        }
        s += len;
    }
    tex.modulate(|s, a| {
        (1.0 + 0.08 * value_noise(seed, stream::MOTTLE + which * 16, s, a, 0.6))
            * (1.0 + WALL_GRAIN * value_noise(seed, stream::GRAIN + which, s, a, 0.03))
    });
    // Features along the wall, in route order (own stream: the section pass draws a
    // length-dependent number of values).
    let mut rng = Rng::for_stream(seed, which + 100);
    let mut s = rng.range(0.3, 2.0);
    while s < total {
        let kind = rng.unit();
        let width = if kind < 0.35 {
            door(&mut tex, &mut rng, s)
        } else if kind < 0.65 {
            poster(&mut tex, &mut rng, s)
        } else if kind < 0.75 {
            notice_board(&mut tex, &mut rng, s)
        } else if kind < 0.83 {
            window(&mut tex, &mut rng, s)
        } else if kind < 0.9 {
            extinguisher(&mut tex, &mut rng, s)
        } else {
            rng.range(0.5, 2.0)
        };
        s += width + rng.range(0.3, 2.5);
    }
    tex
}

fn door(tex: &mut Texture, rng: &mut Rng, s: f64) -> f64 {
    let w = rng.range(0.85, 1.0);
    let h = 2.05;
    let frame = 0.06;
    tex.fill(
        s - frame,
        s + w + frame,
        0.0,
        h + frame,
        rng.range(0.05, 0.2) as f32,
    );
    let panel = rng.range(0.1, 0.6) as f32;
    tex.fill(s, s + w, 0.0, h, panel);
    if rng.chance(0.4) {
        let glass = if rng.chance(0.5) { 1.5 } else { 0.04 };
        let gs = s + rng.range(0.15, 0.35);
        tex.fill(gs, gs + 0.15, 1.2, 1.8, glass);
    }
    if rng.chance(0.3) {
        tex.fill(s, s + w, 0.0, 0.25, rng.range(0.3, 0.7) as f32);
    }
    tex.fill(s + w - 0.16, s + w - 0.04, 0.98, 1.02, 0.04);
    // Room sign beside the door, sometimes an exit sign above it.
    let ss = s + w + 0.12;
    tex.fill(ss, ss + 0.22, 1.45, 1.57, 0.9);
    text_block(tex, rng, ss + 0.01, ss + 0.21, 1.46, 1.56, 0.05);
    if rng.chance(0.15) {
        tex.fill(s + 0.2, s + 0.6, h + 0.12, h + 0.3, 3.0);
    }
    w + 0.4
}

fn poster(tex: &mut Texture, rng: &mut Rng, s: f64) -> f64 {
    let w = rng.range(0.42, 1.2);
    let h = (w * rng.range(0.7, 1.4)).min(1.0);
    let a0 = rng.range(1.0, 1.5);
    let bg = rng.range(0.2, 0.95) as f32;
    tex.fill(s - 0.02, s + w + 0.02, a0 - 0.02, a0 + h + 0.02, 0.1);
    tex.fill(s, s + w, a0, a0 + h, bg);
    for _ in 0..rng.below(5) + 2 {
        let bw = rng.range(0.05, 0.6 * w);
        let bh = rng.range(0.05, 0.5 * h);
        let bs = s + rng.range(0.0, w - bw);
        let ba = a0 + rng.range(0.0, h - bh);
        tex.fill(bs, bs + bw, ba, ba + bh, rng.range(0.03, 1.0) as f32);
    }
    let ink = if bg > 0.5 { 0.05 } else { 0.9 };
    text_block(
        tex,
        rng,
        s + 0.03,
        s + w - 0.03,
        a0 + 0.03,
        a0 + 0.35 * h,
        ink,
    );
    w
}

fn notice_board(tex: &mut Texture, rng: &mut Rng, s: f64) -> f64 {
    let w = rng.range(1.2, 2.0);
    let (a0, a1) = (1.0, 1.9);
    tex.fill(s - 0.03, s + w + 0.03, a0 - 0.03, a1 + 0.03, 0.12);
    tex.fill(s, s + w, a0, a1, rng.range(0.25, 0.45) as f32);
    for _ in 0..rng.below(12) + 6 {
        let pw = rng.range(0.15, 0.3);
        let ph = rng.range(0.2, 0.32);
        let ps = s + rng.range(0.0, w - pw);
        let pa = a0 + rng.range(0.0, a1 - a0 - ph);
        tex.fill(ps, ps + pw, pa, pa + ph, rng.range(0.7, 0.95) as f32);
        text_block(
            tex,
            rng,
            ps + 0.01,
            ps + pw - 0.01,
            pa + 0.01,
            pa + ph - 0.02,
            0.06,
        );
    }
    w
}

fn window(tex: &mut Texture, rng: &mut Rng, s: f64) -> f64 {
    let w = rng.range(1.2, 2.4);
    let (a0, a1) = (0.9, 2.1);
    tex.fill(s - 0.05, s + w + 0.05, a0 - 0.05, a1 + 0.05, 0.15);
    let glass = rng.range(1.5, 4.0) as f32;
    tex.paint(s, s + w, a0, a1, |ss, aa| {
        glass * (1.0 + 0.3 * value_noise(0xD00D, 7, ss, aa, 0.25)) as f32
    });
    let panes = rng.below(3) + 2;
    for p in 1..panes {
        let ms = s + w * p as f64 / panes as f64;
        tex.fill(ms - 0.03, ms + 0.03, a0, a1, 0.15);
    }
    tex.fill(s, s + w, 1.48, 1.52, 0.15);
    w
}

fn extinguisher(tex: &mut Texture, rng: &mut Rng, s: f64) -> f64 {
    tex.fill(s, s + 0.16, 0.55, 1.05, rng.range(0.08, 0.2) as f32);
    tex.fill(s + 0.04, s + 0.12, 1.05, 1.12, 0.05);
    tex.fill(s - 0.05, s + 0.21, 1.35, 1.6, 0.9);
    tex.fill(s + 0.03, s + 0.13, 1.4, 1.55, 0.1);
    0.3
}

fn floor(seed: u64, total: f64) -> Texture {
    let mut rng = Rng::for_stream(seed, stream::FLOOR);
    let mut tex = Texture::new(total, CORRIDOR_WIDTH_M, TEXEL_M, 0.3);
    let mut s = 0.0;
    while s < total {
        let len = rng.range(10.0, 25.0);
        let base = rng.range(0.15, 0.4) as f32;
        tex.fill(s, s + len, 0.0, CORRIDOR_WIDTH_M, base);
        // Tile grout every 0.6 m (anti-aliased 8 mm lines).
        let grout = base * 0.55;
        let mut g = s + 0.6 - s.rem_euclid(0.6);
        while g < s + len {
            tex.fill(g, g + 0.008, 0.0, CORRIDOR_WIDTH_M, grout);
            g += 0.6;
        }
        let mut a = 0.0;
        while a < CORRIDOR_WIDTH_M {
            tex.fill(s, s + len, a, a + 0.008, grout);
            a += 0.6;
        }
        if rng.chance(0.35) {
            // Safety tape along both edges.
            let tape = rng.range(0.5, 0.8) as f32;
            tex.fill(s, s + len, 0.1, 0.15, tape);
            tex.fill(
                s,
                s + len,
                CORRIDOR_WIDTH_M - 0.15,
                CORRIDOR_WIDTH_M - 0.1,
                tape,
            );
        }
        s += len;
    }
    tex.modulate(|s, a| {
        (1.0 + 0.15 * value_noise(seed, stream::MOTTLE + 64, s, a, 0.4))
            * (1.0 + FLOOR_GRAIN * value_noise(seed, stream::GRAIN + 8, s, a, 0.025))
    });
    let mut rng = Rng::for_stream(seed, stream::FLOOR + 100);
    let mut s = rng.range(0.5, 3.0);
    while s < total {
        let w = rng.range(0.1, 0.8);
        let across = rng.range(0.0, CORRIDOR_WIDTH_M - 0.2);
        let depth = rng.range(0.05, 0.6);
        let v = if rng.chance(0.7) {
            rng.range(0.05, 0.15)
        } else {
            rng.range(0.5, 0.8)
        };
        tex.fill(s, s + w, across, across + depth, v as f32);
        if rng.chance(0.15) {
            // A tape line across the corridor.
            tex.fill(
                s,
                s + 0.05,
                0.0,
                CORRIDOR_WIDTH_M,
                rng.range(0.6, 0.8) as f32,
            );
        }
        s += rng.range(0.8, 4.0);
    }
    tex
}

fn ceiling(seed: u64, total: f64) -> Texture {
    let mut rng = Rng::for_stream(seed, stream::CEILING);
    let mut tex = Texture::new(total, CORRIDOR_WIDTH_M, TEXEL_M, 0.75);
    let mut g = 0.0;
    while g < total {
        tex.fill(g, g + 0.024, 0.0, CORRIDOR_WIDTH_M, 0.5);
        g += 0.6;
    }
    let mut a = 0.0;
    while a < CORRIDOR_WIDTH_M {
        tex.fill(0.0, total, a, a + 0.024, 0.5);
        a += 0.6;
    }
    tex.modulate(|s, a| {
        (1.0 + 0.05 * value_noise(seed, stream::MOTTLE + 80, s, a, 0.5))
            * (1.0 + CEILING_GRAIN * value_noise(seed, stream::GRAIN + 9, s, a, 0.02))
    });
    let mut s = rng.range(0.5, 2.5);
    while s < total {
        let on = rng.chance(0.9);
        let level = if on { rng.range(6.0, 12.0) } else { 0.6 } as f32;
        let centre = CORRIDOR_WIDTH_M / 2.0 + rng.range(-0.3, 0.3);
        let (len, width) = if rng.chance(0.6) {
            (0.6, 1.2)
        } else {
            (1.2, 0.3)
        };
        tex.fill(
            s - 0.03,
            s + len + 0.03,
            centre - width / 2.0 - 0.03,
            centre + width / 2.0 + 0.03,
            0.3,
        );
        tex.fill(
            s,
            s + len,
            centre - width / 2.0,
            centre + width / 2.0,
            level,
        );
        if rng.chance(0.4) {
            // A vent or smoke detector between lights.
            let vs = s + len + rng.range(0.4, 1.0);
            let va = rng.range(0.2, CORRIDOR_WIDTH_M - 0.5);
            tex.fill(vs, vs + 0.3, va, va + 0.3, 0.25);
            let mut slat = vs + 0.03;
            while slat < vs + 0.28 {
                tex.fill(slat, slat + 0.02, va + 0.03, va + 0.27, 0.08);
                slat += 0.05;
            }
        }
        s += len + rng.range(1.8, 3.6);
    }
    tex
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_world_and_prefix_is_length_independent() {
        let a = World::procedural(5, 20.0).unwrap();
        let b = World::procedural(5, 20.0).unwrap();
        assert_eq!(a, b);
        let c = World::procedural(5, 40.0).unwrap();
        for surf in Surface::ALL {
            for s in [0.5, 3.3, 10.1, 19.7] {
                for a_m in [0.2, 1.1, 1.5] {
                    assert_eq!(
                        a.reflectance(surf, 0, s, a_m),
                        c.reflectance(surf, 0, s, a_m),
                        "{surf:?} {s} {a_m}"
                    );
                }
            }
        }
        let d = World::procedural(6, 20.0).unwrap();
        assert_ne!(a.surfaces[0][0].data, d.surfaces[0][0].data);
    }

    #[test]
    fn places_differ_at_metre_scale() {
        // Wall profiles averaged over 1 m blocks differ between places 5 m apart.
        let w = World::procedural(1, 60.0).unwrap();
        let profile = |s0: f64| -> Vec<f32> {
            let mut v = Vec::new();
            for k in 0..10 {
                for a in [0.5, 1.2, 1.7, 2.2] {
                    v.push(w.reflectance(Surface::LeftWall, 4, s0 + k as f64 * 0.5, a));
                }
            }
            v
        };
        let sad = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>();
        let p10 = profile(10.0);
        assert_eq!(sad(&p10, &profile(10.0)), 0.0);
        for other in [15.0, 25.0, 40.0] {
            assert!(sad(&p10, &profile(other)) > 0.5, "place {other}");
        }
    }

    #[test]
    fn mip_levels_average() {
        let w = World::procedural(2, 10.0).unwrap();
        let l0 = &w.surfaces[2][0];
        let l1 = &w.surfaces[2][1];
        let mean =
            |t: &Texture| t.data.iter().map(|&v| v as f64).sum::<f64>() / t.data.len() as f64;
        assert!((mean(l0) - mean(l1)).abs() / mean(l0) < 0.02);
        assert_eq!(w.surfaces[2].len(), MIP_LEVELS);
        assert!((l1.texel_m - 2.0 * TEXEL_M).abs() < 1e-12);
        let (lo, hi) = w.reflectance_range();
        assert!(lo > 0.0 && hi > 5.0, "{lo} {hi}");
    }

    #[test]
    fn bad_lengths_are_refused() {
        assert!(World::procedural(1, 0.0).is_err());
        assert!(World::procedural(1, f64::NAN).is_err());
    }
}

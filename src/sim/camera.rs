//! Where each pixel looks: a forward-facing pinhole camera that moves along the corridor axis
//! without rotating. A pixel's ray always meets the same surface at the same offset ahead of the
//! camera, so its view is fixed per traversal: surface, along-route offset `k` (metres ahead),
//! across coordinate `a`, and the mip level matching the pixel's footprint. As the camera moves
//! to `s`, the pixel sees `texture[surface](s + k, a)` — real expansion flow from a lookup.

use super::world::{
    CORRIDOR_HEIGHT_M, CORRIDOR_WIDTH_M, MIP_LEVELS, Surface, TEXEL_M, VIEW_DISTANCE_M,
};
use crate::events::{HEIGHT, PIXELS, WIDTH};

/// Focal length in pixels: a 4.5 mm lens on the DAVIS346's 18.5 µm pixels (≈ 71° × 56° FOV).
pub const FOCAL_PX: f64 = 243.0;
/// Camera height above the floor, metres (front of a small mobile robot).
pub const CAMERA_HEIGHT_M: f64 = 0.45;
/// Largest lateral offset from the corridor centre a traversal may use, metres (keeps the
/// camera well inside the walls).
pub const MAX_LATERAL_OFFSET_M: f64 = 0.8;

/// What one pixel sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PixelView {
    /// Surface hit by the pixel's ray.
    pub surface: Surface,
    /// Along-route distance ahead of the camera, metres (≤ [`VIEW_DISTANCE_M`]).
    pub ahead_m: f64,
    /// Across coordinate on the surface, metres (see [`Surface`]).
    pub across_m: f64,
    /// Mip level whose texel matches the pixel footprint.
    pub level: u8,
}

/// Per-pixel views of the whole array, row-major like [`crate::events::Event::pixel_index`].
#[derive(Debug, Clone, PartialEq)]
pub struct CameraGeometry {
    /// Lateral offset of the camera from the corridor centre, metres (positive = right).
    pub lateral_offset_m: f64,
    /// One view per pixel.
    pub views: Vec<PixelView>,
}

/// The ray hit of the ray through fractional pixel (`px`, `py`): surface, distance ahead and
/// across coordinate, unclamped.
fn hit(px: f64, py: f64, camera_across: f64) -> (Surface, f64, f64) {
    let dx = (px - WIDTH as f64 / 2.0) / FOCAL_PX;
    let dy = (py - HEIGHT as f64 / 2.0) / FOCAL_PX; // image y points down
    let mut best = (Surface::Floor, f64::INFINITY, camera_across);
    let mut consider = |surface: Surface, t: f64| {
        if t > 0.0 && t < best.1 {
            let across = match surface {
                Surface::LeftWall | Surface::RightWall => CAMERA_HEIGHT_M - t * dy,
                Surface::Floor | Surface::Ceiling => camera_across + t * dx,
            };
            best = (surface, t, across);
        }
    };
    if dx > 0.0 {
        consider(Surface::RightWall, (CORRIDOR_WIDTH_M - camera_across) / dx);
    }
    if dx < 0.0 {
        consider(Surface::LeftWall, camera_across / -dx);
    }
    if dy > 0.0 {
        consider(Surface::Floor, CAMERA_HEIGHT_M / dy);
    }
    if dy < 0.0 {
        consider(
            Surface::Ceiling,
            (CORRIDOR_HEIGHT_M - CAMERA_HEIGHT_M) / -dy,
        );
    }
    best
}

impl CameraGeometry {
    /// The views of all pixels for a camera `lateral_offset_m` right of the corridor centre
    /// (clamped to ±[`MAX_LATERAL_OFFSET_M`]).
    pub fn new(lateral_offset_m: f64) -> Self {
        let off = lateral_offset_m.clamp(-MAX_LATERAL_OFFSET_M, MAX_LATERAL_OFFSET_M);
        let c = CORRIDOR_WIDTH_M / 2.0 + off;
        let mut views = Vec::with_capacity(PIXELS);
        for y in 0..HEIGHT as usize {
            for x in 0..WIDTH as usize {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let (surface, t, across) = hit(px, py, c);
                let level = if t > VIEW_DISTANCE_M {
                    MIP_LEVELS as u8 - 1
                } else {
                    // Footprint: how far the hit moves between the pixel's edges.
                    let mut fp: f64 = 0.0;
                    for (ax, ay, bx, by) in
                        [(px - 0.5, py, px + 0.5, py), (px, py - 0.5, px, py + 0.5)]
                    {
                        let a = hit(ax, ay, c);
                        let b = hit(bx, by, c);
                        if a.0 == surface && b.0 == surface {
                            fp = fp.max((a.1 - b.1).abs()).max((a.2 - b.2).abs());
                        }
                    }
                    let ratio = (fp / TEXEL_M).max(1.0);
                    (ratio.log2().round() as u8).min(MIP_LEVELS as u8 - 1)
                };
                let ahead = t.min(VIEW_DISTANCE_M);
                let across = if t > VIEW_DISTANCE_M {
                    // Where the ray would be at the view distance, on the same surface.
                    let f = VIEW_DISTANCE_M / t;
                    match surface {
                        Surface::LeftWall | Surface::RightWall => {
                            CAMERA_HEIGHT_M + (across - CAMERA_HEIGHT_M) * f
                        }
                        _ => c + (across - c) * f,
                    }
                } else {
                    across
                };
                views.push(PixelView {
                    surface,
                    ahead_m: ahead,
                    across_m: across.clamp(0.0, surface.across_m() - 1e-6),
                    level,
                });
            }
        }
        Self {
            lateral_offset_m: off,
            views,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn view(g: &CameraGeometry, x: usize, y: usize) -> PixelView {
        g.views[y * WIDTH as usize + x]
    }

    #[test]
    fn pixels_see_the_expected_surfaces() {
        let g = CameraGeometry::new(0.0);
        assert_eq!(g.views.len(), PIXELS);
        assert_eq!(view(&g, 0, 130).surface, Surface::LeftWall);
        assert_eq!(view(&g, 345, 130).surface, Surface::RightWall);
        assert_eq!(view(&g, 173, 259).surface, Surface::Floor);
        assert_eq!(view(&g, 173, 0).surface, Surface::Ceiling);
        // Edge pixel of the right wall: 1.2 m away at 170.5 px from centre → 1.71 m ahead.
        let v = view(&g, 345, 130);
        assert!((v.ahead_m - 1.2 * FOCAL_PX / 172.5).abs() < 1e-9);
        // Near pixels use fine mips, central (distant) ones coarse.
        assert!(v.level <= 1, "{}", v.level);
        assert_eq!(view(&g, 172, 129).level as usize, MIP_LEVELS - 1);
        assert!(g.views.iter().all(|v| v.ahead_m <= VIEW_DISTANCE_M));
    }

    #[test]
    fn lateral_offset_moves_the_walls() {
        let centre = CameraGeometry::new(0.0);
        let right = CameraGeometry::new(0.2);
        // Closer to the right wall: the same pixel sees it nearer.
        assert!(view(&right, 345, 130).ahead_m < view(&centre, 345, 130).ahead_m);
        assert!(view(&right, 0, 130).ahead_m > view(&centre, 0, 130).ahead_m);
        assert_eq!(
            CameraGeometry::new(5.0).lateral_offset_m,
            MAX_LATERAL_OFFSET_M
        );
    }
}

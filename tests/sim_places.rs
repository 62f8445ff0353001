//! Places are recognisable across traversals (issue #4, item 3): 66 ms event frames of a query
//! traversal, patch-normalised and compared by SAD, match the reference frame of the same place.

use std::sync::Arc;

use fastslow::davis346::bias::BiasSet;
use fastslow::events::{HEIGHT, WIDTH};
use fastslow::sim::traversal::SpeedProfile;
use fastslow::sim::{Brightness, SimConfig, Simulator};

const PATCH: usize = 8;
const FRAME_US: u64 = 66_000;

/// Event-count frame of [t0, t0 + 66 ms) as the paper's pipeline describes it: counts
/// downsampled 4× by area (86 × 65), then each full 8 × 8 tile normalised to zero mean and unit
/// variance.
fn frame(sim: &mut Simulator, t0_us: u64) -> Vec<f32> {
    let mut ev = Vec::new();
    sim.run_until(t0_us, &mut ev);
    ev.clear();
    sim.run_until(t0_us + FRAME_US, &mut ev);
    let (w, h) = (WIDTH as usize / 4, HEIGHT as usize / 4);
    let mut img = vec![0f32; w * h];
    for e in &ev {
        let (x, y) = (e.x as usize / 4, e.y as usize / 4);
        if x < w && y < h {
            img[y * w + x] += 1.0;
        }
    }
    let (tw, th) = (w / PATCH, h / PATCH);
    let mut out = Vec::with_capacity(tw * th * PATCH * PATCH);
    for ty in 0..th {
        for tx in 0..tw {
            let vals: Vec<f32> = (0..PATCH * PATCH)
                .map(|k| img[(ty * PATCH + k / PATCH) * w + tx * PATCH + k % PATCH])
                .collect();
            let mean = vals.iter().sum::<f32>() / vals.len() as f32;
            let var = vals.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / vals.len() as f32;
            let sd = if var > 0.0 { var.sqrt() } else { 0.1 };
            out.extend(vals.iter().map(|v| (v - mean) / sd));
        }
    }
    out
}

fn sad(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

#[test]
fn query_frames_match_the_reference_frame_of_the_same_place() {
    let base = SimConfig {
        speed_profile: SpeedProfile::Constant,
        brightness: Brightness::High,
        biases: BiasSet::jaer_defaults(),
        route_length_m: 70.0,
        ..SimConfig::default()
    };
    let world = Simulator::build_world(&base).unwrap();
    let places = [8.0, 20.0, 32.0, 44.0, 56.0];
    let frames = |noise_seed: u64, brightness: Brightness, lat: Option<f64>| -> Vec<Vec<f32>> {
        places
            .iter()
            .map(|&place| {
                let cfg = SimConfig {
                    noise_seed,
                    brightness,
                    // Arrive at `place` 200 ms in, so the sensor has settled.
                    start_m: place - 0.2,
                    lateral_offset_m: lat,
                    ..base.clone()
                };
                let mut sim = Simulator::with_world(cfg, Arc::clone(&world)).unwrap();
                frame(&mut sim, 200_000)
            })
            .collect()
    };
    let reference = frames(1, Brightness::High, None);
    // A different traversal: its own lateral offset, flicker and noise, and less light.
    let query = frames(2, Brightness::Medium, None);
    for (qi, q) in query.iter().enumerate() {
        let dists: Vec<f32> = reference.iter().map(|r| sad(q, r)).collect();
        let best = (0..dists.len())
            .min_by(|&a, &b| dists[a].total_cmp(&dists[b]))
            .unwrap();
        assert_eq!(
            best, qi,
            "place {} matched {}: {dists:?}",
            places[qi], places[best]
        );
        // With a margin: the right place is clearly closer than any other.
        let second = (0..dists.len())
            .filter(|&k| k != qi)
            .map(|k| dists[k])
            .fold(f32::INFINITY, f32::min);
        assert!(dists[qi] < 0.95 * second, "place {}: {dists:?}", places[qi]);
    }
}

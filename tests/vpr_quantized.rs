//! The u8-quantised matcher must keep Recall@1 within 0.005 of the f32 matcher. Synthetic
//! traversal: place signatures drift along the route (neighbouring places look alike), the
//! reference and query traversals see them with independent noise; descriptors have the seed
//! layout (z-scores in tiles, raw 0..105 grey in the 470 border positions).

use fastslow::vpr::database::{Database, Quantizer};
use fastslow::vpr::matcher::{DistanceMatrix, Matcher};
use fastslow::vpr::metrics::{GroundTruth, recall_at_n};
use fastslow::vpr::{SEED_DESCRIPTOR_LEN, SMALL_WIDTH};

struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
    }
}

fn is_border(k: usize) -> bool {
    k / SMALL_WIDTH >= 64 || k % SMALL_WIDTH >= 80
}

fn observe(signal: &[f64], rng: &mut Rng, noise: f64) -> Vec<f32> {
    signal
        .iter()
        .enumerate()
        .map(|(k, s)| {
            let v = s + noise * rng.normal();
            if is_border(k) {
                (20.0 + 8.0 * v).round().clamp(0.0, 105.0) as f32
            } else {
                v as f32
            }
        })
        .collect()
}

#[test]
fn quantized_recall_at_1_within_0_005_of_f32() {
    let (places, dim) = (300usize, SEED_DESCRIPTOR_LEN);
    let mut rng = Rng(0x5eed);
    let mut signal: Vec<f64> = (0..dim).map(|_| rng.normal()).collect();
    let (mut refs, mut queries) = (Vec::new(), Vec::new());
    for _ in 0..places {
        // AR(1) drift: consecutive places share most of their signature.
        for s in &mut signal {
            *s = 0.97 * *s + (1.0f64 - 0.97 * 0.97).sqrt() * rng.normal();
        }
        refs.push(observe(&signal, &mut rng, 1.6));
        queries.push(observe(&signal, &mut rng, 1.6));
    }
    let mut db = Database::new(dim);
    for r in &refs {
        db.push(r).unwrap();
    }
    let qdb = db.quantize(Quantizer::default());
    let positions: Vec<[f64; 2]> = (0..places).map(|i| [i as f64, 0.0]).collect();
    let gt = GroundTruth {
        references_m: &positions,
        queries_m: &positions,
        tolerance_m: 1.5,
    };
    let qs: Vec<&[f32]> = queries.iter().map(|q| &q[..]).collect();
    let mut m = Matcher::new();
    let mut d32 = vec![0.0; places * places];
    let mut d8 = vec![0.0; places * places];
    m.distances_batch(&db, &qs, &mut d32).unwrap();
    m.distances_batch_quantized(&qdb, &qs, &mut d8).unwrap();
    let r1 = |d: &[f32]| {
        recall_at_n(
            &DistanceMatrix::from_query_major(places, places, d).unwrap(),
            &gt,
            &[1],
        )
        .unwrap()[0]
    };
    let (r32, r8) = (r1(&d32), r1(&d8));
    eprintln!("Recall@1 f32 = {r32:.4}, u8 = {r8:.4}");
    assert!(
        (0.3..0.97).contains(&r32),
        "the synthetic task must be neither trivial nor hopeless: {r32}"
    );
    assert!((r32 - r8).abs() <= 0.005, "f32 {r32} vs u8 {r8}");
}

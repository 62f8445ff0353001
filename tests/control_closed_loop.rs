//! The controllers in closed loop with the bias-aware simulator (`crate::sim`).
//!
//! Kept to a few simulated seconds each: the simulator integrates all 89,960 pixels every 1 ms.

use fastslow::control::{ClosedLoop, ControllerKind, LoopRecord};
use fastslow::davis346::bias::{BiasAddress, BiasSet};
use fastslow::sim::{Brightness, SimConfig, Simulator};

const SLOW: [BiasAddress; 4] = [
    BiasAddress::PrBp,
    BiasAddress::PrSFBp,
    BiasAddress::OnBn,
    BiasAddress::OffBn,
];

fn run(kind: ControllerKind, brightness: Brightness, seconds: f64) -> Vec<LoopRecord> {
    let device = BiasSet::jaer_defaults();
    let sim = Simulator::new(SimConfig {
        brightness,
        biases: device,
        route_length_m: 20.0,
        ..SimConfig::default()
    })
    .unwrap();
    let mut cl = ClosedLoop::new(sim, kind.build(None).unwrap(), device);
    let mut recs = Vec::new();
    cl.run_for((seconds * 1e6) as u64, |r| recs.push(*r));
    assert_eq!(cl.summary().rejected_writes, 0);
    recs
}

fn in_band(r: &LoopRecord) -> bool {
    (5e5..=2.5e6).contains(&r.rate_hz)
}

#[test]
fn fast_slow_reaches_and_holds_the_band_in_low_brightness() {
    let recs = run(ControllerKind::FastSlow, Brightness::Low, 4.2);
    let rates: Vec<f64> = recs.iter().map(|r| r.rate_hz).collect();
    // Window 0 holds the array's start-up transient (every pixel settling onto the scene), which
    // is far above the low-light rate; the loop's work starts after it, once the jAER defaults
    // have shown their low-light rate below R-.
    assert!(
        rates[1] < 5e5,
        "low light with jAER defaults starts below the band: {rates:?}"
    );
    let first = recs
        .iter()
        .skip(1)
        .position(in_band)
        .map(|i| i + 1)
        .unwrap_or_else(|| panic!("never in band: {rates:?}"));
    assert!(first <= 6, "first in band at window {first}: {rates:?}");
    let later = &recs[first..];
    let frac = later.iter().filter(|r| in_band(r)).count() as f64 / later.len() as f64;
    assert!(frac >= 0.9, "{frac} of later windows in band: {rates:?}");
}

#[test]
fn fast_slow_slow_loop_is_quiet_while_in_band_in_high_brightness() {
    let n = 5;
    let recs = run(ControllerKind::FastSlow, Brightness::High, 2.4);
    let rates: Vec<f64> = recs.iter().map(|r| r.rate_hz).collect();
    // Every slow-bias change must follow N out-of-band windows.
    for i in 1..recs.len() {
        let changed = SLOW
            .iter()
            .any(|&b| recs[i].biases.word(b) != recs[i - 1].biases.word(b));
        if changed && i > 1 {
            let from = i.saturating_sub(n);
            assert!(
                recs[from..i].iter().all(|r| !in_band(r)),
                "slow step at window {i} after in-band windows: {rates:?}"
            );
        }
    }
    // Windows that were in band for N windows in a row never preceded a slow step; and a run
    // that stayed in band throughout kept its slow biases.
    if recs.iter().all(in_band) {
        for b in SLOW {
            assert_eq!(
                recs[0].biases.word(b),
                recs[recs.len() - 1].biases.word(b),
                "{b}"
            );
        }
    }
}

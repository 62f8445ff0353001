//! Closed-loop tests against a **plant model** — not a simulator.
//!
//! The plant is a one-line model of the array's event rate as a function of the biases and the
//! scene brightness, monotone in the directions of pixel-model reference §5:
//!
//! R = R0 · b · (I_refr / I_refr0)^0.8 · (I_sf / I_sf0)^0.5 · (I_pr / I_pr0)^0.3
//!       · (I_on0 / I_on) · (I_off / I_off0)^0.5
//!
//! with the reference currents at the paper's initial biases (RefrBp at fine 25) and
//! R0 = 1.2 MEv/s. More RefrBp / PrSFBp / PrBp / OffBn current ⇒ more events, more OnBn ⇒ fewer.
//! Events are evenly spaced at that rate on pseudo-random pixels (so the correlation noise
//! estimate calls them all noise). It exercises the harness and the loops' directions; the
//! bias-aware simulator tests live in `control_closed_loop.rs`.

use fastslow::control::{ClosedLoop, ControllerKind, LoopRecord};
use fastslow::davis346::bias::{BiasAddress, BiasSet, CurrentModel};
use fastslow::events::{Event, HEIGHT, Polarity, WIDTH};
use fastslow::source::EventSource;

const M: CurrentModel = CurrentModel::Jaer;

struct Plant {
    brightness: f64,
    biases: BiasSet,
    reference: BiasSet,
    next_us: f64,
    rng: u64,
}

impl Plant {
    fn new(brightness: f64) -> Self {
        let mut reference = BiasSet::paper_initial();
        reference
            .set_word(BiasAddress::RefrBp, 0x419D) // (4, 25)
            .unwrap();
        Self {
            brightness,
            biases: BiasSet::jaer_defaults(),
            reference,
            next_us: 0.0,
            rng: 0x9E37_79B9_7F4A_7C15,
        }
    }

    fn ratio(&self, b: BiasAddress) -> f64 {
        self.biases.current_amperes(b, M).unwrap() / self.reference.current_amperes(b, M).unwrap()
    }

    fn rate_hz(&self) -> f64 {
        use BiasAddress::*;
        1.2e6
            * self.brightness
            * self.ratio(RefrBp).powf(0.8)
            * self.ratio(PrSFBp).powf(0.5)
            * self.ratio(PrBp).powf(0.3)
            / self.ratio(OnBn)
            * self.ratio(OffBn).powf(0.5)
    }
}

impl EventSource for Plant {
    fn produce(&mut self, until_us: u64, out: &mut Vec<Event>) -> bool {
        let rate = self.rate_hz().min(2e7);
        if rate <= 0.0 {
            self.next_us = self.next_us.max(until_us as f64);
            return true;
        }
        let dt = 1e6 / rate;
        // A rate change applies from the chunk start (no event owed from a dark past).
        self.next_us = self.next_us.min(until_us as f64);
        while self.next_us < until_us as f64 {
            self.rng = self
                .rng
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let x = ((self.rng >> 33) % WIDTH as u64) as u16;
            let y = ((self.rng >> 17) % HEIGHT as u64) as u16;
            out.push(Event::new(self.next_us as u64, x, y, Polarity::On));
            self.next_us += dt;
        }
        true
    }

    fn apply_bias(&mut self, _t_us: u64, bias: BiasAddress, word: u16) {
        self.biases.set_word(bias, word).unwrap();
    }
}

fn run(kind: &str, brightness: f64, seconds: f64) -> (Vec<LoopRecord>, ClosedLoop<Plant>) {
    let kind: ControllerKind = kind.parse().unwrap();
    let c = kind.build(None).unwrap();
    let mut l = ClosedLoop::new(Plant::new(brightness), c, BiasSet::jaer_defaults());
    let mut recs = Vec::new();
    assert!(l.run_for((seconds * 1e6) as u64, |r| recs.push(*r)));
    assert_eq!(l.summary().rejected_writes, 0);
    (recs, l)
}

fn in_band(recs: &[LoopRecord], lo: f64, hi: f64) -> f64 {
    recs.iter()
        .filter(|r| r.rate_hz >= lo && r.rate_hz <= hi)
        .count() as f64
        / recs.len().max(1) as f64
}

#[test]
fn fast_slow_converges_in_low_brightness() {
    let (recs, l) = run("fast-slow", 0.08, 30.0);
    let first = recs
        .iter()
        .position(|r| r.in_band)
        .expect("reaches the band");
    assert!(first < 60, "in band after {first} windows");
    let later = &recs[first..];
    let frac = in_band(later, 5e5, 2.5e6);
    assert!(frac >= 0.9, "{frac} of later windows in band");
    // The slow loop did the work: thresholds lower and bandwidth higher than at start.
    let d = l.device();
    let p = BiasSet::paper_initial();
    assert!(d.current_amperes(BiasAddress::OnBn, M) < p.current_amperes(BiasAddress::OnBn, M));
    assert!(d.current_amperes(BiasAddress::PrSFBp, M) > p.current_amperes(BiasAddress::PrSFBp, M));
}

#[test]
fn fast_slow_keeps_the_slow_loop_quiet_in_band() {
    let (recs, l) = run("fast-slow", 1.0, 10.0);
    assert!(in_band(&recs, 5e5, 2.5e6) >= 0.95);
    let p = BiasSet::paper_initial();
    for b in [
        BiasAddress::PrBp,
        BiasAddress::PrSFBp,
        BiasAddress::OnBn,
        BiasAddress::OffBn,
    ] {
        assert_eq!(l.device().word(b), p.word(b), "{b} moved");
    }
    // The fast loop did move RefrBp off jAER's default.
    assert_ne!(l.device().word(BiasAddress::RefrBp), 0x419D);
}

#[test]
fn ablations_differ_as_expected() {
    // Constant stays where the plant puts it: out of band in low light.
    let (recs, _) = run("constant", 0.08, 6.0);
    assert!(in_band(&recs, 5e5, 2.5e6) == 0.0);
    // Fast alone cannot reach the band from that far below.
    let (recs, _) = run("fast", 0.08, 15.0);
    assert!(in_band(&recs, 5e5, 2.5e6) < 0.1);
    // Slow alone gets there, more slowly than both loops or equally.
    let (slow, _) = run("slow", 0.08, 30.0);
    let (both, _) = run("fast-slow", 0.08, 30.0);
    let first = |r: &[LoopRecord]| r.iter().position(|x| x.in_band).unwrap_or(usize::MAX);
    assert!(first(&slow) != usize::MAX);
    assert!(first(&both) <= first(&slow));
}

#[test]
fn pxth_brings_the_rate_into_the_jaer_band() {
    let (recs, l) = run("pxth", 0.05, 30.0);
    let tail = &recs[recs.len() - 20..];
    assert!(in_band(tail, 1e5 / 1.3, 1e6 * 1.3) >= 0.9);
    assert!(
        l.device().current_amperes(BiasAddress::OnBn, M)
            < BiasSet::jaer_defaults().current_amperes(BiasAddress::OnBn, M)
    );
}

#[test]
fn rfpr_limits_the_rate_from_above() {
    let (recs, _) = run("rfpr", 6.0, 40.0);
    assert!(recs[2].rate_hz > 1.3e6, "starts above the limit");
    let tail = &recs[recs.len() - 10..];
    assert!(tail.iter().all(|r| r.rate_hz < 1.3e6 * 1.05), "{tail:?}");
}

#[test]
fn pxbw_cuts_the_bandwidth_when_everything_is_noise() {
    let (recs, l) = run("pxbw", 1.0, 6.0);
    let d0 = BiasSet::jaer_defaults();
    assert!(
        l.device().current_amperes(BiasAddress::PrBp, M) < d0.current_amperes(BiasAddress::PrBp, M)
    );
    assert!(recs.last().unwrap().rate_hz < recs[1].rate_hz);
}

#[test]
fn a_silent_source_still_gets_windows_by_deadline() {
    let (recs, l) = run("fast-slow", 0.0, 5.0);
    assert!(recs.len() >= 7, "{} records", recs.len());
    assert!(l.summary().control_windows >= 7);
    // Rate 0 is "too few events": the slow loop opens the sensor.
    assert!(
        l.device().current_amperes(BiasAddress::OnBn, M)
            < BiasSet::paper_initial().current_amperes(BiasAddress::OnBn, M)
    );
}

#[test]
fn controllers_swap_at_run_time() {
    let kind: ControllerKind = "constant".parse().unwrap();
    let mut l = ClosedLoop::new(
        Plant::new(1.0),
        kind.build(None).unwrap(),
        BiasSet::jaer_defaults(),
    );
    l.run_for(1_000_000, |_| {});
    let before = *l.device();
    l.set_controller(ControllerKind::FastSlow.build(None).unwrap());
    l.run_for(1_000_000, |_| {});
    assert_eq!(l.controller().name(), "fast-slow");
    assert_ne!(
        l.device().word(BiasAddress::RefrBp),
        before.word(BiasAddress::RefrBp)
    );
}

use super::*;
use crate::davis346::bias::BiasValue;

use BiasAddress::{OffBn, OnBn, PrBp, PrSFBp, RefrBp};

const M: CurrentModel = CurrentModel::Jaer;
const SUB_US: u64 = 50_000;

fn sub(i: u64, rate: f64) -> WindowReport {
    let mut r = WindowReport::new(i, i * SUB_US, SUB_US, (rate * 0.05) as u64, 0);
    r.rate_hz = rate;
    r
}

fn amps(d: &BiasSet, b: BiasAddress) -> f64 {
    d.current_amperes(b, M).unwrap()
}

struct Run {
    c: JaerController,
    d: BiasSet,
    i: u64,
    command_times_us: Vec<u64>,
}

impl Run {
    fn new(config: JaerConfig) -> Self {
        let mut c = JaerController::new(config).unwrap();
        let mut d = BiasSet::jaer_defaults();
        let w = c.start(&d);
        assert!(w.is_empty(), "device already holds the preferred biases");
        for &(b, word) in &w {
            d.set_word(b, word).unwrap();
        }
        Self {
            c,
            d,
            i: 0,
            command_times_us: Vec::new(),
        }
    }

    fn window(&mut self, rate: f64, noise_hz: Option<f64>) {
        let mut r = sub(self.i, rate);
        r.noise_rate_hz = noise_hz;
        let w = self.c.on_window(&r, &self.d);
        if !w.is_empty() {
            self.command_times_us.push(r.end_us());
        }
        for &(b, word) in &w {
            BiasValue::decode(b, word).unwrap();
            self.d.set_word(b, word).unwrap();
        }
        self.i += 1;
    }

    fn seconds(&mut self, s: f64, rate: f64, noise_hz: Option<f64>) {
        for _ in 0..(s * 20.0).round() as u64 {
            self.window(rate, noise_hz);
        }
    }
}

#[test]
fn zero_tweaks_are_the_preferred_codes() {
    let p = BiasSet::jaer_defaults();
    for (b, code) in tweak_biases(&p, Tweaks::default(), M) {
        let cf = p.coarse_fine(b).unwrap();
        assert_eq!(code, (cf.coarse, cf.fine), "{b}");
    }
}

#[test]
fn tweak_ratios_follow_jaer() {
    let p = BiasSet::jaer_defaults();
    let cur = |code: (u8, u8)| M.current_amperes(code.0, code.1);
    let near = |got: f64, want: f64| (got / want - 1.0).abs() < 0.02;
    let t = |threshold, bandwidth, max_firing_rate| Tweaks {
        threshold,
        bandwidth,
        max_firing_rate,
    };
    let at = |tw: Tweaks, b: BiasAddress| {
        cur(tweak_biases(&p, tw, M)
            .into_iter()
            .find(|x| x.0 == b)
            .unwrap()
            .1)
    };
    assert!(near(at(t(1.0, 0.0, 0.0), OnBn), amps(&p, OnBn) * 10.0));
    assert!(near(at(t(1.0, 0.0, 0.0), OffBn), amps(&p, OffBn) / 10.0));
    assert!(near(
        at(t(-0.5, 0.0, 0.0), OnBn),
        amps(&p, OnBn) / 10f64.sqrt()
    ));
    assert!(
        near(at(t(0.0, -1.0, 0.0), PrSFBp), amps(&p, PrSFBp) / 30.0) || {
            // PrSFBp (0, 2) ÷ 30 is below one fine code: it floors at (0, 1).
            at(t(0.0, -1.0, 0.0), PrSFBp) == M.current_amperes(0, 1)
        }
    );
    assert!(near(at(t(0.0, 1.0, 0.0), PrBp), amps(&p, PrBp) * 30.0));
    assert!(near(at(t(0.0, 1.0, 0.0), PrSFBp), amps(&p, PrSFBp) * 30.0));
    assert!(near(at(t(0.0, 0.0, 1.0), RefrBp), amps(&p, RefrBp) * 8.0));
    assert!(near(
        at(t(0.0, 0.0, -1.0), RefrBp),
        amps(&p, RefrBp) / 100.0
    ));
    assert!(near(at(t(0.0, 0.0, -0.5), RefrBp), amps(&p, RefrBp) / 10.0));
}

#[test]
fn hysteresis_states() {
    let (lo, hi, h) = (1e5, 1e6, 1.3);
    let s = Level::Medium;
    assert_eq!(s.update(1e5 / 1.31, lo, hi, h), Level::Low);
    assert_eq!(s.update(1e5 / 1.29, lo, hi, h), Level::Medium);
    assert_eq!(Level::Low.update(1.29e5, lo, hi, h), Level::Low);
    assert_eq!(Level::Low.update(1.31e5, lo, hi, h), Level::Medium);
    assert_eq!(s.update(1.31e6, lo, hi, h), Level::High);
    assert_eq!(Level::High.update(1e6 / 1.29, lo, hi, h), Level::High);
    assert_eq!(Level::High.update(1e6 / 1.31, lo, hi, h), Level::Medium);
    // One transition per update: LOW cannot jump to HIGH.
    assert_eq!(Level::Low.update(1e9, lo, hi, h), Level::Medium);
}

#[test]
fn rfpr_lengthens_the_refractory_period_then_relaxes_to_the_default() {
    let mut run = Run::new(JaerConfig::rfpr());
    let preferred = amps(&run.d, RefrBp);
    run.seconds(6.0, 5e6, None);
    let t = run.c.tweaks().max_firing_rate;
    // ≥ 300 ms between commands: at most 20 steps in 6 s.
    assert!((-0.2 - 1e-9..-0.1).contains(&t), "tweak {t}");
    assert!(amps(&run.d, RefrBp) < preferred * 0.7);
    for w in run.command_times_us.windows(2) {
        assert!(w[1] - w[0] >= 300_000, "{w:?}");
    }
    // Only RefrBp moves.
    let d0 = BiasSet::jaer_defaults();
    for b in [OnBn, OffBn, PrBp, PrSFBp] {
        assert_eq!(run.d.word(b), d0.word(b), "{b}");
    }
    // A quiet scene: the tweak relaxes back to 0 and never goes above it.
    run.seconds(10.0, 5e5, None);
    assert_eq!(run.c.tweaks().max_firing_rate, 0.0);
    assert_eq!(run.d.word(RefrBp), d0.word(RefrBp));
    run.seconds(3.0, 1e3, None);
    assert_eq!(run.c.tweaks().max_firing_rate, 0.0);
}

#[test]
fn events_after_a_command_are_ignored_for_100_ms() {
    let mut run = Run::new(JaerConfig::rfpr());
    // Sub-window 0 closes at 50 ms with a high rate: the first command.
    run.window(5e6, None);
    assert_eq!(run.command_times_us, vec![50_000]);
    let before = run.c.filtered_rate_hz();
    // Sub-windows starting at 50 ms and 100 ms are inside the 100 ms after the change.
    run.window(0.0, None);
    assert_eq!(run.c.filtered_rate_hz(), before);
    run.window(0.0, None);
    assert_eq!(run.c.filtered_rate_hz(), before);
    // The one starting at 150 ms counts again.
    run.window(0.0, None);
    assert!(run.c.filtered_rate_hz().unwrap() < before.unwrap());
}

#[test]
fn pxth_bounds_the_rate_with_the_thresholds_only() {
    let d0 = BiasSet::jaer_defaults();
    let mut run = Run::new(JaerConfig::pxth());
    run.seconds(3.0, 1e4, None);
    assert!(run.c.tweaks().threshold < -0.05);
    assert!(amps(&run.d, OnBn) < amps(&d0, OnBn), "lower ON threshold");
    assert!(
        amps(&run.d, OffBn) > amps(&d0, OffBn),
        "smaller |OFF threshold|"
    );
    assert_eq!(run.d.word(RefrBp), d0.word(RefrBp));
    let mut run = Run::new(JaerConfig::pxth());
    run.seconds(3.0, 5e6, None);
    assert!(run.c.tweaks().threshold > 0.05);
    assert!(amps(&run.d, OnBn) > amps(&d0, OnBn));
    assert_eq!(
        run.d.word(RefrBp),
        d0.word(RefrBp),
        "intended: no fall-through"
    );
    // Inside the band nothing moves.
    let mut run = Run::new(JaerConfig::pxth());
    run.seconds(3.0, 4e5, None);
    assert_eq!(run.c.commands(), 0);
}

#[test]
fn pxth_fall_through_quirk_also_moves_refrbp() {
    let mut config = JaerConfig::pxth();
    config.fall_through = true;
    let mut run = Run::new(config);
    run.seconds(3.0, 5e6, None);
    assert!(run.c.tweaks().threshold > 0.05);
    assert!(run.c.tweaks().max_firing_rate < -0.05);
}

#[test]
fn pxbw_limits_noise_with_the_bandwidth() {
    let d0 = BiasSet::jaer_defaults();
    let per_pixel = |hz: f64| Some(hz * PIXELS as f64);
    let mut run = Run::new(JaerConfig::pxbw());
    run.seconds(3.0, 5e5, per_pixel(1.0));
    assert!(run.c.tweaks().bandwidth < -0.05);
    assert!(amps(&run.d, PrSFBp) <= amps(&d0, PrSFBp));
    assert!(amps(&run.d, PrBp) < amps(&d0, PrBp));
    assert_eq!(run.d.word(OnBn), d0.word(OnBn));
    let mut run = Run::new(JaerConfig::pxbw());
    run.seconds(3.0, 5e5, per_pixel(0.01));
    assert!(run.c.tweaks().bandwidth > 0.05);
    assert!(amps(&run.d, PrBp) > amps(&d0, PrBp));
    // No noise estimate: nothing happens.
    let mut run = Run::new(JaerConfig::pxbw());
    run.seconds(3.0, 5e5, None);
    assert_eq!(run.c.commands(), 0);
}

#[test]
fn tweaks_saturate_at_one() {
    let mut run = Run::new(JaerConfig::pxth());
    run.seconds(40.0, 1e9, None);
    assert_eq!(run.c.tweaks().threshold, 1.0);
    let n = run.c.commands();
    run.seconds(2.0, 1e9, None);
    assert_eq!(
        run.c.commands(),
        n,
        "no command once the slider is at its end"
    );
}

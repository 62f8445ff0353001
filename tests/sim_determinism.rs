//! The simulator is deterministic (issue #4, item 6) and honours the EventSource contract.

use std::sync::{Arc, OnceLock};

use fastslow::davis346::bias::{BiasAddress, BiasSet, CoarseFine, Sex};
use fastslow::events::{Event, HEIGHT, WIDTH};
use fastslow::sim::world::World;
use fastslow::sim::{Brightness, SimConfig, Simulator};
use fastslow::source::EventSource;

fn world() -> Arc<World> {
    static WORLD: OnceLock<Arc<World>> = OnceLock::new();
    WORLD
        .get_or_init(|| {
            Simulator::build_world(&SimConfig {
                route_length_m: 30.0,
                ..SimConfig::default()
            })
            .unwrap()
        })
        .clone()
}

fn config(noise_seed: u64) -> SimConfig {
    SimConfig {
        noise_seed,
        route_length_m: 30.0,
        start_m: 5.0,
        brightness: Brightness::Low,
        biases: BiasSet::paper_initial(),
        ..SimConfig::default()
    }
}

fn word(sex: Sex, coarse: u8, fine: u8) -> u16 {
    CoarseFine {
        coarse,
        fine,
        enabled: true,
        sex,
        bias_type: fastslow::davis346::bias::BiasType::Normal,
        current_level: fastslow::davis346::bias::CurrentLevel::Normal,
    }
    .to_word()
}

/// Bias writes (t_us, bias, word) of a controller-like session.
fn writes() -> Vec<(u64, BiasAddress, u16)> {
    vec![
        (40_500, BiasAddress::RefrBp, word(Sex::P, 4, 54)),
        (90_000, BiasAddress::PrBp, word(Sex::P, 1, 124)),
        (90_000, BiasAddress::PrSFBp, word(Sex::P, 0, 37)),
        (90_000, BiasAddress::OnBn, word(Sex::N, 6, 58)),
        (90_000, BiasAddress::OffBn, word(Sex::N, 2, 173)),
        (151_234, BiasAddress::RefrBp, word(Sex::P, 4, 20)),
    ]
}

/// Runs a source to `end_us` in chunks of `chunk_us`, delivering each bias write right after
/// the produce call that passed its time (as a carrier with latency would).
fn drive(src: &mut dyn EventSource, chunk_us: u64, end_us: u64) -> Vec<Event> {
    let mut out = Vec::new();
    let mut pending = writes();
    let mut t = 0;
    while t < end_us {
        t = (t + chunk_us).min(end_us);
        assert!(src.produce(t, &mut out));
        pending.retain(|&(tw, bias, w)| {
            if tw <= t {
                src.apply_bias(t.max(tw), bias, w);
                false
            } else {
                true
            }
        });
    }
    out
}

#[test]
fn same_seeds_and_bias_writes_give_a_bit_identical_stream() {
    let mut a = Simulator::with_world(config(7), world()).unwrap();
    let mut b = Simulator::with_world(config(7), world()).unwrap();
    let ea = drive(&mut a, 1_000, 200_000);
    let eb = drive(&mut b, 1_000, 200_000);
    assert!(ea.len() > 10_000, "{}", ea.len());
    assert_eq!(ea, eb);
    assert_eq!(a.stats(), b.stats());
    assert_eq!(a.stats().bias_writes_applied, writes().len() as u64);
    // Another traversal of the same world differs.
    let mut c = Simulator::with_world(config(8), world()).unwrap();
    assert_ne!(ea, drive(&mut c, 1_000, 200_000));
}

#[test]
fn bias_writes_on_the_step_grid_make_the_stream_independent_of_chunking() {
    // Writes at times on the 1 ms grid take effect at the same boundary however the caller
    // chunks its calls; so do writes delivered at the end of a chunk when chunks end on the grid.
    let run = |chunk: u64| {
        let mut s = Simulator::with_world(config(3), world()).unwrap();
        for (t, bias, w) in [
            (50_000, BiasAddress::OnBn, word(Sex::N, 6, 55)),
            (120_000, BiasAddress::RefrBp, word(Sex::P, 4, 40)),
        ] {
            s.schedule_bias(t, bias, w);
        }
        let mut out = Vec::new();
        let mut t = 0;
        while t < 180_000 {
            t = (t + chunk).min(180_000);
            s.run_until(t, &mut out);
        }
        out
    };
    let whole = run(180_000);
    assert_eq!(whole, run(1_000));
    assert_eq!(whole, run(7_777));
    assert_eq!(whole, run(333));
}

#[test]
fn produce_honours_the_event_source_contract() {
    let mut s = Simulator::with_world(config(1), world()).unwrap();
    let mut out = Vec::new();
    let mut last_until = 0;
    for until in [10_000u64, 10_000, 25_500, 25_501, 80_000] {
        let from = out.len();
        assert!(s.produce(until, &mut out));
        for e in &out[from..] {
            assert!(
                e.t_us >= last_until && e.t_us < until,
                "{e:?} not in [{last_until}, {until})"
            );
            assert!(e.x < WIDTH && e.y < HEIGHT);
        }
        last_until = until;
    }
    assert!(out.windows(2).all(|w| w[0].t_us <= w[1].t_us));
    // An illegal word (N-type word for a P-type bias) is refused and counted, not applied.
    let before = *s.biases();
    s.apply_bias(80_000, BiasAddress::PrBp, word(Sex::N, 1, 1));
    s.produce(90_000, &mut out);
    assert_eq!(*s.biases(), before);
    assert_eq!(s.stats().bias_writes_rejected, 1);
}

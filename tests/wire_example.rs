//! The bundled example stream `examples/data/example.bin` is exactly what
//! `wire::example::example_stream` generates, and decodes to the documented content.
//! Regenerate it with `FASTSLOW_REGENERATE_EXAMPLE=1 cargo test --release --test wire_example`.

use fastslow::davis346::wire::example::example_stream;
use fastslow::davis346::wire::{Decoder, Sideband, SpecialKind};

const PATH: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/data/example.bin");

#[test]
fn bundled_example_matches_generator_and_decodes() {
    let generated = example_stream().expect("example encodes");
    if std::env::var_os("FASTSLOW_REGENERATE_EXAMPLE").is_some() {
        std::fs::write(PATH, &generated).expect("write example.bin");
    }
    let bundled = std::fs::read(PATH).expect("examples/data/example.bin is committed");
    assert!(
        bundled == generated,
        "example.bin is stale: regenerate it (see module docs)"
    );
    assert!(bundled.len() < 200_000);

    let mut decoder = Decoder::default();
    let mut events = Vec::new();
    let mut side = Sideband::default();
    for transfer in bundled.chunks(8192) {
        decoder.decode(transfer, &mut events, &mut side);
    }
    let st = decoder.stats();
    assert_eq!(events.len(), 4000);
    assert_eq!(
        (
            st.invalid_x,
            st.invalid_y,
            st.resets,
            st.imu_samples,
            st.aps_frames
        ),
        (1, 1, 1, 20, 1)
    );
    assert!(st.wraps >= 6);
    assert_eq!(st.dropped_total(), 2);
    let pulses = side
        .specials
        .iter()
        .filter(|s| s.kind == SpecialKind::ExternalInputPulse)
        .count();
    assert_eq!(pulses, 4);
    assert!(
        events.windows(2).all(|w| w[0].t_us <= w[1].t_us),
        "monotonic across the reset"
    );
    let last = events.last().expect("events");
    // Epoch = device time at the reset (step 199: 99,500 µs); step 399 is 10,099,500 µs after it.
    assert_eq!(last.t_us, 99_500 + 199 * 500 + 10_000_000);
}

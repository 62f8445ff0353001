//! Fuzz target: arbitrary bytes, cut into arbitrary transfers, through the decoder under an
//! arbitrary orientation. Checks it never panics, that every event is inside the sensor, and that
//! splitting at even offsets gives the same events as one-shot decoding.
#![no_main]

use fastslow::davis346::wire::{Decoder, DecoderConfig, Sideband, TimeBase};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&header, rest)) = data.split_first() else { return };
    let Some((&cut_seed, stream)) = rest.split_first() else { return };
    let mut config = DecoderConfig::default()
        .with_dvs_orientation(u32::from(header) & 4)
        .with_aps_orientation(u32::from(header >> 3) & 7)
        .with_imu_orientation(u32::from(header >> 5) & 7);
    if header & 1 == 1 {
        config.time_base = TimeBase::Device;
    }
    let (w, h) = config.dvs_output_size();

    let mut whole = Decoder::new(config);
    let (mut whole_events, mut side) = (Vec::new(), Sideband::default());
    whole.decode(stream, &mut whole_events, &mut side);
    assert!(whole_events.iter().all(|e| e.x < w && e.y < h));

    // Transfers of 2·(1 + cut_seed) bytes, the last one possibly odd.
    let step = 2 * (1 + cut_seed as usize);
    let mut split = Decoder::new(config);
    let (mut split_events, mut side2) = (Vec::new(), Sideband::default());
    for transfer in stream.chunks(step) {
        split.decode(transfer, &mut split_events, &mut side2);
    }
    assert_eq!(split_events, whole_events);
    assert_eq!(side2.specials, side.specials);
    assert_eq!(split.stats().events, whole.stats().events);

    // Odd cuts: never panics.
    let mut odd = Decoder::new(config);
    for transfer in stream.chunks(step + 1) {
        odd.decode(transfer, &mut split_events, &mut side2);
    }
});

//! Fuzz target: the fastslow raw recording reader on arbitrary bytes, its transfers through the
//! wire decoder (gap records through its resynchronisation): records or an error, never a panic;
//! every event inside the sensor, and time never going back across a gap.
#![no_main]

use fastslow::davis346::wire::{Decoder, DecoderConfig, Sideband};
use fastslow::formats::recording::{RecordRef, RecordingReader};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(mut reader) = RecordingReader::new(data) else {
        return;
    };
    let mut decoder = Decoder::new(DecoderConfig::default());
    let (mut events, mut side, mut buf) = (Vec::new(), Sideband::default(), Vec::new());
    while let Ok(Some(record)) = reader.next_into(&mut buf) {
        match record {
            RecordRef::Transfer(bytes) => {
                assert!(bytes.len() <= data.len());
                events.clear();
                side.clear();
                decoder.decode(bytes, &mut events, &mut side);
                assert!(events.iter().all(|e| e.x < 346 && e.y < 260));
            }
            RecordRef::Gap(gap) => {
                let before = decoder.time_us();
                decoder.note_loss(gap);
                assert_eq!(decoder.time_us(), before);
            }
            RecordRef::BiasWrite { .. } => {}
        }
    }
    assert!(reader.offset() <= data.len() as u64);
});

//! Fuzz target: the AEDAT 4.0 reader (header, packets, LZ4, flatbuffers) on arbitrary bytes
//! must return events or an error, never panic.
#![no_main]

use fastslow::formats::aedat::Aedat4Reader;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(mut reader) = Aedat4Reader::from_bytes(data) else {
        return;
    };
    let mut events = Vec::new();
    let _ = reader.read_to_end(&mut events);
    assert_eq!(reader.stats().events, events.len() as u64);
    assert!(events.iter().all(|e| e.x < 346 && e.y < 260));
});

//! Fuzz target: the AEDAT 2.0 reader on arbitrary bytes must return events or an error, never
//! panic, and report at most one error, last.
#![no_main]

use fastslow::formats::aedat::Aedat2Reader;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(mut reader) = Aedat2Reader::from_bytes(data) else {
        return;
    };
    let mut events = Vec::new();
    loop {
        match reader.read_batch(&mut events) {
            Ok(0) => break,
            Ok(_) => {}
            Err(_) => {
                // After an error the reader is at its end.
                assert!(matches!(reader.read_batch(&mut events), Ok(0)));
                break;
            }
        }
    }
    let stats = reader.stats();
    assert_eq!(stats.dvs_events, events.len() as u64);
    assert!(events.iter().all(|e| e.x < 346 && e.y < 260));
});

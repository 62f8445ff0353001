//! Fuzz target: the reference database reader on arbitrary bytes must return a database that
//! writes back to the same bytes, or an error; never panic, never allocate from an unchecked
//! header field.
#![no_main]

use fastslow::vpr::database::Database;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(db) = Database::read_from(data, "fuzz.fsdb") else {
        return;
    };
    let mut again = Vec::new();
    db.write_to(&mut again).unwrap();
    assert_eq!(again, data);
});

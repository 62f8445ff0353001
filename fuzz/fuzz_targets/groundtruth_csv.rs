//! Fuzz target: the `t,x,y` ground-truth CSV reader on arbitrary bytes: finite poses or an error
//! naming a line, never a panic.
#![no_main]

use fastslow::formats::groundtruth::read_csv_from;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    match read_csv_from(data, "fuzz.csv") {
        Ok(poses) => assert!(
            poses
                .iter()
                .all(|p| p.t_s.is_finite() && p.x_m.is_finite() && p.y_m.is_finite())
        ),
        Err(e) => assert!(e.to_string().starts_with("fuzz.csv: line ")),
    }
});

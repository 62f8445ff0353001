//! Fuzz target: the `.npy` reader on arbitrary bytes must return an array whose data fills its
//! shape, or an error; never panic, never allocate more than the input's size.
#![no_main]

use fastslow::formats::npy::{NpyData, read_header, read_npy_from};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(h) = read_header(&mut &data[..], "fuzz.npy") {
        assert!(h.data_bytes().is_some());
    }
    let Ok(a) = read_npy_from(&mut &data[..], "fuzz.npy") else {
        return;
    };
    let n: usize = a.shape.iter().product();
    let len = match &a.data {
        NpyData::U8(v) => v.len(),
        NpyData::F64(v) => v.len(),
        NpyData::I64(v) => v.len(),
    };
    assert_eq!(n, len);
});

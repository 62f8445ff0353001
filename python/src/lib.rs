//! `fastslow._fastslow`: the native half of the `fastslow` Python package (PyO3 + NumPy).
//!
//! The Python package (`python/fastslow/__init__.py`) wraps these functions with NumPy-facing
//! signatures; the types and units are documented there and in `fastslow/_fastslow.pyi`.
//! Events cross the boundary as the bytes of a structured array whose 16-byte records have the
//! layout of [`fastslow::events::Event`] (`t_us` u64 at 0, `x` u16 at 8, `y` u16 at 10,
//! `polarity` u8 at 12, 3 padding bytes), little-endian. Every long call releases the GIL.
//! Every error is a `fastslow.FastslowError` (a `ValueError`) with a one-line message.

mod events;
mod live;
mod sim;
mod vpr;

use pyo3::prelude::*;

pyo3::create_exception!(
    _fastslow,
    FastslowError,
    pyo3::exceptions::PyValueError,
    "Bad input to fastslow (a file, an array's shape or dtype, a parameter) or a failure of the \
     pipeline; the message is one line naming the problem."
);

/// The error type of every binding: a one-line message, raised as `FastslowError`.
pub(crate) fn err(msg: impl std::fmt::Display) -> PyErr {
    FastslowError::new_err(msg.to_string())
}

/// The native module.
#[pymodule]
fn _fastslow(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("FastslowError", m.py().get_type::<FastslowError>())?;
    m.add("EVENT_BYTES", events::EVENT_BYTES)?;
    m.add("WIDTH", fastslow::events::WIDTH)?;
    m.add("HEIGHT", fastslow::events::HEIGHT)?;
    m.add("DESCRIPTOR_LEN", fastslow::vpr::SEED_DESCRIPTOR_LEN)?;
    m.add("FRAME_WINDOW_US", fastslow::vpr::frames::DEFAULT_WINDOW_US)?;
    m.add("KERNEL", fastslow::simd::Isa::detect().name())?;
    m.add_function(wrap_pyfunction!(events::read_event_file, m)?)?;
    m.add_function(wrap_pyfunction!(events::write_aedat2, m)?)?;
    m.add_function(wrap_pyfunction!(vpr::descriptors, m)?)?;
    m.add_function(wrap_pyfunction!(vpr::distances, m)?)?;
    m.add_function(wrap_pyfunction!(vpr::event_frames, m)?)?;
    m.add_function(wrap_pyfunction!(sim::simulate, m)?)?;
    m.add_function(wrap_pyfunction!(sim::control, m)?)?;
    m.add_class::<sim::Simulator>()?;
    m.add_class::<live::Pipeline>()?;
    m.add_class::<live::Match>()?;
    Ok(())
}

//! `libfastslow_capi` (`.so` and `.a`): fastslow's C API, declared in `include/fastslow.h`.
//!
//! The functions live in [`fastslow::capi`]; re-exporting them here links them, with the
//! simulator and without the command-line tool, into the shared and the static library.
//! `docs/capi.md` describes building and linking; `examples/cpp/` is a robot-node example.

pub use fastslow::capi::*;

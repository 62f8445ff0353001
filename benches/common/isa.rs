//! Which kernels a benchmark runs: every candidate it compares, or only the `FASTSLOW_ISA`
//! choice (capped at the CPU, see `fastslow::simd`) when that variable is set, so one row of
//! the per-ISA table is reproduced with e.g. `FASTSLOW_ISA=portable cargo bench --bench X`.

#![allow(dead_code)]

use fastslow::simd::{Isa, IsaSelection, selection};

/// `candidates`, or only the `FASTSLOW_ISA` choice when it is set.
pub fn kernels(candidates: &[Isa]) -> Vec<Isa> {
    match selection() {
        Ok(IsaSelection {
            requested: Some(_),
            isa,
            ..
        }) => vec![isa],
        _ => candidates.to_vec(),
    }
}

/// True when `FASTSLOW_ISA` chooses the kernels.
pub fn chosen() -> bool {
    matches!(
        selection(),
        Ok(IsaSelection {
            requested: Some(_),
            ..
        })
    )
}

//! The DAVIS346 bias generator: addresses, word formats, current models and named sets.
//!
//! Data flow: a controller thinks in currents (amperes) or codes; [`CurrentModel`] turns a current
//! into a (coarse, fine) pair, [`CoarseFine`] into the 16-bit word, and
//! [`crate::davis346::config`] into the 0xBF request that carries it to module 5.

mod address;
mod current;
mod sets;
mod word;

pub use address::{BiasAddress, BiasKind, Sex};
pub use current::{
    CurrentModel, JAER_MASTER_CURRENT_A, LADDER_LEN, LIBCAER_COARSE_PA, format_current,
    ladder_index, ladder_rung, parse_current,
};
pub use sets::{BiasSet, NamedBiasSet};
pub use word::{
    BiasType, BiasValue, COARSE_MAX, CoarseFine, CurrentLevel, ShiftedSource, ShiftedSourceLevel,
    ShiftedSourceMode, VDD_VOLTS, Vdac,
};

use thiserror::Error;

use super::config::{ConfigWrite, module};

/// What can be wrong with a bias, a bias word or a current.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum BiasError {
    /// No DAVIS346 bias has this name.
    #[error("unknown bias '{0}' (try `fastslow bias list`)")]
    UnknownBias(String),
    /// No named bias set has this name.
    #[error("unknown bias set '{0}' (expected libcaer, jaer or paper-init)")]
    UnknownBiasSet(String),
    /// No current model has this name.
    #[error("unknown current model '{0}' (expected jaer or libcaer)")]
    UnknownCurrentModel(String),
    /// Coarse codes are 0..=7.
    #[error("coarse code {0} is out of range 0..=7")]
    CoarseOutOfRange(u8),
    /// VDAC voltage is 0..=63, current 0..=7.
    #[error("VDAC voltage {voltage} / current {current} out of range (0..=63 / 0..=7)")]
    VdacOutOfRange {
        /// Voltage code asked for.
        voltage: u8,
        /// Current code asked for.
        current: u8,
    },
    /// The word is not a legal word of its format.
    #[error("invalid bias word {word:#06x}: {reason}")]
    InvalidWord {
        /// The word.
        word: u16,
        /// Which rule it breaks.
        reason: &'static str,
    },
    /// A coarse/fine word whose sex bit contradicts the bias.
    #[error("bias word {word:#06x} has the wrong sex for {address}")]
    SexMismatch {
        /// The bias.
        address: BiasAddress,
        /// The word.
        word: u16,
    },
    /// A coarse/fine operation on a VDAC or shifted-source bias.
    #[error("{0} is not a coarse/fine current bias")]
    NotACurrentBias(BiasAddress),
    /// Negative, non-finite, or above the generator's full scale.
    #[error("current {0:e} A is outside the generator's range 0..24.8 µA")]
    CurrentOutOfRange(f64),
    /// Text that is not a number with a current unit.
    #[error("malformed current '{0}' (expected e.g. 44.16pA; units fA, pA, nA, uA, mA, A)")]
    MalformedCurrent(String),
}

/// The configuration write that sets `bias` to `word` (module 5, param = address).
#[inline]
pub const fn bias_write(bias: BiasAddress, word: u16) -> ConfigWrite {
    ConfigWrite::new(module::BIAS, bias.addr(), word as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::davis346::config::write_request;

    #[test]
    fn bias_write_is_a_module_5_write() {
        let (setup, data) = write_request(bias_write(BiasAddress::PrBp, 0x23AD));
        assert_eq!(
            setup.to_bytes(4),
            [0x40, 0xBF, 0x05, 0x00, 0x0E, 0x00, 0x04, 0x00]
        );
        assert_eq!(data, [0, 0, 0x23, 0xAD]);
    }
}

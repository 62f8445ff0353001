//! The three DAVIS346 bias-word formats (protocol reference §4.1, §4.4, §4.5).
//!
//! A bias word is 16 bits, sent zero-extended as the u32 value of a 0xBF write to module 5 at the
//! bias's address.
//!
//! Section numbers (§) are those of the protocol reference, `docs/reference/davis346-protocol.md`.

use super::{BiasAddress, BiasError, BiasKind, CurrentModel, Sex};

/// Whether a coarse/fine bias drives a normal or a cascode mirror (word bit 2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BiasType {
    /// Normal mirror (bit 2 = 1); every DAVIS346 default.
    Normal,
    /// Cascode mirror (bit 2 = 0).
    Cascode,
}

/// Current level of a coarse/fine bias (word bit 3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CurrentLevel {
    /// Normal mirrors (bit 3 = 1); every DAVIS346 default.
    Normal,
    /// Shifted-source mirrors for tiny currents (bit 3 = 0).
    Low,
}

/// A coarse/fine current bias: `UCCC FFFF FFFF LTSE` (unused, coarse, fine, level, type, sex,
/// enabled).
///
/// `coarse` uses wire (libcaer) numbering, larger = more current; jAER's GUI and XML store
/// `7 − coarse`. The current is `coarse_current(coarse) · fine / 256` (jAER) or `/ 255`
/// (libcaer), see [`CurrentModel`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CoarseFine {
    /// Coarse range 0..=7 (wire numbering: 7 ≈ 24.8 µA full scale, 0 ≈ 11 pA).
    pub coarse: u8,
    /// Fine multiplier 0..=255 of the coarse range; 0 means zero current.
    pub fine: u8,
    /// Enabled (bit 0); a disabled bias is weakly tied to its rail.
    pub enabled: bool,
    /// N- or P-type (bit 1).
    pub sex: Sex,
    /// Normal or cascode (bit 2).
    pub bias_type: BiasType,
    /// Normal or low current level (bit 3).
    pub current_level: CurrentLevel,
}

/// Highest coarse code.
pub const COARSE_MAX: u8 = 7;

impl CoarseFine {
    /// An enabled, normal-type, normal-level bias of `sex` at (`coarse`, `fine`).
    pub const fn new(coarse: u8, fine: u8, sex: Sex) -> Result<Self, BiasError> {
        if coarse > COARSE_MAX {
            return Err(BiasError::CoarseOutOfRange(coarse));
        }
        Ok(Self {
            coarse,
            fine,
            enabled: true,
            sex,
            bias_type: BiasType::Normal,
            current_level: CurrentLevel::Normal,
        })
    }

    /// The 16-bit word: `en | sexN<<1 | typeNormal<<2 | levelNormal<<3 | fine<<4 | coarse<<12`.
    pub const fn to_word(&self) -> u16 {
        (self.enabled as u16)
            | ((matches!(self.sex, Sex::N) as u16) << 1)
            | ((matches!(self.bias_type, BiasType::Normal) as u16) << 2)
            | ((matches!(self.current_level, CurrentLevel::Normal) as u16) << 3)
            | ((self.fine as u16) << 4)
            | (((self.coarse & 7) as u16) << 12)
    }

    /// Parses a word; refuses one with the unused bit 15 set.
    pub const fn from_word(word: u16) -> Result<Self, BiasError> {
        if word & 0x8000 != 0 {
            return Err(BiasError::InvalidWord {
                word,
                reason: "bit 15 of a coarse/fine word must be 0",
            });
        }
        Ok(Self {
            coarse: ((word >> 12) & 7) as u8,
            fine: ((word >> 4) & 0xFF) as u8,
            enabled: word & 1 != 0,
            sex: if word & 2 != 0 { Sex::N } else { Sex::P },
            bias_type: if word & 4 != 0 {
                BiasType::Normal
            } else {
                BiasType::Cascode
            },
            current_level: if word & 8 != 0 {
                CurrentLevel::Normal
            } else {
                CurrentLevel::Low
            },
        })
    }

    /// The programmed current in amperes under `model` (what the generator sources or sinks when
    /// enabled; flags other than coarse and fine do not enter).
    #[inline]
    pub fn current_amperes(&self, model: CurrentModel) -> f64 {
        model.current_amperes(self.coarse, self.fine)
    }

    /// The enabled, normal bias of `sex` closest to `amperes` under `model`, using the smallest
    /// coarse range that holds the current (best fine resolution).
    pub fn from_current(amperes: f64, sex: Sex, model: CurrentModel) -> Result<Self, BiasError> {
        let (coarse, fine) = model.coarse_fine_for(amperes)?;
        Self::new(coarse, fine, sex)
    }

    /// The same bias with `fine` replaced.
    #[inline]
    pub const fn with_fine(mut self, fine: u8) -> Self {
        self.fine = fine;
        self
    }
}

/// A voltage-DAC bias (addresses 0–4): bits 0–5 voltage in 1/64 of VDD, bits 6–8 buffer current.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Vdac {
    /// Output voltage 0..=63 in steps of VDD/64.
    pub voltage: u8,
    /// Buffer drive current 0..=7.
    pub current: u8,
}

/// Supply voltage the VDAC fractions refer to, in volts.
pub const VDD_VOLTS: f64 = 3.3;

impl Vdac {
    /// A VDAC setting; refuses voltage > 63 or current > 7.
    pub const fn new(voltage: u8, current: u8) -> Result<Self, BiasError> {
        if voltage > 63 || current > 7 {
            return Err(BiasError::VdacOutOfRange { voltage, current });
        }
        Ok(Self { voltage, current })
    }

    /// The word `voltage | current << 6`.
    pub const fn to_word(&self) -> u16 {
        (self.voltage as u16 & 0x3F) | ((self.current as u16 & 7) << 6)
    }

    /// Parses a word; refuses bits above 8.
    pub const fn from_word(word: u16) -> Result<Self, BiasError> {
        if word & !0x01FF != 0 {
            return Err(BiasError::InvalidWord {
                word,
                reason: "a VDAC word uses bits 0-8 only",
            });
        }
        Ok(Self {
            voltage: (word & 0x3F) as u8,
            current: ((word >> 6) & 7) as u8,
        })
    }

    /// Output voltage in volts (`voltage / 64 · 3.3 V`).
    pub fn volts(&self) -> f64 {
        self.voltage as f64 / 64.0 * VDD_VOLTS
    }
}

/// Operating mode of a shifted-source bias (bits 0–1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShiftedSourceMode {
    /// Shifted source, the normal mode (0).
    ShiftedSource,
    /// High impedance, driven from outside (1).
    HiZ,
    /// Tied to the rail (2).
    TiedToRail,
}

/// Voltage level of a shifted-source bias (bits 2–3).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ShiftedSourceLevel {
    /// Split gate, standard 200–400 mV (0).
    SplitGate,
    /// Single diode (1).
    SingleDiode,
    /// Double diode (2).
    DoubleDiode,
}

/// A shifted-source bias (SSP, SSN): mode, level, 6-bit reference and 6-bit regulator current.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ShiftedSource {
    /// Reference level 0..=63 (bits 4–9).
    pub ref_value: u8,
    /// Buffer amplifier current 0..=63 (bits 10–15).
    pub reg_value: u8,
    /// Operating mode (bits 0–1).
    pub mode: ShiftedSourceMode,
    /// Voltage level (bits 2–3).
    pub level: ShiftedSourceLevel,
}

impl ShiftedSource {
    /// The word `mode | level << 2 | ref << 4 | reg << 10`.
    pub const fn to_word(&self) -> u16 {
        let mode = match self.mode {
            ShiftedSourceMode::ShiftedSource => 0,
            ShiftedSourceMode::HiZ => 1,
            ShiftedSourceMode::TiedToRail => 2,
        };
        let level = match self.level {
            ShiftedSourceLevel::SplitGate => 0,
            ShiftedSourceLevel::SingleDiode => 1,
            ShiftedSourceLevel::DoubleDiode => 2,
        };
        mode | (level << 2)
            | ((self.ref_value as u16 & 0x3F) << 4)
            | ((self.reg_value as u16 & 0x3F) << 10)
    }

    /// Parses a word; refuses the undefined mode 3 and level 3.
    pub const fn from_word(word: u16) -> Result<Self, BiasError> {
        let mode = match word & 3 {
            0 => ShiftedSourceMode::ShiftedSource,
            1 => ShiftedSourceMode::HiZ,
            2 => ShiftedSourceMode::TiedToRail,
            _ => {
                return Err(BiasError::InvalidWord {
                    word,
                    reason: "shifted-source mode 3 is undefined",
                });
            }
        };
        let level = match (word >> 2) & 3 {
            0 => ShiftedSourceLevel::SplitGate,
            1 => ShiftedSourceLevel::SingleDiode,
            2 => ShiftedSourceLevel::DoubleDiode,
            _ => {
                return Err(BiasError::InvalidWord {
                    word,
                    reason: "shifted-source level 3 is undefined",
                });
            }
        };
        Ok(Self {
            ref_value: ((word >> 4) & 0x3F) as u8,
            reg_value: ((word >> 10) & 0x3F) as u8,
            mode,
            level,
        })
    }
}

/// A decoded bias word of any format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BiasValue {
    /// Addresses 0–4.
    Vdac(Vdac),
    /// Current biases.
    CoarseFine(CoarseFine),
    /// SSP, SSN.
    ShiftedSource(ShiftedSource),
}

impl BiasValue {
    /// The 16-bit word.
    pub const fn to_word(&self) -> u16 {
        match self {
            BiasValue::Vdac(v) => v.to_word(),
            BiasValue::CoarseFine(c) => c.to_word(),
            BiasValue::ShiftedSource(s) => s.to_word(),
        }
    }

    /// Parses `word` in the format of `address`; a coarse/fine word whose sex bit contradicts the
    /// address (a P word for an N bias) is refused, since writing it would mis-bias the mirror.
    pub fn decode(address: BiasAddress, word: u16) -> Result<Self, BiasError> {
        match address.kind() {
            BiasKind::Vdac => match Vdac::from_word(word) {
                Ok(v) => Ok(BiasValue::Vdac(v)),
                Err(e) => Err(e),
            },
            BiasKind::CoarseFine(sex) => match CoarseFine::from_word(word) {
                Ok(cf) => {
                    if matches!((cf.sex, sex), (Sex::N, Sex::N) | (Sex::P, Sex::P)) {
                        Ok(BiasValue::CoarseFine(cf))
                    } else {
                        Err(BiasError::SexMismatch { address, word })
                    }
                }
                Err(e) => Err(e),
            },
            BiasKind::ShiftedSource(_) => match ShiftedSource::from_word(word) {
                Ok(s) => Ok(BiasValue::ShiftedSource(s)),
                Err(e) => Err(e),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cf(c: u8, f: u8, sex: Sex) -> u16 {
        CoarseFine::new(c, f, sex).unwrap().to_word()
    }

    #[test]
    fn paper_pairs_have_reference_words() {
        // Protocol reference §4.3: N-type / P-type words of the paper's (coarse, fine) pairs.
        let table = [
            ((1, 119), 0x177F, 0x177D),
            ((0, 32), 0x020F, 0x020D),
            ((6, 63), 0x63FF, 0x63FD),
            ((2, 168), 0x2A8F, 0x2A8D),
            ((3, 32), 0x320F, 0x320D),
            ((4, 54), 0x436F, 0x436D),
        ];
        for ((c, f), n, p) in table {
            assert_eq!(cf(c, f, Sex::N), n, "({c},{f}) N");
            assert_eq!(cf(c, f, Sex::P), p, "({c},{f}) P");
        }
        // controllers.md §2: RefrBp bounds and default.
        assert_eq!(cf(4, 4, Sex::P), 0x404D);
        assert_eq!(cf(4, 57, Sex::P), 0x439D);
        assert_eq!(cf(4, 25, Sex::P), 0x419D);
        assert_eq!(cf(4, 30, Sex::P), 0x41ED);
    }

    #[test]
    fn every_flag_bit_round_trips() {
        for word in 0u16..0x8000 {
            let parsed = CoarseFine::from_word(word).unwrap();
            assert_eq!(parsed.to_word(), word, "{word:#06x}");
        }
        assert!(CoarseFine::from_word(0x8000).is_err());
        let disabled = CoarseFine::from_word(0x7D7E).unwrap();
        assert!(!disabled.enabled);
        assert_eq!(
            (disabled.coarse, disabled.fine, disabled.sex),
            (7, 215, Sex::N)
        );
        let cascode_low = CoarseFine::from_word(0x0011).unwrap();
        assert_eq!(cascode_low.bias_type, BiasType::Cascode);
        assert_eq!(cascode_low.current_level, CurrentLevel::Low);
        assert_eq!(cascode_low.sex, Sex::P);
        assert!(CoarseFine::new(8, 0, Sex::N).is_err());
    }

    #[test]
    fn vdac_words() {
        assert_eq!(Vdac::new(27, 6).unwrap().to_word(), 0x019B);
        assert_eq!(Vdac::new(21, 6).unwrap().to_word(), 0x0195);
        assert_eq!(Vdac::new(32, 7).unwrap().to_word(), 0x01E0);
        assert_eq!(Vdac::new(1, 7).unwrap().to_word(), 0x01C1);
        assert_eq!(Vdac::new(30, 7).unwrap().to_word(), 0x01DE);
        for word in 0u16..0x200 {
            assert_eq!(Vdac::from_word(word).unwrap().to_word(), word);
        }
        assert!(Vdac::from_word(0x200).is_err());
        assert!(Vdac::new(64, 0).is_err());
        assert!(Vdac::new(0, 8).is_err());
        assert!((Vdac::new(32, 0).unwrap().volts() - 1.65).abs() < 1e-12);
    }

    #[test]
    fn shifted_source_words() {
        let ss = ShiftedSource {
            ref_value: 1,
            reg_value: 33,
            mode: ShiftedSourceMode::ShiftedSource,
            level: ShiftedSourceLevel::SplitGate,
        };
        assert_eq!(ss.to_word(), 0x8410);
        let mut valid = 0;
        for word in 0u16..=0xFFFF {
            if let Ok(s) = ShiftedSource::from_word(word) {
                assert_eq!(s.to_word(), word);
                valid += 1;
            }
        }
        assert_eq!(valid, 9 * 64 * 64, "3 modes × 3 levels × 64 ref × 64 reg");
        assert!(ShiftedSource::from_word(0x0003).is_err());
        assert!(ShiftedSource::from_word(0x000C).is_err());
    }

    #[test]
    fn decode_checks_format_and_sex() {
        assert!(matches!(
            BiasValue::decode(BiasAddress::RefrBp, 0x419D),
            Ok(BiasValue::CoarseFine(_))
        ));
        assert_eq!(
            BiasValue::decode(BiasAddress::RefrBp, 0x419F),
            Err(BiasError::SexMismatch {
                address: BiasAddress::RefrBp,
                word: 0x419F
            })
        );
        assert!(matches!(
            BiasValue::decode(BiasAddress::ApsCas, 0x0195),
            Ok(BiasValue::Vdac(_))
        ));
        assert!(BiasValue::decode(BiasAddress::ApsCas, 0x419D).is_err());
        assert!(matches!(
            BiasValue::decode(BiasAddress::SSN, 0x8410),
            Ok(BiasValue::ShiftedSource(_))
        ));
        for w in [0x419Du16, 0x0195, 0x8410] {
            for b in BiasAddress::ALL {
                if let Ok(v) = BiasValue::decode(b, w) {
                    assert_eq!(v.to_word(), w);
                }
            }
        }
    }
}

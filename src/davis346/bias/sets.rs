//! Complete DAVIS346 bias settings, and the named sets the project starts from.

use core::fmt;
use core::str::FromStr;

use super::{BiasAddress, BiasError, BiasKind, BiasValue, CoarseFine, CurrentModel, Sex};

/// One word for every DAVIS346 bias, indexed by address.
///
/// This is the unit the driver writes at start-up, the emulated camera holds, and the controllers
/// read. It is `Copy` (74 bytes) so a real-time thread can snapshot it without allocating.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BiasSet {
    words: [u16; 37],
}

/// The named bias sets of the CLI and of the evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NamedBiasSet {
    /// libcaer 3.3.9 DAVIS346 defaults (`davisCommonSendDefaultChipConfig`).
    Libcaer,
    /// jAER's DAVIS346 settings file: the paper's "default parameters" baseline.
    Jaer,
    /// The paper's initial biases (§IV-B) on top of jAER's defaults.
    PaperInit,
}

impl NamedBiasSet {
    /// The set's biases.
    pub fn biases(self) -> BiasSet {
        match self {
            NamedBiasSet::Libcaer => BiasSet::libcaer_defaults(),
            NamedBiasSet::Jaer => BiasSet::jaer_defaults(),
            NamedBiasSet::PaperInit => BiasSet::paper_initial(),
        }
    }

    /// The CLI name (`libcaer`, `jaer`, `paper-init`).
    pub const fn name(self) -> &'static str {
        match self {
            NamedBiasSet::Libcaer => "libcaer",
            NamedBiasSet::Jaer => "jaer",
            NamedBiasSet::PaperInit => "paper-init",
        }
    }
}

impl FromStr for NamedBiasSet {
    type Err = BiasError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "libcaer" => Ok(Self::Libcaer),
            "jaer" => Ok(Self::Jaer),
            "paper-init" | "paper" => Ok(Self::PaperInit),
            _ => Err(BiasError::UnknownBiasSet(s.to_owned())),
        }
    }
}

impl fmt::Display for NamedBiasSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Word of an enabled, normal N/P bias; only used on the constant tables below (coarse ≤ 7).
const fn cf(c: u8, f: u8, sex: Sex) -> u16 {
    CoarseFine {
        coarse: c,
        fine: f,
        enabled: true,
        sex,
        bias_type: super::BiasType::Normal,
        current_level: super::CurrentLevel::Normal,
    }
    .to_word()
}

const fn vdac(voltage: u8, current: u8) -> u16 {
    (voltage as u16) | ((current as u16) << 6)
}

/// SSP/SSN default: ref 1, reg 33, shifted source, split gate.
const SHIFTED_SOURCE_DEFAULT: u16 = 0x8410;

impl BiasSet {
    /// libcaer's DAVIS346 defaults (protocol reference §4.6), PadFollBn disabled.
    pub const fn libcaer_defaults() -> Self {
        use BiasAddress::*;
        use Sex::{N, P};
        let mut w = [0u16; 37];
        w[ApsOverflowLevel as usize] = vdac(27, 6);
        w[ApsCas as usize] = vdac(21, 6);
        w[AdcRefHigh as usize] = vdac(32, 7);
        w[AdcRefLow as usize] = vdac(1, 7);
        w[AdcTestVoltage as usize] = vdac(21, 7);
        w[LocalBufBn as usize] = cf(5, 164, N);
        w[PadFollBn as usize] = cf(7, 215, N) & !1;
        w[DiffBn as usize] = cf(4, 39, N);
        w[OnBn as usize] = cf(5, 255, N);
        w[OffBn as usize] = cf(4, 1, N);
        w[PixInvBn as usize] = cf(6, 144, N);
        w[PrBp as usize] = cf(2, 58, P);
        w[PrSFBp as usize] = cf(1, 16, P);
        w[RefrBp as usize] = cf(4, 25, P);
        w[ReadoutBufBp as usize] = cf(6, 20, P);
        w[ApsROSFBn as usize] = cf(6, 219, N);
        w[AdcCompBp as usize] = cf(5, 20, P);
        w[ColSelLowBn as usize] = cf(0, 1, N);
        w[DACBufBp as usize] = cf(6, 60, P);
        w[LcolTimeoutBn as usize] = cf(5, 49, N);
        w[AEPdBn as usize] = cf(6, 91, N);
        w[AEPuXBp as usize] = cf(4, 80, P);
        w[AEPuYBp as usize] = cf(7, 152, P);
        w[IFRefrBn as usize] = cf(5, 255, N);
        w[IFThrBn as usize] = cf(5, 255, N);
        w[BiasBuffer as usize] = cf(5, 254, N);
        w[SSP as usize] = SHIFTED_SOURCE_DEFAULT;
        w[SSN as usize] = SHIFTED_SOURCE_DEFAULT;
        Self { words: w }
    }

    /// jAER's DAVIS346 settings (`Davis346red.xml`, coarse converted to wire numbering): the
    /// biases jAER loads at start, the paper's "default parameters" baseline.
    pub const fn jaer_defaults() -> Self {
        use BiasAddress::*;
        use Sex::{N, P};
        let mut s = Self::libcaer_defaults();
        s.words[DiffBn as usize] = cf(4, 138, N);
        s.words[OnBn as usize] = cf(6, 45, N);
        s.words[OffBn as usize] = cf(2, 225, N);
        s.words[PrBp as usize] = cf(2, 6, P);
        s.words[PrSFBp as usize] = cf(0, 2, P);
        s.words[PixInvBn as usize] = cf(5, 129, N);
        s.words[PadFollBn as usize] = cf(7, 215, N);
        s.words[AdcRefHigh as usize] = vdac(30, 7);
        s
    }

    /// The paper's initial biases on top of jAER's defaults: PrBp 44.16 pA (1, 119), PrSFBp
    /// 1.48 pA (0, 32), OnBn 762.89 nA (6, 63), OffBn 498.62 pA (2, 168). RefrBp and DiffBn stay
    /// at jAER's values, as in the paper's set-up, where the controller first sets RefrBp when
    /// window 1 closes.
    pub const fn paper_initial() -> Self {
        use BiasAddress::*;
        use Sex::{N, P};
        let mut s = Self::jaer_defaults();
        s.words[PrBp as usize] = cf(1, 119, P);
        s.words[PrSFBp as usize] = cf(0, 32, P);
        s.words[OnBn as usize] = cf(6, 63, N);
        s.words[OffBn as usize] = cf(2, 168, N);
        s
    }

    /// The word held for `bias`.
    #[inline]
    pub const fn word(&self, bias: BiasAddress) -> u16 {
        self.words[bias as usize]
    }

    /// Sets `bias` to `word` after checking that the word is legal for that bias.
    pub fn set_word(&mut self, bias: BiasAddress, word: u16) -> Result<(), BiasError> {
        BiasValue::decode(bias, word)?;
        self.words[bias as usize] = word;
        Ok(())
    }

    /// The decoded value of `bias`. Words enter a set only through checked paths, so this is
    /// infallible.
    pub fn value(&self, bias: BiasAddress) -> BiasValue {
        match BiasValue::decode(bias, self.word(bias)) {
            Ok(v) => v,
            // Unreachable by construction: every constructor and `set_word` validate.
            Err(_) => BiasValue::CoarseFine(CoarseFine {
                coarse: 0,
                fine: 0,
                enabled: false,
                sex: Sex::N,
                bias_type: super::BiasType::Normal,
                current_level: super::CurrentLevel::Normal,
            }),
        }
    }

    /// The coarse/fine setting of a current bias, `None` for VDAC and shifted-source biases.
    pub fn coarse_fine(&self, bias: BiasAddress) -> Option<CoarseFine> {
        match self.value(bias) {
            BiasValue::CoarseFine(c) => Some(c),
            _ => None,
        }
    }

    /// Sets a current bias; refuses a VDAC/shifted-source address or a setting of the wrong sex.
    pub fn set_coarse_fine(
        &mut self,
        bias: BiasAddress,
        value: CoarseFine,
    ) -> Result<(), BiasError> {
        if !matches!(bias.kind(), BiasKind::CoarseFine(_)) {
            return Err(BiasError::NotACurrentBias(bias));
        }
        self.set_word(bias, value.to_word())
    }

    /// Programmed current of a current bias in amperes (0 when disabled), `None` for the others.
    pub fn current_amperes(&self, bias: BiasAddress, model: CurrentModel) -> Option<f64> {
        self.coarse_fine(bias).map(|c| {
            if c.enabled {
                c.current_amperes(model)
            } else {
                0.0
            }
        })
    }

    /// Every bias with its word, in address order.
    pub fn iter(&self) -> impl Iterator<Item = (BiasAddress, u16)> + '_ {
        BiasAddress::ALL.into_iter().map(|b| (b, self.word(b)))
    }

    /// The biases whose words differ from `other`'s, in address order.
    pub fn diff<'a>(&'a self, other: &'a BiasSet) -> impl Iterator<Item = (BiasAddress, u16)> + 'a {
        self.iter().filter(|&(b, w)| other.word(b) != w)
    }
}

impl Default for BiasSet {
    /// jAER's defaults, the biases a freshly started camera runs with in the paper.
    fn default() -> Self {
        Self::jaer_defaults()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use BiasAddress::*;

    #[test]
    fn libcaer_words_match_reference_table() {
        let s = BiasSet::libcaer_defaults();
        let expect = [
            (ApsOverflowLevel, 0x019B),
            (ApsCas, 0x0195),
            (AdcRefHigh, 0x01E0),
            (AdcRefLow, 0x01C1),
            (AdcTestVoltage, 0x01D5),
            (LocalBufBn, 0x5A4F),
            (PadFollBn, 0x7D7E),
            (DiffBn, 0x427F),
            (OnBn, 0x5FFF),
            (OffBn, 0x401F),
            (PixInvBn, 0x690F),
            (PrBp, 0x23AD),
            (PrSFBp, 0x110D),
            (RefrBp, 0x419D),
            (ReadoutBufBp, 0x614D),
            (ApsROSFBn, 0x6DBF),
            (AdcCompBp, 0x514D),
            (ColSelLowBn, 0x001F),
            (DACBufBp, 0x63CD),
            (LcolTimeoutBn, 0x531F),
            (AEPdBn, 0x65BF),
            (AEPuXBp, 0x450D),
            (AEPuYBp, 0x798D),
            (IFRefrBn, 0x5FFF),
            (IFThrBn, 0x5FFF),
            (BiasBuffer, 0x5FEF),
            (SSP, 0x8410),
            (SSN, 0x8410),
        ];
        assert_eq!(expect.len(), BiasAddress::ALL.len());
        for (b, w) in expect {
            assert_eq!(s.word(b), w, "{b}: {:#06x} != {w:#06x}", s.word(b));
        }
    }

    #[test]
    fn jaer_words_match_reference_table() {
        let s = BiasSet::jaer_defaults();
        let expect = [
            (DiffBn, 0x48AF),
            (OnBn, 0x62DF),
            (OffBn, 0x2E1F),
            (PrBp, 0x206D),
            (PrSFBp, 0x002D),
            (PixInvBn, 0x581F),
            (PadFollBn, 0x7D7F),
            (AdcRefHigh, 0x01DE),
        ];
        for (b, w) in expect {
            assert_eq!(s.word(b), w, "{b}");
        }
        let changed: Vec<_> = s
            .diff(&BiasSet::libcaer_defaults())
            .map(|(b, _)| b)
            .collect();
        assert_eq!(changed.len(), expect.len());
        assert_eq!(s.word(RefrBp), 0x419D);
    }

    #[test]
    fn paper_initial_set() {
        let s = BiasSet::paper_initial();
        assert_eq!(s.word(PrBp), 0x177D);
        assert_eq!(s.word(PrSFBp), 0x020D);
        assert_eq!(s.word(OnBn), 0x63FF);
        assert_eq!(s.word(OffBn), 0x2A8F);
        assert_eq!(s.word(RefrBp), 0x419D);
        let m = CurrentModel::Jaer;
        let pr = s.current_amperes(PrBp, m).unwrap();
        assert!((pr - 44.16e-12).abs() / 44.16e-12 < 0.005);
        let on = s.current_amperes(OnBn, m).unwrap();
        assert!((on - 762.89e-9).abs() / 762.89e-9 < 0.005);
        assert_eq!(s.current_amperes(ApsCas, m), None);
    }

    #[test]
    fn every_named_set_is_legal() {
        for n in [
            NamedBiasSet::Libcaer,
            NamedBiasSet::Jaer,
            NamedBiasSet::PaperInit,
        ] {
            let s = n.biases();
            for (b, w) in s.iter() {
                assert!(BiasValue::decode(b, w).is_ok(), "{n} {b} {w:#06x}");
            }
            assert_eq!(n.name().parse::<NamedBiasSet>().unwrap(), n);
        }
        assert!("nope".parse::<NamedBiasSet>().is_err());
    }

    #[test]
    fn set_checks_words() {
        let mut s = BiasSet::default();
        assert!(s.set_word(RefrBp, 0x419F).is_err(), "N word for a P bias");
        assert_eq!(s.word(RefrBp), 0x419D, "failed set leaves the word");
        let cf = CoarseFine::new(4, 30, Sex::P).unwrap();
        s.set_coarse_fine(RefrBp, cf).unwrap();
        assert_eq!(s.word(RefrBp), 0x41ED);
        assert_eq!(s.coarse_fine(RefrBp), Some(cf));
        assert_eq!(
            s.set_coarse_fine(ApsCas, cf),
            Err(BiasError::NotACurrentBias(ApsCas))
        );
        assert_eq!(
            s.current_amperes(PadFollBn, CurrentModel::Jaer)
                .map(|a| a > 0.0),
            Some(true)
        );
        assert_eq!(
            BiasSet::libcaer_defaults().current_amperes(PadFollBn, CurrentModel::Jaer),
            Some(0.0)
        );
    }
}

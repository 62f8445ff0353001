//! The DAVIS346 bias addresses (module 5, params < 128) and what kind of generator each one is.

use core::fmt;
use core::str::FromStr;

use super::BiasError;

/// Transistor type of a current bias: N-type sinks, P-type sources (bit 1 of a coarse/fine word).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Sex {
    /// N-type (word bit 1 = 1).
    N,
    /// P-type (word bit 1 = 0).
    P,
}

/// Which of the three bias-word formats an address takes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BiasKind {
    /// 6-bit voltage DAC with a 3-bit buffer current ([`super::Vdac`]).
    Vdac,
    /// Coarse/fine current generator ([`super::CoarseFine`]) of the given sex.
    CoarseFine(Sex),
    /// Shifted-source reference ([`super::ShiftedSource`]) of the given sex.
    ShiftedSource(Sex),
}

macro_rules! bias_addresses {
    ($( $(#[$doc:meta])* $name:ident = $addr:literal, $kind:expr; )*) => {
        /// A DAVIS346 bias: its name as in libcaer/jAER and its parameter address in module 5.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        #[repr(u8)]
        #[allow(clippy::upper_case_acronyms)]
        pub enum BiasAddress {
            $( $(#[$doc])* $name = $addr, )*
        }

        impl BiasAddress {
            /// Every DAVIS346 bias, in address order (the order libcaer sends defaults in).
            pub const ALL: [BiasAddress; 28] = [ $( BiasAddress::$name, )* ];

            /// The bias at parameter address `addr`, if the DAVIS346 has one there.
            pub const fn from_addr(addr: u8) -> Option<Self> {
                match addr {
                    $( $addr => Some(BiasAddress::$name), )*
                    _ => None,
                }
            }

            /// The bias's name as libcaer and jAER spell it (e.g. `RefrBp`).
            pub const fn name(self) -> &'static str {
                match self {
                    $( BiasAddress::$name => stringify!($name), )*
                }
            }

            /// The word format and transistor sex of this bias.
            pub const fn kind(self) -> BiasKind {
                use BiasKind::*;
                use Sex::*;
                match self {
                    $( BiasAddress::$name => $kind, )*
                }
            }
        }
    };
}

bias_addresses! {
    /// APS overflow level (voltage DAC).
    ApsOverflowLevel = 0, Vdac;
    /// APS cascode (voltage DAC).
    ApsCas = 1, Vdac;
    /// ADC upper reference (voltage DAC).
    AdcRefHigh = 2, Vdac;
    /// ADC lower reference (voltage DAC).
    AdcRefLow = 3, Vdac;
    /// ADC test voltage (voltage DAC).
    AdcTestVoltage = 4, Vdac;
    /// Local buffer.
    LocalBufBn = 8, CoarseFine(N);
    /// Pad follower.
    PadFollBn = 9, CoarseFine(N);
    /// Differencing amplifier; the ON and OFF thresholds are set relative to it.
    DiffBn = 10, CoarseFine(N);
    /// ON threshold: more current, higher θ_ON.
    OnBn = 11, CoarseFine(N);
    /// OFF threshold: more current, *smaller* |θ_OFF|.
    OffBn = 12, CoarseFine(N);
    /// Pixel inverter.
    PixInvBn = 13, CoarseFine(N);
    /// Photoreceptor: part of the pixel bandwidth.
    PrBp = 14, CoarseFine(P);
    /// Photoreceptor source follower: limits the pixel bandwidth (f3dB ∝ I).
    PrSFBp = 15, CoarseFine(P);
    /// Refractory period: more current, shorter refractory period, more events.
    RefrBp = 16, CoarseFine(P);
    /// Readout buffer.
    ReadoutBufBp = 17, CoarseFine(P);
    /// APS readout source follower.
    ApsROSFBn = 18, CoarseFine(N);
    /// ADC comparator.
    AdcCompBp = 19, CoarseFine(P);
    /// Column-select low.
    ColSelLowBn = 20, CoarseFine(N);
    /// DAC buffer.
    DACBufBp = 21, CoarseFine(P);
    /// Column timeout.
    LcolTimeoutBn = 22, CoarseFine(N);
    /// AER pull-down.
    AEPdBn = 23, CoarseFine(N);
    /// AER pull-up, X.
    AEPuXBp = 24, CoarseFine(P);
    /// AER pull-up, Y.
    AEPuYBp = 25, CoarseFine(P);
    /// Integrate-and-fire refractory.
    IFRefrBn = 26, CoarseFine(N);
    /// Integrate-and-fire threshold.
    IFThrBn = 27, CoarseFine(N);
    /// Bias buffer.
    BiasBuffer = 34, CoarseFine(N);
    /// P-type shifted-source reference.
    SSP = 35, ShiftedSource(P);
    /// N-type shifted-source reference.
    SSN = 36, ShiftedSource(N);
}

impl BiasAddress {
    /// Parameter address in module 5.
    #[inline]
    pub const fn addr(self) -> u8 {
        self as u8
    }

    /// The bias named `name`, ignoring ASCII case (`refrbp` finds [`BiasAddress::RefrBp`]).
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL
            .into_iter()
            .find(|b| b.name().eq_ignore_ascii_case(name))
    }
}

impl fmt::Display for BiasAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for BiasAddress {
    type Err = BiasError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::from_name(s).ok_or_else(|| BiasError::UnknownBias(s.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_match_protocol_table() {
        assert_eq!(BiasAddress::DiffBn.addr(), 10);
        assert_eq!(BiasAddress::OnBn.addr(), 11);
        assert_eq!(BiasAddress::OffBn.addr(), 12);
        assert_eq!(BiasAddress::PrBp.addr(), 14);
        assert_eq!(BiasAddress::PrSFBp.addr(), 15);
        assert_eq!(BiasAddress::RefrBp.addr(), 16);
        assert_eq!(BiasAddress::BiasBuffer.addr(), 34);
        assert_eq!(BiasAddress::SSN.addr(), 36);
        assert_eq!(BiasAddress::RefrBp.kind(), BiasKind::CoarseFine(Sex::P));
        assert_eq!(BiasAddress::OnBn.kind(), BiasKind::CoarseFine(Sex::N));
        assert_eq!(BiasAddress::ApsCas.kind(), BiasKind::Vdac);
        assert_eq!(BiasAddress::SSP.kind(), BiasKind::ShiftedSource(Sex::P));
    }

    #[test]
    fn unused_addresses_are_none() {
        for a in [5u8, 6, 7, 28, 29, 30, 31, 32, 33, 37, 127, 255] {
            assert_eq!(BiasAddress::from_addr(a), None, "addr {a}");
        }
        for b in BiasAddress::ALL {
            assert_eq!(BiasAddress::from_addr(b.addr()), Some(b));
        }
    }

    #[test]
    fn names_parse_case_insensitively() {
        assert_eq!(
            "refrbp".parse::<BiasAddress>().unwrap(),
            BiasAddress::RefrBp
        );
        assert_eq!(
            "PrSFBp".parse::<BiasAddress>().unwrap(),
            BiasAddress::PrSFBp
        );
        let err = "Nope".parse::<BiasAddress>().unwrap_err();
        assert_eq!(
            err.to_string(),
            "unknown bias 'Nope' (try `fastslow bias list`)"
        );
    }

    #[test]
    fn all_is_in_address_order() {
        assert!(
            BiasAddress::ALL
                .windows(2)
                .all(|w| w[0].addr() < w[1].addr())
        );
    }
}

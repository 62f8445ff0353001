//! Coarse/fine codes ↔ bias currents in amperes, and the monotonic ladder of all codes.
//!
//! Two published models exist (protocol reference §4.2); they agree to about 0.04 %:
//!
//! - **jAER** (`AddressedIPotCF`): master current 389 nA; coarse current `389 nA · 8^(c − 5)`;
//!   current = coarse current · fine / **256**. The paper's figures follow this model
//!   (e.g. 762.89 nA = 3.1 µA · 63 / 256 for OnBn (6, 63)).
//! - **libcaer** (`caerBiasCoarseFineToCurrent`): coarse table in whole pA
//!   `[11, 94, 756, 6054, 48437, 387500, 3100000, 24800000]`; current = round(table · fine / 255) pA.
//!
//! The inverse picks the smallest coarse range that can hold the current (the best fine
//! resolution) and rounds the fine code. For jAER the inverse here is the exact inverse of its
//! forward law (÷256); jAER's own code multiplies by 255 in the inverse, which would turn the
//! paper's 498.62 pA into fine 167 instead of 168 — a jAER quirk this crate does not reproduce.
//! For libcaer the inverse is libcaer's own: the input is rounded to whole pA first, so 1.48 pA
//! becomes 1 pA and (0, 23).

use super::BiasError;

/// How coarse/fine codes translate to amperes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum CurrentModel {
    /// jAER: 389 nA master current, `fine / 256` (the model of the paper's figures).
    #[default]
    Jaer,
    /// libcaer 3.3.9: whole-pA coarse table, `fine / 255`, rounded to whole pA.
    Libcaer,
}

impl core::str::FromStr for CurrentModel {
    type Err = BiasError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "jaer" => Ok(Self::Jaer),
            "libcaer" => Ok(Self::Libcaer),
            _ => Err(BiasError::UnknownCurrentModel(s.to_owned())),
        }
    }
}

/// jAER's master bias current in amperes (nominal 100 kΩ external resistor).
pub const JAER_MASTER_CURRENT_A: f64 = 389e-9;
/// libcaer's coarse currents in pA, indexed by wire coarse code.
pub const LIBCAER_COARSE_PA: [u32; 8] = [11, 94, 756, 6054, 48437, 387500, 3_100_000, 24_800_000];

impl CurrentModel {
    /// Full-scale current of coarse range `coarse` (0..=7) in amperes, before the fine divider.
    pub fn coarse_current_amperes(self, coarse: u8) -> f64 {
        let c = coarse.min(7);
        match self {
            CurrentModel::Jaer => JAER_MASTER_CURRENT_A * 8f64.powi(c as i32 - 5),
            CurrentModel::Libcaer => LIBCAER_COARSE_PA[c as usize] as f64 * 1e-12,
        }
    }

    /// Current of (`coarse`, `fine`) in amperes; fine 0 is 0 A.
    pub fn current_amperes(self, coarse: u8, fine: u8) -> f64 {
        let c = coarse.min(7);
        match self {
            CurrentModel::Jaer => self.coarse_current_amperes(c) * fine as f64 / 256.0,
            CurrentModel::Libcaer => {
                let pa = (LIBCAER_COARSE_PA[c as usize] as f64 * fine as f64 / 255.0).round();
                pa * 1e-12
            }
        }
    }

    /// Largest current the model can program, in amperes (coarse 7, fine 255).
    pub fn max_current_amperes(self) -> f64 {
        self.current_amperes(7, 255)
    }

    /// The (coarse, fine) pair for `amperes`: the smallest coarse whose fine 255 holds the current,
    /// fine rounded to nearest and clamped to 1..=255. 0 A gives (0, 0).
    pub fn coarse_fine_for(self, amperes: f64) -> Result<(u8, u8), BiasError> {
        if !amperes.is_finite() || amperes < 0.0 {
            return Err(BiasError::CurrentOutOfRange(amperes));
        }
        match self {
            CurrentModel::Jaer => {
                if amperes == 0.0 {
                    return Ok((0, 0));
                }
                // Half a fine step of headroom so a value that rounds to (7, 255) is accepted.
                let top = self.coarse_current_amperes(7) * 255.5 / 256.0;
                if amperes > top {
                    return Err(BiasError::CurrentOutOfRange(amperes));
                }
                let coarse = (0..=7u8)
                    .find(|&c| amperes <= self.coarse_current_amperes(c) * 255.0 / 256.0)
                    .unwrap_or(7);
                let fine = (amperes / self.coarse_current_amperes(coarse) * 256.0).round();
                Ok((coarse, fine.clamp(1.0, 255.0) as u8))
            }
            CurrentModel::Libcaer => {
                let pa = (amperes * 1e12).round();
                if pa > LIBCAER_COARSE_PA[7] as f64 + 0.5 {
                    return Err(BiasError::CurrentOutOfRange(amperes));
                }
                let pa = pa as u32;
                if pa == 0 {
                    return Ok((0, 0));
                }
                let coarse = (0..=7u8)
                    .find(|&c| pa <= LIBCAER_COARSE_PA[c as usize])
                    .unwrap_or(7);
                let table = LIBCAER_COARSE_PA[coarse as usize] as f64;
                let fine = (255.0 * pa as f64 / table).round();
                Ok((coarse, fine.clamp(1.0, 255.0) as u8))
            }
        }
    }
}

/// Number of rungs of the ladder: 0 (off) plus every enabled (coarse, fine ≥ 1) pair.
pub const LADDER_LEN: usize = 1 + 8 * 255;

/// Position of (`coarse`, `fine`) on the ladder of all 2,040 enabled codes sorted by current
/// (ties such as (3, 32) = (4, 4) ordered lower coarse first; rung 0 = fine 0, off).
///
/// Larger index = more current, one rung = the smallest current step available there. Used for
/// slew limits counted in codes. Anchors (pixel-model reference §6.6): (4, 4) → 801,
/// (4, 25) → 993, (4, 57) → 1084.
pub const fn ladder_index(coarse: u8, fine: u8) -> u16 {
    if fine == 0 {
        return 0;
    }
    let c = if coarse > 7 { 7 } else { coarse };
    // Currents are exactly proportional to fine · 8^coarse, so integers order them exactly.
    let value = (fine as u32) << (3 * c as u32);
    let mut below = 0u32;
    let mut other = 0u32;
    while other < 8 {
        let unit = 1u32 << (3 * other);
        // Fine codes f ≥ 1 of range `other` with f · unit < value, or equal with lower coarse.
        let strictly = (value - 1) / unit;
        let mut n = if strictly > 255 { 255 } else { strictly };
        if other < c as u32 && value.is_multiple_of(unit) && value / unit <= 255 {
            n += 1;
        }
        below += n;
        other += 1;
    }
    (below + 1) as u16
}

const LADDER: [(u8, u8); LADDER_LEN] = build_ladder();

const fn build_ladder() -> [(u8, u8); LADDER_LEN] {
    let mut table = [(0u8, 0u8); LADDER_LEN];
    let mut c = 0u8;
    while c < 8 {
        let mut f = 1u16;
        while f <= 255 {
            table[ladder_index(c, f as u8) as usize] = (c, f as u8);
            f += 1;
        }
        c += 1;
    }
    table
}

/// The (coarse, fine) pair at ladder rung `index` (clamped to the top rung); rung 0 is (0, 0).
pub const fn ladder_rung(index: u16) -> (u8, u8) {
    let i = if index as usize >= LADDER_LEN {
        LADDER_LEN - 1
    } else {
        index as usize
    };
    LADDER[i]
}

/// Parses a current such as `44.16pA`, `10.25 nA`, `1e-9A`, `2uA` or `2µA` into amperes.
/// Units: fA, pA, nA, uA/µA, mA, A (case of the prefix matters: `mA` ≠ `MA`).
pub fn parse_current(text: &str) -> Result<f64, BiasError> {
    let t = text.trim();
    let bad = || BiasError::MalformedCurrent(text.to_owned());
    let number_end = t
        .char_indices()
        .find(|&(i, ch)| {
            !(ch.is_ascii_digit()
                || ch == '.'
                || ch == '+'
                || ch == '-'
                || ((ch == 'e' || ch == 'E')
                    && t[i + 1..]
                        .starts_with(|n: char| n.is_ascii_digit() || n == '-' || n == '+')))
        })
        .map(|(i, _)| i)
        .unwrap_or(t.len());
    let value: f64 = t[..number_end].parse().map_err(|_| bad())?;
    let scale = match t[number_end..].trim() {
        "fA" => 1e-15,
        "pA" => 1e-12,
        "nA" => 1e-9,
        "uA" | "µA" | "μA" => 1e-6,
        "mA" => 1e-3,
        "A" => 1.0,
        _ => return Err(bad()),
    };
    let amperes = value * scale;
    if !amperes.is_finite() || amperes < 0.0 {
        return Err(bad());
    }
    Ok(amperes)
}

/// Formats amperes with an SI prefix and 4 significant digits, e.g. `44.15 pA`, `10.26 nA`.
pub fn format_current(amperes: f64) -> String {
    if amperes == 0.0 {
        return "0 A".to_owned();
    }
    let units = [
        (1e-3, "mA"),
        (1e-6, "µA"),
        (1e-9, "nA"),
        (1e-12, "pA"),
        (1e-15, "fA"),
    ];
    let (scale, unit) = units
        .into_iter()
        .find(|&(s, _)| amperes.abs() >= s)
        .unwrap_or((1e-15, "fA"));
    if amperes.abs() >= 1.0 {
        return format!("{amperes:.4} A");
    }
    let v = amperes / scale;
    let decimals = if v >= 100.0 {
        1
    } else if v >= 10.0 {
        2
    } else {
        3
    };
    format!("{v:.decimals$} {unit}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b
    }

    /// The paper's six quoted currents and the (coarse, fine) of protocol reference §4.3.
    const PAPER: [(f64, (u8, u8)); 6] = [
        (44.16e-12, (1, 119)),
        (1.48e-12, (0, 32)),
        (762.89e-9, (6, 63)),
        (498.62e-12, (2, 168)),
        (759.37e-12, (3, 32)),
        (10.25e-9, (4, 54)),
    ];

    #[test]
    fn paper_currents_map_to_reference_pairs_and_back_within_half_percent() {
        for (amps, pair) in PAPER {
            let got = CurrentModel::Jaer.coarse_fine_for(amps).unwrap();
            assert_eq!(got, pair, "{amps:e} A");
            let back = CurrentModel::Jaer.current_amperes(pair.0, pair.1);
            assert!(rel(back, amps) < 0.005, "{amps:e} A -> {back:e} A");
        }
    }

    #[test]
    fn libcaer_model_matches_its_table_and_quirks() {
        let m = CurrentModel::Libcaer;
        assert_eq!(m.current_amperes(5, 255), 387_500e-12);
        assert!(rel(m.current_amperes(4, 39), 7_408e-12) < 1e-12);
        assert_eq!(m.current_amperes(3, 0), 0.0);
        assert!(rel(m.current_amperes(1, 119), 44e-12) < 1e-12);
        // 1.48 pA rounds to 1 pA first: libcaer cannot ask for fractional pA.
        assert_eq!(m.coarse_fine_for(1.48e-12).unwrap(), (0, 23));
        for (amps, pair) in PAPER.into_iter().filter(|(a, _)| *a > 2e-12) {
            assert_eq!(m.coarse_fine_for(amps).unwrap(), pair, "{amps:e} A");
        }
        assert_eq!(m.coarse_fine_for(0.0).unwrap(), (0, 0));
        assert!(m.coarse_fine_for(25e-6).is_err());
    }

    #[test]
    fn models_agree_within_a_tenth_of_a_percent_above_a_nanoampere() {
        // Below ~1 nA libcaer's whole-pA table and rounding dominate; above it the two ladders
        // are the same to ~0.04 % (389 nA · 64 / 256 vs 24.8 µA / 255).
        for c in 3..=7u8 {
            for f in 1..=255u8 {
                let j = CurrentModel::Jaer.current_amperes(c, f);
                if j < 1e-9 {
                    continue;
                }
                let l = CurrentModel::Libcaer.current_amperes(c, f);
                assert!(rel(j, l) < 1e-3, "({c},{f}) jaer {j:e} libcaer {l:e}");
            }
        }
    }

    #[test]
    fn inverse_is_smallest_coarse_and_round_trips_every_code() {
        for model in [CurrentModel::Jaer, CurrentModel::Libcaer] {
            for c in 0..=7u8 {
                for f in 1..=255u8 {
                    let amps = model.current_amperes(c, f);
                    if amps == 0.0 {
                        continue;
                    }
                    let (c2, f2) = model.coarse_fine_for(amps).unwrap();
                    assert!(c2 <= c, "{model:?} ({c},{f}) -> ({c2},{f2})");
                    let back = model.current_amperes(c2, f2);
                    // Libcaer rounds to whole pA, so tiny currents only round-trip to ±0.5 pA.
                    let tol = if model == CurrentModel::Libcaer {
                        0.5e-12
                    } else {
                        0.0
                    };
                    let step = model.coarse_current_amperes(c2) / 255.0;
                    assert!(
                        (back - amps).abs() <= step / 2.0 + tol + 1e-18,
                        "{model:?} ({c},{f}) {amps:e} -> ({c2},{f2}) {back:e}"
                    );
                }
            }
        }
        assert!(CurrentModel::Jaer.coarse_fine_for(-1e-12).is_err());
        assert!(CurrentModel::Jaer.coarse_fine_for(f64::NAN).is_err());
        assert!(CurrentModel::Jaer.coarse_fine_for(1e-3).is_err());
        assert_eq!(
            CurrentModel::Jaer.coarse_fine_for(CurrentModel::Jaer.max_current_amperes()),
            Ok((7, 255))
        );
    }

    #[test]
    fn ladder_anchors_and_order() {
        assert_eq!(ladder_index(4, 4), 801);
        assert_eq!(ladder_index(4, 25), 993);
        assert_eq!(ladder_index(4, 57), 1084);
        assert_eq!(ladder_index(0, 0), 0);
        assert_eq!(ladder_index(0, 1), 1);
        assert_eq!(ladder_index(7, 255), (LADDER_LEN - 1) as u16);
        // Tie (3,32) = (4,4): lower coarse first.
        assert_eq!(ladder_index(3, 32) + 1, ladder_index(4, 4));
        let mut seen = vec![false; LADDER_LEN];
        for c in 0..8u8 {
            for f in 1..=255u8 {
                let i = ladder_index(c, f) as usize;
                assert!(!seen[i], "rung {i} twice");
                seen[i] = true;
                assert_eq!(ladder_rung(i as u16), (c, f));
            }
        }
        assert!(seen[1..].iter().all(|&s| s));
        for i in 1..LADDER_LEN - 1 {
            let (c0, f0) = ladder_rung(i as u16);
            let (c1, f1) = ladder_rung(i as u16 + 1);
            let a = (f0 as u32) << (3 * c0 as u32);
            let b = (f1 as u32) << (3 * c1 as u32);
            assert!(a <= b, "rung {i}");
        }
        assert_eq!(ladder_rung(9999), (7, 255));
    }

    #[test]
    fn current_text_parses_and_formats() {
        assert!(rel(parse_current("44.16pA").unwrap(), 44.16e-12) < 1e-12);
        assert!(rel(parse_current("10.25 nA").unwrap(), 10.25e-9) < 1e-12);
        assert!(rel(parse_current("2uA").unwrap(), 2e-6) < 1e-12);
        assert!(rel(parse_current("2µA").unwrap(), 2e-6) < 1e-12);
        assert!(rel(parse_current("1e-9A").unwrap(), 1e-9) < 1e-12);
        assert!(rel(parse_current("5e2fA").unwrap(), 5e-13) < 1e-12);
        for bad in ["", "pA", "12", "12 xA", "-3pA", "1..2nA", "nan A"] {
            assert!(parse_current(bad).is_err(), "{bad:?}");
        }
        assert_eq!(format_current(44.15e-12), "44.15 pA");
        assert_eq!(format_current(10.26e-9), "10.26 nA");
        assert_eq!(format_current(765.9e-9), "765.9 nA");
        assert_eq!(format_current(1.484e-12), "1.484 pA");
        assert_eq!(format_current(0.0), "0 A");
    }
}

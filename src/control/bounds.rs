//! Safety bounds on the controlled biases, and the quantisation of currents to legal codes.
//!
//! Every word a controller emits is built here: the device's own word for the bias supplies the
//! sex and mirror flags (so the word is legal for that address), the controller supplies coarse
//! and fine, and the result is clamped into the bias's [`BiasBounds`]. Controllers read the
//! device's current words on every call instead of keeping their own copies, so a bound can never
//! wind up: a step that would leave the bounds is clamped, and the next step starts from the
//! clamped value.

use crate::davis346::bias::{
    BiasAddress, BiasSet, CoarseFine, CurrentModel, LADDER_LEN, ladder_index, ladder_rung,
};

use super::ControlError;

/// The biases the controllers of this module may write.
pub const CONTROLLED: [BiasAddress; 6] = [
    BiasAddress::RefrBp,
    BiasAddress::PrBp,
    BiasAddress::PrSFBp,
    BiasAddress::OnBn,
    BiasAddress::OffBn,
    BiasAddress::DiffBn,
];

/// Inclusive current range one bias may be set to, in amperes (under the controller's
/// [`CurrentModel`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BiasBounds {
    /// Smallest current allowed, A.
    pub min_amperes: f64,
    /// Largest current allowed, A.
    pub max_amperes: f64,
}

impl BiasBounds {
    /// Every enabled code: from one fine step of coarse 0 up to the generator's full scale.
    pub fn full(model: CurrentModel) -> Self {
        Self {
            min_amperes: model.current_amperes(0, 1),
            max_amperes: model.max_current_amperes(),
        }
    }

    /// True when `amperes` is inside the bounds.
    #[inline]
    pub fn contains(&self, amperes: f64) -> bool {
        amperes >= self.min_amperes && amperes <= self.max_amperes
    }
}

/// Per-bias safety bounds for the six controlled biases (RefrBp, PrBp, PrSFBp, OnBn, OffBn,
/// DiffBn).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyBounds {
    bounds: [BiasBounds; 6],
}

impl SafetyBounds {
    /// No restriction beyond "enabled and programmable" (fine ≥ 1).
    pub fn full(model: CurrentModel) -> Self {
        Self {
            bounds: [BiasBounds::full(model); 6],
        }
    }

    /// The bounds with `bias` restricted to `bounds` (ignored for an uncontrolled bias).
    pub fn with(mut self, bias: BiasAddress, bounds: BiasBounds) -> Self {
        if let Some(i) = slot(bias) {
            self.bounds[i] = bounds;
        }
        self
    }

    /// The bounds of `bias`; an uncontrolled bias has the full range.
    pub fn get(&self, bias: BiasAddress, model: CurrentModel) -> BiasBounds {
        slot(bias).map_or(BiasBounds::full(model), |i| self.bounds[i])
    }

    /// Checks that every range is ordered, finite and holds at least one code.
    pub fn validate(&self, model: CurrentModel) -> Result<(), ControlError> {
        for (bias, b) in CONTROLLED.iter().zip(self.bounds.iter()) {
            let ok = b.min_amperes.is_finite()
                && b.max_amperes.is_finite()
                && b.min_amperes >= 0.0
                && b.min_amperes <= b.max_amperes;
            if !ok || lowest_rung_inside(*b, model).is_none() {
                return Err(ControlError::EmptyBounds {
                    bias: *bias,
                    min_amperes: b.min_amperes,
                    max_amperes: b.max_amperes,
                });
            }
        }
        Ok(())
    }
}

fn slot(bias: BiasAddress) -> Option<usize> {
    CONTROLLED.iter().position(|&b| b == bias)
}

/// Current of ladder rung `i` under `model`.
#[inline]
fn rung_current(i: usize, model: CurrentModel) -> f64 {
    let (c, f) = ladder_rung(i as u16);
    model.current_amperes(c, f)
}

/// Lowest enabled ladder rung whose current is inside `b`.
fn lowest_rung_inside(b: BiasBounds, model: CurrentModel) -> Option<usize> {
    let start = model
        .coarse_fine_for(b.min_amperes.min(model.max_current_amperes()))
        .map_or(1, |(c, f)| ladder_index(c, f.max(1)) as usize)
        .max(1);
    // The rounded inverse can land a rung or two either side of the bound.
    let mut i = start.saturating_sub(2).max(1);
    while i < LADDER_LEN && rung_current(i, model) < b.min_amperes {
        i += 1;
    }
    (i < LADDER_LEN && b.contains(rung_current(i, model))).then_some(i)
}

/// Highest ladder rung whose current is inside `b`.
fn highest_rung_inside(b: BiasBounds, model: CurrentModel) -> Option<usize> {
    let start = model
        .coarse_fine_for(b.max_amperes.min(model.max_current_amperes()))
        .map_or(LADDER_LEN - 1, |(c, f)| ladder_index(c, f.max(1)) as usize);
    let mut i = (start + 2).min(LADDER_LEN - 1);
    while i > 1 && rung_current(i, model) > b.max_amperes {
        i -= 1;
    }
    (i >= 1 && b.contains(rung_current(i, model))).then_some(i)
}

/// The fine codes at `coarse` whose currents lie inside `b` (and in 1..=255), if any.
pub fn fine_range_at(coarse: u8, b: BiasBounds, model: CurrentModel) -> Option<(u8, u8)> {
    let lo = (1..=255u8).find(|&f| b.contains(model.current_amperes(coarse, f)))?;
    let hi = (lo..=255u8)
        .rev()
        .find(|&f| b.contains(model.current_amperes(coarse, f)))?;
    Some((lo, hi))
}

/// (`coarse`, `fine`) moved to the nearest code inside `b`: unchanged when inside, else the
/// lowest/highest in-bounds fine at the same coarse, else the nearest in-bounds ladder rung.
pub fn clamp_code(coarse: u8, fine: u8, b: BiasBounds, model: CurrentModel) -> (u8, u8) {
    let amps = model.current_amperes(coarse, fine);
    if fine >= 1 && b.contains(amps) {
        return (coarse, fine);
    }
    if let Some((lo, hi)) = fine_range_at(coarse, b, model) {
        return (coarse, if amps < b.min_amperes { lo } else { hi });
    }
    let rung = if amps < b.min_amperes {
        lowest_rung_inside(b, model)
    } else {
        highest_rung_inside(b, model)
    };
    // Validated bounds always hold a rung; (coarse, 1) is the last resort for unvalidated ones.
    rung.map_or((coarse, fine.max(1)), |i| ladder_rung(i as u16))
}

/// The code nearest to `amperes` inside `b` (re-quantised with `model`).
pub fn code_for_current(amperes: f64, b: BiasBounds, model: CurrentModel) -> (u8, u8) {
    let a = amperes.clamp(
        b.min_amperes,
        b.max_amperes.min(model.max_current_amperes()),
    );
    let (c, f) = model.coarse_fine_for(a).unwrap_or((0, 1));
    clamp_code(c, f.max(1), b, model)
}

/// The word for `bias` at (`coarse`, `fine`), keeping the device word's sex and mirror flags,
/// enabled. `None` for a bias that is not a coarse/fine current bias.
pub fn word_for(device: &BiasSet, bias: BiasAddress, coarse: u8, fine: u8) -> Option<u16> {
    let mut cf: CoarseFine = device.coarse_fine(bias)?;
    cf.coarse = coarse.min(7);
    cf.fine = fine;
    cf.enabled = true;
    Some(cf.to_word())
}

#[cfg(test)]
mod tests {
    use super::*;

    const M: CurrentModel = CurrentModel::Jaer;

    #[test]
    fn full_bounds_validate_and_hold_every_code() {
        let s = SafetyBounds::full(M);
        s.validate(M).unwrap();
        let b = s.get(BiasAddress::RefrBp, M);
        assert!(b.contains(M.current_amperes(0, 1)));
        assert!(b.contains(M.current_amperes(7, 255)));
        assert_eq!(fine_range_at(4, b, M), Some((1, 255)));
    }

    #[test]
    fn empty_or_inverted_bounds_are_refused() {
        let inverted = BiasBounds {
            min_amperes: 2e-9,
            max_amperes: 1e-9,
        };
        let s = SafetyBounds::full(M).with(BiasAddress::OnBn, inverted);
        assert!(matches!(
            s.validate(M),
            Err(ControlError::EmptyBounds {
                bias: BiasAddress::OnBn,
                ..
            })
        ));
        // Between two adjacent rungs: no code fits.
        let a = M.current_amperes(4, 10);
        let gap = BiasBounds {
            min_amperes: a * 1.0001,
            max_amperes: a * 1.0002,
        };
        let s = SafetyBounds::full(M).with(BiasAddress::PrBp, gap);
        assert!(s.validate(M).is_err());
    }

    #[test]
    fn clamp_keeps_coarse_when_it_can() {
        let b = BiasBounds {
            min_amperes: M.current_amperes(4, 4),
            max_amperes: M.current_amperes(4, 54),
        };
        assert_eq!(clamp_code(4, 30, b, M), (4, 30));
        assert_eq!(clamp_code(4, 2, b, M), (4, 4));
        assert_eq!(clamp_code(4, 90, b, M), (4, 54));
        assert_eq!(clamp_code(4, 0, b, M), (4, 4));
        // From another coarse: the nearest code inside, whatever its coarse.
        let (c, f) = clamp_code(7, 200, b, M);
        assert!(b.contains(M.current_amperes(c, f)));
        let (c, f) = clamp_code(0, 3, b, M);
        assert!(b.contains(M.current_amperes(c, f)));
    }

    #[test]
    fn narrow_bounds_across_coarse_ranges() {
        // [40 pA, 50 pA] sits at coarse 1 (unit 0.371 pA).
        let b = BiasBounds {
            min_amperes: 40e-12,
            max_amperes: 50e-12,
        };
        let (c, f) = clamp_code(6, 100, b, M);
        let a = M.current_amperes(c, f);
        assert!(b.contains(a) && a > 49e-12, "{c},{f} {a:e}");
        let (c, f) = clamp_code(0, 1, b, M);
        let a = M.current_amperes(c, f);
        assert!(b.contains(a) && a < 41e-12, "{c},{f} {a:e}");
        let (c, f) = code_for_current(1e-6, b, M);
        assert!(b.contains(M.current_amperes(c, f)));
    }

    #[test]
    fn words_keep_the_device_sex() {
        let d = BiasSet::paper_initial();
        let w = word_for(&d, BiasAddress::RefrBp, 4, 30).unwrap();
        assert_eq!(w, 0x41ED);
        let w = word_for(&d, BiasAddress::OnBn, 6, 58).unwrap();
        assert_eq!(w & 0xF, 0xF);
        assert_eq!(word_for(&d, BiasAddress::ApsCas, 1, 1), None);
    }
}

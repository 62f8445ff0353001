//! The photoreceptor cutoff of a step: τ/h and e^(−h/τ) at a pixel's mean intensity, computed
//! directly (sub-steps, intensities outside the table) or interpolated from [`CutoffTable`].

use wide::f32x8;

use crate::sim::lanes::{ALL_LANES, Lanes};

use super::{LANES, StepParams};

/// τ/h and e^(−h/τ) of 8 pixels whose input goes from `l0` to `l1`: the bias-limited poles
/// (source follower, photoreceptor amplifier) in series with the photocurrent-limited input pole
/// at the mean photocurrent (1/f3dB = 1/f_sf + 1/f_pr + 1/(K_in·I), see
/// [`crate::sim::physics::cutoff_hz`]).
#[inline]
pub(super) fn cutoff(p: &StepParams, l0: f32x8, l1: f32x8) -> (f32x8, f32x8) {
    cutoff_at(p, (l0 + l1) * f32x8::splat(0.5))
}

/// [`cutoff`] at mean log intensity `lm`.
#[inline]
fn cutoff_at(p: &StepParams, lm: f32x8) -> (f32x8, f32x8) {
    let beta = f32x8::splat(p.beta_bias) + f32x8::splat(p.beta_photo) * fast_exp(-lm);
    (beta, fast_exp(-(f32x8::ONE / beta)))
}

/// The cutoff of the standard step (τ/h and e^(−h/τ), see [`cutoff`]) tabulated against log
/// intensity and interpolated linearly: a refresh costs a few loads from a table that stays in
/// L1 instead of two exponentials and a division per group. Nodes are exact (f64); with
/// [`CutoffTable::PER_LN`] nodes per ln unit the interpolation error of the e^(−L) term is below
/// 4e-5 relative (h²/8 for h = 1/64), far below the cutoff's spread across pixels. Rebuilt when the step's bias-dependent constants change.
#[derive(Debug, Clone, Default)]
pub(super) struct CutoffTable {
    /// (β_bias, β_photo) the table was built for.
    key: (f32, f32),
    /// Per node: β, β(next) − β, α, α(next) − α.
    nodes: Vec<[f32; 4]>,
}

impl CutoffTable {
    /// Nodes per ln unit of intensity.
    const PER_LN: f32 = 64.0;
    /// Lowest tabulated log intensity, ln(I / 1 fA) (below the dark current of any light gain).
    const LOG_MIN: f32 = -2.0;
    /// Highest tabulated log intensity (a lamp at the largest light gain allowed).
    const LOG_MAX: f32 = 20.0;

    /// Makes the table match `p`; true if it had to be (re)built.
    pub(super) fn prepare(&mut self, p: &StepParams) -> bool {
        let key = (p.beta_bias, p.beta_photo);
        if key == self.key && !self.nodes.is_empty() {
            return false;
        }
        self.key = key;
        let n = ((Self::LOG_MAX - Self::LOG_MIN) * Self::PER_LN) as usize + 2;
        let at = |i: usize| {
            let l = Self::LOG_MIN as f64 + i as f64 / Self::PER_LN as f64;
            let beta = p.beta_bias as f64 + p.beta_photo as f64 * (-l).exp();
            (beta, (-1.0 / beta).exp())
        };
        self.nodes.clear();
        for i in 0..n {
            let ((b0, a0), (b1, a1)) = (at(i), at(i + 1));
            self.nodes
                .push([b0 as f32, (b1 - b0) as f32, a0 as f32, (a1 - a0) as f32]);
        }
        true
    }

    /// τ/h and e^(−h/τ) of 8 pixels whose input goes from `l0` to `l1` (computed directly where a
    /// lane falls outside the table).
    #[inline(always)]
    pub(super) fn cutoff<V: Lanes>(&self, p: &StepParams, l0: V, l1: V) -> (V, V) {
        self.cutoff_at(p, (l0 + l1) * V::splat(l0.token(), 0.5))
    }

    /// [`CutoffTable::cutoff`] at mean log intensity `lm`.
    #[inline(always)]
    fn cutoff_at<V: Lanes>(&self, p: &StepParams, lm: V) -> (V, V) {
        let t = lm.token();
        let x = (lm - V::splat(t, Self::LOG_MIN)) * V::splat(t, Self::PER_LN);
        let last = self.nodes.len().saturating_sub(1) as f32;
        let inside = x.ge(V::splat(t, 0.0)) & x.lt(V::splat(t, last));
        if inside != ALL_LANES {
            let (b, a) = cutoff_at(p, f32x8::new(lm.to_array()));
            return (V::load(t, &b.to_array()), V::load(t, &a.to_array()));
        }
        let i = x.trunc_int();
        let f = x - V::int_to_float(i);
        if V::HAS_GATHER {
            // Node k's four values start at 4k of the flattened table.
            let flat = self.nodes.as_flattened();
            let k4 = V::int_add(i, i);
            let k4 = V::int_add(k4, k4);
            let at = |field: i32| V::gather(flat, V::int_add(k4, V::int_splat(t, field)));
            let beta = at(1).mul_add(f, at(0));
            let alpha = at(3).mul_add(f, at(2));
            return (beta, alpha);
        }
        let (mut b, mut db, mut a, mut da) =
            ([0f32; LANES], [0f32; LANES], [0f32; LANES], [0f32; LANES]);
        for (lane, &k) in V::int_to_array(i).iter().enumerate() {
            let [nb, ndb, na, nda] = self.nodes.get(k as usize).copied().unwrap_or_default();
            (b[lane], db[lane], a[lane], da[lane]) = (nb, ndb, na, nda);
        }
        let beta = V::load(t, &db).mul_add(f, V::load(t, &b));
        let alpha = V::load(t, &da).mul_add(f, V::load(t, &a));
        (beta, alpha)
    }
}

/// e^x for 8 lanes, relative error < 1e-5 for x in [−87, 88] (0 below): round-to-nearest
/// range reduction to 2^f with |f| ≤ 1/2 and the degree-5 Taylor polynomial of 2^f. About a
/// third of the cost of `f32x8::exp`, whose special-value handling the simulator does not need.
#[inline]
pub fn fast_exp(x: f32x8) -> f32x8 {
    let t =
        x.clamp(f32x8::splat(-87.0), f32x8::splat(88.0)) * f32x8::splat(core::f32::consts::LOG2_E);
    let n = t.round_int();
    let f = t - n.round_float();
    let c = |v: f32| f32x8::splat(v);
    let ln2 = core::f32::consts::LN_2;
    let p = c(ln2.powi(5) / 120.0)
        .mul_add(f, c(ln2.powi(4) / 24.0))
        .mul_add(f, c(ln2.powi(3) / 6.0))
        .mul_add(f, c(ln2 * ln2 / 2.0))
        .mul_add(f, c(ln2))
        .mul_add(f, f32x8::ONE);
    let bits = (n + wide::i32x8::splat(127)) << 23;
    p * wide::bytemuck::cast::<wide::i32x8, f32x8>(bits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::pixel::tests::params;

    #[test]
    fn fast_exp_is_accurate() {
        for k in -2000..2000 {
            let x = k as f32 * 0.04;
            let got = fast_exp(f32x8::splat(x)).to_array()[0];
            let want = x.exp();
            assert!(((got - want) / want).abs() < 1e-5, "{x}: {got} vs {want}");
        }
        assert!(fast_exp(f32x8::splat(-1000.0)).to_array()[0] < 1e-37);
    }

    #[test]
    fn cutoff_table_matches_the_direct_cutoff() {
        let mut t = CutoffTable::default();
        let mut p = params(2000.0, 100.0);
        p.beta_photo = 30.0;
        t.prepare(&p);
        let check = |t: &CutoffTable, p: &StepParams| {
            for k in -300..2200 {
                let l = k as f32 * 0.0097;
                let (l0, l1) = (f32x8::splat(l - 0.003), f32x8::splat(l + 0.003));
                let (bt, at) = t.cutoff(p, l0, l1);
                let (bd, ad) = cutoff(p, l0, l1);
                let (bt, at, bd, ad) = (
                    bt.to_array()[0],
                    at.to_array()[0],
                    bd.to_array()[0],
                    ad.to_array()[0],
                );
                assert!(((bt - bd) / bd).abs() < 4e-5, "β at {l}: {bt} vs {bd}");
                assert!(
                    (at - ad).abs() < 2e-5 * ad.max(1e-3),
                    "α at {l}: {at} vs {ad}"
                );
            }
        };
        check(&t, &p);
        // New biases rebuild it.
        p.beta_bias *= 3.0;
        p.beta_photo *= 0.5;
        t.prepare(&p);
        check(&t, &p);
        // Outside the table: the direct computation.
        let far = f32x8::splat(CutoffTable::LOG_MAX + 5.0);
        assert_eq!(t.cutoff(&p, far, far), cutoff(&p, far, far));
    }
}

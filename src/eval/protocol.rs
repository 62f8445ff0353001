//! What the paper ran: brightness conditions, roles, methods, experiments and the sweep's
//! configuration.

use crate::control::{
    Calibration, Controller, ControllerKind, DEFAULT_SLEW_RUNGS, FastSlow, FastSlowConfig,
};
use crate::sim::Brightness;
use crate::sim::traversal::SpeedProfile;

use super::EvalError;
use super::traversal::PlaceRules;

/// A light level of the paper's aperture settings.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Condition {
    /// Low brightness ("maximum variation" against a high-brightness reference).
    Low,
    /// Medium brightness.
    Medium,
    /// High brightness.
    High,
}

impl Condition {
    /// The paper's column order: low, medium, high.
    pub const ALL: [Condition; 3] = [Condition::Low, Condition::Medium, Condition::High];

    /// The simulator's light level.
    pub fn brightness(self) -> Brightness {
        match self {
            Condition::Low => Brightness::Low,
            Condition::Medium => Brightness::Medium,
            Condition::High => Brightness::High,
        }
    }

    /// "low", "medium" or "high".
    pub fn name(self) -> &'static str {
        match self {
            Condition::Low => "low",
            Condition::Medium => "medium",
            Condition::High => "high",
        }
    }

    /// The condition called `name` ("low", "medium" or "high").
    pub fn from_name(name: &str) -> Option<Condition> {
        Condition::ALL.into_iter().find(|c| c.name() == name)
    }

    /// The dataset's file-name letter: `l`, `m` or `h`.
    pub fn letter(self) -> char {
        match self {
            Condition::Low => 'l',
            Condition::Medium => 'm',
            Condition::High => 'h',
        }
    }
}

/// What a traversal is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Role {
    /// A reference (map) traversal.
    Reference(Condition),
    /// A query traversal.
    Query(Condition),
}

impl Role {
    /// The light level of the traversal.
    pub fn condition(self) -> Condition {
        match self {
            Role::Reference(c) | Role::Query(c) => c,
        }
    }

    /// A distinct number per role, mixed into the nuisance seed.
    fn salt(self) -> u64 {
        let c = self.condition() as u64;
        match self {
            Role::Reference(_) => 10 + c,
            Role::Query(_) => 20 + c,
        }
    }

    /// "ref-high", "qry-low", …
    pub fn name(self) -> String {
        match self {
            Role::Reference(c) => format!("ref-{}", c.name()),
            Role::Query(c) => format!("qry-{}", c.name()),
        }
    }

    /// The role called `name` (see [`Role::name`]).
    pub fn from_name(name: &str) -> Option<Role> {
        if let Some(c) = name.strip_prefix("ref-") {
            Condition::from_name(c).map(Role::Reference)
        } else {
            Condition::from_name(name.strip_prefix("qry-")?).map(Role::Query)
        }
    }
}

/// How a method's controller is made.
#[derive(Debug, Clone, PartialEq)]
pub enum MethodSpec {
    /// A named preset.
    Preset(ControllerKind),
    /// A fast-and-slow configuration (the extensions).
    FastSlow(Box<FastSlowConfig>),
}

/// One column of a table: a label, the controller behind it and the simulator's shot noise.
#[derive(Debug, Clone, PartialEq)]
pub struct Method {
    /// Column label, e.g. "Default", "Ours", "n7".
    pub label: String,
    /// The controller.
    pub spec: MethodSpec,
    /// Photoreceptor shot noise on in this method's traversals (false: the noise-off
    /// experiment; leak and hot pixels stay). [`EvalConfig::shot_noise`] off overrides it.
    pub shot_noise: bool,
}

/// Suffix of the [`Method::key`] of a method run without shot noise.
pub const NO_SHOT_NOISE_SUFFIX: &str = "+noshot";

impl Method {
    /// A preset under `label`, with shot noise.
    pub fn preset(label: &str, kind: ControllerKind) -> Self {
        Self {
            label: label.into(),
            spec: MethodSpec::Preset(kind),
            shot_noise: true,
        }
    }

    /// A fast-and-slow configuration under `label`, with shot noise.
    pub fn fast_slow(label: &str, config: FastSlowConfig) -> Self {
        Self {
            label: label.into(),
            spec: MethodSpec::FastSlow(Box::new(config)),
            shot_noise: true,
        }
    }

    /// The same method with shot noise off: its key gains [`NO_SHOT_NOISE_SUFFIX`], so its
    /// traversals and scores are stored apart from the noisy ones.
    pub fn without_shot_noise(mut self) -> Self {
        self.shot_noise = false;
        self
    }

    /// Builds a fresh controller.
    pub fn build(&self) -> Result<Box<dyn Controller + Send>, EvalError> {
        Ok(match &self.spec {
            MethodSpec::Preset(kind) => kind.build(None)?,
            MethodSpec::FastSlow(config) => Box::new(FastSlow::new((**config).clone())?),
        })
    }

    /// Identity of the controller behind the label: methods with equal keys drive identical
    /// traversals (the ablations' "n5" and "fast+slow" are the tables' "Ours"), so they run once.
    /// A method without shot noise has the key of its noisy twin plus [`NO_SHOT_NOISE_SUFFIX`]
    /// (e.g. "default+noshot").
    pub fn key(&self) -> String {
        let base: String = match &self.spec {
            MethodSpec::Preset(ControllerKind::FastSlowN(5)) => "fast-slow".into(),
            MethodSpec::Preset(kind) => kind.name(),
            MethodSpec::FastSlow(config) => config.name.into(),
        };
        if self.shot_noise {
            base
        } else {
            base + NO_SHOT_NOISE_SUFFIX
        }
    }
}

/// One of the paper's experiments (or ours).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Experiment {
    /// Tables I and II: Default, PxBw, RfPr, PxTh and Ours against high and low references.
    Tables,
    /// Fig. 10 left: N ∈ {2, 5, 7, 10}.
    AblationN,
    /// Fig. 10 right: constant, fast, slow, fast + slow.
    AblationComponents,
    /// Our extensions of the controller: slew limit, calibration, both plus the undercount rule.
    Extensions,
    /// The tables' methods with the simulator's shot noise off (leak and hot pixels stay),
    /// high and low references against low and high queries: does a method's gain over
    /// Default come from the noise events it suppresses or from signal events?
    NoiseOff,
}

impl Experiment {
    /// Every experiment, in report order.
    pub const ALL: [Experiment; 5] = [
        Experiment::Tables,
        Experiment::AblationN,
        Experiment::AblationComponents,
        Experiment::Extensions,
        Experiment::NoiseOff,
    ];

    /// Short name (CLI, file names).
    pub fn name(self) -> &'static str {
        match self {
            Experiment::Tables => "tables",
            Experiment::AblationN => "ablation-n",
            Experiment::AblationComponents => "ablation-components",
            Experiment::Extensions => "extensions",
            Experiment::NoiseOff => "noise-off",
        }
    }

    /// The experiment called `name` (see [`Experiment::name`]).
    pub fn from_name(name: &str) -> Option<Experiment> {
        Experiment::ALL.into_iter().find(|e| e.name() == name)
    }

    /// The methods of Tables I–II, in column order: one line per column. The three jAER
    /// baselines run twice, under jAER's own band (1e5–1e6 events/s, hysteresis 1.3) and under
    /// the paper's (5e5–2.5e6, the "-paper" columns): the paper does not state which band it
    /// gave them.
    pub fn table_methods() -> Vec<Method> {
        use ControllerKind as K;
        vec![
            Method::preset("Default", K::Default),
            Method::preset("PxBw", K::PxBw),
            Method::preset("RfPr", K::RfPr),
            Method::preset("PxTh", K::PxTh),
            Method::preset("PxBw-paper", K::PxBwPaperBand),
            Method::preset("RfPr-paper", K::RfPrPaperBand),
            Method::preset("PxTh-paper", K::PxThPaperBand),
            Method::preset("Ours", K::FastSlow),
        ]
    }

    /// The methods compared, in column order.
    pub fn methods(self) -> Vec<Method> {
        use ControllerKind as K;
        match self {
            Experiment::Tables => Self::table_methods(),
            Experiment::NoiseOff => Self::table_methods()
                .into_iter()
                .map(Method::without_shot_noise)
                .collect(),
            Experiment::AblationN => [2, 5, 7, 10]
                .map(|n| Method::preset(&format!("N={n}"), K::FastSlowN(n)))
                .to_vec(),
            Experiment::AblationComponents => vec![
                Method::preset("constant", K::Constant),
                Method::preset("fast", K::Fast),
                Method::preset("slow", K::Slow),
                Method::preset("fast+slow", K::FastSlow),
            ],
            Experiment::Extensions => {
                let mut slew = FastSlowConfig::paper();
                slew.name = "fast-slow+slew";
                slew.slew_limit_rungs = Some(DEFAULT_SLEW_RUNGS);
                let mut calibrated = FastSlowConfig::paper();
                calibrated.name = "fast-slow+calibration";
                calibrated.calibration = Some(Calibration::default());
                vec![
                    Method::preset("paper", K::FastSlow),
                    Method::fast_slow("+slew", slew),
                    Method::fast_slow("+calibration", calibrated),
                    Method::preset("robust", K::FastSlowRobust),
                ]
            }
        }
    }

    /// The reference conditions: high and low for the tables and the noise-off experiment,
    /// high for the rest (as the paper's Fig. 10).
    pub fn references(self) -> &'static [Condition] {
        match self {
            Experiment::Tables | Experiment::NoiseOff => &[Condition::High, Condition::Low],
            _ => &[Condition::High],
        }
    }

    /// The query conditions: low and high for the noise-off experiment (the cross-brightness
    /// pairs and their same-brightness counterparts), all three for the rest.
    pub fn queries(self) -> &'static [Condition] {
        match self {
            Experiment::NoiseOff => &[Condition::Low, Condition::High],
            _ => &Condition::ALL,
        }
    }

    /// The (reference, query) pairs scored: every reference against every query.
    pub fn pairs(self) -> Vec<(Condition, Condition)> {
        self.references()
            .iter()
            .flat_map(|&r| self.queries().iter().map(move |&q| (r, q)))
            .collect()
    }

    /// The roles one repetition of one method needs.
    pub fn roles(self) -> Vec<Role> {
        let mut roles: Vec<Role> = self
            .references()
            .iter()
            .map(|&c| Role::Reference(c))
            .collect();
        roles.extend(self.queries().iter().map(|&c| Role::Query(c)));
        roles
    }

    /// Repetitions under `config`.
    pub fn repetitions(self, config: &EvalConfig) -> usize {
        match self {
            Experiment::Tables => config.repetitions,
            _ => config.ablation_repetitions,
        }
    }
}

/// Everything that defines an evaluation run.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalConfig {
    /// The corridor (same world for every traversal).
    pub world_seed: u64,
    /// The physical camera (threshold mismatch, hot pixels): one camera for every traversal.
    pub sensor_seed: u64,
    /// Base of the nuisance seeds (speed profile, lateral offset, flicker, noise).
    pub nuisance_seed: u64,
    /// Route length, metres.
    pub route_m: f64,
    /// Nominal speed, m/s.
    pub speed_mps: f64,
    /// How the speed varies (stops included by default).
    pub speed_profile: SpeedProfile,
    /// Simulator integration step, µs.
    pub step_us: u32,
    /// Closed-loop chunk (bias-write latency bound), µs.
    pub chunk_us: u64,
    /// Repetitions of the tables (paper: 5).
    pub repetitions: usize,
    /// Repetitions of the ablations and extensions (paper: 3).
    pub ablation_repetitions: usize,
    /// Which experiments to run.
    pub experiments: Vec<Experiment>,
    /// Frames → places.
    pub rules: PlaceRules,
    /// Ground-truth tolerance, metres (strict `<`; paper: 5).
    pub tolerance_m: f64,
    /// Sequence length of the SeqSLAM-style extension, frames.
    pub sequence_length: usize,
    /// Photoreceptor shot noise in the simulator (true by default; false turns it off in every
    /// traversal, leak and hot pixels stay).
    pub shot_noise: bool,
    /// Worker threads (0 = every core). Does not change any result.
    pub workers: usize,
}

impl EvalConfig {
    /// The paper's protocol: a 100 m route through the corridor at 1 m/s with stops, the first
    /// 200 places of every traversal dropped (the reference's 13 s of 66 ms frames), 5
    /// repetitions of the tables and 3 of the ablations, the extensions and the noise-off
    /// experiment, every experiment selected, shot noise on.
    pub fn standard() -> Self {
        let rules = PlaceRules {
            drop_leading: crate::vpr::REFERENCE_DROPPED_LEADING_DESCRIPTORS,
            ..PlaceRules::default()
        };
        Self {
            world_seed: 1,
            sensor_seed: 346,
            nuisance_seed: 2024,
            route_m: 100.0,
            speed_mps: 1.0,
            speed_profile: SpeedProfile::Varied,
            step_us: 2000,
            chunk_us: 10_000,
            repetitions: 5,
            ablation_repetitions: 3,
            experiments: Experiment::ALL.to_vec(),
            rules,
            tolerance_m: crate::vpr::DEFAULT_TOLERANCE_M,
            sequence_length: 10,
            shot_noise: true,
            workers: 0,
        }
    }

    /// A reduced run for tests and smoke checks (two to three minutes on two cores): every
    /// experiment once, on a 5 m stretch at constant speed with a 5 ms simulator step; 10
    /// leading places dropped, the standard's 200 places per 100 m scaled to the 5 m route,
    /// and a 1 m ground-truth tolerance (the paper's 5 m would put every place of a 5 m route
    /// within tolerance of every other: chance 1). Its numbers exercise the code and show
    /// matching above chance (about 0.4 with 1 m on 5 m); they estimate nothing of the paper's.
    pub fn quick() -> Self {
        let mut c = Self::standard();
        c.route_m = 5.0;
        c.tolerance_m = 1.0;
        c.speed_profile = SpeedProfile::Constant;
        c.step_us = 5000;
        c.repetitions = 1;
        c.ablation_repetitions = 1;
        c.rules.drop_leading = 10;
        c.sequence_length = 5;
        c
    }

    /// Checks ranges; the error names the field.
    pub fn validate(&self) -> Result<(), EvalError> {
        let bad = |what: String| Err(EvalError::Config(what));
        if !(self.route_m.is_finite() && self.route_m > 0.0 && self.route_m <= 1000.0) {
            return bad(format!(
                "route_m must be in (0, 1000], got {}",
                self.route_m
            ));
        }
        if !(self.speed_mps.is_finite() && self.speed_mps > 0.0 && self.speed_mps <= 20.0) {
            return bad(format!(
                "speed_mps must be in (0, 20], got {}",
                self.speed_mps
            ));
        }
        if self.repetitions == 0 || self.repetitions > 100 {
            return bad(format!(
                "repetitions must be 1..=100, got {}",
                self.repetitions
            ));
        }
        if self.ablation_repetitions > 100 {
            return bad(format!(
                "ablation repetitions must be 0..=100, got {}",
                self.ablation_repetitions
            ));
        }
        if !(self.tolerance_m.is_finite() && self.tolerance_m > 0.0) {
            return bad(format!("tolerance_m must be > 0, got {}", self.tolerance_m));
        }
        if self.experiments.is_empty() {
            return bad("no experiment selected".into());
        }
        Ok(())
    }

    /// The nuisance seed of repetition `rep` (0-based) in `role`: shared by every method.
    pub fn traversal_seed(&self, rep: usize, role: Role) -> u64 {
        let mut z = self
            .nuisance_seed
            .wrapping_mul(0x9E37_79B9_7F4A_7C15)
            .wrapping_add((rep as u64) << 8 | role.salt());
        // splitmix64 finaliser: neighbouring (rep, role) pairs get unrelated seeds.
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_differ_per_role_and_repetition_but_not_per_method() {
        let c = EvalConfig::standard();
        let mut seen = std::collections::HashSet::new();
        for rep in 0..5 {
            for role in Experiment::Tables.roles() {
                assert!(seen.insert(c.traversal_seed(rep, role)), "{rep} {role:?}");
            }
        }
        assert_eq!(seen.len(), 25);
    }

    #[test]
    fn ablation_n5_and_fast_slow_share_a_key_with_ours() {
        let ours = &Experiment::Tables.methods()[7];
        let n5 = &Experiment::AblationN.methods()[1];
        let fs = &Experiment::AblationComponents.methods()[3];
        assert_eq!(ours.key(), n5.key());
        assert_eq!(ours.key(), fs.key());
        let keys: std::collections::HashSet<String> = Experiment::ALL
            .iter()
            .flat_map(|e| e.methods())
            .map(|m| m.key())
            .collect();
        // 8 table methods + n2, n7, n10 + constant, fast, slow + slew, calibration, robust,
        // and the table methods again without shot noise.
        assert_eq!(keys.len(), 17 + 8);
        let quiet: Vec<String> = Experiment::NoiseOff
            .methods()
            .iter()
            .map(|m| m.key())
            .collect();
        assert_eq!(quiet[0], "default+noshot");
        assert!(quiet.iter().all(|k| k.ends_with(NO_SHOT_NOISE_SUFFIX)));
        assert_eq!(Experiment::NoiseOff.roles().len(), 4);
        assert_eq!(Experiment::NoiseOff.pairs().len(), 4);
        assert_eq!(Experiment::Tables.pairs().len(), 6);
        for e in Experiment::ALL {
            assert_eq!(Experiment::from_name(e.name()), Some(e));
        }
    }

    #[test]
    fn every_method_builds_and_bad_configs_are_named() {
        for e in Experiment::ALL {
            for m in e.methods() {
                m.build().unwrap();
            }
        }
        let mut c = EvalConfig::quick();
        c.route_m = -1.0;
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("route_m"), "{e}");
        assert!(EvalConfig::standard().validate().is_ok());
    }
}

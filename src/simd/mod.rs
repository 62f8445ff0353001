//! The crate's one SIMD layer: which instruction sets exist ([`Isa`]), the one CPU detection,
//! the capability tokens that only detection can mint ([`Avx2`], [`Avx512`], [`Avx512Vnni`]),
//! an ISA choice resolved against the running CPU ([`Dispatch`]), the names reports use, and
//! the one kernel-coverage summary ([`coverage_summary`]), and the `FASTSLOW_ISA` override
//! ([`ISA_ENV`], [`selection`]).
//!
//! The VPR kernels (`vpr::kernels::Kernels`) and the simulator's pixel pass resolve their
//! [`Dispatch`] once, when the object that runs them is built, and keep it; nothing else in a
//! public signature names an instruction set.
//!
//! # Definitions
//!
//! - **AVX2**: the CPU reports `avx2` (which implies AVX). Every AVX2 kernel is compiled with
//!   `#[target_feature(enable = "avx2")]` and nothing more.
//! - **AVX-512**: the CPU reports `avx512f`, `avx512bw`, `avx512dq`, `avx512vl` and `fma` (the
//!   union of what the AVX-512 kernels are compiled with) and AVX2 (which the AVX-512 choice
//!   also runs, for kernels without an AVX-512 version).
//! - **AVX-512 VNNI**: AVX-512 as above and `avx512vnni` (the two-reference u8 SAD kernel).
//!
//! # Soundness
//!
//! A token is a zero-sized value whose only constructor runs the detection above, so holding
//! one proves that the running CPU has its features. Code that executes AVX2 or AVX-512
//! instructions — the intrinsic kernels, the simulator's lane types — requires the token, and
//! that is the safety argument of its `unsafe` blocks.
//!
//! # The portable choice
//!
//! [`Isa::Portable`] is the `wide` crate, whose instruction set is fixed **at compile time**:
//! SSE2 on a default x86-64 build, NEON on aarch64, AVX2 with `RUSTFLAGS="-C target-cpu=native"`
//! on an AVX2 machine. [`Isa::name`] says which.
//!
//! # Choosing the kernels: `FASTSLOW_ISA`
//!
//! Every object that resolves its kernels by detection ([`Isa::detect`], [`Dispatch::detect`])
//! takes the environment variable [`ISA_ENV`] (`FASTSLOW_ISA=scalar|portable|avx2|avx512`) into
//! account, read once per process: the choice is capped at what the CPU has, so asking for more
//! than it has runs the best it has, with a one-line warning on stderr, and never executes an
//! instruction the CPU lacks. A value naming no instruction set is warned about and ignored
//! (the `fastslow` command refuses it with an error). Unset or empty: the fastest the CPU has.
//! Explicit choices (`with_isa`, `set_isa`) are not affected.

/// An instruction set the kernels are written for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Isa {
    /// Plain scalar loops: the VPR kernels' reference definitions. The simulator has no scalar
    /// pixel pass; there this runs the portable one.
    Scalar,
    /// `wide` SIMD (SSE2 on a default x86-64 build, NEON on aarch64).
    Portable,
    /// AVX2 intrinsics (x86-64 CPUs with AVX2; elsewhere the portable code runs).
    Avx2,
    /// AVX-512 intrinsics (x86-64 CPUs with the AVX-512 set of the module doc; elsewhere the
    /// AVX2 code runs where the CPU has AVX2, else the portable code).
    Avx512,
}

impl Isa {
    /// Every instruction set, slowest first (for tests and benchmarks that compare them).
    pub const ALL: [Isa; 4] = [Self::Scalar, Self::Portable, Self::Avx2, Self::Avx512];

    /// The instruction set the kernels run by default: the fastest the running CPU supports,
    /// or the [`ISA_ENV`] choice capped at it (see [`selection`]).
    pub fn detect() -> Self {
        Dispatch::detect().isa()
    }

    /// The fastest instruction set the running CPU supports, whatever [`ISA_ENV`] says.
    pub fn cpu_best() -> Self {
        Dispatch::new(Isa::Avx512).isa()
    }

    /// Speed rank: scalar 0, portable 1, AVX2 2, AVX-512 3 (each runs on every CPU that runs
    /// the next: the order in which choices are capped).
    fn rank(self) -> u8 {
        match self {
            Self::Scalar => 0,
            Self::Portable => 1,
            Self::Avx2 => 2,
            Self::Avx512 => 3,
        }
    }

    /// True when this choice runs its own code on this CPU (false for `Avx2` without AVX2 or
    /// `Avx512` without AVX-512, which then run a slower kernel's code).
    pub fn is_native(self) -> bool {
        Dispatch::new(self).isa() == self
    }

    /// Short name for reports and benchmark labels: `scalar`, `wide-sse2`, `wide-neon`,
    /// `wide-avx2`, `avx2`, `avx2-fallback`, `avx512` or `avx512-fallback` (`-fallback` where
    /// the CPU lacks the instruction set, see [`Isa::is_native`]).
    pub fn name(self) -> &'static str {
        match (self, self.is_native()) {
            (Self::Scalar, _) => "scalar",
            (Self::Portable, _) => portable_name(),
            (Self::Avx2, true) => "avx2",
            (Self::Avx2, false) => "avx2-fallback",
            (Self::Avx512, true) => "avx512",
            (Self::Avx512, false) => "avx512-fallback",
        }
    }
}

/// What `wide` compiles to in this build.
const fn portable_name() -> &'static str {
    if cfg!(target_feature = "avx2") {
        "wide-avx2"
    } else if cfg!(target_arch = "aarch64") {
        "wide-neon"
    } else if cfg!(target_feature = "sse2") {
        "wide-sse2"
    } else {
        "wide-scalar"
    }
}

/// The environment variable that chooses the default kernels: `scalar`, `portable` (also
/// `wide`), `avx2` or `avx512` (case-insensitive), capped at the CPU (module documentation).
pub const ISA_ENV: &str = "FASTSLOW_ISA";

/// A [`ISA_ENV`] value that names no instruction set.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{ISA_ENV}={value:?} names no instruction set (expected scalar, portable, avx2 or avx512)")]
pub struct IsaParseError {
    /// The value as given (lossily decoded where it is not UTF-8).
    pub value: String,
}

impl std::str::FromStr for Isa {
    type Err = IsaParseError;

    /// `scalar`, `portable` or `wide`, `avx2`, `avx512` or `avx-512`; case and surrounding
    /// white space are ignored.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "scalar" => Ok(Self::Scalar),
            "portable" | "wide" => Ok(Self::Portable),
            "avx2" => Ok(Self::Avx2),
            "avx512" | "avx-512" => Ok(Self::Avx512),
            _ => Err(IsaParseError {
                value: s.to_string(),
            }),
        }
    }
}

/// What an [`ISA_ENV`] value resolves to on a CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IsaSelection {
    /// The instruction set asked for; `None` when the variable is unset or empty.
    pub requested: Option<Isa>,
    /// The fastest instruction set the CPU has.
    pub cpu: Isa,
    /// The instruction set that runs: `requested` capped at `cpu`, or `cpu` when none was
    /// asked for.
    pub isa: Isa,
}

impl IsaSelection {
    /// Resolves `value` (the variable's value, `None` when unset) against a CPU whose best
    /// instruction set is `cpu`. Pure: the unit tests drive it with every combination.
    pub fn resolve(value: Option<&str>, cpu: Isa) -> Result<Self, IsaParseError> {
        let requested = match value.map(str::trim) {
            None | Some("") => None,
            Some(v) => Some(v.parse::<Isa>()?),
        };
        let isa = match requested {
            Some(r) if r.rank() <= cpu.rank() => r,
            _ => cpu,
        };
        Ok(Self {
            requested,
            cpu,
            isa,
        })
    }

    /// True when more was asked for than the CPU has (and `isa` is the CPU's best instead).
    pub fn capped(&self) -> bool {
        self.requested.is_some_and(|r| r != self.isa)
    }

    /// The one-line warning for a capped request, e.g. `FASTSLOW_ISA=avx512 asks for more than
    /// this CPU has; running avx2`; `None` when the request was met.
    pub fn warning(&self) -> Option<String> {
        let r = self.requested.filter(|_| self.capped())?;
        Some(format!(
            "{ISA_ENV}={} asks for more than this CPU has; running {}",
            r.name().trim_end_matches("-fallback"),
            self.isa.name()
        ))
    }
}

/// The process's [`ISA_ENV`] choice, read and resolved once (the first call prints the warning
/// of a capped or unreadable value on stderr, once). An error when the value names no
/// instruction set; detection then ignores it. The `fastslow` command calls this first and
/// refuses such a value.
pub fn selection() -> Result<IsaSelection, IsaParseError> {
    static SELECTION: std::sync::OnceLock<Result<IsaSelection, IsaParseError>> =
        std::sync::OnceLock::new();
    SELECTION
        .get_or_init(|| {
            let value = std::env::var_os(ISA_ENV).map(|v| v.to_string_lossy().into_owned());
            let s = IsaSelection::resolve(value.as_deref(), Isa::cpu_best());
            match &s {
                Ok(sel) => {
                    if let Some(w) = sel.warning() {
                        eprintln!("fastslow: warning: {w}");
                    }
                }
                Err(e) => eprintln!(
                    "fastslow: warning: {e}; running the detected {}",
                    Isa::cpu_best().name()
                ),
            }
            s
        })
        .clone()
}

/// Proof that the running CPU has AVX2: only [`Avx2::new`] (and [`Avx512::avx2`]) make one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Avx2(());

impl Avx2 {
    /// The token, if the running CPU has AVX2 (never off x86-64).
    #[inline]
    pub fn new() -> Option<Self> {
        avx2_detected().then_some(Self(()))
    }
}

/// Proof that the running CPU has the AVX-512 set of the module doc (and AVX2): only
/// [`Avx512::new`] makes one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Avx512(());

impl Avx512 {
    /// The token, if the running CPU has AVX-512 F, BW, DQ, VL, FMA and AVX2 (never off x86-64).
    #[inline]
    pub fn new() -> Option<Self> {
        avx512_detected().then_some(Self(()))
    }

    /// The AVX2 token (every CPU this token exists on has AVX2: detection checked it).
    #[inline]
    pub fn avx2(self) -> Avx2 {
        Avx2(())
    }

    /// The VNNI token, if the CPU also has AVX-512 VNNI.
    #[inline]
    pub fn vnni(self) -> Option<Avx512Vnni> {
        vnni_detected().then_some(Avx512Vnni(()))
    }
}

/// Proof that the running CPU has AVX-512 (as [`Avx512`]) and AVX-512 VNNI: only
/// [`Avx512::vnni`] makes one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Avx512Vnni(());

/// An [`Isa`] choice resolved against the running CPU: the code that runs, with the token it
/// needs. Built once by the objects that run kernels and kept by them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dispatch {
    /// The scalar definitions.
    Scalar,
    /// `wide`.
    Portable,
    /// AVX2 code.
    Avx2(Avx2),
    /// AVX-512 code (and AVX2 code for kernels without an AVX-512 version).
    Avx512(Avx512),
}

impl Dispatch {
    /// `isa` on this CPU: itself where the CPU has it, else AVX-512 → AVX2 → portable.
    pub fn new(isa: Isa) -> Self {
        let avx512 = || Avx512::new().map(Self::Avx512);
        let avx2 = || Avx2::new().map(Self::Avx2);
        match isa {
            Isa::Scalar => Self::Scalar,
            Isa::Portable => Self::Portable,
            Isa::Avx2 => avx2().unwrap_or(Self::Portable),
            Isa::Avx512 => avx512().or_else(avx2).unwrap_or(Self::Portable),
        }
    }

    /// The default code: the fastest the running CPU supports, or the [`ISA_ENV`] choice
    /// capped at it ([`selection`]).
    pub fn detect() -> Self {
        Self::new(selection().map_or(Isa::Avx512, |s| s.isa))
    }

    /// The instruction set whose code runs.
    pub fn isa(self) -> Isa {
        match self {
            Self::Scalar => Isa::Scalar,
            Self::Portable => Isa::Portable,
            Self::Avx2(_) => Isa::Avx2,
            Self::Avx512(_) => Isa::Avx512,
        }
    }

    /// The AVX2 token, where AVX2 code runs (AVX2, or AVX-512 for kernels it has no version
    /// of).
    #[inline]
    pub fn avx2(self) -> Option<Avx2> {
        match self {
            Self::Avx2(t) => Some(t),
            Self::Avx512(t) => Some(t.avx2()),
            Self::Scalar | Self::Portable => None,
        }
    }

    /// The AVX-512 token, where AVX-512 code runs.
    #[inline]
    pub fn avx512(self) -> Option<Avx512> {
        match self {
            Self::Avx512(t) => Some(t),
            _ => None,
        }
    }

    /// The name of the code that runs (see [`Isa::name`]).
    pub fn name(self) -> &'static str {
        self.isa().name()
    }
}

#[inline]
fn avx2_detected() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[inline]
fn avx512_detected() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512dq")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("fma")
            && avx2_detected()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

#[inline]
fn vnni_detected() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        avx512_detected() && std::arch::is_x86_feature_detected!("avx512vnni")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// One line naming the instruction sets whose kernels run their own code on this CPU and those
/// that cannot run here, with the code that runs instead, for test output and CI logs, e.g.
/// `SIMD kernels: ran scalar, wide-sse2, avx2; NOT RUN on this CPU: avx512 (untested here: the
/// VPR AVX-512 kernels and the simulator's AVX-512 event path; Isa::Avx512 ran the avx2 code
/// instead)`. Where AVX-512 runs but VNNI is missing, the two-reference u8 kernel is named as
/// not run.
pub fn coverage_summary() -> String {
    let mut ran: Vec<String> = Isa::ALL
        .into_iter()
        .filter(|i| i.is_native())
        .map(|i| i.name().to_string())
        .collect();
    let mut not_run: Vec<String> = Isa::ALL
        .into_iter()
        .filter(|i| !i.is_native())
        .map(|i| {
            let what = match i {
                Isa::Avx512 => "the VPR AVX-512 kernels and the simulator's AVX-512 event path",
                _ => "the VPR AVX2 kernels and the simulator's AVX2 pass",
            };
            format!(
                "{} (untested here: {what}; Isa::{i:?} ran the {} code instead)",
                i.name().trim_end_matches("-fallback"),
                Dispatch::new(i).name()
            )
        })
        .collect();
    if let Some(t) = Avx512::new() {
        if t.vnni().is_some() {
            ran.push("avx512-vnni".into());
        } else {
            not_run.push(
                "avx512-vnni (the two-reference u8 kernel ran as two one-reference calls)".into(),
            );
        }
    }
    if not_run.is_empty() {
        not_run.push("none".into());
    }
    format!(
        "SIMD kernels: ran {}; NOT RUN on this CPU: {}",
        ran.join(", "),
        not_run.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_say_which_code_runs() {
        assert_eq!(Isa::Scalar.name(), "scalar");
        assert!(Isa::Portable.name().starts_with("wide-"));
        assert_eq!(Isa::Avx2.is_native(), Isa::Avx2.name() == "avx2");
        assert_eq!(Isa::Avx512.is_native(), Isa::Avx512.name() == "avx512");
        assert!(Isa::detect().is_native());
        assert_eq!(Dispatch::detect().isa(), Isa::detect());
    }

    #[test]
    fn tokens_follow_detection() {
        assert_eq!(Avx2::new().is_some(), Isa::Avx2.is_native());
        assert_eq!(Avx512::new().is_some(), Isa::Avx512.is_native());
        // AVX-512 implies AVX2, and an AVX-512 choice without AVX-512 runs AVX2 where it can.
        if Avx512::new().is_some() {
            assert!(Avx2::new().is_some());
        }
        let fallback = Dispatch::new(Isa::Avx512);
        assert_eq!(fallback.avx2().is_some(), Avx2::new().is_some());
        assert_eq!(Dispatch::new(Isa::Scalar).avx2(), None);
        assert_eq!(Dispatch::new(Isa::Portable).avx512(), None);
        assert_eq!(Dispatch::new(Isa::Avx2).avx512(), None);
    }

    #[test]
    fn isa_names_parse() {
        assert_eq!("scalar".parse::<Isa>(), Ok(Isa::Scalar));
        assert_eq!(" Portable ".parse::<Isa>(), Ok(Isa::Portable));
        assert_eq!("wide".parse::<Isa>(), Ok(Isa::Portable));
        assert_eq!("AVX2".parse::<Isa>(), Ok(Isa::Avx2));
        assert_eq!("avx512".parse::<Isa>(), Ok(Isa::Avx512));
        assert_eq!("avx-512".parse::<Isa>(), Ok(Isa::Avx512));
        let e = "neon".parse::<Isa>().unwrap_err();
        assert_eq!(e.value, "neon");
        assert_eq!(
            e.to_string(),
            "FASTSLOW_ISA=\"neon\" names no instruction set (expected scalar, portable, avx2 or avx512)"
        );
        assert!("avx".parse::<Isa>().is_err());
    }

    #[test]
    fn selection_is_capped_at_the_cpu() {
        use Isa::*;
        // Unset or empty: the CPU's best, nothing requested.
        for v in [None, Some(""), Some("  ")] {
            let s = IsaSelection::resolve(v, Avx2).unwrap();
            assert_eq!((s.requested, s.isa, s.capped()), (None, Avx2, false));
            assert_eq!(s.warning(), None);
        }
        // Every request on every CPU: never above the CPU, exactly the request at or below it.
        for cpu in Isa::ALL {
            for req in Isa::ALL {
                let name = match req {
                    Scalar => "scalar",
                    Portable => "portable",
                    Avx2 => "avx2",
                    Avx512 => "avx512",
                };
                let s = IsaSelection::resolve(Some(name), cpu).unwrap();
                assert_eq!(s.requested, Some(req));
                assert!(s.isa.rank() <= cpu.rank(), "{req:?} on {cpu:?}");
                let expect = if req.rank() <= cpu.rank() { req } else { cpu };
                assert_eq!(s.isa, expect, "{req:?} on {cpu:?}");
                assert_eq!(s.capped(), req.rank() > cpu.rank());
                assert_eq!(s.warning().is_some(), s.capped());
            }
        }
        let w = IsaSelection::resolve(Some("avx512"), Portable)
            .unwrap()
            .warning()
            .unwrap();
        assert!(
            w.starts_with("FASTSLOW_ISA=avx512 asks for more than this CPU has; running wide-"),
            "{w}"
        );
        assert!(!w.contains('\n'));
        assert!(IsaSelection::resolve(Some("sse9"), Avx2).is_err());
    }

    #[test]
    fn the_process_selection_never_exceeds_the_cpu() {
        let cpu = Isa::cpu_best();
        assert!(Isa::detect().rank() <= cpu.rank());
        assert!(Isa::detect().is_native());
        match selection() {
            Ok(s) => {
                assert_eq!(s.cpu, cpu);
                assert_eq!(Isa::detect(), s.isa);
            }
            Err(_) => assert_eq!(Isa::detect(), cpu),
        }
    }

    #[test]
    fn summary_lists_every_instruction_set_once() {
        let s = coverage_summary();
        let (ran, not_run) = s
            .strip_prefix("SIMD kernels: ran ")
            .and_then(|r| r.split_once("; NOT RUN on this CPU: "))
            .unwrap_or_else(|| panic!("{s}"));
        for isa in Isa::ALL {
            let bare = isa.name().trim_end_matches("-fallback");
            let listed = ran.split(", ").any(|n| n == bare)
                || not_run.starts_with(&format!("{bare} ("))
                || not_run.contains(&format!(", {bare} ("));
            assert!(listed, "{isa:?} in {s}");
        }
    }
}

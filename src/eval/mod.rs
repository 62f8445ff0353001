//! The paper's evaluation, reproduced on the simulator: Tables I–II, the PR curves of each
//! method's worst run, the bias/rate traces and both ablations.
//!
//! Data flow: [`protocol`] lists the traversals an experiment needs (method × repetition ×
//! reference/query brightness) → [`sweep`] runs them in parallel, each one a closed loop of the
//! simulator and a controller ([`traversal`]) that yields its place set → [`scoring`] matches every
//! query set against its reference set (SAD, Recall@N, PR curve, plus the matcher extensions) →
//! [`report`] writes the Markdown tables and [`figures`] the PNG plots. [`shard`] splits the
//! sweep into disjoint slices for separate processes and merges their results.
//!
//! Every traversal is seeded from (repetition, role) only, so every method drives the same
//! speed profiles, offsets and noise seeds (common random numbers: differences between methods
//! are the controllers', not the nuisance draws'), and the output does not depend on how many
//! threads ran it.

pub mod dataset;
pub mod figures;
mod jobs;
pub mod protocol;
pub mod report;
pub mod scoring;
pub mod shard;
pub mod sweep;
pub mod traversal;

use thiserror::Error;

pub use protocol::{Condition, EvalConfig, Experiment, Method, MethodSpec, Role};
pub use scoring::{PairScore, score_pair};
pub use shard::{Shard, ShardError, merge};
pub use sweep::{EvalResults, run_eval, run_eval_shard};
pub use traversal::{PlaceRules, Places, TraversalRun, run_traversal};

/// Why an evaluation could not run.
#[derive(Debug, Error)]
pub enum EvalError {
    /// The simulator refused its configuration.
    #[error("simulator: {0}")]
    Sim(#[from] crate::sim::SimError),
    /// A controller could not be built.
    #[error("controller: {0}")]
    Control(#[from] crate::control::ControlError),
    /// A descriptor could not be computed.
    #[error("descriptor: {0}")]
    Descriptor(#[from] crate::vpr::descriptor::DescriptorError),
    /// The place-recognition chain failed on a traversal's events.
    #[error("places: {0}")]
    Recognizer(#[from] crate::vpr::recognizer::RecognizerError),
    /// Matching failed (shape mismatch).
    #[error("matching: {0}")]
    Match(#[from] crate::vpr::matcher::MatchError),
    /// A traversal left no places to match.
    #[error("{what}: no places left after filtering ({frames} frames built)")]
    NoPlaces {
        /// Which traversal.
        what: String,
        /// Frames built before filtering.
        frames: u64,
    },
    /// An evaluation setting out of range.
    #[error("evaluation configuration: {0}")]
    Config(String),
    /// Writing a report or figure failed.
    #[error("{path}: {what}")]
    Output {
        /// The file.
        path: String,
        /// What failed.
        what: String,
    },
}

//! The paper's evaluation on the recorded QCR-Fast-and-Slow dataset (`fastslow eval --dataset`).
//!
//! [`layout`] finds the experiments and iterations present under the dataset root;
//! [`reader`] turns each recorded traversal (AEDAT 2.0 + ROS1 bag) into its place set with
//! the reference pipeline's steps; the scheduler here runs traversals in parallel and scores each
//! (reference, query) pair of an iteration with [`score_pair`] as soon as the iteration is
//! complete, filling an [`EvalResults`] keyed like the simulator's (experiment → the matching
//! method's [`Method::key`](super::Method::key), iteration k → repetition k − 1), so
//! [`report::write_report`](super::report::write_report) writes the same tables and figures.
//!
//! Memory: events are streamed; a traversal holds one 45 KB descriptor (5,590 f64) per frame
//! that passes the keep rule until its iteration is scored (a 100 m traverse of ~5,000 frames
//! ≈ 220 MB), and scoring one pair builds an n_ref × n_query f64 distance matrix.

pub mod layout;
pub mod reader;

use std::collections::{BTreeMap, BTreeSet};
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Mutex;
use std::time::Instant;

use thiserror::Error;

use crate::formats::aedat::{Aedat2Options, AedatError};
use crate::formats::groundtruth::{GroundTruthError, TfFrames};
use crate::vpr::frames::{CountMode, FrameConfig};

use super::protocol::{EvalConfig, Experiment, Role};
use super::scoring::score_pair;
use super::sweep::{EvalResults, Progress, TraversalInfo, TraversalKey};
use super::traversal::{PlaceRules, Places};
use super::{EvalError, PairScore};

pub use layout::{DatasetExperiment, Layout, TraversalFiles, dataset_experiments, scan};
pub use reader::{TraversalOptions, TraversalStats, read_traversal};

/// Why a dataset evaluation could not run. Every message names the file or directory.
#[derive(Debug, Error)]
pub enum DatasetError {
    /// The directory layout is not the dataset's (missing root, directory or file).
    #[error("{path}: {what}")]
    Layout {
        /// The file or directory.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// An AEDAT file is unreadable or malformed (the message names the file and byte offset).
    #[error("{0}")]
    Aedat(#[from] AedatError),
    /// A bag is unreadable or malformed (the message names the file and byte offset).
    #[error("{0}")]
    GroundTruth(#[from] GroundTruthError),
    /// The AEDAT header has no `Creation time:` line, so events cannot be put on the bag's clock.
    #[error("{path}: header has no creation time; events cannot be aligned with the ground truth")]
    NoCreationTime {
        /// The AEDAT file.
        path: String,
    },
    /// A bag yielded no map → odom → base pose.
    #[error("{path}: no ground-truth pose (no map → odom → base_footprint pair on /tf)")]
    NoGroundTruth {
        /// The bag.
        path: String,
    },
    /// A traversal left no places after filtering.
    #[error("{path}: no places left after filtering ({frames} frames built)")]
    NoPlaces {
        /// The AEDAT file.
        path: String,
        /// Frames built.
        frames: u64,
    },
    /// Scoring or the configuration failed.
    #[error("{0}")]
    Eval(#[from] EvalError),
}

/// Settings of a dataset evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetConfig {
    /// Frames → places. Default = the reference's parity settings: 66 ms windows, counts wrapping
    /// mod 256, occupancy 1 %–100 %, burst filter at mean + 3σ, first 200 places dropped.
    pub rules: PlaceRules,
    /// Ground-truth tolerance, metres (strict `<`; paper: 5).
    pub tolerance_m: f64,
    /// Sequence length of the SeqSLAM-style extension, frames.
    pub sequence_length: usize,
    /// Worker threads (0 = every core).
    pub workers: usize,
    /// Experiment directories to evaluate (e.g. `Fast_Slow`); empty = all eleven.
    pub experiments: Vec<String>,
    /// AEDAT 2.0 decoding (default: external-input words are not events, unlike the reference's
    /// bug 5).
    pub aedat: Aedat2Options,
    /// `/tf` frame names (default map → odom → base_footprint).
    pub tf_frames: TfFrames,
}

impl Default for DatasetConfig {
    fn default() -> Self {
        Self {
            rules: PlaceRules {
                frames: FrameConfig {
                    count_mode: CountMode::Wrap,
                    ..FrameConfig::default()
                },
                ..PlaceRules::default()
            },
            tolerance_m: crate::vpr::DEFAULT_TOLERANCE_M,
            sequence_length: 10,
            workers: 0,
            experiments: Vec::new(),
            aedat: Aedat2Options::default(),
            tf_frames: TfFrames::default(),
        }
    }
}

/// Everything a dataset evaluation produced.
#[derive(Debug, Clone)]
pub struct DatasetResults {
    /// Scores and traversal statistics in the simulator's shape (for the report).
    pub results: EvalResults,
    /// Absent experiments and iterations, one line each.
    pub skipped: Vec<String>,
    /// Per-traversal reading statistics.
    pub traversals: BTreeMap<TraversalKey, TraversalStats>,
}

/// The experiments of `config` (all when the filter is empty); unknown names are an error.
fn selected_experiments(config: &DatasetConfig) -> Result<Vec<DatasetExperiment>, DatasetError> {
    let all = dataset_experiments();
    if config.experiments.is_empty() {
        return Ok(all);
    }
    let names: Vec<&str> = all.iter().map(|e| e.dir_name).collect();
    if let Some(bad) = config
        .experiments
        .iter()
        .find(|n| !names.contains(&n.as_str()))
    {
        return Err(EvalError::Config(format!(
            "unknown dataset experiment '{bad}' (expected one of {})",
            names.join(", ")
        ))
        .into());
    }
    Ok(all
        .into_iter()
        .filter(|e| config.experiments.iter().any(|n| n == e.dir_name))
        .collect())
}

/// Runs the evaluation on the dataset under `root`, reporting progress to `progress`.
pub fn run_dataset(
    root: &Path,
    config: &DatasetConfig,
    progress: &(dyn Fn(Progress) + Sync),
) -> Result<DatasetResults, DatasetError> {
    let started = Instant::now();
    let layout = scan(root, selected_experiments(config)?)?;
    let eval_config = eval_config_of(config, &layout)?;
    let groups = groups_of(&layout);
    let workers = match config.workers {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    }
    .min(layout.traversals.len().max(1));
    progress(Progress::Planned {
        traversals: layout.traversals.len(),
    });
    let options = TraversalOptions {
        rules: config.rules,
        aedat: config.aedat,
        tf_frames: config.tf_frames.clone(),
    };
    let state = Mutex::new(State {
        places: BTreeMap::new(),
        results: EvalResults {
            config: eval_config,
            scores: BTreeMap::new(),
            traversals: BTreeMap::new(),
            wall_s: 0.0,
            workers,
            shards: 1,
            source: None,
        },
        traversals: BTreeMap::new(),
    });
    let ctx = Ctx {
        config,
        options: &options,
        layout: &layout,
        groups: &groups,
        state: &state,
        progress,
    };
    // Jobs in layout order: groups complete one after the other, so only a few place sets are
    // held at once.
    super::jobs::run_jobs(layout.traversals.len(), workers, |i| ctx.job(i))?;
    let mut state = state.into_inner().unwrap_or_else(|p| p.into_inner());
    state.results.wall_s = started.elapsed().as_secs_f64();
    state.results.source = Some(describe(root, config, &layout, &state.traversals));
    Ok(DatasetResults {
        results: state.results,
        skipped: layout.skipped,
        traversals: state.traversals,
    })
}

/// The report's configuration: repetitions = the most iterations found in the tables' and in
/// the ablations' experiments; only the report sections with data are enabled.
fn eval_config_of(config: &DatasetConfig, layout: &Layout) -> Result<EvalConfig, DatasetError> {
    let mut reps = std::collections::HashMap::<Experiment, usize>::new();
    for (e, its) in layout.experiments.iter().zip(&layout.iterations) {
        let n = its.last().copied().unwrap_or(0);
        if n > 0 {
            let r = reps.entry(e.experiment).or_default();
            *r = (*r).max(n);
        }
    }
    let mut c = EvalConfig::standard();
    c.rules = config.rules;
    c.tolerance_m = config.tolerance_m;
    c.sequence_length = config.sequence_length;
    c.workers = config.workers;
    c.experiments = Experiment::ALL
        .into_iter()
        .filter(|e| reps.contains_key(e))
        .collect();
    c.repetitions = reps.get(&Experiment::Tables).copied().unwrap_or(1);
    c.ablation_repetitions = [Experiment::AblationN, Experiment::AblationComponents]
        .iter()
        .filter_map(|e| reps.get(e).copied())
        .max()
        .unwrap_or(0);
    c.validate()?;
    Ok(c)
}

/// The Markdown paragraph the report opens with.
fn describe(
    root: &Path,
    config: &DatasetConfig,
    layout: &Layout,
    traversals: &BTreeMap<TraversalKey, TraversalStats>,
) -> String {
    let mut s = format!(
        "QCR-Fast-and-Slow recordings under `{}`: AEDAT 2.0 events, `/tf` ground truth \
         (map → odom → base_footprint, nearest pose to each window start). 66 ms frames \
         (counts {:?}), occupancy keep rule, stationary and burst (mean + {}σ) filters, first {} \
         places dropped; seed-mode descriptors, mean absolute difference, ground truth < {} m.\n\n",
        root.display(),
        config.rules.frames.count_mode,
        config
            .rules
            .burst_k_sigma
            .map_or("off".into(), |k| k.to_string()),
        config.rules.drop_leading,
        config.tolerance_m,
    );
    s.push_str("| experiment | iterations | method key |\n|---|---|---|\n");
    for (e, its) in layout.experiments.iter().zip(&layout.iterations) {
        if !its.is_empty() {
            let list: Vec<String> = its.iter().map(usize::to_string).collect();
            let _ = writeln!(
                s,
                "| {} | {} | {} |",
                e.dir_name,
                list.join(", "),
                e.method.key()
            );
        }
    }
    let camera_s: f64 = traversals.values().map(|r| r.camera_s).sum();
    let events: u64 = traversals.values().map(|r| r.aedat.dvs_events).sum();
    let _ = writeln!(
        s,
        "\n{} recordings, {camera_s:.0} s of camera time, {events} DVS events.",
        traversals.len()
    );
    let ablations = layout
        .experiments
        .iter()
        .zip(&layout.iterations)
        .any(|(e, its)| e.experiment != Experiment::Tables && !its.is_empty());
    if ablations {
        // The dataset records N = 5 / fast + slow once, as the tables' Fast_Slow experiment.
        s.push_str(
            "\nThe ablations' N=5 and fast+slow rows are the Fast_Slow experiment's iterations \
             (the dataset has no separate recordings of them).\n",
        );
    }
    if !layout.skipped.is_empty() {
        s.push_str("\nSkipped (absent):\n\n");
        for line in &layout.skipped {
            let _ = writeln!(s, "- {line}");
        }
    }
    s
}

/// One (experiment, iteration): indices of its traversals in the layout.
struct Group {
    experiment: usize,
    iteration: usize,
    traversals: Vec<usize>,
}

fn groups_of(layout: &Layout) -> Vec<Group> {
    let mut groups: Vec<Group> = Vec::new();
    for (i, r) in layout.traversals.iter().enumerate() {
        match groups.last_mut() {
            Some(g) if g.experiment == r.experiment && g.iteration == r.iteration => {
                g.traversals.push(i);
            }
            _ => groups.push(Group {
                experiment: r.experiment,
                iteration: r.iteration,
                traversals: vec![i],
            }),
        }
    }
    groups
}

struct State {
    /// Place sets of groups not yet complete, by group index.
    places: BTreeMap<usize, BTreeMap<Role, Places>>,
    results: EvalResults,
    traversals: BTreeMap<TraversalKey, TraversalStats>,
}

struct Ctx<'a> {
    config: &'a DatasetConfig,
    options: &'a TraversalOptions,
    layout: &'a Layout,
    groups: &'a [Group],
    state: &'a Mutex<State>,
    progress: &'a (dyn Fn(Progress) + Sync),
}

impl Ctx<'_> {
    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn job(&self, i: usize) -> Result<(), DatasetError> {
        let Some(files) = self.layout.traversals.get(i) else {
            return Ok(());
        };
        let Some(g) = self.groups.iter().position(|g| g.traversals.contains(&i)) else {
            return Ok(());
        };
        let started = Instant::now();
        let (run, stats) = read_traversal(&files.aedat, &files.bag, self.options)?;
        let summary = run.summary;
        let (places, filters) = run.into_places(&self.config.rules);
        if places.is_empty() {
            return Err(DatasetError::NoPlaces {
                path: files.aedat.display().to_string(),
                frames: filters.frames,
            });
        }
        let wall_s = started.elapsed().as_secs_f64();
        let experiment = &self.layout.experiments[files.experiment];
        let key = (experiment.method.key(), files.iteration - 1, files.role);
        let complete = {
            let mut st = self.lock();
            st.results.traversals.insert(
                key.clone(),
                TraversalInfo {
                    trace: Vec::new(),
                    filters,
                    summary,
                    wall_s,
                },
            );
            st.traversals.insert(key, stats);
            let sets = st.places.entry(g).or_default();
            sets.insert(files.role, places);
            let n = self.groups[g].traversals.len();
            (sets.len() == n).then(|| st.places.remove(&g)).flatten()
        };
        (self.progress)(Progress::TraversalDone {
            camera_s: stats.camera_s,
            wall_s,
        });
        if let Some(sets) = complete {
            self.score_group(&self.groups[g], &sets)?;
        }
        Ok(())
    }

    fn score_group(
        &self,
        group: &Group,
        sets: &BTreeMap<Role, Places>,
    ) -> Result<(), DatasetError> {
        let experiment = &self.layout.experiments[group.experiment];
        let mut pairs = BTreeSet::new();
        for &r in experiment.references() {
            for role in experiment.roles() {
                if let Role::Query(q) = role {
                    pairs.insert((r, q));
                }
            }
        }
        for (r, q) in pairs {
            let (Some(reference), Some(query)) =
                (sets.get(&Role::Reference(r)), sets.get(&Role::Query(q)))
            else {
                continue;
            };
            let score: PairScore = score_pair(
                reference,
                query,
                self.config.tolerance_m,
                self.config.sequence_length,
            )?;
            self.lock()
                .results
                .scores
                .insert((experiment.method.key(), group.iteration - 1, r, q), score);
        }
        Ok(())
    }
}

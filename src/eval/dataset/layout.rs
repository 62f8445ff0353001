//! The QCR-Fast-and-Slow directory layout (vpr-pipeline.md §1): which experiment directories
//! exist, their iterations, and the file pair (AEDAT 2.0 events + ROS1 bag ground truth) of
//! every traversal the protocol needs.

use std::path::{Path, PathBuf};

use crate::control::ControllerKind;

use super::DatasetError;
use crate::eval::protocol::{Condition, Experiment, Method, Role};

/// One experiment directory of the dataset and the simulator method it corresponds to.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetExperiment {
    /// Directory name under the dataset root, e.g. `default_params`.
    pub dir_name: &'static str,
    /// File-name prefix of its recordings, e.g. `df`.
    pub short: &'static str,
    /// The simulator method whose [`Method::key`] its scores are stored under.
    pub method: Method,
    /// The evaluation experiment it feeds (Tables, or one of the ablations).
    pub experiment: Experiment,
    /// Iterations the paper recorded (5 for the tables, 3 for the ablations).
    pub paper_iterations: usize,
}

impl DatasetExperiment {
    /// The reference conditions the protocol matches against: high and low for the tables'
    /// experiments, high for the ablations (as the paper's Fig. 10).
    pub fn references(&self) -> &'static [Condition] {
        self.experiment.references()
    }

    /// The roles one iteration needs (references, then the three queries).
    pub fn roles(&self) -> Vec<Role> {
        self.experiment.roles()
    }

    /// `<short>_<h|m|l>_<ref|qry>` of `role`, without extension.
    pub fn stem(&self, role: Role) -> String {
        let (c, kind) = match role {
            Role::Reference(c) => (c, "ref"),
            Role::Query(c) => (c, "qry"),
        };
        format!("{}_{}_{kind}", self.short, c.letter())
    }
}

/// The dataset's experiments, in report order: the tables' five, then the six ablations.
pub fn dataset_experiments() -> Vec<DatasetExperiment> {
    use ControllerKind as K;
    let tables = |dir_name, short, label, kind| DatasetExperiment {
        dir_name,
        short,
        method: Method::preset(label, kind),
        experiment: Experiment::Tables,
        paper_iterations: 5,
    };
    let ablation = |dir_name, label, kind, experiment| DatasetExperiment {
        dir_name,
        short: "ab",
        method: Method::preset(label, kind),
        experiment,
        paper_iterations: 3,
    };
    vec![
        tables("default_params", "df", "Default", K::Default),
        tables("PxBw", "ln", "PxBw", K::PxBw),
        tables("RfPr", "lr", "RfPr", K::RfPr),
        tables("PxTh", "th", "PxTh", K::PxTh),
        tables("Fast_Slow", "c", "Ours", K::FastSlow),
        ablation(
            "constant",
            "constant",
            K::Constant,
            Experiment::AblationComponents,
        ),
        ablation("fast", "fast", K::Fast, Experiment::AblationComponents),
        ablation("slow", "slow", K::Slow, Experiment::AblationComponents),
        ablation("n2", "N=2", K::FastSlowN(2), Experiment::AblationN),
        ablation("n7", "N=7", K::FastSlowN(7), Experiment::AblationN),
        ablation("n10", "N=10", K::FastSlowN(10), Experiment::AblationN),
    ]
}

/// One traversal's files.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TraversalFiles {
    /// Index into the scanned experiments.
    pub experiment: usize,
    /// Iteration number as on disk (1-based).
    pub iteration: usize,
    /// Reference or query, and its brightness.
    pub role: Role,
    /// The AEDAT 2.0 event file.
    pub aedat: PathBuf,
    /// The ROS1 bag with `/tf`.
    pub bag: PathBuf,
}

/// What a scan of the dataset root found.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// The experiments scanned (present or not), in report order.
    pub experiments: Vec<DatasetExperiment>,
    /// Iterations found per experiment (same index), ascending.
    pub iterations: Vec<Vec<usize>>,
    /// Every traversal to process, grouped by (experiment, iteration), roles in protocol order.
    pub traversals: Vec<TraversalFiles>,
    /// What was absent and skipped, one line each (e.g. `PxTh: no directory <root>/PxTh`).
    pub skipped: Vec<String>,
}

/// Scans `root` for `experiments`. An absent experiment directory or iteration is skipped and
/// listed; a present iteration missing a file the protocol needs is an error naming the file.
pub fn scan(root: &Path, experiments: Vec<DatasetExperiment>) -> Result<Layout, DatasetError> {
    if !root.is_dir() {
        return Err(DatasetError::Layout {
            path: root.display().to_string(),
            what: "dataset root is not a directory".into(),
        });
    }
    let mut layout = Layout {
        iterations: Vec::with_capacity(experiments.len()),
        experiments,
        traversals: Vec::new(),
        skipped: Vec::new(),
    };
    for (i, e) in layout.experiments.iter().enumerate() {
        let dir = root.join(e.dir_name);
        let found = if dir.is_dir() {
            iteration_dirs(&dir)?
        } else {
            layout
                .skipped
                .push(format!("{}: no directory {}", e.dir_name, dir.display()));
            Vec::new()
        };
        if dir.is_dir() && found.is_empty() {
            layout.skipped.push(format!(
                "{}: no iteration directories (1, 2, …) in {}",
                e.dir_name,
                dir.display()
            ));
        }
        for k in (1..=e.paper_iterations).filter(|k| dir.is_dir() && !found.contains(k)) {
            layout.skipped.push(format!(
                "{} iteration {k}: no directory {}",
                e.dir_name,
                dir.join(k.to_string()).display()
            ));
        }
        for &k in &found {
            let iter_dir = dir.join(k.to_string());
            for role in e.roles() {
                layout
                    .traversals
                    .push(traversal_files(&iter_dir, e, i, k, role)?);
            }
        }
        layout.iterations.push(found);
    }
    if layout.traversals.is_empty() {
        let names: Vec<&str> = layout.experiments.iter().map(|e| e.dir_name).collect();
        return Err(DatasetError::Layout {
            path: root.display().to_string(),
            what: format!(
                "no experiment found (looked for {}; expected <exp>/<iter>/aedats and bags)",
                names.join(", ")
            ),
        });
    }
    Ok(layout)
}

/// Numeric sub-directory names of `dir` (iterations), ascending; other entries are ignored.
fn iteration_dirs(dir: &Path) -> Result<Vec<usize>, DatasetError> {
    let io = |e: std::io::Error| DatasetError::Layout {
        path: dir.display().to_string(),
        what: format!("cannot list: {e}"),
    };
    let mut found = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        let name = entry.file_name();
        let Some(k) = name.to_str().and_then(|s| s.parse::<usize>().ok()) else {
            continue;
        };
        if k >= 1 && entry.path().is_dir() {
            found.push(k);
        }
    }
    found.sort_unstable();
    Ok(found)
}

fn traversal_files(
    iter_dir: &Path,
    e: &DatasetExperiment,
    experiment: usize,
    iteration: usize,
    role: Role,
) -> Result<TraversalFiles, DatasetError> {
    let stem = e.stem(role);
    let need = |sub: &str, ext: &str| -> Result<PathBuf, DatasetError> {
        let d = iter_dir.join(sub);
        if !d.is_dir() {
            return Err(DatasetError::Layout {
                path: d.display().to_string(),
                what: format!("missing directory ({} iteration {iteration})", e.dir_name),
            });
        }
        let p = d.join(format!("{stem}.{ext}"));
        if !p.is_file() {
            return Err(DatasetError::Layout {
                path: p.display().to_string(),
                what: format!(
                    "missing file ({} iteration {iteration}, {})",
                    e.dir_name,
                    role.name()
                ),
            });
        }
        Ok(p)
    };
    Ok(TraversalFiles {
        experiment,
        iteration,
        role,
        aedat: need("aedats", "aedat")?,
        bag: need("bags", "bag")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn experiments_map_to_simulator_keys() {
        let keys: Vec<String> = dataset_experiments()
            .iter()
            .map(|e| e.method.key())
            .collect();
        assert_eq!(
            keys,
            [
                "default",
                "pxbw",
                "rfpr",
                "pxth",
                "fast-slow",
                "constant",
                "fast",
                "slow",
                "n2",
                "n7",
                "n10"
            ]
        );
        let df = &dataset_experiments()[0];
        assert_eq!(df.stem(Role::Reference(Condition::High)), "df_h_ref");
        assert_eq!(df.stem(Role::Query(Condition::Medium)), "df_m_qry");
        assert_eq!(df.roles().len(), 5);
        assert_eq!(dataset_experiments()[8].roles().len(), 4);
    }

    #[test]
    fn a_missing_root_is_named() {
        let e = scan(
            Path::new("/nonexistent/fastslow-root"),
            dataset_experiments(),
        )
        .unwrap_err();
        assert_eq!(
            e.to_string(),
            "/nonexistent/fastslow-root: dataset root is not a directory"
        );
    }
}

//! `fastslow eval`: the paper's evaluation on the simulator (Tables I–II, worst-run PR curves,
//! traces, both ablations, our extensions, the noise-off experiment), written as Markdown, CSV
//! and PNG into `--out`. With `--dataset DIR` the same evaluation runs on the recorded
//! QCR-Fast-and-Slow dataset.
//!
//! Sharded: `fastslow eval --shard K/N --out DIR` runs one of N disjoint slices of the sweep and
//! writes `DIR/shard-K-of-N.txt`; `fastslow eval merge DIR... --out DIR` merges the N shard
//! files (directories or files) into the report an unsharded run writes. `merge` is a
//! subcommand of `eval` whose only flag is its own `--out`; it cannot be mixed with the run's
//! flags.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use clap::{Args as ClapArgs, Subcommand};
use fastslow::eval::dataset::{DatasetConfig, run_dataset};
use fastslow::eval::shard::{Shard, merge, save_shard};
use fastslow::eval::sweep::{EvalResults, Progress};
use fastslow::eval::{EvalConfig, Experiment, report, run_eval_shard};
use indicatif::{ProgressBar, ProgressStyle};

/// Arguments of `fastslow eval`.
#[derive(Debug, ClapArgs)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    command: Option<EvalCommand>,
    /// Output directory (created): results.md, scores.csv and the figures (with --shard: the
    /// shard file).
    #[arg(long, default_value = "eval-out")]
    out: PathBuf,
    /// The reduced configuration (5 m route, one repetition of everything): two to three
    /// minutes.
    #[arg(long)]
    quick: bool,
    /// Experiments, comma separated: tables, ablation-n, ablation-components, extensions,
    /// noise-off (default: all).
    #[arg(long, value_delimiter = ',')]
    experiments: Vec<String>,
    /// Run only shard K of N (1-based): every N-th method × repetition group of the sweep,
    /// starting at the K-th; writes OUT/shard-K-of-N.txt for `fastslow eval merge`.
    #[arg(long, value_name = "K/N", conflicts_with = "dataset")]
    shard: Option<Shard>,
    /// Turn the simulator's photoreceptor shot noise off in every traversal (leak and hot
    /// pixels stay).
    #[arg(long, conflicts_with = "dataset")]
    no_shot_noise: bool,
    /// Route length, metres (default 100, quick 5).
    #[arg(long)]
    route_m: Option<f64>,
    /// Nominal speed, m/s.
    #[arg(long)]
    speed_mps: Option<f64>,
    /// Repetitions of the tables (paper: 5).
    #[arg(long)]
    repetitions: Option<usize>,
    /// Repetitions of the ablations and extensions (paper: 3).
    #[arg(long)]
    ablation_repetitions: Option<usize>,
    /// Leading places dropped per traversal (default 200, the reference's; quick 10).
    #[arg(long)]
    drop_leading: Option<usize>,
    /// Nuisance seed base.
    #[arg(long)]
    seed: Option<u64>,
    /// Corridor seed.
    #[arg(long)]
    world_seed: Option<u64>,
    /// Simulator step, µs.
    #[arg(long)]
    step_us: Option<u32>,
    /// Worker threads (default: every core).
    #[arg(long, default_value_t = 0)]
    workers: usize,
    /// Evaluate the recorded QCR-Fast-and-Slow dataset under DIR
    /// (`<exp>/<iter>/aedats/*.aedat`, `<exp>/<iter>/bags/*.bag`) instead of the simulator.
    #[arg(long, value_name = "DIR", conflicts_with_all = [
        "quick", "experiments", "route_m", "speed_mps", "repetitions",
        "ablation_repetitions", "seed", "world_seed", "step_us",
    ])]
    dataset: Option<PathBuf>,
    /// With --dataset: experiment directories to evaluate, comma separated (default: all of
    /// default_params, PxBw, RfPr, PxTh, Fast_Slow, constant, fast, slow, n2, n7, n10).
    #[arg(long, value_delimiter = ',', requires = "dataset")]
    dataset_experiments: Vec<String>,
    /// Ground-truth tolerance, metres (paper and standard run: 5; quick: 1).
    #[arg(long)]
    tolerance_m: Option<f64>,
}

/// `fastslow eval merge`.
#[derive(Debug, Subcommand)]
enum EvalCommand {
    /// Merge the shard files of a sharded run (`--shard K/N`) into one report.
    Merge(MergeArgs),
}

/// Arguments of `fastslow eval merge`.
#[derive(Debug, ClapArgs)]
struct MergeArgs {
    /// Shard files, or directories holding shard-K-of-N.txt files.
    #[arg(required = true, value_name = "DIR")]
    inputs: Vec<PathBuf>,
    /// Output directory (created): results.md, scores.csv and the figures.
    #[arg(long)]
    out: PathBuf,
}

/// Runs `fastslow eval`.
pub fn run(args: Args) -> anyhow::Result<()> {
    let command = command_line();
    if let Some(EvalCommand::Merge(m)) = &args.command {
        let results = merge(&m.inputs)?;
        return summarise(&results, &m.out, &command);
    }
    let bar = progress_bar()?;
    // indicatif draws nothing when stderr is not a terminal (CI logs, nohup): print a line per
    // traversal there instead.
    let plain = !std::io::stderr().is_terminal();
    let on_progress = |p: Progress| match p {
        Progress::Planned { traversals } => bar.set_length(traversals as u64),
        Progress::TraversalDone { camera_s, wall_s } => {
            bar.set_message(format!("(last: {camera_s:.0} s camera in {wall_s:.0} s)"));
            bar.inc(1);
            if plain {
                eprintln!(
                    "fastslow eval: {}/{} traversals, {:.0} s elapsed (last: {camera_s:.0} s \
                     camera in {wall_s:.0} s)",
                    bar.position(),
                    bar.length().unwrap_or(0),
                    bar.elapsed().as_secs_f64()
                );
            }
        }
    };
    let shard = args.shard.unwrap_or(Shard::WHOLE);
    let (results, skipped) = match &args.dataset {
        Some(root) => {
            let config = dataset_config_of(&args);
            let out = run_dataset(root, &config, &on_progress).context("dataset evaluation")?;
            (out.results, out.skipped)
        }
        None => (
            run_eval_shard(&config_of(&args)?, shard, &on_progress).context("evaluation")?,
            Vec::new(),
        ),
    };
    bar.finish_and_clear();
    for line in &skipped {
        println!("skipped (absent): {line}");
    }
    if args.shard.is_some() {
        let path = save_shard(&results, shard, &args.out)?;
        println!(
            "shard {shard}: {} traversals, {} scored pairs in {:.0} s on {} workers; wrote {}",
            results.traversals.len(),
            results.scores.len(),
            results.wall_s,
            results.workers,
            path.display()
        );
        return Ok(());
    }
    summarise(&results, &args.out, &command)
}

fn progress_bar() -> anyhow::Result<ProgressBar> {
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {pos}/{len} traversals, eta {eta} {msg}",
        )
        .map_err(|e| anyhow::anyhow!("progress style: {e}"))?
        .progress_chars("=> "),
    );
    bar.enable_steady_tick(Duration::from_millis(500));
    Ok(bar)
}

/// Writes the report into `out` and prints the tables and a one-line summary.
fn summarise(results: &EvalResults, out: &std::path::Path, command: &str) -> anyhow::Result<()> {
    let files = report::write_report(results, out, command)?;
    if results.config.experiments.contains(&Experiment::Tables) {
        print!("{}", report::tables_markdown(results));
    }
    let shards = if results.shards > 1 {
        format!(" (summed over {} shards)", results.shards)
    } else {
        String::new()
    };
    println!(
        "{} traversals in {:.0} s{shards} on {} workers; wrote {} files to {}",
        results.traversals.len(),
        results.wall_s,
        results.workers,
        files.len(),
        out.display()
    );
    Ok(())
}

fn dataset_config_of(args: &Args) -> DatasetConfig {
    let mut c = DatasetConfig {
        experiments: args.dataset_experiments.clone(),
        workers: args.workers,
        ..DatasetConfig::default()
    };
    if let Some(v) = args.drop_leading {
        c.rules.drop_leading = v;
    }
    if let Some(v) = args.tolerance_m {
        c.tolerance_m = v;
    }
    c
}

fn config_of(args: &Args) -> anyhow::Result<EvalConfig> {
    let mut c = if args.quick {
        EvalConfig::quick()
    } else {
        EvalConfig::standard()
    };
    if !args.experiments.is_empty() {
        c.experiments = args
            .experiments
            .iter()
            .map(|name| {
                Experiment::from_name(name).ok_or_else(|| {
                    let names: Vec<&str> = Experiment::ALL.iter().map(|e| e.name()).collect();
                    anyhow::anyhow!(
                        "unknown experiment '{name}' (expected one of {})",
                        names.join(", ")
                    )
                })
            })
            .collect::<anyhow::Result<_>>()?;
    }
    if let Some(v) = args.route_m {
        c.route_m = v;
    }
    if let Some(v) = args.speed_mps {
        c.speed_mps = v;
    }
    if let Some(v) = args.repetitions {
        c.repetitions = v;
    }
    if let Some(v) = args.ablation_repetitions {
        c.ablation_repetitions = v;
    }
    if let Some(v) = args.drop_leading {
        c.rules.drop_leading = v;
    }
    if let Some(v) = args.seed {
        c.nuisance_seed = v;
    }
    if let Some(v) = args.world_seed {
        c.world_seed = v;
    }
    if let Some(v) = args.step_us {
        c.step_us = v;
    }
    if let Some(v) = args.tolerance_m {
        c.tolerance_m = v;
    }
    if args.no_shot_noise {
        c.shot_noise = false;
    }
    c.workers = args.workers;
    c.validate()?;
    Ok(c)
}

/// The command as typed, for the report's provenance line.
fn command_line() -> String {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    args.insert(0, "fastslow".into());
    args.join(" ")
}

//! `fastslow vpr`: place-recognition tools with NumPy interop, so results can be compared with
//! the Python reference pipeline.
//!
//! Section numbers (§) are those of the VPR reference, `docs/reference/vpr-pipeline.md`.

use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use clap::{Args as ClapArgs, Subcommand};
use fastslow::events::{HEIGHT, WIDTH};
use fastslow::formats::npy::{self, Dtype, NpyData};
use fastslow::vpr::SEED_DESCRIPTOR_LEN;
use fastslow::vpr::descriptor::DescriptorExtractor;
use fastslow::vpr::matcher::distance_matrix_f64;

/// Arguments of `fastslow vpr`.
#[derive(Debug, ClapArgs)]
pub struct Args {
    #[command(subcommand)]
    command: VprCommand,
}

#[derive(Debug, Subcommand)]
enum VprCommand {
    /// Seed-mode (reference-exact) descriptors of frame images: reads uint8 arrays of shape
    /// (N, 260, 346, 3) (channel 0 = OFF counts, 1 = zero, 2 = ON counts), concatenated in the
    /// order given, and writes the (N, 5590) float64 descriptors.
    Descriptors {
        /// Frame array (.npy, uint8, shape (N, 260, 346, 3)); repeat for more files.
        #[arg(long = "frames", required = true)]
        frames: Vec<PathBuf>,
        /// Output .npy file (float64, shape (N, 5590)).
        #[arg(long)]
        out: PathBuf,
    },
    /// Mean-absolute-difference distance matrix (R, Q) between reference and query descriptors.
    Distances {
        /// Reference descriptors (.npy, float64, shape (n, d)); repeat to concatenate.
        #[arg(long = "reference", required = true)]
        reference: Vec<PathBuf>,
        /// Query descriptors (.npy, float64, shape (n, d)); repeat to concatenate.
        #[arg(long = "query", required = true)]
        query: Vec<PathBuf>,
        /// Output .npy file (float64, shape (R, Q)).
        #[arg(long)]
        out: PathBuf,
        /// Also write each query's best reference index (int64, shape (Q,)).
        #[arg(long)]
        top1: Option<PathBuf>,
        /// Drop the first N descriptors of the reference set and of the query set (each after
        /// concatenation), as the reference pipeline does with N = 200 (§3 step 6.6).
        #[arg(long, default_value_t = 0)]
        drop_leading: usize,
    },
}

/// Runs `fastslow vpr`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        VprCommand::Descriptors { frames, out } => descriptors(&frames, &out),
        VprCommand::Distances {
            reference,
            query,
            out,
            top1,
            drop_leading,
        } => distances(&reference, &query, &out, top1.as_deref(), drop_leading),
    }
}

const FRAME_BYTES: usize = HEIGHT as usize * WIDTH as usize * 3;

fn descriptors(frames: &[PathBuf], out: &Path) -> anyhow::Result<()> {
    let mut extractor = DescriptorExtractor::new();
    let mut all: Vec<f64> = Vec::new();
    let mut image = vec![0u8; FRAME_BYTES];
    let mut desc = vec![0.0f64; SEED_DESCRIPTOR_LEN];
    for path in frames {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).with_context(|| format!("{name}: cannot open"))?;
        let mut r = BufReader::new(file);
        let h = npy::read_header(&mut r, &name)?;
        let want = [HEIGHT as usize, WIDTH as usize, 3];
        if h.dtype != Dtype::U8 || h.shape.len() != 4 || h.shape[1..] != want {
            bail!(
                "{name}: need a uint8 array of shape (N, 260, 346, 3), found {:?} {:?}",
                h.dtype,
                h.shape
            );
        }
        // No reservation from the header's frame count: the output grows with the frames read.
        for i in 0..h.shape[0] {
            r.read_exact(&mut image).with_context(|| {
                format!(
                    "{name}: truncated at frame {i} (offset {})",
                    h.data_offset + i * FRAME_BYTES
                )
            })?;
            extractor
                .seed_from_image(&image, &mut desc)
                .with_context(|| format!("{name}: frame {i}"))?;
            all.extend_from_slice(&desc);
        }
        let mut extra = [0u8; 1];
        if r.read(&mut extra)
            .with_context(|| format!("{name}: read error"))?
            > 0
        {
            bail!("{name}: data longer than its shape");
        }
    }
    let n = all.len() / SEED_DESCRIPTOR_LEN;
    npy::write_npy_f64(out, &[n, SEED_DESCRIPTOR_LEN], &all)?;
    Ok(())
}

/// Concatenated (n, d) float64 descriptor arrays; returns (values, d).
fn load_descriptors(paths: &[PathBuf], what: &str) -> anyhow::Result<(Vec<f64>, usize)> {
    let mut values = Vec::new();
    let mut dim: Option<(usize, String)> = None;
    for path in paths {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).with_context(|| format!("{name}: cannot open"))?;
        let mut r = BufReader::new(file);
        let h = npy::read_header(&mut r, &name)?;
        let a = npy::read_data(&mut r, &h, &name)?;
        let NpyData::F64(data) = a.data else {
            bail!("{name}: need float64 descriptors, found another dtype");
        };
        let [_, d] = a.shape[..] else {
            bail!("{name}: need a 2-D array (n, d), found shape {:?}", a.shape);
        };
        match &dim {
            Some((d0, first)) if *d0 != d => {
                bail!("{name}: descriptors have {d} values, {first} has {d0}")
            }
            None => dim = Some((d, name.clone())),
            _ => {}
        }
        if let Some(at) = data.iter().position(|v| !v.is_finite()) {
            bail!(
                "{name}: offset {}: row {} column {}: descriptor value {} is not finite",
                h.data_offset + at * 8,
                at / d,
                at % d,
                data[at]
            );
        }
        values.extend_from_slice(&data);
    }
    let d = dim.map_or(0, |(d, _)| d);
    if d == 0 {
        bail!("{what}: descriptors have no values");
    }
    Ok((values, d))
}

fn distances(
    reference: &[PathBuf],
    query: &[PathBuf],
    out: &Path,
    top1: Option<&Path>,
    drop_leading: usize,
) -> anyhow::Result<()> {
    let (refs, dr) = load_descriptors(reference, "reference")?;
    let (queries, dq) = load_descriptors(query, "query")?;
    if dr != dq {
        bail!("reference descriptors have {dr} values, query descriptors {dq}");
    }
    let skip = |v: &[f64], what: &str| -> anyhow::Result<std::ops::Range<usize>> {
        let n = v.len() / dr;
        if drop_leading >= n {
            bail!("--drop-leading {drop_leading} leaves no {what} descriptors (the set has {n})");
        }
        Ok(drop_leading * dr..v.len())
    };
    let (rr, qr) = (skip(&refs, "reference")?, skip(&queries, "query")?);
    let d = distance_matrix_f64(&refs[rr], &queries[qr], dr)?;
    npy::write_npy_f64(out, &[d.n_ref(), d.n_query()], d.values())?;
    if let Some(path) = top1 {
        let best: Vec<i64> = (0..d.n_query())
            .map(|q| d.top1(q).map_or(-1, |(r, _)| r as i64))
            .collect();
        npy::write_npy_i64(path, &[best.len()], &best)?;
    }
    Ok(())
}

//! `fastslow decode`: raw DAVIS346 bulk-endpoint bytes → CSV.
//!
//! Polarity events go to stdout as `t_us,x,y,p` (p = 1 ON, 0 OFF); special events to
//! `--special-out` as `t_us,kind`; IMU samples to `--imu-out`; one summary line to stderr.
//!
//! Transfer splitting matters only for odd-length transfers (their last byte is dropped, as the
//! live decoder does); state carries across transfers. `--transfer-sizes` names a file with one
//! decimal byte count per line (blank lines are skipped); the counts must add up to exactly the
//! input length, otherwise it is an error. Without it the input is cut into 8,192-byte transfers
//! (libcaer's default transfer size).

use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use fastslow::davis346::wire::{Decoder, DecoderConfig, Sideband, TimeBase};

/// Transfer size used when `--transfer-sizes` is not given, bytes.
pub const DEFAULT_TRANSFER_BYTES: usize = 8192;

/// Arguments of `fastslow decode`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Raw bulk-endpoint bytes (`-` for stdin).
    input: PathBuf,
    /// File of transfer sizes in bytes, one decimal number per line, summing to the input length.
    #[arg(long)]
    transfer_sizes: Option<PathBuf>,
    /// Write special events here as CSV `t_us,kind`.
    #[arg(long)]
    special_out: Option<PathBuf>,
    /// Write IMU samples here as CSV `t_us,accel_x_g,...,gyro_z_dps`.
    #[arg(long)]
    imu_out: Option<PathBuf>,
    /// Time across timestamp resets: `monotonic` continues, `device` restarts at 0 (libcaer).
    #[arg(long, value_enum, default_value_t = TimeBaseArg::Monotonic)]
    time_base: TimeBaseArg,
}

/// `--time-base` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum TimeBaseArg {
    Monotonic,
    Device,
}

/// Reads the whole input (file or stdin).
fn read_input(path: &Path) -> Result<Vec<u8>> {
    let mut bytes = Vec::new();
    if path.as_os_str() == "-" {
        std::io::stdin()
            .lock()
            .read_to_end(&mut bytes)
            .context("reading stdin")?;
    } else {
        bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    }
    Ok(bytes)
}

/// Parses a transfer-size file and checks the sizes add up to `input_len`.
fn read_transfer_sizes(path: &Path, input_len: usize) -> Result<Vec<usize>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut sizes = Vec::new();
    let mut total: usize = 0;
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let size: usize = line
            .parse()
            .with_context(|| format!("{}:{}: not a byte count: {line:?}", path.display(), i + 1))?;
        total = total.saturating_add(size);
        sizes.push(size);
    }
    if total != input_len {
        bail!(
            "{}: transfer sizes add up to {total} bytes but the input has {input_len}",
            path.display()
        );
    }
    Ok(sizes)
}

/// Opens an optional CSV output and writes its header.
fn open_csv(path: Option<&Path>, header: &str) -> Result<Option<BufWriter<File>>> {
    let Some(path) = path else { return Ok(None) };
    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = BufWriter::with_capacity(1 << 16, file);
    writeln!(w, "{header}").with_context(|| format!("writing {}", path.display()))?;
    Ok(Some(w))
}

/// Appends the decimal digits of `v` to `buf`.
fn push_decimal(buf: &mut Vec<u8>, mut v: u64) {
    let mut digits = [0u8; 20];
    let mut n = digits.len();
    loop {
        n -= 1;
        digits[n] = b'0' + (v % 10) as u8;
        v /= 10;
        if v == 0 {
            break;
        }
    }
    buf.extend_from_slice(&digits[n..]);
}

/// Runs `fastslow decode`.
pub fn run(args: Args) -> Result<()> {
    let input = read_input(&args.input)?;
    let sizes = match &args.transfer_sizes {
        Some(path) => read_transfer_sizes(path, input.len())?,
        None => input
            .chunks(DEFAULT_TRANSFER_BYTES)
            .map(<[u8]>::len)
            .collect(),
    };
    let mut specials = open_csv(args.special_out.as_deref(), "t_us,kind")?;
    let mut imu = open_csv(
        args.imu_out.as_deref(),
        "t_us,accel_x_g,accel_y_g,accel_z_g,temp_c,gyro_x_dps,gyro_y_dps,gyro_z_dps",
    )?;
    let time_base = match args.time_base {
        TimeBaseArg::Monotonic => TimeBase::Monotonic,
        TimeBaseArg::Device => TimeBase::Device,
    };
    let mut decoder = Decoder::new(DecoderConfig {
        time_base,
        ..DecoderConfig::default()
    });
    let stdout = std::io::stdout();
    let mut out = BufWriter::with_capacity(1 << 16, stdout.lock());
    out.write_all(b"t_us,x,y,p\n").context("writing stdout")?;
    let mut events = Vec::with_capacity(sizes.iter().copied().max().unwrap_or(0) / 2);
    let mut side = Sideband::default();
    let mut line = Vec::with_capacity(1 << 16);
    let mut offset = 0usize;
    for size in sizes {
        let transfer = input
            .get(offset..offset + size)
            .context("transfer past the end of the input")?;
        offset += size;
        events.clear();
        side.clear();
        decoder.decode(transfer, &mut events, &mut side);
        line.clear();
        for e in &events {
            push_decimal(&mut line, e.t_us);
            line.push(b',');
            push_decimal(&mut line, e.x as u64);
            line.push(b',');
            push_decimal(&mut line, e.y as u64);
            line.push(b',');
            line.push(b'0' + e.polarity.bit());
            line.push(b'\n');
        }
        out.write_all(&line).context("writing stdout")?;
        if let Some(w) = specials.as_mut() {
            for s in &side.specials {
                writeln!(w, "{},{}", s.t_us, s.kind).context("writing special events")?;
            }
        }
        if let Some(w) = imu.as_mut() {
            for s in &side.imu {
                let [ax, ay, az] = s.accel_g;
                let [gx, gy, gz] = s.gyro_dps;
                writeln!(w, "{},{ax},{ay},{az},{},{gx},{gy},{gz}", s.t_us, s.temp_c)
                    .context("writing IMU samples")?;
            }
        }
        for frame in side.frames.drain(..) {
            decoder.recycle_frame(frame);
        }
    }
    out.flush().context("writing stdout")?;
    for w in [specials.as_mut(), imu.as_mut()].into_iter().flatten() {
        w.flush().context("writing CSV output")?;
    }
    eprintln!("decode: {}", decoder.stats());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimal_formatting() {
        let mut b = Vec::new();
        for v in [0, 7, 10, 12345, u64::MAX] {
            b.clear();
            push_decimal(&mut b, v);
            assert_eq!(b, v.to_string().as_bytes());
        }
    }

    #[test]
    fn transfer_sizes_are_checked() {
        let dir = std::env::temp_dir().join(format!("fastslow-wire-sizes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("sizes.txt");
        std::fs::write(&p, "4\n\n 6 \n").unwrap();
        assert_eq!(read_transfer_sizes(&p, 10).unwrap(), vec![4, 6]);
        let e = read_transfer_sizes(&p, 11).unwrap_err().to_string();
        assert!(e.contains("add up to 10") && e.contains("11"), "{e}");
        std::fs::write(&p, "4\nfour\n").unwrap();
        let e = format!("{:#}", read_transfer_sizes(&p, 8).unwrap_err());
        assert!(e.contains("sizes.txt:2"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

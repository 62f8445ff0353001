//! `fastslow decode`: DAVIS346 event data → CSV.
//!
//! The input format is detected from its first bytes: a fastslow recording (`fastslow record`:
//! transfers with their boundaries, plus bias writes, which go to `--bias-out`), jAER AEDAT 2.0
//! (timestamps printed as stored, unwrapped to 64 bit), DV AEDAT 4.0 (timestamps as stored, µs
//! since the epoch), or else raw bulk-endpoint bytes.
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
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use fastslow::aedat::{self, Aedat2Options, Aedat2Reader, Aedat4Reader};
use fastslow::davis346::bias::BiasAddress;
use fastslow::davis346::wire::{Decoder, DecoderConfig, Sideband, TimeBase};
use fastslow::events::Event;
use fastslow::recording::{self, RecordRef, RecordingReader};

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
    /// Write the bias writes of a fastslow recording here as CSV `t_us,bias,word`.
    #[arg(long)]
    bias_out: Option<PathBuf>,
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

/// Bytes read from the start of the input to tell its format.
const HEAD_BYTES: usize = 16;

/// Opens the input (file or `-` for stdin) as a stream and reads its first [`HEAD_BYTES`] bytes
/// for format detection; the returned reader yields the whole input, head included. Recordings
/// and AEDAT files are decoded from this stream, so multi-gigabyte files are never held in memory.
fn open_input(path: &Path) -> Result<(Vec<u8>, Box<dyn Read>)> {
    let mut source: Box<dyn Read> = if path.as_os_str() == "-" {
        Box::new(std::io::stdin())
    } else {
        let file = File::open(path).with_context(|| format!("reading {}", path.display()))?;
        Box::new(BufReader::with_capacity(1 << 20, file))
    };
    let mut head = Vec::with_capacity(HEAD_BYTES);
    (&mut source)
        .take(HEAD_BYTES as u64)
        .read_to_end(&mut head)
        .with_context(|| format!("reading {}", path.display()))?;
    let stream = std::io::Cursor::new(head.clone()).chain(source);
    Ok((head, Box::new(stream)))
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

/// What `INPUT` holds, from its first bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum InputFormat {
    /// Raw bulk-endpoint bytes (anything unrecognised).
    Raw,
    /// A fastslow recording (`fastslow record`): transfers plus bias writes.
    Recording,
    /// jAER AEDAT 2.0.
    Aedat2,
    /// iniVation DV AEDAT 4.0.
    Aedat4,
}

fn detect(input: &[u8]) -> InputFormat {
    if recording::is_recording(input) {
        return InputFormat::Recording;
    }
    match aedat::detect_format(input) {
        Some(aedat::Format::Aedat2) => InputFormat::Aedat2,
        Some(aedat::Format::Aedat4) => InputFormat::Aedat4,
        None => InputFormat::Raw,
    }
}

/// The CSV outputs of one run.
struct Outputs<W: Write> {
    events: W,
    specials: Option<BufWriter<File>>,
    imu: Option<BufWriter<File>>,
    bias: Option<BufWriter<File>>,
    line: Vec<u8>,
}

impl<W: Write> Outputs<W> {
    /// Formats `events` as `t_us,x,y,p` lines into one buffer and writes it.
    fn write_events(&mut self, events: &[Event]) -> Result<()> {
        self.line.clear();
        for e in events {
            push_decimal(&mut self.line, e.t_us);
            self.line.push(b',');
            push_decimal(&mut self.line, e.x as u64);
            self.line.push(b',');
            push_decimal(&mut self.line, e.y as u64);
            self.line.push(b',');
            self.line.push(b'0' + e.polarity.bit());
            self.line.push(b'\n');
        }
        self.events.write_all(&self.line).context("writing stdout")
    }

    fn write_sideband(&mut self, side: &Sideband) -> Result<()> {
        if let Some(w) = self.specials.as_mut() {
            for s in &side.specials {
                writeln!(w, "{},{}", s.t_us, s.kind).context("writing special events")?;
            }
        }
        if let Some(w) = self.imu.as_mut() {
            for s in &side.imu {
                let [ax, ay, az] = s.accel_g;
                let [gx, gy, gz] = s.gyro_dps;
                writeln!(w, "{},{ax},{ay},{az},{},{gx},{gy},{gz}", s.t_us, s.temp_c)
                    .context("writing IMU samples")?;
            }
        }
        Ok(())
    }

    fn write_bias(&mut self, t_us: u64, bias: BiasAddress, word: u16) -> Result<()> {
        if let Some(w) = self.bias.as_mut() {
            writeln!(w, "{t_us},{bias},0x{word:04X}").context("writing bias writes")?;
        }
        Ok(())
    }

    fn flush(&mut self) -> Result<()> {
        self.events.flush().context("writing stdout")?;
        for w in [
            self.specials.as_mut(),
            self.imu.as_mut(),
            self.bias.as_mut(),
        ]
        .into_iter()
        .flatten()
        {
            w.flush().context("writing CSV output")?;
        }
        Ok(())
    }
}

/// Runs `fastslow decode`.
pub fn run(args: Args) -> Result<()> {
    let (head, mut input) = open_input(&args.input)?;
    let name = args.input.display().to_string();
    let format = detect(&head);
    if format != InputFormat::Raw && args.transfer_sizes.is_some() {
        bail!("{name}: --transfer-sizes applies to raw bulk bytes, but this is a {format:?} file");
    }
    let stdout = std::io::stdout();
    let mut out = Outputs {
        events: BufWriter::with_capacity(1 << 16, stdout.lock()),
        specials: open_csv(args.special_out.as_deref(), "t_us,kind")?,
        imu: open_csv(
            args.imu_out.as_deref(),
            "t_us,accel_x_g,accel_y_g,accel_z_g,temp_c,gyro_x_dps,gyro_y_dps,gyro_z_dps",
        )?,
        bias: open_csv(args.bias_out.as_deref(), "t_us,bias,word")?,
        line: Vec::with_capacity(1 << 16),
    };
    out.events
        .write_all(b"t_us,x,y,p\n")
        .context("writing stdout")?;
    let time_base = match args.time_base {
        TimeBaseArg::Monotonic => TimeBase::Monotonic,
        TimeBaseArg::Device => TimeBase::Device,
    };
    let summary = match format {
        InputFormat::Raw => {
            // Raw bytes carry no framing: the transfer split needs the whole length up front.
            let mut bytes = Vec::new();
            input
                .read_to_end(&mut bytes)
                .with_context(|| format!("reading {name}"))?;
            let input = bytes;
            let sizes = match &args.transfer_sizes {
                Some(path) => read_transfer_sizes(path, input.len())?,
                None => input
                    .chunks(DEFAULT_TRANSFER_BYTES)
                    .map(<[u8]>::len)
                    .collect(),
            };
            decode_raw(&input, &sizes, time_base, &mut out)?
        }
        InputFormat::Recording => decode_recording(input, &name, time_base, &mut out)?,
        InputFormat::Aedat2 => {
            let mut reader = Aedat2Reader::with_options(input, &name, Aedat2Options::default())?;
            // AEDAT 2.0 stamps are the camera's µs; print them as stored (unwrapped to 64 bit).
            let offset = reader.first_raw_timestamp_us().unwrap_or(0) as u64;
            let mut events = Vec::with_capacity(1 << 16);
            loop {
                events.clear();
                if reader.read_batch(&mut events)? == 0 {
                    break;
                }
                for e in &mut events {
                    e.t_us += offset;
                }
                out.write_events(&events)?;
            }
            format!("{:?}", reader.stats())
        }
        InputFormat::Aedat4 => {
            let mut reader = Aedat4Reader::new(input, &name)?;
            let mut events = Vec::with_capacity(1 << 16);
            loop {
                events.clear();
                if reader.read_batch(&mut events)? == 0 {
                    break;
                }
                out.write_events(&events)?;
            }
            format!("{:?}", reader.stats())
        }
    };
    out.flush()?;
    eprintln!("decode: {summary}");
    Ok(())
}

/// Decodes raw bulk bytes cut into transfers of `sizes` bytes.
fn decode_raw<W: Write>(
    input: &[u8],
    sizes: &[usize],
    time_base: TimeBase,
    out: &mut Outputs<W>,
) -> Result<String> {
    let mut decoder = Decoder::new(DecoderConfig {
        time_base,
        ..DecoderConfig::default()
    });
    let mut events = Vec::with_capacity(sizes.iter().copied().max().unwrap_or(0) / 2);
    let mut side = Sideband::default();
    let mut offset = 0usize;
    for &size in sizes {
        let transfer = input
            .get(offset..offset + size)
            .context("transfer past the end of the input")?;
        offset += size;
        decode_transfer(&mut decoder, transfer, &mut events, &mut side, out)?;
    }
    Ok(decoder.stats().to_string())
}

/// Decodes one transfer and writes what it held.
fn decode_transfer<W: Write>(
    decoder: &mut Decoder,
    transfer: &[u8],
    events: &mut Vec<Event>,
    side: &mut Sideband,
    out: &mut Outputs<W>,
) -> Result<()> {
    events.clear();
    side.clear();
    decoder.decode(transfer, events, side);
    out.write_events(events)?;
    out.write_sideband(side)?;
    for frame in side.frames.drain(..) {
        decoder.recycle_frame(frame);
    }
    Ok(())
}

/// Decodes a fastslow recording: its transfers in order, its bias writes to `--bias-out`.
fn decode_recording<W: Write>(
    input: impl Read,
    name: &str,
    time_base: TimeBase,
    out: &mut Outputs<W>,
) -> Result<String> {
    let mut reader = RecordingReader::new(input).with_context(|| name.to_owned())?;
    let mut decoder = Decoder::new(DecoderConfig {
        time_base,
        ..DecoderConfig::default()
    });
    let mut events = Vec::new();
    let mut side = Sideband::default();
    let mut buf = Vec::new();
    let mut bias_writes = 0u64;
    while let Some(record) = reader
        .next_into(&mut buf)
        .with_context(|| name.to_owned())?
    {
        match record {
            RecordRef::Transfer(bytes) => {
                decode_transfer(&mut decoder, bytes, &mut events, &mut side, out)?
            }
            RecordRef::BiasWrite { t_us, bias, word } => {
                bias_writes += 1;
                out.write_bias(t_us, bias, word)?;
            }
        }
    }
    Ok(format!("{}, bias writes {bias_writes}", decoder.stats()))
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

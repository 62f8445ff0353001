//! `fastslow decode`: DAVIS346 event data → CSV.
//!
//! The input format is given by `--format`, or detected from its first bytes (`--format auto`,
//! the default): a fastslow recording (`fastslow record`: transfers with their boundaries, plus
//! bias writes, which go to `--bias-out`), jAER AEDAT 2.0 (timestamps printed as stored,
//! unwrapped to 64 bit) or DV AEDAT 4.0 (timestamps as stored, µs since the epoch). Raw
//! bulk-endpoint bytes have no signature: they need `--format raw`; any other input with an
//! unknown signature is refused with an error naming the signatures expected.
//!
//! Polarity events go to stdout as `t_us,x,y,p` (p = 1 ON, 0 OFF); special events to
//! `--special-out` as `t_us,kind`; IMU samples to `--imu-out`; one summary line to stderr. For
//! a fastslow recording the summary also reports its gap records (data the host lost while
//! recording); the decoder resynchronises its time base at each, as the live driver did.
//!
//! Transfer splitting matters only for odd-length transfers (their last byte is dropped, as the
//! live decoder does); state carries across transfers. `--transfer-sizes` names a file with one
//! decimal byte count per line (blank lines are skipped); the counts must add up to exactly the
//! input length, otherwise it is an error (found when the input or the list runs out, so the
//! events before that point have already been printed). Without it the input is cut into
//! 8,192-byte transfers (libcaer's default transfer size).
//!
//! Every format is decoded as a stream, one transfer, packet or batch at a time, so memory stays
//! bounded whatever the length of the input (multi-gigabyte files, pipes, stdin).

use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use fastslow::davis346::bias::BiasAddress;
use fastslow::davis346::wire::{Decoder, DecoderConfig, Sideband, TimeBase};
use fastslow::events::Event;
use fastslow::formats::aedat::{Aedat2Options, Aedat2Reader, Aedat4Reader};
use fastslow::formats::recording::{self, RecordRef, RecordingReader};
use fastslow::formats::{self, Format};

/// Transfer size used when `--transfer-sizes` is not given, bytes.
pub const DEFAULT_TRANSFER_BYTES: usize = 8192;

/// Largest transfer accepted from `--transfer-sizes`, bytes: the recording format's record
/// limit ([`recording::MAX_RECORD_BYTES`], 16 MiB), far above a real bulk transfer (a few
/// hundred KiB), so one bad line cannot make the decoder allocate gigabytes.
pub const MAX_TRANSFER_BYTES: usize = recording::MAX_RECORD_BYTES as usize;

/// Longest line accepted in a `--transfer-sizes` file, bytes (a byte count has at most 20
/// digits; the rest is room for whitespace and a CR).
pub const MAX_SIZE_LINE_BYTES: usize = 64;

/// Arguments of `fastslow decode`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Input file (`-` for stdin): a fastslow recording, AEDAT 2.0, AEDAT 4.0, or raw
    /// bulk-endpoint bytes with `--format raw`.
    input: PathBuf,
    /// Input format; `auto` tells the three formats with a signature apart and refuses
    /// anything else (raw camera bytes have no signature).
    #[arg(long, value_enum, default_value_t = FormatArg::Auto)]
    format: FormatArg,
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

/// `--format` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum FormatArg {
    /// Detect from the signature; unknown signatures are an error.
    Auto,
    /// Raw bulk-endpoint bytes.
    Raw,
    /// A fastslow recording.
    Recording,
    /// jAER AEDAT 2.0.
    Aedat2,
    /// DV AEDAT 4.0.
    Aedat4,
}

/// `--time-base` values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum TimeBaseArg {
    Monotonic,
    Device,
}

/// Opens the input (file or `-` for stdin) as a stream and reads its first
/// [`formats::DETECT_BYTES`] bytes
/// for format detection; the returned reader yields the whole input, head included. Recordings
/// and AEDAT files are decoded from this stream, so multi-gigabyte files are never held in memory.
fn open_input(path: &Path) -> Result<(Vec<u8>, Box<dyn Read>)> {
    let mut source: Box<dyn Read> = if path.as_os_str() == "-" {
        Box::new(std::io::stdin())
    } else {
        let file = File::open(path).with_context(|| format!("reading {}", path.display()))?;
        Box::new(BufReader::with_capacity(1 << 20, file))
    };
    let head =
        formats::read_head(&mut source).with_context(|| format!("reading {}", path.display()))?;
    let stream = std::io::Cursor::new(head.clone()).chain(source);
    Ok((head, Box::new(stream)))
}

/// The transfer sizes of a `--transfer-sizes` file, read one line at a time.
struct TransferSizes {
    path: PathBuf,
    reader: BufReader<File>,
    line: Vec<u8>,
    line_no: u64,
    /// Sum of the sizes read so far, bytes.
    total: u64,
}

impl TransferSizes {
    fn open(path: &Path) -> Result<Self> {
        let file = File::open(path).with_context(|| format!("reading {}", path.display()))?;
        Ok(Self {
            path: path.to_owned(),
            reader: BufReader::new(file),
            line: Vec::with_capacity(MAX_SIZE_LINE_BYTES + 1),
            line_no: 0,
            total: 0,
        })
    }

    /// The next size, `None` at the end of the file; sizes above [`MAX_TRANSFER_BYTES`] and
    /// lines longer than [`MAX_SIZE_LINE_BYTES`] are errors naming the line.
    fn next_size(&mut self) -> Result<Option<usize>> {
        loop {
            self.line.clear();
            let got = (&mut self.reader)
                .take(MAX_SIZE_LINE_BYTES as u64 + 1)
                .read_until(b'\n', &mut self.line)
                .with_context(|| format!("reading {}", self.path.display()))?;
            if got == 0 {
                return Ok(None);
            }
            self.line_no += 1;
            let at = format!("{}:{}", self.path.display(), self.line_no);
            if self.line.len() > MAX_SIZE_LINE_BYTES {
                bail!("{at}: line longer than the limit of {MAX_SIZE_LINE_BYTES} bytes");
            }
            let text = String::from_utf8_lossy(&self.line);
            let text = text.trim();
            if text.is_empty() {
                continue;
            }
            let size: usize = text
                .parse()
                .with_context(|| format!("{at}: not a byte count: {text:?}"))?;
            if size > MAX_TRANSFER_BYTES {
                bail!("{at}: transfer size {size} exceeds the limit of {MAX_TRANSFER_BYTES} bytes");
            }
            self.total += size as u64;
            return Ok(Some(size));
        }
    }

    /// The error for sizes that do not add up to an input of `input_len` bytes; reads the rest
    /// of the file to report the full sum.
    fn mismatch(&mut self, input_len: u64) -> anyhow::Error {
        loop {
            match self.next_size() {
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(e) => return e,
            }
        }
        anyhow::anyhow!(
            "{}: transfer sizes add up to {} bytes but the input has {input_len}",
            self.path.display(),
            self.total
        )
    }
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn read_full(input: &mut impl Read, buf: &mut [u8]) -> std::io::Result<usize> {
    let mut got = 0;
    while got < buf.len() {
        match input.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(got)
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

/// The format `--format` asks for, detecting it for `auto` ([`formats::detect`]); `name`
/// labels the error for an unknown signature or a file that holds no events.
fn choose_format(arg: FormatArg, head: &[u8], name: &str) -> Result<Format> {
    Ok(match arg {
        FormatArg::Raw => Format::Raw,
        FormatArg::Recording => Format::Recording,
        FormatArg::Aedat2 => Format::Aedat2,
        FormatArg::Aedat4 => Format::Aedat4,
        FormatArg::Auto => match formats::detect(head) {
            Some(f) if f.is_event_stream() => f,
            _ => bail!(
                "{name}: {}; raw camera bytes need --format raw",
                formats::refusal(head, &Format::EVENT_STREAMS)
            ),
        },
    })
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
    let (head, input) = open_input(&args.input)?;
    let name = args.input.display().to_string();
    let format = choose_format(args.format, &head, &name)?;
    if format != Format::Raw && args.transfer_sizes.is_some() {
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
        Format::Raw => {
            let sizes = args
                .transfer_sizes
                .as_deref()
                .map(TransferSizes::open)
                .transpose()?;
            decode_raw(input, &name, sizes, time_base, &mut out)?
        }
        Format::Recording => decode_recording(input, &name, time_base, &mut out)?,
        Format::Aedat2 => {
            let mut reader = Aedat2Reader::with_options(input, &name, Aedat2Options::default())?;
            // AEDAT 2.0 stamps are the camera's µs; print them as stored (unwrapped to 64 bit).
            // The reader's events start at 0; the first raw stamp is known once a batch is read.
            let mut events = Vec::with_capacity(1 << 16);
            loop {
                events.clear();
                if reader.read_batch(&mut events)? == 0 {
                    break;
                }
                let offset = u64::from(reader.first_raw_timestamp_us().unwrap_or(0));
                for e in &mut events {
                    e.t_us += offset;
                }
                out.write_events(&events)?;
            }
            format!("{:?}", reader.stats())
        }
        Format::Aedat4 => {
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
        other => bail!("{name}: a {other} file holds no camera events"),
    };
    out.flush()?;
    eprintln!("decode: {summary}");
    Ok(())
}

/// Decodes raw bulk bytes as a stream, cut into transfers of the sizes in `sizes` (or of
/// [`DEFAULT_TRANSFER_BYTES`] when `None`, the last one shorter); memory holds one transfer.
fn decode_raw<W: Write>(
    mut input: impl Read,
    name: &str,
    mut sizes: Option<TransferSizes>,
    time_base: TimeBase,
    out: &mut Outputs<W>,
) -> Result<String> {
    let mut decoder = Decoder::new(DecoderConfig {
        time_base,
        ..DecoderConfig::default()
    });
    let mut events = Vec::with_capacity(DEFAULT_TRANSFER_BYTES / 2);
    let mut side = Sideband::default();
    let mut transfer = vec![0u8; DEFAULT_TRANSFER_BYTES];
    let mut offset = 0u64;
    loop {
        let size = match sizes.as_mut() {
            None => DEFAULT_TRANSFER_BYTES,
            Some(s) => match s.next_size()? {
                Some(size) => size,
                None => {
                    let rest = std::io::copy(&mut input, &mut std::io::sink())
                        .with_context(|| format!("reading {name}"))?;
                    if rest > 0 {
                        return Err(s.mismatch(offset + rest));
                    }
                    break;
                }
            },
        };
        transfer.resize(size, 0);
        let got = read_full(&mut input, &mut transfer)
            .with_context(|| format!("reading {name} at offset {offset}"))?;
        if got < size {
            if let Some(s) = sizes.as_mut() {
                return Err(s.mismatch(offset + got as u64));
            }
            if got > 0 {
                decode_transfer(&mut decoder, &transfer[..got], &mut events, &mut side, out)?;
            }
            break;
        }
        decode_transfer(&mut decoder, &transfer, &mut events, &mut side, out)?;
        offset += size as u64;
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
            // The host lost data here while recording: resynchronise as the live driver did.
            RecordRef::Gap(gap) => decoder.note_loss(gap),
        }
    }
    let s = decoder.stats();
    Ok(format!(
        "{s}, bias writes {bias_writes}; recording version {}: {} gaps ({} transfers, {} bytes \
         lost while recording; {} events discarded resynchronising, {} resynchronisations \
         uncertain)",
        reader.version(),
        s.gaps,
        s.lost_transfers,
        s.lost_bytes,
        s.resync_discarded_events,
        s.resync_uncertain
    ))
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

    fn sizes_of(text: &str) -> Result<Vec<usize>> {
        let dir = std::env::temp_dir().join(format!("fastslow-wire-sizes-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("sizes.txt");
        std::fs::write(&p, text).unwrap();
        let mut s = TransferSizes::open(&p)?;
        let mut v = Vec::new();
        while let Some(n) = s.next_size()? {
            v.push(n);
        }
        Ok(v)
    }

    #[test]
    fn transfer_sizes_are_checked() {
        assert_eq!(sizes_of("4\n\n 6 \r\n").unwrap(), vec![4, 6]);
        let e = format!("{:#}", sizes_of("4\nfour\n").unwrap_err());
        assert!(e.contains("sizes.txt:2: not a byte count"), "{e}");
        let e = format!(
            "{:#}",
            sizes_of(&format!("{}\n", MAX_TRANSFER_BYTES + 1)).unwrap_err()
        );
        assert!(
            e.contains("sizes.txt:1: transfer size 16777217 exceeds the limit"),
            "{e}"
        );
        let e = format!("{:#}", sizes_of(&"7".repeat(1000)).unwrap_err());
        assert!(
            e.contains("sizes.txt:1: line longer than the limit of 64 bytes"),
            "{e}"
        );
    }

    #[test]
    fn unknown_signature_is_refused_naming_the_expected_ones() {
        let e = choose_format(FormatArg::Auto, b"\x23!AER-DAT4.0\r\n", "x").unwrap();
        assert_eq!(e, Format::Aedat4);
        let e = choose_format(FormatArg::Auto, b"$!AER-DAT4.0\r\n", "x.aedat4")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("x.aedat4: offset 0: unknown signature \"$!AER-DAT4.0\"")
                && e.contains("FSLOWRAW")
                && e.contains("--format raw"),
            "{e}"
        );
        let e = choose_format(FormatArg::Auto, b"\x93NUMPY\x01\x00v\x00{", "x.npy")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("x.npy: offset 0: a NumPy .npy file; expected ")
                && e.contains("#!AER-DAT2.0"),
            "{e}"
        );
        assert_eq!(
            choose_format(FormatArg::Raw, b"$!AER", "x").unwrap(),
            Format::Raw
        );
    }
}

//! `fastslow record`: record a camera's raw bulk stream and bias writes to a file.

use std::fs::File;
use std::io::BufWriter;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;

use fastslow::davis346::emulated::{
    EmulatorConfig, MAX_RATE_HZ, SyntheticConfig, SyntheticSource, emulate,
};
use fastslow::davis346::usb::{
    BiasWritten, CameraFilter, Driver, DriverOptions, RusbOptions, Transport, open_camera,
};
use fastslow::davis346::wire::Sideband;
use fastslow::formats::recording::RecordingWriter;

/// Longest recording accepted, seconds (one year): far beyond any real session, and small enough
/// that the deadline it sets cannot overflow the clock.
pub const MAX_RECORD_SECONDS: f64 = 365.0 * 24.0 * 3600.0;

/// Records the raw bulk stream (transfer boundaries kept), every bias write with its device
/// time, and a gap record for every transfer the host could not take, in fastslow's recording
/// format (see `fastslow::formats::recording`).
#[derive(Debug, Parser)]
pub struct Args {
    /// Output file.
    #[arg(long)]
    out: PathBuf,
    /// How long to record, seconds.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Record from the emulated DAVIS346 (synthetic moving bar) instead of a camera.
    #[arg(long)]
    emulated: bool,
    /// Event rate of the emulated camera, events/s (at most 12,000,000, the DAVIS346's maximum).
    #[arg(long, default_value_t = 1_000_000)]
    rate_hz: u64,
    /// Serial number of the camera to open (default: the first one found).
    #[arg(long)]
    serial: Option<String>,
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= MAX_RECORD_SECONDS) {
        anyhow::bail!(
            "--seconds must be a positive number of at most {MAX_RECORD_SECONDS}, got {:?}",
            args.seconds
        );
    }
    if args.rate_hz > MAX_RATE_HZ {
        anyhow::bail!(
            "--rate-hz {} exceeds the limit of {MAX_RATE_HZ} events/s (the DAVIS346's maximum)",
            args.rate_hz
        );
    }
    let transport: Box<dyn Transport> = if args.emulated {
        let source = SyntheticSource::new(SyntheticConfig {
            rate_hz: args.rate_hz,
            ..Default::default()
        });
        Box::new(emulate(EmulatorConfig::default(), Box::new(source)).0)
    } else {
        let filter = CameraFilter {
            serial: args.serial.clone(),
            ..Default::default()
        };
        Box::new(open_camera(&filter, RusbOptions::default()).context("cannot open the camera")?)
    };
    let options = DriverOptions {
        journal_bias_writes: true,
        ..Default::default()
    };
    let mut driver = Driver::open(transport, options)?;
    let file =
        File::create(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut writer = RecordingWriter::new(BufWriter::new(file))?;
    driver.send_default_config()?;
    driver.start()?;

    let mut journal: Vec<BiasWritten> = Vec::with_capacity(64);
    let mut events = Vec::with_capacity(1 << 16);
    let mut side = Sideband::default();
    let (mut transfers, mut decoded, mut gaps) = (0u64, 0u64, 0u64);
    let deadline = Instant::now() + Duration::from_secs_f64(args.seconds);
    while Instant::now() < deadline {
        if let Some(t) = driver.next_transfer(Duration::from_millis(50))? {
            if let Some(gap) = t.gap() {
                writer.write_gap(gap)?;
                gaps += 1;
            }
            writer.write_transfer(t.bytes())?;
            decoded += t.decode(&mut events, &mut side) as u64;
            transfers += 1;
            events.clear();
            side.clear();
        }
        write_journal(&mut driver, &mut journal, &mut writer)?;
    }
    let host = driver.bulk_stats().unwrap_or_default();
    driver.stop()?;
    write_journal(&mut driver, &mut journal, &mut writer)?;
    let device = driver.device_drops()?;
    let bytes = writer.bytes_written();
    writer.finish()?;
    println!(
        "recorded {transfers} transfers ({bytes} bytes, {decoded} events) to {}",
        args.out.display()
    );
    let device_dvs = match (device.mux_dvs_dropped, device.dvs_dropped) {
        (None, None) => "?".into(),
        (a, b) => (a.unwrap_or(0) + b.unwrap_or(0)).to_string(),
    };
    println!(
        "dropped: host {} transfers ({gaps} gap records), device {device_dvs} DVS events",
        host.dropped_transfers,
    );
    Ok(())
}

fn write_journal<T: Transport>(
    driver: &mut Driver<T>,
    journal: &mut Vec<BiasWritten>,
    writer: &mut RecordingWriter<BufWriter<File>>,
) -> anyhow::Result<()> {
    driver.drain_bias_journal(journal);
    for w in journal.drain(..) {
        writer.write_bias(w.t_us, w.bias, w.word)?;
    }
    Ok(())
}

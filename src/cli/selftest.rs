//! `fastslow selftest`: the first thing to run on a new machine with a camera (or, with
//! `--emulated`, without one). Opens the camera, checks its firmware and logic, reads the bias
//! registers back after configuring them, streams for a while, writes a RefrBp change from a
//! second thread and checks that the event rate moves the way a longer refractory period moves
//! it, and reports transfer timing and every loss. One PASS/FAIL line per step; any FAIL (or a
//! step that could not run) makes the command exit non-zero.

use std::sync::Arc;
use std::time::{Duration, Instant};

use clap::{Parser, ValueEnum};

use fastslow::davis346::bias::{BiasAddress, BiasSet};
use fastslow::davis346::emulated::{EmulatorConfig, Faults, SyntheticConfig, SyntheticSource};
use fastslow::davis346::usb::{
    CameraFilter, DeviceControl, Driver, DriverError, DriverOptions, EventStream,
    REQUIRED_FIRMWARE_FX2, REQUIRED_FIRMWARE_FX3, REQUIRED_LOGIC_PATCH, REQUIRED_LOGIC_VERSION,
    RusbOptions, Transport, open_camera,
};
use fastslow::davis346::wire::Sideband;
use fastslow::runtime::LatencyHistogram;
use fastslow::sim::traversal::SpeedProfile;
use fastslow::sim::{SimConfig, Simulator};
use fastslow::source::EventSource;

/// Longest streaming phase accepted, seconds.
pub const MAX_SECONDS: f64 = 600.0;
/// Camera time after the RefrBp write lands before the rate is measured again, µs (the bias
/// settles and the refractory period of pixels that fired under the old bias runs out).
const SETTLE_US: u64 = 200_000;
/// How long the stream runs after the RefrBp write, camera µs.
const AFTER_US: u64 = 1_500_000;
/// Fewest events per second before the write for the response to be judged.
const MIN_RATE_HZ: f64 = 1_000.0;
/// The rate after the write must be below this fraction of the rate before.
const RESPONSE_RATIO: f64 = 0.8;
/// The RefrBp current after the write, as a fraction of the configured one (fine code divided
/// by this).
const REFR_DIVISOR: u8 = 8;

/// Checks a camera end to end and prints PASS/FAIL per step: open, versions, bias read-back,
/// streaming (transfer timing), a RefrBp change (the rate must fall), losses.
#[derive(Debug, Parser)]
pub struct Args {
    /// Test the emulated DAVIS346 (fed by the bias-aware simulator) instead of a camera.
    #[arg(long)]
    emulated: bool,
    /// Serial number of the camera to open (default: the first one found).
    #[arg(long)]
    serial: Option<String>,
    /// How long to stream before the RefrBp change, seconds.
    #[arg(long, default_value_t = 5.0)]
    seconds: f64,
    /// A fault for the emulated camera to show, so that the matching step fails (with
    /// `--emulated` only).
    #[arg(long, value_enum)]
    fault: Option<Fault>,
}

/// Faults the emulated camera can be given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Fault {
    /// Firmware 5, one below what the driver needs: the version step fails.
    OldFirmware,
    /// A source that ignores bias writes: the RefrBp step fails.
    DeafBiases,
    /// Every 50th bulk transfer lost at the host: the loss step fails.
    LoseTransfers,
}

/// One step's verdict.
struct Step {
    name: &'static str,
    pass: bool,
    detail: String,
}

#[derive(Default)]
struct Report {
    steps: Vec<Step>,
}

impl Report {
    fn add(&mut self, name: &'static str, pass: bool, detail: impl Into<String>) -> bool {
        let step = Step {
            name,
            pass,
            detail: detail.into(),
        };
        println!(
            "{} {:<9} {}",
            if step.pass { "PASS" } else { "FAIL" },
            step.name,
            step.detail
        );
        self.steps.push(step);
        pass
    }

    fn finish(self, not_run: &[&str]) -> anyhow::Result<()> {
        for name in not_run {
            println!("SKIP {name:<9} not run after an earlier failure");
        }
        let failed: Vec<&str> = self
            .steps
            .iter()
            .filter(|s| !s.pass)
            .map(|s| s.name)
            .collect();
        let total = self.steps.len() + not_run.len();
        if failed.is_empty() && not_run.is_empty() {
            println!("selftest: all {total} steps passed");
            Ok(())
        } else {
            anyhow::bail!(
                "selftest: {} of {total} steps failed ({}){}",
                failed.len(),
                failed.join(", "),
                if not_run.is_empty() {
                    String::new()
                } else {
                    format!(", {} not run", not_run.len())
                }
            )
        }
    }
}

const STEPS: [&str; 6] = ["open", "versions", "biases", "stream", "refrbp", "losses"];

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(args.seconds.is_finite() && args.seconds >= 1.0 && args.seconds <= MAX_SECONDS) {
        anyhow::bail!(
            "--seconds must be between 1 and {MAX_SECONDS}, got {:?}",
            args.seconds
        );
    }
    if args.fault.is_some() && !args.emulated {
        anyhow::bail!("--fault needs --emulated (a real camera's faults are its own)");
    }
    let mut report = Report::default();
    // 1. Open.
    let transport = match open(&args) {
        Ok((t, detail)) => {
            report.add("open", true, detail);
            t
        }
        Err(e) => {
            report.add("open", false, format!("{e:#}"));
            return report.finish(&STEPS[1..]);
        }
    };
    // 2. Versions (the driver's gate), then what the camera reports.
    let options = DriverOptions {
        sleeps: if args.emulated {
            fastslow::davis346::usb::StartSleeps::NONE
        } else {
            fastslow::davis346::usb::StartSleeps::SPEC
        },
        ..DriverOptions::default()
    };
    let mut driver = match Driver::open(transport, options) {
        Ok(d) => {
            let id = d.identity();
            let fw = if id.is_fx3() {
                REQUIRED_FIRMWARE_FX3
            } else {
                REQUIRED_FIRMWARE_FX2
            };
            let info = d.info();
            report.add(
                "versions",
                true,
                format!(
                    "firmware {} (needs ≥ {fw}), logic {} (needs {REQUIRED_LOGIC_VERSION}), \
                     patch {} (needs ≥ {REQUIRED_LOGIC_PATCH}), chip {}, {}×{} DVS",
                    id.firmware_version,
                    info.logic_version,
                    info.logic_patch,
                    info.chip_id,
                    info.dvs_columns,
                    info.dvs_rows
                ),
            );
            d
        }
        Err(e) => {
            let step = if matches!(e, DriverError::VersionMismatch { .. }) {
                "versions"
            } else {
                "open"
            };
            report.add(step, false, e.to_string());
            return report.finish(&STEPS[2..]);
        }
    };
    // 3. Configure, then read every bias register back.
    let written = options.biases;
    let readback = driver
        .send_default_config()
        .and_then(|()| driver.read_biases());
    match readback {
        Ok(read) => {
            let wrong: Vec<String> = BiasAddress::ALL
                .iter()
                .filter(|&&b| read.word(b) != written.word(b))
                .map(|&b| {
                    format!(
                        "{b:?} wrote {:#06x} read {:#06x}",
                        written.word(b),
                        read.word(b)
                    )
                })
                .collect();
            let n = BiasAddress::ALL.len();
            if wrong.is_empty() {
                report.add(
                    "biases",
                    true,
                    format!("{n} bias registers read back as written"),
                );
            } else {
                report.add(
                    "biases",
                    false,
                    format!("{} of {n} differ: {}", wrong.len(), wrong.join(", ")),
                );
            }
        }
        Err(e) => {
            report.add("biases", false, e.to_string());
            return report.finish(&STEPS[3..]);
        }
    }
    // 4–6. Stream, change RefrBp from another thread, count losses.
    if let Err(e) = driver.start() {
        report.add("stream", false, format!("start: {e}"));
        return report.finish(&STEPS[4..]);
    }
    let (control, stream) = match driver.split() {
        Ok(parts) => parts,
        Err(e) => {
            report.add("stream", false, e.to_string());
            return report.finish(&STEPS[4..]);
        }
    };
    let control = Arc::new(control);
    let outcome = stream_and_respond(&control, stream, written, args.seconds, &mut report);
    if let Err(e) = control.stop() {
        report.add("stop", false, e.to_string());
    }
    match outcome {
        Ok(()) => report.finish(&[]),
        Err(not_run) => report.finish(not_run),
    }
}

/// Opens the camera or the emulated one; returns the transport and what was opened.
fn open(args: &Args) -> anyhow::Result<(Box<dyn Transport>, String)> {
    if args.emulated {
        let mut config = EmulatorConfig::default();
        match args.fault {
            Some(Fault::OldFirmware) => {
                config.identity.firmware_version = REQUIRED_FIRMWARE_FX3 - 1;
            }
            Some(Fault::LoseTransfers) => {
                config.faults = Faults {
                    drop_transfer_every: Some(50),
                    ..Faults::default()
                };
            }
            _ => {}
        }
        let source: Box<dyn EventSource> = if args.fault == Some(Fault::DeafBiases) {
            Box::new(SyntheticSource::new(SyntheticConfig::default()))
        } else {
            // A bright corridor at a steady 1 m/s, long enough for the whole test.
            let sim = Simulator::new(SimConfig {
                speed_profile: SpeedProfile::Constant,
                route_length_m: 60.0,
                ..SimConfig::default()
            })?;
            Box::new(sim)
        };
        let detail = format!(
            "emulated DAVIS346 {} ({}), fed by {}",
            config.identity.serial,
            config.identity.speed,
            if args.fault == Some(Fault::DeafBiases) {
                "a synthetic pattern that ignores biases"
            } else {
                "the bias-aware simulator"
            }
        );
        let (t, _handle) = fastslow::davis346::emulated::emulate(config, source);
        return Ok((Box::new(t), detail));
    }
    let filter = CameraFilter {
        serial: args.serial.clone(),
        ..CameraFilter::default()
    };
    let t = open_camera(&filter, RusbOptions::default())?;
    let id = t.identity().clone();
    let placement = t
        .event_thread_placement()
        .map(|p| {
            let mut s = format!("USB event thread {p}");
            for w in &p.warnings {
                s.push_str(&format!(" ({w})"));
            }
            s
        })
        .unwrap_or_default();
    Ok((
        Box::new(t),
        format!(
            "camera {} at {:03}:{:03}, {}; {placement}",
            id.serial, id.bus, id.address, id.speed
        ),
    ))
}

/// The RefrBp write made from a second thread while the stream is consumed.
enum Write {
    /// Not yet made (still measuring the rate before).
    NotYet,
    /// In progress on its thread.
    Running(std::thread::JoinHandle<Result<(Duration, u64), DriverError>>),
    /// Done: how long it took and the device time when it was acknowledged, µs.
    Done(Result<(Duration, u64), DriverError>),
}

/// Events counted per camera-time span.
#[derive(Default)]
struct Span {
    events: u64,
    from_us: Option<u64>,
    to_us: u64,
}

impl Span {
    fn rate_hz(&self) -> f64 {
        match self.from_us {
            Some(f) if self.to_us > f => self.events as f64 * 1e6 / (self.to_us - f) as f64,
            _ => 0.0,
        }
    }
}

/// Streams for `seconds`, writes a lower RefrBp from a second thread, streams on, and reports
/// the stream, the response and the losses. `Err` holds the steps that could not run.
fn stream_and_respond(
    control: &Arc<DeviceControl>,
    mut stream: EventStream,
    written: BiasSet,
    seconds: f64,
    report: &mut Report,
) -> Result<(), &'static [&'static str]> {
    let device_before = control.device_drops().ok();
    let mut events = Vec::with_capacity(1 << 16);
    let mut side = Sideband::default();
    let mut gaps = LatencyHistogram::new("transfer_gap");
    let (mut transfers, mut bytes) = (0u64, 0u64);
    let mut last_taken: Option<Instant> = None;
    let mut before = Span::default();
    let mut after = Span::default();
    let phase = Duration::from_secs_f64(seconds);
    let t0 = Instant::now();
    let mut write = Write::NotYet;
    // Camera time from which the rate after the write is counted, once the write is acked.
    let mut after_from: Option<u64> = None;
    let old = written.word(BiasAddress::RefrBp);
    let new = lowered_refrbp(&written);
    loop {
        match stream.next_transfer(Duration::from_millis(100)) {
            Err(e) => {
                report.add("stream", false, e.to_string());
                return Err(&["refrbp", "losses"]);
            }
            Ok(None) => {}
            Ok(Some(t)) => {
                let now = Instant::now();
                if let Some(prev) = last_taken {
                    gaps.record_us(u64::try_from((now - prev).as_micros()).unwrap_or(u64::MAX));
                }
                last_taken = Some(now);
                transfers += 1;
                bytes += t.bytes().len() as u64;
                events.clear();
                t.decode(&mut events, &mut side);
                side.clear();
                for e in &events {
                    let span = match (&write, after_from) {
                        (Write::NotYet, _) => &mut before,
                        (_, Some(from)) if e.t_us >= from => &mut after,
                        _ => continue,
                    };
                    span.events += 1;
                    span.from_us.get_or_insert(e.t_us);
                    span.to_us = e.t_us;
                }
            }
        }
        match write {
            Write::NotYet if t0.elapsed() >= phase => {
                let c = Arc::clone(control);
                write = Write::Running(std::thread::spawn(move || {
                    let t = Instant::now();
                    c.write_biases(&[(BiasAddress::RefrBp, new)])?;
                    Ok((t.elapsed(), c.device_time_us()))
                }));
            }
            Write::Running(w) if w.is_finished() => {
                let r = w.join().unwrap_or_else(|_| {
                    Err(DriverError::Usb(fastslow::davis346::usb::UsbError::Other(
                        "the bias-writing thread panicked".into(),
                    )))
                });
                let failed = r.is_err();
                if let Ok((_, acked_at_us)) = &r {
                    after_from = Some(acked_at_us + SETTLE_US);
                }
                write = Write::Done(r);
                if failed {
                    break;
                }
            }
            other => write = other,
        }
        if let Some(from) = after_from
            && stream.device_time_us() >= from + AFTER_US
        {
            break;
        }
        if t0.elapsed() > phase + Duration::from_secs(30) {
            report.add("stream", false, "the stream stopped advancing camera time");
            return Err(&["refrbp", "losses"]);
        }
    }
    let write_result = match write {
        Write::Done(r) => Some(r),
        _ => None,
    };
    // 4. The stream and its timing.
    let stream_ok = transfers > 0 && before.events > 0;
    report.add(
        "stream",
        stream_ok,
        format!(
            "{transfers} transfers, {:.1} MB, {:.0} events/s before the change; \
             host time between transfers p50 {} µs, p99 {} µs, max {} µs",
            bytes as f64 / 1e6,
            before.rate_hz(),
            gaps.quantile_us(0.5),
            gaps.quantile_us(0.99),
            gaps.max_us()
        ),
    );
    // 5. The RefrBp response.
    match write_result {
        Some(Ok((took, _))) => {
            let (r0, r1) = (before.rate_hz(), after.rate_hz());
            let detail = format!(
                "RefrBp {old:#06x} → {new:#06x} (current ÷ {REFR_DIVISOR}) acknowledged in {} µs \
                 from a second thread; rate {r0:.0} → {r1:.0} events/s",
                took.as_micros()
            );
            if r0 < MIN_RATE_HZ {
                report.add(
                    "refrbp",
                    false,
                    format!(
                        "{detail}: too few events to judge (point the camera at a moving scene)"
                    ),
                );
            } else {
                let ok = r1 < RESPONSE_RATIO * r0;
                report.add(
                    "refrbp",
                    ok,
                    if ok {
                        format!("{detail}, fell as a longer refractory period makes it")
                    } else {
                        format!(
                            "{detail}: expected below {:.0} (× {RESPONSE_RATIO})",
                            RESPONSE_RATIO * r0
                        )
                    },
                );
            }
            // Put the configured value back.
            let _ = control.write_biases(&[(BiasAddress::RefrBp, old)]);
        }
        Some(Err(e)) => {
            report.add("refrbp", false, format!("the write failed: {e}"));
        }
        None => {
            report.add("refrbp", false, "the write was never made");
        }
    }
    // 6. Losses: the host ring, the decoder, the camera's own counters.
    let host = stream.bulk_stats();
    let ds = *stream.decode_stats();
    let device_after = control.device_drops().ok();
    let device = match (device_before, device_after) {
        (Some(b), Some(a)) => {
            let sum = |d: fastslow::davis346::usb::DeviceDrops| {
                d.mux_dvs_dropped.unwrap_or(0)
                    + d.dvs_dropped.unwrap_or(0)
                    + d.extinput_dropped.unwrap_or(0)
            };
            Some(sum(a).saturating_sub(sum(b)))
        }
        _ => None,
    };
    let decoder = ds.invalid_x + ds.resync_discarded_events;
    let lost = host.dropped_transfers > 0 || decoder > 0 || device != Some(0);
    report.add(
        "losses",
        !lost,
        format!(
            "host ring {} transfers ({} bytes), decoder {} events ({} resyncs), camera {}",
            host.dropped_transfers,
            host.dropped_bytes,
            decoder,
            ds.gaps,
            device.map_or_else(|| "counters unreadable".into(), |d| format!("{d} events"))
        ),
    );
    Ok(())
}

/// RefrBp with its fine code divided by [`REFR_DIVISOR`] (at least 1): a smaller refractory
/// current, a longer refractory period, fewer events from busy pixels.
fn lowered_refrbp(set: &BiasSet) -> u16 {
    let mut s = *set;
    if let Some(mut cf) = s.coarse_fine(BiasAddress::RefrBp) {
        cf.fine = (cf.fine / REFR_DIVISOR).max(1);
        let _ = s.set_coarse_fine(BiasAddress::RefrBp, cf);
    }
    s.word(BiasAddress::RefrBp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lowered_refrbp_is_a_smaller_current_of_the_same_coarse_range() {
        let set = BiasSet::libcaer_defaults();
        let new = lowered_refrbp(&set);
        let mut s = set;
        s.set_word(BiasAddress::RefrBp, new).unwrap();
        let (a, b) = (
            set.coarse_fine(BiasAddress::RefrBp).unwrap(),
            s.coarse_fine(BiasAddress::RefrBp).unwrap(),
        );
        assert_eq!(a.coarse, b.coarse);
        assert!(
            b.fine >= 1 && b.fine <= a.fine / REFR_DIVISOR.max(1) + 1,
            "{a:?} {b:?}"
        );
        assert_ne!(new, set.word(BiasAddress::RefrBp));
    }

    #[test]
    fn a_span_rate_is_events_per_camera_second() {
        let s = Span {
            events: 500,
            from_us: Some(1_000_000),
            to_us: 1_500_000,
        };
        assert_eq!(s.rate_hz(), 1000.0);
        assert_eq!(Span::default().rate_hz(), 0.0);
    }
}

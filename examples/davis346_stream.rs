//! Streams from the first DAVIS346 (or the emulated one) and prints the event rate every 300 ms
//! with the current bias words. Exits cleanly on Ctrl-C.
//!
//! ```text
//! cargo run --release --example davis346_stream              # first camera found
//! cargo run --release --example davis346_stream -- --emulated
//! ```

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use fastslow::davis346::bias::BiasAddress;
use fastslow::davis346::emulated::{EmulatorConfig, SyntheticConfig, SyntheticSource, emulate};
use fastslow::davis346::usb::{
    CameraFilter, Driver, DriverOptions, RusbOptions, Transport, open_camera,
};
use fastslow::davis346::wire::Sideband;

const REPORT_EVERY: Duration = Duration::from_millis(300);
const SHOWN_BIASES: [BiasAddress; 6] = [
    BiasAddress::PrBp,
    BiasAddress::PrSFBp,
    BiasAddress::DiffBn,
    BiasAddress::OnBn,
    BiasAddress::OffBn,
    BiasAddress::RefrBp,
];

fn main() -> anyhow::Result<()> {
    let emulated = std::env::args().any(|a| a == "--emulated");
    let transport: Box<dyn Transport> = if emulated {
        let source = SyntheticSource::new(SyntheticConfig::default());
        Box::new(emulate(EmulatorConfig::default(), Box::new(source)).0)
    } else {
        Box::new(open_camera(
            &CameraFilter::default(),
            RusbOptions::default(),
        )?)
    };
    let mut driver = Driver::open(transport, DriverOptions::default())?;
    let id = driver.identity().clone();
    println!(
        "{} serial {} on bus {} address {} ({}), firmware {}, logic {}.{}",
        driver.info().chip_name(),
        id.serial,
        id.bus,
        id.address,
        id.speed,
        id.firmware_version,
        driver.info().logic_version,
        driver.info().logic_patch
    );
    driver.send_default_config()?;
    driver.start()?;

    let running = Arc::new(AtomicBool::new(true));
    let flag = Arc::clone(&running);
    ctrlc::set_handler(move || flag.store(false, Ordering::Release))?;

    let mut events = Vec::with_capacity(1 << 16);
    let mut side = Sideband::default();
    let (mut count, mut last) = (0u64, Instant::now());
    while running.load(Ordering::Acquire) {
        if let Some(n) = driver.next_events(Duration::from_millis(50), &mut events, &mut side)? {
            count += n as u64;
            events.clear();
            side.clear();
        }
        let elapsed = last.elapsed();
        if elapsed >= REPORT_EVERY {
            let rate = count as f64 / elapsed.as_secs_f64();
            let words: Vec<String> = driver
                .biases()
                .map(|b| {
                    SHOWN_BIASES
                        .iter()
                        .map(|&a| format!("{a}={:#06x}", b.word(a)))
                        .collect()
                })
                .unwrap_or_default();
            let drops = driver.bulk_stats().map_or(0, |s| s.dropped_transfers);
            println!(
                "{:>10.0} events/s  t={:>9} µs  host drops {drops}  {}",
                rate,
                driver.device_time_us(),
                words.join(" ")
            );
            count = 0;
            last = Instant::now();
        }
    }
    driver.stop()?;
    println!("stopped");
    Ok(())
}

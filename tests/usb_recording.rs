//! Recording the emulated camera's stream: what is read back decodes to exactly the events the
//! driver decoded live, and every bias write is there with its device time.

use std::process::Command;
use std::time::Duration;

use fastslow::davis346::bias::{BiasAddress, BiasSet};
use fastslow::davis346::emulated::{
    EmulatorConfig, Pacing, SyntheticConfig, SyntheticSource, emulate,
};
use fastslow::davis346::usb::{BiasWritten, Driver, DriverOptions, StartSleeps, decoder_config};
use fastslow::davis346::wire::{Decoder, Sideband};
use fastslow::formats::recording::{Record, RecordingReader, RecordingWriter};
use fastslow::formats::{Format, detect};

#[test]
fn recorded_stream_decodes_to_the_live_events() {
    let source = SyntheticSource::new(SyntheticConfig {
        rate_hz: 5_000_000,
        ..Default::default()
    });
    let config = EmulatorConfig {
        pacing: Pacing::AsFastAsPossible,
        ..Default::default()
    };
    let (transport, _) = emulate(config, Box::new(source));
    let options = DriverOptions {
        sleeps: StartSleeps::NONE,
        journal_bias_writes: true,
        ..Default::default()
    };
    let mut driver = Driver::open(transport, options).unwrap();
    driver.send_default_config().unwrap();
    driver.start().unwrap();
    let mut writer = RecordingWriter::new(Vec::new()).unwrap();
    let mut journal: Vec<BiasWritten> = Vec::new();
    let (mut live, mut side) = (Vec::new(), Sideband::default());
    let mut wrote = false;
    while live.len() < 200_000 {
        let t = driver
            .next_transfer(Duration::from_secs(5))
            .unwrap()
            .unwrap();
        writer.write_transfer(t.bytes()).unwrap();
        t.decode(&mut live, &mut side);
        if !wrote && live.len() > 100_000 {
            driver.write_bias(BiasAddress::RefrBp, 0x41ED).unwrap();
            wrote = true;
        }
        driver.drain_bias_journal(&mut journal);
        for w in journal.drain(..) {
            writer.write_bias(w.t_us, w.bias, w.word).unwrap();
        }
    }
    driver.stop().unwrap();
    let bytes = writer.finish().unwrap();
    assert_eq!(detect(&bytes), Some(Format::Recording));

    let mut decoder = Decoder::new(decoder_config(driver.info()));
    let (mut replayed, mut side) = (Vec::new(), Sideband::default());
    let mut biases = Vec::new();
    for r in RecordingReader::new(&bytes[..]).unwrap() {
        match r.unwrap() {
            Record::Transfer(b) => {
                decoder.decode(&b, &mut replayed, &mut side);
            }
            Record::BiasWrite { t_us, bias, word } => biases.push((t_us, bias, word)),
            Record::Gap(g) => decoder.note_loss(g),
        }
    }
    assert_eq!(replayed, live);
    let defaults: Vec<_> = BiasSet::libcaer_defaults()
        .iter()
        .map(|(b, w)| (0, b, w))
        .collect();
    assert_eq!(biases[..28], defaults[..]);
    assert_eq!(biases.len(), 29);
    let (t, bias, word) = biases[28];
    assert_eq!((bias, word), (BiasAddress::RefrBp, 0x41ED));
    assert!(t > 0 && t <= live.last().unwrap().t_us);
}

#[test]
fn record_cli_writes_a_readable_file() {
    let out = std::env::temp_dir().join(format!("fastslow-record-{}.raw", std::process::id()));
    let status = Command::new(env!("CARGO_BIN_EXE_fastslow"))
        .args(["record", "--emulated", "--seconds", "0.4", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(status.success());
    let bytes = std::fs::read(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    let mut decoder = Decoder::default();
    let (mut events, mut side) = (Vec::new(), Sideband::default());
    let (mut transfers, mut bias_writes) = (0, 0);
    for r in RecordingReader::new(&bytes[..]).unwrap() {
        match r.unwrap() {
            Record::Transfer(b) => {
                transfers += 1;
                decoder.decode(&b, &mut events, &mut side);
            }
            Record::BiasWrite { .. } => bias_writes += 1,
            Record::Gap(g) => panic!("the emulated camera lost nothing, yet {g:?}"),
        }
    }
    assert_eq!(bias_writes, 28, "the default configuration's biases");
    assert!(transfers > 10);
    // 1 M events/s for 0.4 s of streaming (the clock starts after the start sequence).
    assert!(events.len() > 50_000, "{} events", events.len());
    assert_eq!(decoder.stats().dropped_total(), 0);
    assert!(events.windows(2).all(|w| w[0].t_us <= w[1].t_us));
}

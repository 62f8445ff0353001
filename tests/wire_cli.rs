//! `fastslow decode` end to end: the binary on small encoded streams, on stdin, with transfer
//! sizes, and on bad input.

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use fastslow::davis346::wire::{Encoder, ImuRaw, SpecialKind};
use fastslow::events::{Event, Polarity};

const BIN: &str = env!("CARGO_BIN_EXE_fastslow");

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("fastslow-wire-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// Two events, a wrap, a reset, an external pulse and one IMU sample.
fn stream() -> Vec<u8> {
    let mut enc = Encoder::default();
    let mut out = Vec::new();
    let events = [
        Event::new(10, 3, 4, Polarity::On),
        Event::new(40_000, 5, 6, Polarity::Off),
    ];
    enc.encode_events(&events, &mut out).unwrap();
    enc.encode_special(40_001, SpecialKind::ExternalInputPulse, &mut out)
        .unwrap();
    let raw = ImuRaw {
        accel: [8192, 0, -8192],
        temp: 0,
        gyro: [0, 0, 0],
        accel_scale: 1,
        gyro_scale: 1,
    };
    enc.encode_imu(40_002, &raw, &mut out).unwrap();
    enc.encode_timestamp_reset(40_003, &mut out).unwrap();
    enc.encode_events(&[Event::new(7, 345, 259, Polarity::On)], &mut out)
        .unwrap();
    out
}

#[test]
fn decodes_file_with_all_outputs() {
    let dir = temp_dir("all");
    let input = dir.join("in.bin");
    let bytes = stream();
    std::fs::write(&input, &bytes).unwrap();
    let sizes = dir.join("sizes.txt");
    std::fs::write(&sizes, format!("4\n{}\n", bytes.len() - 4)).unwrap();
    let (special, imu) = (dir.join("special.csv"), dir.join("imu.csv"));
    let out = Command::new(BIN)
        .args(["decode", "--format", "raw"])
        .arg("--transfer-sizes")
        .arg(&sizes)
        .arg("--special-out")
        .arg(&special)
        .arg("--imu-out")
        .arg(&imu)
        .arg(&input)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        stdout,
        "t_us,x,y,p\n10,3,4,1\n40000,5,6,0\n40010,345,259,1\n"
    );
    assert_eq!(
        std::fs::read_to_string(&special).unwrap(),
        "t_us,kind\n40001,external_input_pulse\n40003,timestamp_reset\n"
    );
    assert_eq!(
        std::fs::read_to_string(&imu).unwrap(),
        "t_us,accel_x_g,accel_y_g,accel_z_g,temp_c,gyro_x_dps,gyro_y_dps,gyro_z_dps\n40002,1,0,-1,35,0,0,0\n"
    );
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stderr.lines().count(), 1);
    assert!(
        stderr.contains("transfers=2")
            && stderr.contains("events=3")
            && stderr.contains("resets=1"),
        "{stderr}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn reads_stdin_and_device_time_base() {
    let mut child = Command::new(BIN)
        .args(["decode", "--format", "raw", "--time-base", "device", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(&stream()).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        "t_us,x,y,p\n10,3,4,1\n40000,5,6,0\n7,345,259,1\n"
    );
}

#[test]
fn missing_input_is_a_one_line_error() {
    let out = Command::new(BIN)
        .args(["decode", "/nonexistent/fastslow-wire.bin"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(
        stderr.starts_with("fastslow: error: reading /nonexistent/fastslow-wire.bin"),
        "{stderr}"
    );
}

#[test]
fn bad_transfer_sizes_name_file_and_line() {
    let dir = temp_dir("sizes");
    let input = dir.join("in.bin");
    std::fs::write(&input, stream()).unwrap();
    let sizes = dir.join("sizes.txt");
    std::fs::write(&sizes, "2\n2x\n").unwrap();
    let out = Command::new(BIN)
        .args(["decode", "--format", "raw"])
        .arg("--transfer-sizes")
        .arg(&sizes)
        .arg(&input)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8(out.stderr).unwrap();
    assert!(
        stderr.contains("sizes.txt:2") && stderr.contains("\"2x\""),
        "{stderr}"
    );
    std::fs::write(&sizes, "2\n").unwrap();
    let out = Command::new(BIN)
        .args(["decode", "--format", "raw"])
        .arg("--transfer-sizes")
        .arg(&sizes)
        .arg(&input)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(
        String::from_utf8(out.stderr)
            .unwrap()
            .contains("add up to 2 bytes")
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

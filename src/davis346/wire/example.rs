//! The bundled example recording `examples/data/example.bin`, generated deterministically by the
//! [`Encoder`] so it can be regenerated and checked (see `tests/wire_example.rs`).

use super::aps::{ApsFrame, ApsRoi};
use super::config::DecoderConfig;
use super::encode::Encoder;
use super::error::WireError;
use super::imu::ImuRaw;
use super::special::SpecialKind;
use super::words::{code, data_word};
use crate::events::{Event, Polarity};

/// Steps of 500 µs device time in the example (about 0.2 s plus one 10 s gap).
const STEPS: u64 = 400;
/// Device-time step, µs.
const STEP_US: u64 = 500;
/// Polarity events per step.
const EVENTS_PER_STEP: u64 = 10;

/// The example stream: 4,000 polarity events in row bursts sweeping the sensor, an IMU sample
/// every 10 ms, external-input pulses, one 4 × 3 APS frame, a timestamp reset half-way, a 10 s gap
/// (a multi-wrap word), and one invalid X and one invalid Y word.
pub fn example_stream() -> Result<Vec<u8>, WireError> {
    let mut enc = Encoder::new(DecoderConfig::default());
    let mut out = Vec::new();
    let mut lcg: u32 = 0x2545_F491;
    let mut events = Vec::with_capacity(EVENTS_PER_STEP as usize);
    for step in 0..STEPS {
        // Device time restarts at the reset (step 200) and jumps 10 s at step 300.
        let t_us = match step {
            0..200 => step * STEP_US,
            200..300 => (step - 200) * STEP_US,
            _ => (step - 200) * STEP_US + 10_000_000,
        };
        if step == 200 {
            enc.encode_timestamp_reset(enc.device_time_us(), &mut out)?;
        }
        let row = (step * 7 % 260) as u16;
        let first_x = (step * 13 % 336) as u16;
        events.clear();
        for k in 0..EVENTS_PER_STEP {
            lcg = lcg.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            let polarity = Polarity::from_bit((lcg >> 31) as u8);
            events.push(Event::new(t_us, first_x + k as u16, row, polarity));
        }
        enc.encode_events(&events, &mut out)?;
        if step % 20 == 10 {
            let s = step as i16;
            let raw = ImuRaw {
                accel: [s * 10, -s * 5, 8192],
                temp: -1000 + s,
                gyro: [s, -s, 131],
                accel_scale: 1,
                gyro_scale: 1,
            };
            enc.encode_imu(t_us + 100, &raw, &mut out)?;
        }
        if step % 100 == 50 {
            enc.encode_special(t_us + 200, SpecialKind::ExternalInputPulse, &mut out)?;
        }
        if step == 50 {
            enc.encode_raw_word(data_word(code::X_ON, 400), &mut out);
            enc.encode_raw_word(data_word(code::Y_ADDRESS, 300), &mut out);
        }
        if step == 150 {
            let roi = ApsRoi {
                start_x: 100,
                start_y: 50,
                end_x: 103,
                end_y: 52,
            };
            let frame = ApsFrame {
                start_us: t_us + 250,
                end_us: t_us + 400,
                exposure_start_us: Some(t_us + 260),
                exposure_end_us: Some(t_us + 300),
                exposure_cycles: 1200,
                global_shutter: true,
                roi,
                width: 4,
                height: 3,
                pixels: (0..12).map(|i| (i * 80) << 6).collect(),
                ..ApsFrame::default()
            };
            enc.encode_aps_frame(&frame, &mut out)?;
        }
    }
    Ok(out)
}

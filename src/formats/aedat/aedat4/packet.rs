//! Decoding of AEDAT 4.0 packet payloads.
//!
//! Each payload is a size-prefixed flatbuffer: u32 size, u32 root offset, the 4-byte file
//! identifier of the stream type, then the tables. Polarity events are a vector of 16-byte
//! structs `{i64 timestamp µs, i16 x, i16 y, bool on, 3 padding bytes}`; IMU samples and
//! triggers are vectors of tables (counted, each element checked); a frame packet is one frame
//! table.

use super::Aedat4Stats;
use super::flatbuf::{FlatbufferError, Table, read_u32};
use crate::events::{Event, HEIGHT, Polarity, WIDTH};

/// Bytes of one polarity event struct.
pub const EVENT_BYTES: usize = 16;

type Result<T> = core::result::Result<T, FlatbufferError>;

/// The root table of a size-prefixed packet flatbuffer with file identifier `identifier`.
fn packet_root<'a>(payload: &'a [u8], identifier: &[u8; 4]) -> Result<Table<'a>> {
    let size = read_u32(payload, 0)? as usize;
    if size != payload.len().saturating_sub(4) {
        return Err(FlatbufferError {
            what: "size prefix does not match payload length",
            at: 0,
        });
    }
    if payload.get(8..12) != Some(identifier.as_slice()) {
        return Err(FlatbufferError {
            what: "wrong file identifier for the stream type",
            at: 8,
        });
    }
    Table::root(payload, 4)
}

/// One event struct → an [`Event`], or which counter it belongs to.
enum Decoded {
    Event(Event),
    NegativeTimestamp,
    OutOfRange,
}

#[inline]
fn decode_event(raw: &[u8; EVENT_BYTES]) -> Decoded {
    let [t0, t1, t2, t3, t4, t5, t6, t7, x0, x1, y0, y1, on, ..] = *raw;
    let t = i64::from_le_bytes([t0, t1, t2, t3, t4, t5, t6, t7]);
    let x = i16::from_le_bytes([x0, x1]);
    let y = i16::from_le_bytes([y0, y1]);
    let Ok(t_us) = u64::try_from(t) else {
        return Decoded::NegativeTimestamp;
    };
    match (u16::try_from(x), u16::try_from(y)) {
        (Ok(x), Ok(y)) if x < WIDTH && y < HEIGHT => Decoded::Event(Event::new(
            t_us,
            x,
            y,
            Polarity::from_bit(u8::from(on != 0)),
        )),
        _ => Decoded::OutOfRange,
    }
}

/// Appends the events of an `EVTS` packet to `out`, updating the counters; `last_t_us` is the
/// timestamp of the previous emitted event (for the backstep counter).
pub fn decode_events(
    payload: &[u8],
    out: &mut Vec<Event>,
    stats: &mut Aedat4Stats,
    last_t_us: &mut Option<u64>,
) -> Result<()> {
    let root = packet_root(payload, b"EVTS")?;
    let Some(elements) = root.struct_vector(0, EVENT_BYTES)? else {
        return Ok(());
    };
    out.reserve(elements.len);
    for chunk in elements.bytes.chunks_exact(EVENT_BYTES) {
        let mut raw = [0u8; EVENT_BYTES];
        raw.copy_from_slice(chunk);
        match decode_event(&raw) {
            Decoded::Event(event) => {
                if last_t_us.is_some_and(|last| event.t_us < last) {
                    stats.timestamp_backsteps += 1;
                }
                *last_t_us = Some(event.t_us);
                stats.events += 1;
                stats.on_events += u64::from(event.polarity.bit());
                out.push(event);
            }
            Decoded::NegativeTimestamp => stats.negative_timestamps += 1,
            Decoded::OutOfRange => stats.out_of_range += 1,
        }
    }
    Ok(())
}

/// Number of element tables of a packet whose root's field 0 is a vector of tables, each
/// element checked to be a well-formed table.
fn count_table_elements(payload: &[u8], identifier: &[u8; 4]) -> Result<u64> {
    let root = packet_root(payload, identifier)?;
    let Some(elements) = root.table_vector(0)? else {
        return Ok(0);
    };
    for i in 0..elements.len {
        // The first field of IMU samples and triggers is the i64 timestamp.
        elements.get(i)?.i64_field(0, 0)?;
    }
    Ok(elements.len as u64)
}

/// Number of IMU samples in an `IMUS` packet.
pub fn count_imu(payload: &[u8]) -> Result<u64> {
    count_table_elements(payload, b"IMUS")
}

/// Number of triggers in a `TRIG` packet.
pub fn count_triggers(payload: &[u8]) -> Result<u64> {
    count_table_elements(payload, b"TRIG")
}

/// Checks that a `FRME` packet holds one well-formed frame table.
pub fn check_frame(payload: &[u8]) -> Result<()> {
    packet_root(payload, b"FRME").map(|_| ())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn event_struct_layout() {
        let mut raw = [0u8; EVENT_BYTES];
        raw[..8].copy_from_slice(&1_589_163_147_368_868i64.to_le_bytes());
        raw[8..10].copy_from_slice(&215i16.to_le_bytes());
        raw[10..12].copy_from_slice(&164i16.to_le_bytes());
        raw[12] = 1;
        assert!(matches!(
            decode_event(&raw),
            Decoded::Event(e) if e == Event::new(1_589_163_147_368_868, 215, 164, Polarity::On)
        ));
        raw[8..10].copy_from_slice(&346i16.to_le_bytes());
        assert!(matches!(decode_event(&raw), Decoded::OutOfRange));
        raw[8..10].copy_from_slice(&(-1i16).to_le_bytes());
        assert!(matches!(decode_event(&raw), Decoded::OutOfRange));
        raw[..8].copy_from_slice(&(-1i64).to_le_bytes());
        assert!(matches!(decode_event(&raw), Decoded::NegativeTimestamp));
    }

    #[test]
    fn rejects_bad_prefix_and_identifier() {
        let mut p = vec![0u8; 32];
        p[..4].copy_from_slice(&28u32.to_le_bytes());
        p[8..12].copy_from_slice(b"FRME");
        assert_eq!(packet_root(&p, b"EVTS").unwrap_err().at, 8);
        p[..4].copy_from_slice(&27u32.to_le_bytes());
        assert_eq!(packet_root(&p, b"FRME").unwrap_err().at, 0);
    }
}

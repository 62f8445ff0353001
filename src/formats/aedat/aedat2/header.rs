//! The text header of an AEDAT 2.0 file: `#`-prefixed lines, the first `#!AER-DAT2.0`.

use std::io::BufRead;

use crate::formats::aedat::error::{AedatError, AedatErrorKind, Result, preview};

/// Signature line that opens every AEDAT 2.0 file.
pub const AEDAT2_SIGNATURE: &str = "#!AER-DAT2.0";
/// Largest header accepted, bytes (jAER headers, bias XML included, are a few hundred KiB).
pub const MAX_HEADER_BYTES: usize = 16 << 20;

/// The parsed header of an AEDAT 2.0 file.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Aedat2Header {
    /// Header lines without their line ending, the leading `#` kept.
    pub lines: Vec<String>,
    /// File creation time in ms since the Unix epoch, from the `Creation time:` line (4th
    /// whitespace token after the `#`); `None` when the line is absent or the token is not a
    /// number.
    pub creation_time_ms: Option<u64>,
    /// Byte offset of the first data record (the header's length).
    pub data_offset: u64,
}

/// The creation time (ms) of one header line, when it is a `Creation time:` line.
fn creation_time_ms(line: &str) -> Option<u64> {
    if !line.contains("Creation time:") {
        return None;
    }
    line.strip_prefix('#')?
        .split_whitespace()
        .nth(3)?
        .parse()
        .ok()
}

/// Strips `\n` / `\r\n` from the end of a raw header line.
fn trim_line_ending(raw: &[u8]) -> &[u8] {
    let raw = raw.strip_suffix(b"\n").unwrap_or(raw);
    raw.strip_suffix(b"\r").unwrap_or(raw)
}

/// True for bytes that may appear in a header line before its `\n` (text, tab, CR).
fn is_text_byte(b: u8) -> bool {
    b >= 0x20 && b != 0x7F || b == b'\t' || b == b'\r'
}

/// Outcome of scanning the start of a would-be header line.
enum LineScan {
    /// A complete text line (its bytes, `\n` included, are in the line buffer).
    Header,
    /// The bytes are binary: the data starts here (nothing consumed).
    Data,
}

/// Consumes one `#` line into `line` if it is text; leaves the reader untouched if the first
/// buffered part of it holds a control byte (a binary record that happens to start with `#`).
fn scan_line<B: BufRead>(
    reader: &mut B,
    line: &mut Vec<u8>,
    limit: usize,
) -> std::io::Result<Option<LineScan>> {
    line.clear();
    loop {
        let available = reader.fill_buf()?;
        if available.is_empty() {
            return Ok(Some(LineScan::Header));
        }
        // "#\n" is the one text-looking start of a DVS record (0x23 0x0A: raw row 140,
        // raw column 160–175); jAER ends header lines with CR LF, so treat it as data.
        if line.is_empty() && available.starts_with(b"#\n") {
            return Ok(Some(LineScan::Data));
        }
        let mut end = None;
        for (i, &b) in available.iter().enumerate() {
            if b == b'\n' {
                end = Some(i + 1);
                break;
            }
            if !is_text_byte(b) {
                if line.is_empty() {
                    return Ok(Some(LineScan::Data));
                }
                // A text prefix longer than the buffer followed by binary: not a header.
                return Ok(None);
            }
        }
        let take = end.unwrap_or(available.len());
        line.extend_from_slice(&available[..take]);
        reader.consume(take);
        if end.is_some() {
            return Ok(Some(LineScan::Header));
        }
        if line.len() > limit {
            return Ok(Some(LineScan::Header));
        }
    }
}

/// Reads the header from `reader`, leaving it positioned at the first data record.
///
/// Data starts at the first line that does not start with `#` (the reference rule) or, unlike
/// the reference, at a `#` "line" holding control bytes: a binary record whose first address
/// byte happens to be `0x23` (raw row 140–143) is data, not header. A DVS record's fourth
/// byte is 0 and its third cannot be `\n`, so the only text-looking record start is `#\n`,
/// which is taken as data too (a bare `#` line must end in CR LF, as jAER writes it).
pub fn read_header<B: BufRead>(reader: &mut B, source_name: &str) -> Result<Aedat2Header> {
    let io_err = |offset: u64, e| AedatError::new(source_name, offset, AedatErrorKind::Io(e));
    let mut header = Aedat2Header::default();
    let mut raw = Vec::new();
    loop {
        let next = reader
            .fill_buf()
            .map_err(|e| io_err(header.data_offset, e))?;
        if next.first() != Some(&b'#') {
            break;
        }
        let limit = MAX_HEADER_BYTES.saturating_sub(header.data_offset as usize);
        let scan = scan_line(reader, &mut raw, limit).map_err(|e| io_err(header.data_offset, e))?;
        match scan {
            Some(LineScan::Data) if !header.lines.is_empty() => break,
            Some(LineScan::Data) => {
                let found = reader.fill_buf().map(|b| b.to_vec()).unwrap_or_default();
                return Err(bad_signature(source_name, &found));
            }
            None => {
                return Err(AedatError::new(
                    source_name,
                    header.data_offset,
                    AedatErrorKind::BinaryHeaderLine,
                ));
            }
            Some(LineScan::Header) => {}
        }
        if header.data_offset + raw.len() as u64 > MAX_HEADER_BYTES as u64 {
            return Err(AedatError::new(
                source_name,
                header.data_offset,
                AedatErrorKind::HeaderTooLong {
                    limit: MAX_HEADER_BYTES,
                },
            ));
        }
        let line = String::from_utf8_lossy(trim_line_ending(&raw)).into_owned();
        if header.lines.is_empty() && line != AEDAT2_SIGNATURE {
            return Err(bad_signature(source_name, &raw));
        }
        if header.creation_time_ms.is_none() {
            header.creation_time_ms = creation_time_ms(&line);
        }
        header.lines.push(line);
        header.data_offset += raw.len() as u64;
    }
    if header.lines.is_empty() {
        let found = reader.fill_buf().map(|b| b.to_vec()).unwrap_or_default();
        return Err(bad_signature(source_name, &found));
    }
    Ok(header)
}

fn bad_signature(source_name: &str, found: &[u8]) -> AedatError {
    AedatError::new(
        source_name,
        0,
        AedatErrorKind::BadSignature {
            expected: AEDAT2_SIGNATURE,
            found: preview(found, 32),
        },
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_lines_creation_time_and_data_offset() {
        let text = b"#!AER-DAT2.0\r\n# This is a raw AE data file\r\n#Creation time: System.currentTimeMillis() 1700000000123\r\n\x00\x00";
        let mut r = &text[..];
        let h = read_header(&mut r, "t").unwrap();
        assert_eq!(h.lines.len(), 3);
        assert_eq!(h.creation_time_ms, Some(1_700_000_000_123));
        assert_eq!(h.data_offset, text.len() as u64 - 2);
        assert_eq!(r, b"\x00\x00");
    }

    #[test]
    fn rejects_other_signatures() {
        for bad in [&b"#!AER-DAT3.1\r\n"[..], b"hello", b""] {
            let e = read_header(&mut &bad[..], "f.aedat").unwrap_err();
            assert!(matches!(e.kind, AedatErrorKind::BadSignature { .. }), "{e}");
            assert!(
                e.to_string()
                    .starts_with("f.aedat: byte 0: not an #!AER-DAT2.0 file")
            );
        }
    }

    #[test]
    fn binary_record_starting_with_hash_is_data() {
        let bytes = b"#!AER-DAT2.0\r\n# c\r\n#\x00\x10\x00\x00\x00\x00\x05";
        let mut r = &bytes[..];
        let h = read_header(&mut r, "t").unwrap();
        assert_eq!(h.lines.len(), 2);
        assert_eq!(r.len(), 8);
        // Raw row 140, raw column 175: the record starts with "#\n".
        let bytes = b"#!AER-DAT2.0\r\n#\r\n#\n\xf0\x00\x00\x00\x00\x05";
        let mut r = &bytes[..];
        let h = read_header(&mut r, "t").unwrap();
        assert_eq!(h.lines, vec!["#!AER-DAT2.0".to_owned(), "#".to_owned()]);
        assert_eq!(r.len(), 8);
    }

    #[test]
    fn creation_time_needs_fourth_token() {
        assert_eq!(creation_time_ms("# Creation time: x 42"), Some(42));
        assert_eq!(creation_time_ms("# Creation time: 42"), None);
        assert_eq!(creation_time_ms("# Other: a b 42"), None);
    }
}

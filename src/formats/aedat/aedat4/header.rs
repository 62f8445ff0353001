//! The AEDAT 4.0 file header: signature line, i32 size, IOHeader flatbuffer.

use std::io::Read;

use super::flatbuf::Table;
use super::info::{StreamInfo, parse_streams};
use crate::formats::aedat::error::{AedatError, AedatErrorKind, Result, preview};

/// Signature that opens every AEDAT 4.0 file (14 bytes, CR LF included).
pub const AEDAT4_SIGNATURE: &[u8] = b"#!AER-DAT4.0\r\n";
/// Largest IOHeader accepted, bytes.
pub const MAX_IO_HEADER_BYTES: u64 = 64 << 20;

/// Packet compression declared by the IOHeader.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    /// Packets are stored uncompressed.
    None,
    /// LZ4 frame format.
    Lz4,
    /// LZ4 frame format, high-compression encoder (decodes like `Lz4`).
    Lz4High,
    /// Zstandard (not supported by this reader).
    Zstd,
    /// Zstandard, high-compression encoder (not supported by this reader).
    ZstdHigh,
}

impl Compression {
    /// The compression of IOHeader enum value `code`, if known.
    pub fn from_code(code: i32) -> Option<Self> {
        Some(match code {
            0 => Self::None,
            1 => Self::Lz4,
            2 => Self::Lz4High,
            3 => Self::Zstd,
            4 => Self::ZstdHigh,
            _ => return None,
        })
    }
}

/// The parsed header of an AEDAT 4.0 file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Aedat4Header {
    /// Packet compression.
    pub compression: Compression,
    /// Byte offset of the file data table that ends the packet area, if the file has one.
    pub data_table_position: Option<u64>,
    /// Streams declared by the info node.
    pub streams: Vec<StreamInfo>,
    /// The raw info node XML.
    pub info_xml: String,
    /// Byte offset of the first packet.
    pub data_offset: u64,
}

impl Aedat4Header {
    /// The declared stream with id `id`.
    pub fn stream(&self, id: i32) -> Option<&StreamInfo> {
        self.streams.iter().find(|s| s.id == id)
    }
}

/// Reads exactly `buf.len()` bytes at byte `offset`, reporting a short read as truncation.
pub(crate) fn read_exact_at(
    input: &mut impl Read,
    buf: &mut [u8],
    offset: u64,
    what: &'static str,
    source_name: &str,
) -> Result<()> {
    let mut got = 0;
    while got < buf.len() {
        match input.read(&mut buf[got..]) {
            Ok(0) => {
                return Err(AedatError::new(
                    source_name,
                    offset,
                    AedatErrorKind::Truncated {
                        what,
                        got: got as u64,
                        need: buf.len() as u64,
                    },
                ));
            }
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                return Err(AedatError::new(
                    source_name,
                    offset + got as u64,
                    AedatErrorKind::Io(e),
                ));
            }
        }
    }
    Ok(())
}

/// Reads and parses the header, leaving `input` at the first packet.
pub fn read_header(input: &mut impl Read, source_name: &str) -> Result<Aedat4Header> {
    let fail = |offset: u64, kind| AedatError::new(source_name, offset, kind);
    let mut signature = [0u8; AEDAT4_SIGNATURE.len()];
    let short = read_exact_at(input, &mut signature, 0, "signature", source_name);
    if short.is_err() || signature != AEDAT4_SIGNATURE {
        return Err(fail(
            0,
            AedatErrorKind::BadSignature {
                expected: "#!AER-DAT4.0",
                found: preview(&signature, 32),
            },
        ));
    }
    let size_offset = AEDAT4_SIGNATURE.len() as u64;
    let mut size = [0u8; 4];
    read_exact_at(input, &mut size, size_offset, "header size", source_name)?;
    let size = i32::from_le_bytes(size);
    if size <= 0 || size as u64 > MAX_IO_HEADER_BYTES {
        return Err(fail(
            size_offset,
            AedatErrorKind::BadLength {
                what: "header size",
                value: i64::from(size),
                limit: MAX_IO_HEADER_BYTES,
            },
        ));
    }
    let fb_offset = size_offset + 4;
    let mut fb = Vec::new();
    input
        .take(size as u64)
        .read_to_end(&mut fb)
        .map_err(|e| fail(fb_offset, AedatErrorKind::Io(e)))?;
    if fb.len() != size as usize {
        return Err(fail(
            fb_offset,
            AedatErrorKind::Truncated {
                what: "IOHeader",
                got: fb.len() as u64,
                need: size as u64,
            },
        ));
    }
    let data_offset = fb_offset + size as u64;
    let flatbuffer = |source| AedatErrorKind::Flatbuffer {
        context: "IOHeader".into(),
        source,
    };
    let fields = (|| {
        let table = Table::root(&fb, 0)?;
        Ok((
            table.i32_field(0, 0)?,
            table.i64_field(1, -1)?,
            table.str_field(2)?.unwrap_or("").to_owned(),
        ))
    })();
    let (code, table_pos, info_xml) = fields.map_err(|e| fail(fb_offset, flatbuffer(e)))?;
    let compression = Compression::from_code(code).ok_or_else(|| {
        fail(
            fb_offset,
            AedatErrorKind::UnsupportedCompression(format!("code {code}")),
        )
    })?;
    if matches!(compression, Compression::Zstd | Compression::ZstdHigh) {
        return Err(fail(
            fb_offset,
            AedatErrorKind::UnsupportedCompression(format!("{compression:?}")),
        ));
    }
    let data_table_position = match table_pos {
        -1 => None,
        p if p >= data_offset as i64 => Some(p as u64),
        p => {
            return Err(fail(
                fb_offset,
                AedatErrorKind::BadLength {
                    what: "data table position",
                    value: p,
                    limit: i64::MAX as u64,
                },
            ));
        }
    };
    let streams =
        parse_streams(&info_xml).map_err(|e| fail(fb_offset, AedatErrorKind::BadInfoNode(e)))?;
    Ok(Aedat4Header {
        compression,
        data_table_position,
        streams,
        info_xml,
        data_offset,
    })
}

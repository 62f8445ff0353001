//! A minimal, bounds-checked reader for the flatbuffer tables of AEDAT 4.0 files.
//!
//! Only what the DV schemas need: tables (vtable lookup), scalar fields with defaults, strings,
//! vectors of fixed-size structs and nested tables. Every offset is checked against the buffer; a
//! bad offset yields a [`FlatbufferError`] naming the byte position, never a panic.

use thiserror::Error;

/// A structural error inside one flatbuffer (position relative to the buffer's start).
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("flatbuffer: {what} at buffer byte {at}")]
pub struct FlatbufferError {
    /// What was wrong ("offset out of bounds", "vtable too short", ...).
    pub what: &'static str,
    /// Byte position in the flatbuffer where the problem was found.
    pub at: usize,
}

type Result<T> = core::result::Result<T, FlatbufferError>;

fn err<T>(what: &'static str, at: usize) -> Result<T> {
    Err(FlatbufferError { what, at })
}

/// `N` bytes of `buf` at `at`, or an out-of-bounds error.
fn bytes<const N: usize>(buf: &[u8], at: usize) -> Result<[u8; N]> {
    at.checked_add(N)
        .and_then(|end| buf.get(at..end))
        .and_then(|s| <[u8; N]>::try_from(s).ok())
        .ok_or(FlatbufferError {
            what: "read past end of buffer",
            at,
        })
}

/// Little-endian u16 at `at`.
pub fn read_u16(buf: &[u8], at: usize) -> Result<u16> {
    bytes::<2>(buf, at).map(u16::from_le_bytes)
}

/// Little-endian u32 at `at`.
pub fn read_u32(buf: &[u8], at: usize) -> Result<u32> {
    bytes::<4>(buf, at).map(u32::from_le_bytes)
}

/// Little-endian i32 at `at`.
pub fn read_i32(buf: &[u8], at: usize) -> Result<i32> {
    bytes::<4>(buf, at).map(i32::from_le_bytes)
}

/// Little-endian i64 at `at`.
pub fn read_i64(buf: &[u8], at: usize) -> Result<i64> {
    bytes::<8>(buf, at).map(i64::from_le_bytes)
}

/// `base + u32 offset stored at base` (a flatbuffer uoffset), checked.
fn follow_uoffset(buf: &[u8], base: usize) -> Result<usize> {
    let off = read_u32(buf, base)? as usize;
    match base.checked_add(off) {
        Some(target) if target < buf.len() => Ok(target),
        _ => err("offset points past end of buffer", base),
    }
}

/// A vector of tables (uoffsets) inside a flatbuffer.
#[derive(Debug, Clone, Copy)]
pub struct TableVector<'a> {
    buf: &'a [u8],
    /// Position of the first uoffset.
    start: usize,
    /// Number of elements.
    pub len: usize,
}

impl<'a> TableVector<'a> {
    /// Element `i` (an error when `i` is out of range or the table is malformed).
    pub fn get(&self, i: usize) -> Result<Table<'a>> {
        if i >= self.len {
            return err("vector index out of range", self.start);
        }
        Table::root(self.buf, self.start + 4 * i)
    }
}

/// One flatbuffer table: its position and its vtable.
#[derive(Debug, Clone, Copy)]
pub struct Table<'a> {
    buf: &'a [u8],
    pos: usize,
    vtable: usize,
    vtable_len: usize,
}

/// A vector of fixed-size elements inside a flatbuffer.
#[derive(Debug, Clone, Copy)]
pub struct StructVector<'a> {
    /// The element bytes, `len · element size` long.
    pub bytes: &'a [u8],
    /// Number of elements.
    pub len: usize,
}

impl<'a> Table<'a> {
    /// The root table of a flatbuffer that starts at `start` in `buf` (uoffset at `start`).
    pub fn root(buf: &'a [u8], start: usize) -> Result<Self> {
        let pos = follow_uoffset(buf, start)?;
        Self::at(buf, pos)
    }

    /// The table whose first byte (its soffset to the vtable) is at `pos`.
    fn at(buf: &'a [u8], pos: usize) -> Result<Self> {
        let soffset = i64::from(read_i32(buf, pos)?);
        let vtable = i64::try_from(pos)
            .ok()
            .and_then(|p| p.checked_sub(soffset))
            .and_then(|v| usize::try_from(v).ok())
            .ok_or(FlatbufferError {
                what: "vtable offset out of bounds",
                at: pos,
            })?;
        let vtable_len = usize::from(read_u16(buf, vtable)?);
        if vtable_len < 4 || vtable_len % 2 != 0 {
            return err("malformed vtable length", vtable);
        }
        if vtable
            .checked_add(vtable_len)
            .is_none_or(|end| end > buf.len())
        {
            return err("vtable runs past end of buffer", vtable);
        }
        Ok(Self {
            buf,
            pos,
            vtable,
            vtable_len,
        })
    }

    /// Absolute position of field `index`, or `None` when the field is absent (default value).
    fn field_pos(&self, index: usize) -> Result<Option<usize>> {
        let slot = 4 + 2 * index;
        if slot + 2 > self.vtable_len {
            return Ok(None);
        }
        let off = read_u16(self.buf, self.vtable + slot)?;
        if off == 0 {
            return Ok(None);
        }
        match self.pos.checked_add(usize::from(off)) {
            Some(p) if p < self.buf.len() => Ok(Some(p)),
            _ => err("field offset past end of buffer", self.vtable + slot),
        }
    }

    /// An `i64` scalar field, `default` when absent.
    pub fn i64_field(&self, index: usize, default: i64) -> Result<i64> {
        self.field_pos(index)?
            .map_or(Ok(default), |p| read_i64(self.buf, p))
    }

    /// An `i32` scalar field (also enums of `int` type), `default` when absent.
    pub fn i32_field(&self, index: usize, default: i32) -> Result<i32> {
        self.field_pos(index)?
            .map_or(Ok(default), |p| read_i32(self.buf, p))
    }

    /// A string field, `None` when absent; invalid UTF-8 is an error.
    pub fn str_field(&self, index: usize) -> Result<Option<&'a str>> {
        let Some(p) = self.field_pos(index)? else {
            return Ok(None);
        };
        let target = follow_uoffset(self.buf, p)?;
        let len = read_u32(self.buf, target)? as usize;
        let start = target + 4;
        let raw = start
            .checked_add(len)
            .and_then(|end| self.buf.get(start..end))
            .ok_or(FlatbufferError {
                what: "string runs past end of buffer",
                at: target,
            })?;
        core::str::from_utf8(raw)
            .map(Some)
            .or(err("string is not UTF-8", start))
    }

    /// Start position and length of a vector field with `element_size`-byte elements, checked
    /// to lie inside the buffer; `None` when absent.
    fn vector_at(&self, index: usize, element_size: usize) -> Result<Option<(usize, usize)>> {
        let Some(p) = self.field_pos(index)? else {
            return Ok(None);
        };
        let target = follow_uoffset(self.buf, p)?;
        let len = read_u32(self.buf, target)? as usize;
        let start = target + 4;
        let fits = len
            .checked_mul(element_size)
            .and_then(|n| start.checked_add(n))
            .is_some_and(|end| end <= self.buf.len());
        if !fits {
            return err("vector runs past end of buffer", target);
        }
        Ok(Some((start, len)))
    }

    /// A vector-of-structs field with `element_size`-byte elements, `None` when absent.
    pub fn struct_vector(
        &self,
        index: usize,
        element_size: usize,
    ) -> Result<Option<StructVector<'a>>> {
        let Some((start, len)) = self.vector_at(index, element_size)? else {
            return Ok(None);
        };
        let bytes = self
            .buf
            .get(start..start + len * element_size)
            .ok_or(FlatbufferError {
                what: "vector runs past end of buffer",
                at: start,
            })?;
        Ok(Some(StructVector { bytes, len }))
    }

    /// A vector-of-tables field, `None` when absent.
    pub fn table_vector(&self, index: usize) -> Result<Option<TableVector<'a>>> {
        Ok(self.vector_at(index, 4)?.map(|(start, len)| TableVector {
            buf: self.buf,
            start,
            len,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-built buffer: root uoffset, vtable (3 fields), table with i32 + string offset + i64.
    fn sample() -> Vec<u8> {
        let mut b = vec![0u8; 64];
        // root offset → table at 16
        b[0..4].copy_from_slice(&16u32.to_le_bytes());
        // vtable at 4: len 10, table size 20, field0 @4, field1 @8, field2 @12
        for (i, v) in [10u16, 20, 4, 8, 12].iter().enumerate() {
            b[4 + 2 * i..6 + 2 * i].copy_from_slice(&v.to_le_bytes());
        }
        // table at 16: soffset 12 → vtable at 4
        b[16..20].copy_from_slice(&12i32.to_le_bytes());
        b[20..24].copy_from_slice(&7i32.to_le_bytes());
        // field1 at 24: uoffset 16 → string at 40
        b[24..28].copy_from_slice(&16u32.to_le_bytes());
        b[28..36].copy_from_slice(&(-5i64).to_le_bytes());
        b[40..44].copy_from_slice(&3u32.to_le_bytes());
        b[44..47].copy_from_slice(b"abc");
        b
    }

    #[test]
    fn reads_scalars_strings_and_defaults() {
        let b = sample();
        let t = Table::root(&b, 0).unwrap();
        assert_eq!(t.i32_field(0, 0).unwrap(), 7);
        assert_eq!(t.str_field(1).unwrap(), Some("abc"));
        assert_eq!(t.i64_field(2, 0).unwrap(), -5);
        // field 3 is outside the vtable → default
        assert_eq!(t.i64_field(3, 42).unwrap(), 42);
    }

    #[test]
    fn bad_offsets_are_errors_not_panics() {
        let mut b = sample();
        b[24..28].copy_from_slice(&1000u32.to_le_bytes());
        let t = Table::root(&b, 0).unwrap();
        assert!(t.str_field(1).is_err());
        let mut b = sample();
        b[16..20].copy_from_slice(&1000i32.to_le_bytes());
        assert!(Table::root(&b, 0).is_err());
        let mut b = sample();
        b[40..44].copy_from_slice(&u32::MAX.to_le_bytes());
        let t = Table::root(&b, 0).unwrap();
        assert!(t.str_field(1).is_err());
        assert!(t.struct_vector(1, 16).is_err());
        assert!(Table::root(&b[..3], 0).is_err());
    }
}

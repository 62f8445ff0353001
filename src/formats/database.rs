//! The reference database file (version 1, little-endian), read and written by
//! [`Database`]'s methods:
//!
//! | Offset | Size | Field |
//! | --- | --- | --- |
//! | 0 | 8 | magic `FSVPRDB\0` |
//! | 8 | 4 | version, u32 = 1 |
//! | 12 | 4 | element type, u32: 1 = f32 |
//! | 16 | 4 | descriptor length `dim`, u32 (1 ..= [`MAX_DESCRIPTOR_LEN`]) |
//! | 20 | 4 | reserved, u32 = 0 (a reader refuses other values) |
//! | 24 | 8 | number of descriptors `count`, u64 |
//! | 32 | count · dim · 4 | descriptors, row-major f32, unpadded |
//!
//! The file length must be exactly 32 + count · dim · 4 bytes and every value finite; anything
//! else is a [`DatabaseError`] naming the file and the byte offset. [`Database::save`] and
//! [`Database::write_to`] write it, [`Database::load`] and [`Database::read_from`] read it.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

use crate::vpr::database::{Database, DatabaseError, sum_of};

/// The file magic.
pub const MAGIC: [u8; 8] = *b"FSVPRDB\0";
/// The file format version written and read.
pub const VERSION: u32 = 1;
/// Element-type code of f32 descriptors.
pub const ELEMENT_F32: u32 = 1;
/// Header length, bytes.
pub const HEADER_LEN: usize = 32;
/// Longest descriptor a database file may declare, values (65,536, 256 KiB per f32 row). The
/// longest descriptor fastslow builds is the seed layout's 5,590 values; the bound leaves ten
/// times that while keeping the row buffer a file's header can demand small.
pub const MAX_DESCRIPTOR_LEN: usize = 1 << 16;

impl Database {
    /// Writes the database to `path` in the documented format.
    pub fn save(&self, path: &Path) -> Result<(), DatabaseError> {
        let name = path.display().to_string();
        let io = |source| DatabaseError::Io {
            path: name.clone(),
            source,
        };
        let file = std::fs::File::create(path).map_err(io)?;
        let mut w = BufWriter::new(file);
        self.write_to(&mut w).map_err(io)?;
        w.flush().map_err(io)
    }

    /// Writes the documented format to `w`.
    pub fn write_to(&self, w: &mut impl Write) -> std::io::Result<()> {
        w.write_all(&MAGIC)?;
        w.write_all(&VERSION.to_le_bytes())?;
        w.write_all(&ELEMENT_F32.to_le_bytes())?;
        w.write_all(&(self.dim as u32).to_le_bytes())?;
        w.write_all(&0u32.to_le_bytes())?;
        w.write_all(&(self.rows as u64).to_le_bytes())?;
        let mut bytes = Vec::with_capacity(self.dim * 4);
        for r in 0..self.rows {
            bytes.clear();
            for v in self.row(r).unwrap_or_default().iter().take(self.dim) {
                bytes.extend_from_slice(&v.to_le_bytes());
            }
            w.write_all(&bytes)?;
        }
        Ok(())
    }

    /// Reads a database file written by [`Database::save`].
    pub fn load(path: &Path) -> Result<Self, DatabaseError> {
        let name = path.display().to_string();
        let file = std::fs::File::open(path).map_err(|source| DatabaseError::Io {
            path: name.clone(),
            source,
        })?;
        Self::read_from(BufReader::new(file), &name)
    }

    /// Reads the documented format from `r`; `name` labels errors.
    pub fn read_from(mut r: impl Read, name: &str) -> Result<Self, DatabaseError> {
        let path = || name.to_string();
        let mut header = [0u8; HEADER_LEN];
        let got = read_full(&mut r, &mut header, name)?;
        if got < MAGIC.len() || header[..8] != MAGIC {
            return Err(DatabaseError::BadMagic { path: path() });
        }
        if got < HEADER_LEN {
            return Err(DatabaseError::Truncated {
                path: path(),
                offset: got as u64,
                expected: HEADER_LEN as u64,
            });
        }
        let u32_at =
            |o: usize| u32::from_le_bytes([header[o], header[o + 1], header[o + 2], header[o + 3]]);
        let bad = |offset: u64, field: &'static str, value: u64| DatabaseError::BadHeader {
            path: path(),
            offset,
            field,
            value,
        };
        let version = u32_at(8);
        if version != VERSION {
            return Err(bad(8, "version", version.into()));
        }
        let element = u32_at(12);
        if element != ELEMENT_F32 {
            return Err(bad(12, "element type", element.into()));
        }
        let reserved = u32_at(20);
        if reserved != 0 {
            return Err(bad(20, "reserved field", reserved.into()));
        }
        let dim = u32_at(16) as usize;
        if dim == 0 || dim > MAX_DESCRIPTOR_LEN {
            return Err(bad(16, "descriptor length", dim as u64));
        }
        let mut count_bytes = [0u8; 8];
        count_bytes.copy_from_slice(&header[24..32]);
        let count = u64::from_le_bytes(count_bytes);
        let row_bytes = dim as u64 * 4;
        let expected = count
            .checked_mul(row_bytes)
            .and_then(|b| b.checked_add(HEADER_LEN as u64))
            .ok_or_else(|| bad(24, "descriptor count", count))?;
        let mut db = Self::new(dim);
        let mut bytes = vec![0u8; dim * 4];
        let mut offset = HEADER_LEN as u64;
        for _ in 0..count {
            let got = read_full(&mut r, &mut bytes, name)?;
            if got < bytes.len() {
                return Err(DatabaseError::Truncated {
                    path: path(),
                    offset: offset + got as u64,
                    expected,
                });
            }
            let start = db.rows * db.stride;
            db.data.resize(start + db.stride);
            let row = &mut db.data.as_mut_slice()[start..start + dim];
            for (i, (d, b)) in row.iter_mut().zip(bytes.chunks_exact(4)).enumerate() {
                *d = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
                if !d.is_finite() {
                    return Err(DatabaseError::NonFinite {
                        path: path(),
                        offset: offset + 4 * i as u64,
                        row: db.rows as u64,
                    });
                }
            }
            db.sums.push(sum_of(row));
            db.rows += 1;
            offset += row_bytes;
        }
        let mut extra = [0u8; 1];
        if read_full(&mut r, &mut extra, name)? > 0 {
            return Err(DatabaseError::TrailingBytes {
                path: path(),
                offset,
            });
        }
        Ok(db)
    }
}

/// Reads until `buf` is full or the input ends; returns the bytes read.
fn read_full(r: &mut impl Read, buf: &mut [u8], name: &str) -> Result<usize, DatabaseError> {
    let mut got = 0;
    while got < buf.len() {
        match r.read(&mut buf[got..]) {
            Ok(0) => break,
            Ok(n) => got += n,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(source) => {
                return Err(DatabaseError::Io {
                    path: name.to_string(),
                    source,
                });
            }
        }
    }
    Ok(got)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two 5-value descriptors.
    fn sample() -> Database {
        let mut db = Database::new(5);
        db.push(&[1.0, -2.0, 3.5, 0.0, 7.25]).unwrap();
        db.push_f64(&[0.5, 0.25, -0.125, 1e-3, 9.0]).unwrap();
        db
    }

    fn bytes_of(db: &Database) -> Vec<u8> {
        let mut v = Vec::new();
        db.write_to(&mut v).unwrap();
        v
    }

    #[test]
    fn round_trip_keeps_rows_and_sums() {
        let db = sample();
        let bytes = bytes_of(&db);
        assert_eq!(bytes.len(), HEADER_LEN + 2 * 5 * 4);
        let back = Database::read_from(&bytes[..], "mem").unwrap();
        assert_eq!(back.as_slice(), db.as_slice());
        assert_eq!(
            (back.row_sum(0), back.row_sum(1)),
            (db.row_sum(0), db.row_sum(1))
        );
    }

    #[test]
    fn save_and_load_file() {
        let dir = std::env::temp_dir().join(format!("fastslow-db-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("refs.fsdb");
        sample().save(&path).unwrap();
        assert_eq!(
            Database::load(&path).unwrap().as_slice(),
            sample().as_slice()
        );
        let err = Database::load(&dir.join("missing.fsdb"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("missing.fsdb"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn corrupt_files_name_file_and_offset() {
        let good = bytes_of(&sample());
        let err = |b: &[u8]| Database::read_from(b, "refs.fsdb").unwrap_err().to_string();
        assert_eq!(
            err(b"NOTADB"),
            "refs.fsdb: offset 0: not a fastslow VPR database (bad magic)"
        );
        let mut v = good.clone();
        v[8] = 2;
        assert_eq!(err(&v), "refs.fsdb: offset 8: unsupported version 2");
        let mut v = good.clone();
        v[12] = 7;
        assert_eq!(err(&v), "refs.fsdb: offset 12: unsupported element type 7");
        assert_eq!(
            err(&good[..20]),
            "refs.fsdb: offset 20: file truncated (32 bytes expected in total)"
        );
        assert_eq!(
            err(&good[..50]),
            "refs.fsdb: offset 50: file truncated (72 bytes expected in total)"
        );
        let mut v = good.clone();
        v.push(0);
        assert_eq!(err(&v), "refs.fsdb: offset 72: unexpected trailing bytes");
        let mut v = good.clone();
        v[HEADER_LEN + 8..HEADER_LEN + 12].copy_from_slice(&f32::NAN.to_le_bytes());
        assert_eq!(
            err(&v),
            "refs.fsdb: offset 40: row 0: non-finite descriptor value"
        );
        let mut v = good.clone();
        let second_row = HEADER_LEN + 5 * 4;
        v[second_row + 4..second_row + 8].copy_from_slice(&f32::INFINITY.to_le_bytes());
        assert_eq!(
            err(&v),
            "refs.fsdb: offset 56: row 1: non-finite descriptor value"
        );
        let mut v = good.clone();
        v[22] = 3;
        assert_eq!(
            err(&v),
            "refs.fsdb: offset 20: unsupported reserved field 196608"
        );
        let mut v = good.clone();
        v[16..20].copy_from_slice(&u32::MAX.to_le_bytes());
        assert_eq!(
            err(&v),
            "refs.fsdb: offset 16: unsupported descriptor length 4294967295"
        );
        let mut v = good.clone();
        v[24..32].copy_from_slice(&u64::MAX.to_le_bytes());
        assert!(err(&v).starts_with("refs.fsdb: offset 24: unsupported descriptor count"));
    }
}

//! A small NumPy `.npy` reader and writer (format versions 1.0, 2.0 and 3.0; C order;
//! little-endian `<f8`, `|u1` and `<i8`), for interop with the Python reference pipeline.
//! Anything else is an error naming the file.
//!
//! Limits: the header is at most [`MAX_HEADER_BYTES`], the shape at most [`MAX_DIMS`]
//! dimensions, and the element count and byte size it declares must fit in a `usize`
//! (checked when the header is parsed). Data buffers grow with the bytes actually read, never
//! with the size the header declares, so a file that lies about its shape costs no more memory
//! than its length.

use std::io::{BufReader, BufWriter, Read, Write};
use std::path::Path;

/// The signature every `.npy` file starts with.
pub const MAGIC: &[u8; 6] = b"\x93NUMPY";

/// Largest header dictionary accepted, bytes (1 MiB). NumPy pads the dictionary to 64 bytes and
/// writes a few dozen; a megabyte leaves room for any real shape while bounding what a corrupt
/// length field can make the reader allocate.
pub const MAX_HEADER_BYTES: usize = 1 << 20;

/// Most dimensions accepted in a shape (NumPy's own `NPY_MAXDIMS` is 64).
pub const MAX_DIMS: usize = 64;

/// Element types supported.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dtype {
    /// `|u1` (also accepted as `<u1`, `u1`): uint8.
    U8,
    /// `<f8`: little-endian float64.
    F64,
    /// `<i8`: little-endian int64.
    I64,
}

impl Dtype {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            Self::U8 => 1,
            Self::F64 | Self::I64 => 8,
        }
    }

    fn descr(self) -> &'static str {
        match self {
            Self::U8 => "|u1",
            Self::F64 => "<f8",
            Self::I64 => "<i8",
        }
    }
}

/// Errors reading or writing `.npy` files; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum NpyError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// File name.
        path: String,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a `.npy` file or its header is malformed.
    #[error("{path}: {what}")]
    Format {
        /// File name.
        path: String,
        /// What is wrong.
        what: String,
    },
    /// The array is not of the type or shape the caller needs.
    #[error("{path}: {what}")]
    Unsupported {
        /// File name.
        path: String,
        /// What is wrong.
        what: String,
    },
}

/// The parsed header of an `.npy` file. [`read_header`] only returns headers whose element
/// count and data size fit in a `usize`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NpyHeader {
    /// Element type.
    pub dtype: Dtype,
    /// Shape (C order).
    pub shape: Vec<usize>,
    /// Byte offset of the data.
    pub data_offset: usize,
}

impl NpyHeader {
    /// Number of elements, or `None` when the product of the shape overflows a `usize`.
    pub fn elements(&self) -> Option<usize> {
        self.shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d))
    }

    /// Size of the data in bytes, or `None` when it overflows a `usize`.
    pub fn data_bytes(&self) -> Option<usize> {
        self.elements()?.checked_mul(self.dtype.size())
    }
}

fn format_err(path: &str, what: impl Into<String>) -> NpyError {
    NpyError::Format {
        path: path.to_string(),
        what: what.into(),
    }
}

fn io_err(path: &str) -> impl Fn(std::io::Error) -> NpyError + '_ {
    move |source| NpyError::Io {
        path: path.to_string(),
        source,
    }
}

/// Reads and parses the header from `r`; `path` labels errors.
pub fn read_header(r: &mut impl Read, path: &str) -> Result<NpyHeader, NpyError> {
    let mut pre = [0u8; 8];
    r.read_exact(&mut pre)
        .map_err(|_| format_err(path, "offset 0: not a .npy file (too short)"))?;
    if &pre[..6] != MAGIC {
        return Err(format_err(path, "offset 0: not a .npy file (bad magic)"));
    }
    let (major, minor) = (pre[6], pre[7]);
    let (len, prefix) = match major {
        1 => {
            let mut b = [0u8; 2];
            r.read_exact(&mut b)
                .map_err(|_| format_err(path, "offset 8: truncated header length"))?;
            (usize::from(u16::from_le_bytes(b)), 10)
        }
        2 | 3 => {
            let mut b = [0u8; 4];
            r.read_exact(&mut b)
                .map_err(|_| format_err(path, "offset 8: truncated header length"))?;
            (u32::from_le_bytes(b) as usize, 12)
        }
        _ => {
            return Err(format_err(
                path,
                format!("offset 6: unsupported .npy version {major}.{minor}"),
            ));
        }
    };
    if len > MAX_HEADER_BYTES {
        return Err(format_err(
            path,
            format!("offset 8: header length {len} exceeds the limit of {MAX_HEADER_BYTES} bytes"),
        ));
    }
    let mut text = vec![0u8; len];
    r.read_exact(&mut text)
        .map_err(|_| format_err(path, format!("offset {prefix}: header truncated")))?;
    let text = String::from_utf8_lossy(&text);
    parse_dict(&text, path, prefix + len)
}

/// Text after `'key':` in the header dictionary.
fn field<'a>(text: &'a str, key: &str, path: &str) -> Result<&'a str, NpyError> {
    let k = format!("'{key}'");
    let at = text
        .find(&k)
        .ok_or_else(|| format_err(path, format!("header has no {k}")))?;
    let rest = text[at + k.len()..].trim_start();
    rest.strip_prefix(':')
        .map(str::trim_start)
        .ok_or_else(|| format_err(path, format!("header: no ':' after {k}")))
}

fn parse_dict(text: &str, path: &str, data_offset: usize) -> Result<NpyHeader, NpyError> {
    let descr = field(text, "descr", path)?;
    let descr = descr
        .strip_prefix('\'')
        .and_then(|d| d.split('\'').next())
        .ok_or_else(|| format_err(path, "header: 'descr' is not a string"))?;
    let dtype = match descr {
        "|u1" | "<u1" | "u1" => Dtype::U8,
        "<f8" => Dtype::F64,
        "<i8" => Dtype::I64,
        other => {
            return Err(NpyError::Unsupported {
                path: path.to_string(),
                what: format!(
                    "dtype '{other}' not supported (need '<f8', '|u1' or '<i8', little-endian)"
                ),
            });
        }
    };
    let fortran = field(text, "fortran_order", path)?;
    if fortran.starts_with("True") {
        return Err(NpyError::Unsupported {
            path: path.to_string(),
            what: "Fortran-order arrays not supported (need C order)".into(),
        });
    }
    if !fortran.starts_with("False") {
        return Err(format_err(
            path,
            "header: 'fortran_order' is not True or False",
        ));
    }
    let shape = field(text, "shape", path)?;
    let inner = shape
        .strip_prefix('(')
        .and_then(|s| s.split(')').next())
        .ok_or_else(|| format_err(path, "header: 'shape' is not a tuple"))?;
    let shape = inner
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.trim_end_matches('L').parse::<usize>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|_| format_err(path, format!("header: bad shape ({inner})")))?;
    if shape.len() > MAX_DIMS {
        return Err(format_err(
            path,
            format!(
                "header: shape has {} dimensions, more than the limit of {MAX_DIMS}",
                shape.len()
            ),
        ));
    }
    let header = NpyHeader {
        dtype,
        shape,
        data_offset,
    };
    if header.data_bytes().is_none() {
        return Err(format_err(
            path,
            format!(
                "header: shape ({inner}) of {} needs more than {} bytes",
                dtype.descr(),
                usize::MAX
            ),
        ));
    }
    Ok(header)
}

/// An in-memory array.
#[derive(Debug, Clone, PartialEq)]
pub enum NpyData {
    /// uint8 elements.
    U8(Vec<u8>),
    /// float64 elements.
    F64(Vec<f64>),
    /// int64 elements.
    I64(Vec<i64>),
}

/// A whole `.npy` array: shape and C-order data.
#[derive(Debug, Clone, PartialEq)]
pub struct NpyArray {
    /// Shape.
    pub shape: Vec<usize>,
    /// Elements.
    pub data: NpyData,
}

/// Reads a whole `.npy` file.
pub fn read_npy(path: &Path) -> Result<NpyArray, NpyError> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(io_err(&name))?;
    read_npy_from(&mut BufReader::new(file), &name)
}

/// Reads a whole array from `r`; `path` labels errors. The data must fill the shape exactly.
pub fn read_npy_from(r: &mut impl Read, path: &str) -> Result<NpyArray, NpyError> {
    let h = read_header(r, path)?;
    read_data(r, &h, path)
}

/// Reads the data of an array whose header `h` has just been read from `r` (by
/// [`read_header`]); `path` labels errors. The data must fill the shape exactly.
pub fn read_data(r: &mut impl Read, h: &NpyHeader, path: &str) -> Result<NpyArray, NpyError> {
    let bytes = h.data_bytes().ok_or_else(|| {
        format_err(
            path,
            format!("header: shape {:?} overflows the address space", h.shape),
        )
    })?;
    // Grows with the bytes present, not with `bytes`: a lying header costs nothing.
    let mut raw = Vec::new();
    r.take((bytes as u64).saturating_add(1))
        .read_to_end(&mut raw)
        .map_err(io_err(path))?;
    if raw.len() != bytes {
        let what = if raw.len() < bytes {
            "truncated"
        } else {
            "longer than its shape"
        };
        return Err(format_err(
            path,
            format!(
                "offset {}: data {what} ({bytes} bytes expected)",
                h.data_offset + raw.len().min(bytes)
            ),
        ));
    }
    let data = match h.dtype {
        Dtype::U8 => NpyData::U8(raw),
        Dtype::F64 => NpyData::F64(
            raw.chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().unwrap_or_default()))
                .collect(),
        ),
        Dtype::I64 => NpyData::I64(
            raw.chunks_exact(8)
                .map(|c| i64::from_le_bytes(c.try_into().unwrap_or_default()))
                .collect(),
        ),
    };
    Ok(NpyArray {
        shape: h.shape.clone(),
        data,
    })
}

/// Writes a version-1.0 header (version 2.0 if it does not fit) for `dtype` and `shape`.
pub fn write_header(w: &mut impl Write, dtype: Dtype, shape: &[usize]) -> std::io::Result<()> {
    let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
    let tuple = if shape.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    };
    let dict = format!(
        "{{'descr': '{}', 'fortran_order': False, 'shape': {tuple}, }}",
        dtype.descr()
    );
    // Total header (prefix + dict + padding + '\n') is a multiple of 64.
    let v1 = 10 + dict.len() < u16::MAX as usize;
    let prefix = if v1 { 10 } else { 12 };
    let total = (prefix + dict.len() + 1).div_ceil(64) * 64;
    let len = total - prefix;
    w.write_all(MAGIC)?;
    if v1 {
        w.write_all(&[1, 0])?;
        w.write_all(&(len as u16).to_le_bytes())?;
    } else {
        w.write_all(&[2, 0])?;
        w.write_all(&(len as u32).to_le_bytes())?;
    }
    w.write_all(dict.as_bytes())?;
    w.write_all(&vec![b' '; len - dict.len() - 1])?;
    w.write_all(b"\n")
}

fn write_file(
    path: &Path,
    dtype: Dtype,
    shape: &[usize],
    body: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), NpyError> {
    let name = path.display().to_string();
    let file = std::fs::File::create(path).map_err(io_err(&name))?;
    let mut w = BufWriter::new(file);
    write_header(&mut w, dtype, shape).map_err(io_err(&name))?;
    body(&mut w).map_err(io_err(&name))?;
    w.flush().map_err(io_err(&name))
}

fn shape_check(path: &Path, shape: &[usize], len: usize) -> Result<(), NpyError> {
    if shape.iter().product::<usize>() != len {
        return Err(NpyError::Unsupported {
            path: path.display().to_string(),
            what: format!("{len} values do not fill shape {shape:?}"),
        });
    }
    Ok(())
}

/// Writes a float64 array.
pub fn write_npy_f64(path: &Path, shape: &[usize], data: &[f64]) -> Result<(), NpyError> {
    shape_check(path, shape, data.len())?;
    write_file(path, Dtype::F64, shape, |w| {
        data.iter().try_for_each(|v| w.write_all(&v.to_le_bytes()))
    })
}

/// Writes an int64 array.
pub fn write_npy_i64(path: &Path, shape: &[usize], data: &[i64]) -> Result<(), NpyError> {
    shape_check(path, shape, data.len())?;
    write_file(path, Dtype::I64, shape, |w| {
        data.iter().try_for_each(|v| w.write_all(&v.to_le_bytes()))
    })
}

/// Writes a uint8 array.
pub fn write_npy_u8(path: &Path, shape: &[usize], data: &[u8]) -> Result<(), NpyError> {
    shape_check(path, shape, data.len())?;
    write_file(path, Dtype::U8, shape, |w| w.write_all(data))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn to_bytes(dtype: Dtype, shape: &[usize], body: &[u8]) -> Vec<u8> {
        let mut v = Vec::new();
        write_header(&mut v, dtype, shape).unwrap();
        v.extend_from_slice(body);
        v
    }

    #[test]
    fn header_is_numpy_compatible() {
        let v = to_bytes(Dtype::F64, &[3], &[]);
        assert_eq!(v.len(), 128);
        assert_eq!(&v[..8], b"\x93NUMPY\x01\x00");
        let text = String::from_utf8_lossy(&v[10..]);
        assert!(text.starts_with("{'descr': '<f8', 'fortran_order': False, 'shape': (3,), }"));
        assert!(text.ends_with('\n'));
        let h = read_header(&mut &v[..], "x.npy").unwrap();
        assert_eq!(
            (h.dtype, h.shape, h.data_offset),
            (Dtype::F64, vec![3], 128)
        );
    }

    #[test]
    fn reads_numpy_written_header_variants() {
        // As numpy 1.x writes it, plus a version-2 file and a scalar shape.
        for (ver, dict) in [
            (
                1u8,
                "{'descr': '|u1', 'fortran_order': False, 'shape': (2, 1), }",
            ),
            (
                2,
                "{'descr': '<i8', 'fortran_order': False, 'shape': (1,), }",
            ),
            (3, "{'shape': (), 'fortran_order': False, 'descr': '<f8'}"),
        ] {
            let mut v = b"\x93NUMPY".to_vec();
            v.extend_from_slice(&[ver, 0]);
            if ver == 1 {
                v.extend_from_slice(&(dict.len() as u16).to_le_bytes());
            } else {
                v.extend_from_slice(&(dict.len() as u32).to_le_bytes());
            }
            v.extend_from_slice(dict.as_bytes());
            v.extend_from_slice(&[7u8; 8][..if ver == 1 { 2 } else { 8 }]);
            let a = read_npy_from(&mut &v[..], "v.npy").unwrap();
            match a.data {
                NpyData::U8(d) => assert_eq!((a.shape, d), (vec![2, 1], vec![7, 7])),
                NpyData::I64(d) => assert_eq!(d, vec![0x0707_0707_0707_0707]),
                NpyData::F64(d) => assert_eq!((a.shape.len(), d.len()), (0, 1)),
            }
        }
    }

    #[test]
    fn errors_name_the_file() {
        let e = |b: &[u8]| {
            read_npy_from(&mut &b[..], "bad.npy")
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            e(b"PK\x03\x04zipzip"),
            "bad.npy: offset 0: not a .npy file (bad magic)"
        );
        assert!(
            e(&to_bytes(Dtype::F64, &[2], &[0; 8]))
                .starts_with("bad.npy: offset 136: data truncated")
        );
        assert!(e(&to_bytes(Dtype::U8, &[1], &[0; 2])).contains("longer than its shape"));
        let big_endian = b"\x93NUMPY\x01\x00\x3c\x00{'descr': '>f8', 'fortran_order': False, 'shape': (1,), }  \n";
        assert!(
            e(big_endian).contains("dtype '>f8' not supported"),
            "{}",
            e(big_endian)
        );
        let fortran = b"\x93NUMPY\x01\x00\x3b\x00{'descr': '<f8', 'fortran_order': True, 'shape': (1,), }  \n";
        assert!(e(fortran).contains("Fortran-order"));
        assert!(
            read_npy(Path::new("/nonexistent/x.npy"))
                .unwrap_err()
                .to_string()
                .starts_with("/nonexistent/x.npy: ")
        );
    }

    /// A version-1.0 file with `dict` as its header and `body` as its data.
    fn with_dict(dict: &str, body: &[u8]) -> Vec<u8> {
        let mut v = b"\x93NUMPY\x01\x00".to_vec();
        v.extend_from_slice(&(dict.len() as u16).to_le_bytes());
        v.extend_from_slice(dict.as_bytes());
        v.extend_from_slice(body);
        v
    }

    #[test]
    fn overflowing_shapes_are_errors() {
        for shape in [
            "(4611686018427387904, 4)",
            "(18446744073709551615, 260, 346, 3)",
            "(3300000000000001, 260, 346, 3)",
        ] {
            let dict = format!("{{'descr': '<f8', 'fortran_order': False, 'shape': {shape}, }}");
            let bytes = with_dict(&dict, &[0; 16]);
            let e = read_header(&mut &bytes[..], "big.npy")
                .unwrap_err()
                .to_string();
            assert!(
                e.starts_with("big.npy: header: shape") && e.contains("needs more than"),
                "{e}"
            );
            let e = read_npy_from(&mut &bytes[..], "big.npy")
                .unwrap_err()
                .to_string();
            assert!(e.contains("needs more than"), "{e}");
        }
        let h = NpyHeader {
            dtype: Dtype::F64,
            shape: vec![1 << 62, 4],
            data_offset: 0,
        };
        assert_eq!((h.elements(), h.data_bytes()), (None, None));
    }

    #[test]
    fn lying_shape_costs_only_the_bytes_present() {
        // Declares 44.7 GB, holds 16 bytes: a truncation error, no allocation of the declared size.
        let dict = "{'descr': '|u1', 'fortran_order': False, 'shape': (1000000, 260, 346, 3), }";
        let bytes = with_dict(dict, &[0; 16]);
        let e = read_npy_from(&mut &bytes[..], "lie.npy")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("data truncated (269880000000 bytes expected)"),
            "{e}"
        );
    }

    #[test]
    fn too_many_dimensions_is_an_error() {
        let shape = vec!["1"; MAX_DIMS + 1].join(", ");
        let dict = format!("{{'descr': '|u1', 'fortran_order': False, 'shape': ({shape}), }}");
        let e = read_npy_from(&mut &with_dict(&dict, &[0])[..], "dims.npy")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("65 dimensions") && e.contains("limit of 64"),
            "{e}"
        );
    }

    proptest! {
        #[test]
        fn file_round_trip(shape in proptest::collection::vec(0usize..5, 0..4), seed in any::<u64>()) {
            let n: usize = shape.iter().product();
            let f: Vec<f64> = (0..n).map(|i| (i as f64 + 0.5) * (seed as f64 - 1e18)).collect();
            let i: Vec<i64> = (0..n).map(|i| i as i64 * seed as i64).collect();
            let u: Vec<u8> = (0..n).map(|i| (i as u64 ^ seed) as u8).collect();
            let dir = std::env::temp_dir();
            let p = dir.join(format!("fastslow-npy-{}-{seed}.npy", std::process::id()));
            write_npy_f64(&p, &shape, &f).unwrap();
            prop_assert_eq!(read_npy(&p).unwrap(), NpyArray { shape: shape.clone(), data: NpyData::F64(f) });
            write_npy_i64(&p, &shape, &i).unwrap();
            prop_assert_eq!(read_npy(&p).unwrap(), NpyArray { shape: shape.clone(), data: NpyData::I64(i) });
            write_npy_u8(&p, &shape, &u).unwrap();
            prop_assert_eq!(read_npy(&p).unwrap(), NpyArray { shape, data: NpyData::U8(u) });
            std::fs::remove_file(&p).unwrap();
        }
    }
}

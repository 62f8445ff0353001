//! The reference database: descriptors stored as one contiguous, 64-byte-aligned array of rows
//! padded to a multiple of 64 values (5,590 → 5,632) and their u8-quantised copy. The binary
//! file they are saved in is [`crate::formats::database`].

use crate::simd::Isa;
use crate::vpr::aligned::AlignedBuf;
use crate::vpr::kernels::{Kernels, round_half_away};

/// Row padding granularity, values: rows are padded with zeros to a multiple of this.
pub const ROW_ALIGN_VALUES: usize = 64;

/// Errors of the database: bad files (with file name and offset) and mismatched descriptors.
#[derive(Debug, thiserror::Error)]
pub enum DatabaseError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// File name.
        path: String,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The first 8 bytes are not `FSVPRDB\0`.
    #[error("{path}: offset 0: not a fastslow VPR database (bad magic)")]
    BadMagic {
        /// File name.
        path: String,
    },
    /// A header field has a value this version cannot read.
    #[error("{path}: offset {offset}: unsupported {field} {value}")]
    BadHeader {
        /// File name.
        path: String,
        /// Byte offset of the field.
        offset: u64,
        /// Field name.
        field: &'static str,
        /// Value found.
        value: u64,
    },
    /// The file ends before the header or the data it announces.
    #[error("{path}: offset {offset}: file truncated ({expected} bytes expected in total)")]
    Truncated {
        /// File name.
        path: String,
        /// Where the data ran out.
        offset: u64,
        /// Bytes the header announces.
        expected: u64,
    },
    /// There are bytes after the announced data.
    #[error("{path}: offset {offset}: unexpected trailing bytes")]
    TrailingBytes {
        /// File name.
        path: String,
        /// First extra byte.
        offset: u64,
    },
    /// A stored value is NaN or infinite.
    #[error("{path}: offset {offset}: row {row}: non-finite descriptor value")]
    NonFinite {
        /// File name.
        path: String,
        /// Offset of the value.
        offset: u64,
        /// Row (descriptor index, from 0) holding the value.
        row: u64,
    },
    /// A descriptor's length differs from the database's.
    #[error("descriptor has {got} values, the database holds {expected}-value descriptors")]
    DimensionMismatch {
        /// Database descriptor length.
        expected: usize,
        /// Length given.
        got: usize,
    },
}

/// Row stride for descriptors of `dim` values.
pub fn padded_len(dim: usize) -> usize {
    dim.div_ceil(ROW_ALIGN_VALUES).max(1) * ROW_ALIGN_VALUES
}

/// f32 reference descriptors, one aligned padded row each.
#[derive(Debug, Clone)]
pub struct Database {
    // The fields are crate-visible for the file reader (`formats::database`), which fills rows
    // in place.
    pub(crate) dim: usize,
    pub(crate) stride: usize,
    pub(crate) rows: usize,
    pub(crate) data: AlignedBuf<f32>,
    /// Σ of each row's values in f64 (the batched matcher's SAD = Σr + Σq − 2 Σmin needs them).
    pub(crate) sums: Vec<f64>,
}

/// Σ of `values` in f64: eight interleaved partial sums (so the adds vectorise instead of
/// waiting on each other), then added in order. The batched matcher takes its query sums from
/// here too.
pub(crate) fn sum_of(values: &[f32]) -> f64 {
    let (eights, tail) = values.as_chunks::<8>();
    let mut acc = [0.0f64; 8];
    for chunk in eights {
        for (a, &v) in acc.iter_mut().zip(chunk) {
            *a += f64::from(v);
        }
    }
    acc.iter().sum::<f64>() + tail.iter().map(|&v| f64::from(v)).sum::<f64>()
}

impl Database {
    /// An empty database of `dim`-value descriptors.
    pub fn new(dim: usize) -> Self {
        Self {
            dim,
            stride: padded_len(dim),
            rows: 0,
            data: AlignedBuf::default(),
            sums: Vec::new(),
        }
    }

    /// Descriptor length.
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Row stride in values (≥ dim, multiple of 64; the padding is zero).
    pub fn stride(&self) -> usize {
        self.stride
    }

    /// Number of descriptors.
    pub fn len(&self) -> usize {
        self.rows
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.rows == 0
    }

    /// Bytes of descriptor data scanned per query (rows × stride × 4).
    pub fn scan_bytes(&self) -> usize {
        self.rows * self.stride * 4
    }

    /// Reserves room for `additional` more rows.
    pub fn reserve(&mut self, additional: usize) {
        self.data.reserve(additional * self.stride);
        self.sums.reserve(additional);
    }

    /// Appends a descriptor; returns its index.
    pub fn push(&mut self, descriptor: &[f32]) -> Result<usize, DatabaseError> {
        self.push_with(descriptor.len(), |row| row.copy_from_slice(descriptor))
    }

    /// Appends an f64 descriptor (rounded to f32); returns its index.
    pub fn push_f64(&mut self, descriptor: &[f64]) -> Result<usize, DatabaseError> {
        self.push_with(descriptor.len(), |row| {
            for (d, &s) in row.iter_mut().zip(descriptor) {
                *d = s as f32;
            }
        })
    }

    fn push_with(
        &mut self,
        len: usize,
        fill: impl FnOnce(&mut [f32]),
    ) -> Result<usize, DatabaseError> {
        if len != self.dim {
            return Err(DatabaseError::DimensionMismatch {
                expected: self.dim,
                got: len,
            });
        }
        let start = self.rows * self.stride;
        self.data.resize(start + self.stride);
        let row = &mut self.data.as_mut_slice()[start..start + self.dim];
        fill(row);
        self.sums.push(sum_of(row));
        self.rows += 1;
        Ok(self.rows - 1)
    }

    /// Padded row `index` (stride values), or `None` past the end.
    pub fn row(&self, index: usize) -> Option<&[f32]> {
        (index < self.rows)
            .then(|| &self.data.as_slice()[index * self.stride..(index + 1) * self.stride])
    }

    /// All padded rows, contiguous (rows × stride values).
    pub fn as_slice(&self) -> &[f32] {
        self.data.as_slice()
    }

    /// Σ of the values of row `index`, summed in f64, or `None` past the end.
    pub fn row_sum(&self, index: usize) -> Option<f64> {
        self.sums.get(index).copied()
    }

    /// The u8-quantised copy of this database (see [`Quantizer`]), quantised with the fastest
    /// kernels of this CPU (every instruction set gives the same codes).
    pub fn quantize(&self, quantizer: Quantizer) -> QuantizedDatabase {
        self.quantize_with_isa(quantizer, Isa::detect())
    }

    /// [`Database::quantize`] on the kernels of `isa` (for tests and benchmarks).
    pub fn quantize_with_isa(&self, quantizer: Quantizer, isa: Isa) -> QuantizedDatabase {
        let kernels = Kernels::new(isa);
        let mut data = AlignedBuf::<u8>::zeroed(self.rows * self.stride);
        for (dst, src) in data
            .as_mut_slice()
            .chunks_exact_mut(self.stride)
            .zip(self.data.as_slice().chunks_exact(self.stride))
        {
            quantizer.quantize_on(kernels, &src[..self.dim], dst);
        }
        QuantizedDatabase {
            dim: self.dim,
            stride: self.stride,
            rows: self.rows,
            data,
            quantizer,
        }
    }
}

/// u8 quantisation of descriptor values.
///
/// Z-scores: q = clamp(offset + round(scale · v), 0, 255) (round half away from zero); the
/// default 128 + round(16 · z) covers z ∈ [−8, +7.94] in steps of 1/16.
///
/// Seed-layout descriptors (5,590 values) carry 470 raw grey values (0..105) outside the full
/// patches, which the z-score code would saturate (and so drop from the distance). With
/// `raw_border` (the default) those are stored exactly as round(v) clamped to 0..255 in a
/// separate segment after the 5,120 z-score codes (row = 5,120 z codes, then 470 raw codes,
/// zero padding to 5,632). The distance estimate is
/// (SAD_z / scale + SAD_raw) / dim, the f32 mean absolute difference up to rounding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quantizer {
    /// Code of the z-score 0.
    pub offset: f32,
    /// Codes per unit of z-score.
    pub scale: f32,
    /// Keep the seed layout's raw border values exact in their own segment (only applies to
    /// 5,590-value descriptors).
    pub raw_border: bool,
}

impl Default for Quantizer {
    fn default() -> Self {
        Self {
            offset: 128.0,
            scale: 16.0,
            raw_border: true,
        }
    }
}

/// Values of the seed layout inside full 8 × 8 patches.
const SEED_TILED: usize = 64 * 80;

impl Quantizer {
    /// The z-score code of `v`.
    #[inline]
    pub fn quantize(&self, v: f32) -> u8 {
        (self.offset + round_half_away(self.scale * v)).clamp(0.0, 255.0) as u8
    }

    /// Where the raw segment starts in a quantised row of `dim` values (`None`: one uniform
    /// segment).
    pub fn raw_segment_start(&self, dim: usize) -> Option<usize> {
        (self.raw_border && dim == crate::vpr::SEED_DESCRIPTOR_LEN).then_some(SEED_TILED)
    }

    /// Quantises a `src` descriptor into the row layout described above (`dst` ≥ src length),
    /// with the fastest kernels of this CPU (a [`crate::vpr::Matcher`] and
    /// [`Database::quantize`] use the kernels they were built with).
    pub fn quantize_into(&self, src: &[f32], dst: &mut [u8]) {
        self.quantize_on(Kernels::detect(), src, dst);
    }

    /// [`Quantizer::quantize_into`] on `kernels`: every instruction set gives the codes of
    /// [`Quantizer::quantize`] (see [`Kernels::quantize_u8`]).
    pub(crate) fn quantize_on(&self, kernels: Kernels, src: &[f32], dst: &mut [u8]) {
        let z_codes = |src: &[f32], dst: &mut [u8]| {
            kernels.quantize_u8(src, dst, self.scale, self.offset);
        };
        // round(v) clamped to 0..=255 is the z code with scale 1 and offset 0.
        let raw_codes = |src: &[f32], dst: &mut [u8]| kernels.quantize_u8(src, dst, 1.0, 0.0);
        if self.raw_segment_start(src.len()).is_none() {
            return z_codes(src, dst);
        }
        // Runs, not values, so the loops vectorise: in each of the first 64 rows the first 80
        // columns are inside full patches (z codes) and the last 6 are border; row 64 is all
        // border. Raw codes go after the z codes, in row-major order.
        let (z_dst, raw_dst) = dst.split_at_mut(SEED_TILED.min(dst.len()));
        let (mut z, mut raw) = (z_dst.chunks_mut(80), raw_dst.chunks_mut(6));
        let (rows, last) = src.split_at(64 * crate::vpr::SMALL_WIDTH);
        for row in rows.chunks_exact(crate::vpr::SMALL_WIDTH) {
            z_codes(&row[..80], z.next().unwrap_or_default());
            raw_codes(&row[80..], raw.next().unwrap_or_default());
        }
        let rest = raw_dst.get_mut(64 * 6..).unwrap_or_default();
        raw_codes(last, rest);
    }
}

/// u8-quantised reference descriptors (rows padded like [`Database`], padding = 0 in both the
/// rows and the matcher's query so it adds nothing to the SAD).
#[derive(Debug, Clone)]
pub struct QuantizedDatabase {
    dim: usize,
    stride: usize,
    rows: usize,
    data: AlignedBuf<u8>,
    quantizer: Quantizer,
}

impl QuantizedDatabase {
    /// Descriptor length.
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Row stride, bytes.
    pub fn stride(&self) -> usize {
        self.stride
    }
    /// Number of descriptors.
    pub fn len(&self) -> usize {
        self.rows
    }
    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.rows == 0
    }
    /// The quantiser used.
    pub fn quantizer(&self) -> Quantizer {
        self.quantizer
    }
    /// Bytes scanned per query.
    pub fn scan_bytes(&self) -> usize {
        self.rows * self.stride
    }
    /// Padded row `index`, or `None` past the end.
    pub fn row(&self, index: usize) -> Option<&[u8]> {
        (index < self.rows)
            .then(|| &self.data.as_slice()[index * self.stride..(index + 1) * self.stride])
    }
    /// All rows, contiguous.
    pub fn as_slice(&self) -> &[u8] {
        self.data.as_slice()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two 5-value descriptors.
    pub(super) fn sample() -> Database {
        let mut db = Database::new(5);
        db.push(&[1.0, -2.0, 3.5, 0.0, 7.25]).unwrap();
        db.push_f64(&[0.5, 0.25, -0.125, 1e-3, 9.0]).unwrap();
        db
    }

    #[test]
    fn rows_are_padded_aligned_and_summed() {
        let db = sample();
        assert_eq!((db.stride(), db.len()), (64, 2));
        assert_eq!(db.row(1).unwrap().as_ptr() as usize % 64, 0);
        assert!(db.row(0).unwrap()[5..].iter().all(|&v| v == 0.0));
        assert!(db.row(2).is_none());
        // Row sums of the stored (f32-rounded) values.
        assert_eq!(db.row_sum(0), Some(9.75));
        assert_eq!(
            db.row_sum(1),
            Some(0.5 + 0.25 - 0.125 + f64::from(1e-3f32) + 9.0)
        );
        assert_eq!(db.row_sum(2), None);
        assert_eq!(padded_len(5590), 5632);
        assert!(matches!(
            db.clone().push(&[1.0]),
            Err(DatabaseError::DimensionMismatch {
                expected: 5,
                got: 1
            })
        ));
    }

    #[test]
    fn fast_rounding_matches_round_on_every_kind_of_value() {
        let mut s = 7u32;
        let specials = [
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            0.49999997,
            -0.49999997,
            8388607.5,
            8388608.0,
            1e9,
            -1e9,
            3e38,
            -3e38,
            0.0,
            -0.0,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let randoms = (0..200_000).map(|_| {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            f32::from_bits(s)
        });
        let q = Quantizer::default();
        let mut values = Vec::new();
        for x in specials.into_iter().chain(randoms) {
            let (got, want) = (round_half_away(x), x.round());
            if x.is_nan() {
                assert!(got.is_nan());
            } else if x.abs() < 1_073_741_824.0 {
                assert_eq!(got.to_bits(), want.to_bits(), "{x:e}");
            }
            // The codes agree everywhere, including huge values and infinities.
            let old = (q.offset + (q.scale * x).round()).clamp(0.0, 255.0) as u8;
            assert_eq!(q.quantize(x), old, "{x:e}");
            values.push(x);
        }
        // Every kernel's vector path gives the scalar codes (a length that leaves a tail of 3
        // after 8- and 16-lane steps), as z codes and as raw-border codes (scale 1, offset 0).
        values.truncate(values.len() / 16 * 16 + 3);
        let raw = Quantizer {
            offset: 0.0,
            scale: 1.0,
            ..q
        };
        for k in Kernels::all() {
            for (quantizer, what) in [(q, "z"), (raw, "raw")] {
                let mut codes = vec![0u8; values.len()];
                quantizer.quantize_on(k, &values, &mut codes);
                for (x, c) in values.iter().zip(codes) {
                    assert_eq!(c, quantizer.quantize(*x), "{k:?} {what} {x:e}");
                }
            }
        }
        // The raw-border code is round(v) clamped to 0..=255.
        for x in [-0.5f32, 0.49999997, 0.5, 104.5, 255.4, 255.5, 1e9, f32::NAN] {
            assert_eq!(raw.quantize(x), x.round().clamp(0.0, 255.0) as u8, "{x:e}");
        }
    }

    #[test]
    fn quantizer_codes() {
        let q = Quantizer::default();
        assert_eq!(q.quantize(0.0), 128);
        assert_eq!(q.quantize(1.0), 144);
        assert_eq!(q.quantize(-0.03125), 127); // −0.5 rounds away from zero
        assert_eq!(q.quantize(100.0), 255);
        assert_eq!(q.quantize(-100.0), 0);
        // Seed layout: z codes first, raw border values (exact) after them.
        let mut seed = vec![0.5f32; crate::vpr::SEED_DESCRIPTOR_LEN];
        seed[80] = 42.0; // row 0, column 80: border
        seed[64 * 86] = 105.0; // row 64: border
        let mut row = vec![0u8; 5632];
        q.quantize_into(&seed, &mut row);
        for k in Kernels::all() {
            let mut other = vec![7u8; 5632];
            other[5590..].fill(0);
            q.quantize_on(k, &seed, &mut other);
            assert_eq!(other, row, "{k:?}");
        }
        assert!(row[..SEED_TILED].iter().all(|&c| c == 136));
        // 64 rows × 6 border columns precede row 64; 0.5 rounds away from zero.
        assert_eq!(
            (row[SEED_TILED], row[SEED_TILED + 6], row[SEED_TILED + 384]),
            (42, 1, 105)
        );
        assert!(row[5590..].iter().all(|&c| c == 0));
        assert_eq!(q.raw_segment_start(5590), Some(5120));
        assert_eq!(
            Quantizer {
                raw_border: false,
                ..q
            }
            .raw_segment_start(5590),
            None
        );
        let qdb = sample().quantize(q);
        assert_eq!(&qdb.row(0).unwrap()[..5], &[144, 96, 184, 128, 244]);
        assert!(qdb.row(0).unwrap()[5..].iter().all(|&v| v == 0));
    }
}

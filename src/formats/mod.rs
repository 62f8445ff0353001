//! Every file format fastslow reads or writes, with one format enum ([`Format`]) and one
//! detector ([`detect`], by signature; [`detect_path`] adds the file extension for the one
//! format without a signature):
//!
//! | format | module | signature | reader / writer |
//! | --- | --- | --- | --- |
//! | fastslow raw recording (`fastslow record`) | [`recording`] | `FSLOWRAW` | [`recording::RecordingReader`] / [`recording::RecordingWriter`] |
//! | jAER AEDAT 2.0 | [`aedat::aedat2`] | `#!AER-DAT2.0` | [`aedat::Aedat2Reader`] / [`aedat::Aedat2Writer`] |
//! | DV AEDAT 4.0 | [`aedat::aedat4`] | `#!AER-DAT4.0` | [`aedat::Aedat4Reader`] |
//! | NumPy `.npy` | [`npy`] | `\x93NUMPY` | [`npy::read_header`], [`npy::read_data`] / [`npy::write_npy_f64`], … |
//! | reference database | [`database`] | `FSVPRDB\0` | `Database::load` / `Database::save` |
//! | ROS1 bag (`/tf` ground truth) | `groundtruth::rosbag` | `#ROSBAG V2.0\n` | `groundtruth::read_rosbag_poses` |
//! | ground-truth CSV (`t,x,y`) | `groundtruth` | none: extension `.csv` | `groundtruth::read_csv` |
//! | raw bulk-endpoint bytes | [`crate::davis346::wire`] | none: only when asked for | `wire::Decoder` |
//!
//! The ROS1 bag and CSV readers are behind the `groundtruth` feature (the bag's bz2 chunks
//! need `bzip2`); their signatures, and so detection, are in the core.
//!
//! Every reader streams over any [`std::io::Read`], allocates in step with the bytes it has
//! actually read (never with a size a header declares), checks every header-derived size
//! against a documented limit, and reports a malformed input as one error line naming the
//! file and the byte offset. `docs/formats.md` lists the limits.
//!
//! Raw bulk-endpoint bytes have no signature, so nothing is ever *detected* as raw: a
//! consumer that accepts them (`fastslow decode --format raw`) must be told.

use std::io::Read;
use std::path::Path;

pub mod aedat;
pub mod database;
#[cfg(feature = "groundtruth")]
pub mod groundtruth;
pub mod npy;
pub mod recording;

/// The signature a ROS1 bag (format 2.0) starts with.
pub const ROSBAG_SIGNATURE: &[u8] = b"#ROSBAG V2.0\n";

/// Bytes of a file's start that [`detect`] needs to tell every format apart (the longest
/// signature is the bag's, 13 bytes).
pub const DETECT_BYTES: usize = 16;

/// A file format fastslow reads or writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Format {
    /// fastslow's raw recording (`fastslow record`): USB transfers, bias writes, gap records.
    Recording,
    /// jAER AEDAT 2.0.
    Aedat2,
    /// iniVation DV AEDAT 4.0.
    Aedat4,
    /// A NumPy `.npy` array.
    Npy,
    /// fastslow's reference database file.
    Database,
    /// A ROS1 bag (format 2.0), read for its `/tf` ground truth.
    Rosbag,
    /// Ground truth as `t,x,y` CSV (no signature: recognised by the `.csv` extension).
    GroundTruthCsv,
    /// Raw DAVIS346 bulk-endpoint bytes (no signature: never detected, only asked for).
    Raw,
}

impl Format {
    /// Every format, the ones with a signature first, in the order [`detect`] tries them.
    pub const ALL: [Format; 8] = [
        Format::Recording,
        Format::Aedat2,
        Format::Aedat4,
        Format::Npy,
        Format::Database,
        Format::Rosbag,
        Format::GroundTruthCsv,
        Format::Raw,
    ];

    /// The formats that carry DAVIS346 events (what `fastslow decode` and
    /// [`crate::runtime::FileSource`] accept).
    pub const EVENT_STREAMS: [Format; 4] = [
        Format::Recording,
        Format::Aedat2,
        Format::Aedat4,
        Format::Raw,
    ];

    /// The bytes every file of this format starts with; `None` for the two formats that have
    /// none (ground-truth CSV, raw bytes).
    pub const fn signature(self) -> Option<&'static [u8]> {
        match self {
            Format::Recording => Some(&recording::MAGIC),
            Format::Aedat2 => Some(aedat::aedat2::AEDAT2_SIGNATURE.as_bytes()),
            // The header line without its CRLF, so that a file with LF line ends is still
            // recognised (and then refused by the reader with the offset of the problem).
            Format::Aedat4 => Some(aedat::aedat4::AEDAT4_SIGNATURE.split_at(12).0),
            Format::Npy => Some(npy::MAGIC),
            Format::Database => Some(&database::MAGIC),
            Format::Rosbag => Some(ROSBAG_SIGNATURE),
            Format::GroundTruthCsv | Format::Raw => None,
        }
    }

    /// A short human name, as error messages use it ("AEDAT 4.0").
    pub const fn name(self) -> &'static str {
        match self {
            Format::Recording => "fastslow recording",
            Format::Aedat2 => "AEDAT 2.0",
            Format::Aedat4 => "AEDAT 4.0",
            Format::Npy => "NumPy .npy",
            Format::Database => "reference database",
            Format::Rosbag => "ROS1 bag",
            Format::GroundTruthCsv => "ground-truth CSV",
            Format::Raw => "raw camera bytes",
        }
    }

    /// True for the formats that carry DAVIS346 events ([`Format::EVENT_STREAMS`]).
    pub const fn is_event_stream(self) -> bool {
        matches!(
            self,
            Format::Recording | Format::Aedat2 | Format::Aedat4 | Format::Raw
        )
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The format of a file whose first bytes are `head` (at least [`DETECT_BYTES`], or the whole
/// file if it is shorter), by signature; `None` when no signature matches.
pub fn detect(head: &[u8]) -> Option<Format> {
    Format::ALL
        .into_iter()
        .find(|f| f.signature().is_some_and(|s| head.starts_with(s)))
}

/// [`detect`], then the file extension for the formats without a signature: `.csv` is
/// ground-truth CSV. Raw bytes are never detected.
pub fn detect_path(path: &Path, head: &[u8]) -> Option<Format> {
    detect(head).or_else(|| {
        path.extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
            .then_some(Format::GroundTruthCsv)
    })
}

/// Reads up to [`DETECT_BYTES`] from `r` (fewer only at its end) for [`detect`].
pub fn read_head(r: &mut impl Read) -> std::io::Result<Vec<u8>> {
    let mut head = Vec::with_capacity(DETECT_BYTES);
    r.take(DETECT_BYTES as u64).read_to_end(&mut head)?;
    Ok(head)
}

/// The format of the file at `path` ([`detect_path`] on its first bytes).
pub fn detect_file(path: &Path) -> std::io::Result<Option<Format>> {
    let head = read_head(&mut std::fs::File::open(path)?)?;
    Ok(detect_path(path, &head))
}

/// `formats` with their signatures, for an error that names what was expected:
/// `fastslow recording ("FSLOWRAW"), AEDAT 2.0 ("#!AER-DAT2.0") or AEDAT 4.0 ("#!AER-DAT4.0")`.
/// Formats without a signature are left out.
pub fn expected_signatures(formats: &[Format]) -> String {
    let named: Vec<String> = formats
        .iter()
        .filter_map(|f| {
            let sig = f.signature()?;
            Some(format!("{} (\"{}\")", f.name(), sig.escape_ascii()))
        })
        .collect();
    match named.split_last() {
        None => String::new(),
        Some((last, [])) => last.clone(),
        Some((last, rest)) => format!("{} or {last}", rest.join(", ")),
    }
}

/// A printable preview of a file's first bytes (at most 12), for an unknown-signature error.
pub fn preview_head(head: &[u8]) -> String {
    format!("{:?}", String::from_utf8_lossy(&head[..head.len().min(12)]))
}

/// Why a reader that takes only `accepted` refuses a file whose first bytes are `head`, as
/// one line: `offset 0: unknown signature "…"; expected …`, or, for a file of another known
/// format, `offset 0: a NumPy .npy file; expected …`.
pub fn refusal(head: &[u8], accepted: &[Format]) -> String {
    let what = match detect(head) {
        Some(f) => format!("a {} file", f.name()),
        None => format!("unknown signature {}", preview_head(head)),
    };
    format!(
        "offset 0: {what}; expected {}",
        expected_signatures(accepted)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_signature_is_detected_and_nothing_else() {
        for f in Format::ALL {
            let Some(sig) = f.signature() else { continue };
            let mut head = sig.to_vec();
            head.extend_from_slice(&[0u8; DETECT_BYTES]);
            assert_eq!(detect(&head), Some(f), "{f}");
            assert_eq!(detect(&head[..sig.len() - 1]), None, "{f}, one byte short");
            let mut flipped = head.clone();
            flipped[0] ^= 1;
            assert_eq!(detect(&flipped), None, "{f}, first byte flipped");
        }
        assert_eq!(detect(b"#!AER-DAT3.1\r\n"), None);
        assert_eq!(detect(b""), None);
        assert_eq!(detect(&[0u8; DETECT_BYTES]), None);
    }

    #[test]
    fn signatures_fit_the_detection_head_and_match_the_readers() {
        assert!(
            Format::ALL
                .iter()
                .filter_map(|f| f.signature())
                .all(|s| s.len() <= DETECT_BYTES)
        );
        assert_eq!(detect(b"#!AER-DAT2.0\r\n#"), Some(Format::Aedat2));
        assert_eq!(detect(b"#!AER-DAT4.0\r\n\x00"), Some(Format::Aedat4));
        #[cfg(feature = "groundtruth")]
        assert_eq!(groundtruth::rosbag::ROSBAG_SIGNATURE, ROSBAG_SIGNATURE);
    }

    #[test]
    fn csv_only_by_extension_and_raw_never() {
        let p = Path::new("gt.CSV");
        assert_eq!(detect_path(p, b"t,x,y\n"), Some(Format::GroundTruthCsv));
        assert_eq!(detect_path(Path::new("gt.txt"), b"t,x,y\n"), None);
        // A signature wins over the extension.
        assert_eq!(detect_path(p, b"FSLOWRAW\x02\x00"), Some(Format::Recording));
        assert_eq!(detect_path(Path::new("x.raw"), &[0x12, 0x34]), None);
        assert!(Format::EVENT_STREAMS.iter().all(|f| f.is_event_stream()));
        assert_eq!(
            Format::ALL.iter().filter(|f| f.is_event_stream()).count(),
            4
        );
    }

    #[test]
    fn expected_signatures_reads_as_a_list() {
        assert_eq!(
            expected_signatures(&Format::EVENT_STREAMS),
            r##"fastslow recording ("FSLOWRAW"), AEDAT 2.0 ("#!AER-DAT2.0") or AEDAT 4.0 ("#!AER-DAT4.0")"##
        );
        assert_eq!(
            expected_signatures(&[Format::Npy]),
            r#"NumPy .npy ("\x93NUMPY")"#
        );
        assert_eq!(expected_signatures(&[Format::Raw]), "");
    }

    #[test]
    fn refusal_names_the_signature_found_and_those_expected() {
        let accepted = [Format::Aedat2, Format::Aedat4];
        assert_eq!(
            refusal(b"$!AER-DAT4.0\r\n", &accepted),
            r##"offset 0: unknown signature "$!AER-DAT4.0"; expected AEDAT 2.0 ("#!AER-DAT2.0") or AEDAT 4.0 ("#!AER-DAT4.0")"##
        );
        assert_eq!(
            refusal(b"FSVPRDB\0\x01\0\0\0", &accepted),
            r##"offset 0: a reference database file; expected AEDAT 2.0 ("#!AER-DAT2.0") or AEDAT 4.0 ("#!AER-DAT4.0")"##
        );
    }

    #[test]
    fn read_head_stops_at_the_detection_length() {
        let mut r = &[7u8; 100][..];
        assert_eq!(read_head(&mut r).unwrap().len(), DETECT_BYTES);
        assert_eq!(r.len(), 100 - DETECT_BYTES);
        let mut short = &b"FSL"[..];
        assert_eq!(read_head(&mut short).unwrap(), b"FSL");
    }
}

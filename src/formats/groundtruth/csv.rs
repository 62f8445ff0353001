//! `t,x,y` CSV ground truth (s, m, m); an optional header line; `#` comments and blank lines
//! are skipped.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use super::Pose;
use super::error::{GroundTruthError, GroundTruthErrorKind, Location, Result};

/// Longest line accepted, bytes, line break included (64 KiB). A `t,x,y` row is well under a hundred bytes; the
/// bound keeps a file without line breaks (or a binary file given by mistake) from being read
/// into memory whole.
pub const MAX_CSV_LINE_BYTES: usize = 64 << 10;

/// Reads the poses of the CSV file at `path`; errors name the file and line.
pub fn read_csv(path: impl AsRef<Path>) -> Result<Vec<Pose>> {
    let name = path.as_ref().display().to_string();
    let file = File::open(path.as_ref()).map_err(|e| {
        GroundTruthError::new(&name, Location::Line(0), GroundTruthErrorKind::Io(e))
    })?;
    read_csv_from(file, &name)
}

/// The three numbers of a data row, or a description of what is wrong.
fn parse_row(line: &str) -> core::result::Result<Pose, String> {
    let fields: Vec<&str> = line.split(',').map(str::trim).collect();
    let [t, x, y] = fields.as_slice() else {
        return Err(format!(
            "expected 3 comma-separated fields t,x,y, found {}",
            fields.len()
        ));
    };
    let number = |name: &str, v: &str| {
        v.parse::<f64>()
            .ok()
            .filter(|n| n.is_finite())
            .ok_or_else(|| format!("{name} = {v:?} is not a finite number"))
    };
    Ok(Pose {
        t_s: number("t", t)?,
        x_m: number("x", x)?,
        y_m: number("y", y)?,
    })
}

/// Reads the poses of a CSV stream named `source_name` in errors.
pub fn read_csv_from(input: impl Read, source_name: &str) -> Result<Vec<Pose>> {
    let mut poses = Vec::new();
    let mut seen_content = false;
    let mut input = BufReader::new(input);
    let mut bytes = Vec::new();
    let mut line_no = 0u64;
    loop {
        line_no += 1;
        let fail = |kind| GroundTruthError::new(source_name, Location::Line(line_no), kind);
        bytes.clear();
        let got = (&mut input)
            .take(MAX_CSV_LINE_BYTES as u64 + 1)
            .read_until(b'\n', &mut bytes)
            .map_err(|e| fail(GroundTruthErrorKind::Io(e)))?;
        if got == 0 {
            break;
        }
        if bytes.len() > MAX_CSV_LINE_BYTES {
            return Err(fail(GroundTruthErrorKind::BadCsv(format!(
                "line longer than the limit of {MAX_CSV_LINE_BYTES} bytes"
            ))));
        }
        let line = core::str::from_utf8(&bytes)
            .map_err(|_| fail(GroundTruthErrorKind::BadCsv("line is not UTF-8".into())))?;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let first_content = !seen_content;
        seen_content = true;
        match parse_row(line) {
            Ok(pose) => poses.push(pose),
            // A non-numeric first row is the header.
            Err(_) if first_content && line.split(',').count() == 3 => {}
            Err(reason) => return Err(fail(GroundTruthErrorKind::BadCsv(reason))),
        }
    }
    Ok(poses)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_with_and_without_header() {
        let with = read_csv_from(&b"t,x,y\n0.5, 1, -2\n\n# note\n1.0,2,3\n"[..], "a.csv").unwrap();
        assert_eq!(with.len(), 2);
        assert_eq!(
            with[0],
            Pose {
                t_s: 0.5,
                x_m: 1.0,
                y_m: -2.0
            }
        );
        let without = read_csv_from(&b"0.5,1,-2\r\n1.0,2,3"[..], "a.csv").unwrap();
        assert_eq!(with, without);
    }

    #[test]
    fn errors_name_file_and_line() {
        let e = read_csv_from(&b"t,x,y\n1,2,3\n1,2\n"[..], "gt.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "gt.csv: line 3: expected 3 comma-separated fields t,x,y, found 2"
        );
        let e = read_csv_from(&b"1,2,3\n1,nan,3\n"[..], "gt.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "gt.csv: line 2: x = \"nan\" is not a finite number"
        );
        let e = read_csv_from(&b"1,2,3\nt,x,y\n"[..], "gt.csv").unwrap_err();
        assert!(e.to_string().starts_with("gt.csv: line 2: t = \"t\""));
        let long = vec![b'1'; MAX_CSV_LINE_BYTES + 1];
        let e = read_csv_from(&long[..], "gt.csv").unwrap_err();
        assert_eq!(
            e.to_string(),
            "gt.csv: line 1: line longer than the limit of 65536 bytes"
        );
        let e = read_csv_from(&b"1,2,3\n\xff,2,3\n"[..], "gt.csv").unwrap_err();
        assert_eq!(e.to_string(), "gt.csv: line 2: line is not UTF-8");
        let e = read_csv("/nonexistent/gt.csv").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("/nonexistent/gt.csv: line 0: I/O error")
        );
    }
}

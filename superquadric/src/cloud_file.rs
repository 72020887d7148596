//! Reading point clouds: find-superquadric's text files (`x y z`, `x y z r g b` or
//! `x y z r g b a` per line) and PLY files (ASCII or binary little-endian, as
//! `iolite-recording`'s `write_ply` writes them).

mod ply;

use std::io::BufRead;
use std::path::{Path, PathBuf};

use nalgebra::Point3;

pub use ply::read_ply;

/// A cloud read from a file.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Cloud {
    /// Positions, as stored (iCub files: root frame, metres).
    pub points: Vec<Point3<f64>>,
    /// One colour per point when the file has them (alpha dropped).
    pub colours: Option<Vec<[u8; 3]>>,
}

/// Why a cloud could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CloudError {
    /// Reading failed.
    #[error("read error")]
    Io(#[from] std::io::Error),
    /// A text line is not 3, 6 or 7 numbers, or its colour is out of 0..=255.
    #[error("line {line}: {reason}")]
    BadLine {
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// Some text lines have colours and others not.
    #[error("line {line}: {found} values where earlier lines have {expected}")]
    MixedColumns {
        /// 1-based line number.
        line: usize,
        /// Values on this line.
        found: usize,
        /// Values on the first data line.
        expected: usize,
    },
    /// The PLY header is malformed or asks for what is not supported (big-endian data,
    /// no `vertex` element, no `x y z`).
    #[error("ply header line {line}: {reason}")]
    PlyHeader {
        /// 1-based line number (the line after the header for what is missing).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The PLY data ends early or holds a value that is not a number.
    #[error("ply element {element} row {row}: {reason}")]
    PlyData {
        /// The element being read.
        element: String,
        /// 0-based row of that element.
        row: usize,
        /// What is wrong.
        reason: String,
    },
}

/// [`read_cloud`] failing on a named file.
#[derive(Debug, thiserror::Error)]
#[error("{}", path.display())]
pub struct CloudFileError {
    /// The file.
    pub path: PathBuf,
    /// What failed.
    #[source]
    pub source: CloudError,
}

/// Reads a cloud, PLY when it starts with `ply`, text otherwise.
///
/// # Errors
/// See [`CloudError`].
pub fn read_cloud(mut reader: impl BufRead) -> Result<Cloud, CloudError> {
    if reader.fill_buf()?.starts_with(b"ply") {
        read_ply(reader)
    } else {
        read_text(reader)
    }
}

/// Opens and reads a cloud file ([`read_cloud`]).
///
/// # Errors
/// The path with the open error or a [`CloudError`].
pub fn read_cloud_file(path: &Path) -> Result<Cloud, CloudFileError> {
    let wrap = |source| CloudFileError {
        path: path.to_owned(),
        source,
    };
    let file = std::fs::File::open(path).map_err(|e| wrap(CloudError::Io(e)))?;
    read_cloud(std::io::BufReader::new(file)).map_err(wrap)
}

/// Reads find-superquadric's text format: per line `x y z`, `x y z r g b` or
/// `x y z r g b a`, whitespace separated; blank lines and lines starting with `#` are
/// skipped. Every data line must have as many values as the first.
///
/// # Errors
/// [`CloudError::BadLine`] or [`CloudError::MixedColumns`] with the line number, or the
/// reader's I/O error.
pub fn read_text(reader: impl BufRead) -> Result<Cloud, CloudError> {
    let mut cloud = Cloud::default();
    let mut columns = None;
    let mut colours = Vec::new();
    let mut values = Vec::with_capacity(7);
    for (index, line) in reader.lines().enumerate() {
        let line = line?;
        let number = index + 1;
        let text = line.trim();
        if text.is_empty() || text.starts_with('#') {
            continue;
        }
        values.clear();
        for token in text.split_whitespace() {
            let v: f64 = token.parse().map_err(|_| CloudError::BadLine {
                line: number,
                reason: format!("'{token}' is not a number"),
            })?;
            values.push(v);
        }
        if !matches!(values.len(), 3 | 6 | 7) {
            return Err(CloudError::BadLine {
                line: number,
                reason: format!(
                    "{} values, expected 3 (x y z), 6 (and r g b) or 7 (and a)",
                    values.len()
                ),
            });
        }
        let expected = *columns.get_or_insert(values.len());
        if values.len() != expected {
            return Err(CloudError::MixedColumns {
                line: number,
                found: values.len(),
                expected,
            });
        }
        cloud
            .points
            .push(Point3::new(values[0], values[1], values[2]));
        if values.len() > 3 {
            let mut rgb = [0u8; 3];
            for (c, &v) in rgb.iter_mut().zip(&values[3..6]) {
                if !(0.0..=255.0).contains(&v) {
                    return Err(CloudError::BadLine {
                        line: number,
                        reason: format!("colour {v} outside 0..=255"),
                    });
                }
                *c = v.round() as u8;
            }
            colours.push(rgb);
        }
    }
    if columns.is_some_and(|c| c > 3) {
        cloud.colours = Some(colours);
    }
    Ok(cloud)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_with_and_without_colours() {
        let xyz = read_text("# a comment\n\n 0.1 -0.2 0.3\n1e-2 2 3\n".as_bytes()).unwrap();
        assert_eq!(
            xyz.points,
            vec![Point3::new(0.1, -0.2, 0.3), Point3::new(0.01, 2.0, 3.0)]
        );
        assert_eq!(xyz.colours, None);
        let rgb = read_cloud("1 2 3 255 0 7\n4 5 6 1 2 3\n".as_bytes()).unwrap();
        assert_eq!(rgb.colours, Some(vec![[255, 0, 7], [1, 2, 3]]));
        let rgba = read_text("1 2 3 10 20 30 255\n".as_bytes()).unwrap();
        assert_eq!(rgba.colours, Some(vec![[10, 20, 30]]));
    }

    #[test]
    fn malformed_lines_give_their_number() {
        let e = read_text("1 2 3\n# c\n1 2 x\n".as_bytes()).unwrap_err();
        assert!(matches!(e, CloudError::BadLine { line: 3, .. }), "{e}");
        let e = read_text("1 2 3\n1 2 3 4\n".as_bytes()).unwrap_err();
        assert!(matches!(e, CloudError::BadLine { line: 2, .. }), "{e}");
        let e = read_text("1 2 3\n1 2 3 4 5 6\n".as_bytes()).unwrap_err();
        assert!(
            matches!(
                e,
                CloudError::MixedColumns {
                    line: 2,
                    found: 6,
                    expected: 3
                }
            ),
            "{e}"
        );
        let e = read_text("1 2 3 4 5 600\n".as_bytes()).unwrap_err();
        assert!(matches!(e, CloudError::BadLine { line: 1, .. }), "{e}");
    }

    #[test]
    fn missing_file_names_the_path() {
        let e = read_cloud_file(Path::new("/nonexistent/cloud.xyz")).unwrap_err();
        assert_eq!(e.path, Path::new("/nonexistent/cloud.xyz"));
        assert!(matches!(e.source, CloudError::Io(_)));
    }
}

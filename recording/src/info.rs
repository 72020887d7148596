//! `info.log`: what a part holds, how it is stamped and which port it came from.

use std::fmt;
use std::io::{self, BufRead, Write};
use std::path::{Path, PathBuf};

use thiserror::Error;

/// An error met while parsing `info.log` or `data.log`.
#[derive(Debug, Error)]
pub enum ParseError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file being read.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: io::Error,
    },
    /// A line does not follow the format.
    #[error("{}:{line}: {message}", path.display())]
    Syntax {
        /// The file being parsed.
        path: PathBuf,
        /// The 1-based line number.
        line: usize,
        /// What is wrong with the line, in lower case.
        message: String,
    },
}

impl ParseError {
    pub(crate) fn syntax(path: &Path, line: usize, message: impl Into<String>) -> Self {
        ParseError::Syntax {
            path: path.to_path_buf(),
            line,
            message: message.into(),
        }
    }
}

/// The file format image frames of a part are stored in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ImageFileFormat {
    /// Binary PPM (`P6`, `.ppm`) for colour and PGM (`P5`, `.pgm`) for mono frames:
    /// `Type: Image;`.
    Ppm,
    /// PNG files: `Type: Image:png;`.
    Png,
    /// JPEG files: `Type: Image:jpg;`.
    Jpg,
}

impl ImageFileFormat {
    /// The file extension (without the dot) used for a frame of the given pixel format.
    pub fn extension(self, pixel: crate::PixelFormat) -> &'static str {
        match (self, pixel) {
            (ImageFileFormat::Ppm, crate::PixelFormat::Rgb8) => "ppm",
            (ImageFileFormat::Ppm, crate::PixelFormat::Mono8) => "pgm",
            (ImageFileFormat::Png, _) => "png",
            (ImageFileFormat::Jpg, _) => "jpg",
        }
    }
}

/// What the messages of a part are, from the `Type:` line of `info.log`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PartKind {
    /// Bottles, stored in YARP text form in `data.log` (`Type: Bottle;`).
    Bottle,
    /// Images, one file per frame next to `data.log`.
    Image {
        /// How the frame files are encoded.
        format: ImageFileFormat,
    },
    /// Depth images (`Type: Depth;`), stored as files next to `data.log`.
    Depth,
    /// Compressed depth images (`Type: DepthCompressed;`).
    DepthCompressed,
    /// Point clouds (`Type: PointCloud:ply;`, iolite's own): one binary PLY file per
    /// message next to `data.log`, openable in MeshLab, CloudCompare or Open3D.
    Cloud,
}

impl PartKind {
    /// The text of the `Type:` line for this kind, without the trailing `;`
    /// (`Bottle`, `Image`, `Image:png`, `Image:jpg`, `Depth`, `DepthCompressed`,
    /// `PointCloud:ply`).
    pub fn as_type_str(self) -> &'static str {
        match self {
            PartKind::Bottle => "Bottle",
            PartKind::Image {
                format: ImageFileFormat::Ppm,
            } => "Image",
            PartKind::Image {
                format: ImageFileFormat::Png,
            } => "Image:png",
            PartKind::Image {
                format: ImageFileFormat::Jpg,
            } => "Image:jpg",
            PartKind::Depth => "Depth",
            PartKind::DepthCompressed => "DepthCompressed",
            PartKind::Cloud => "PointCloud:ply",
        }
    }

    /// Parses the value of a `Type:` line (`Image:png`, `Bottle`, ...; case-insensitive,
    /// without the `;`). Returns `None` for an unknown type.
    pub fn from_type_str(text: &str) -> Option<Self> {
        let text = text.trim();
        let is = |name: &str| text.eq_ignore_ascii_case(name);
        if is("Bottle") {
            Some(PartKind::Bottle)
        } else if is("Image") || is("Image:ppm") {
            Some(PartKind::Image {
                format: ImageFileFormat::Ppm,
            })
        } else if is("Image:png") {
            Some(PartKind::Image {
                format: ImageFileFormat::Png,
            })
        } else if is("Image:jpg") || is("Image:jpeg") {
            Some(PartKind::Image {
                format: ImageFileFormat::Jpg,
            })
        } else if is("Depth") {
            Some(PartKind::Depth)
        } else if is("DepthCompressed") {
            Some(PartKind::DepthCompressed)
        } else if is("PointCloud:ply") {
            Some(PartKind::Cloud)
        } else {
            None
        }
    }

    /// Whether each message of this kind is a file next to `data.log`
    /// (every kind except [`PartKind::Bottle`]).
    pub fn has_files(self) -> bool {
        !matches!(self, PartKind::Bottle)
    }
}

impl fmt::Display for PartKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_type_str())
    }
}

/// Which time stamps each `data.log` line carries, from the `Stamp:` line of `info.log`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum StampKind {
    /// The sender's stamp (from the envelope of the message): one time column.
    Tx,
    /// The time the recorder received the message: one time column.
    Rx,
    /// Both, sender's stamp first: two time columns.
    TxRx,
}

impl StampKind {
    /// The text of the `Stamp:` line (`tx`, `rx` or `tx+rx`), without the trailing `;`.
    pub fn as_str(self) -> &'static str {
        match self {
            StampKind::Tx => "tx",
            StampKind::Rx => "rx",
            StampKind::TxRx => "tx+rx",
        }
    }

    /// Parses the value of a `Stamp:` line (case-insensitive, without the `;`).
    pub fn from_stamp_str(text: &str) -> Option<Self> {
        let text = text.trim();
        if text.eq_ignore_ascii_case("tx") {
            Some(StampKind::Tx)
        } else if text.eq_ignore_ascii_case("rx") {
            Some(StampKind::Rx)
        } else if text.eq_ignore_ascii_case("tx+rx") || text.eq_ignore_ascii_case("rx+tx") {
            Some(StampKind::TxRx)
        } else {
            None
        }
    }

    /// How many time columns a `data.log` line has (1 or 2).
    pub fn columns(self) -> usize {
        match self {
            StampKind::Tx | StampKind::Rx => 1,
            StampKind::TxRx => 2,
        }
    }
}

impl fmt::Display for StampKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The contents of a part's `info.log`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Info {
    /// What the messages are.
    pub kind: PartKind,
    /// Which stamps each `data.log` line carries.
    pub stamp: StampKind,
    /// The source ports named by the `[connected]` / `[disconnected]` lines, each once, in
    /// order of first appearance. The first one is the port to republish on.
    pub ports: Vec<String>,
}

/// Reads a file line by line, counting lines, without the line endings.
pub(crate) struct Lines<'p, R> {
    reader: R,
    buf: Vec<u8>,
    number: usize,
    path: &'p Path,
}

impl<'p, R: BufRead> Lines<'p, R> {
    pub(crate) fn new(reader: R, path: &'p Path) -> Self {
        Lines {
            reader,
            buf: Vec::new(),
            number: 0,
            path,
        }
    }

    /// The next line and its number, `Ok(None)` at the end of the file.
    pub(crate) fn next_line(&mut self) -> Result<Option<(usize, String)>, ParseError> {
        self.buf.clear();
        let n = self
            .reader
            .read_until(b'\n', &mut self.buf)
            .map_err(|source| ParseError::Io {
                path: self.path.to_path_buf(),
                source,
            })?;
        if n == 0 {
            return Ok(None);
        }
        self.number += 1;
        if self.buf.last() == Some(&b'\n') {
            self.buf.pop();
        }
        if self.buf.last() == Some(&b'\r') {
            self.buf.pop();
        }
        let text = match std::str::from_utf8(&self.buf) {
            Ok(text) => text.to_owned(),
            Err(_) => {
                log::warn!(
                    "{}:{}: the line is not valid UTF-8; invalid bytes were replaced",
                    self.path.display(),
                    self.number
                );
                String::from_utf8_lossy(&self.buf).into_owned()
            }
        };
        Ok(Some((self.number, text)))
    }

    /// The next line that is not blank, and its number.
    pub(crate) fn next_non_blank(&mut self) -> Result<Option<(usize, String)>, ParseError> {
        while let Some((n, line)) = self.next_line()? {
            if !line.trim().is_empty() {
                return Ok(Some((n, line)));
            }
        }
        Ok(None)
    }
}

/// Strips `key` (case-insensitive) from the start of `line` once leading whitespace is gone.
fn strip_key<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    let line = line.trim_start();
    let head = line.get(..key.len())?;
    head.eq_ignore_ascii_case(key).then(|| &line[key.len()..])
}

/// The value of a `Key: value; rest` line: the text before the first `;`, and of that the
/// first whitespace-separated word (so `Image Video:mkv(huffyuv)` without a `;` still reads).
fn header_value(rest: &str) -> &str {
    let value = rest.split(';').next().unwrap_or("").trim();
    value.split_whitespace().next().unwrap_or("")
}

/// Parses a `[<time>] <port> [connected]` / `[disconnected]` line: returns the port and
/// whether it connected, or `None` if the line is not such a line.
fn parse_port_line(line: &str) -> Option<(&str, bool)> {
    let line = line.trim();
    let (before, connected) = if let Some(before) = line.strip_suffix("[connected]") {
        (before, true)
    } else if let Some(before) = line.strip_suffix("[disconnected]") {
        (before, false)
    } else {
        return None;
    };
    // Drop the bracketed time (which may hold spaces); the port is the last word left.
    let before = before.trim_start();
    let before = match before.strip_prefix('[') {
        Some(inner) => &inner[inner.find(']')? + 1..],
        None => before,
    };
    let port = before.split_whitespace().next_back()?;
    if port.contains(['[', ']']) {
        return None;
    }
    Some((port, connected))
}

/// Formats a `[<time>] <port> [connected]` (or `[disconnected]`) line, without line ending.
pub(crate) fn port_line(time: f64, port: &str, connected: bool) -> String {
    let state = if connected {
        "connected"
    } else {
        "disconnected"
    };
    format!("[{time:.6}] {port} [{state}]")
}

impl Info {
    /// Parses `info.log` text. `path` only names the file in errors.
    ///
    /// Blank lines are skipped, whitespace around words is ignored, anything after the first
    /// `;` of the `Type:` line (such as ` Video:mkv(huffyuv);`) is ignored. A missing `Stamp:`
    /// line (the port lines follow `Type:` directly) is read as `Stamp: tx;`.
    pub fn parse(reader: impl BufRead, path: &Path) -> Result<Info, ParseError> {
        let mut lines = Lines::new(reader, path);
        let Some((n, line)) = lines.next_non_blank()? else {
            return Err(ParseError::syntax(
                path,
                1,
                "expected a `Type:` line, found the end of the file",
            ));
        };
        let Some(rest) = strip_key(&line, "Type:") else {
            return Err(ParseError::syntax(
                path,
                n,
                format!("expected a `Type:` line, found `{}`", line.trim()),
            ));
        };
        let value = header_value(rest);
        let kind = PartKind::from_type_str(value).ok_or_else(|| {
            ParseError::syntax(
                path,
                n,
                format!(
                    "unknown type `{value}` (expected Bottle, Image, Image:jpg, Image:png, \
                     Depth or DepthCompressed)"
                ),
            )
        })?;

        let mut stamp = None;
        let mut ports: Vec<String> = Vec::new();
        while let Some((n, line)) = lines.next_non_blank()? {
            if stamp.is_none() {
                if let Some(rest) = strip_key(&line, "Stamp:") {
                    let value = header_value(rest);
                    stamp = Some(StampKind::from_stamp_str(value).ok_or_else(|| {
                        ParseError::syntax(
                            path,
                            n,
                            format!("unknown stamp `{value}` (expected tx, rx or tx+rx)"),
                        )
                    })?);
                    continue;
                }
                log::warn!(
                    "{}:{n}: no `Stamp:` line; assuming `Stamp: tx;`",
                    path.display()
                );
                stamp = Some(StampKind::Tx);
            }
            let (port, _) = parse_port_line(&line).ok_or_else(|| {
                ParseError::syntax(
                    path,
                    n,
                    format!(
                        "expected `[<time>] <port> [connected]` or `[disconnected]`, found `{}`",
                        line.trim()
                    ),
                )
            })?;
            if !ports.iter().any(|p| p == port) {
                ports.push(port.to_owned());
            }
        }
        Ok(Info {
            kind,
            stamp: stamp.unwrap_or(StampKind::Tx),
            ports,
        })
    }

    /// Writes this as `info.log` text: the `Type:` and `Stamp:` lines, then one
    /// `[<connected_at>] <port> [connected]` line per port, `connected_at` being in seconds
    /// since the Unix epoch, printed with 6 decimals.
    pub fn write(&self, mut writer: impl Write, connected_at: f64) -> io::Result<()> {
        let mut text = format!(
            "Type: {};\nStamp: {};\n",
            self.kind.as_type_str(),
            self.stamp.as_str()
        );
        for port in &self.ports {
            text.push_str(&port_line(connected_at, port, true));
            text.push('\n');
        }
        writer.write_all(text.as_bytes())?;
        writer.flush()
    }

    /// The port to republish on: the first port listed, if any.
    pub fn port(&self) -> Option<&str> {
        self.ports.first().map(String::as_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Result<Info, ParseError> {
        Info::parse(text.as_bytes(), Path::new("rec/left/info.log"))
    }

    #[test]
    fn parses_bottle_info() {
        let info = parse(
            "Type: Bottle;\nStamp: tx;\n[1700000000.123456] /icub/head/state:o [connected]\n",
        )
        .unwrap();
        assert_eq!(info.kind, PartKind::Bottle);
        assert_eq!(info.stamp, StampKind::Tx);
        assert_eq!(info.ports, vec!["/icub/head/state:o"]);
        assert_eq!(info.port(), Some("/icub/head/state:o"));
    }

    #[test]
    fn tolerates_video_suffix_whitespace_and_blank_lines() {
        let text = "  Type:   Image;  Video:mkv(huffyuv);  \r\n\
                    Stamp:  tx+rx ;   \r\n\
                    \n\
                    [1700000000.5]   /icub/cam/left   [connected]   \n\
                    [1700000001.5] /icub/cam/left [disconnected]\n\
                    [Mon Nov 13 10:00:00 2023] /other [connected]\n\
                    [1.0]/tight [connected]\n\
                    1700000000.5 /untimed [connected]\n\
                    \n   \n";
        let info = parse(text).unwrap();
        assert_eq!(
            info.kind,
            PartKind::Image {
                format: ImageFileFormat::Ppm
            }
        );
        assert_eq!(info.stamp, StampKind::TxRx);
        assert_eq!(
            info.ports,
            vec!["/icub/cam/left", "/other", "/tight", "/untimed"]
        );
    }

    #[test]
    fn parses_every_type() {
        for (text, kind) in [
            ("Bottle", PartKind::Bottle),
            (
                "Image",
                PartKind::Image {
                    format: ImageFileFormat::Ppm,
                },
            ),
            (
                "Image:jpg",
                PartKind::Image {
                    format: ImageFileFormat::Jpg,
                },
            ),
            (
                "Image:png",
                PartKind::Image {
                    format: ImageFileFormat::Png,
                },
            ),
            ("Depth", PartKind::Depth),
            ("DepthCompressed", PartKind::DepthCompressed),
        ] {
            let info = parse(&format!("Type: {text};\nStamp: rx;\n")).unwrap();
            assert_eq!(info.kind, kind);
            assert_eq!(info.stamp, StampKind::Rx);
            assert!(info.ports.is_empty());
            assert_eq!(kind.as_type_str(), text);
        }
    }

    #[test]
    fn missing_stamp_line_means_tx() {
        let info = parse("Type: Bottle;\n[1.0] /a [connected]\n").unwrap();
        assert_eq!(info.stamp, StampKind::Tx);
        assert_eq!(info.ports, vec!["/a"]);
    }

    #[test]
    fn unknown_type_names_file_and_line() {
        let err = parse("\nType: Sound;\nStamp: tx;\n").unwrap_err();
        assert_eq!(
            err.to_string(),
            "rec/left/info.log:2: unknown type `Sound` (expected Bottle, Image, Image:jpg, \
             Image:png, Depth or DepthCompressed)"
        );
    }

    #[test]
    fn other_errors_name_file_and_line() {
        let err = parse("").unwrap_err();
        assert!(
            err.to_string()
                .starts_with("rec/left/info.log:1: expected a `Type:` line")
        );
        let err = parse("Stamp: tx;\n").unwrap_err();
        assert!(
            err.to_string()
                .starts_with("rec/left/info.log:1: expected a `Type:` line")
        );
        let err = parse("Type: Bottle;\nStamp: both;\n").unwrap_err();
        assert!(
            err.to_string()
                .starts_with("rec/left/info.log:2: unknown stamp `both`")
        );
        let err = parse("Type: Bottle;\nStamp: tx;\n[1.0] /a [connected]\nhello\n").unwrap_err();
        for bad in ["[1.0 /a [connected]", "[1.0] [connected]", "[connected]"] {
            let text = format!("Type: Bottle;\nStamp: tx;\n{bad}\n");
            assert!(parse(&text).is_err(), "{bad}");
        }
        assert!(
            err.to_string()
                .starts_with("rec/left/info.log:4: expected `[<time>] <port> [connected]`"),
            "{err}"
        );
    }

    #[test]
    fn write_then_parse() {
        let info = Info {
            kind: PartKind::Image {
                format: ImageFileFormat::Png,
            },
            stamp: StampKind::TxRx,
            ports: vec!["/a".into(), "/b".into()],
        };
        let mut out = Vec::new();
        info.write(&mut out, 12.25).unwrap();
        let text = String::from_utf8(out).unwrap();
        assert_eq!(
            text,
            "Type: Image:png;\nStamp: tx+rx;\n[12.250000] /a [connected]\n[12.250000] /b [connected]\n"
        );
        assert_eq!(parse(&text).unwrap(), info);
    }
}

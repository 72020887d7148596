//! `data.log`: one line per recorded message.

use std::fmt::Write as _;
use std::io::BufRead;
use std::path::Path;

use crate::info::{Info, Lines, ParseError, PartKind, StampKind};

/// What a message carried.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Payload {
    /// A Bottle in YARP text form, as written in `data.log` (only the line ending and the
    /// whitespace separating it from the stamps are removed).
    Bottle(String),
    /// A frame stored in a file next to `data.log`.
    Image {
        /// The file name, relative to the part's folder (e.g. `00000042.ppm`).
        file: String,
        /// The YARP pixel code written after the name (`rgb`, `mono`, ...), if any.
        pixel_code: Option<String>,
    },
}

/// One line of `data.log`: one recorded message.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// The sequence number of the message.
    pub seq: i64,
    /// The first time column, in seconds: the sender's stamp for `Stamp: tx;` and
    /// `Stamp: tx+rx;`, the time of reception for `Stamp: rx;`.
    pub stamp: f64,
    /// The second time column (the time of reception) for `Stamp: tx+rx;`.
    pub extra_stamp: Option<f64>,
    /// What the message carried.
    pub payload: Payload,
}

/// Splits the first whitespace-separated word off `text`: `(word, rest)`, `rest` starting
/// right after the word.
fn split_word(text: &str) -> Option<(&str, &str)> {
    let text = text.trim_start();
    if text.is_empty() {
        return None;
    }
    let end = text.find(char::is_whitespace).unwrap_or(text.len());
    Some(text.split_at(end))
}

fn parse_stamp<'a>(rest: &'a str, what: &str) -> Result<(f64, &'a str), String> {
    let (word, rest) = split_word(rest).ok_or_else(|| format!("expected {what}"))?;
    match word.parse::<f64>() {
        Ok(value) if value.is_finite() => Ok((value, rest)),
        _ => Err(format!("expected {what}, found `{word}`")),
    }
}

/// Checks that an image file name names a file inside the part's folder.
fn is_plain_file_name(name: &str) -> bool {
    !name.contains(['/', '\\']) && name != "." && name != ".."
}

impl Entry {
    /// Parses one `data.log` line (without its line ending) of a part of the given kind and
    /// stamping. The error is a lower-case message without file or line.
    pub fn parse_line(line: &str, kind: PartKind, stamp: StampKind) -> Result<Entry, String> {
        let (word, rest) = split_word(line).ok_or("expected a sequence number")?;
        let seq = word
            .parse::<i64>()
            .map_err(|_| format!("expected a sequence number, found `{word}`"))?;
        let (first, rest) = parse_stamp(rest, "a time stamp")?;
        let (extra_stamp, rest) = match stamp {
            StampKind::TxRx => {
                let (second, rest) = parse_stamp(rest, "a second (rx) time stamp")?;
                (Some(second), rest)
            }
            StampKind::Tx | StampKind::Rx => (None, rest),
        };
        let rest = rest.trim_start();
        let payload = match kind {
            PartKind::Bottle => Payload::Bottle(rest.to_owned()),
            PartKind::Image { .. }
            | PartKind::Depth
            | PartKind::DepthCompressed
            | PartKind::Cloud => {
                let (file, code) = split_word(rest).ok_or("expected an image file name")?;
                if !is_plain_file_name(file) {
                    return Err(format!("image file name `{file}` is not a plain file name"));
                }
                let code = code.trim();
                let pixel_code = if code.is_empty() {
                    None
                } else {
                    let inner = code
                        .strip_prefix('[')
                        .and_then(|c| c.strip_suffix(']'))
                        .map(str::trim)
                        .filter(|c| !c.is_empty() && !c.contains(char::is_whitespace))
                        .ok_or_else(|| {
                            format!(
                                "expected `[<pixel code>]` after the image file name, \
                                 found `{code}`"
                            )
                        })?;
                    Some(inner.to_owned())
                };
                Payload::Image {
                    file: file.to_owned(),
                    pixel_code,
                }
            }
        };
        Ok(Entry {
            seq,
            stamp: first,
            extra_stamp,
            payload,
        })
    }

    /// Formats this entry as a `data.log` line, without line ending: stamps with exactly
    /// 6 decimals, the second one only if [`Entry::extra_stamp`] is set.
    pub fn to_line(&self) -> String {
        let mut line = format!("{} {:.6}", self.seq, self.stamp);
        if let Some(extra) = self.extra_stamp {
            let _ = write!(line, " {extra:.6}");
        }
        match &self.payload {
            Payload::Bottle(text) => {
                line.push(' ');
                line.push_str(text);
            }
            Payload::Image { file, pixel_code } => {
                line.push(' ');
                line.push_str(file);
                if let Some(code) = pixel_code {
                    let _ = write!(line, " [{code}]");
                }
            }
        }
        line
    }

    /// The Bottle text, for a Bottle entry.
    pub fn bottle(&self) -> Option<&str> {
        match &self.payload {
            Payload::Bottle(text) => Some(text),
            Payload::Image { .. } => None,
        }
    }

    /// The file name, for an image entry.
    pub fn image_file(&self) -> Option<&str> {
        match &self.payload {
            Payload::Image { file, .. } => Some(file),
            Payload::Bottle(_) => None,
        }
    }
}

/// Parses `data.log` text of a part described by `info`. `path` only names the file in
/// errors (`<path>:<line>: <message>`). Blank lines are skipped; entries are returned in the
/// order of the file.
pub fn parse_data(
    reader: impl BufRead,
    path: &Path,
    info: &Info,
) -> Result<Vec<Entry>, ParseError> {
    let mut lines = Lines::new(reader, path);
    let mut entries = Vec::new();
    while let Some((n, line)) = lines.next_non_blank()? {
        let entry = Entry::parse_line(&line, info.kind, info.stamp)
            .map_err(|message| ParseError::syntax(path, n, message))?;
        entries.push(entry);
    }
    Ok(entries)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::info::ImageFileFormat;

    const PPM: PartKind = PartKind::Image {
        format: ImageFileFormat::Ppm,
    };

    fn info(kind: PartKind, stamp: StampKind) -> Info {
        Info {
            kind,
            stamp,
            ports: vec!["/p".into()],
        }
    }

    #[test]
    fn parses_bottle_lines() {
        let text = "0 1700000000.123456 0.1 0.2 (a b) \"hello world\"\n\
                    1 1700000000.133456 0.3 0.4 (c d) \"x\"   \n\
                    2 1700000000.143456\n\
                    \n";
        let entries = parse_data(
            text.as_bytes(),
            Path::new("data.log"),
            &info(PartKind::Bottle, StampKind::Tx),
        )
        .unwrap();
        assert_eq!(entries.len(), 3);
        assert_eq!(entries[0].seq, 0);
        assert_eq!(entries[0].stamp, 1700000000.123456);
        assert_eq!(entries[0].extra_stamp, None);
        assert_eq!(entries[0].bottle(), Some("0.1 0.2 (a b) \"hello world\""));
        assert_eq!(entries[1].bottle(), Some("0.3 0.4 (c d) \"x\"   "));
        assert_eq!(entries[2].bottle(), Some(""));
    }

    #[test]
    fn parses_tx_rx_lines() {
        let text = "7 10.000001 10.250000 1 2 3\r\n8 10.1 10.35 4 5 6\r\n";
        let entries = parse_data(
            text.as_bytes(),
            Path::new("data.log"),
            &info(PartKind::Bottle, StampKind::TxRx),
        )
        .unwrap();
        assert_eq!(entries[0].seq, 7);
        assert_eq!(entries[0].stamp, 10.000001);
        assert_eq!(entries[0].extra_stamp, Some(10.25));
        assert_eq!(entries[0].bottle(), Some("1 2 3"));
        assert_eq!(entries[1].extra_stamp, Some(10.35));
    }

    #[test]
    fn parses_image_lines() {
        let text = "0 5.000000 00000000.ppm [rgb]\n1  5.033333   00000001.ppm   [ rgb ] \n\
                    2 5.066666 00000002.pgm\n";
        let entries = parse_data(
            text.as_bytes(),
            Path::new("data.log"),
            &info(PPM, StampKind::Tx),
        )
        .unwrap();
        assert_eq!(
            entries[0].payload,
            Payload::Image {
                file: "00000000.ppm".into(),
                pixel_code: Some("rgb".into())
            }
        );
        assert_eq!(
            entries[1].payload,
            Payload::Image {
                file: "00000001.ppm".into(),
                pixel_code: Some("rgb".into())
            }
        );
        assert_eq!(
            entries[2].payload,
            Payload::Image {
                file: "00000002.pgm".into(),
                pixel_code: None
            }
        );
    }

    #[test]
    fn errors_name_file_and_line() {
        let path = Path::new("session/left/data.log");
        let bottle = info(PartKind::Bottle, StampKind::Tx);
        let err = |text: &str, info: &Info| {
            parse_data(text.as_bytes(), path, info)
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            err("0 1.0 a\n\nx 2.0 b\n", &bottle),
            "session/left/data.log:3: expected a sequence number, found `x`"
        );
        assert_eq!(
            err("0\n", &bottle),
            "session/left/data.log:1: expected a time stamp"
        );
        assert_eq!(
            err("0 abc 1 2\n", &bottle),
            "session/left/data.log:1: expected a time stamp, found `abc`"
        );
        assert_eq!(
            err("0 nan 1 2\n", &bottle),
            "session/left/data.log:1: expected a time stamp, found `nan`"
        );
        assert_eq!(
            err("0 1.0 (a b)\n", &info(PartKind::Bottle, StampKind::TxRx)),
            "session/left/data.log:1: expected a second (rx) time stamp, found `(a`"
        );
        let image = info(PPM, StampKind::Tx);
        assert_eq!(
            err("0 1.0\n", &image),
            "session/left/data.log:1: expected an image file name"
        );
        assert_eq!(
            err("0 1.0 00000000.ppm rgb\n", &image),
            "session/left/data.log:1: expected `[<pixel code>]` after the image file name, \
             found `rgb`"
        );
        assert_eq!(
            err("0 1.0 ../secret.ppm [rgb]\n", &image),
            "session/left/data.log:1: image file name `../secret.ppm` is not a plain file name"
        );
    }

    #[test]
    fn lines_round_trip() {
        let entry = Entry {
            seq: 3,
            stamp: 1700000000.5,
            extra_stamp: Some(1700000000.75),
            payload: Payload::Bottle("1 2 (3 4)".into()),
        };
        let line = entry.to_line();
        assert_eq!(line, "3 1700000000.500000 1700000000.750000 1 2 (3 4)");
        assert_eq!(
            Entry::parse_line(&line, PartKind::Bottle, StampKind::TxRx).unwrap(),
            entry
        );
        let entry = Entry {
            seq: -1,
            stamp: 0.000001,
            extra_stamp: None,
            payload: Payload::Image {
                file: "00000009.pgm".into(),
                pixel_code: Some("mono".into()),
            },
        };
        let line = entry.to_line();
        assert_eq!(line, "-1 0.000001 00000009.pgm [mono]");
        assert_eq!(Entry::parse_line(&line, PPM, StampKind::Rx).unwrap(), entry);
    }
}

//! Readers for iCub's calibration INI files (YARP ResourceFinder syntax: `[GROUP]` headers,
//! `key value` or `key (v1 v2 ...)` lines, `//` and `#` comments): the camera groups of
//! `icubEyes.ini` and SFM's `[STEREO_DISPARITY]` extrinsics.
//!
//! One group reader ([`IniGroup`]) serves every parser; values are parsed as numbers only
//! when a parser asks for a key, so unrelated keys with words as values (stereoCalib's
//! `projection pinhole`) do not get in the way.

use crate::{CalibError, Intrinsics, StereoExtrinsics, StereoIntrinsics};

/// One `key values...` line of a group.
#[derive(Debug, Clone, PartialEq)]
struct Entry<'a> {
    key: &'a str,
    values: Vec<&'a str>,
    /// 1-based line of the key.
    line: usize,
}

/// The lines of one `[NAME]` group (all its occurrences, in file order).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct IniGroup<'a> {
    name: String,
    entries: Vec<Entry<'a>>,
}

impl<'a> IniGroup<'a> {
    /// The group `[name]` of `text`, `None` when the text has no such header. A list value
    /// `(a b c)` is unwrapped into its words.
    ///
    /// # Errors
    /// [`CalibError::Syntax`] for a list that opens without closing (or the reverse).
    pub(crate) fn find(text: &'a str, name: &str) -> Result<Option<Self>, CalibError> {
        let mut inside = false;
        let mut found = false;
        let mut entries = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let line = strip_comment(raw).trim();
            if line.is_empty() {
                continue;
            }
            if let Some(g) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                inside = g.trim() == name;
                found |= inside;
                continue;
            }
            if !inside {
                continue;
            }
            let (key, rest) = line
                .split_once(char::is_whitespace)
                .map_or((line, ""), |(k, r)| (k, r.trim()));
            let values = match (rest.strip_prefix('('), rest.strip_suffix(')')) {
                (Some(_), Some(_)) => rest[1..rest.len() - 1].split_whitespace().collect(),
                (None, None) => rest.split_whitespace().collect(),
                _ => {
                    return Err(CalibError::Syntax {
                        line: i + 1,
                        message: format!("[{name}] {key}: unbalanced parentheses"),
                    });
                }
            };
            entries.push(Entry {
                key,
                values,
                line: i + 1,
            });
        }
        Ok(found.then(|| Self {
            name: name.to_owned(),
            entries,
        }))
    }

    /// Like [`IniGroup::find`], with a missing group reported as [`CalibError::Missing`].
    pub(crate) fn require(text: &'a str, name: &str) -> Result<Self, CalibError> {
        Self::find(text, name)?.ok_or_else(|| CalibError::Missing(format!("group [{name}]")))
    }

    /// The last line with `key` (a later line overrides an earlier one).
    fn entry(&self, key: &str) -> Option<&Entry<'a>> {
        self.entries.iter().rev().find(|e| e.key == key)
    }

    /// The first word of `key`'s value, if the key is there.
    pub(crate) fn word(&self, key: &str) -> Option<&'a str> {
        self.entry(key).and_then(|e| e.values.first().copied())
    }

    /// The single number of `key`, `None` when the key is absent.
    ///
    /// # Errors
    /// [`CalibError::Syntax`] (with the key's line) for no value, several values or a word.
    pub(crate) fn number(&self, key: &str) -> Result<Option<f64>, CalibError> {
        Ok(self.numbers(key, 1)?.map(|v| v[0]))
    }

    /// The `n` numbers of `key` (written `key a b c` or `key (a b c)`), `None` when absent.
    ///
    /// # Errors
    /// [`CalibError::Syntax`] (with the key's line) for a count other than `n` or a word.
    pub(crate) fn numbers(&self, key: &str, n: usize) -> Result<Option<Vec<f64>>, CalibError> {
        let Some(e) = self.entry(key) else {
            return Ok(None);
        };
        let name = &self.name;
        if e.values.len() != n {
            let what = if n == 1 { "number" } else { "numbers" };
            return Err(CalibError::Syntax {
                line: e.line,
                message: format!(
                    "[{name}] {key}: expected {n} {what}, found {}",
                    e.values.len()
                ),
            });
        }
        e.values
            .iter()
            .map(|w| {
                w.parse::<f64>().map_err(|_| CalibError::Syntax {
                    line: e.line,
                    message: format!("[{name}] {key}: {w:?} is not a number"),
                })
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Some)
    }

    /// The single number of a key that must be there.
    ///
    /// # Errors
    /// [`CalibError::Missing`] naming group and key, or the errors of [`IniGroup::number`].
    pub(crate) fn required(&self, key: &str) -> Result<f64, CalibError> {
        self.number(key)?
            .ok_or_else(|| CalibError::Missing(format!("[{}] {key}", self.name)))
    }
}

/// The text before the first `//` or `#`.
fn strip_comment(line: &str) -> &str {
    let end = [line.find("//"), line.find('#')]
        .into_iter()
        .flatten()
        .min()
        .unwrap_or(line.len());
    &line[..end]
}

/// Reads the `[CAMERA_CALIBRATION_LEFT]` and `[CAMERA_CALIBRATION_RIGHT]` groups of an
/// `icubEyes.ini` (keys `w h fx fy cx cy k1 k2 p1 p2`; distortion keys may be absent). Other
/// groups (`STEREO_DISPARITY`, `ALIGN_KIN_*`, ...) and other keys (`drawCenterCross`) are
/// ignored here; `//` and `#` start comments. A `projection` key, as stereoCalib writes it,
/// must say `pinhole`: the distortion model here is OpenCV's radial-tangential one.
///
/// # Errors
/// [`CalibError::Missing`] for a missing group or key, [`CalibError::Syntax`] for a value that
/// is not one number (with its line), [`CalibError::Invalid`] for impossible numbers or another
/// projection.
pub fn parse_icub_eyes_ini(text: &str) -> Result<StereoIntrinsics, CalibError> {
    let left = camera(text, "CAMERA_CALIBRATION_LEFT")?;
    let right = camera(text, "CAMERA_CALIBRATION_RIGHT")?;
    Ok(StereoIntrinsics { left, right })
}

/// Reads SFM's stereo extrinsics, the `[STEREO_DISPARITY]` group of `SFM.ini` (or of an
/// `icubEyes.ini` written by stereoCalib):
///
/// - `HN (16 numbers)`: the 4x4 right←left rigid transform, row-major (a point `x` in the
///   left camera frame is `HN · x` in the right camera frame);
/// - `eyes (tilt version vergence)`: the eye encoders at calibration time, degrees. stereoCalib
///   does not write this key, and SFM then reads zeros; so does this reader.
///
/// Other keys (`QL`, `QR`, `R`, `T`) are ignored. The list parentheses may be left out.
///
/// # Errors
/// [`CalibError::Missing`] for a missing group or `HN`, [`CalibError::Syntax`] (with the line)
/// for a wrong count or a word among the numbers, [`CalibError::Invalid`] for an `HN` that is
/// not a rigid transform (see [`StereoExtrinsics::validate`]).
///
/// # Example
/// ```
/// # fn main() -> Result<(), iolite_calib::CalibError> {
/// let ini = "[STEREO_DISPARITY]\n\
///            eyes (0.0 0.0 5.0)\n\
///            HN (1 0 0 -0.068  0 1 0 0  0 0 1 0  0 0 0 1)\n";
/// let ext = iolite_calib::parse_stereo_disparity_ini(ini)?;
/// assert_eq!(ext.hn[(0, 3)], -0.068);
/// assert_eq!(ext.eyes_deg, [0.0, 0.0, 5.0]);
/// # Ok(()) }
/// ```
pub fn parse_stereo_disparity_ini(text: &str) -> Result<StereoExtrinsics, CalibError> {
    stereo_disparity(IniGroup::require(text, STEREO_DISPARITY)?)
}

/// `text` with its `[STEREO_DISPARITY]` group's `HN` and `eyes` set to `extrinsics` (the
/// group is added at the end when missing); every other line is kept as it was.
pub fn with_stereo_disparity(text: &str, extrinsics: &StereoExtrinsics) -> String {
    let hn: Vec<String> = (0..4)
        .flat_map(|r| (0..4).map(move |c| (r, c)))
        .map(|(r, c)| format!("{:.9}", extrinsics.hn[(r, c)]))
        .collect();
    let [t, v, g] = extrinsics.eyes_deg;
    let group = [
        format!("HN ({})", hn.join(" ")),
        format!("eyes ({t} {v} {g})"),
    ];
    let header = format!("[{STEREO_DISPARITY}]");
    let mut out = Vec::new();
    let mut inside = false;
    let mut written = false;
    for line in text.lines() {
        let trimmed = strip_comment(line).trim();
        if trimmed.starts_with('[') {
            inside = trimmed == header;
            out.push(line.to_owned());
            if inside {
                out.extend(group.iter().cloned());
                written = true;
            }
            continue;
        }
        let key = trimmed.split_whitespace().next().unwrap_or("");
        if inside && (key == "HN" || key == "eyes") {
            continue;
        }
        out.push(line.to_owned());
    }
    if !written {
        if out.last().is_some_and(|l| !l.trim().is_empty()) {
            out.push(String::new());
        }
        out.push(header);
        out.extend(group);
    }
    out.join("\n") + "\n"
}

/// Saves `extrinsics` into the file at `path` as [`with_stereo_disparity`] writes them. An
/// existing file is first copied to `<path>.bak` (`.bak.2`, `.bak.3`, ... when that exists:
/// no backup is overwritten); the new text is written beside and renamed over the file, so
/// the file is never half written. Returns the backup, if there was a file.
///
/// # Errors
/// The file system's.
pub fn save_stereo_disparity(
    path: &std::path::Path,
    extrinsics: &StereoExtrinsics,
) -> std::io::Result<Option<std::path::PathBuf>> {
    let old = match std::fs::read_to_string(path) {
        Ok(text) => Some(text),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => return Err(e),
    };
    let backup = match &old {
        None => None,
        Some(_) => {
            let name = path.file_name().unwrap_or_default().to_string_lossy();
            let free = (1..)
                .map(|n| match n {
                    1 => path.with_file_name(format!("{name}.bak")),
                    n => path.with_file_name(format!("{name}.bak.{n}")),
                })
                .find(|p| !p.exists())
                .expect("some backup name is free");
            std::fs::copy(path, &free)?;
            Some(free)
        }
    };
    let text = with_stereo_disparity(old.as_deref().unwrap_or(""), extrinsics);
    let partial = path.with_extension("saving");
    std::fs::write(&partial, text)?;
    std::fs::rename(&partial, path)?;
    Ok(backup)
}

/// The group name SFM keeps its extrinsics under.
pub(crate) const STEREO_DISPARITY: &str = "STEREO_DISPARITY";

/// The extrinsics of a `[STEREO_DISPARITY]` group already found.
pub(crate) fn stereo_disparity(g: IniGroup<'_>) -> Result<StereoExtrinsics, CalibError> {
    let hn = g
        .numbers("HN", 16)?
        .ok_or_else(|| CalibError::Missing(format!("[{STEREO_DISPARITY}] HN")))?;
    let eyes = g.numbers("eyes", 3)?.unwrap_or_else(|| vec![0.0; 3]);
    let ext = StereoExtrinsics {
        hn: nalgebra::Matrix4::from_row_slice(&hn),
        eyes_deg: [eyes[0], eyes[1], eyes[2]],
    };
    ext.validate()?;
    Ok(ext)
}

fn camera(text: &str, name: &str) -> Result<Intrinsics, CalibError> {
    let g = IniGroup::require(text, name)?;
    if let Some(p) = g.word("projection")
        && p != "pinhole"
    {
        return Err(CalibError::Invalid(format!(
            "[{name}] projection {p}: only pinhole (radial-tangential) cameras are supported"
        )));
    }
    let size = |key: &str| -> Result<u32, CalibError> {
        let v = g.required(key)?;
        if v >= 1.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX) {
            Ok(v as u32)
        } else {
            Err(CalibError::Invalid(format!(
                "[{name}] {key} {v} is not an image size"
            )))
        }
    };
    let optional = |key: &str| g.number(key).map(|v| v.unwrap_or(0.0));
    let intr = Intrinsics {
        w: size("w")?,
        h: size("h")?,
        fx: g.required("fx")?,
        fy: g.required("fy")?,
        cx: g.required("cx")?,
        cy: g.required("cy")?,
        k1: optional("k1")?,
        k2: optional("k2")?,
        p1: optional("p1")?,
        p2: optional("p2")?,
    };
    intr.validate()?;
    Ok(intr)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    const INI: &str = "\
[CAMERA_CALIBRATION_RIGHT]
w 320
h 240
fx 225.904 // focal
fy 227.041
cx 157.858
cy 113.51
k1 -0.377318
k2 0.155149
p1 -0.000726514
p2 0.000317338

[CAMERA_CALIBRATION_LEFT]
w 320
h 240
fx 219.057
fy 219.028
cx 174.742
cy 102.874

[STEREO_DISPARITY]
HN (0.99 0.0 0.0 -0.068 0.0 1.0 0.0 0.0 0.0 0.0 1.0 0.0 0.0 0.0 0.0 1.0)
";

    /// SFM.ini as SFM's `save` writes it: a 68 mm baseline along x and a rotation of
    /// `Rx(1 deg) Ry(-10 deg)` (cos/sin written to 6 digits, as `operator<<`).
    pub(crate) const SFM_INI: &str = "
[STEREO_DISPARITY]
# written by SFM save
eyes (0.0 0.0 5.0)
HN (0.984808 0.0 -0.173648 -0.068 -0.003031 0.999848 -0.017187 0.0005 0.173622 0.017452 0.984658 0.002 0.0 0.0 0.0 1.0)
QL (1 0 0 -160  0 1 0 -120  0 0 0 219  0 0 14.7 0) // ignored
QR (1 0 0 -160 0 1 0 -120 0 0 0 219 0 0 14.7 0)
";

    #[test]
    fn saving_extrinsics_keeps_the_rest_of_the_file_and_every_backup() {
        let ext = StereoExtrinsics {
            hn: nalgebra::Matrix4::new(
                1.0, 0.0, 0.0, -0.068, 0.0, 1.0, 0.0, 0.001, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
            ),
            eyes_deg: [0.0, 1.0, 5.0],
        };
        let text = "[CAMERA_CALIBRATION_LEFT]\nfx 219\n\n[STEREO_DISPARITY]\nQL (0 0)\nHN (1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1)\n\n[OTHER]\nx 1\n";
        let out = with_stereo_disparity(text, &ext);
        assert!(out.contains("fx 219") && out.contains("QL (0 0)") && out.contains("[OTHER]"));
        assert_eq!(parse_stereo_disparity_ini(&out).unwrap(), ext);
        assert_eq!(out.matches("HN (").count(), 1);
        // A file without the group gets it appended.
        let appended = with_stereo_disparity("[CAMERA_CALIBRATION_LEFT]\nfx 219\n", &ext);
        assert_eq!(parse_stereo_disparity_ini(&appended).unwrap(), ext);

        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("SFM.ini");
        assert_eq!(save_stereo_disparity(&path, &ext).unwrap(), None);
        std::fs::write(&path, text).unwrap();
        let first = save_stereo_disparity(&path, &ext).unwrap().unwrap();
        assert_eq!(std::fs::read_to_string(&first).unwrap(), text);
        let second = save_stereo_disparity(&path, &ext).unwrap().unwrap();
        assert_ne!(first, second);
        assert_eq!(
            std::fs::read_to_string(&first).unwrap(),
            text,
            "no backup is overwritten"
        );
    }

    #[test]
    fn reads_both_eyes_and_defaults_missing_distortion() {
        let eyes = parse_icub_eyes_ini(INI).unwrap();
        assert_eq!(
            eyes.right,
            crate::StereoIntrinsics::icub(crate::Resolution::Qvga).right
        );
        assert_eq!(eyes.left.fx, 219.057);
        assert_eq!(eyes.left.k1, 0.0);
    }

    #[test]
    fn reports_what_is_wrong() {
        let no_left = INI.replace("[CAMERA_CALIBRATION_LEFT]", "[OTHER]");
        assert_eq!(
            parse_icub_eyes_ini(&no_left),
            Err(CalibError::Missing(
                "group [CAMERA_CALIBRATION_LEFT]".into()
            ))
        );
        let bad = INI.replace("fy 219.028", "fy abc");
        assert!(matches!(
            parse_icub_eyes_ini(&bad),
            Err(CalibError::Syntax { line: 17, .. })
        ));
        let zero = INI.replace("fx 219.057", "fx 0");
        assert!(matches!(
            parse_icub_eyes_ini(&zero),
            Err(CalibError::Invalid(_))
        ));
        let no_fx = INI.replace("fx 219.057\n", "");
        assert!(
            matches!(parse_icub_eyes_ini(&no_fx), Err(CalibError::Missing(m)) if m.contains("fx"))
        );
        let two = INI.replace("fx 219.057", "fx 219.057 3");
        assert!(matches!(
            parse_icub_eyes_ini(&two),
            Err(CalibError::Syntax { line: 16, .. })
        ));
        let fisheye = INI.replace(
            "w 320\nh 240\nfx 219",
            "projection fisheye\nw 320\nh 240\nfx 219",
        );
        assert!(matches!(
            parse_icub_eyes_ini(&fisheye),
            Err(CalibError::Invalid(m)) if m.contains("fisheye")
        ));
    }

    #[test]
    fn reads_a_stereo_calib_file_with_words_and_lists() {
        // stereoCalib's layout: top-level keys, words as values, and an HN without eyes.
        let text = "\
# Generated by stereoCalib.
calibrationMode StereoFull

[CAMERA_CALIBRATION_LEFT]
projection pinhole
drawCenterCross 0

w 320
h 240
fx 219.057
fy 219.028
cx 174.742
cy 102.874
k1 -0.374173
k2 0.205428
p1 0.00282356
p2 0.00270998

[CAMERA_CALIBRATION_RIGHT]
projection pinhole
w 320
h 240
fx 225.904
fy 227.041
cx 157.858
cy 113.51
[STEREO_DISPARITY]
HN (1 0 0 -0.068 0 1 0 0 0 0 1 0 0 0 0 1)
R (1 0 0 0 1 0 0 0 1)
T (-0.068 0 0)
[CALIBRATION_QUALITY]
stereoRms 0.2
";
        let eyes = parse_icub_eyes_ini(text).unwrap();
        assert_eq!(
            eyes.left,
            crate::StereoIntrinsics::icub(crate::Resolution::Qvga).left
        );
        let ext = parse_stereo_disparity_ini(text).unwrap();
        assert_eq!(ext.eyes_deg, [0.0; 3]);
        assert_eq!(ext.hn[(0, 3)], -0.068);
    }

    #[test]
    fn reads_sfm_extrinsics() {
        let ext = parse_stereo_disparity_ini(SFM_INI).unwrap();
        assert_eq!(ext.eyes_deg, [0.0, 0.0, 5.0]);
        assert_eq!(ext.hn[(0, 3)], -0.068);
        assert_eq!(ext.hn[(1, 3)], 0.0005);
        assert_eq!(ext.hn[(2, 0)], 0.173622);
        assert_eq!(ext.hn[(0, 2)], -0.173648);
        let iso = ext.right_from_left_at(ext.eyes_deg).unwrap();
        assert!((iso.translation.vector.norm() - 0.06803).abs() < 1e-4);
        let angle = iso.rotation.angle().to_degrees();
        assert!((angle - 10.05).abs() < 0.01, "{angle}");
        // Without parentheses, on one line or another, as YARP also reads it.
        let bare = SFM_INI
            .replace("HN (", "HN ")
            .replace(" 1.0)", " 1.0")
            .replace("eyes (0.0 0.0 5.0)", "eyes 0.0 0.0 5.0");
        assert_eq!(parse_stereo_disparity_ini(&bare), Ok(ext));
    }

    #[test]
    fn reports_broken_extrinsics() {
        let missing_group = SFM_INI.replace("[STEREO_DISPARITY]", "[SFM]");
        assert_eq!(
            parse_stereo_disparity_ini(&missing_group),
            Err(CalibError::Missing("group [STEREO_DISPARITY]".into()))
        );
        let missing_key = SFM_INI.replace("HN (", "XN (");
        assert_eq!(
            parse_stereo_disparity_ini(&missing_key),
            Err(CalibError::Missing("[STEREO_DISPARITY] HN".into()))
        );
        let fifteen = SFM_INI.replace(" 0.0 1.0)", " 1.0)");
        assert!(matches!(
            parse_stereo_disparity_ini(&fifteen),
            Err(CalibError::Syntax { line: 5, message }) if message.contains("expected 16 numbers, found 15")
        ));
        let word = SFM_INI.replace("-0.068", "-O.068");
        assert!(matches!(
            parse_stereo_disparity_ini(&word),
            Err(CalibError::Syntax { line: 5, message }) if message.contains("\"-O.068\"")
        ));
        let eyes = SFM_INI.replace("eyes (0.0 0.0 5.0)", "eyes (0.0 5.0)");
        assert!(matches!(
            parse_stereo_disparity_ini(&eyes),
            Err(CalibError::Syntax { line: 4, .. })
        ));
        let unclosed = SFM_INI.replace(" 1.0)", " 1.0");
        assert!(matches!(
            parse_stereo_disparity_ini(&unclosed),
            Err(CalibError::Syntax { line: 5, message }) if message.contains("parenthes")
        ));
        // Scaled rotation, a reflection, a projective last row, NaN.
        for (from, to) in [
            ("HN (0.984808", "HN (1.1"),
            ("HN (0.984808 0.0 -0.173648", "HN (-0.984808 -0.0 0.173648"),
            ("0.0 0.0 0.0 1.0)", "0.0 0.0 0.1 1.0)"),
            ("0.0 0.0 0.0 1.0)", "0.0 0.0 0.0 NaN)"),
        ] {
            let broken = SFM_INI.replace(from, to);
            assert_ne!(broken, SFM_INI);
            assert!(
                matches!(
                    parse_stereo_disparity_ini(&broken),
                    Err(CalibError::Invalid(_))
                ),
                "{to}"
            );
        }
        // The fixture of the eyes test carries a non-rigid HN: the eyes reader ignores it.
        assert!(parse_icub_eyes_ini(INI).is_ok());
        assert!(matches!(
            parse_stereo_disparity_ini(INI),
            Err(CalibError::Invalid(_))
        ));
    }

    #[test]
    fn comments_and_later_lines_win() {
        assert_eq!(strip_comment("a 1 // b # c"), "a 1 ");
        assert_eq!(strip_comment("a 1 # b // c"), "a 1 ");
        let g = IniGroup::require("[G]\nx 1\nx 2 # again\n[H]\nx 3\n[G]\ny (4)", "G").unwrap();
        assert_eq!(g.number("x"), Ok(Some(2.0)));
        assert_eq!(g.number("y"), Ok(Some(4.0)));
        assert_eq!(g.number("z"), Ok(None));
    }
}

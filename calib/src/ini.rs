//! A reader for iCub's `icubEyes.ini` (YARP ResourceFinder syntax: `[GROUP]`, `key value`).

use crate::{CalibError, Intrinsics, StereoIntrinsics};

/// Reads the `[CAMERA_CALIBRATION_LEFT]` and `[CAMERA_CALIBRATION_RIGHT]` groups of an
/// `icubEyes.ini` (keys `w h fx fy cx cy k1 k2 p1 p2`; distortion keys may be absent). Other
/// groups (`STEREO_DISPARITY`, `ALIGN_KIN_*`, ...) are ignored here; `//` and `#` start
/// comments.
///
/// # Errors
/// [`CalibError::Missing`] for a missing group or key, [`CalibError::Syntax`] for a value that
/// is not a number (with its line), [`CalibError::Invalid`] for impossible numbers.
pub fn parse_icub_eyes_ini(text: &str) -> Result<StereoIntrinsics, CalibError> {
    let left = group(text, "CAMERA_CALIBRATION_LEFT")?;
    let right = group(text, "CAMERA_CALIBRATION_RIGHT")?;
    left.validate()?;
    right.validate()?;
    Ok(StereoIntrinsics { left, right })
}

fn group(text: &str, name: &str) -> Result<Intrinsics, CalibError> {
    let mut inside = false;
    let mut found = false;
    let mut values: Vec<(String, f64, usize)> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw
            .split("//")
            .next()
            .unwrap_or("")
            .split('#')
            .next()
            .unwrap_or("")
            .trim();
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
        let mut words = line.split_whitespace();
        let (Some(key), Some(value)) = (words.next(), words.next()) else {
            continue;
        };
        let v: f64 = value.parse().map_err(|_| CalibError::Syntax {
            line: i + 1,
            message: format!("[{name}] {key}: {value:?} is not a number"),
        })?;
        values.push((key.to_owned(), v, i + 1));
    }
    if !found {
        return Err(CalibError::Missing(format!("group [{name}]")));
    }
    let get = |key: &str, required: bool| -> Result<f64, CalibError> {
        match values.iter().rev().find(|(k, _, _)| k == key) {
            Some((_, v, _)) => Ok(*v),
            None if required => Err(CalibError::Missing(format!("[{name}] {key}"))),
            None => Ok(0.0),
        }
    };
    let size = |key: &str| -> Result<u32, CalibError> {
        let v = get(key, true)?;
        if v >= 1.0 && v.fract() == 0.0 && v <= f64::from(u32::MAX) {
            Ok(v as u32)
        } else {
            Err(CalibError::Invalid(format!(
                "[{name}] {key} {v} is not an image size"
            )))
        }
    };
    Ok(Intrinsics {
        w: size("w")?,
        h: size("h")?,
        fx: get("fx", true)?,
        fy: get("fy", true)?,
        cx: get("cx", true)?,
        cy: get("cy", true)?,
        k1: get("k1", false)?,
        k2: get("k2", false)?,
        p1: get("p1", false)?,
        p2: get("p2", false)?,
    })
}

#[cfg(test)]
mod tests {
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
    }
}

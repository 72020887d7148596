//! A stereo calibration file: both eyes' intrinsics and, optionally, SFM's extrinsics.

use serde::{Deserialize, Serialize};

use crate::ini::{IniGroup, STEREO_DISPARITY, stereo_disparity};
use crate::{
    CalibError, Intrinsics, Resolution, StereoExtrinsics, StereoIntrinsics, parse_icub_eyes_ini,
};

/// The calibration of iCub's eyes as one RON file: intrinsics of each camera and the stereo
/// extrinsics when they were calibrated (SFM's `SFM.ini`, or stereoCalib's `[STEREO_DISPARITY]`).
/// Without extrinsics the eye poses of the kinematics are used, as SFM does when `SFM.ini` is
/// missing.
///
/// ```text
/// (
///     left: (w: 320, h: 240, fx: 219.057, fy: 219.028, cx: 174.742, cy: 102.874),
///     right: (w: 320, h: 240, fx: 225.904, fy: 227.041, cx: 157.858, cy: 113.51),
///     extrinsics: Some((
///         hn: [1.0, 0.0, 0.0, -0.068, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
///         eyes_deg: [0.0, 0.0, 5.0],
///     )),
/// )
/// ```
///
/// `extrinsics` may be left out (it is then `None`), so the shipped intrinsics-only files
/// (`calib/icub/*.ron`) are calibration files too.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StereoCalibration {
    /// Left camera.
    pub left: Intrinsics,
    /// Right camera.
    pub right: Intrinsics,
    /// Calibrated right←left extrinsics, if any.
    #[serde(default)]
    pub extrinsics: Option<StereoExtrinsics>,
}

impl StereoCalibration {
    /// icub-main's default intrinsics at `resolution`, without extrinsics.
    pub fn icub(resolution: Resolution) -> Self {
        Self::from(StereoIntrinsics::icub(resolution))
    }

    /// The intrinsics of both eyes.
    pub fn intrinsics(&self) -> StereoIntrinsics {
        StereoIntrinsics {
            left: self.left,
            right: self.right,
        }
    }

    /// Parses a calibration in RON and validates it.
    ///
    /// # Errors
    /// [`CalibError::Syntax`] with line and column, or [`CalibError::Invalid`] for impossible
    /// intrinsics or a non-rigid `hn`.
    ///
    /// # Example
    /// ```
    /// # fn main() -> Result<(), iolite_calib::CalibError> {
    /// use iolite_calib::{Resolution, StereoCalibration};
    /// let calib = StereoCalibration::icub(Resolution::Qvga);
    /// let back = StereoCalibration::from_ron(&calib.to_ron())?;
    /// assert_eq!(back, calib);
    /// assert_eq!(back.extrinsics, None);
    /// # Ok(()) }
    /// ```
    pub fn from_ron(text: &str) -> Result<Self, CalibError> {
        let s: Self = ron::from_str(text).map_err(crate::ron_error)?;
        s.validate()?;
        Ok(s)
    }

    /// The calibration as pretty RON, which [`StereoCalibration::from_ron`] reads back exactly.
    pub fn to_ron(&self) -> String {
        let config = ron::ser::PrettyConfig::new().compact_arrays(true);
        ron::ser::to_string_pretty(self, config)
            .expect("numbers, structs and an option always serialise to RON")
    }

    /// Reads a robot's `icubEyes.ini`: the `[CAMERA_CALIBRATION_LEFT|RIGHT]` groups (see
    /// [`parse_icub_eyes_ini`]) and, when the file has a `[STEREO_DISPARITY]` group (as
    /// stereoCalib writes it), its extrinsics (see [`crate::parse_stereo_disparity_ini`]).
    ///
    /// # Errors
    /// The errors of both readers; a `[STEREO_DISPARITY]` group without `HN` is
    /// [`CalibError::Missing`].
    pub fn from_icub_eyes_ini(text: &str) -> Result<Self, CalibError> {
        let eyes = parse_icub_eyes_ini(text)?;
        let extrinsics = IniGroup::find(text, STEREO_DISPARITY)?
            .map(stereo_disparity)
            .transpose()?;
        Ok(Self {
            left: eyes.left,
            right: eyes.right,
            extrinsics,
        })
    }

    /// Reads a calibration file: iolite's RON (`.ron`), else a robot's `icubEyes.ini`
    /// ([`StereoCalibration::from_icub_eyes_ini`]).
    ///
    /// # Errors
    /// [`CalibError::Io`] when the file cannot be read, else the reader's errors.
    pub fn from_file(path: &std::path::Path) -> Result<Self, CalibError> {
        let text = std::fs::read_to_string(path).map_err(|e| CalibError::Io(e.to_string()))?;
        if path.extension().is_some_and(|e| e == "ron") {
            Self::from_ron(&text)
        } else {
            Self::from_icub_eyes_ini(&text)
        }
    }

    /// Checks both intrinsics and the extrinsics.
    ///
    /// # Errors
    /// [`CalibError::Invalid`] naming what is wrong.
    pub fn validate(&self) -> Result<(), CalibError> {
        self.left.validate()?;
        self.right.validate()?;
        self.extrinsics.as_ref().map_or(Ok(()), |e| e.validate())
    }
}

impl From<StereoIntrinsics> for StereoCalibration {
    fn from(eyes: StereoIntrinsics) -> Self {
        Self {
            left: eyes.left,
            right: eyes.right,
            extrinsics: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_files_are_calibrations_without_extrinsics() {
        for r in [Resolution::Qvga, Resolution::Vga] {
            let c = StereoCalibration::icub(r);
            assert_eq!(c.intrinsics(), StereoIntrinsics::icub(r));
            assert_eq!(c.extrinsics, None);
        }
        let text = include_str!("../icub/icubEyes.ron");
        assert_eq!(
            StereoCalibration::from_ron(text),
            Ok(StereoCalibration::icub(Resolution::Qvga))
        );
    }

    #[test]
    fn ron_round_trip_with_extrinsics() {
        let mut c = StereoCalibration::icub(Resolution::Vga);
        c.extrinsics = Some(crate::parse_stereo_disparity_ini(crate::ini::tests::SFM_INI).unwrap());
        let text = c.to_ron();
        assert!(
            text.contains("hn: [0.984808, 0.0, -0.173648, -0.068,"),
            "{text}"
        );
        assert!(text.contains("eyes_deg: [0.0, 0.0, 5.0]"), "{text}");
        assert_eq!(StereoCalibration::from_ron(&text), Ok(c));
    }

    #[test]
    fn ron_errors() {
        let c = StereoCalibration::icub(Resolution::Qvga);
        let unknown = c.to_ron().replacen("left:", "lefty:", 1);
        assert!(matches!(
            StereoCalibration::from_ron(&unknown),
            Err(CalibError::Syntax { line: 2, .. })
        ));
        let mut skew = c;
        let mut ext = crate::StereoExtrinsics {
            hn: nalgebra::Matrix4::identity(),
            eyes_deg: [0.0; 3],
        };
        ext.hn[(0, 0)] = 2.0;
        skew.extrinsics = Some(ext);
        assert!(matches!(
            StereoCalibration::from_ron(&skew.to_ron()),
            Err(CalibError::Invalid(_))
        ));
        let short = "(left: (w: 1, h: 1, fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0), \
                     right: (w: 1, h: 1, fx: 1.0, fy: 1.0, cx: 0.0, cy: 0.0), \
                     extrinsics: Some((hn: [1.0], eyes_deg: [0.0, 0.0, 0.0])))";
        assert!(matches!(
            StereoCalibration::from_ron(short),
            Err(CalibError::Syntax { line: 1, message }) if message.contains("16 numbers")
        ));
    }

    #[test]
    fn icub_eyes_ini_with_and_without_extrinsics() {
        let cams = "[CAMERA_CALIBRATION_LEFT]\nw 320\nh 240\nfx 219.057\nfy 219.028\n\
                    cx 174.742\ncy 102.874\n\
                    [CAMERA_CALIBRATION_RIGHT]\nw 320\nh 240\nfx 225.904\nfy 227.041\n\
                    cx 157.858\ncy 113.51\n";
        let c = StereoCalibration::from_icub_eyes_ini(cams).unwrap();
        assert_eq!(c.extrinsics, None);
        assert_eq!(c.left.fx, 219.057);
        let both = format!("{cams}{}", crate::ini::tests::SFM_INI);
        let c = StereoCalibration::from_icub_eyes_ini(&both).unwrap();
        assert_eq!(c.extrinsics.unwrap().eyes_deg, [0.0, 0.0, 5.0]);
        let no_hn = format!("{cams}[STEREO_DISPARITY]\nQL (1 2)\n");
        assert_eq!(
            StereoCalibration::from_icub_eyes_ini(&no_hn),
            Err(CalibError::Missing("[STEREO_DISPARITY] HN".into()))
        );
    }
}

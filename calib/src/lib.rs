//! # iolite-calib
//!
//! Camera calibration as data, and what SFM does with it:
//!
//! - [`Intrinsics`] of each iCub eye with OpenCV's radial-tangential distortion (the defaults of
//!   icub-main's `icubEyes.ini`, shipped as RON in `calib/icub/`), and [`parse_icub_eyes_ini`]
//!   for a robot's own `icubEyes.ini` (`[CAMERA_CALIBRATION_LEFT|RIGHT]`).
//! - [`StereoExtrinsics`], SFM's right←left `HN` with the eye angles it was measured at, read
//!   from `[STEREO_DISPARITY]` by [`parse_stereo_disparity_ini`] and carried along with the eye
//!   encoders by [`StereoExtrinsics::hn_at`].
//! - [`StereoCalibration`], both in one RON file (`from_ron`, `to_ron`, `from_icub_eyes_ini`).
//! - [`Rectification`] of two camera poses (the eye poses at capture time) into the rectified
//!   stereo geometry; [`RectifyMap`] turns it into per-pixel lookup tables that rectify a gray
//!   or RGB frame in a fixed-point loop, and [`RectifyCache`] keeps the maps of both eyes
//!   until the eyes move relative to each other.
//!
//! The crate has no features.
//!
//! ```
//! use iolite_calib::{StereoIntrinsics, Resolution};
//! let eyes = StereoIntrinsics::icub(Resolution::Qvga);
//! let uv = eyes.left.project(&nalgebra::Point3::new(0.0, 0.0, 1.0)).unwrap();
//! assert_eq!(uv, (eyes.left.cx, eyes.left.cy)); // the optical axis hits the principal point
//! ```

mod calibration;
mod distortion;
mod extrinsics;
mod ini;
mod rectify;
mod rectify_map;

use serde::{Deserialize, Serialize};
use thiserror::Error;

pub use calibration::StereoCalibration;
pub use extrinsics::{RIGIDITY_TOLERANCE, StereoExtrinsics};
pub use ini::{
    parse_icub_eyes_ini, parse_stereo_disparity_ini, save_stereo_disparity, with_stereo_disparity,
};
pub use rectify::{Rectification, Side};
pub use rectify_map::{RectifyCache, RectifyMap, RemapError};

/// Pinhole intrinsics and radial-tangential distortion of one camera (OpenCV's k1 k2 p1 p2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intrinsics {
    /// Image width, pixels.
    pub w: u32,
    /// Image height, pixels.
    pub h: u32,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Radial distortion k1.
    #[serde(default)]
    pub k1: f64,
    /// Radial distortion k2.
    #[serde(default)]
    pub k2: f64,
    /// Tangential distortion p1.
    #[serde(default)]
    pub p1: f64,
    /// Tangential distortion p2.
    #[serde(default)]
    pub p2: f64,
}

impl Intrinsics {
    /// The pixel (u, v) of a point in the camera frame (z forward), ignoring distortion, as
    /// iKinGazeCtrl's `get2DPixel` does; `None` for a point not in front of the camera.
    pub fn project(&self, p: &nalgebra::Point3<f64>) -> Option<(f64, f64)> {
        (p.z > 0.0 && p.iter().all(|v| v.is_finite()))
            .then(|| (self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy))
    }

    /// The point in the camera frame at depth `z` (along the optical axis) seen at pixel
    /// (u, v), as `get3DPoint`; `None` for non-finite input or `z <= 0`.
    pub fn back_project(&self, u: f64, v: f64, z: f64) -> Option<nalgebra::Point3<f64>> {
        (z > 0.0 && [u, v, z].iter().all(|x| x.is_finite())).then(|| {
            nalgebra::Point3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
        })
    }

    /// Checks that the numbers make a camera.
    ///
    /// # Errors
    /// [`CalibError::Invalid`] naming the bad field.
    pub fn validate(&self) -> Result<(), CalibError> {
        let bad = |what: &str| Err(CalibError::Invalid(what.to_owned()));
        if self.w == 0 || self.h == 0 {
            return bad("image size must be positive");
        }
        if !(self.fx > 0.0 && self.fy > 0.0 && self.fx.is_finite() && self.fy.is_finite()) {
            return bad("fx and fy must be positive");
        }
        if ![self.cx, self.cy, self.k1, self.k2, self.p1, self.p2]
            .iter()
            .all(|v| v.is_finite())
        {
            return bad("cx, cy and the distortion must be finite");
        }
        Ok(())
    }
}

/// Both eyes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StereoIntrinsics {
    /// Left camera.
    pub left: Intrinsics,
    /// Right camera.
    pub right: Intrinsics,
}

/// The image sizes iCub's cameras stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Resolution {
    /// 320x240 (the IOL default).
    Qvga,
    /// 640x480.
    Vga,
}

impl StereoIntrinsics {
    /// icub-main's default calibration at `resolution`.
    pub fn icub(resolution: Resolution) -> Self {
        let text = match resolution {
            Resolution::Qvga => include_str!("../icub/icubEyes.ron"),
            Resolution::Vga => include_str!("../icub/icubEyes_640x480.ron"),
        };
        Self::from_ron(text).expect("the shipped calibration files parse (checked by the tests)")
    }

    /// Parses a calibration in RON.
    ///
    /// # Errors
    /// [`CalibError::Syntax`] with line and column, or [`CalibError::Invalid`].
    pub fn from_ron(text: &str) -> Result<Self, CalibError> {
        let s: Self = ron::from_str(text).map_err(ron_error)?;
        s.left.validate()?;
        s.right.validate()?;
        Ok(s)
    }
}

/// A RON error as [`CalibError::Syntax`], with line, column and what is wrong.
fn ron_error(e: ron::error::SpannedError) -> CalibError {
    CalibError::Syntax {
        line: e.span.start.line,
        message: format!("{}:{}", e.span.start.col, e.code),
    }
}

/// A calibration problem.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum CalibError {
    /// The text could not be parsed.
    #[error("line {line}: {message}")]
    Syntax {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A group or key is missing.
    #[error("missing {0}")]
    Missing(String),
    /// A value is out of range.
    #[error("invalid calibration: {0}")]
    Invalid(String),
    /// The file could not be read.
    #[error("{0}")]
    Io(String),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_files_parse_and_project_round_trip() {
        for r in [Resolution::Qvga, Resolution::Vga] {
            let eyes = StereoIntrinsics::icub(r);
            let p = eyes.right.back_project(12.0, 200.0, 0.5).unwrap();
            let (u, v) = eyes.right.project(&p).unwrap();
            assert!((u - 12.0).abs() < 1e-9 && (v - 200.0).abs() < 1e-9);
        }
        let qvga = StereoIntrinsics::icub(Resolution::Qvga);
        assert_eq!(qvga.left.fx, 219.057);
        assert_eq!(qvga.right.w, 320);
        assert!(
            qvga.left
                .project(&nalgebra::Point3::new(0.0, 0.0, -1.0))
                .is_none()
        );
        assert!(qvga.left.back_project(f64::NAN, 0.0, 1.0).is_none());
    }
}

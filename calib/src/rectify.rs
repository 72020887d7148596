//! Stereo rectification of two pinhole cameras from their poses, as SFM rectifies iCub's eyes
//! from the eye encoders: both images are turned to a common orientation whose x axis is the
//! baseline, so a point appears on the same row in both and its disparity is `f · B / z`.

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};

use crate::{CalibError, Intrinsics};

/// The rectified geometry of a stereo pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rectification {
    /// Pose of the rectified left camera in the root frame (the left camera's centre, the
    /// common rectified orientation).
    pub left: Isometry3<f64>,
    /// Pose of the rectified right camera (the right camera's centre, same orientation).
    pub right: Isometry3<f64>,
    /// Intrinsics shared by both rectified images (no distortion).
    pub intrinsics: Intrinsics,
    /// Distance between the camera centres, m.
    pub baseline: f64,
    /// The original cameras' intrinsics, to map rectified pixels back (left, right).
    originals: [Intrinsics; 2],
    /// The original camera poses (left, right).
    poses: [Isometry3<f64>; 2],
}

/// Which camera of a pair.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// The left camera.
    Left,
    /// The right camera.
    Right,
}

impl Side {
    /// Both sides, left first.
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// 0 for the left camera, 1 for the right.
    pub(crate) fn index(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }
}

impl Rectification {
    /// Rectifies cameras at `left_pose` and `right_pose` (root frame, z along the optical axis,
    /// x to the right of the image, y down) with intrinsics `left` and `right` (images already
    /// undistorted, as `/icub/camcalib/*/out` are). The rectified x axis runs from the left to
    /// the right centre; z is the mean optical axis made orthogonal to it. The rectified
    /// images keep the left image's size, with the smallest of the four focal lengths (no
    /// field of view is lost) and the principal point at the image centre.
    ///
    /// # Errors
    /// [`CalibError::Invalid`] for coincident centres or cameras looking along the baseline.
    pub fn new(
        left_pose: &Isometry3<f64>,
        right_pose: &Isometry3<f64>,
        left: &Intrinsics,
        right: &Intrinsics,
    ) -> Result<Self, CalibError> {
        left.validate()?;
        right.validate()?;
        let (ol, or) = (left_pose.translation.vector, right_pose.translation.vector);
        let b = or - ol;
        let baseline = b.norm();
        if baseline.is_nan() || baseline <= 1e-9 {
            return Err(CalibError::Invalid(
                "the two camera centres coincide".into(),
            ));
        }
        let x = b / baseline;
        let mean_z = left_pose.rotation * Vector3::z() + right_pose.rotation * Vector3::z();
        let z = mean_z - x * x.dot(&mean_z);
        if z.norm() < 1e-6 {
            return Err(CalibError::Invalid(
                "the cameras look along the baseline".into(),
            ));
        }
        let z = z.normalize();
        let y = z.cross(&x);
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        let q = UnitQuaternion::from_rotation_matrix(&rot);
        let f = [left.fx, left.fy, right.fx, right.fy]
            .into_iter()
            .fold(f64::INFINITY, f64::min);
        let intrinsics = Intrinsics {
            w: left.w,
            h: left.h,
            fx: f,
            fy: f,
            cx: f64::from(left.w) / 2.0,
            cy: f64::from(left.h) / 2.0,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
        };
        Ok(Self {
            left: Isometry3::from_parts(left_pose.translation, q),
            right: Isometry3::from_parts(right_pose.translation, q),
            intrinsics,
            baseline,
            originals: [*left, *right],
            poses: [*left_pose, *right_pose],
        })
    }

    /// The disparity (pixels, left x minus right x) of a point at depth `z` (m) along the
    /// rectified optical axis.
    pub fn disparity_at_depth(&self, z: f64) -> f64 {
        self.intrinsics.fx * self.baseline / z
    }

    /// The depth along the rectified optical axis of a disparity (pixels).
    pub fn depth_of_disparity(&self, d: f64) -> f64 {
        self.intrinsics.fx * self.baseline / d
    }

    /// The pixel of the original (unrectified) image of `side` that rectified pixel (u, v)
    /// samples, ignoring distortion; `None` when it falls behind the original camera.
    /// [`crate::RectifyMap`] tabulates this for every pixel (and can apply the distortion).
    pub fn source_pixel(&self, side: Side, u: f64, v: f64) -> Option<(f64, f64)> {
        let ray = self.intrinsics.back_project(u, v, 1.0)?;
        let local = self.camera_from_rectified(side) * ray.coords;
        self.original(side).project(&Point3::from(local))
    }

    /// The intrinsics of `side`'s original (unrectified) camera.
    pub fn original(&self, side: Side) -> &Intrinsics {
        &self.originals[side.index()]
    }

    /// The pose of `side`'s original camera (camera → root), as given to
    /// [`Rectification::new`].
    pub fn camera_pose(&self, side: Side) -> &Isometry3<f64> {
        &self.poses[side.index()]
    }

    /// The rotation from `side`'s rectified frame to its original camera frame (a direction in
    /// rectified coordinates times this is the same direction in camera coordinates). Together
    /// with the intrinsics it fixes the rectification map: it does not change when the head
    /// moves both cameras rigidly, only when the eyes turn relative to each other.
    pub fn camera_from_rectified(&self, side: Side) -> UnitQuaternion<f64> {
        let rect = match side {
            Side::Left => &self.left,
            Side::Right => &self.right,
        };
        self.poses[side.index()].rotation.inverse() * rect.rotation
    }

    /// The rectified pixel of a root-frame point in `side`'s rectified image.
    pub fn project(&self, side: Side, p: &Point3<f64>) -> Option<(f64, f64)> {
        let rect = match side {
            Side::Left => &self.left,
            Side::Right => &self.right,
        };
        self.intrinsics.project(&rect.inverse_transform_point(p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Resolution, StereoIntrinsics};

    fn verged_pair() -> (Isometry3<f64>, Isometry3<f64>) {
        // Two cameras 68 mm apart, each turned 5 deg inwards, slightly tilted.
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.1);
        let l = Isometry3::from_parts(
            nalgebra::Translation3::new(-0.034, 0.0, 0.0),
            tilt * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 5f64.to_radians()),
        );
        let r = Isometry3::from_parts(
            nalgebra::Translation3::new(0.034, 0.0, 0.0),
            tilt * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -5f64.to_radians()),
        );
        (l, r)
    }

    #[test]
    fn points_land_on_one_row_with_the_expected_disparity() {
        let (l, r) = verged_pair();
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let rect = Rectification::new(&l, &r, &cams.left, &cams.right).unwrap();
        assert!((rect.baseline - 0.068).abs() < 1e-12);
        for p in [
            Point3::new(0.02, 0.05, 0.4),
            Point3::new(-0.1, -0.03, 0.7),
            Point3::new(0.0, 0.0, 0.3),
        ] {
            let (ul, vl) = rect.project(Side::Left, &p).unwrap();
            let (ur, vr) = rect.project(Side::Right, &p).unwrap();
            assert!((vl - vr).abs() < 1e-9, "same row");
            let z = rect.left.inverse_transform_point(&p).z;
            assert!(((ul - ur) - rect.disparity_at_depth(z)).abs() < 1e-9);
            assert!((rect.depth_of_disparity(ul - ur) - z).abs() < 1e-9);
        }
    }

    #[test]
    fn rectified_pixels_map_back_to_the_original_image() {
        let (l, r) = verged_pair();
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let rect = Rectification::new(&l, &r, &cams.left, &cams.right).unwrap();
        let p = Point3::new(0.03, -0.02, 0.5);
        let (u, v) = rect.project(Side::Right, &p).unwrap();
        let (su, sv) = rect.source_pixel(Side::Right, u, v).unwrap();
        let (ou, ov) = cams.right.project(&r.inverse_transform_point(&p)).unwrap();
        assert!((su - ou).abs() < 1e-9 && (sv - ov).abs() < 1e-9);
        assert!(Rectification::new(&l, &l, &cams.left, &cams.left).is_err());
    }
}

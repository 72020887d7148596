//! Stereo extrinsics as iCub's SFM keeps them (`[STEREO_DISPARITY]` of `SFM.ini`): the
//! right←left transform measured at one eye configuration, updated from the eye encoders.

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::CalibError;

/// How far from orthonormal the rotation part of `HN` may be (SFM writes it with 6 digits).
pub const RIGIDITY_TOLERANCE: f64 = 1e-3;

/// The calibrated extrinsics of the two eyes, as SFM stores them.
///
/// `hn` maps left-camera coordinates to right-camera coordinates (`x_right = HN · x_left`,
/// homogeneous, OpenCV's `R`, `T` of `stereoCalibrate`), and `eyes_deg` are the eye
/// encoders (tilt, version, vergence, degrees) at which it was measured. In RON:
///
/// ```text
/// (hn: [r00, r01, r02, tx, r10, r11, r12, ty, r20, r21, r22, tz, 0.0, 0.0, 0.0, 1.0],
///  eyes_deg: [0.0, 0.0, 5.0])
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StereoExtrinsics {
    /// Right←left rigid transform (rows as in `SFM.ini`'s `HN`; translation in metres).
    #[serde(with = "row_major")]
    pub hn: Matrix4<f64>,
    /// Tilt, version and vergence of the eyes when `hn` was measured, degrees.
    #[serde(with = "array3")]
    pub eyes_deg: [f64; 3],
}

impl StereoExtrinsics {
    /// The extrinsics of two camera poses (camera → root, z along the optical axis) seen at
    /// eye encoders `eyes_deg`: `HN = right_pose⁻¹ · left_pose`, what SFM's `save` would write.
    pub fn from_poses(
        left_pose: &Isometry3<f64>,
        right_pose: &Isometry3<f64>,
        eyes_deg: [f64; 3],
    ) -> Self {
        Self {
            hn: (right_pose.inverse() * left_pose).to_homogeneous(),
            eyes_deg,
        }
    }

    /// Checks that `hn` is a rigid transform: finite, a rotation part whose `RᵀR` is the
    /// identity within [`RIGIDITY_TOLERANCE`] with determinant +1 (no reflection), and a last
    /// row `0 0 0 1`; and that the eye angles are finite.
    ///
    /// # Errors
    /// [`CalibError::Invalid`] saying which condition fails.
    pub fn validate(&self) -> Result<(), CalibError> {
        let bad = |what: &str| Err(CalibError::Invalid(format!("HN {what}")));
        if !self.hn.iter().all(|v| v.is_finite()) {
            return bad("has non-finite entries");
        }
        if !self.eyes_deg.iter().all(|v| v.is_finite()) {
            return Err(CalibError::Invalid("eyes angles must be finite".into()));
        }
        let last = self.hn.row(3);
        if (last[0].abs().max(last[1].abs()).max(last[2].abs())) > 1e-9
            || (last[3] - 1.0).abs() > 1e-9
        {
            return bad("last row is not 0 0 0 1");
        }
        let r: Matrix3<f64> = self.hn.fixed_view::<3, 3>(0, 0).into_owned();
        let err = (r.transpose() * r - Matrix3::identity()).amax();
        if err > RIGIDITY_TOLERANCE {
            return bad(&format!(
                "rotation part is not orthonormal (|RᵀR - I| = {err:.2e})"
            ));
        }
        if r.determinant() < 0.0 {
            return bad("rotation part is a reflection (determinant -1)");
        }
        Ok(())
    }

    /// The right←left transform at eye encoders `eyes_deg` (tilt, version, vergence,
    /// degrees), the way SFM updates its extrinsics every frame: with `Δ` the change from
    /// [`StereoExtrinsics::eyes_deg`], the left camera is turned about its own y axis by
    /// `Δversion + Δvergence/2` and the right camera by `Δversion − Δvergence/2`, so
    /// `HN' = Ry(Δversion − Δvergence/2)ᵀ · HN · Ry(Δversion + Δvergence/2)`.
    ///
    /// **Sign convention** (SFM's): `Ry(a)` is the right-handed rotation by `a` about the
    /// camera's +y axis (y down the image, z forward), so a positive angle turns the optical
    /// axis towards the camera's +x (the image's right). A growing vergence thus turns the left
    /// camera right and the right camera left (the eyes converge); a growing version turns
    /// both the same way. The tilt does not enter: both eyes tilt together about the common
    /// axis through their centres, which leaves their relative pose unchanged. The cameras are
    /// assumed to turn about their optical centres (SFM's approximation).
    ///
    /// # Errors
    /// [`CalibError::Invalid`] for non-finite angles.
    ///
    /// # Example
    /// ```
    /// # fn main() -> Result<(), iolite_calib::CalibError> {
    /// use iolite_calib::StereoExtrinsics;
    /// let ext = StereoExtrinsics { hn: nalgebra::Matrix4::identity(), eyes_deg: [0.0, 0.0, 5.0] };
    /// assert_eq!(ext.hn_at([0.0, 0.0, 5.0])?, ext.hn);
    /// // 2 deg more vergence: the relative yaw grows by 2 deg.
    /// let yaw = ext.right_from_left_at([0.0, 0.0, 7.0])?.rotation.scaled_axis().y;
    /// assert!((yaw.to_degrees() - 2.0).abs() < 1e-9);
    /// # Ok(()) }
    /// ```
    pub fn hn_at(&self, eyes_deg: [f64; 3]) -> Result<Matrix4<f64>, CalibError> {
        if !eyes_deg.iter().all(|v| v.is_finite()) {
            return Err(CalibError::Invalid("eyes angles must be finite".into()));
        }
        let d_version = (eyes_deg[1] - self.eyes_deg[1]).to_radians();
        let d_vergence = (eyes_deg[2] - self.eyes_deg[2]).to_radians();
        let ry = |a: f64| Rotation3::from_axis_angle(&Vector3::y_axis(), a).to_homogeneous();
        let left = ry(d_version + d_vergence / 2.0);
        let right = ry(d_version - d_vergence / 2.0);
        Ok(right.transpose() * self.hn * left)
    }

    /// [`StereoExtrinsics::hn_at`] as an isometry (the rotation part made exactly
    /// orthonormal: the nearest rotation).
    ///
    /// # Errors
    /// [`CalibError::Invalid`] for non-finite angles or an `hn` that fails
    /// [`StereoExtrinsics::validate`] (fields are public, so it is checked here).
    pub fn right_from_left_at(&self, eyes_deg: [f64; 3]) -> Result<Isometry3<f64>, CalibError> {
        self.validate()?;
        let h = self.hn_at(eyes_deg)?;
        let r: Matrix3<f64> = h.fixed_view::<3, 3>(0, 0).into_owned();
        let rot = Rotation3::from_matrix_eps(&r, f64::EPSILON, 100, Rotation3::identity());
        Ok(Isometry3::from_parts(
            Translation3::new(h[(0, 3)], h[(1, 3)], h[(2, 3)]),
            UnitQuaternion::from_rotation_matrix(&rot),
        ))
    }

    /// The right camera's pose (camera → root) given the left camera's pose at eye encoders
    /// `eyes_deg`: `left_pose · HN'⁻¹`, with `HN'` from [`StereoExtrinsics::right_from_left_at`].
    /// With the left pose from the kinematics, this is the pair to hand to
    /// [`crate::Rectification::new`] when a calibrated `SFM.ini` is used.
    ///
    /// # Errors
    /// As [`StereoExtrinsics::right_from_left_at`].
    pub fn right_pose(
        &self,
        left_pose: &Isometry3<f64>,
        eyes_deg: [f64; 3],
    ) -> Result<Isometry3<f64>, CalibError> {
        Ok(left_pose * self.right_from_left_at(eyes_deg)?.inverse())
    }
}

/// A `Matrix4` in serde as a flat sequence of 16 numbers, row by row.
mod row_major {
    use nalgebra::Matrix4;
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub(super) fn serialize<S: Serializer>(m: &Matrix4<f64>, s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq((0..4).flat_map(|r| (0..4).map(move |c| m[(r, c)])))
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Matrix4<f64>, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        if v.len() != 16 {
            return Err(D::Error::custom(format!(
                "hn: expected 16 numbers (row-major 4x4), found {}",
                v.len()
            )));
        }
        Ok(Matrix4::from_row_slice(&v))
    }
}

/// A `[f64; 3]` in serde as a sequence `[a, b, c]` (serde's default is a tuple).
mod array3 {
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub(super) fn serialize<S: Serializer>(a: &[f64; 3], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(a.iter())
    }

    pub(super) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        <[f64; 3]>::try_from(v.as_slice()).map_err(|_| {
            D::Error::custom(format!(
                "eyes_deg: expected 3 numbers (tilt version vergence), found {}",
                v.len()
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ry(deg: f64) -> UnitQuaternion<f64> {
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), deg.to_radians())
    }

    /// A pure yaw `β` between the cameras plus a 68 mm baseline.
    fn yawed(beta_deg: f64, eyes_deg: [f64; 3]) -> StereoExtrinsics {
        let iso = Isometry3::from_parts(Translation3::new(-0.068, 0.0, 0.001), ry(beta_deg));
        StereoExtrinsics {
            hn: iso.to_homogeneous(),
            eyes_deg,
        }
    }

    fn close(a: &Matrix4<f64>, b: &Matrix4<f64>, tol: f64) -> bool {
        (a - b).amax() < tol
    }

    #[test]
    fn zero_change_returns_hn() {
        let ext = yawed(-8.0, [3.0, -2.0, 6.0]);
        assert_eq!(ext.hn_at(ext.eyes_deg).unwrap(), ext.hn);
        // Tilt alone changes nothing either.
        assert_eq!(ext.hn_at([13.0, -2.0, 6.0]).unwrap(), ext.hn);
    }

    #[test]
    fn vergence_changes_only_the_relative_yaw() {
        let ext = yawed(-8.0, [0.0, 0.0, 5.0]);
        let iso = ext.right_from_left_at([0.0, 0.0, 9.0]).unwrap();
        let axis_angle = iso.rotation.scaled_axis();
        // Ry(Δ/2) · Ry(β) · Ry(Δ/2) = Ry(β + Δ): +4 deg of vergence, yaw -8 → -4 deg.
        assert!((axis_angle.y.to_degrees() - -4.0).abs() < 1e-9);
        assert!(axis_angle.x.abs() < 1e-12 && axis_angle.z.abs() < 1e-12);
        // The translation is only turned (by Δ/2 about y): same length, same height.
        let t = iso.translation.vector;
        assert!((t.norm() - Vector3::<f64>::new(-0.068, 0.0, 0.001).norm()).abs() < 1e-12);
        assert!(t.y.abs() < 1e-15);
        let expected = ry(2.0) * Vector3::new(-0.068, 0.0, 0.001);
        assert!((t - expected).norm() < 1e-12);
    }

    #[test]
    fn version_keeps_a_pure_yaw() {
        let ext = yawed(-8.0, [0.0, 0.0, 5.0]);
        let iso = ext.right_from_left_at([0.0, 12.0, 5.0]).unwrap();
        // Ry(v)ᵀ · Ry(β) · Ry(v) = Ry(β).
        let err = (iso.rotation.scaled_axis() - Vector3::y() * (-8f64).to_radians()).norm();
        assert!(err < 1e-12, "{err} {:?}", iso.rotation.scaled_axis());
    }

    #[test]
    fn matches_cameras_turned_about_their_y_axes() {
        // A tilted, verged pair; turn each camera about its own y axis as the eyes move and
        // compare with the SFM update of the extrinsics measured at the start.
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.2);
        let pose = |x: f64, yaw: f64| {
            Isometry3::from_parts(Translation3::new(x, 0.01, 0.3), tilt * ry(yaw))
        };
        let (l0, r0) = (pose(-0.034, 5.0), pose(0.034, -5.0));
        let ext = StereoExtrinsics::from_poses(&l0, &r0, [10.0, 0.0, 10.0]);
        ext.validate().unwrap();
        for (version, vergence) in [(0.0, 16.0), (7.0, 10.0), (-3.0, 4.0)] {
            let dv: f64 = version;
            let dg = vergence - 10.0;
            let l = l0 * ry(dv + dg / 2.0);
            let r = r0 * ry(dv - dg / 2.0);
            let want = (r.inverse() * l).to_homogeneous();
            let got = ext.hn_at([10.0, version, vergence]).unwrap();
            assert!(close(&got, &want, 1e-12), "{version} {vergence}");
            let right = ext.right_pose(&l, [10.0, version, vergence]).unwrap();
            assert!((right.translation.vector - r.translation.vector).norm() < 1e-12);
            assert!(right.rotation.angle_to(&r.rotation) < 1e-9);
        }
    }

    #[test]
    fn bad_angles_and_matrices_are_errors() {
        let ext = yawed(0.0, [0.0; 3]);
        assert!(matches!(
            ext.hn_at([0.0, f64::NAN, 0.0]),
            Err(CalibError::Invalid(_))
        ));
        let mut skew = ext;
        skew.hn[(0, 1)] = 0.01;
        assert!(
            matches!(skew.validate(), Err(CalibError::Invalid(m)) if m.contains("orthonormal"))
        );
        assert!(skew.right_from_left_at([0.0; 3]).is_err());
        let mut nearly = ext;
        nearly.hn[(0, 0)] = 1.0 + 2e-4;
        assert!(nearly.validate().is_ok());
    }

    #[test]
    fn ron_writes_sixteen_numbers_row_major() {
        let ext = yawed(-8.0, [0.0, 0.0, 5.0]);
        let text = ron::to_string(&ext).unwrap();
        assert!(text.starts_with("(hn:[0.99"), "{text}");
        assert!(text.contains(",-0.068,"), "{text}");
        assert!(text.ends_with("eyes_deg:[0.0,0.0,5.0])"), "{text}");
        let back: StereoExtrinsics = ron::from_str(&text).unwrap();
        assert_eq!(back, ext);
        let short = text.replacen("0.0,", "", 1);
        let err = ron::from_str::<StereoExtrinsics>(&short).unwrap_err();
        assert!(err.to_string().contains("expected 16 numbers"), "{err}");
    }
}

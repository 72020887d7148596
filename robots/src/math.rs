//! The nalgebra types iolite uses, in one place (SI units: metres, radians).

/// A rigid transform (rotation and translation).
pub type Pose = nalgebra::Isometry3<f64>;
/// A 3D point.
pub type Point3 = nalgebra::Point3<f64>;
/// A 3D vector.
pub type Vector3 = nalgebra::Vector3<f64>;
/// A unit quaternion rotation.
pub type Rotation = nalgebra::UnitQuaternion<f64>;
/// A 4x4 homogeneous matrix.
pub type Matrix4 = nalgebra::Matrix4<f64>;
/// A 6 x n geometric Jacobian: rows 0-2 linear velocity, rows 3-5 angular velocity.
pub type Jacobian = nalgebra::Matrix6xX<f64>;

/// The rotation about `axis` (not necessarily unit) by `angle`, as a rigid transform.
pub fn rotation_about(axis: &Vector3, angle: f64) -> Pose {
    Pose::from_parts(
        nalgebra::Translation3::identity(),
        Rotation::from_axis_angle(&nalgebra::Unit::new_normalize(*axis), angle),
    )
}

/// A pose from a 4x4 homogeneous matrix whose rotation block is orthonormal.
///
/// Returns `None` when the block is not a rotation (within `1e-6`).
pub fn pose_from_matrix(m: &Matrix4) -> Option<Pose> {
    let r = m.fixed_view::<3, 3>(0, 0).into_owned();
    let err = (r.transpose() * r - nalgebra::Matrix3::identity())
        .abs()
        .max();
    if err.is_nan()
        || err >= 1e-6
        || (r.determinant() - 1.0).abs() > 1e-6
        || m.row(3) != nalgebra::RowVector4::new(0.0, 0.0, 0.0, 1.0)
    {
        return None;
    }
    let rot = nalgebra::Rotation3::from_matrix_unchecked(r);
    Some(Pose::from_parts(
        nalgebra::Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        Rotation::from_rotation_matrix(&rot),
    ))
}

/// The axis-angle vector (`axis * angle`, angle in [0, pi]) of a rotation.
pub fn axis_angle(r: &Rotation) -> Vector3 {
    r.scaled_axis()
}

/// A rotation from iCub's wire form `ax ay az theta` (axis need not be unit).
///
/// Returns `None` for a zero or non-finite axis with a non-zero angle.
pub fn rotation_from_axis_angle(axis: &Vector3, theta: f64) -> Option<Rotation> {
    if !theta.is_finite() || !axis.iter().all(|v| v.is_finite()) {
        return None;
    }
    if theta == 0.0 {
        return Some(Rotation::identity());
    }
    let unit = nalgebra::Unit::try_new(*axis, 1e-12)?;
    Some(Rotation::from_axis_angle(&unit, theta))
}

/// A pose in iCub's wire form `x y z ax ay az theta` (metres, unit axis, radians), as
/// iKin's `askForPose` and iKinGazeCtrl's `get pose` carry it; identity rotations give the
/// axis (0 0 1) and angle 0.
pub fn pose_to_wire(p: &Pose) -> [f64; 7] {
    let t = p.translation.vector;
    let (axis, angle) = p
        .rotation
        .axis_angle()
        .map_or((Vector3::z(), 0.0), |(a, ang)| (a.into_inner(), ang));
    [t.x, t.y, t.z, axis.x, axis.y, axis.z, angle]
}

/// The pose of iCub's wire form `x y z ax ay az theta`; `None` for a non-finite value or a
/// zero axis with a non-zero angle.
pub fn pose_from_wire(v: &[f64; 7]) -> Option<Pose> {
    if !v.iter().all(|x| x.is_finite()) {
        return None;
    }
    let rotation = rotation_from_axis_angle(&Vector3::new(v[3], v[4], v[5]), v[6])?;
    Some(Pose::from_parts(
        nalgebra::Translation3::new(v[0], v[1], v[2]),
        rotation,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_poses_round_trip() {
        let p = Pose::from_parts(
            nalgebra::Translation3::new(1.0, 2.0, 3.0),
            Rotation::from_axis_angle(&Vector3::y_axis(), 0.5),
        );
        let v = pose_to_wire(&p);
        assert_eq!(&v[..3], &[1.0, 2.0, 3.0]);
        assert!((v[4] - 1.0).abs() < 1e-12 && (v[6] - 0.5).abs() < 1e-12);
        let back = pose_from_wire(&v).unwrap();
        assert!((back.to_homogeneous() - p.to_homogeneous()).abs().max() < 1e-12);
        assert_eq!(pose_to_wire(&Pose::identity())[6], 0.0);
        assert!(pose_from_wire(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).is_none());
        assert!(pose_from_wire(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]).is_none());
    }
}

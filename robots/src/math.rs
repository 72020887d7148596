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

//! Gaze geometry, as iKinGazeCtrl computes it: eye poses from the encoders, the fixation
//! point of the two optical axes, and the neck and eye angles that fixate a 3D point.

use thiserror::Error;

use crate::chain::Chain;
use crate::dh::DhTable;
use crate::math::{Point3, Pose, Vector3};
use crate::model::{ModelError, Part, Version, eye_joints, icub_table};

/// Why a gaze computation failed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum GazeError {
    /// The optical axes are parallel or diverge: the eyes fixate no point in front of them.
    #[error("the optical axes do not converge in front of the eyes")]
    NoFixation,
    /// An encoder value or the target is NaN or infinite.
    #[error("{0} is not finite")]
    NotFinite(&'static str),
    /// The model could not be built.
    #[error(transparent)]
    Model(#[from] ModelError),
}

/// Ranges of the gaze joints, degrees (the robot's, which iKinGazeCtrl reads at start-up).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GazeLimits {
    /// Neck pitch.
    pub neck_pitch: (f64, f64),
    /// Neck roll.
    pub neck_roll: (f64, f64),
    /// Neck yaw.
    pub neck_yaw: (f64, f64),
    /// Eyes tilt (iKinGazeCtrl clamps it to `eye_tilt::min/max`, -20..15 by default).
    pub tilt: (f64, f64),
    /// Eyes version.
    pub version: (f64, f64),
    /// Eyes vergence.
    pub vergence: (f64, f64),
}

impl Default for GazeLimits {
    /// iCubGenova11's head limits with iKinGazeCtrl's default tilt range.
    fn default() -> Self {
        Self {
            neck_pitch: (-30.0, 22.0),
            neck_roll: (-20.0, 20.0),
            neck_yaw: (-45.0, 45.0),
            tilt: (-20.0, 15.0),
            version: (-30.0, 30.0),
            vergence: (0.0, 45.0),
        }
    }
}

/// The head: both eye chains and the head-centre chain of one iCub version.
#[derive(Debug, Clone)]
pub struct Head {
    version: Version,
    left: Chain,
    right: Chain,
    center: Chain,
    /// The joint ranges used by [`Head::look_at`].
    pub limits: GazeLimits,
}

/// The head angles that fixate a point, and how well they do.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GazeSolution {
    /// Head encoders, degrees: neck pitch, roll, yaw, eyes tilt, version, vergence.
    pub head_deg: [f64; 6],
    /// The point the eyes fixate with these angles (root frame).
    pub fixation: Point3,
    /// Distance from the fixation point to the target, m.
    pub error: f64,
    /// Whether the target is fixated within 1 mm with every angle in range.
    pub ok: bool,
}

/// iKin's eye tables of `version`: left, right, and iCubHeadCenter (the right eye with no
/// lateral offset, row 6 d = 0, and no end-effector transform; with tilt and pan at 0 its z
/// axis is the straight gaze line from between the eyes).
///
/// # Errors
/// [`ModelError`] if a shipped table is broken.
pub fn eye_tables(version: Version) -> Result<[DhTable; 3], ModelError> {
    let mut center = icub_table(Part::RightEye, version)?;
    center.links[6].d = 0.0;
    center.hn = None;
    Ok([
        icub_table(Part::LeftEye, version)?,
        icub_table(Part::RightEye, version)?,
        center,
    ])
}

impl Head {
    /// The head of iCub `version`.
    ///
    /// # Errors
    /// [`GazeError::Model`] if a shipped table is broken.
    pub fn icub(version: Version) -> Result<Self, GazeError> {
        let [left, right, center] =
            eye_tables(version)?.map(|t| t.to_chain().map_err(ModelError::from));
        Ok(Self::from_chains(version, left?, right?, center?))
    }

    /// A head from its chains (8 joints each: torso 3, neck 3, tilt, pan), e.g. a URDF's neck
    /// with iKin's eyes ([`crate::Kinematics::head`]), with the default limits.
    pub fn from_chains(version: Version, left: Chain, right: Chain, center: Chain) -> Self {
        Self {
            version,
            left,
            right,
            center,
            limits: GazeLimits::default(),
        }
    }

    /// The version.
    pub fn version(&self) -> Version {
        self.version
    }

    /// The left and right camera poses in the root frame, from the torso (yaw roll pitch) and
    /// head (6) encoders in degrees, read at the same instant.
    ///
    /// # Errors
    /// [`GazeError::NotFinite`] for a NaN or infinite encoder.
    pub fn eye_poses(
        &self,
        torso_deg: &[f64; 3],
        head_deg: &[f64; 6],
    ) -> Result<(Pose, Pose), GazeError> {
        if !torso_deg.iter().chain(head_deg).all(|v| v.is_finite()) {
            return Err(GazeError::NotFinite("an encoder"));
        }
        let ql = eye_joints(Part::LeftEye, self.version, torso_deg, head_deg);
        let qr = eye_joints(Part::RightEye, self.version, torso_deg, head_deg);
        Ok((self.left.fk_unchecked(&ql), self.right.fk_unchecked(&qr)))
    }

    /// The head-centre pose (z axis: the straight gaze line).
    ///
    /// # Errors
    /// [`GazeError::NotFinite`] for a NaN or infinite encoder.
    pub fn center_pose(
        &self,
        torso_deg: &[f64; 3],
        head_deg: &[f64; 6],
    ) -> Result<Pose, GazeError> {
        if !torso_deg.iter().chain(head_deg).all(|v| v.is_finite()) {
            return Err(GazeError::NotFinite("an encoder"));
        }
        let mut q = eye_joints(Part::RightEye, self.version, torso_deg, head_deg);
        q[6] = 0.0;
        q[7] = 0.0;
        Ok(self.center.fk_unchecked(&q))
    }

    /// The fixation point for the given encoders.
    ///
    /// # Errors
    /// [`GazeError::NoFixation`] when the axes do not converge in front of the eyes.
    pub fn fixation_point(
        &self,
        torso_deg: &[f64; 3],
        head_deg: &[f64; 6],
    ) -> Result<Point3, GazeError> {
        let (l, r) = self.eye_poses(torso_deg, head_deg)?;
        fixation_of(&l, &r).ok_or(GazeError::NoFixation)
    }

    /// Neck and eye angles (degrees) that fixate `target` (root frame) with the torso at
    /// `torso_deg`, within [`Head::limits`]: the neck turns the head-centre axis towards the
    /// target (roll kept at 0, as iKinGazeCtrl's upright rest), then tilt, version and
    /// vergence put the fixation point on it, starting from the closed-form saccade geometry
    /// and refined by Newton steps. Out of range targets give the closest fixation, `ok` false.
    ///
    /// # Errors
    /// [`GazeError::NotFinite`] for a NaN target or encoder.
    pub fn look_at(
        &self,
        torso_deg: &[f64; 3],
        target: &Point3,
    ) -> Result<GazeSolution, GazeError> {
        if !target.iter().all(|v| v.is_finite()) {
            return Err(GazeError::NotFinite("the target"));
        }
        let lim = self.limits;
        let mut head = [0.0; 6];
        // Neck: Gauss-Newton on (pitch, yaw) so that the target lies on the head-centre z axis.
        for _ in 0..20 {
            let off_axis = |h: &[f64; 6]| -> Result<[f64; 2], GazeError> {
                let c = self.center_pose(torso_deg, h)?;
                let p = c.inverse_transform_point(target).coords;
                let n = p.norm().max(1e-9);
                Ok([p.x / n, p.y / n])
            };
            let r = off_axis(&head)?;
            if r[0].abs() < 1e-9 && r[1].abs() < 1e-9 {
                break;
            }
            let mut j = nalgebra::Matrix2::zeros();
            for (col, idx) in [0usize, 2].into_iter().enumerate() {
                let mut h = head;
                h[idx] += 1e-4;
                let rp = off_axis(&h)?;
                j[(0, col)] = (rp[0] - r[0]) / 1e-4;
                j[(1, col)] = (rp[1] - r[1]) / 1e-4;
            }
            let Some(step) = (j.transpose() * j + nalgebra::Matrix2::identity() * 1e-9)
                .try_inverse()
                .map(|inv| inv * j.transpose() * nalgebra::Vector2::new(r[0], r[1]))
            else {
                break;
            };
            head[0] = (head[0] - step[0]).clamp(lim.neck_pitch.0, lim.neck_pitch.1);
            head[2] = (head[2] - step[1]).clamp(lim.neck_yaw.0, lim.neck_yaw.1);
            if step.norm() < 1e-7 {
                break;
            }
        }
        // Eyes: saccade geometry in the head-centre frame as the start.
        let c = self.center_pose(torso_deg, &head)?;
        let p = c.inverse_transform_point(target).coords;
        let baseline = (self.left_offset() * 2.0).abs();
        head[3] = (-p.y.atan2(p.z.abs())).to_degrees();
        head[4] = p.x.atan2(p.z).to_degrees();
        head[5] = (2.0 * (baseline / 2.0).atan2(p.norm())).to_degrees();
        let clamp_eyes = |h: &mut [f64; 6]| {
            h[3] = h[3].clamp(lim.tilt.0, lim.tilt.1);
            h[4] = h[4].clamp(lim.version.0, lim.version.1);
            h[5] = h[5].clamp(lim.vergence.0, lim.vergence.1);
        };
        clamp_eyes(&mut head);
        let residual = |h: &[f64; 6]| -> Option<Vector3> {
            self.fixation_point(torso_deg, h)
                .ok()
                .map(|f| f.coords - target.coords)
        };
        for _ in 0..20 {
            let Some(r) = residual(&head) else { break };
            if r.norm() < 1e-9 {
                break;
            }
            let mut j = nalgebra::Matrix3::zeros();
            let mut usable = true;
            for col in 0..3 {
                let mut h = head;
                h[3 + col] += 1e-4;
                match residual(&h) {
                    Some(rp) => j.set_column(col, &((rp - r) / 1e-4)),
                    None => usable = false,
                }
            }
            if !usable {
                break;
            }
            let lhs = j.transpose() * j + nalgebra::Matrix3::identity() * 1e-10;
            let Some(step) = lhs.try_inverse().map(|inv| inv * j.transpose() * r) else {
                break;
            };
            for k in 0..3 {
                head[3 + k] -= step[k];
            }
            clamp_eyes(&mut head);
            if step.norm() < 1e-8 {
                break;
            }
        }
        let fixation = self
            .fixation_point(torso_deg, &head)
            .unwrap_or(Point3::from(c.translation.vector));
        let error = (fixation - target).norm();
        Ok(GazeSolution {
            head_deg: head,
            fixation,
            error,
            ok: error <= 1e-3,
        })
    }

    /// Half the distance between the eyes (row 6 d of the left eye table), m.
    fn left_offset(&self) -> f64 {
        // The eye frames at zero angles differ only by the baseline.
        let q = [0.0; 8];
        let l = self.left.fk_unchecked(&q).translation.vector;
        let r = self.right.fk_unchecked(&q).translation.vector;
        (l - r).norm() / 2.0
    }
}

/// The midpoint of the closest points of two optical axes (the z axes of the camera poses),
/// as iKin's `computeFixationPointData`; `None` when the axes are parallel or the point is
/// behind either eye.
pub fn fixation_of(left: &Pose, right: &Pose) -> Option<Point3> {
    ray_midpoint(
        &left.translation.vector,
        &(left.rotation * Vector3::z()),
        &right.translation.vector,
        &(right.rotation * Vector3::z()),
    )
}

/// The midpoint of the closest points of the rays `o1 + t d1` and `o2 + t d2` (unit
/// directions), for t > 0 on both; `None` when they are parallel or meet behind an origin.
/// This is stereo triangulation of two pixel rays, and the fixation point of two eyes.
pub fn ray_midpoint(o1: &Vector3, d1: &Vector3, o2: &Vector3, d2: &Vector3) -> Option<Point3> {
    let q1 = d2.dot(d1);
    let q3 = q1 * q1 - 1.0;
    if q3.abs() < 1e-12 {
        return None;
    }
    let d = o1 - o2;
    let t1 = (d1 - q1 * d2).dot(&d) / q3;
    let t2 = (q1 * d1 - d2).dot(&d) / q3;
    if t1 <= 0.0 || t2 <= 0.0 {
        return None;
    }
    Some(Point3::from((o1 + t1 * d1 + o2 + t2 * d2) / 2.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eyes_at_rest_converge_straight_ahead() {
        let head = Head::icub(Version::default()).unwrap();
        let torso = [0.0; 3];
        // 10 deg of vergence: both eyes turn inwards by 5 deg.
        let f = head
            .fixation_point(&torso, &[0.0, 0.0, 0.0, 0.0, 0.0, 10.0])
            .unwrap();
        let (l, r) = head
            .eye_poses(&torso, &[0.0, 0.0, 0.0, 0.0, 0.0, 10.0])
            .unwrap();
        let mid = (l.translation.vector + r.translation.vector) / 2.0;
        let expected_dist = 0.034 / 5.0_f64.to_radians().tan();
        assert!(((f.coords - mid).norm() - expected_dist).abs() < 1e-6);
        assert!(f.x < mid.x - 0.3, "in front of the robot is -x");
        assert!((f.y).abs() < 1e-9, "centred between the eyes");
        assert_eq!(
            head.fixation_point(&torso, &[0.0; 6]),
            Err(GazeError::NoFixation)
        );
    }

    #[test]
    fn look_at_fixates_reachable_points_and_reports_others() {
        let head = Head::icub(Version::default()).unwrap();
        let torso = [5.0, 0.0, 10.0];
        for target in [
            Point3::new(-0.35, 0.1, 0.0),
            Point3::new(-0.4, -0.15, 0.1),
            Point3::new(-0.6, 0.0, 0.3),
        ] {
            let s = head.look_at(&torso, &target).unwrap();
            assert!(s.ok, "{target:?}: error {} with {:?}", s.error, s.head_deg);
            let f = head.fixation_point(&torso, &s.head_deg).unwrap();
            assert!((f - target).norm() < 1e-3);
        }
        let behind = head.look_at(&torso, &Point3::new(0.5, 0.0, 0.3)).unwrap();
        assert!(!behind.ok);
        assert!(
            head.look_at(&torso, &Point3::new(f64::NAN, 0.0, 0.0))
                .is_err()
        );
    }
}

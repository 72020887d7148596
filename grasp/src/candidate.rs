//! Cardinal-point candidates on a superquadric (the original's
//! `computeRawGraspPoseCandidates`) and the checks each must pass before the arm is asked.

use std::f64::consts::{FRAC_PI_2, PI};
use std::fmt;

use iolite_robots::math::{Pose, Rotation, Vector3};
use iolite_superquadric::Superquadric;
use nalgebra::{Point3, Translation3};
use serde::{Deserialize, Serialize};

/// Where on the superquadric a candidate grasps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Approach {
    /// From above, the palm towards the top.
    Top,
    /// From below, the palm towards the bottom (only for objects off the table).
    Bottom,
    /// On the side, at one of four rolls of the hand about its palm normal (0 to 3, quarter
    /// turns).
    Side(u8),
}

impl fmt::Display for Approach {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Approach::Top => f.write_str("top"),
            Approach::Bottom => f.write_str("bottom"),
            Approach::Side(roll) => write!(f, "side{roll}"),
        }
    }
}

/// A raw candidate: the hand frame on a cardinal point, before the hand's transform.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawCandidate {
    /// Where it grasps.
    pub approach: Approach,
    /// The cardinal direction about the superquadric's z, radians.
    pub step: f64,
    /// The hand frame in the root frame.
    pub pose: Pose,
}

/// The number of cardinal directions: `2^(levels + 1)`, where `levels` is 1 unless the
/// cross-section is rounder than `roundness_threshold` (e2 above it) and more levels are
/// allowed.
pub fn cardinal_steps(sq: &Superquadric, levels: u32, roundness_threshold: f64) -> u32 {
    let l = if sq.e2 > roundness_threshold && levels > 1 {
        levels.min(4)
    } else {
        1
    };
    1 << (l + 1)
}

/// The raw candidates of `sq`: for each cardinal direction, one on the top, one on the
/// bottom and four (one per hand roll) on the side, the side point being the radial
/// projection of the direction onto the surface.
pub fn raw_candidates(sq: &Superquadric, steps: u32) -> Vec<RawCandidate> {
    let r_sq = sq.rotation();
    let z_sq = r_sq * Vector3::z();
    let rz = |a: f64| Rotation::from_axis_angle(&Vector3::z_axis(), a);
    let rx = |a: f64| Rotation::from_axis_angle(&Vector3::x_axis(), a);
    let ry = |a: f64| Rotation::from_axis_angle(&Vector3::y_axis(), a);
    let pose = |p: Vector3, r: Rotation| Pose::from_parts(Translation3::from(p), r);
    let mut out = Vec::with_capacity(6 * steps as usize);
    for k in 0..steps {
        let step = 2.0 * PI * f64::from(k) / f64::from(steps);
        let top = sq.centre + z_sq * sq.axes[2];
        let bottom = sq.centre - z_sq * sq.axes[2];
        out.push(RawCandidate {
            approach: Approach::Top,
            step,
            pose: pose(top, r_sq * rx(PI) * rz(step)),
        });
        out.push(RawCandidate {
            approach: Approach::Bottom,
            step,
            pose: pose(bottom, r_sq * rz(step)),
        });
        let d = Vector3::new(step.cos(), step.sin(), 0.0);
        let f = sq.in_out(&Point3::from(sq.centre + r_sq * d));
        let side = sq.centre + r_sq * (d * f.powf(-0.5 * sq.e1));
        for roll in 0..4u8 {
            out.push(RawCandidate {
                approach: Approach::Side(roll),
                step,
                pose: pose(
                    side,
                    r_sq * rz(step) * ry(-FRAC_PI_2) * rz(FRAC_PI_2 * f64::from(roll)),
                ),
            });
        }
    }
    out
}

/// The object's extent along each axis of the hand frame `pose`:
/// `2 sqrt(sum_j (R^T R_sq)_ij^2 a_j^2)`.
pub fn extent_along(pose: &Pose, sq: &Superquadric) -> [f64; 3] {
    let m = (pose.rotation.inverse() * sq.rotation())
        .to_rotation_matrix()
        .into_inner();
    let mut e = [0.0; 3];
    for (i, ei) in e.iter_mut().enumerate() {
        let s: f64 = (0..3).map(|j| (m[(i, j)] * sq.axes[j]).powi(2)).sum();
        *ei = 2.0 * s.sqrt();
    }
    e
}

/// Why a candidate was not kept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Rejection {
    /// The object is narrower along a hand axis than the hand can hold.
    TooSmall {
        /// The hand axis (0 x, 1 y, 2 z).
        axis: usize,
        /// The object's extent along it, metres.
        extent: f64,
        /// The least allowed.
        min: f64,
    },
    /// The object is wider along a hand axis than the hand opens.
    TooLarge {
        /// The hand axis (0 x, 1 y, 2 z).
        axis: usize,
        /// The object's extent along it, metres.
        extent: f64,
        /// The most allowed.
        max: f64,
    },
    /// The thumb would point down.
    ThumbDown,
    /// The palm would face up.
    PalmUp,
    /// The fingers would point up.
    FingersUp,
    /// The hand box would hit another object (its index among the obstacles).
    HitsObstacle(usize),
    /// The arm cannot bring the hand within the position tolerance.
    Unreachable {
        /// The closest the IK came, metres.
        pos_err: f64,
    },
}

impl fmt::Display for Rejection {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        const AXES: [char; 3] = ['x', 'y', 'z'];
        match self {
            Rejection::TooSmall { axis, extent, min } => write!(
                f,
                "object {:.3} m along hand {} (at least {min} m)",
                extent, AXES[*axis]
            ),
            Rejection::TooLarge { axis, extent, max } => write!(
                f,
                "object {:.3} m along hand {} (at most {max} m)",
                extent, AXES[*axis]
            ),
            Rejection::ThumbDown => f.write_str("thumb pointing down"),
            Rejection::PalmUp => f.write_str("palm facing up"),
            Rejection::FingersUp => f.write_str("fingers pointing up"),
            Rejection::HitsObstacle(i) => write!(f, "hand hits obstacle {i}"),
            Rejection::Unreachable { pos_err } => {
                write!(f, "unreachable ({:.1} mm off)", pos_err * 1e3)
            }
        }
    }
}

/// Checks the object's extents along the hand axes against `[min, max]`.
pub fn check_size(extent: &[f64; 3], min: &[f64; 3], max: &[f64; 3]) -> Result<(), Rejection> {
    for axis in 0..3 {
        if extent[axis] < min[axis] {
            return Err(Rejection::TooSmall {
                axis,
                extent: extent[axis],
                min: min[axis],
            });
        }
        if extent[axis] > max[axis] {
            return Err(Rejection::TooLarge {
                axis,
                extent: extent[axis],
                max: max[axis],
            });
        }
    }
    Ok(())
}

/// The original's orientation checks on a transformed hand pose, against root z: the
/// thumb not down (`y . z <= 0.1`), the palm not up (right `z . z <= 0.1`, left
/// `z . z >= -0.1`), the fingers not up (`x . z <= 0.1`).
pub fn check_orientation(pose: &Pose, hand_sign: f64) -> Result<(), Rejection> {
    let r = pose.rotation;
    let up = |v: Vector3| (r * v).z;
    if up(Vector3::y()) > 0.1 {
        return Err(Rejection::ThumbDown);
    }
    if hand_sign * up(Vector3::z()) > 0.1 {
        return Err(Rejection::PalmUp);
    }
    if up(Vector3::x()) > 0.1 {
        return Err(Rejection::FingersUp);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cylinder() -> Superquadric {
        Superquadric::upright(
            Vector3::new(-0.3, 0.1, -0.1),
            0.3,
            [0.03, 0.03, 0.05],
            0.1,
            1.0,
        )
    }

    #[test]
    fn the_default_gives_24_candidates_on_the_surface() {
        let sq = cylinder();
        let steps = cardinal_steps(&sq, 1, 1.0);
        assert_eq!(steps, 4);
        let c = raw_candidates(&sq, steps);
        assert_eq!(c.len(), 24);
        for cand in &c {
            let p = Point3::from(cand.pose.translation.vector);
            // Top and bottom lie on the axis ends, sides on the surface: F = 1.
            assert!((sq.in_out(&p) - 1.0).abs() < 1e-6, "{:?}", cand.approach);
        }
        // A side candidate's palm (right hand z) faces the centre.
        let side = c.iter().find(|c| c.approach == Approach::Side(0)).unwrap();
        let z = side.pose.rotation * Vector3::z();
        let towards_centre = (sq.centre - side.pose.translation.vector).normalize();
        assert!(z.dot(&towards_centre) > 0.999);
        // A top candidate's palm faces down.
        let top = c.iter().find(|c| c.approach == Approach::Top).unwrap();
        assert!((top.pose.rotation * Vector3::z()).z < -0.999);
    }

    #[test]
    fn round_objects_get_more_directions_when_asked() {
        let sq = Superquadric::upright(Vector3::zeros(), 0.0, [0.03; 3], 1.0, 1.5);
        assert_eq!(cardinal_steps(&sq, 2, 1.0), 8);
        assert_eq!(cardinal_steps(&cylinder(), 2, 1.0), 4);
    }

    #[test]
    fn extents_follow_the_hand_axes() {
        let sq = Superquadric::upright(Vector3::zeros(), 0.0, [0.01, 0.02, 0.03], 1.0, 1.0);
        let e = extent_along(&Pose::identity(), &sq);
        assert!((e[0] - 0.02).abs() < 1e-12 && (e[1] - 0.04).abs() < 1e-12);
        let turned = Pose::from_parts(
            Translation3::identity(),
            Rotation::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2),
        );
        let e = extent_along(&turned, &sq);
        assert!((e[0] - 0.04).abs() < 1e-12 && (e[1] - 0.02).abs() < 1e-12);
        assert!(matches!(
            check_size(&e, &[0.0, 0.04, 0.0], &[0.075, 10.0, 10.0]),
            Err(Rejection::TooSmall { axis: 1, .. })
        ));
        assert!(check_size(&[0.05, 0.05, 0.05], &[0.0, 0.04, 0.0], &[0.075, 10.0, 10.0]).is_ok());
    }

    #[test]
    fn orientation_checks_name_the_reason() {
        let up_fingers = Pose::from_parts(
            Translation3::identity(),
            Rotation::from_axis_angle(&Vector3::y_axis(), -FRAC_PI_2),
        );
        assert_eq!(
            check_orientation(&up_fingers, 1.0),
            Err(Rejection::FingersUp)
        );
        let palm_up = Pose::from_parts(Translation3::identity(), Rotation::identity());
        assert_eq!(check_orientation(&palm_up, 1.0), Err(Rejection::PalmUp));
        // The left palm is -z: the identity has it facing down, which is fine.
        assert_eq!(check_orientation(&palm_up, -1.0), Ok(()));
    }
}

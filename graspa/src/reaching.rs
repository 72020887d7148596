//! Reaching scores: GRASPA's rule for a reached pose, applied to the reachability test (S0)
//! and to the camera-calibration test (S1), and the IK's prediction of a pose set.
//!
//! A pose is reached when ‖p_d − p_r‖ ≤ the position threshold (metres) and the orientation
//! error ≤ the orientation threshold. The orientation error is GRASPA's
//! `sin(|rotvec(R_d R_rᵀ)|)` by default; the sine folds (150 deg scores as 30 deg would), so
//! [`OriMetric::Angle`] offers the angle itself. GRASPA's evaluation script multiplies the two
//! matrices element-wise (numpy `*`) instead of as a matrix product: [`script_angle`] is that
//! version, scored beside as [`PoseScore::reached_by_script`].

use iolite_robots::Chain;
use iolite_robots::ik::{IkOptions, Target, solve_batch};
use nalgebra::{Matrix3, Vector3};

use crate::GraspaError;
use crate::board::{Board, regions_of};
use crate::scene::{Scene, SceneObject};

/// The angle (radians, in [0, pi]) of the rotation matrix `m` (orthonormal).
pub fn rotation_angle(m: &Matrix3<f64>) -> f64 {
    // atan2 of the sine (from the skew part) and the cosine (from the trace): exact near 0
    // and pi, and never NaN from a trace rounded above 3.
    let s = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
    .norm()
        / 2.0;
    s.atan2((m.trace() - 1.0) / 2.0)
}

/// The rotation angle GRASPA's script computes for a rotation error: it multiplies `r_d`
/// and `r_rᵀ` element-wise (numpy `*` on arrays), then takes the quaternion of that matrix
/// as scipy's `Rotation.from_matrix` does (largest of the trace and diagonal, normalised)
/// and the norm of its rotation vector.
pub fn script_angle(r_d: &Matrix3<f64>, r_r: &Matrix3<f64>) -> f64 {
    let m = r_d.component_mul(&r_r.transpose());
    let decision = [m[(0, 0)], m[(1, 1)], m[(2, 2)], m.trace()];
    // numpy's argmax: the first of equal maxima.
    let mut choice = 0;
    for (k, d) in decision.iter().enumerate() {
        if *d > decision[choice] {
            choice = k;
        }
    }
    let mut q = [0.0; 4]; // x y z w
    if choice == 3 {
        q[0] = m[(2, 1)] - m[(1, 2)];
        q[1] = m[(0, 2)] - m[(2, 0)];
        q[2] = m[(1, 0)] - m[(0, 1)];
        q[3] = 1.0 + decision[3];
    } else {
        let i = choice;
        let j = (i + 1) % 3;
        let k = (j + 1) % 3;
        q[i] = 1.0 - decision[3] + 2.0 * m[(i, i)];
        q[j] = m[(j, i)] + m[(i, j)];
        q[k] = m[(k, i)] + m[(i, k)];
        q[3] = m[(k, j)] - m[(j, k)];
    }
    let v = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
    if v == 0.0 && q[3] == 0.0 {
        return 0.0;
    }
    2.0 * v.atan2(q[3].abs())
}

/// How the orientation error is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OriMetric {
    /// GRASPA's `sin(angle)` (folds above 90 deg).
    Sin,
    /// The rotation angle, radians.
    Angle,
}

impl OriMetric {
    /// The error of a rotation by `angle` radians.
    pub fn of(self, angle: f64) -> f64 {
        match self {
            Self::Sin => angle.sin(),
            Self::Angle => angle,
        }
    }

    /// `sin` or `angle`.
    pub fn word(self) -> &'static str {
        match self {
            Self::Sin => "sin",
            Self::Angle => "angle",
        }
    }
}

/// GRASPA's thresholds of a reached pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Position, metres.
    pub pos: f64,
    /// Orientation, in the unit of `metric`.
    pub ori: f64,
    /// The orientation error measure.
    pub metric: OriMetric,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            pos: 0.02,
            ori: 0.5,
            metric: OriMetric::Sin,
        }
    }
}

/// The score of one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseScore {
    /// The pose's name.
    pub name: String,
    /// Its region (1..=6), if in one (the first, for a pose on a boundary).
    pub region: Option<usize>,
    /// The desired position, board frame, millimetres.
    pub desired: Vector3<f64>,
    /// The reached position, board frame, millimetres (`None`: no reached pose).
    pub reached_at: Option<Vector3<f64>>,
    /// Position error, metres (infinite without a reached pose).
    pub pos_err: f64,
    /// Orientation error in the thresholds' metric (infinite without a reached pose).
    pub ori_err: f64,
    /// Whether both errors are within the thresholds.
    pub reached: bool,
    /// Whether GRASPA's script (element-wise rotation product) would count it reached.
    pub reached_by_script: bool,
}

/// Scores a desired pose against a reached one (board frame, millimetres) with GRASPA's rule.
pub fn score_pose(
    desired: &SceneObject,
    reached: Option<&SceneObject>,
    th: &Thresholds,
) -> PoseScore {
    let region = regions_of(desired.position.x, desired.position.y).next();
    let Some(r) = reached else {
        return PoseScore {
            name: desired.name.clone(),
            region,
            desired: desired.position,
            reached_at: None,
            pos_err: f64::INFINITY,
            ori_err: f64::INFINITY,
            reached: false,
            reached_by_script: false,
        };
    };
    let pos_err = (desired.position - r.position).norm() / 1000.0;
    let angle = rotation_angle(&(desired.rotation * r.rotation.transpose()));
    let ori_err = th.metric.of(angle);
    let script_ori = th.metric.of(script_angle(&desired.rotation, &r.rotation));
    PoseScore {
        name: desired.name.clone(),
        region,
        desired: desired.position,
        reached_at: Some(r.position),
        pos_err,
        ori_err,
        reached: pos_err <= th.pos && ori_err <= th.ori,
        reached_by_script: pos_err <= th.pos && script_ori <= th.ori,
    }
}

/// Scores every GRASPA pose of `set` against the object of the same name in `reached`.
pub fn score_set(set: &Scene, reached: &[SceneObject], th: &Thresholds) -> Vec<PoseScore> {
    set.reachability_poses()
        .into_iter()
        .map(|d| score_pose(d, reached.iter().find(|r| r.name == d.name), th))
        .collect()
}

/// Per region (index 0 = R1): (poses, reached, reached by GRASPA's script). A pose on the
/// A note for each pose of `scores` that `path` (a reached-poses file) has no pose for:
/// such a pose counts as missed.
pub fn missing_pose_notes(path: &std::path::Path, scores: &[PoseScore]) -> Vec<String> {
    scores
        .iter()
        .filter(|s| s.reached_at.is_none())
        .map(|s| {
            format!(
                "{}: no reached pose {} (counted as missed)",
                path.display(),
                s.name
            )
        })
        .collect()
}

/// boundary of two regions counts in both, as GRASPA's script counts it.
pub fn tally(scores: &[PoseScore]) -> [(usize, usize, usize); 6] {
    let mut t = [(0, 0, 0); 6];
    for s in scores {
        for r in regions_of(s.desired.x, s.desired.y) {
            t[r - 1].0 += 1;
            t[r - 1].1 += usize::from(s.reached);
            t[r - 1].2 += usize::from(s.reached_by_script);
        }
    }
    t
}

/// S0 = reached / poses, `None` without poses.
pub fn s0(poses: usize, reached: usize) -> Option<f64> {
    (poses > 0).then(|| reached as f64 / poses as f64)
}

/// The closest hand poses the IK finds for `poses` (board frame, millimetres), back in the
/// board frame: all the chain's joints, from the zero posture clamped to the limits,
/// tolerances 1 mm and 0.01 rad.
///
/// # Errors
/// [`GraspaError::Ik`] naming the pose the solver failed on.
pub fn ik_reached(
    chain: &Chain,
    board: &Board,
    poses: &[&SceneObject],
) -> Result<Vec<SceneObject>, GraspaError> {
    let targets: Vec<Target> = poses
        .iter()
        .map(|o| Target::Pose(board.pose_to_root(o)))
        .collect();
    let q0: Vec<f64> = chain
        .joints()
        .iter()
        .map(|j| 0.0_f64.clamp(j.min, j.max))
        .collect();
    let options = IkOptions::with_tolerances(1e-3, 1e-2);
    solve_batch(chain, &targets, &q0, &options)
        .into_iter()
        .zip(poses)
        .map(|(s, o)| {
            let s = s.map_err(|e| GraspaError::Ik {
                pose: o.name.clone(),
                message: e.to_string(),
            })?;
            Ok(board.pose_from_root(&o.name, &s.pose))
        })
        .collect()
}

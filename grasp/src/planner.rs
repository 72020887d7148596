//! The planner: candidates for both hands, the checks, the IK of every survivor in one
//! parallel batch, and the ranking.

use std::time::Instant;

use iolite_robots::ik::{IkError, IkOptions, RestPosture, Target, solve};
use iolite_robots::math::{Pose, pose_to_wire};
use iolite_robots::{Chain, ModelError, Version, icub_chain};
use iolite_superquadric::Superquadric;
use nalgebra::Translation3;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::candidate::{
    Approach, Rejection, cardinal_steps, check_orientation, check_size, extent_along,
    raw_candidates,
};
use crate::collision::Obstacles;
use crate::hand::{Hand, HandGeometry};

/// The planner's settings: cardinal-points-grasp's parameters under its names, with its
/// `config-icub.ini` values, and the IK's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraspSettings {
    /// Least object extent along the hand's x, y, z (m; `min_object_size`, 0 0.04 0).
    pub min_object_size: [f64; 3],
    /// Largest object extent along the hand's x, y, z (m; `max_object_size`, 0.075 10 10:
    /// x is the hand's aperture).
    pub max_object_size: [f64; 3],
    /// The right hand's transform and box.
    pub right: HandGeometry,
    /// The left hand's transform and box.
    pub left: HandGeometry,
    /// Clearance kept between the hand box and the table (m; `obstacle_safety_distance`).
    pub obstacle_safety_distance: f64,
    /// Candidates the arm reaches worse than this are dropped (m;
    /// `position_error_threshold`).
    pub position_error_threshold: f64,
    /// An e2 above this counts as round (`roundness_threshold`).
    pub roundness_threshold: f64,
    /// Cardinal levels for round objects: `2^(levels + 1)` directions (`nb_cardinal_levels`).
    pub nb_cardinal_levels: u32,
    /// Weight of the orientation term in the cost, against the grasp-width term (0 to 1).
    pub w: f64,
    /// Grasps whose costs are within this of the best tie; the tie goes to the hand on the
    /// object's side (right for root y >= 0, as IOL picks the arm), then to the arm posture
    /// furthest from its joint limits.
    pub tie_tolerance: f64,
    /// Whether the torso roll joint takes part in the IK (the original keeps it blocked).
    pub torso_roll: bool,
    /// Position tolerance of the IK (m; the original's `setInTargetTol`).
    pub ik_position_tolerance: f64,
    /// Orientation the IK stops at (rad): the position comes first, as with the original's
    /// `setPosePriority("position")`.
    pub ik_orientation_tolerance: f64,
    /// Random restarts of the IK per candidate.
    pub ik_restarts: usize,
    /// Iterations per IK attempt.
    pub ik_max_iterations: usize,
}

impl Default for GraspSettings {
    fn default() -> Self {
        Self {
            min_object_size: [0.0, 0.04, 0.0],
            max_object_size: [0.075, 10.0, 10.0],
            right: HandGeometry::icub(Hand::Right),
            left: HandGeometry::icub(Hand::Left),
            obstacle_safety_distance: 0.005,
            position_error_threshold: 0.01,
            roundness_threshold: 1.0,
            nb_cardinal_levels: 1,
            w: 0.5,
            tie_tolerance: 0.01,
            torso_roll: false,
            ik_position_tolerance: 0.001,
            ik_orientation_tolerance: 0.05,
            ik_restarts: 2,
            ik_max_iterations: 100,
        }
    }
}

impl GraspSettings {
    /// The geometry of `hand`.
    pub fn hand(&self, hand: Hand) -> &HandGeometry {
        match hand {
            Hand::Left => &self.left,
            Hand::Right => &self.right,
        }
    }

    /// Checks every value.
    ///
    /// # Errors
    /// [`GraspError::Setting`] naming the bad one.
    pub fn validate(&self) -> Result<(), GraspError> {
        let bad = |what: &str| Err(GraspError::Setting(what.to_owned()));
        if !(0.0..=1.0).contains(&self.w) {
            return bad("w must be within 0 to 1");
        }
        for (name, v) in [
            ("obstacle_safety_distance", self.obstacle_safety_distance),
            ("tie_tolerance", self.tie_tolerance),
            ("position_error_threshold", self.position_error_threshold),
            ("ik_position_tolerance", self.ik_position_tolerance),
            ("ik_orientation_tolerance", self.ik_orientation_tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(&format!("{name} must be a number >= 0, not {v}"));
            }
        }
        if self
            .min_object_size
            .iter()
            .chain(&self.max_object_size)
            .any(|v| v.is_nan() || *v < 0.0)
        {
            return bad("object sizes must be >= 0");
        }
        for hand in Hand::BOTH {
            let g = self.hand(hand);
            if g.transform().is_none() {
                return bad(&format!("the {hand} grasp transform is not a pose"));
            }
            let b = g.bounding_box;
            if !(b.iter().all(|v| v.is_finite()) && b[0] <= b[1] && b[2] <= b[3] && b[4] <= b[5]) {
                return bad(&format!(
                    "the {hand} bounding box must be min <= max per axis"
                ));
            }
        }
        if self.ik_max_iterations == 0 {
            return bad("ik_max_iterations must be positive");
        }
        Ok(())
    }

    fn ik_options(&self, n: usize) -> IkOptions {
        let mut weights = vec![0.0; n];
        weights[..3].fill(1.0);
        IkOptions {
            pos_tol: self.ik_position_tolerance,
            ori_tol: self.ik_orientation_tolerance,
            max_iterations: self.ik_max_iterations,
            restarts: self.ik_restarts,
            rest: Some(RestPosture {
                q: vec![0.0; n],
                weights,
            }),
            orientation_weight: 0.05,
            ..IkOptions::default()
        }
    }
}

/// Why planning could not run (a feasible-or-not answer is a [`GraspPlan`], not an error).
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum GraspError {
    /// A setting is out of range.
    #[error("grasp setting: {0}")]
    Setting(String),
    /// The superquadric has a NaN or infinite number, or a non-positive axis.
    #[error("the superquadric is not a valid shape: {0}")]
    Shape(String),
    /// The table height is not finite.
    #[error("the table height is not finite")]
    Table,
    /// The robot model could not be built.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The IK refused a query (a malformed target).
    #[error(transparent)]
    Ik(#[from] IkError),
}

/// One arm: its chain (3 torso + 7 arm joints, to the palm) and the posture IK starts from.
#[derive(Debug, Clone)]
pub struct Arm {
    /// Which hand it carries.
    pub hand: Hand,
    /// The chain, with the DOF the planner uses.
    pub chain: Chain,
    /// The start of every IK (radians, chain order).
    pub q0: Vec<f64>,
}

impl Arm {
    /// The iCub arm of `version` for `hand`, the torso roll blocked unless `torso_roll`,
    /// starting from a relaxed posture (shoulder -30, 30, 0 deg, elbow 45 deg).
    ///
    /// # Errors
    /// [`GraspError::Model`] if the model cannot be built.
    pub fn icub(hand: Hand, version: Version, torso_roll: bool) -> Result<Self, GraspError> {
        Ok(Self::with_chain(
            hand,
            icub_chain(hand.arm(), version)?,
            torso_roll,
        ))
    }

    /// The arm of `hand` on `chain` (3 torso + 7 arm joints, to the palm: iKin's or a
    /// robot's URDF, [`iolite_robots::Kinematics::arm`]), set up as [`Arm::icub`] sets it up.
    pub fn with_chain(hand: Hand, mut chain: Chain, torso_roll: bool) -> Self {
        chain.set_free(1, torso_roll);
        let mut q0: Vec<f64> = [0.0, 0.0, 0.0, -30.0, 30.0, 0.0, 45.0, 0.0, 0.0, 0.0]
            .iter()
            .map(|d: &f64| d.to_radians())
            .collect();
        q0.resize(chain.len(), 0.0);
        chain.clamp(&mut q0);
        Self { hand, chain, q0 }
    }
}

/// A candidate the arm reaches, with its cost terms.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RankedGrasp {
    /// The hand.
    pub hand: Hand,
    /// Where on the object.
    pub approach: Approach,
    /// The cardinal direction, degrees about the object's z.
    pub step_deg: f64,
    /// The hand pose asked for (root frame), after the hand's transform and the table lift.
    pub pose: Pose,
    /// How much it was raised to clear the table (m).
    pub lift: f64,
    /// The object's extent along the hand's x, y, z (m).
    pub extent: [f64; 3],
    /// The joints the IK found (radians, chain order).
    pub q: Vec<f64>,
    /// The reached position's error (m): the original's cost0.
    pub pos_err: f64,
    /// The reached orientation's error (rad).
    pub ori_err: f64,
    /// The orientation term, `ori_err / pi`.
    pub cost_orientation: f64,
    /// The grasp-width term, `1 - extent_y / max(extent)`: low when the fingers close
    /// across the object's short side.
    pub cost_width: f64,
    /// `w * cost_orientation + (1 - w) * cost_width`; the lowest wins.
    pub cost: f64,
    /// The mean distance of the free joints from their nearest limits, each as a share of
    /// half its range (1: every joint mid-range, 0: all at a limit): breaks ties.
    pub limit_margin: f64,
}

impl RankedGrasp {
    /// The pose on the wire, `x y z ax ay az theta`.
    pub fn wire_pose(&self) -> [f64; 7] {
        pose_to_wire(&self.pose)
    }
}

/// A candidate left out, and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RejectedGrasp {
    /// The hand.
    pub hand: Hand,
    /// Where on the object.
    pub approach: Approach,
    /// The cardinal direction, degrees.
    pub step_deg: f64,
    /// The hand pose (after the transform).
    pub pose: Pose,
    /// Why.
    pub reason: Rejection,
}

/// What the planner found for one object.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GraspPlan {
    /// The reachable candidates, best (lowest cost) first, both hands together.
    pub ranked: Vec<RankedGrasp>,
    /// The rest, with their reasons.
    pub rejected: Vec<RejectedGrasp>,
    /// Milliseconds the plan took.
    pub time_ms: f64,
}

impl GraspPlan {
    /// The chosen grasp: the lowest cost over both hands.
    pub fn best(&self) -> Option<&RankedGrasp> {
        self.ranked.first()
    }

    /// The best grasp for `hand`.
    pub fn best_for(&self, hand: Hand) -> Option<&RankedGrasp> {
        self.ranked.iter().find(|g| g.hand == hand)
    }

    /// Why nothing is feasible: the count of each reason (`"12 unreachable, 6 fingers
    /// pointing up"`).
    pub fn why_none(&self) -> String {
        let mut counts: Vec<(String, usize)> = Vec::new();
        for r in &self.rejected {
            let key = match &r.reason {
                Rejection::TooSmall { .. } => "object too small for the hand".to_owned(),
                Rejection::TooLarge { .. } => "object too wide for the hand".to_owned(),
                Rejection::Unreachable { .. } => "unreachable".to_owned(),
                Rejection::HitsObstacle(_) => "hand hits another object".to_owned(),
                other => other.to_string(),
            };
            match counts.iter_mut().find(|(k, _)| *k == key) {
                Some((_, n)) => *n += 1,
                None => counts.push((key, 1)),
            }
        }
        if counts.is_empty() {
            return "no candidate".to_owned();
        }
        counts
            .iter()
            .map(|(k, n)| format!("{n} {k}"))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The raw cardinal-point hand poses of `sq` for `hand` after its transform (the
/// original's `get_raw_grasp_poses`), unchecked.
///
/// # Errors
/// [`GraspError`] for a bad shape or settings.
pub fn raw_grasp_poses(
    sq: &Superquadric,
    hand: Hand,
    settings: &GraspSettings,
) -> Result<Vec<Pose>, GraspError> {
    settings.validate()?;
    check_shape(sq)?;
    let t = settings.hand(hand).transform().expect("validated");
    let steps = cardinal_steps(
        sq,
        settings.nb_cardinal_levels,
        settings.roundness_threshold,
    );
    Ok(raw_candidates(sq, steps)
        .iter()
        .map(|c| c.pose * t)
        .collect())
}

/// The mean distance of the free joints of `chain` at `q` from their nearest limits, each
/// as a share of half the joint's range.
fn limit_margin(chain: &Chain, q: &[f64]) -> f64 {
    let margins: Vec<f64> = chain
        .joints()
        .iter()
        .zip(chain.free())
        .zip(q)
        .filter(|((_, free), _)| **free)
        .map(|((j, _), v)| {
            let half = 0.5 * (j.max - j.min);
            if half > 0.0 {
                ((v - j.min).min(j.max - v) / half).clamp(0.0, 1.0)
            } else {
                0.0
            }
        })
        .collect();
    margins.iter().sum::<f64>() / margins.len().max(1) as f64
}

fn check_shape(sq: &Superquadric) -> Result<(), GraspError> {
    if !sq.is_finite() {
        return Err(GraspError::Shape("a number is NaN or infinite".into()));
    }
    if sq.axes.iter().any(|a| *a <= 0.0) {
        return Err(GraspError::Shape(format!(
            "semi-axes must be positive: {:?}",
            sq.axes
        )));
    }
    if !(sq.e1 > 0.0 && sq.e2 > 0.0) {
        return Err(GraspError::Shape("exponents must be positive".into()));
    }
    Ok(())
}

/// Plans the grasp of `sq` with the `arms` given (one or both), keeping clear of the
/// table at `table_z` and of the `neighbours`' superquadrics.
///
/// Every candidate that passes the size, orientation and collision checks has its IK
/// solved, all of them (both arms) in one parallel batch; those the arm reaches within
/// `position_error_threshold` are ranked by cost, both hands together, so the best picks
/// the arm.
///
/// # Errors
/// [`GraspError`] for a bad shape, table height or settings; an object nothing can grasp
/// is a plan with no ranked grasp and [`GraspPlan::why_none`].
pub fn plan(
    sq: &Superquadric,
    table_z: f64,
    neighbours: &[Superquadric],
    arms: &[Arm],
    settings: &GraspSettings,
) -> Result<GraspPlan, GraspError> {
    let start = Instant::now();
    settings.validate()?;
    check_shape(sq)?;
    if !table_z.is_finite() {
        return Err(GraspError::Table);
    }
    let obstacles = Obstacles::new(table_z, neighbours);
    let steps = cardinal_steps(
        sq,
        settings.nb_cardinal_levels,
        settings.roundness_threshold,
    );
    let raw = raw_candidates(sq, steps);
    let mut rejected = Vec::new();
    // (arm index, approach, step, pose, lift, extent) of the candidates the IK must judge.
    let mut pending = Vec::new();
    for (a, arm) in arms.iter().enumerate() {
        let geometry = settings.hand(arm.hand);
        let t = geometry.transform().expect("validated");
        for c in &raw {
            let pose = c.pose * t;
            let reject = |pose, reason| RejectedGrasp {
                hand: arm.hand,
                approach: c.approach,
                step_deg: c.step.to_degrees(),
                pose,
                reason,
            };
            let extent = extent_along(&c.pose, sq);
            if let Err(reason) = check_size(
                &extent,
                &settings.min_object_size,
                &settings.max_object_size,
            )
            .and_then(|()| check_orientation(&pose, arm.hand.sign()))
            {
                rejected.push(reject(pose, reason));
                continue;
            }
            let lift = obstacles.table_lift(&pose, geometry, settings.obstacle_safety_distance);
            let pose = Translation3::new(0.0, 0.0, lift) * pose;
            if let Some(i) = obstacles.hit(&pose, geometry) {
                rejected.push(reject(pose, Rejection::HitsObstacle(i)));
                continue;
            }
            pending.push((a, c.approach, c.step, pose, lift, extent));
        }
    }
    let options: Vec<IkOptions> = arms
        .iter()
        .map(|a| settings.ik_options(a.chain.len()))
        .collect();
    let solved = pending
        .par_iter()
        .map(|(a, _, _, pose, ..)| {
            let arm = &arms[*a];
            solve(&arm.chain, &Target::Pose(*pose), &arm.q0, &options[*a])
        })
        .collect::<Vec<_>>();
    let mut ranked = Vec::new();
    for ((a, approach, step, pose, lift, extent), solution) in pending.into_iter().zip(solved) {
        let s = solution?;
        let hand = arms[a].hand;
        if s.pos_err >= settings.position_error_threshold {
            rejected.push(RejectedGrasp {
                hand,
                approach,
                step_deg: step.to_degrees(),
                pose,
                reason: Rejection::Unreachable { pos_err: s.pos_err },
            });
            continue;
        }
        let max_extent = extent.iter().copied().fold(0.0, f64::max);
        let limit_margin = limit_margin(&arms[a].chain, &s.q);
        let cost_orientation = s.ori_err / std::f64::consts::PI;
        let cost_width = 1.0 - extent[1] / max_extent;
        ranked.push(RankedGrasp {
            hand,
            approach,
            step_deg: step.to_degrees(),
            pose,
            lift,
            extent,
            q: s.q,
            pos_err: s.pos_err,
            ori_err: s.ori_err,
            cost_orientation,
            cost_width,
            cost: settings.w * cost_orientation + (1.0 - settings.w) * cost_width,
            limit_margin,
        });
    }
    ranked.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    if let Some(best_cost) = ranked.first().map(|g| g.cost) {
        let tied = ranked
            .iter()
            .take_while(|g| g.cost <= best_cost + settings.tie_tolerance)
            .count();
        let side = if sq.centre.y >= 0.0 {
            Hand::Right
        } else {
            Hand::Left
        };
        let pick = (0..tied)
            .max_by(|&i, &j| {
                let (a, b) = (&ranked[i], &ranked[j]);
                (a.hand == side)
                    .cmp(&(b.hand == side))
                    .then(a.limit_margin.total_cmp(&b.limit_margin))
            })
            .unwrap_or(0);
        let chosen = ranked.remove(pick);
        ranked.insert(0, chosen);
    }
    Ok(GraspPlan {
        ranked,
        rejected,
        time_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

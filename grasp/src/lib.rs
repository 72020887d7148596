//! # iolite-grasp
//!
//! Grasp planning on a superquadric, after robotology/cardinal-points-grasp: candidate hand
//! poses on the object's cardinal points, checked and ranked, for either of iCub's hands.
//!
//! 1. [`candidate`]: for each cardinal direction about the object's z (4 by default, more
//!    for round objects), a pose on the top, one on the bottom and four hand rolls on the
//!    side (the direction projected radially onto the surface); the object's extent along
//!    the hand's axes must fit the hand ([`GraspSettings::min_object_size`],
//!    [`GraspSettings::max_object_size`]).
//! 2. [`hand`]: each hand's transform (1 cm back, 38 deg of wrist pitch for the right hand)
//!    turns a candidate into the pose asked for; the thumb may not point down, the palm not
//!    up, the fingers not up.
//! 3. [`collision`]: the hand's box is raised clear of the table and checked against the
//!    other objects' superquadrics, with parry3d.
//! 4. [`planner`]: every surviving candidate of both arms is solved by the IK in one
//!    parallel batch (rayon, in process: no RPC per candidate); those reached within
//!    [`GraspSettings::position_error_threshold`] are ranked by
//!    `w * orientation error / pi + (1 - w) * (1 - extent_y / max extent)`, both hands
//!    together, so the best one picks the arm.
//!
//! The original's cost uses `|sin|` of the orientation error, which scores a half-turn error
//! as none; the angle over pi used here keeps it the worst.
//!
//! ```
//! use iolite_grasp::{Arm, GraspSettings, Hand, plan};
//! use iolite_superquadric::Superquadric;
//! use nalgebra::Vector3;
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // A can (6 cm wide, 10 cm high) on a table at z = -0.15, in front of the right arm.
//! let can = Superquadric::upright(Vector3::new(-0.30, 0.12, -0.10), 0.0, [0.03, 0.03, 0.05], 0.2, 1.0);
//! let arms = [Arm::icub(Hand::Right, "v2".parse()?, false)?, Arm::icub(Hand::Left, "v2".parse()?, false)?];
//! let plan = plan(&can, -0.15, &[], &arms, &GraspSettings::default())?;
//! let best = plan.best().expect("the can is reachable");
//! assert_eq!(best.hand, Hand::Right);
//! assert!(best.pos_err < 0.01);
//! # Ok(())
//! # }
//! ```

pub mod candidate;
pub mod collision;
pub mod hand;
pub mod planner;

pub use candidate::{Approach, Rejection};
pub use collision::Obstacles;
pub use hand::{Hand, HandGeometry};
pub use planner::{
    Arm, GraspError, GraspPlan, GraspSettings, RankedGrasp, RejectedGrasp, plan, raw_grasp_poses,
};

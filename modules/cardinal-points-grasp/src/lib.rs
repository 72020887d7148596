//! # cardinal-points-grasp
//!
//! robotology/cardinal-points-grasp (`graspProcessor`) as an iolite module: given an
//! object's superquadric (find-superquadric's 9 numbers), it plans grasps for either or both
//! hands with [`iolite_grasp`] (candidates on the cardinal points, hand-box checks against
//! the table and the other objects, IK of every candidate of both arms in one parallel batch
//! in process) and answers with the ranked poses and the chosen one. [`rpc`] parses the
//! words, [`module`] serves them.

pub mod module;
pub mod rpc;

pub use module::{GraspModule, GraspModuleSettings};

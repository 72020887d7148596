//! # iolite-robots
//!
//! iCub's kinematics as data and code: the DH tables of iKin (`robots/icub/*.ron`, embedded),
//! one chain type for DH tables and URDF files, forward kinematics and analytic geometric
//! Jacobians ([`Chain`]).
//!
//! ```
//! use iolite_robots::{Part, icub_chain};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let arm = icub_chain(Part::RightArm, "v2".parse()?)?;
//! let q = [0.0_f64; 10];
//! let (pose, jacobian) = arm.jacobian(&q)?;
//! assert_eq!(jacobian.ncols(), 10);
//! assert!((pose.translation.vector.z - -0.180780).abs() < 1e-6);
//! # Ok(())
//! # }
//! ```
//!
//! Units are SI (metres, radians); degrees appear only in the DH files (as in iKin's tables)
//! and in [`eye_joints`], which takes encoder readings. The crate has no features.

pub mod chain;
pub mod dh;
pub mod gaze;
pub mod ik;
pub mod kinematics;
pub mod math;
pub mod model;
pub mod urdf;

pub use chain::{Chain, ChainError, Joint};
pub use dh::{DhLink, DhTable};
pub use gaze::{GazeError, GazeLimits, GazeSolution, Head, fixation_of, ray_midpoint};
pub use ik::{IkError, IkOptions, IkSolution, LinearConstraint, RestPosture, Target};
pub use kinematics::{Kinematics, KinematicsError, find_robot_urdf, model_folders};
pub use model::{
    ModelError, Part, Version, eye_joints, icub_chain, icub_table, parse_table, torso_chain_order,
};
pub use urdf::{UrdfError, chain_from_urdf, chain_from_urdf_file, icub_urdf};

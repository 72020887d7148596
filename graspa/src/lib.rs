//! # iolite-graspa
//!
//! GRASPA 1.0, the grasping benchmark of Bottarel et al. (RA-L 2020; thesis "Where's my
//! mesh?", ch. 4), in Rust: it separates a grasp planner's failures from the robot's.
//!
//! - [`scene`], [`benchmark`]: GRASPA's scene files and the benchmark's own layouts and pose
//!   sets, built in.
//! - [`board`]: the board's six regions and its placement in the robot's root frame.
//! - [`reaching`]: the reached-pose rule of the reachability (S0) and camera-calibration (S1)
//!   tests, and the IK's prediction of a pose set.
//! - [`experiment`]: a robot's results in the GRASPA-test folder layout.
//! - [`score`]: the scores S0-S6, the object score S_k and the layout score S_L.
//! - [`quality`]: grasp quality S3 computed from a hand model closed on the object's mesh.
//! - [`planner`]: the interface a grasp planner implements to take part in the virtual run.
//! - [`picture`]: the top views of the board, drawn with plotters.

pub mod benchmark;
pub mod board;
mod error;
pub mod experiment;
pub mod picture;
pub mod planner;
pub mod quality;
pub mod reaching;
pub mod reference;
pub mod scene;
pub mod score;

pub use error::GraspaError;

//! # cartesian-solver
//!
//! iKinCartesianSolver for one iCub arm (3 torso + 7 arm joints): `askForPose` in iKin's wire
//! form over RPC, a batch form for ranking many candidates at once, and the get/set words of
//! the solver's settings. The IK itself is [`iolite_robots::ik`]; [`solver`] holds the state
//! and the wire conversions (degrees on the wire, radians inside), [`rpc`] parses the words
//! and [`module`] adapts it to the module runtime.

pub mod module;
pub mod rpc;
pub mod solver;

pub use module::{SolverModule, SolverSettings};

//! # gaze-ctrl
//!
//! iKinGazeCtrl's geometry as an iolite module, for a robot or a recording: it reads the head
//! and torso encoders, publishes the fixation point and the joint state, and answers the
//! gaze controller's RPC queries (eye and head poses, 2D/3D projections, the angles that
//! fixate a point). It moves no motor: `look` publishes the angles that fixate the target on
//! `<name>/qd:o` for whoever drives the head.
//!
//! The geometry is [`iolite_robots::Head`]; this crate only adapts it ([`module`]) and parses
//! the RPC words ([`rpc`]).

pub mod module;
pub mod rpc;

pub use module::{GazeModule, GazeSettings};

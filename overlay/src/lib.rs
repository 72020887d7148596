//! # iolite-overlay
//!
//! Pictures of what the pipeline found, drawn over the left camera image:
//!
//! - [`labels`]: segmentation labels, tinted and outlined in one colour per blob;
//! - [`grasps`]: superquadric wireframes, grasp candidates (reachable and rejected) and the
//!   chosen hand frame, projected through any camera model the caller gives (a closure from
//!   a root-frame point to a pixel).

pub mod grasps;
pub mod labels;

pub use grasps::{GraspPicture, Projection};
pub use labels::{draw_outlines, tinted_labels};

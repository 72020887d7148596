//! # sfm
//!
//! iCub's SFM (robotology/stereo-vision) as an iolite module. For every stereo frame (both
//! images and the head and torso encoders read when they were taken, as `data-player` or a
//! camera bridge sends them) it
//!
//! 1. checks that the two images were taken together (a pair further apart than
//!    `max_pair_dt` is dropped and counted);
//! 2. computes both eye poses from the encoders of that frame (not from the encoders of
//!    "now", the cause of SFM's errors while the head moves), or the right one from a
//!    calibrated `[STEREO_DISPARITY]` extrinsics turned by the eye angles, as SFM does;
//! 3. rectifies both images, reusing the maps while the eyes do not move relative to each
//!    other ([`iolite_calib::RectifyCache`]);
//! 4. matches them ([`iolite_stereo::Matcher`]: census, 8-path SGM, sub-pixel, left-right
//!    check, speckle filter);
//! 5. publishes the disparity (`<name>/disp:o`, float32, rectified left geometry, `+inf`
//!    where invalid) and the point cloud in the root frame (`<name>/cloud:o`, coloured from
//!    the left image), both stamped with the frame's capture envelope;
//!
//! and answers SFM's RPC words on `<name>/rpc` from the last frame ([`rpc`],
//! [`reconstruction`]).

pub mod module;
pub mod pipeline;
pub mod recalibrate;
pub mod reconstruction;
pub mod rpc;

pub use module::{SfmModule, SfmSettings};
pub use pipeline::{Outcome, SfmModuleError, SfmStats, StereoPipeline, camera_view};
pub use reconstruction::{CameraFrame, Reconstruction};

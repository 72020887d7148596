//! # data-player
//!
//! Replays a yarpdataplayer / yarpdatadumper folder on iolite ports, as `yarpdataplayer`
//! does: each part on the port it was recorded from, at the recorded timing (scaled by
//! `speed`), with the frame index as sequence number and the recorded time as stamp. Left
//! and right images and the head and torso encoders are also paired by stamp into stereo
//! frames on `<name>/stereo:o`, so eye poses can be computed for the instant of capture.
//!
//! [`playback`] is the replay clock and [`pairing`] the stereo pairing, both without ports;
//! [`module`] adapts them to the module runtime.

pub mod module;
pub mod pairing;
pub mod playback;

pub use module::{PlayerError, PlayerModule, PlayerSettings};

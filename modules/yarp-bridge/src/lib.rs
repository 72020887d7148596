//! # iolite-yarp-bridge
//!
//! The `yarp-bridge` module: a robot's YARP network seen from iolite and iolite seen from
//! YARP. Cameras and encoders come in as iolite ports (and as `sfm`'s stereo frames), iolite
//! results go out as YARP ports, RPC works both ways, and grasps reach the control boards.
//! The protocol is [`iolite_yarp`]'s; each link runs on a thread of its own and reconnects
//! by itself.

pub mod convert;
pub mod image_sink;
pub mod links;
pub mod module;
pub mod motion;
pub mod stereo;

pub use module::{BridgeModule, BridgeSettings};
pub use motion::MotionSettings;
pub use stereo::StereoImport;

//! # iol-manager
//!
//! IOL's `iolStateMachineHandler` as an iolite module, the one a user talks to: it learns
//! object names (`this <name> u v`), finds named objects in the current frame, and grasps
//! them by asking the other modules, each over its port:
//!
//! 1. the newest frame whose left image, segmentation labels and `sfm` cloud all arrived
//!    (paired by their envelopes);
//! 2. the object's blob, named by [`classifier`] (colour and texture histograms, nearest
//!    neighbour over what it was taught);
//! 3. its partial cloud: the `sfm` points that project into the blob, and the table's height
//!    under it (a RANSAC plane of the whole cloud);
//! 4. its superquadric from `find-superquadric` (`fit (table z) ...` on
//!    `/find-superquadric/points:rpc`), resting on that table;
//! 5. the ranked grasps from `cardinal-points-grasp` (`get_ranked_grasps` on
//!    `/graspProcessor/cmd:rpc`);
//! 6. the joints from the chosen arm's `cartesian-solver` (`askForPose`), and the error of the
//!    pose it reaches;
//! 7. the names and positions kept in `memory` (objectsPropertiesCollector's words).
//!
//! Each stage's time and the capture stamp of the frame used are logged and answered.
//! [`frames`] pairs the inputs, [`module`] serves the words.

pub mod classifier;
pub mod frames;
pub mod module;

pub use module::{ManagerModule, ManagerSettings};

//! # iolite-sim
//!
//! Synthetic iCub stereo frames with exact ground truth (label and depth images), for testing
//! the pipeline without a robot.
//!
//! - [`scene`]: the RON scene format ([`Scene`]): table, objects (superquadrics or STL
//!   meshes, in millimetres by default), robot version and head encoders or a point to
//!   fixate, image size, frames, noise, exposure, head motion. Loading reports
//!   `path:line:col`; bad values are errors, never panics.
//! - [`World`]: a scene made ready to render: meshes loaded (parry3d BVH), objects resting on
//!   the table, head encoders from the gaze solver of `iolite-robots`, intrinsics of
//!   `iolite-calib`.
//! - [`shapes`]: ray intersection with superquadrics, meshes and the table top.
//! - [`texture`]: deterministic procedural textures (wood, fabric, printed, plain).
//! - [`render`]: ray casting through the eye cameras ([`render_eye`], [`render_stereo`],
//!   [`render_frames`]), rows and frames in parallel, deterministic for a given seed.
//!
//! Frames: the iCub root frame (x backward, y right, z up); the table is at negative x, its
//! top at [`scene::DEFAULT_TABLE_Z`] (-0.15 m) unless the scene says otherwise. Labels: 0 for
//! background and table, `i + 1` for object `i`. Pixel `(i, j)` is the ray through the pixel
//! coordinates `(i, j)` (integer coordinates are pixel centres, as in OpenCV).
//!
//! ```
//! use iolite_sim::{Eye, Object, Scene, Shape, World, render_eye};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let scene = Scene {
//!     objects: vec![Object {
//!         name: "ball".into(),
//!         shape: Shape::Superquadric { size: [0.03, 0.03, 0.03], exponents: [1.0, 1.0] },
//!         position: [-0.35, 0.0],
//!         ..Object::default()
//!     }],
//!     ..Scene::default()
//! };
//! let world = World::new(scene, std::path::Path::new("."))?;
//! let (left, _right) = world.frame_views(0)?;
//! let image = render_eye(&world, &left, Eye::Left, 0);
//! let ball = image.labels.iter().filter(|&&l| l == 1).count();
//! assert!(ball > 100, "the ball covers {ball} pixels");
//! # Ok(())
//! # }
//! ```
//!
//! The crate has no features.

#![warn(missing_docs)]

pub mod render;
pub mod scene;
pub mod shapes;
pub mod texture;
pub mod world;

pub use render::{Eye, EyeImage, StereoFrame, render_eye, render_frames, render_stereo};
pub use scene::{
    HeadMotion, ImageSize, Light, Object, Robot, Scene, SceneError, Shape, Table, Texture,
};
pub use shapes::{Hit, Mesh, MeshError, Ray, Superquadric};
pub use world::{Geometry, Placed, SceneHit, View, World};

//! # find-superquadric
//!
//! robotology/find-superquadric as an iolite module: an object's partial point cloud (root
//! frame) in, its table-constrained superquadric out, in the original's reply form
//! `cx cy cz yaw_deg sx sy sz e1 e2`. [`find()`] is the whole job (pre-processing, then the
//! fit of [`iolite_superquadric`]), shared with `iolite fit-superquadric`; [`module`] serves
//! it on RPC and on ports.

pub mod find;
pub mod module;

pub use find::{FindError, FindSettings, Found, Model, find};
pub use module::{FindSuperquadricModule, FindSuperquadricSettings};

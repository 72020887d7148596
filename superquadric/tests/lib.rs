//! Integration tests of iolite-superquadric: fits of synthetic partial views with known
//! answers, the iCub clouds shipped with find-superquadric, errors and cloud files.

mod cloud_files;
mod errors;
mod icub_clouds;
mod posed;
mod synthetic_views;

use nalgebra::Point3;

/// The camera of every synthetic view: the iCub head, about 30 cm above the root frame
/// origin (root frame: x backward, y right, z up; the table lies at negative x).
pub fn camera() -> Point3<f64> {
    Point3::new(0.0, 0.0, 0.3)
}

/// The table height of the synthetic scenes (m).
pub const TABLE_Z: f64 = -0.15;

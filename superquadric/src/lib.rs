//! # iolite-superquadric
//!
//! Superquadrics fitted to partial, single-view point clouds: the job of
//! robotology/find-superquadric, done by Levenberg-Marquardt with analytic Jacobians
//! instead of IPOPT with L-BFGS, with several yaw starts, a table height that can be given,
//! and errors instead of NaN.
//!
//! - [`Superquadric`]: the model (centre, yaw, semi-axes, exponents `e1` vertical and
//!   `e2` horizontal, optionally a full orientation), its inside-outside function, radial
//!   distance, surface samples, lowest point, volume and find-superquadric's reply text.
//! - [`preprocess`](mod@preprocess): table removal, DBSCAN on a k-d tree keeping the
//!   largest cluster, seeded random sampling, with a count of what each step dropped.
//! - [`fit`](mod@fit): [`fit_upright`], the 9-parameter table-constrained fit, and
//!   [`fit_posed`], the 11-parameter 6D-pose fit for objects that are not upright.
//! - [`cloud_file`]: find-superquadric's `x y z [r g b [a]]` text files and PLY files.
//! - [`synthetic`]: the visible half of a known superquadric as a camera sees it, with
//!   noise and outliers, for tests and benchmarks.
//!
//! ```
//! use iolite_superquadric::{FitOptions, PreprocessOptions, Superquadric, fit_upright, preprocess, synthetic};
//! use nalgebra::{Point3, Vector3};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // A 6 x 8 x 12 cm box on a table at z = -0.15, seen from the iCub's head.
//! let truth = Superquadric::upright(Vector3::new(-0.35, 0.02, -0.09), 0.4, [0.03, 0.04, 0.06], 0.1, 0.1);
//! let cloud = synthetic::partial_cloud(&truth, 1000, 0.001, 0.02, 1, Point3::new(0.0, 0.0, 0.3));
//!
//! let options = PreprocessOptions::default();
//! let kept = preprocess(&cloud, Some(-0.15), &options)?;
//! assert!(kept.report.outliers >= 15, "most of the 20 outliers are dropped");
//!
//! let fit = fit_upright(&kept.points, Some(-0.15), &FitOptions::default())?;
//! let sq = fit.superquadric;
//! assert!((sq.centre - truth.centre).norm() < 0.005);
//! assert!(fit.rms_radial_distance < 0.002);
//! assert!(sq.bottom_z() >= -0.15 - 1e-9);
//! println!("{}", sq.to_original_reply());
//! # Ok(())
//! # }
//! ```

#![warn(missing_docs)]

pub mod cloud_file;
mod cloud_stats;
mod dbscan;
pub mod fit;
mod in_out;
mod lm;
mod posed;
pub mod preprocess;
mod residual;
mod special;
mod superquadric;
pub mod synthetic;
mod upright;

pub use cloud_file::{
    Cloud, CloudError, CloudFileError, read_cloud, read_cloud_file, read_ply, read_text,
};
pub use dbscan::largest_cluster;
pub use fit::{Degeneracy, Fit, FitError, FitOptions, estimate_table_z, fit_posed, fit_upright};
pub use preprocess::{
    Dbscan, PreprocessError, PreprocessOptions, PreprocessReport, Preprocessed, Step, preprocess,
};
pub use residual::Residual;
pub use superquadric::Superquadric;

//! Grasp quality S3, computed: a hand model closed on an object mesh, the grasp wrench space
//! of its contacts and the largest origin-centred ball in it.
//!
//! # The pieces
//!
//! - [`HandModel`]: a palm box and fingers (capsules or boxes) that slide or turn about one
//!   joint, read from RON ([`HandModel::from_file`], [`HandModel::builtin`]: `parallel-jaw`,
//!   `icub`; see `graspa/hands/README.md`).
//! - [`ObjectModel`]: the mesh, its centre of mass and length scale, and its object wrench
//!   space (OWS), computed once per object.
//! - [`close_hand`]: every finger moves until its first contact (parry3d shape casts); the
//!   contacts carry the object's inward surface normal.
//! - [`grasp_quality`]: the epsilon quality of a set of contacts: the radius of the largest
//!   origin-centred ball in the grasp wrench space (GWS, the hull of the union of the contact
//!   wrenches, torques about the centre of mass divided by the length scale) over the same
//!   radius for the OWS; 0 without force closure. See the `wrench` notes on [`QualityOptions`]
//!   and [`ContactModel`].
//! - [`perturbed_quality`]: the GRASPA protocol, averaging over perturbed hand poses.
//!
//! # The reference protocol (GRASPA's `compute-grasp-quality`)
//!
//! Read from hsp-iit/GRASPA-benchmark `src/compute-grasp-quality/` (the writer of the
//! `<ComputedQuality>` records is `showSceneWindow.cpp`; `cgq.cpp` is an older variant with
//! 500 samples) and Simox's `GraspEvaluationPoseUncertainty` and
//! `GraspQualityMeasureWrenchSpace`:
//!
//! - the quality measure is GraspStudio's wrench space measure with its defaults: unit force,
//!   friction coefficient 0.35, 8 cone samples; quality = GWS minimal facet offset over OWS
//!   minimal facet offset;
//! - after closing the hand at the grasp pose, the pose is perturbed `num_samples = 10` times
//!   (`max_pos_delta = 10` mm, `max_ori_delta = 10` deg, normal distribution): each of x, y, z,
//!   roll, pitch, yaw gets `N(0, 0.5)` times the delta, i.e. a standard deviation of **5 mm and
//!   5 deg**, applied to the object about the grasp centre (the mean of the contact points) with
//!   the hand kept still;
//! - for each perturbed pose the hand is opened; if it then collides with the object the
//!   sample is an "initial collision" with quality 0 and no force closure; else the hand is
//!   closed and the quality measured;
//! - `quality_collision_free` = GraspStudio's `avgQuality`: the mean quality over the
//!   collision-free samples only (0 if there are none);
//!   `quality_overall` = `avgQualityCol`: the sum over the collision-free samples divided by
//!   all samples, i.e. colliding samples count as 0. Hence `collision_free >= overall`.
//!   GRASPA's `scores_evaluation.py` uses `quality_collision_free` for S3;
//! - with no contact at the nominal pose, Simox generates no samples and both averages are 0.
//!
//! Differences here: the GWS ball is centred at the origin (Simox measures facet distances
//! from the qhull centre of the hull); the perturbation is applied as the equivalent inverse
//! transform of the hand in the object frame; the RNG is seeded ([`PerturbationOptions::seed`]);
//! the samples are evaluated in parallel (rayon). `showSceneWindow.cpp` also first backs the
//! hand off along a fixed approach offset until it is collision free; that is grasp-pose
//! preprocessing and is not done here.
//!
//! # Example
//!
//! ```
//! # fn main() -> Result<(), iolite_graspa::quality::QualityError> {
//! use iolite_graspa::quality::{Contact, ContactModel, ObjectModel, QualityOptions, grasp_quality};
//! use iolite_robots::math::{Point3, Vector3};
//!
//! // A 4 cm cube squeezed at the centres of two opposite faces.
//! let cube = ObjectModel::cuboid([0.02, 0.02, 0.02])?;
//! let contacts = [
//!     Contact::new(Point3::new(0.02, 0.0, 0.0), -Vector3::x()),
//!     Contact::new(Point3::new(-0.02, 0.0, 0.0), Vector3::x()),
//! ];
//! // Point contacts cannot resist a torque about the line through them...
//! let pcwf = grasp_quality(&cube, &contacts, &QualityOptions::default());
//! assert_eq!(pcwf.quality, 0.0);
//! // ...soft fingers can.
//! let soft = QualityOptions { model: ContactModel::SoftFinger, ..QualityOptions::default() };
//! assert!(grasp_quality(&cube, &contacts, &soft).quality > 0.0);
//! # Ok(())
//! # }
//! ```

mod closing;
mod hand;
mod hull;
mod object;
mod wrench;

use std::path::PathBuf;

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

pub use closing::{Closure, FingerClosure, backed_off, close_hand, hand_collides};
pub use hand::{BoxShape, ContactSampling, Finger, FingerShape, HandModel, Motion};
pub use hull::HullError;
pub use object::{ObjectModel, OwsOptions};
pub use wrench::{Contact, ContactModel, QualityOptions, QualityResult, ZeroQuality};

use iolite_robots::math::{Point3, Pose, Rotation, Vector3};

/// Why a quality could not be computed at all.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum QualityError {
    /// A file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A hand file is not a hand model (the error carries line and column).
    #[error("{}{source}", path.as_ref().map(|p| format!("{}:", p.display())).unwrap_or_default())]
    HandParse {
        /// The file, when it came from one.
        path: Option<PathBuf>,
        /// The RON error.
        source: Box<ron::error::SpannedError>,
    },
    /// A hand model has an unusable value.
    #[error("invalid hand model: {0}")]
    InvalidHand(String),
    /// No built-in hand has this name.
    #[error("no built-in hand {0:?} (known: parallel-jaw, icub)")]
    UnknownHand(String),
    /// The STL mesh could not be read.
    #[error("mesh: {0}")]
    Mesh(#[source] iolite_sim::MeshError),
    /// The object mesh is unusable.
    #[error("object: {0}")]
    Object(&'static str),
    /// A pose has NaN or infinite entries.
    #[error("the hand pose is not finite")]
    NonFinitePose,
    /// parry3d refused a query or the triangles.
    #[error("geometry: {0}")]
    Geometry(String),
}

/// The quality of `contacts` on `object` (see [`QualityResult`]); never fails: unusable input
/// gives quality 0 with a [`ZeroQuality`] reason.
///
/// # Example
/// See the [module documentation](self).
pub fn grasp_quality(
    object: &ObjectModel,
    contacts: &[Contact],
    options: &QualityOptions,
) -> QualityResult {
    wrench::quality_of(
        contacts,
        &object.centre(),
        object.length_scale(),
        object.ows_radius(),
        options,
    )
}

/// How grasp poses are perturbed (GRASPA's defaults, see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerturbationOptions {
    /// Number of perturbed poses (GRASPA: 10).
    pub samples: usize,
    /// Standard deviation of each translation component (m; GRASPA: 0.005).
    pub position_std: f64,
    /// Standard deviation of each roll, pitch, yaw angle (rad; GRASPA: 5 deg).
    pub orientation_std: f64,
    /// Seed of the perturbations.
    pub seed: u64,
}

impl Default for PerturbationOptions {
    fn default() -> Self {
        Self {
            samples: 10,
            position_std: 0.005,
            orientation_std: 5f64.to_radians(),
            seed: 0,
        }
    }
}

/// One perturbed pose and what it gave.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerturbationSample {
    /// The perturbed hand pose (object frame).
    pub pose: Pose,
    /// Whether the open hand collided with the object there (quality 0, left out of the
    /// collision-free average).
    pub initial_collision: bool,
    /// The quality there (0 when colliding).
    pub quality: f64,
    /// Whether the grasp there is force closure.
    pub force_closure: bool,
}

/// The quality of a grasp averaged over perturbed poses, GRASPA's two averages.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PerturbedQuality {
    /// Mean quality over the collision-free samples (GRASPA's `quality_collision_free`, used
    /// for S3); 0 when there are none.
    pub collision_free: f64,
    /// Mean quality over all samples, colliding ones counted as 0 (`quality_overall`).
    pub overall: f64,
    /// Share of the collision-free samples in force closure.
    pub force_closure_rate: f64,
    /// Samples whose open hand collided.
    pub colliding: usize,
    /// The closure at the unperturbed pose.
    pub nominal_closure: Closure,
    /// The quality at the unperturbed pose.
    pub nominal: QualityResult,
    /// Every sample, in generation order.
    pub samples: Vec<PerturbationSample>,
}

/// A standard normal deviate (Box-Muller).
fn normal(rng: &mut StdRng) -> f64 {
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// The perturbed hand poses: the object moved by `(d, R(rpy))` about `centre`, so the hand
/// relative to it is the inverse of that move times `pose`.
fn perturbed_poses(pose: &Pose, centre: &Point3, options: &PerturbationOptions) -> Vec<Pose> {
    let mut rng = StdRng::seed_from_u64(options.seed);
    (0..options.samples)
        .map(|_| {
            let d = Vector3::from_fn(|_, _| options.position_std * normal(&mut rng));
            let (r, p, y) = (
                options.orientation_std * normal(&mut rng),
                options.orientation_std * normal(&mut rng),
                options.orientation_std * normal(&mut rng),
            );
            let rot = Rotation::from_euler_angles(r, p, y);
            let moved = Pose::from_parts((centre.coords + d).into(), rot)
                * Pose::translation(-centre.x, -centre.y, -centre.z);
            moved.inverse() * pose
        })
        .collect()
}

/// GRASPA's S3 for one grasp: `hand` closed at `pose` (hand frame in the object frame, m),
/// then at `perturbation.samples` perturbed poses about the contact centre; the two averages
/// as the reference computes them (see the module documentation).
///
/// # Errors
/// [`QualityError::NonFinitePose`] for a NaN or infinite pose or perturbation;
/// [`QualityError::Geometry`] when parry3d fails a query.
pub fn perturbed_quality(
    hand: &HandModel,
    object: &ObjectModel,
    pose: &Pose,
    perturbation: &PerturbationOptions,
    options: &QualityOptions,
) -> Result<PerturbedQuality, QualityError> {
    let nominal_closure = close_hand(hand, object, pose)?;
    let nominal = grasp_quality(object, &nominal_closure.contacts, options);
    let Some(centre) = nominal_closure.contact_centre() else {
        // Simox generates no poses without contacts: both averages are 0.
        return Ok(PerturbedQuality {
            collision_free: 0.0,
            overall: 0.0,
            force_closure_rate: 0.0,
            colliding: 0,
            nominal_closure,
            nominal,
            samples: Vec::new(),
        });
    };
    if !(perturbation.position_std.is_finite() && perturbation.orientation_std.is_finite()) {
        return Err(QualityError::NonFinitePose);
    }
    let poses = perturbed_poses(pose, &centre, perturbation);
    let samples = poses
        .into_par_iter()
        .map(|p| {
            if hand_collides(hand, object, &p)? {
                return Ok(PerturbationSample {
                    pose: p,
                    initial_collision: true,
                    quality: 0.0,
                    force_closure: false,
                });
            }
            let closure = closing::close(hand, object, &p, false)?;
            let q = grasp_quality(object, &closure.contacts, options);
            Ok(PerturbationSample {
                pose: p,
                initial_collision: false,
                quality: q.quality,
                force_closure: q.force_closure,
            })
        })
        .collect::<Result<Vec<_>, QualityError>>()?;
    let free: Vec<&PerturbationSample> = samples.iter().filter(|s| !s.initial_collision).collect();
    let sum: f64 = free.iter().map(|s| s.quality).sum();
    let fc = free.iter().filter(|s| s.force_closure).count();
    let (collision_free, force_closure_rate) = if free.is_empty() {
        (0.0, 0.0)
    } else {
        (sum / free.len() as f64, fc as f64 / free.len() as f64)
    };
    let overall = if samples.is_empty() {
        0.0
    } else {
        sum / samples.len() as f64
    };
    Ok(PerturbedQuality {
        collision_free,
        overall,
        force_closure_rate,
        colliding: samples.len() - free.len(),
        nominal_closure,
        nominal,
        samples,
    })
}

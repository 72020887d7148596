//! Fitting a superquadric to a (partial) cloud: the table-constrained upright fit of
//! find-superquadric (9 parameters) and the 6D-pose fit of Vezzani et al. (11 parameters),
//! both by bounded Levenberg-Marquardt with analytic Jacobians and several starts.
//!
//! Both minimise the volume-regularised in-out cost of the thesis,
//! `sum_i w_i (sqrt(a1 a2 a3) (F(p_i)^e1 - 1))^2` (find-superquadric's cost times N; the
//! weight `w_i` is [`FitOptions::inside_penalty`] for points inside the surface and 1
//! otherwise). The upright fit keeps the bottom on or above the table, `cz - a3 >= table_z`.

use std::time::{Duration, Instant};

use nalgebra::{Point3, Rotation3, SVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::cloud_stats::{CloudStats, rotated_box};
use crate::lm::{self, LeastSquares};
use crate::posed::{self, PosedProblem, PosedState};
use crate::residual::Residual;
use crate::superquadric::Superquadric;
use crate::upright::{self, UprightProblem};

/// How to fit. `Default` holds find-superquadric's values where it has one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FitOptions {
    /// What is minimised point by point (the normal distance; [`Residual::InOut`] is
    /// find-superquadric's cost).
    pub residual: Residual,
    /// Weight of the squared residual of a point inside the surface (find-superquadric
    /// `--inside-penalty`, 1).
    pub inside_penalty: f64,
    /// Weight of a pull towards smaller semi-axes (the horizontal ones when upright; all
    /// three, at a tenth of the weight, when posed), per point, in the metric
    /// residuals' units (1e-3: about 30 um of bias on a 3 cm semi-axis the points fix). A
    /// one-sided view leaves the object's back free: without it a box or a cylinder seen
    /// from the front may stretch away from the camera at no cost; with it the fit takes
    /// the smallest object that explains the points. 0 turns it off; the thesis cost
    /// (`Residual::InOut`) has its own volume factor and ignores it.
    pub size_prior: f64,
    /// Bounds of both exponents (find-superquadric: [0.1, 1]); within (0, 2].
    pub exponent_bounds: [f64; 2],
    /// Smallest semi-axis (m, find-superquadric: 0.001). The largest is the diagonal of
    /// the cloud's bounding box.
    pub min_semi_axis: f64,
    /// How far the centre may lie outside the cloud's bounding box, as a fraction of its
    /// extent on each axis (0.25). find-superquadric confines it to the inner half of the
    /// box, which a partial view cannot satisfy: there the true centre lies at or behind
    /// the far side of the visible points.
    pub centre_margin: f64,
    /// When no table height is given, it is this quantile of the points' heights (0.01:
    /// the lowest percentile, robust to a few stray points below the object).
    pub table_quantile: f64,
    /// Starts per principal frame, with yaws spread over a quarter turn (2: the principal
    /// heading and 45 degrees from it; a quarter turn only swaps a1 and a2).
    pub yaw_starts: usize,
    /// Every start runs from both values as `e1 = e2` (clamped into the bounds; a
    /// repeated value runs once): `[1, 0.2]`, an ellipsoid as find-superquadric and a
    /// box, whose minima differ for flat-faced objects.
    pub start_exponents: [f64; 2],
    /// Levenberg-Marquardt iterations per start (200).
    pub max_iterations: usize,
    /// Iterations every start runs before only the [`FitOptions::finalists`] lowest in
    /// cost go on to convergence (8; at least [`FitOptions::max_iterations`] runs every
    /// start to convergence, as fits did before). Most starts fall into the same minimum,
    /// and after eight iterations the one that ends lowest is nearly always ahead already:
    /// on the synthetic views this picks as well as converging every start does, at about
    /// half the cost.
    pub screening_iterations: usize,
    /// Starts that go on after screening (1, and 0 counts as 1; at least the number of
    /// starts runs them all).
    pub finalists: usize,
    /// With a table height given, the superquadric rests on it (its bottom at the table, as
    /// IOL's objects stand; true), instead of only staying above it. The bottom centimetre
    /// of an object is dropped with the table and often shadowed: without this the fit
    /// floats its bottom at the lowest point seen. An estimated table is only a bound.
    pub rest_on_table: bool,
    /// A fit whose RMS radial distance exceeds this is rejected (m, 0.02: real iCub clouds
    /// of household objects fit within 5 to 18 mm).
    pub max_residual: f64,
    /// Fewest points to fit (15).
    pub min_points: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        Self {
            residual: Residual::Normal,
            inside_penalty: 1.0,
            size_prior: 1e-3,
            exponent_bounds: [0.1, 1.0],
            min_semi_axis: 0.001,
            centre_margin: 0.25,
            table_quantile: 0.01,
            yaw_starts: 2,
            start_exponents: [1.0, 0.2],
            max_iterations: 200,
            screening_iterations: 8,
            finalists: 1,
            rest_on_table: true,
            max_residual: 0.02,
            min_points: 15,
        }
    }
}

/// A fitted superquadric and how the fit went.
#[derive(Debug, Clone, PartialEq)]
pub struct Fit {
    /// The result; an upright one has its yaw folded into [-pi/4, pi/4).
    pub superquadric: Superquadric,
    /// The residual: root mean square of the points' radial distances to the surface (m).
    pub rms_radial_distance: f64,
    /// The final cost, `sum_i w_i (sqrt(a1 a2 a3) (F^e1 - 1))^2`.
    pub cost: f64,
    /// Points fitted.
    pub points_used: usize,
    /// Levenberg-Marquardt iterations of the winning start.
    pub iterations: usize,
    /// Starts tried.
    pub starts: usize,
    /// The support height used by the table constraint (m); `None` for a 6D-pose fit.
    pub table_z: Option<f64>,
    /// Wall time of the whole fit, all starts.
    pub elapsed: Duration,
}

/// Why a fit gave no superquadric.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FitError {
    /// Fewer points than [`FitOptions::min_points`].
    #[error("too few points to fit: {found}, need {needed}")]
    TooFewPoints {
        /// Points given.
        found: usize,
        /// Points needed.
        needed: usize,
    },
    /// A point has a NaN or infinite coordinate (pre-processing removes them).
    #[error("point {index} is not finite")]
    NonFinitePoint {
        /// Its index.
        index: usize,
    },
    /// The points span no volume a superquadric can be fitted to.
    #[error("degenerate cloud: {0}")]
    Degenerate(Degeneracy),
    /// The options are out of range.
    #[error("invalid fit options: {0}")]
    InvalidOptions(&'static str),
    /// Every start gave a non-finite cost.
    #[error("the fit is not finite")]
    NotFinite,
    /// The best start hit the iteration limit without meeting a stopping rule.
    #[error("the fit did not converge in {iterations} iterations")]
    DidNotConverge {
        /// Iterations run.
        iterations: usize,
    },
    /// The best fit is too far from the points.
    #[error("fit residual {residual:.4} m over the limit {limit} m")]
    ResidualTooLarge {
        /// RMS radial distance (m).
        residual: f64,
        /// [`FitOptions::max_residual`].
        limit: f64,
    },
}

/// How a cloud is degenerate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum Degeneracy {
    /// All points lie within twice the smallest semi-axis of one another.
    #[error("the points span less than twice the smallest semi-axis")]
    TooSmall,
    /// The points lie on a line.
    #[error("the points are collinear")]
    Collinear,
    /// For the upright fit: no point rises above the table.
    #[error("no point is above the table")]
    NothingAboveTable,
}

/// The table height estimated from a cloud: the `quantile` (0 to 1) of its heights;
/// `None` when `points` is empty.
pub fn estimate_table_z(points: &[Point3<f64>], quantile: f64) -> Option<f64> {
    if points.is_empty() {
        return None;
    }
    let mut z: Vec<f64> = points.iter().map(|p| p.z).collect();
    let k = ((quantile.clamp(0.0, 1.0) * (z.len() - 1) as f64).round() as usize).min(z.len() - 1);
    let (_, v, _) = z.select_nth_unstable_by(k, f64::total_cmp);
    Some(*v)
}

/// Whether `v` is above 0 (and so not NaN).
fn positive(v: f64) -> bool {
    v > 0.0
}

/// Checks the options and the cloud both fits share; returns the cloud's statistics.
fn check(points: &[Point3<f64>], options: &FitOptions) -> Result<CloudStats, FitError> {
    let [e_lo, e_hi] = options.exponent_bounds;
    if !(e_lo > 0.0 && e_lo <= e_hi && e_hi <= 2.0) {
        return Err(FitError::InvalidOptions(
            "exponent bounds must satisfy 0 < low <= high <= 2",
        ));
    }
    if !positive(options.min_semi_axis) || !positive(options.inside_penalty) {
        return Err(FitError::InvalidOptions(
            "min_semi_axis and inside_penalty must be positive",
        ));
    }
    if !(options.size_prior >= 0.0 && options.size_prior.is_finite()) {
        return Err(FitError::InvalidOptions("size_prior must be a number >= 0"));
    }
    if options.centre_margin.is_nan()
        || options.centre_margin <= -0.5
        || options.yaw_starts == 0
        || options.max_iterations == 0
    {
        return Err(FitError::InvalidOptions(
            "centre_margin must be above -0.5, yaw_starts and max_iterations >= 1",
        ));
    }
    let needed = options.min_points.max(1);
    if points.len() < needed {
        return Err(FitError::TooFewPoints {
            found: points.len(),
            needed,
        });
    }
    if let Some(index) = points
        .iter()
        .position(|p| !p.coords.iter().all(|v| v.is_finite()))
    {
        return Err(FitError::NonFinitePoint { index });
    }
    let stats = CloudStats::new(points).ok_or(FitError::TooFewPoints { found: 0, needed })?;
    if stats.extent().amax() < 2.0 * options.min_semi_axis {
        return Err(FitError::Degenerate(Degeneracy::TooSmall));
    }
    let (_, variances) = stats.principal_axes();
    // Under 0.1 mm of spread across the main axis: a line.
    if variances[1] < 1e-8 {
        return Err(FitError::Degenerate(Degeneracy::Collinear));
    }
    Ok(stats)
}

/// The exponent values the starts begin with, clamped into the bounds; a repeated value
/// runs once.
fn start_exponents(options: &FitOptions) -> impl Iterator<Item = f64> + Clone {
    let [lo, hi] = options.exponent_bounds;
    let [a, b] = options.start_exponents.map(|e| e.clamp(lo, hi));
    std::iter::once(a).chain((b != a).then_some(b))
}

/// The share of [`FitOptions::size_prior`] the 6D fit uses.
const POSED_PRIOR_SHARE: f64 = 0.1;

/// The weight of the size prior's residuals for `points` points: none for the thesis cost,
/// which has its own volume factor.
fn size_pull(options: &FitOptions, points: usize) -> f64 {
    match options.residual {
        Residual::InOut => 0.0,
        Residual::Radial | Residual::Normal => (options.size_prior * points as f64).sqrt(),
    }
}

fn lm_settings() -> lm::Settings {
    lm::Settings {
        cost_tolerance: 1e-10,
        step_tolerance: 1e-9,
    }
}

/// Staged multi-start Levenberg-Marquardt: every start runs
/// [`FitOptions::screening_iterations`], the [`FitOptions::finalists`] lowest in cost go
/// on to convergence (or [`FitOptions::max_iterations`] in all), and the lowest final
/// cost wins.
fn run_starts<P: LeastSquares<N>, const N: usize>(
    problem: &P,
    starts: impl Iterator<Item = P::State>,
    options: &FitOptions,
) -> Result<lm::Outcome<P::State>, FitError> {
    let settings = lm_settings();
    let limit = options.max_iterations;
    let mut runs: Vec<lm::Run<P::State, N>> = starts
        .filter_map(|start| {
            let mut run = lm::Run::new(problem, start)?;
            run.advance(problem, &settings, options.screening_iterations.min(limit));
            Some(run)
        })
        .collect();
    runs.sort_by(|a, b| a.cost().total_cmp(&b.cost()));
    runs.truncate(options.finalists.max(1));
    runs.into_iter()
        .map(|mut run| {
            run.advance(problem, &settings, limit);
            run.outcome()
        })
        .min_by(|a, b| a.cost.total_cmp(&b.cost))
        .ok_or(FitError::NotFinite)
}

/// Checks a finished fit and measures its residual.
fn finish(
    points: &[Point3<f64>],
    superquadric: Superquadric,
    best: &lm::Outcome<impl Clone>,
    starts: usize,
    table_z: Option<f64>,
    began: Instant,
    options: &FitOptions,
) -> Result<Fit, FitError> {
    if !superquadric.is_finite() || !best.cost.is_finite() {
        return Err(FitError::NotFinite);
    }
    if !best.converged {
        return Err(FitError::DidNotConverge {
            iterations: best.iterations,
        });
    }
    let sum: f64 = points
        .iter()
        .map(|p| superquadric.radial_distance(p).powi(2))
        .sum();
    let rms = (sum / points.len() as f64).sqrt();
    if !rms.is_finite() {
        return Err(FitError::NotFinite);
    }
    if rms > options.max_residual {
        return Err(FitError::ResidualTooLarge {
            residual: rms,
            limit: options.max_residual,
        });
    }
    Ok(Fit {
        superquadric,
        rms_radial_distance: rms,
        cost: best.cost,
        points_used: points.len(),
        iterations: best.iterations,
        starts,
        table_z,
        elapsed: began.elapsed(),
    })
}

/// Fits an upright superquadric (local z = root z, yaw free) whose bottom stays on or
/// above the table: find-superquadric's 9-parameter model.
///
/// `table_z` is the support height (m, root z); when `None` it is estimated as
/// [`estimate_table_z`] with [`FitOptions::table_quantile`]. With a height given and
/// [`FitOptions::rest_on_table`], the bottom sits on the table. Starts: the cloud's
/// bounding box in frames turned by the principal horizontal heading plus
/// [`FitOptions::yaw_starts`] steps over a quarter turn, sitting on the table, from each
/// of [`FitOptions::start_exponents`]. Every start runs
/// [`FitOptions::screening_iterations`], the [`FitOptions::finalists`] lowest in cost go on
/// to convergence, and the lowest final cost wins.
///
/// # Errors
/// See [`FitError`]: too few or non-finite points, a degenerate cloud, invalid options,
/// a non-finite or unconverged fit, a residual over [`FitOptions::max_residual`]. A fit
/// is never returned with a NaN in it.
///
/// # Example
/// ```
/// use iolite_superquadric::{FitOptions, Superquadric, fit_upright, synthetic};
/// use nalgebra::{Point3, Vector3};
///
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// let truth = Superquadric::upright(Vector3::new(-0.35, 0.0, -0.1), 0.3, [0.03, 0.04, 0.05], 0.2, 0.3);
/// let camera = Point3::new(0.0, 0.0, 0.3);
/// let cloud = synthetic::partial_cloud(&truth, 300, 0.001, 0.0, 7, camera);
/// let fit = fit_upright(&cloud, Some(-0.15), &FitOptions::default())?;
/// assert!((fit.superquadric.centre - truth.centre).norm() < 0.005);
/// assert!(fit.superquadric.bottom_z() >= -0.15 - 1e-9);
/// # Ok(())
/// # }
/// ```
pub fn fit_upright(
    points: &[Point3<f64>],
    table_z: Option<f64>,
    options: &FitOptions,
) -> Result<Fit, FitError> {
    let began = Instant::now();
    let stats = check(points, options)?;
    let table = match table_z {
        Some(t) => t,
        None => estimate_table_z(points, options.table_quantile).ok_or(FitError::TooFewPoints {
            found: 0,
            needed: options.min_points,
        })?,
    };
    let height = stats.max.z - table;
    if !positive(height) {
        return Err(FitError::Degenerate(Degeneracy::NothingAboveTable));
    }
    let extent = stats.extent();
    let margin = options.centre_margin * extent;
    let diagonal = extent.norm();
    let [e_lo, e_hi] = options.exponent_bounds;
    let a_lo = options.min_semi_axis;
    let a_hi = diagonal.max(2.0 * a_lo);
    let lower = SVector::<f64, { upright::N }>::from([
        stats.min.x - margin.x,
        stats.min.y - margin.y,
        0.0,
        f64::NEG_INFINITY,
        a_lo,
        a_lo,
        a_lo,
        e_lo,
        e_lo,
    ]);
    // Resting on a table the caller knows: the bottom on it, not merely above it.
    let max_gap = if table_z.is_some() && options.rest_on_table {
        0.0
    } else {
        height
    };
    let upper = SVector::<f64, { upright::N }>::from([
        stats.max.x + margin.x,
        stats.max.y + margin.y,
        max_gap,
        f64::INFINITY,
        a_hi,
        a_hi,
        a_hi,
        e_hi,
        e_hi,
    ]);
    let problem = UprightProblem {
        size_pull: size_pull(options, points.len()),
        points,
        table_z: table,
        residual: options.residual,
        sqrt_inside_penalty: options.inside_penalty.sqrt(),
        lower,
        upper,
    };
    let heading = stats.horizontal_heading();
    let exponents = start_exponents(options);
    let count = options.yaw_starts * exponents.clone().count();
    let starts = (0..options.yaw_starts)
        .flat_map(|k| exponents.clone().map(move |e0| (k, e0)))
        .map(|(k, e0)| {
            let yaw = heading + k as f64 * std::f64::consts::FRAC_PI_2 / options.yaw_starts as f64;
            let turn = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw);
            let (centre, half) = rotated_box(points, &turn);
            let a3 = 0.5 * height;
            let x = SVector::<f64, { upright::N }>::from([
                centre.x, centre.y, 0.0, yaw, half.x, half.y, a3, e0, e0,
            ]);
            x.sup(&lower).inf(&upper)
        });
    let best = run_starts(&problem, starts, options)?;
    let superquadric = problem.superquadric(&best.state).canonical();
    finish(
        points,
        superquadric,
        &best,
        count,
        Some(table),
        began,
        options,
    )
}

/// Fits a superquadric in a free 6D pose, for objects that are not upright: the
/// 11-parameter model of Vezzani et al., without a table constraint.
///
/// Starts: for each choice of principal axis of the cloud as the local z, the bounding
/// box in that frame turned by [`FitOptions::yaw_starts`] steps over a quarter turn about
/// it, from each of [`FitOptions::start_exponents`]; screened as in [`fit_upright`], the
/// lowest final cost wins.
///
/// # Errors
/// As [`fit_upright`], less the table.
pub fn fit_posed(points: &[Point3<f64>], options: &FitOptions) -> Result<Fit, FitError> {
    let began = Instant::now();
    let stats = check(points, options)?;
    let extent = stats.extent();
    let margin = options.centre_margin * extent;
    let [e_lo, e_hi] = options.exponent_bounds;
    let a_lo = options.min_semi_axis;
    let a_hi = extent.norm().max(2.0 * a_lo);
    let inf = f64::INFINITY;
    let lo = stats.min - margin;
    let hi = stats.max + margin;
    let lower = SVector::<f64, { posed::N }>::from([
        lo.x, lo.y, lo.z, -inf, -inf, -inf, a_lo, a_lo, a_lo, e_lo, e_lo,
    ]);
    let upper = SVector::<f64, { posed::N }>::from([
        hi.x, hi.y, hi.z, inf, inf, inf, a_hi, a_hi, a_hi, e_hi, e_hi,
    ]);
    let problem = PosedProblem {
        // A tenth of the weight: with three free axes and the rotation, the full prior
        // shrinks the sides the points do fix (measured on the tilted-object tests).
        size_pull: size_pull(options, points.len()) * POSED_PRIOR_SHARE.sqrt(),
        points,
        residual: options.residual,
        sqrt_inside_penalty: options.inside_penalty.sqrt(),
        lower,
        upper,
    };
    let (principal, _) = stats.principal_axes();
    let exponents = start_exponents(options);
    let count = 3 * options.yaw_starts * exponents.clone().count();
    // Local z taken from each principal axis in turn: cyclic permutations of the columns.
    let cycles = [
        Rotation3::identity(),
        Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        )),
        Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0,
        )),
    ];
    let yaw_starts = options.yaw_starts;
    let starts = cycles.into_iter().flat_map(|cycle| {
        (0..yaw_starts).map(move |k| {
            let spin = Rotation3::from_axis_angle(
                &Vector3::z_axis(),
                k as f64 * std::f64::consts::FRAC_PI_2 / yaw_starts as f64,
            );
            principal * cycle * spin
        })
    });
    let starts = starts
        .flat_map(|rotation| exponents.clone().map(move |e0| (rotation, e0)))
        .map(|(rotation, e0)| {
            let (centre, half) = rotated_box(points, &rotation);
            let x = SVector::<f64, { posed::N }>::from([
                centre.x, centre.y, centre.z, 0.0, 0.0, 0.0, half.x, half.y, half.z, e0, e0,
            ]);
            PosedState {
                x: x.sup(&lower).inf(&upper),
                rotation,
            }
        });
    let best = run_starts(&problem, starts, options)?;
    let superquadric = problem.superquadric(&best.state);
    finish(points, superquadric, &best, count, None, began, options)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_quantile() {
        let points: Vec<_> = (0..101)
            .map(|i| Point3::new(0.0, 0.0, i as f64 * 0.01))
            .collect();
        assert_eq!(estimate_table_z(&points, 0.0), Some(0.0));
        assert_eq!(estimate_table_z(&points, 0.1), Some(0.1));
        assert_eq!(estimate_table_z(&points, 1.0), Some(1.0));
        assert_eq!(estimate_table_z(&[], 0.5), None);
    }

    #[test]
    fn invalid_options_are_refused() {
        let points: Vec<_> = (0..30)
            .map(|i| Point3::new(0.01 * (i % 5) as f64, 0.01 * (i / 5) as f64, 0.0))
            .collect();
        let options = FitOptions {
            exponent_bounds: [0.5, 3.0],
            ..FitOptions::default()
        };
        assert!(matches!(
            fit_upright(&points, None, &options),
            Err(FitError::InvalidOptions(_))
        ));
    }
}

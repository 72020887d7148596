//! Getting a raw object cloud ready to fit: drop non-finite points, drop what lies on or
//! below the table, keep the largest DBSCAN cluster, sample down with a fixed seed.
//!
//! The steps and their defaults follow find-superquadric and its callers: the table split
//! of the grasping sandbox (points under `table_z + 0.01` belong to the table), DBSCAN
//! with the `(0.01 10)` every robotology pipeline passes to `--remove-outliers`, then
//! random sampling (`--random-sample`, 1 by default, 0.2 in the pipelines). Sampling is a
//! partial Fisher-Yates shuffle, not rejection into a set, and is seeded, so a cloud
//! always gives the same subset.

use nalgebra::Point3;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::dbscan::largest_cluster;

/// DBSCAN settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dbscan {
    /// Neighbourhood radius (m).
    pub eps: f64,
    /// Neighbours (not counting the point) that make a core point.
    pub min_points: usize,
}

/// Pre-processing settings; `Default` holds the values of the robotology pipelines.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PreprocessOptions {
    /// With a table height given, points below `table_z + table_margin` are dropped as
    /// table (m, 0.01).
    pub table_margin: f64,
    /// Outlier rejection keeping the largest cluster (`eps` 0.01 m, `min_points` 10);
    /// `None` keeps every point.
    pub outliers: Option<Dbscan>,
    /// Fraction of the remaining points kept by random sampling (1: all).
    pub sample_fraction: f64,
    /// At most this many points are kept by random sampling (`None`: no limit).
    pub max_points: Option<usize>,
    /// Seed of the sampling.
    pub seed: u64,
    /// Fewest points that must survive each step (15).
    pub min_points: usize,
}

impl Default for PreprocessOptions {
    fn default() -> Self {
        Self {
            table_margin: 0.01,
            outliers: Some(Dbscan {
                eps: 0.01,
                min_points: 10,
            }),
            sample_fraction: 1.0,
            max_points: None,
            seed: 1,
            min_points: 15,
        }
    }
}

/// The step after which too few points were left.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// Dropping NaN and infinite points.
    FiniteCheck,
    /// Dropping the table and what lies below it.
    TableRemoval,
    /// DBSCAN.
    OutlierRemoval,
}

impl std::fmt::Display for Step {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Step::FiniteCheck => "dropping non-finite points",
            Step::TableRemoval => "removing the table",
            Step::OutlierRemoval => "outlier removal",
        })
    }
}

/// Why pre-processing gave no cloud.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PreprocessError {
    /// The input has no points.
    #[error("the cloud is empty")]
    Empty,
    /// A step left fewer than [`PreprocessOptions::min_points`].
    #[error("{remaining} points left after {step}, need {needed}")]
    TooFewPoints {
        /// The step.
        step: Step,
        /// Points left after it.
        remaining: usize,
        /// Points needed.
        needed: usize,
    },
    /// The options are out of range.
    #[error("invalid pre-processing options: {0}")]
    InvalidOptions(&'static str),
}

/// How many points each step removed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PreprocessReport {
    /// Points given.
    pub input: usize,
    /// Dropped for a NaN or infinite coordinate.
    pub non_finite: usize,
    /// Dropped as table or below it.
    pub below_table: usize,
    /// Dropped by DBSCAN.
    pub outliers: usize,
    /// Dropped by random sampling.
    pub sampled_out: usize,
}

/// The cloud ready to fit and what was removed.
#[derive(Debug, Clone, PartialEq)]
pub struct Preprocessed {
    /// The points kept, in their input order.
    pub points: Vec<Point3<f64>>,
    /// What each step removed.
    pub report: PreprocessReport,
}

/// Runs the pre-processing steps on `points`; `table_z` (m, root z), when known, removes
/// the table.
///
/// # Errors
/// [`PreprocessError::Empty`] for no input, [`PreprocessError::TooFewPoints`] when a step
/// leaves fewer than [`PreprocessOptions::min_points`] (DBSCAN finding only noise leaves
/// 0), [`PreprocessError::InvalidOptions`] for a sample fraction outside (0, 1] or a
/// non-positive radius.
pub fn preprocess(
    points: &[Point3<f64>],
    table_z: Option<f64>,
    options: &PreprocessOptions,
) -> Result<Preprocessed, PreprocessError> {
    if !(options.sample_fraction > 0.0 && options.sample_fraction <= 1.0) {
        return Err(PreprocessError::InvalidOptions(
            "sample_fraction must be within (0, 1]",
        ));
    }
    if options
        .outliers
        .is_some_and(|d| d.eps.is_nan() || d.eps <= 0.0)
    {
        return Err(PreprocessError::InvalidOptions(
            "the DBSCAN radius must be positive",
        ));
    }
    if points.is_empty() {
        return Err(PreprocessError::Empty);
    }
    let needed = options.min_points;
    let enough = |step, remaining: usize| {
        if remaining < needed {
            Err(PreprocessError::TooFewPoints {
                step,
                remaining,
                needed,
            })
        } else {
            Ok(())
        }
    };
    let mut report = PreprocessReport {
        input: points.len(),
        ..PreprocessReport::default()
    };
    let mut kept: Vec<Point3<f64>> = points
        .iter()
        .copied()
        .filter(|p| p.coords.iter().all(|v| v.is_finite()))
        .collect();
    report.non_finite = points.len() - kept.len();
    enough(Step::FiniteCheck, kept.len())?;

    if let Some(table) = table_z {
        let floor = table + options.table_margin;
        let before = kept.len();
        kept.retain(|p| p.z >= floor);
        report.below_table = before - kept.len();
        enough(Step::TableRemoval, kept.len())?;
    }

    if let Some(dbscan) = options.outliers {
        let cluster = largest_cluster(&kept, dbscan.eps, dbscan.min_points);
        report.outliers = kept.len() - cluster.len();
        kept = cluster.into_iter().map(|i| kept[i]).collect();
        enough(Step::OutlierRemoval, kept.len())?;
    }

    let by_fraction = (options.sample_fraction * kept.len() as f64).floor() as usize;
    let target = options
        .max_points
        .map_or(by_fraction, |m| by_fraction.min(m))
        .max(needed.min(kept.len()));
    if target < kept.len() {
        let mut rng = StdRng::seed_from_u64(options.seed);
        let mut order: Vec<usize> = (0..kept.len()).collect();
        for i in 0..target {
            let j = rng.random_range(i..order.len());
            order.swap(i, j);
        }
        let mut chosen = order[..target].to_vec();
        chosen.sort_unstable();
        report.sampled_out = kept.len() - target;
        kept = chosen.into_iter().map(|i| kept[i]).collect();
    }
    Ok(Preprocessed {
        points: kept,
        report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize) -> Vec<Point3<f64>> {
        (0..n)
            .map(|i| Point3::new(0.002 * (i % 20) as f64, 0.002 * (i / 20) as f64, 0.0))
            .collect()
    }

    #[test]
    fn counts_every_step() {
        let mut points = grid(400);
        points.push(Point3::new(f64::NAN, 0.0, 0.0));
        points.push(Point3::new(0.0, f64::INFINITY, 0.0));
        points.push(Point3::new(0.0, 0.0, -0.5));
        points.push(Point3::new(1.0, 1.0, 0.0));
        let options = PreprocessOptions {
            max_points: Some(100),
            ..PreprocessOptions::default()
        };
        let out = preprocess(&points, Some(-0.1), &options).unwrap();
        let r = out.report;
        assert_eq!(
            (
                r.input,
                r.non_finite,
                r.below_table,
                r.outliers,
                r.sampled_out
            ),
            (404, 2, 1, 1, 300)
        );
        assert_eq!(out.points.len(), 100);
        assert_eq!(
            preprocess(&points, Some(-0.1), &options).unwrap(),
            out,
            "seeded"
        );
        let other = PreprocessOptions { seed: 2, ..options };
        assert_ne!(
            preprocess(&points, Some(-0.1), &other).unwrap().points,
            out.points
        );
    }

    #[test]
    fn fraction_and_no_outlier_step() {
        let options = PreprocessOptions {
            outliers: None,
            sample_fraction: 0.2,
            ..PreprocessOptions::default()
        };
        let out = preprocess(&grid(500), None, &options).unwrap();
        assert_eq!(out.points.len(), 100);
    }

    #[test]
    fn empty_nan_and_noise_are_errors() {
        let options = PreprocessOptions::default();
        assert_eq!(preprocess(&[], None, &options), Err(PreprocessError::Empty));
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0); 50];
        assert_eq!(
            preprocess(&nan, None, &options),
            Err(PreprocessError::TooFewPoints {
                step: Step::FiniteCheck,
                remaining: 0,
                needed: 15
            })
        );
        let sparse: Vec<_> = (0..50).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert_eq!(
            preprocess(&sparse, None, &options),
            Err(PreprocessError::TooFewPoints {
                step: Step::OutlierRemoval,
                remaining: 0,
                needed: 15
            })
        );
        assert_eq!(
            preprocess(&grid(100), Some(1.0), &options),
            Err(PreprocessError::TooFewPoints {
                step: Step::TableRemoval,
                remaining: 0,
                needed: 15
            })
        );
    }
}

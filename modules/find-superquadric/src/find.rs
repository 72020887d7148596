//! Pre-processing and fit, as find-superquadric runs them on one cloud.

use iolite_superquadric::{
    Fit, FitError, FitOptions, PreprocessError, PreprocessOptions, PreprocessReport, fit_posed,
    fit_upright, preprocess,
};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// Which superquadric [`find`] fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// find-superquadric's: standing on the table, turned about the vertical only (9
    /// parameters, its bottom kept above the table).
    #[default]
    Upright,
    /// Vezzani et al.'s: any 6D pose (11 parameters), for objects that are not upright; the
    /// table only removes points.
    Posed,
}

/// What [`find`] does to a cloud: the pre-processing and the fit's options.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FindSettings {
    /// The model fitted.
    pub model: Model,
    /// Table removal, DBSCAN outlier rejection (keeping the largest cluster) and random
    /// sampling (find-superquadric's `--remove-outliers`, `--random-sample`).
    pub preprocess: PreprocessOptions,
    /// The fit (find-superquadric's `--inside-penalty` is `fit.inside_penalty`).
    pub fit: FitOptions,
}

/// A fitted superquadric and what was done to get it.
#[derive(Debug, Clone, PartialEq)]
pub struct Found {
    /// The fit.
    pub fit: Fit,
    /// What the pre-processing dropped.
    pub report: PreprocessReport,
}

/// Why a cloud gave no superquadric.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FindError {
    /// The pre-processing left too little (or the cloud was empty).
    #[error(transparent)]
    Preprocess(#[from] PreprocessError),
    /// The fit failed or was rejected.
    #[error(transparent)]
    Fit(#[from] FitError),
    /// The table height given is not a number.
    #[error("the table height is not finite")]
    Table,
}

/// Pre-processes `points` (root frame, metres) and fits the superquadric of
/// [`FindSettings::model`] (by default the upright, table-constrained one); `table_z` is the table's height (root z), estimated from the cloud when
/// `None`.
///
/// # Errors
/// [`FindError`] with the reason: an empty or too small cloud, a degenerate one, a fit that
/// does not converge or stays too far from the points. Never a NaN superquadric.
pub fn find(
    points: &[Point3<f64>],
    table_z: Option<f64>,
    settings: &FindSettings,
) -> Result<Found, FindError> {
    if table_z.is_some_and(|t| !t.is_finite()) {
        return Err(FindError::Table);
    }
    let kept = preprocess(points, table_z, &settings.preprocess)?;
    let fit = match settings.model {
        Model::Upright => fit_upright(&kept.points, table_z, &settings.fit)?,
        Model::Posed => fit_posed(&kept.points, &settings.fit)?,
    };
    Ok(Found {
        fit,
        report: kept.report,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use iolite_superquadric::{Superquadric, synthetic};
    use nalgebra::Vector3;

    #[test]
    fn a_synthetic_box_is_found_and_bad_clouds_are_errors() {
        let truth = Superquadric::upright(
            Vector3::new(-0.35, 0.02, -0.09),
            0.4,
            [0.03, 0.04, 0.06],
            0.1,
            0.1,
        );
        let cloud =
            synthetic::partial_cloud(&truth, 1000, 0.001, 0.02, 3, Point3::new(0.0, 0.0, 0.3));
        let found = find(&cloud, Some(-0.15), &FindSettings::default()).unwrap();
        let c = found.fit.superquadric.centre;
        assert!((c - truth.centre).norm() < 0.01, "{c:?}");
        assert!(found.fit.superquadric.bottom_z() >= -0.15 - 1e-6);
        assert!(matches!(
            find(&[], None, &FindSettings::default()),
            Err(FindError::Preprocess(_))
        ));
        assert!(matches!(
            find(&cloud, Some(f64::NAN), &FindSettings::default()),
            Err(FindError::Table)
        ));
        let nan = vec![Point3::new(f64::NAN, 0.0, 0.0); 100];
        assert!(find(&nan, None, &FindSettings::default()).is_err());
    }

    #[test]
    fn a_tilted_box_is_found_in_6d() {
        let upright = Superquadric::upright(
            Vector3::new(-0.35, 0.02, -0.08),
            0.2,
            [0.025, 0.035, 0.06],
            0.2,
            0.2,
        );
        let truth = upright.tilted(&Vector3::x_axis(), 0.6);
        let cloud =
            synthetic::partial_cloud(&truth, 1500, 0.001, 0.0, 4, Point3::new(0.0, 0.0, 0.3));
        let settings = FindSettings {
            model: Model::Posed,
            ..FindSettings::default()
        };
        let found = find(&cloud, None, &settings).unwrap();
        let sq = found.fit.superquadric;
        assert!((sq.centre - truth.centre).norm() < 0.01, "{sq:?}");
        assert!(sq.orientation.is_some());
        let reply = sq.reply();
        assert_eq!(reply.split_whitespace().count(), 12, "{reply}");
        assert_eq!(upright.reply().split_whitespace().count(), 9);
    }
}

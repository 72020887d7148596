//! Bad input gives errors, never a NaN superquadric.

use iolite_superquadric::{
    Degeneracy, FitError, FitOptions, PreprocessError, PreprocessOptions, Step, Superquadric,
    fit_posed, fit_upright, preprocess, synthetic,
};
use nalgebra::{Point3, Vector3};

use crate::camera;

#[test]
fn empty_clouds() {
    assert_eq!(
        preprocess(&[], None, &PreprocessOptions::default()),
        Err(PreprocessError::Empty)
    );
    let options = FitOptions::default();
    assert_eq!(
        fit_upright(&[], None, &options),
        Err(FitError::TooFewPoints {
            found: 0,
            needed: 15
        })
    );
    assert_eq!(
        fit_posed(&[], &options),
        Err(FitError::TooFewPoints {
            found: 0,
            needed: 15
        })
    );
}

#[test]
fn nan_points() {
    let truth = Superquadric::upright(
        Vector3::new(-0.35, 0.0, -0.1),
        0.2,
        [0.03, 0.04, 0.05],
        0.5,
        0.5,
    );
    let mut cloud = synthetic::partial_cloud(&truth, 500, 0.001, 0.0, 2, camera());
    cloud[7].x = f64::NAN;
    cloud[9].z = f64::INFINITY;
    assert_eq!(
        fit_upright(&cloud, None, &FitOptions::default()),
        Err(FitError::NonFinitePoint { index: 7 })
    );
    let kept = preprocess(&cloud, None, &PreprocessOptions::default()).expect("pre-processing");
    assert_eq!(kept.report.non_finite, 2);
    let fit =
        fit_upright(&kept.points, None, &FitOptions::default()).expect("fit after pre-processing");
    assert!(fit.superquadric.is_finite());
    let all_nan = vec![Point3::new(f64::NAN, f64::NAN, f64::NAN); 100];
    assert_eq!(
        preprocess(&all_nan, None, &PreprocessOptions::default()),
        Err(PreprocessError::TooFewPoints {
            step: Step::FiniteCheck,
            remaining: 0,
            needed: 15
        })
    );
}

#[test]
fn degenerate_clouds() {
    let options = FitOptions::default();
    let line: Vec<_> = (0..50)
        .map(|i| Point3::new(-0.3 - 0.002 * i as f64, 0.001 * i as f64, -0.1))
        .collect();
    assert_eq!(
        fit_upright(&line, None, &options),
        Err(FitError::Degenerate(Degeneracy::Collinear))
    );
    let speck = vec![Point3::new(-0.3, 0.0, -0.1); 50];
    assert_eq!(
        fit_upright(&speck, None, &options),
        Err(FitError::Degenerate(Degeneracy::TooSmall))
    );
    let truth = Superquadric::upright(
        Vector3::new(-0.35, 0.0, -0.1),
        0.2,
        [0.03, 0.04, 0.05],
        0.5,
        0.5,
    );
    let cloud = synthetic::partial_cloud(&truth, 300, 0.001, 0.0, 2, camera());
    assert_eq!(
        fit_upright(&cloud, Some(0.5), &options),
        Err(FitError::Degenerate(Degeneracy::NothingAboveTable))
    );
}

#[test]
fn a_residual_limit_rejects_a_poor_fit() {
    // Two separate blobs are no single superquadric.
    let a = Superquadric::upright(
        Vector3::new(-0.35, -0.1, -0.1),
        0.0,
        [0.02, 0.02, 0.05],
        1.0,
        1.0,
    );
    let b = Superquadric::upright(
        Vector3::new(-0.35, 0.1, -0.1),
        0.0,
        [0.02, 0.02, 0.05],
        1.0,
        1.0,
    );
    let mut cloud = synthetic::partial_cloud(&a, 300, 0.0, 0.0, 1, camera());
    cloud.extend(synthetic::partial_cloud(&b, 300, 0.0, 0.0, 2, camera()));
    let options = FitOptions {
        max_residual: 0.003,
        ..FitOptions::default()
    };
    assert!(matches!(
        fit_upright(&cloud, None, &options),
        Err(FitError::ResidualTooLarge { limit: 0.003, .. })
    ));
}

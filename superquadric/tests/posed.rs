//! The 6D-pose fit on objects that are not upright.

use iolite_superquadric::{FitOptions, Superquadric, fit_posed, synthetic};
use nalgebra::Vector3;

use crate::camera;

/// Centre within 5 mm, sorted semi-axes within 15% or 5 mm, exponents within 0.2, and the
/// shapes agreeing: the true surface within 2 mm RMS (radial) of the fit. (Orientation is
/// checked through the surfaces: an ellipsoid's axes may come out permuted.)
#[test]
fn tilted_objects_are_recovered() {
    let upright = [
        Superquadric::upright(
            Vector3::new(-0.35, 0.02, -0.09),
            0.3,
            [0.025, 0.035, 0.06],
            0.5,
            0.3,
        ),
        Superquadric::upright(
            Vector3::new(-0.33, -0.03, -0.1),
            -0.4,
            [0.03, 0.045, 0.05],
            1.0,
            1.0,
        ),
    ];
    let mut failures = Vec::new();
    for (i, base) in upright.iter().enumerate() {
        for (axis, angle) in [(Vector3::x_axis(), 0.6), (Vector3::y_axis(), -0.5)] {
            let truth = base.tilted(&axis, angle);
            let cloud = synthetic::partial_cloud(&truth, 1000, 0.001, 0.0, 40 + i as u64, camera());
            let label = format!("shape {i} tilted {angle} about {:?}", axis.into_inner());
            let fit = match fit_posed(&cloud, &FitOptions::default()) {
                Ok(fit) => fit,
                Err(e) => {
                    failures.push(format!("{label}: {e}"));
                    continue;
                }
            };
            let sq = fit.superquadric;
            let dc = (sq.centre - truth.centre).norm();
            let samples = truth.sample_surface(500);
            let agreement = (samples
                .iter()
                .map(|p| sq.radial_distance(p).powi(2))
                .sum::<f64>()
                / samples.len() as f64)
                .sqrt();
            let mut a = sq.axes;
            let mut t = truth.axes;
            a.sort_by(f64::total_cmp);
            t.sort_by(f64::total_cmp);
            let axes_ok = a
                .iter()
                .zip(&t)
                .all(|(f, t)| (f - t).abs() <= (0.15 * t).max(0.005));
            let ok = dc < 0.005
                && axes_ok
                && agreement < 0.002
                && (sq.e1 - truth.e1).abs() < 0.2
                && (sq.e2 - truth.e2).abs() < 0.2;
            if !ok {
                failures.push(format!(
                    "{label}: centre {:.1} mm, axes {a:?} for {t:?}, surfaces {:.2} mm apart, e {:.2} {:.2}",
                    dc * 1e3,
                    agreement * 1e3,
                    sq.e1,
                    sq.e2
                ));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

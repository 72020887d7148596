//! Upright fits of partial single views of known superquadrics on the table, with noise
//! and 2% outliers.

use iolite_superquadric::{
    Dbscan, FitOptions, PreprocessOptions, Superquadric, fit_upright, preprocess, synthetic,
};
use nalgebra::Vector3;

use crate::{TABLE_Z, camera};

/// A known object and what a fit of it must reach.
struct Case {
    name: &'static str,
    axes: [f64; 3],
    e1: f64,
    e2: f64,
    /// Largest centre error at 1 mm noise (m).
    centre: f64,
    /// Whether the depth of the far side is observable at 1 mm noise. For a cylinder it
    /// is not: a shape stretched away from the camera with a squarer cross-section fits
    /// the visible half as well, so only its height and its smaller horizontal semi-axis
    /// are checked tightly; both horizontal ones must be no smaller than the truth's
    /// smaller one (less 5 mm) and at most 60% larger than its larger one. At 2 mm noise
    /// the same holds for boxes (the edge of the top face, which fixes their depth,
    /// blurs), and the centre of either may then move up to 20 mm along the view.
    depth_observable: bool,
}

const CASES: [Case; 4] = [
    Case {
        name: "box",
        axes: [0.03, 0.04, 0.06],
        e1: 0.1,
        e2: 0.1,
        centre: 0.005,
        depth_observable: true,
    },
    Case {
        name: "ellipsoid",
        axes: [0.03, 0.045, 0.05],
        e1: 1.0,
        e2: 1.0,
        centre: 0.005,
        depth_observable: true,
    },
    Case {
        name: "rounded box",
        axes: [0.035, 0.025, 0.04],
        e1: 0.5,
        e2: 0.3,
        centre: 0.005,
        depth_observable: true,
    },
    Case {
        name: "cylinder",
        axes: [0.03, 0.03, 0.07],
        e1: 0.1,
        e2: 1.0,
        centre: 0.015,
        depth_observable: false,
    },
];

const YAWS: [f64; 4] = [0.0, 0.3, 0.8, -0.6];

/// Semi-axis tolerance: 15% or 5 mm, whichever is larger.
fn axis_ok(fit: f64, truth: f64) -> bool {
    (fit - truth).abs() <= (0.15 * truth).max(0.005)
}

/// Exponent tolerance.
const EXPONENT: f64 = 0.2;

/// Yaw tolerance (rad, modulo a quarter turn), for shapes whose horizontal semi-axes
/// differ.
const YAW: f64 = 0.1;

/// Fits every case at every yaw; the synthetic clouds hold no table points, so the table
/// margin is 0 (only noise below the table goes).
fn check(n: usize, noise: f64, preprocessing: &PreprocessOptions) {
    // Flat-faced shapes at 2 mm noise: depth along the view within 20 mm (see `Case`).
    let flat_noisy = |case: &Case| noise > 0.0015 && case.e1 < 0.3;
    let preprocessing = &PreprocessOptions {
        table_margin: 0.0,
        ..*preprocessing
    };
    let mut failures = Vec::new();
    for (c_index, case) in CASES.iter().enumerate() {
        for (y_index, &yaw) in YAWS.iter().enumerate() {
            let centre = Vector3::new(-0.35, 0.02, TABLE_Z + case.axes[2]);
            let truth = Superquadric::upright(centre, yaw, case.axes, case.e1, case.e2).canonical();
            let seed = (100 * c_index + y_index) as u64;
            let cloud = synthetic::partial_cloud(&truth, n, noise, 0.02, seed, camera());
            let kept = preprocess(&cloud, Some(TABLE_Z), preprocessing).expect("pre-processing");
            let label = format!("{} yaw {yaw} n {n} noise {noise}", case.name);
            let fit = match fit_upright(&kept.points, Some(TABLE_Z), &FitOptions::default()) {
                Ok(fit) => fit,
                Err(e) => {
                    failures.push(format!("{label}: {e}"));
                    continue;
                }
            };
            let sq = fit.superquadric;
            let mut problems = Vec::new();
            let dc = (sq.centre - truth.centre).norm();
            let centre_tolerance = if flat_noisy(case) { 0.02 } else { case.centre };
            if dc > centre_tolerance {
                problems.push(format!("centre off by {:.1} mm", dc * 1e3));
            }
            let mut fit_h = [sq.axes[0], sq.axes[1]];
            let mut true_h = [truth.axes[0], truth.axes[1]];
            fit_h.sort_by(f64::total_cmp);
            true_h.sort_by(f64::total_cmp);
            let horizontal_ok = if case.depth_observable && !flat_noisy(case) {
                axis_ok(fit_h[0], true_h[0]) && axis_ok(fit_h[1], true_h[1])
            } else {
                fit_h[0] >= true_h[0] - 0.005 && fit_h[1] <= 1.6 * true_h[1]
            };
            if !horizontal_ok || !axis_ok(sq.axes[2], truth.axes[2]) {
                problems.push(format!("semi-axes {:?} for {:?}", sq.axes, truth.axes));
            }
            if (sq.e1 - truth.e1).abs() > EXPONENT || (sq.e2 - truth.e2).abs() > EXPONENT {
                problems.push(format!("exponents {:.2} {:.2}", sq.e1, sq.e2));
            }
            if (truth.axes[0] - truth.axes[1]).abs() > 0.005 {
                let quarter = std::f64::consts::FRAC_PI_2;
                let d = (sq.yaw - truth.yaw).rem_euclid(quarter);
                if d.min(quarter - d) > YAW {
                    problems.push(format!("yaw {:.3} for {:.3}", sq.yaw, truth.yaw));
                }
            }
            if sq.bottom_z() < TABLE_Z - 1e-9 {
                problems.push(format!("bottom {} below the table", sq.bottom_z()));
            }
            if fit.rms_radial_distance >= 4.0 * noise {
                problems.push(format!(
                    "rms radial distance {:.2} mm",
                    fit.rms_radial_distance * 1e3
                ));
            }
            if !problems.is_empty() {
                failures.push(format!("{label}: {}", problems.join(", ")));
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// 300 points, 1 mm noise. At this density a 1 cm ball holds only a few surface points,
/// so DBSCAN runs with a 2 cm radius and 5 neighbours (the pipelines' 1 cm and 10 are
/// meant for the raw cloud of thousands of points).
#[test]
fn sparse_views_with_1mm_noise() {
    let preprocessing = PreprocessOptions {
        outliers: Some(Dbscan {
            eps: 0.02,
            min_points: 5,
        }),
        ..PreprocessOptions::default()
    };
    check(300, 0.001, &preprocessing);
}

/// 1000 points, 2 mm noise, the pipelines' DBSCAN settings.
#[test]
fn dense_views_with_2mm_noise() {
    check(1000, 0.002, &PreprocessOptions::default());
}

/// find-superquadric's own cost on the same views: right for rounded shapes, but it
/// stretches boxes away from the camera (the reason the normal distance is the default).
#[test]
fn thesis_cost_fits_rounded_shapes_and_stretches_boxes() {
    let options = FitOptions {
        residual: iolite_superquadric::Residual::InOut,
        ..FitOptions::default()
    };
    let fit_of = |case: &Case| {
        let centre = Vector3::new(-0.35, 0.02, TABLE_Z + case.axes[2]);
        let truth = Superquadric::upright(centre, 0.0, case.axes, case.e1, case.e2);
        let cloud = synthetic::partial_cloud(&truth, 1000, 0.002, 0.0, 5, camera());
        let fit = fit_upright(&cloud, Some(TABLE_Z), &options).expect("fit");
        (fit.superquadric.centre - truth.centre).norm()
    };
    assert!(fit_of(&CASES[1]) < 0.005, "ellipsoid");
    assert!(
        fit_of(&CASES[0]) > 0.01,
        "box: the known bias is gone, update the docs"
    );
}

//! The iCub clouds find-superquadric ships (root frame, metres; table already removed),
//! fitted with the table height estimated from each cloud, after the pipelines'
//! pre-processing (DBSCAN 1 cm / 10 points, 20% random sample).

use std::path::PathBuf;

use iolite_superquadric::{
    FitOptions, PreprocessOptions, fit_upright, preprocess, read_cloud_file,
};

fn data_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/clouds/icub");
    assert!(dir.is_dir(), "test data missing: {}", dir.display());
    dir
}

#[test]
fn icub_clouds_fit_on_their_support() {
    let mut report = Vec::new();
    for name in ["bottle", "box", "cleanser", "cylinder"] {
        let path = data_dir().join(format!("{name}.xyzrgb"));
        let cloud = read_cloud_file(&path).unwrap_or_else(|e| panic!("{e}: {:?}", e.source));
        assert!(cloud.points.len() > 1000, "{name}");
        assert_eq!(
            cloud.colours.as_ref().map(Vec::len),
            Some(cloud.points.len())
        );
        let pipeline = PreprocessOptions {
            sample_fraction: 0.2,
            ..PreprocessOptions::default()
        };
        let kept = preprocess(&cloud.points, None, &pipeline).expect(name);
        let options = FitOptions {
            max_residual: 0.02,
            ..FitOptions::default()
        };
        let fit =
            fit_upright(&kept.points, None, &options).unwrap_or_else(|e| panic!("{name}: {e}"));
        let sq = fit.superquadric;
        let table = fit.table_z.expect("upright fits report their table");
        // The support plane estimated from the cloud: the fit's bottom never goes below.
        assert!(
            sq.bottom_z() >= table - 1e-9,
            "{name}: bottom {} under table {table}",
            sq.bottom_z()
        );
        // And rests near it: the lowest points are the object's base.
        assert!(
            sq.bottom_z() - table < 0.01,
            "{name}: floats {} above the table",
            sq.bottom_z() - table
        );
        // Real stereo clouds are rougher than the synthetic ones and not all of these
        // objects are superquadrics (the bottle's neck, the cleanser's handle): the fits
        // stay within 2 cm RMS, which is all this test claims about their quality.
        assert!(
            fit.rms_radial_distance < 0.02,
            "{name}: rms {}",
            fit.rms_radial_distance
        );
        // Inside the cloud's footprint, and no larger than the cloud allows.
        let (lo, hi) = kept.points.iter().fold(
            (
                nalgebra::Vector3::repeat(f64::INFINITY),
                nalgebra::Vector3::repeat(f64::NEG_INFINITY),
            ),
            |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
        );
        for k in 0..2 {
            assert!(
                (lo[k] - 0.02..=hi[k] + 0.02).contains(&sq.centre[k]),
                "{name}: centre {:?}",
                sq.centre
            );
        }
        let diagonal = (hi - lo).norm();
        assert!(
            sq.axes.iter().all(|&a| a > 0.005 && a < diagonal),
            "{name}: {:?}",
            sq.axes
        );
        report.push(format!(
            "{name}: {} rms {:.2} mm, {} points",
            sq.to_original_reply(),
            fit.rms_radial_distance * 1e3,
            fit.points_used
        ));
    }
    println!("{}", report.join("\n"));
}

/// The cylinder cloud holds eight stray points 30 cm behind the object: DBSCAN drops them.
#[test]
fn stray_points_of_the_cylinder_cloud_are_dropped() {
    let cloud = read_cloud_file(&data_dir().join("cylinder.xyzrgb")).expect("cylinder cloud");
    let kept =
        preprocess(&cloud.points, None, &PreprocessOptions::default()).expect("pre-processing");
    assert!(kept.report.outliers >= 8, "{:?}", kept.report);
    assert!(kept.points.iter().all(|p| p.x > -0.5));
}

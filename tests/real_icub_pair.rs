//! The real iCub pair of `../shared/data/stereo/icub-real/` (rectified, 320x240, no ground
//! truth), checked where it can be without one: the table comes out a plane, the toys stand
//! on it, and the disparity of the right view (the pair mirrored and swapped) agrees with the
//! left one.
//!
//! The pair has no calibration: 3D points use iCub's nominal focal length (219 px) and
//! baseline (68 mm). Planarity and which side of the plane a point lies on do not depend on
//! them (a plane in (u, v, disparity) is a plane in 3D for any pinhole intrinsics); heights in
//! centimetres scale with them.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use iolite_recording::FloatImage;
use nalgebra::{Matrix3, Vector3};

use crate::util::{bin, output_within};

const FOCAL: f64 = 219.0;
const BASELINE: f64 = 0.068;
const MAX_DISP: &str = "48";

fn pair_file(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/stereo/icub-real")
        .join(name);
    assert!(
        p.is_file(),
        "{} is missing: the tests need ../shared/data beside the checkout",
        p.display()
    );
    p
}

/// `iolite disparity` of a rectified pair.
fn disparity(left: &Path, right: &Path, out: &Path) -> FloatImage {
    let mut cmd = Command::new(bin("iolite"));
    cmd.args(["disparity", "--max-disp", MAX_DISP])
        .arg("--left")
        .arg(left)
        .arg("--right")
        .arg(right)
        .arg("--out")
        .arg(out);
    let run = output_within(cmd, b"", Duration::from_secs(60));
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    FloatImage::read_pfm(out).unwrap()
}

/// A plane through the table's pixels in (u, v, disparity): RANSAC (0.5 px) over the lower
/// part of the image, then least squares on the inliers. Returns (a, b, c) of
/// `d = a u + b v + c` and the inliers.
fn table_plane(disp: &FloatImage) -> ([f64; 3], Vec<(f64, f64, f64)>) {
    let w = disp.width as usize;
    let points: Vec<(f64, f64, f64)> = disp
        .data
        .iter()
        .enumerate()
        .filter(|(i, d)| d.is_finite() && i / w >= 110 && i % w >= 40)
        .map(|(i, d)| ((i % w) as f64, (i / w) as f64, f64::from(*d)))
        .collect();
    let solve = |pts: &[(f64, f64, f64)]| -> Option<[f64; 3]> {
        let (mut m, mut r) = (Matrix3::zeros(), Vector3::zeros());
        for &(u, v, d) in pts {
            let row = Vector3::new(u, v, 1.0);
            m += row * row.transpose();
            r += row * d;
        }
        let p = m.lu().solve(&r)?;
        Some([p.x, p.y, p.z])
    };
    let within =
        |p: &[f64; 3], &(u, v, d): &(f64, f64, f64)| (p[0] * u + p[1] * v + p[2] - d).abs() < 0.5;
    let mut seed = 3u64;
    let mut pick = || {
        seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        points[(seed >> 33) as usize % points.len()]
    };
    let mut best = ([0.0; 3], 0usize);
    for _ in 0..400 {
        let sample = [pick(), pick(), pick()];
        if let Some(p) = solve(&sample) {
            let n = points.iter().filter(|q| within(&p, q)).count();
            if n > best.1 {
                best = (p, n);
            }
        }
    }
    let mut plane = best.0;
    for _ in 0..3 {
        let inliers: Vec<_> = points
            .iter()
            .copied()
            .filter(|q| within(&plane, q))
            .collect();
        plane = solve(&inliers).unwrap();
    }
    let inliers: Vec<_> = points
        .iter()
        .copied()
        .filter(|q| within(&plane, q))
        .collect();
    assert!(
        inliers.len() * 2 > points.len(),
        "the table is {} of {} points",
        inliers.len(),
        points.len()
    );
    (plane, inliers)
}

/// The 3D point (left rectified camera, nominal intrinsics) of pixel (u, v) at disparity d.
fn point(u: f64, v: f64, d: f64) -> Vector3<f64> {
    let z = FOCAL * BASELINE / d;
    Vector3::new((u - 160.0) * z / FOCAL, (v - 120.0) * z / FOCAL, z)
}

/// A toy picked by colour: its name, the box it is in (u0 u1 v0 v1) and its colour test.
type Toy = (&'static str, [usize; 4], fn(&[u8]) -> bool);

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn the_real_pairs_table_is_a_plane_the_toys_stand_on_it_and_left_right_agree() {
    let tmp = tempfile::tempdir().unwrap();
    let (left, right) = (pair_file("lefti.png"), pair_file("righti.png"));
    let disp = disparity(&left, &right, &tmp.path().join("left.pfm"));
    let w = disp.width as usize;

    // The table: a plane in disparity and in 3D, within a few millimetres.
    let (plane, table) = table_plane(&disp);
    let residual_px = median(
        table
            .iter()
            .map(|&(u, v, d)| (plane[0] * u + plane[1] * v + plane[2] - d).abs())
            .collect(),
    );
    let pts: Vec<Vector3<f64>> = table.iter().map(|&(u, v, d)| point(u, v, d)).collect();
    let centre = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
    let scatter = pts
        .iter()
        .map(|p| (p - centre) * (p - centre).transpose())
        .sum::<Matrix3<f64>>();
    let eig = scatter.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let mut normal: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
    if normal.dot(&-centre) < 0.0 {
        normal = -normal; // up: towards the camera
    }
    let residual_m = median(
        pts.iter()
            .map(|p| (p - centre).dot(&normal).abs())
            .collect(),
    );
    println!(
        "table: {} points, median residual {residual_px:.3} px, {:.2} mm",
        table.len(),
        residual_m * 1e3
    );
    assert!(residual_px < 0.3 && residual_m < 0.006);

    // The toys: the blue octopus and the red plate with its ball, picked by colour.
    let rgb = image::open(&left).unwrap().to_rgb8();
    let height = |u: usize, v: usize| {
        let d = f64::from(disp.data[v * w + u]);
        (point(u as f64, v as f64, d) - centre).dot(&normal)
    };
    let toys: [Toy; 2] = [
        ("octopus", [165, 220, 135, 195], |p| {
            p[2] > 120 && p[1] > 120 && p[0] < 120
        }),
        ("red plate and ball", [160, 235, 85, 135], |p| {
            p[0] > 140 && p[1] < 90 && p[2] < 90
        }),
    ];
    for (name, [u0, u1, v0, v1], colour) in toys {
        let mut heights = Vec::new();
        let mut lowest = (0usize, Vec::new());
        for v in v0..v1 {
            for u in u0..u1 {
                if disp.data[v * w + u].is_finite() && colour(&rgb.get_pixel(u as u32, v as u32).0)
                {
                    let h = height(u, v);
                    heights.push(h);
                    if v > lowest.0 {
                        lowest = (v, Vec::new());
                    }
                    if v == lowest.0 {
                        lowest.1.push(h);
                    }
                }
            }
        }
        assert!(heights.len() > 100, "{name}: {} pixels", heights.len());
        heights.sort_by(f64::total_cmp);
        let (p5, top) = (heights[heights.len() / 20], heights[heights.len() - 1]);
        let foot = median(lowest.1);
        println!(
            "{name}: {} points, height p5 {:.1} cm, top {:.1} cm, lowest row {:.1} cm",
            heights.len(),
            p5 * 100.0,
            top * 100.0,
            foot * 100.0
        );
        assert!(p5 > 0.0, "{name}: points under the table");
        assert!(top > 0.05, "{name}: flat on the table");
        assert!(foot < 0.035, "{name}: floats above the table");
    }

    // Left-right: the right view's disparity (the pair mirrored and swapped) at each left
    // pixel's match.
    let mirror = |from: &Path, to: &Path| {
        image::imageops::flip_horizontal(&image::open(from).unwrap().to_rgb8())
            .save(to)
            .unwrap();
    };
    let (ml, mr) = (tmp.path().join("ml.png"), tmp.path().join("mr.png"));
    mirror(&right, &ml);
    mirror(&left, &mr);
    let mirrored = disparity(&ml, &mr, &tmp.path().join("right.pfm"));
    let (mut matched, mut both, mut agree) = (0usize, 0usize, 0usize);
    for (i, d) in disp.data.iter().enumerate() {
        let (u, v) = (i % w, i / w);
        let ur = (u as f64 - f64::from(*d)).round();
        if !d.is_finite() || ur < 0.0 {
            continue;
        }
        matched += 1;
        let dr = mirrored.data[v * w + (w - 1 - ur as usize)];
        if dr.is_finite() {
            both += 1;
            agree += usize::from((dr - d).abs() <= 1.0);
        }
    }
    let (seen, agreeing) = (both as f64 / matched as f64, agree as f64 / both as f64);
    println!(
        "left-right: {:.1} % of left matches have a right disparity, {:.1} % of those within 1 px",
        seen * 100.0,
        agreeing * 100.0
    );
    assert!(seen > 0.9 && agreeing > 0.95);
}

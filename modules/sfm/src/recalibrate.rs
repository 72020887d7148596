//! SFM's `calibrate`: the right camera's pose relative to the left one, estimated again from
//! the current pair, as SFM does with SIFT and the essential matrix when the eyes were knocked
//! or the kinematics drifted.
//!
//! FAST corners of the rectified left image (imageproc) are matched in the rectified right
//! image by normalised cross-correlation over a band of rows around their own, so that a
//! misaligned pair still matches. Each match is taken back to the rays of the original cameras
//! (which do not depend on the calibration being right). RANSAC then fits the relative pose
//! `HN` minimising the Sampson distance to the epipolar constraint of `E = [t]x R`, starting
//! each sample from the current calibration. It fits what the epipolar constraint measures:
//! the rotations about the cameras' optical (z) and horizontal (x) axes, which misalign the
//! rows, and the direction of the baseline. The rotation about the vertical (y) axis only
//! slides points along their rows, as a change of depth would, so one pair cannot tell it
//! (nor the baseline's length) and both are kept from the current calibration.

use image::GrayImage;
use iolite_calib::{Rectification, Side, StereoExtrinsics};
use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};

/// Half the correlation window (11x11).
const PATCH: i64 = 5;
/// Rows searched above and below a corner (the misalignment a knock can cause).
const BAND: i64 = 10;
/// Lowest correlation of a match.
const MIN_NCC: f64 = 0.85;
/// Corners kept: the strongest in each cell of this size.
const CELL: u32 = 8;
/// Sampson distance of an inlier, rectified pixels.
const INLIER_PX: f64 = 0.5;
/// RANSAC samples.
const SAMPLES: usize = 200;
/// Fewest inliers for a calibration.
const MIN_INLIERS: usize = 30;
/// What is fitted: rotations about x and z, the baseline's direction (2).
const PARAMETERS: usize = 4;

/// What `calibrate` found.
#[derive(Debug, Clone, PartialEq)]
pub struct Recalibration {
    /// The new extrinsics, at the eye angles of the pair.
    pub extrinsics: StereoExtrinsics,
    /// Corners matched.
    pub matches: usize,
    /// Matches that agree with the new extrinsics.
    pub inliers: usize,
    /// Median vertical misalignment of the inliers, rectified pixels: before and after.
    pub misalignment_px: (f64, f64),
}

/// One match: rays (z = 1) in the original left and right cameras, and the rectified rows.
#[derive(Debug, Clone, Copy)]
struct Match {
    left: Vector3<f64>,
    right: Vector3<f64>,
    rows: (f64, f64),
}

/// Estimates the extrinsics again from a pair rectified by `rect` (grey, `w` x `h`), whose
/// disparities are below `max_disp`, seen at eye angles `eyes_deg`.
///
/// # Errors
/// A reason (too few corners, matches or inliers: the scene needs texture and depth).
pub fn recalibrate(
    rect: &Rectification,
    left: &[u8],
    right: &[u8],
    (w, h): (usize, usize),
    max_disp: usize,
    eyes_deg: [f64; 3],
) -> Result<Recalibration, String> {
    let matches = match_corners(rect, left, right, (w, h), max_disp)?;
    if matches.len() < MIN_INLIERS {
        return Err(format!(
            "only {} corners matched: calibrate needs a textured scene with depth",
            matches.len()
        ));
    }
    let current = rect.camera_pose(Side::Right).inverse() * rect.camera_pose(Side::Left);
    let f = rect.intrinsics.fx;
    let model = Model::new(&current);
    let mut seed = 0x5eed_u64;
    let mut best = (vec![0.0; PARAMETERS], 0usize);
    for _ in 0..SAMPLES {
        let sample: Vec<Match> = (0..6)
            .map(|_| {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                matches[(seed >> 33) as usize % matches.len()]
            })
            .collect();
        let p = model.fit(&sample, vec![0.0; PARAMETERS], 6, f);
        let n = model.inliers(&matches, &p, f).len();
        if n > best.1 {
            best = (p, n);
        }
    }
    let mut p = best.0;
    for _ in 0..3 {
        let inliers = model.inliers(&matches, &p, f);
        p = model.fit(&inliers, p, 10, f);
    }
    let inliers = model.inliers(&matches, &p, f);
    if inliers.len() < MIN_INLIERS || inliers.len() * 2 < matches.len() {
        return Err(format!(
            "only {} of {} matches agree on one geometry: calibrate needs a textured scene \
             with depth (not a plane)",
            inliers.len(),
            matches.len()
        ));
    }
    let hn = model.pose(&p);
    let before = median(
        inliers
            .iter()
            .map(|m| (m.rows.1 - m.rows.0).abs())
            .collect(),
    );
    let after = misalignment_with(rect, &hn, &inliers);
    Ok(Recalibration {
        extrinsics: StereoExtrinsics {
            hn: hn.to_homogeneous(),
            eyes_deg,
        },
        matches: matches.len(),
        inliers: inliers.len(),
        misalignment_px: (before, after),
    })
}

/// FAST corners of the left image matched along a band of rows of the right one.
fn match_corners(
    rect: &Rectification,
    left: &[u8],
    right: &[u8],
    (w, h): (usize, usize),
    max_disp: usize,
) -> Result<Vec<Match>, String> {
    let image = GrayImage::from_raw(w as u32, h as u32, left.to_vec())
        .ok_or("the rectified image does not match its size")?;
    if right.len() != left.len() {
        return Err("the rectified images differ in size".into());
    }
    // The strongest corner of each cell, so that matches cover the view.
    let cells_x = (w as u32).div_ceil(CELL);
    let mut best: std::collections::HashMap<u32, imageproc::corners::Corner> =
        std::collections::HashMap::new();
    for c in imageproc::corners::corners_fast9(&image, 10) {
        let cell = c.y / CELL * cells_x + c.x / CELL;
        let e = best.entry(cell).or_insert(c);
        if c.score > e.score {
            *e = c;
        }
    }
    let at = |img: &[u8], u: i64, v: i64| f64::from(img[v as usize * w + u as usize]);
    let patch = |img: &[u8], u: i64, v: i64| -> Option<Vec<f64>> {
        let (w, h) = (w as i64, h as i64);
        if u < PATCH || v < PATCH || u + PATCH >= w || v + PATCH >= h {
            return None;
        }
        let mut p = Vec::with_capacity(((2 * PATCH + 1) * (2 * PATCH + 1)) as usize);
        for dv in -PATCH..=PATCH {
            for du in -PATCH..=PATCH {
                p.push(at(img, u + du, v + dv));
            }
        }
        let mean = p.iter().sum::<f64>() / p.len() as f64;
        p.iter_mut().for_each(|x| *x -= mean);
        let norm = p.iter().map(|x| x * x).sum::<f64>().sqrt();
        (norm > 1e-6).then(|| p.into_iter().map(|x| x / norm).collect())
    };
    // The correlation of a zero-mean, unit-norm reference with the patch at (u, v), in one
    // pass: with the reference's mean 0, only the patch's norm about its own mean is needed.
    let ncc = |reference: &[f64], img: &[u8], u: i64, v: i64| -> Option<f64> {
        let (w, h) = (w as i64, h as i64);
        if u < PATCH || v < PATCH || u + PATCH >= w || v + PATCH >= h {
            return None;
        }
        let (mut dot, mut sum, mut squares, mut k) = (0.0, 0.0, 0.0, 0);
        for dv in -PATCH..=PATCH {
            for du in -PATCH..=PATCH {
                let q = at(img, u + du, v + dv);
                dot += reference[k] * q;
                sum += q;
                squares += q * q;
                k += 1;
            }
        }
        let norm = (squares - sum * sum / k as f64).max(0.0).sqrt();
        (norm > 1e-6).then(|| dot / norm)
    };
    let mut out = Vec::new();
    for c in best.values() {
        let (u, v) = (i64::from(c.x), i64::from(c.y));
        let Some(reference) = patch(left, u, v) else {
            continue;
        };
        // NCC over the band: rows v - BAND..=v + BAND, columns u - max_disp..=u.
        let rows = 2 * BAND + 1;
        let cols = max_disp as i64 + 1;
        let mut score = vec![f64::NAN; (rows * cols) as usize];
        for (ri, vr) in (v - BAND..=v + BAND).enumerate() {
            for (ci, ur) in (u - max_disp as i64..=u).enumerate() {
                if let Some(r) = ncc(&reference, right, ur, vr) {
                    score[ri * cols as usize + ci] = r;
                }
            }
        }
        let Some((k, &top)) = score
            .iter()
            .enumerate()
            .filter(|(_, s)| s.is_finite())
            .max_by(|a, b| a.1.total_cmp(b.1))
        else {
            continue;
        };
        let (ri, ci) = ((k as i64) / cols, (k as i64) % cols);
        // Unique: nothing as good farther than 2 px away.
        let rival = score.iter().enumerate().any(|(j, s)| {
            let (rj, cj) = ((j as i64) / cols, (j as i64) % cols);
            s.is_finite() && *s > top - 0.03 && ((rj - ri).abs() > 2 || (cj - ci).abs() > 2)
        });
        if top < MIN_NCC || rival {
            continue;
        }
        let s = |r: i64, c: i64| {
            (r >= 0 && r < rows && c >= 0 && c < cols)
                .then(|| score[(r * cols + c) as usize])
                .filter(|x| x.is_finite())
        };
        let vertex = |a: Option<f64>, b: f64, c: Option<f64>| match (a, c) {
            (Some(a), Some(c)) if a - 2.0 * b + c < 0.0 => 0.5 * (a - c) / (a - 2.0 * b + c),
            _ => 0.0,
        };
        let dv = vertex(s(ri - 1, ci), top, s(ri + 1, ci));
        let du = vertex(s(ri, ci - 1), top, s(ri, ci + 1));
        let (ur, vr) = (
            (u - max_disp as i64 + ci) as f64 + du,
            (v - BAND + ri) as f64 + dv,
        );
        let ray = |side: Side, u: f64, v: f64| -> Option<Vector3<f64>> {
            let r =
                rect.camera_from_rectified(side) * rect.intrinsics.back_project(u, v, 1.0)?.coords;
            (r.z > 1e-9).then(|| r / r.z)
        };
        if let (Some(left), Some(right)) = (
            ray(Side::Left, u as f64, v as f64),
            ray(Side::Right, ur, vr),
        ) {
            out.push(Match {
                left,
                right,
                rows: (v as f64, vr),
            });
        }
    }
    Ok(out)
}

/// The relative pose right←left around a starting one: rotations about x and z and the
/// baseline's direction (the rotation about y and the baseline's length kept).
struct Model {
    rotation: UnitQuaternion<f64>,
    translation: Vector3<f64>,
    /// Two directions orthogonal to the baseline.
    across: [Vector3<f64>; 2],
}

impl Model {
    fn new(start: &Isometry3<f64>) -> Self {
        let t = start.translation.vector;
        let a = t.cross(&Vector3::y()).normalize();
        let b = t.cross(&a).normalize();
        Self {
            rotation: start.rotation,
            translation: t,
            across: [a, b],
        }
    }

    /// The pose of parameters `p`: rotations about x and z, baseline tilt (two directions).
    fn pose(&self, p: &[f64]) -> Isometry3<f64> {
        let rotation = self.rotation * UnitQuaternion::new(Vector3::new(p[0], 0.0, p[1]));
        let n = self.translation.norm();
        let t =
            (self.translation / n + self.across[0] * p[2] + self.across[1] * p[3]).normalize() * n;
        Isometry3::from_parts(Translation3::from(t), rotation)
    }

    /// Signed Sampson distances (rectified pixels) of `matches` to the epipolar constraint.
    fn residuals(&self, matches: &[Match], p: &[f64], f: f64) -> Vec<f64> {
        let pose = self.pose(p);
        let r: Matrix3<f64> = pose.rotation.to_rotation_matrix().into_inner();
        let e = pose.translation.vector.cross_matrix() * r;
        matches
            .iter()
            .map(|m| {
                let (el, er) = (e * m.left, e.transpose() * m.right);
                let denominator = (el.x * el.x + el.y * el.y + er.x * er.x + er.y * er.y).sqrt();
                f * m.right.dot(&el) / denominator.max(1e-12)
            })
            .collect()
    }

    fn inliers(&self, matches: &[Match], p: &[f64], f: f64) -> Vec<Match> {
        self.residuals(matches, p, f)
            .iter()
            .zip(matches)
            .filter(|(r, _)| r.abs() < INLIER_PX)
            .map(|(_, m)| *m)
            .collect()
    }

    /// Gauss-Newton (damped, numerical Jacobian) from `p` on `matches`.
    fn fit(&self, matches: &[Match], mut p: Vec<f64>, iterations: usize, f: f64) -> Vec<f64> {
        const STEP: f64 = 1e-6;
        for _ in 0..iterations {
            let r0 = self.residuals(matches, &p, f);
            let columns: Vec<Vec<f64>> = (0..PARAMETERS)
                .map(|k| {
                    let mut q = p.clone();
                    q[k] += STEP;
                    self.residuals(matches, &q, f)
                        .iter()
                        .zip(&r0)
                        .map(|(a, b)| (a - b) / STEP)
                        .collect()
                })
                .collect();
            let jtj = nalgebra::Matrix4::from_fn(|i, j| {
                columns[i]
                    .iter()
                    .zip(&columns[j])
                    .map(|(a, b)| a * b)
                    .sum::<f64>()
            }) + nalgebra::Matrix4::identity() * 1e-3;
            let jtr = nalgebra::Vector4::from_fn(|i, _| {
                columns[i].iter().zip(&r0).map(|(a, b)| a * b).sum::<f64>()
            });
            let Some(step) = jtj.cholesky().map(|c| c.solve(&jtr)) else {
                break;
            };
            p.iter_mut().zip(step.iter()).for_each(|(x, s)| *x -= s);
            if step.norm() < 1e-10 {
                break;
            }
        }
        p
    }
}

/// Median vertical misalignment of `matches` once rectified with the right camera at `hn`.
fn misalignment_with(rect: &Rectification, hn: &Isometry3<f64>, matches: &[Match]) -> f64 {
    let left = *rect.camera_pose(Side::Left);
    let right = left * hn.inverse();
    let Ok(new) = Rectification::new(
        &left,
        &right,
        rect.original(Side::Left),
        rect.original(Side::Right),
    ) else {
        return f64::NAN;
    };
    let row = |side: Side, ray: &Vector3<f64>| {
        let r = new.camera_from_rectified(side).inverse() * ray;
        new.intrinsics.fy * r.y / r.z + new.intrinsics.cy
    };
    median(
        matches
            .iter()
            .map(|m| (row(Side::Right, &m.right) - row(Side::Left, &m.left)).abs())
            .collect(),
    )
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// The extrinsics of a rectification's camera poses: the kinematics' (or the calibration's
/// in use) right←left at `eyes_deg`, for `getH` before any calibration.
pub fn extrinsics_of(rect: &Rectification, eyes_deg: [f64; 3]) -> StereoExtrinsics {
    StereoExtrinsics::from_poses(
        rect.camera_pose(Side::Left),
        rect.camera_pose(Side::Right),
        eyes_deg,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn the_model_is_the_start_at_zero_and_keeps_the_baseline_length() {
        let start = Isometry3::from_parts(
            Translation3::new(-0.068, 0.001, 0.002),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(0.01, -0.02, 0.0)),
        );
        let m = Model::new(&start);
        let same = m.pose(&[0.0; PARAMETERS]);
        assert!((same.translation.vector - start.translation.vector).norm() < 1e-15);
        assert!(same.rotation.angle_to(&start.rotation) < 1e-15);
        let moved = m.pose(&[0.001, 0.0, 0.01, -0.02]);
        let n = |p: &Isometry3<f64>| p.translation.vector.norm();
        assert!((n(&moved) - n(&start)).abs() < 1e-15);
    }
}

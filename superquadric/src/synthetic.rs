//! Synthetic single-view clouds of known superquadrics, for tests and benchmarks.

use nalgebra::{Point3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

use crate::superquadric::Superquadric;

/// A standard normal sample (Box-Muller).
fn gaussian(rng: &mut StdRng) -> f64 {
    let u: f64 = 1.0 - rng.random::<f64>();
    let v: f64 = rng.random();
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

/// A direction drawn evenly over the unit sphere.
fn direction(rng: &mut StdRng) -> Vector3<f64> {
    let z = 2.0 * rng.random::<f64>() - 1.0;
    let phi = std::f64::consts::TAU * rng.random::<f64>();
    let r = (1.0 - z * z).sqrt();
    Vector3::new(r * phi.cos(), r * phi.sin(), z)
}

/// A surface point (local frame) drawn from radial projection, with its outward normal
/// and its area per solid angle (`r^2 / cos` of the angle between ray and normal).
fn candidate(sq: &Superquadric, rng: &mut StdRng) -> (Vector3<f64>, Vector3<f64>, f64) {
    let d = direction(rng);
    let q = sq.local_surface_point(&d);
    let normal = Vector3::from(sq.shape().g_with_gradient(&q).dq).normalize();
    let cos = normal.dot(&d).max(1e-6);
    (q, normal, q.norm_squared() / cos)
}

/// A cloud of `n` points (root frame) as one camera at `viewpoint` sees `sq`: surface
/// points drawn evenly per area (radial projection corrected by rejection), kept where
/// the surface faces the camera (for a convex superquadric, exactly the visible half),
/// moved by isotropic gaussian noise of standard deviation `noise` (m). A fraction
/// `outliers` (0 to 1) of the `n` points are instead drawn evenly in the box three times
/// the superquadric's largest semi-axis around its centre. Deterministic in `seed`.
///
/// Returns fewer than `n` points only when the camera sees no surface (inside the
/// superquadric).
pub fn partial_cloud(
    sq: &Superquadric,
    n: usize,
    noise: f64,
    outliers: f64,
    seed: u64,
    viewpoint: Point3<f64>,
) -> Vec<Point3<f64>> {
    let mut rng = StdRng::seed_from_u64(seed);
    let rotation = sq.rotation();
    let camera = rotation.inverse_transform_vector(&(viewpoint.coords - sq.centre));
    let n_outliers = ((outliers.clamp(0.0, 1.0) * n as f64).round() as usize).min(n);
    let n_surface = n - n_outliers;
    // The largest area per solid angle, from a pilot draw (with 20% headroom).
    let peak = 1.2
        * (0..2000)
            .map(|_| candidate(sq, &mut rng).2)
            .fold(0.0, f64::max);
    let mut points = Vec::with_capacity(n);
    let mut tries = 0usize;
    while points.len() < n_surface && tries < 10_000 * n.max(1) {
        tries += 1;
        let (q, normal, area) = candidate(sq, &mut rng);
        if rng.random::<f64>() * peak > area || normal.dot(&(camera - q)) <= 0.0 {
            continue;
        }
        let jitter =
            Vector3::new(gaussian(&mut rng), gaussian(&mut rng), gaussian(&mut rng)) * noise;
        points.push(Point3::from(sq.centre + rotation * q + jitter));
    }
    let half = 3.0 * sq.axes.iter().copied().fold(0.0, f64::max);
    for _ in 0..n_outliers {
        let u = Vector3::from_fn(|_, _| rng.random_range(-half..half));
        points.push(Point3::from(sq.centre + u));
    }
    points
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_face_the_camera_and_lie_on_the_surface() {
        let sq = Superquadric::upright(
            Vector3::new(-0.35, 0.0, -0.1),
            0.5,
            [0.03, 0.04, 0.05],
            0.2,
            0.2,
        );
        let camera = Point3::new(0.0, 0.0, 0.3);
        let cloud = partial_cloud(&sq, 500, 0.0, 0.0, 3, camera);
        assert_eq!(cloud.len(), 500);
        let local_camera = sq.to_local(&camera);
        for p in &cloud {
            assert!(sq.radial_distance(p) < 1e-9);
            let q = sq.to_local(p);
            let normal = Vector3::from(sq.shape().g_with_gradient(&q).dq);
            assert!(normal.dot(&(local_camera - q)) > 0.0, "a hidden point");
        }
        // The camera is behind (+x) the object: the visible half leans towards it.
        let mean_x = cloud.iter().map(|p| p.x).sum::<f64>() / cloud.len() as f64;
        assert!(mean_x > sq.centre.x + 0.01, "{mean_x}");
        assert_eq!(
            partial_cloud(&sq, 500, 0.0, 0.0, 3, camera),
            cloud,
            "seeded"
        );
    }

    #[test]
    fn noise_and_outliers() {
        let sq = Superquadric::upright(
            Vector3::new(-0.35, 0.0, -0.1),
            0.0,
            [0.04, 0.04, 0.05],
            1.0,
            1.0,
        );
        let cloud = partial_cloud(&sq, 1000, 0.002, 0.02, 4, Point3::new(0.0, 0.0, 0.3));
        assert_eq!(cloud.len(), 1000);
        let near: Vec<f64> = cloud[..980].iter().map(|p| sq.radial_distance(p)).collect();
        let rms = (near.iter().map(|d| d * d).sum::<f64>() / 980.0).sqrt();
        assert!((0.0015..0.0025).contains(&rms), "rms {rms}");
        let far = cloud[980..]
            .iter()
            .filter(|p| sq.radial_distance(p) > 0.01)
            .count();
        assert!(far > 10, "{far} of 20 outliers away from the surface");
    }
}

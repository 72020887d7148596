//! Ray–superquadric intersection.
//!
//! The ray is clipped to the bounding box `[-a, a]`, the inside-outside function
//! `F(x) = (|x/a1|^(2/e2) + |y/a2|^(2/e2))^(e2/e1) + |z/a3|^(2/e1)` is sampled along the
//! clipped segment, and the first sign change of `F - 1` is bisected to machine precision.
//! Bisection only needs the sign of `F - 1`, so it is robust for sharp exponents (near 0.1),
//! where Newton steps on `F` overshoot. The normal is the normalised gradient of `F`.

use super::{Hit, Ray, ray_box};
use iolite_robots::math::{Point3, Vector3};

/// Samples of `F` along the part of the ray inside the bounding box.
const MARCH_STEPS: usize = 64;
/// Bisection steps after the first sign change (enough to reach f64 precision).
const BISECT_STEPS: usize = 60;

/// A superquadric centred at the origin of its frame, axes along x, y, z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Superquadric {
    /// Semi-axes a1 a2 a3, m.
    pub size: [f64; 3],
    /// Exponents e1 (along z) and e2 (in the xy plane).
    pub exponents: [f64; 2],
}

/// `x^e` for `x >= 0`, with the common exponents 1 and 2 done without `powf`.
#[inline]
fn pow(x: f64, e: f64) -> f64 {
    if e == 1.0 {
        x
    } else if e == 2.0 {
        x * x
    } else {
        x.powf(e)
    }
}

impl Superquadric {
    /// The inside-outside function: < 1 inside, 1 on the surface, > 1 outside.
    pub fn inside_outside(&self, p: &Point3) -> f64 {
        let [a1, a2, a3] = self.size;
        let [e1, e2] = self.exponents;
        let xy = pow((p.x / a1).abs(), 2.0 / e2) + pow((p.y / a2).abs(), 2.0 / e2);
        pow(xy, e2 / e1) + pow((p.z / a3).abs(), 2.0 / e1)
    }

    /// The outward unit normal at a surface point (the normalised gradient of `F`).
    pub fn normal(&self, p: &Point3) -> Vector3 {
        let [a1, a2, a3] = self.size;
        let [e1, e2] = self.exponents;
        let (x, y, z) = ((p.x / a1).abs(), (p.y / a2).abs(), (p.z / a3).abs());
        let pe = 2.0 / e2;
        let xy = (pow(x, pe) + pow(y, pe)).max(1e-300);
        let k = (2.0 / e1) * pow(xy, e2 / e1 - 1.0);
        let g = Vector3::new(
            k * pow(x, pe - 1.0) * p.x.signum() / a1,
            k * pow(y, pe - 1.0) * p.y.signum() / a2,
            (2.0 / e1) * pow(z, 2.0 / e1 - 1.0) * p.z.signum() / a3,
        );
        let n = g.norm();
        if n.is_finite() && n > 0.0 {
            g / n
        } else {
            // At a sharp edge the gradient is undefined: use the direction from the centre.
            p.coords.try_normalize(1e-300).unwrap_or(Vector3::z())
        }
    }

    /// The first hit of `ray` (in the superquadric frame) from outside, if any.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let [a1, a2, a3] = self.size;
        let pad = 1e-9;
        let hi = Point3::new(a1 + pad, a2 + pad, a3 + pad);
        let (t0, t1) = ray_box(ray, &(-hi), &hi)?;
        let f = |t: f64| self.inside_outside(&ray.at(t)) - 1.0;
        let mut prev_t = t0;
        if f(t0) <= 0.0 {
            // The ray starts inside: a camera is never inside an object, report no hit.
            return (t0 > 0.0).then(|| self.hit(ray, t0));
        }
        let dt = (t1 - t0) / MARCH_STEPS as f64;
        for i in 1..=MARCH_STEPS {
            let t = t0 + dt * i as f64;
            if f(t) <= 0.0 {
                let (mut lo, mut hi) = (prev_t, t);
                for _ in 0..BISECT_STEPS {
                    let mid = 0.5 * (lo + hi);
                    if mid <= lo || mid >= hi {
                        break;
                    }
                    if f(mid) <= 0.0 {
                        hi = mid;
                    } else {
                        lo = mid;
                    }
                }
                return Some(self.hit(ray, hi));
            }
            prev_t = t;
        }
        None
    }

    fn hit(&self, ray: &Ray, t: f64) -> Hit {
        let point = ray.at(t);
        let mut normal = self.normal(&point);
        if normal.dot(&ray.dir) > 0.0 {
            normal = -normal;
        }
        Hit { t, point, normal }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_hit_is_analytic() {
        let s = Superquadric {
            size: [0.05, 0.05, 0.05],
            exponents: [1.0, 1.0],
        };
        let ray = Ray::new(Point3::new(0.01, -0.02, -1.0), Vector3::new(0.0, 0.0, 1.0));
        let hit = s.intersect(&ray).unwrap();
        let z = -(0.05_f64 * 0.05 - 0.01 * 0.01 - 0.02 * 0.02).sqrt();
        assert!((hit.point.z - z).abs() < 1e-12, "{} vs {z}", hit.point.z);
        let n = hit.point.coords / 0.05;
        assert!((hit.normal - n).norm() < 1e-9);
        let miss = Ray::new(Point3::new(0.04, 0.04, -1.0), Vector3::z());
        assert!(s.intersect(&miss).is_none());
    }

    #[test]
    fn sharp_box_like_superquadric() {
        let s = Superquadric {
            size: [0.03, 0.04, 0.05],
            exponents: [0.11, 0.11],
        };
        // Nearly a box: a ray along z through (0.02, 0.03) hits close to the top face.
        let ray = Ray::new(Point3::new(0.02, 0.03, 1.0), -Vector3::z());
        let hit = s.intersect(&ray).unwrap();
        assert!((hit.point.z - 0.05).abs() < 1e-3, "{}", hit.point.z);
        assert!((s.inside_outside(&hit.point) - 1.0).abs() < 1e-6);
        assert!(hit.normal.z > 0.99, "{:?}", hit.normal);
        // Side face.
        let ray = Ray::new(Point3::new(1.0, 0.01, 0.0), -Vector3::x());
        let hit = s.intersect(&ray).unwrap();
        assert!((hit.point.x - 0.03).abs() < 1e-3 && hit.normal.x > 0.99);
    }
}

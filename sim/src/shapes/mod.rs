//! Ray intersection with the shapes of a scene, each in its own frame: superquadrics
//! (`superquadric.rs`), triangle meshes through parry3d's BVH (`mesh.rs`, the only file that
//! speaks parry's glam types) and the table top (`table.rs`).

mod mesh;
mod superquadric;
mod table;

pub use mesh::{Mesh, MeshError};
pub use superquadric::Superquadric;
pub use table::TableTop;

use iolite_robots::math::{Point3, Vector3};

/// A ray `origin + t * dir`; `dir` is unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Start point.
    pub origin: Point3,
    /// Unit direction.
    pub dir: Vector3,
}

impl Ray {
    /// The ray from `origin` along `dir` (normalised here).
    pub fn new(origin: Point3, dir: Vector3) -> Self {
        Self {
            origin,
            dir: dir.normalize(),
        }
    }

    /// The point at parameter `t`.
    pub fn at(&self, t: f64) -> Point3 {
        self.origin + self.dir * t
    }
}

/// Where a ray meets a shape, in the frame the ray was given in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray, m.
    pub t: f64,
    /// The hit point.
    pub point: Point3,
    /// Unit outward surface normal, facing the ray.
    pub normal: Vector3,
}

/// The parameter interval `[t0, t1]` (clipped to `t >= 0`) where the ray is inside the
/// axis-aligned box `[lo, hi]`, if any.
pub fn ray_box(ray: &Ray, lo: &Point3, hi: &Point3) -> Option<(f64, f64)> {
    let mut t0 = 0.0_f64;
    let mut t1 = f64::INFINITY;
    for k in 0..3 {
        let inv = 1.0 / ray.dir[k];
        let a = (lo[k] - ray.origin[k]) * inv;
        let b = (hi[k] - ray.origin[k]) * inv;
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        // NaN (a zero direction component with the origin on a face) keeps the bound.
        if a > t0 {
            t0 = a;
        }
        if b < t1 {
            t1 = b;
        }
        if t0 > t1 {
            return None;
        }
    }
    Some((t0, t1))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ray_box_clips() {
        let r = Ray::new(Point3::new(-2.0, 0.0, 0.0), Vector3::x());
        let (a, b) = ray_box(
            &r,
            &Point3::new(-1.0, -1.0, -1.0),
            &Point3::new(1.0, 1.0, 1.0),
        )
        .unwrap();
        assert!((a - 1.0).abs() < 1e-12 && (b - 3.0).abs() < 1e-12);
        let miss = Ray::new(Point3::new(-2.0, 2.0, 0.0), Vector3::x());
        assert!(
            ray_box(
                &miss,
                &Point3::new(-1.0, -1.0, -1.0),
                &Point3::new(1.0, 1.0, 1.0)
            )
            .is_none()
        );
    }
}

//! Ray–table intersection: a finite horizontal rectangle.

use super::{Hit, Ray};
use iolite_robots::math::Vector3;

/// The table top in its own frame: the rectangle `|x| <= half[0]`, `|y| <= half[1]`, `z = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TableTop {
    /// Half extents along x and y, m.
    pub half: [f64; 2],
}

impl TableTop {
    /// The hit of `ray` (in the table frame), if it meets the rectangle at `t > 0`.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        if ray.dir.z == 0.0 {
            return None;
        }
        let t = -ray.origin.z / ray.dir.z;
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let point = ray.at(t);
        if point.x.abs() > self.half[0] || point.y.abs() > self.half[1] {
            return None;
        }
        let normal = if ray.dir.z < 0.0 {
            Vector3::z()
        } else {
            -Vector3::z()
        };
        Some(Hit { t, point, normal })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iolite_robots::math::Point3;

    #[test]
    fn hits_inside_only() {
        let top = TableTop { half: [0.5, 0.5] };
        let ray = Ray::new(Point3::new(0.1, 0.2, 1.0), Vector3::new(0.0, 0.0, -1.0));
        let hit = top.intersect(&ray).unwrap();
        assert!((hit.t - 1.0).abs() < 1e-12 && hit.normal.z == 1.0);
        let out = Ray::new(Point3::new(0.6, 0.0, 1.0), -Vector3::z());
        assert!(top.intersect(&out).is_none());
    }
}

//! OpenCV's radial-tangential lens model (k1 k2 p1 p2) for [`Intrinsics`].

use nalgebra::Point3;

use crate::Intrinsics;

impl Intrinsics {
    /// Applies the distortion to normalized image coordinates (`x/z`, `y/z`), OpenCV's
    /// model with `r² = x² + y²`:
    ///
    /// `x' = x (1 + k1 r² + k2 r⁴) + 2 p1 x y + p2 (r² + 2 x²)`,
    /// `y' = y (1 + k1 r² + k2 r⁴) + p1 (r² + 2 y²) + 2 p2 x y`.
    pub fn distort_normalized(&self, x: f64, y: f64) -> (f64, f64) {
        let (xx, yy, xy) = (x * x, y * y, x * y);
        let r2 = xx + yy;
        let radial = 1.0 + r2 * (self.k1 + r2 * self.k2);
        let dx = 2.0 * self.p1 * xy + self.p2 * (r2 + 2.0 * xx);
        let dy = self.p1 * (r2 + 2.0 * yy) + 2.0 * self.p2 * xy;
        (x * radial + dx, y * radial + dy)
    }

    /// The pixel of a camera-frame point in the raw (distorted) image: normalize, distort,
    /// then apply `fx fy cx cy`. `None` for a point not in front of the camera.
    pub fn project_distorted(&self, p: &Point3<f64>) -> Option<(f64, f64)> {
        if !(p.z > 0.0 && p.iter().all(|v| v.is_finite())) {
            return None;
        }
        let (x, y) = self.distort_normalized(p.x / p.z, p.y / p.z);
        Some((self.fx * x + self.cx, self.fy * y + self.cy))
    }

    /// The undistorted pixel (what [`Intrinsics::project`] gives) of raw pixel (u, v): the
    /// inverse of [`Intrinsics::project_distorted`], by fixed-point iteration as OpenCV's
    /// `undistortPoints`. `None` for non-finite input or when the iteration does not settle
    /// (far outside the range where the model is invertible).
    pub fn undistort_pixel(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        if !(u.is_finite() && v.is_finite()) {
            return None;
        }
        let (xd, yd) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let (mut x, mut y) = (xd, yd);
        for _ in 0..100 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * self.k2);
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            (x, y) = ((xd - dx) / radial, (yd - dy) / radial);
            let (ex, ey) = self.distort_normalized(x, y);
            if !(ex.is_finite() && ey.is_finite()) {
                return None;
            }
            if (ex - xd).abs().max((ey - yd).abs()) < 1e-12 {
                return Some((self.fx * x + self.cx, self.fy * y + self.cy));
            }
        }
        None
    }
}

impl Intrinsics {
    /// The largest `r²` (normalized radius squared) up to which the radial factor keeps
    /// `r (1 + k1 r² + k2 r⁴)` increasing, so distortion maps rays one to one; beyond it the
    /// polynomial folds back and rays far outside the field of view would land inside the
    /// image. Infinite when it never folds (the shipped iCub values).
    pub(crate) fn monotonic_radius2(&self) -> f64 {
        // d/dr [r + k1 r³ + k2 r⁵] = 1 + 3 k1 s + 5 k2 s², s = r²; the first positive root.
        let (a, b) = (5.0 * self.k2, 3.0 * self.k1);
        let roots = if a == 0.0 {
            [-1.0 / b, f64::NAN]
        } else {
            let disc = b * b - 4.0 * a;
            if disc < 0.0 {
                return f64::INFINITY;
            }
            let q = disc.sqrt();
            [(-b - q) / (2.0 * a), (-b + q) / (2.0 * a)]
        };
        roots
            .into_iter()
            .filter(|s| *s > 0.0 && s.is_finite())
            .fold(f64::INFINITY, f64::min)
    }
}

#[cfg(test)]
mod tests {
    use crate::{Resolution, StereoIntrinsics};

    #[test]
    fn distortion_matches_worked_numbers_and_inverts() {
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let l = cams.left;
        // x = 0.3, y = -0.2 by hand: r² = 0.13, radial = 1 - 0.374173·0.13 + 0.205428·0.0169.
        let (x, y) = l.distort_normalized(0.3, -0.2);
        let radial = 1.0 - 0.374173 * 0.13 + 0.205428 * 0.0169;
        let ex = 0.3 * radial + 2.0 * 0.00282356 * 0.3 * -0.2 + 0.00270998 * (0.13 + 0.18);
        let ey = -0.2 * radial + 0.00282356 * (0.13 + 0.08) + 2.0 * 0.00270998 * 0.3 * -0.2;
        assert!((x - ex).abs() < 1e-15 && (y - ey).abs() < 1e-15);
        assert!((x - 0.28695).abs() < 1e-5, "{x}"); // barrel: pulled towards the centre
        for cam in [cams.left, cams.right] {
            for (u, v) in [(0.0, 0.0), (319.0, 239.0), (160.0, 120.0), (30.0, 200.0)] {
                let p = cam.back_project(u, v, 1.0).unwrap();
                let (du, dv) = cam.project_distorted(&p).unwrap();
                let (uu, uv) = cam.undistort_pixel(du, dv).unwrap();
                assert!((uu - u).abs() < 1e-6 && (uv - v).abs() < 1e-6, "{u} {v}");
            }
        }
        assert!(l.undistort_pixel(f64::NAN, 0.0).is_none());
        assert_eq!(cams.left.monotonic_radius2(), f64::INFINITY);
        assert_eq!(cams.right.monotonic_radius2(), f64::INFINITY);
        let folding = crate::Intrinsics {
            k1: -0.3,
            k2: 0.0,
            ..l
        };
        assert!((folding.monotonic_radius2() - 1.0 / 0.9).abs() < 1e-12);
        let quartic = crate::Intrinsics {
            k1: -0.3,
            k2: 0.01,
            ..l
        };
        let s = quartic.monotonic_radius2();
        assert!((1.0 - 0.9 * s + 0.05 * s * s).abs() < 1e-9 && s > 1.0);
        assert!(
            l.project_distorted(&nalgebra::Point3::new(0.0, 0.0, -1.0))
                .is_none()
        );
    }
}

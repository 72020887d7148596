//! Superquadrics and grasps over an image, at twice the camera's size so lines and marks
//! read well.

use iolite_grasp::GraspPlan;
use iolite_superquadric::Superquadric;
use nalgebra::Vector3;

/// A camera model: the pixel (u, v) at which a root-frame point is seen, `None` when it is
/// not (behind the camera).
pub type Projection<'a> = &'a dyn Fn(&Vector3<f64>) -> Option<(f64, f64)>;

/// The picture scale over the camera image.
const SCALE: u32 = 2;

/// A picture being drawn: the base image scaled up, and the camera to draw through.
pub struct GraspPicture<'a> {
    image: image::RgbImage,
    project: Projection<'a>,
}

impl<'a> GraspPicture<'a> {
    /// A picture over `base` (camera size), drawn through `project`.
    pub fn new(base: &image::RgbImage, project: Projection<'a>) -> Self {
        let (w, h) = base.dimensions();
        Self {
            image: image::imageops::resize(
                base,
                w * SCALE,
                h * SCALE,
                image::imageops::FilterType::Nearest,
            ),
            project,
        }
    }

    /// Draws `sq` as a yellow wireframe: 5 parallels and 8 meridians.
    pub fn superquadric(&mut self, sq: &Superquadric) {
        for curve in wireframe(sq) {
            self.polyline(&curve, [255, 230, 0], 1);
        }
    }

    /// Draws a plan: rejected candidates as small red marks, reachable ones as green
    /// squares, the chosen hand frame's axes (x red, y green, z blue, 5 cm).
    pub fn plan(&mut self, plan: &GraspPlan) {
        for r in &plan.rejected {
            if let Some(at) = self.at(&r.pose.translation.vector) {
                self.mark(at, 1, [230, 30, 30]);
            }
        }
        for g in &plan.ranked {
            if let Some(at) = self.at(&g.pose.translation.vector) {
                self.mark(at, 2, [40, 230, 40]);
            }
        }
        if let Some(best) = plan.best() {
            self.hand_frame(&best.pose);
        }
    }

    /// Draws a hand frame's axes (x red, y green, z blue, 5 cm).
    pub fn hand_frame(&mut self, pose: &nalgebra::Isometry3<f64>) {
        let o = pose.translation.vector;
        for (axis, c) in [
            (Vector3::x(), [255, 40, 40]),
            (Vector3::y(), [40, 255, 40]),
            (Vector3::z(), [60, 110, 255]),
        ] {
            let tip = o + pose.rotation * axis * 0.05;
            self.polyline(&[o, tip], c, 3);
        }
    }

    /// The finished picture.
    pub fn into_image(self) -> image::RgbImage {
        self.image
    }

    fn at(&self, p: &Vector3<f64>) -> Option<(f64, f64)> {
        let (u, v) = (self.project)(p)?;
        Some((u * f64::from(SCALE), v * f64::from(SCALE)))
    }

    fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        let img = &mut self.image;
        if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, image::Rgb(c));
        }
    }

    /// A line `width` pixels wide between two picture points.
    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3], width: i64) {
        let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).clamp(1, 4000);
        for s in 0..=steps {
            let t = s as f64 / steps as f64;
            let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            for dx in 0..width {
                for dy in 0..width {
                    self.put(x as i64 + dx, y as i64 + dy, c);
                }
            }
        }
    }

    /// A filled square mark of side `2 r + 1` with a black rim.
    fn mark(&mut self, (x, y): (f64, f64), r: i64, c: [u8; 3]) {
        for dx in -r - 1..=r + 1 {
            for dy in -r - 1..=r + 1 {
                let rim = dx.abs() > r || dy.abs() > r;
                self.put(
                    x as i64 + dx,
                    y as i64 + dy,
                    if rim { [0, 0, 0] } else { c },
                );
            }
        }
    }

    /// A polyline through root-frame points.
    fn polyline(&mut self, pts: &[Vector3<f64>], c: [u8; 3], width: i64) {
        for w in pts.windows(2) {
            if let (Some(a), Some(b)) = (self.at(&w[0]), self.at(&w[1])) {
                self.line(a, b, c, width);
            }
        }
    }
}

/// The superquadric's wireframe: 5 parallels and 8 meridians, root frame.
fn wireframe(sq: &Superquadric) -> Vec<Vec<Vector3<f64>>> {
    use std::f64::consts::{FRAC_PI_2, PI};
    let at = |eta: f64, omega: f64| sq.parametric_point(eta, omega);
    let mut curves = Vec::new();
    for k in 1..6 {
        let eta = -FRAC_PI_2 + PI * f64::from(k) / 6.0;
        curves.push(
            (0..=48)
                .map(|i| at(eta, 2.0 * PI * f64::from(i) / 48.0))
                .collect(),
        );
    }
    for k in 0..8 {
        let omega = 2.0 * PI * f64::from(k) / 8.0;
        curves.push(
            (0..=24)
                .map(|i| at(-FRAC_PI_2 + PI * f64::from(i) / 24.0, omega))
                .collect(),
        );
    }
    curves
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_wireframe_lies_on_the_surface_and_draws_where_it_projects() {
        let sq = Superquadric::upright(Vector3::new(0.0, 0.0, 1.0), 0.3, [0.1, 0.2, 0.3], 0.5, 0.8);
        for curve in wireframe(&sq) {
            for p in curve {
                let f = sq.in_out(&nalgebra::Point3::from(p));
                assert!((f - 1.0).abs() < 1e-6, "{f}");
            }
        }
        // A pinhole 100 px from the origin looking along +z.
        let project = |p: &Vector3<f64>| {
            (p.z > 0.0).then(|| (50.0 + 100.0 * p.x / p.z, 50.0 + 100.0 * p.y / p.z))
        };
        let base = image::RgbImage::new(100, 100);
        let mut pic = GraspPicture::new(&base, &project);
        pic.superquadric(&sq);
        let img = pic.into_image();
        assert_eq!(img.dimensions(), (200, 200));
        let yellow = img.pixels().filter(|p| p.0 == [255, 230, 0]).count();
        assert!(yellow > 100, "{yellow} wireframe pixels");
        assert_eq!(
            img.get_pixel(0, 0).0,
            [0, 0, 0],
            "nothing drawn far from it"
        );
    }
}

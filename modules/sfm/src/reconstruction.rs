//! The 3D geometry of one processed stereo frame: its rectification and disparity, and the
//! queries SFM answers from them (pixel to 3D point, flood fill, projection, triangulation).
//!
//! Pixels are pixels of the original left image (camcalib's output, undistorted, not
//! rectified), as in SFM. A pixel maps to the rectified left image through the rectifying
//! rotation; its disparity there (nearest pixel) gives the depth `f B / d` along the
//! rectified optical axis.

use std::collections::VecDeque;

use iolite_calib::{Rectification, Side};
use iolite_robots::math::{Point3, Vector3};
use iolite_robots::ray_midpoint;
use iolite_stereo::Disparity;

/// The frame a 3D point is given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraFrame {
    /// The left camera (SFM's `Point`/`Left`).
    Left,
    /// The right camera (`Right`).
    Right,
    /// The robot's root frame (`Root`, `Rect`, `Points`, `Flood3D`).
    Root,
}

/// Depths beyond this are not points (SFM discards points further than 10 m).
const MAX_DEPTH: f64 = 10.0;

/// A processed frame.
#[derive(Debug, Clone)]
pub struct Reconstruction {
    rect: Rectification,
    disparity: Disparity,
}

impl Reconstruction {
    /// The geometry of a frame rectified by `rect` whose rectified left disparity is
    /// `disparity`.
    pub fn new(rect: Rectification, disparity: Disparity) -> Self {
        Self { rect, disparity }
    }

    /// Makes this the geometry of the next frame, reusing the disparity's memory.
    pub fn replace(&mut self, rect: Rectification, disparity: &Disparity) {
        self.rect = rect;
        self.disparity.width = disparity.width;
        self.disparity.height = disparity.height;
        self.disparity.data.clone_from(&disparity.data);
    }

    /// The rectification of the frame.
    pub fn rectification(&self) -> &Rectification {
        &self.rect
    }

    /// The disparity of the rectified left image.
    pub fn disparity(&self) -> &Disparity {
        &self.disparity
    }

    /// The rectified left pixel that original left pixel (u, v) maps to.
    pub fn rectified_of_left(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        let k = self.rect.original(Side::Left);
        let ray = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        let r = self.rect.camera_from_rectified(Side::Left).inverse() * ray;
        self.rect.intrinsics.project(&Point3::from(r))
    }

    /// The point seen at rectified left pixel (ur, vr), in the rectified left frame; `None`
    /// where the disparity is invalid, not positive, or the depth beyond 10 m.
    pub fn rectified_point(&self, ur: f64, vr: f64) -> Option<Point3> {
        let (x, y) = (ur.round(), vr.round());
        if !(x >= 0.0 && y >= 0.0) {
            return None;
        }
        let d = f64::from(self.disparity.get(x as usize, y as usize));
        if !(d.is_finite() && d > 0.0) {
            return None;
        }
        let z = self.rect.depth_of_disparity(d);
        if z > MAX_DEPTH {
            return None;
        }
        let k = &self.rect.intrinsics;
        Some(Point3::new(
            (ur - k.cx) * z / k.fx,
            (vr - k.cy) * z / k.fy,
            z,
        ))
    }

    /// The point seen at original left pixel (u, v), in `frame`; `None` where there is no
    /// valid disparity.
    pub fn point(&self, u: f64, v: f64, frame: CameraFrame) -> Option<Point3> {
        if !(u.is_finite() && v.is_finite()) {
            return None;
        }
        let (ur, vr) = self.rectified_of_left(u, v)?;
        let root = self.rect.left * self.rectified_point(ur, vr)?;
        Some(match frame {
            CameraFrame::Root => root,
            CameraFrame::Left => self
                .rect
                .camera_pose(Side::Left)
                .inverse_transform_point(&root),
            CameraFrame::Right => self
                .rect
                .camera_pose(Side::Right)
                .inverse_transform_point(&root),
        })
    }

    /// The pixel of a root-frame point in the original image of `side` (no distortion, as
    /// the camcalib images).
    pub fn project(&self, side: Side, root: &Point3) -> Option<(f64, f64)> {
        let local = self.rect.camera_pose(side).inverse_transform_point(root);
        self.rect.original(side).project(&local)
    }

    /// The root-frame point of a match between original left pixel (ul, vl) and original
    /// right pixel (ur, vr): the midpoint of the closest approach of the two rays.
    pub fn triangulate(&self, ul: f64, vl: f64, ur: f64, vr: f64) -> Option<Point3> {
        let ray = |side: Side, u: f64, v: f64| {
            let k = self.rect.original(side);
            let pose = self.rect.camera_pose(side);
            let d = pose.rotation * Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
            (pose.translation.vector, d.normalize())
        };
        if ![ul, vl, ur, vr].iter().all(|x| x.is_finite()) {
            return None;
        }
        let (o1, d1) = ray(Side::Left, ul, vl);
        let (o2, d2) = ray(Side::Right, ur, vr);
        ray_midpoint(&o1, &d1, &o2, &d2)
    }

    /// SFM's `Flood3D`: the left pixels reached from the seed (u, v) through 8-neighbours whose
    /// root points are within `dist` of the point they were reached from, the seed first,
    /// each with its root point; at most `limit` pixels. `None` for an invalid seed.
    pub fn flood(
        &self,
        u: i64,
        v: i64,
        dist: f64,
        limit: usize,
    ) -> Option<Vec<(i64, i64, Point3)>> {
        let k = self.rect.original(Side::Left);
        let (w, h) = (i64::from(k.w), i64::from(k.h));
        let inside = |x: i64, y: i64| (0..w).contains(&x) && (0..h).contains(&y);
        if !(inside(u, v) && dist.is_finite() && dist >= 0.0) {
            return None;
        }
        let seed = self.point(u as f64, v as f64, CameraFrame::Root)?;
        let mut visited = vec![false; (w * h) as usize];
        visited[(v * w + u) as usize] = true;
        let mut region = vec![(u, v, seed)];
        let mut queue = VecDeque::from([(u, v, seed)]);
        while let Some((x, y, p)) = queue.pop_front() {
            for (nx, ny) in (-1..=1).flat_map(|dy| (-1..=1).map(move |dx| (x + dx, y + dy))) {
                if region.len() >= limit {
                    return Some(region);
                }
                if !inside(nx, ny) || visited[(ny * w + nx) as usize] {
                    continue;
                }
                visited[(ny * w + nx) as usize] = true;
                if let Some(q) = self.point(nx as f64, ny as f64, CameraFrame::Root)
                    && (q - p).norm() <= dist
                {
                    region.push((nx, ny, q));
                    queue.push_back((nx, ny, q));
                }
            }
        }
        Some(region)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iolite_calib::{Resolution, StereoIntrinsics};
    use nalgebra::{Isometry3, Translation3, UnitQuaternion};

    /// Two iCub-like cameras 68 mm apart looking along root x, verged 4 degrees, and the
    /// rectification; the disparity image is a fronto-parallel plane at depth `z`.
    fn plane(z: f64) -> Reconstruction {
        let look = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let eye = |x: f64, yaw: f64| {
            Isometry3::from_parts(
                Translation3::new(0.0, x, 0.0),
                look * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw.to_radians()),
            )
        };
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let rect = Rectification::new(
            &eye(-0.034, 2.0),
            &eye(0.034, -2.0),
            &cams.left,
            &cams.right,
        )
        .unwrap();
        // Fill the rectified disparity from the exact geometry of a plane z = const in the
        // rectified frame.
        let d = rect.disparity_at_depth(z) as f32;
        let disparity = Disparity {
            width: 320,
            height: 240,
            data: vec![d; 320 * 240],
        };
        Reconstruction::new(rect, disparity)
    }

    #[test]
    fn a_pixel_comes_back_on_its_ray_at_the_plane_depth() {
        let r = plane(0.5);
        let p = r.point(100.0, 80.0, CameraFrame::Root).unwrap();
        // The root point projects back to the same left pixel (up to the rounding of the
        // rectified pixel the disparity is read at, which does not move a plane point).
        let (u, v) = r.project(Side::Left, &p).unwrap();
        assert!(
            (u - 100.0).abs() < 1e-6 && (v - 80.0).abs() < 1e-6,
            "{u} {v}"
        );
        // Its depth in the rectified frame is the plane's.
        let local = r.rectification().left.inverse_transform_point(&p);
        assert!((local.z - 0.5).abs() < 1e-6, "{}", local.z); // f32 disparity
        // The left-camera and right-camera answers are the same point.
        let pl = r.point(100.0, 80.0, CameraFrame::Left).unwrap();
        let pr = r.point(100.0, 80.0, CameraFrame::Right).unwrap();
        let back_l = r.rectification().camera_pose(Side::Left) * pl;
        let back_r = r.rectification().camera_pose(Side::Right) * pr;
        assert!((back_l - p).norm() < 1e-9 && (back_r - p).norm() < 1e-9);
        // Triangulating the point's two projections gives it back.
        let (ur, vr) = r.project(Side::Right, &p).unwrap();
        let t = r.triangulate(100.0, 80.0, ur, vr).unwrap();
        assert!((t - p).norm() < 1e-9);
    }

    #[test]
    fn invalid_disparity_and_bad_input_give_no_point() {
        let mut r = plane(0.5);
        r.disparity.data.iter_mut().for_each(|d| *d = f32::INFINITY);
        assert!(r.point(100.0, 80.0, CameraFrame::Root).is_none());
        assert!(r.flood(100, 80, 0.004, 1000).is_none());
        let r = plane(0.5);
        assert!(r.point(f64::NAN, 80.0, CameraFrame::Root).is_none());
        assert!(r.flood(-1, 80, 0.004, 1000).is_none());
        assert!(r.flood(10, 10, f64::NAN, 1000).is_none());
        assert!(plane(20.0).point(160.0, 120.0, CameraFrame::Root).is_none());
    }

    #[test]
    fn flood_fills_a_plane_and_respects_the_limit() {
        let r = plane(0.5);
        // Neighbouring pixels on a plane 0.5 m away are about 2.3 mm apart.
        let region = r.flood(160, 120, 0.004, 500).unwrap();
        assert_eq!(region.len(), 500);
        assert_eq!((region[0].0, region[0].1), (160, 120));
        let none = r.flood(160, 120, 0.0001, 500).unwrap();
        assert_eq!(none.len(), 1, "a tiny distance keeps only the seed");
    }
}

//! Ray casting of one eye or a stereo pair: Lambert shading with one directional light and
//! ambient light, optional hard shadows, per-eye exposure gain, gaussian sensor noise. Rows
//! are rendered in parallel (rayon) and frames too; the noise of a pixel is a hash of
//! (seed, frame, eye, pixel, channel), so the result never depends on the thread schedule.

use iolite_robots::math::{Point3, Pose, Vector3};
use rayon::prelude::*;

use crate::scene::SceneError;
use crate::shapes::Ray;
use crate::texture::{color_at, hash, unit, value_noise};
use crate::world::{View, World};

/// Which eye.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Eye {
    /// The left camera.
    Left,
    /// The right camera.
    Right,
}

impl Eye {
    fn index(self) -> usize {
        match self {
            Self::Left => 0,
            Self::Right => 1,
        }
    }
}

/// One rendered image with its ground truth, row-major, `width * height` pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct EyeImage {
    /// Width, pixels.
    pub width: u32,
    /// Height, pixels.
    pub height: u32,
    /// RGB, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// 0 for background and table, `i + 1` for object `i`.
    pub labels: Vec<u16>,
    /// Depth along the optical axis (z in the camera frame), m; `+inf` where the ray meets
    /// nothing (neither the table nor an object).
    pub depth: Vec<f32>,
}

impl EyeImage {
    /// The label at pixel `(u, v)`, `None` outside the image.
    pub fn label(&self, u: u32, v: u32) -> Option<u16> {
        (u < self.width && v < self.height).then(|| self.labels[(v * self.width + u) as usize])
    }

    /// The depth at pixel `(u, v)`, `None` outside the image.
    pub fn depth_at(&self, u: u32, v: u32) -> Option<f32> {
        (u < self.width && v < self.height).then(|| self.depth[(v * self.width + u) as usize])
    }
}

/// A stereo frame with the encoders and eye poses it was rendered with.
#[derive(Debug, Clone, PartialEq)]
pub struct StereoFrame {
    /// Frame index.
    pub frame: u32,
    /// Torso encoders (yaw, roll, pitch), degrees.
    pub torso_deg: [f64; 3],
    /// Head encoders, degrees.
    pub head_deg: [f64; 6],
    /// Left camera pose in the root frame.
    pub left_pose: Pose,
    /// Right camera pose in the root frame.
    pub right_pose: Pose,
    /// Left image.
    pub left: EyeImage,
    /// Right image.
    pub right: EyeImage,
}

/// Renders the image that `view` sees, as eye `eye` of frame `frame` (these two only pick
/// the exposure gain and the noise).
pub fn render_eye(world: &World, view: &View, eye: Eye, frame: u32) -> EyeImage {
    let (w, h) = (view.intrinsics.w as usize, view.intrinsics.h as usize);
    let scene = world.scene();
    let gain = scene.exposure[eye.index()];
    let sigma = scene.noise_sigma;
    let noise_salt = hash(
        frame as i64,
        eye.index() as i64,
        0x51A7,
        scene.seed ^ 0xD1B5_4A32_D192_ED03,
    );
    let axis = view.pose.rotation * Vector3::z();
    let mut rgb = vec![0u8; w * h * 3];
    let mut labels = vec![0u16; w * h];
    let mut depth = vec![f32::INFINITY; w * h];
    rgb.par_chunks_mut(w * 3)
        .zip(labels.par_chunks_mut(w))
        .zip(depth.par_chunks_mut(w))
        .enumerate()
        .for_each(|(j, ((rgb_row, label_row), depth_row))| {
            for i in 0..w {
                let ray = view.ray(i as f64, j as f64);
                let color = match world.cast(&ray) {
                    Some(sh) => {
                        label_row[i] = sh.label;
                        depth_row[i] = (sh.hit.t * ray.dir.dot(&axis)) as f32;
                        shade(world, &sh.hit.point, &sh.hit.normal, sh.label, &sh.local)
                    }
                    None => sky(&ray.dir),
                };
                let pixel = (j * w + i) as i64;
                for (c, out) in rgb_row[i * 3..i * 3 + 3].iter_mut().enumerate() {
                    let n = if sigma > 0.0 {
                        sigma * gaussian(hash(pixel, c as i64, 0, noise_salt))
                    } else {
                        0.0
                    };
                    *out = (color[c] * gain * 255.0 + n).round().clamp(0.0, 255.0) as u8;
                }
            }
        });
    EyeImage {
        width: w as u32,
        height: h as u32,
        rgb,
        labels,
        depth,
    }
}

/// Renders both eyes of frame `frame`, with its encoders ([`World::encoders`]).
///
/// # Errors
/// [`SceneError::Gaze`] if the eye poses cannot be computed.
pub fn render_stereo(world: &World, frame: u32) -> Result<StereoFrame, SceneError> {
    let (torso_deg, head_deg) = world.encoders(frame);
    let (l, r) = world.views(&torso_deg, &head_deg)?;
    let (left, right) = rayon::join(
        || render_eye(world, &l, Eye::Left, frame),
        || render_eye(world, &r, Eye::Right, frame),
    );
    Ok(StereoFrame {
        frame,
        torso_deg,
        head_deg,
        left_pose: l.pose,
        right_pose: r.pose,
        left,
        right,
    })
}

/// Renders every frame of the scene in parallel, calling `progress` once per finished frame
/// (from any thread; a progress bar's `inc(1)` fits), and returns them in frame order.
///
/// # Errors
/// As [`render_stereo`].
pub fn render_frames(
    world: &World,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<StereoFrame>, SceneError> {
    (0..world.scene().frames)
        .into_par_iter()
        .map(|k| {
            let f = render_stereo(world, k);
            progress();
            f
        })
        .collect()
}

/// The linear RGB of a surface point: texture times (ambient + direct light if not shadowed).
fn shade(world: &World, p: &Point3, n: &Vector3, label: u16, local: &Point3) -> [f64; 3] {
    let scene = world.scene();
    let (texture, salt) = if label == 0 {
        (&scene.table.texture, 0x7AB1E)
    } else {
        let i = label as usize - 1;
        (&world.objects()[i].texture, 0x0B1EC7 + i as u64)
    };
    let albedo = color_at(texture, local, salt);
    let l = world.light();
    let ambient = scene.light.ambient;
    let mut direct = n.dot(&l).max(0.0) * (1.0 - ambient);
    if direct > 0.0 && scene.shadows {
        let shadow = Ray {
            origin: p + n * 1e-6,
            dir: l,
        };
        if world.occluded(&shadow) {
            direct = 0.0;
        }
    }
    let k = ambient + direct;
    [albedo[0] * k, albedo[1] * k, albedo[2] * k]
}

/// The background seen along `dir`: a grey room with a soft blotchy pattern.
fn sky(dir: &Vector3) -> [f64; 3] {
    let n = value_noise(&(dir * 12.0), 0x5C1E);
    let k = 0.35 + 0.15 * n + 0.1 * dir.z;
    [k, k * 0.98, k * 0.95]
}

/// A standard normal number from a 64-bit hash (Box–Muller on its two halves).
fn gaussian(h: u64) -> f64 {
    let u1 = ((h >> 32) as f64 + 1.0) / 4_294_967_297.0;
    let u2 = unit(h.rotate_left(32) & 0xFFFF_FFFF_0000_0000);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_has_unit_variance() {
        let n = 20000;
        let xs: Vec<f64> = (0..n).map(|i| gaussian(hash(i, 0, 0, 9))).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }
}

//! Rectification maps: for every pixel of a rectified image, where to sample the original
//! image, precomputed once so that rectifying a frame is a tight fixed-point loop.

use nalgebra::{Matrix3, UnitQuaternion};
use rayon::prelude::*;
use thiserror::Error;

use crate::{CalibError, Intrinsics, Rectification, Side};

/// Bits of the sub-pixel position kept per axis: sample positions are rounded to 1/128 px.
const FRAC_BITS: u32 = 7;
/// One pixel in sub-pixel units.
const ONE: u16 = 1 << FRAC_BITS;
/// Bits of the four bilinear weights, which add up to `1 << WEIGHT_BITS` for a valid pixel.
const WEIGHT_BITS: u32 = 2 * FRAC_BITS;
/// Rows handed to one rayon task: a 320x240 remap is split into 8 tasks.
const ROWS_PER_TASK: usize = 30;

/// Where one rectified pixel samples the original image, in fixed point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct Tap {
    /// Index (in pixels) of the top-left of the 2x2 neighbourhood; 0 for an invalid pixel.
    base: u32,
    /// Bilinear weights of top-left, top-right, bottom-left, bottom-right; all 0 for an
    /// invalid pixel (so it comes out black without a branch), else they sum to 2¹⁴.
    w: [u16; 4],
}

/// A remap call that does not fit the map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum RemapError {
    /// The source image is not the size of the camera the map was built for.
    #[error("source image is {got_w}x{got_h}, the map was built for {want_w}x{want_h}")]
    SourceSize {
        /// Width the map expects.
        want_w: u32,
        /// Height the map expects.
        want_h: u32,
        /// Width given.
        got_w: u32,
        /// Height given.
        got_h: u32,
    },
    /// A buffer's length does not match its image size.
    #[error("{buffer} buffer holds {got} bytes, expected {expected}")]
    BufferLength {
        /// `"source"` or `"destination"`.
        buffer: &'static str,
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
}

/// The rectification map of one camera: for every pixel (u, v) of the rectified image
/// (`rectification.intrinsics.w` x `h`), the pixel (x, y) of the original image it samples,
/// plus the fixed-point taps used by [`RectifyMap::remap_gray`] and
/// [`RectifyMap::remap_rgb_to_gray`].
///
/// Pixel coordinates are those of [`Intrinsics::project`]: pixel (i, j) of a buffer is at
/// (i, j), its centre. A rectified pixel is *valid* when its ray is in front of the original
/// camera and its source lies within `[0, w-1] x [0, h-1]` of the original image, so all four
/// bilinear neighbours exist; invalid pixels have a NaN source and come out 0.
///
/// # Performance
/// Building costs one rotation (and, if asked, one distortion) per pixel, spread over rayon's
/// threads. Remapping reads one 12-byte tap and four source bytes per pixel: 8-bit images are
/// interpolated with 14-bit weights from sample positions rounded to 1/128 px.
///
/// # Example
/// ```
/// # fn main() -> Result<(), Box<dyn std::error::Error>> {
/// use iolite_calib::{Rectification, RectifyMap, Resolution, Side, StereoIntrinsics};
/// use nalgebra::{Isometry3, Translation3, UnitQuaternion};
/// let cams = StereoIntrinsics::icub(Resolution::Qvga);
/// let at = |x: f64| Isometry3::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::identity());
/// let rect = Rectification::new(&at(-0.034), &at(0.034), &cams.left, &cams.right)?;
/// let map = RectifyMap::new(&rect, Side::Left, false)?;
/// let src = vec![200u8; 320 * 240];
/// let mut dst = vec![0u8; map.width() as usize * map.height() as usize];
/// map.remap_gray(&src, 320, 240, &mut dst)?;
/// let centre = (120 * 320 + 160) as usize;
/// assert!(map.is_valid(160, 120));
/// assert_eq!(dst[centre], 200);
/// # Ok(()) }
/// ```
#[derive(Debug, Clone)]
pub struct RectifyMap {
    side: Side,
    distortion: bool,
    /// Rectified image size.
    w: u32,
    h: u32,
    /// Original image size.
    src_w: u32,
    src_h: u32,
    /// Offsets of the right and lower neighbours (0 for a one-pixel-wide or -high source).
    step_x: usize,
    step_y: usize,
    sources: Vec<[f32; 2]>,
    taps: Vec<Tap>,
    valid: usize,
}

impl RectifyMap {
    /// The map of `side` of `rect`. With `apply_distortion` the original camera's k1 k2 p1 p2
    /// are applied (for raw images); without, the original image is taken as undistorted, as
    /// `/icub/camcalib/*/out` are and as SFM assumes by default (`useCalibrated 1`). Rays
    /// beyond the radius where the distortion polynomial stops increasing (it would fold far
    /// outside rays back into the image) are invalid.
    ///
    /// # Errors
    /// [`CalibError::Invalid`] for an image too large to index with 32 bits.
    pub fn new(
        rect: &Rectification,
        side: Side,
        apply_distortion: bool,
    ) -> Result<Self, CalibError> {
        let out = rect.intrinsics;
        let cam = *rect.original(side);
        let (w, h, src_w, src_h) = (out.w, out.h, cam.w, cam.h);
        let n = u32::try_from(u64::from(w) * u64::from(h))
            .ok()
            .and(u32::try_from(u64::from(src_w) * u64::from(src_h)).ok());
        if n.is_none() {
            return Err(CalibError::Invalid(
                "image too large for a rectification map".into(),
            ));
        }
        let rot: Matrix3<f64> = rect
            .camera_from_rectified(side)
            .to_rotation_matrix()
            .into_inner();
        let max_r2 = if apply_distortion {
            cam.monotonic_radius2()
        } else {
            f64::INFINITY
        };
        let mut map = Self {
            side,
            distortion: apply_distortion,
            w,
            h,
            src_w,
            src_h,
            step_x: usize::from(src_w > 1),
            step_y: if src_h > 1 { src_w as usize } else { 0 },
            sources: vec![[f32::NAN; 2]; w as usize * h as usize],
            taps: vec![Tap::default(); w as usize * h as usize],
            valid: 0,
        };
        let row_len = w as usize;
        map.sources
            .par_chunks_mut(row_len)
            .zip(map.taps.par_chunks_mut(row_len))
            .enumerate()
            .for_each(|(v, (sources, taps))| {
                // The ray of (u, v) is row + u · step, in camera coordinates.
                let yn = (v as f64 - out.cy) / out.fy;
                let row = rot * nalgebra::Vector3::new(-out.cx / out.fx, yn, 1.0);
                let step = rot.column(0) / out.fx;
                for (u, (s, t)) in sources.iter_mut().zip(taps.iter_mut()).enumerate() {
                    let ray = row + step * u as f64;
                    if let Some((x, y)) = source_of_ray(&cam, ray, apply_distortion, max_r2) {
                        *s = [x as f32, y as f32];
                        *t = tap(x, y, src_w, src_h);
                    }
                }
            });
        map.valid = map.taps.iter().filter(|t| t.w != [0; 4]).count();
        Ok(map)
    }

    /// The camera this map rectifies.
    pub fn side(&self) -> Side {
        self.side
    }

    /// Whether the original camera's distortion was applied.
    pub fn applies_distortion(&self) -> bool {
        self.distortion
    }

    /// Rectified image width, pixels.
    pub fn width(&self) -> u32 {
        self.w
    }

    /// Rectified image height, pixels.
    pub fn height(&self) -> u32 {
        self.h
    }

    /// Size of the original image the map samples, (w, h).
    pub fn source_size(&self) -> (u32, u32) {
        (self.src_w, self.src_h)
    }

    /// The original-image pixel that rectified pixel (u, v) samples; `None` for an invalid or
    /// out-of-range pixel.
    pub fn source(&self, u: u32, v: u32) -> Option<(f32, f32)> {
        let [x, y] = *self.sources.get(self.index(u, v)?)?;
        (!x.is_nan()).then_some((x, y))
    }

    /// The sources of all rectified pixels, row by row, `[x, y]` each; NaN for invalid pixels.
    pub fn sources(&self) -> &[[f32; 2]] {
        &self.sources
    }

    /// Whether rectified pixel (u, v) samples the original image (false outside the image).
    pub fn is_valid(&self, u: u32, v: u32) -> bool {
        self.index(u, v)
            .and_then(|i| self.taps.get(i))
            .is_some_and(|t| t.w != [0; 4])
    }

    /// How many rectified pixels are valid.
    pub fn valid_count(&self) -> usize {
        self.valid
    }

    /// The validity of every rectified pixel as a gray image: 255 valid, 0 invalid.
    pub fn valid_mask(&self) -> Vec<u8> {
        self.taps
            .iter()
            .map(|t| if t.w == [0; 4] { 0 } else { 255 })
            .collect()
    }

    /// Rectifies a gray image (`src_w` x `src_h`, one byte per pixel, rows packed) into `dst`
    /// (`width()` x `height()` bytes) by bilinear interpolation; invalid pixels become 0.
    ///
    /// # Errors
    /// [`RemapError`] when the sizes do not match the map.
    pub fn remap_gray(
        &self,
        src: &[u8],
        src_w: u32,
        src_h: u32,
        dst: &mut [u8],
    ) -> Result<(), RemapError> {
        self.check(src.len(), src_w, src_h, 1, dst.len())?;
        let (sx, sy) = (self.step_x, self.step_y);
        self.for_rows(dst, |dst, taps| {
            for (d, t) in dst.iter_mut().zip(taps) {
                let b = t.base as usize;
                let [w0, w1, w2, w3] = t.w.map(u32::from);
                let acc = u32::from(src[b]) * w0
                    + u32::from(src[b + sx]) * w1
                    + u32::from(src[b + sy]) * w2
                    + u32::from(src[b + sx + sy]) * w3;
                *d = ((acc + (1 << (WEIGHT_BITS - 1))) >> WEIGHT_BITS) as u8;
            }
        });
        Ok(())
    }

    /// Rectifies an RGB image (`src_w` x `src_h`, 3 interleaved bytes per pixel, rows packed)
    /// into a gray `dst` (`width()` x `height()` bytes): each channel is interpolated, then
    /// combined as `0.299 R + 0.587 G + 0.114 B` (weights in 14-bit fixed point; the result is
    /// within 1 of the exact rounded luma). Invalid pixels become 0.
    ///
    /// # Errors
    /// [`RemapError`] when the sizes do not match the map.
    pub fn remap_rgb_to_gray(
        &self,
        src: &[u8],
        src_w: u32,
        src_h: u32,
        dst: &mut [u8],
    ) -> Result<(), RemapError> {
        // Luma weights scaled by 2^14: 4899 + 9617 + 1868 = 16384.
        const R: u64 = 4899;
        const G: u64 = 9617;
        const B: u64 = 1868;
        const SHIFT: u32 = WEIGHT_BITS + 14;
        self.check(src.len(), src_w, src_h, 3, dst.len())?;
        let (sx, sy) = (3 * self.step_x, 3 * self.step_y);
        self.for_rows(dst, |dst, taps| {
            for (d, t) in dst.iter_mut().zip(taps) {
                let b = 3 * t.base as usize;
                let [w0, w1, w2, w3] = t.w.map(u32::from);
                let channel = |c: usize| {
                    u32::from(src[b + c]) * w0
                        + u32::from(src[b + sx + c]) * w1
                        + u32::from(src[b + sy + c]) * w2
                        + u32::from(src[b + sx + sy + c]) * w3
                };
                let acc = R * u64::from(channel(0))
                    + G * u64::from(channel(1))
                    + B * u64::from(channel(2));
                *d = ((acc + (1 << (SHIFT - 1))) >> SHIFT) as u8;
            }
        });
        Ok(())
    }

    fn index(&self, u: u32, v: u32) -> Option<usize> {
        (u < self.w && v < self.h).then(|| v as usize * self.w as usize + u as usize)
    }

    fn check(
        &self,
        src_len: usize,
        src_w: u32,
        src_h: u32,
        channels: usize,
        dst_len: usize,
    ) -> Result<(), RemapError> {
        if (src_w, src_h) != (self.src_w, self.src_h) {
            return Err(RemapError::SourceSize {
                want_w: self.src_w,
                want_h: self.src_h,
                got_w: src_w,
                got_h: src_h,
            });
        }
        let expected = self.src_w as usize * self.src_h as usize * channels;
        if src_len != expected {
            return Err(RemapError::BufferLength {
                buffer: "source",
                expected,
                got: src_len,
            });
        }
        let expected = self.taps.len();
        if dst_len != expected {
            return Err(RemapError::BufferLength {
                buffer: "destination",
                expected,
                got: dst_len,
            });
        }
        Ok(())
    }

    /// Runs `row` over bands of destination rows and their taps, in parallel.
    fn for_rows(&self, dst: &mut [u8], row: impl Fn(&mut [u8], &[Tap]) + Sync) {
        let band = ROWS_PER_TASK * self.w as usize;
        if band == 0 {
            return;
        }
        dst.par_chunks_mut(band)
            .zip(self.taps.par_chunks(band))
            .for_each(|(d, t)| row(d, t));
    }

    /// The taps, for comparing maps in tests.
    #[cfg(test)]
    fn same_taps(&self, other: &Self) -> bool {
        self.taps == other.taps
    }
}

/// The original-image pixel of a ray in camera coordinates; `None` behind the camera, past
/// the distortion's fold or outside the image.
fn source_of_ray(
    cam: &Intrinsics,
    ray: nalgebra::Vector3<f64>,
    distort: bool,
    max_r2: f64,
) -> Option<(f64, f64)> {
    if ray.z.is_nan() || ray.z <= 0.0 {
        return None;
    }
    let inv_z = 1.0 / ray.z;
    let (mut x, mut y) = (ray.x * inv_z, ray.y * inv_z);
    if distort {
        if x * x + y * y >= max_r2 {
            return None;
        }
        (x, y) = cam.distort_normalized(x, y);
    }
    let (px, py) = (cam.fx * x + cam.cx, cam.fy * y + cam.cy);
    let inside = px >= 0.0 && py >= 0.0 && px <= f64::from(cam.w - 1) && py <= f64::from(cam.h - 1);
    inside.then_some((px, py))
}

/// The fixed-point tap of source (x, y), which lies inside `[0, w-1] x [0, h-1]`.
fn tap(x: f64, y: f64, w: u32, h: u32) -> Tap {
    // Both are non-negative, so truncation floors and +0.5 rounds (without libm calls).
    let x0 = (x as u32).min(w.saturating_sub(2));
    let y0 = (y as u32).min(h.saturating_sub(2));
    let frac = |f: f64| ((f * f64::from(ONE) + 0.5) as u16).min(ONE);
    let a = frac(x - f64::from(x0));
    let b = frac(y - f64::from(y0));
    Tap {
        base: y0 * w + x0,
        w: [(ONE - a) * (ONE - b), a * (ONE - b), (ONE - a) * b, a * b],
    }
}

/// The maps of both eyes for the current rectification, rebuilt only when the geometry that
/// fixes them changes: for each eye the rotation from the rectified frame to the camera frame
/// ([`Rectification::camera_from_rectified`]) and the intrinsics (original and rectified).
/// Moving the neck or torso turns both cameras rigidly together, which changes none of these,
/// so the maps are kept; turning the eyes relative to each other (vergence, version) rebuilds.
///
/// # Example
/// ```
/// # fn main() -> Result<(), iolite_calib::CalibError> {
/// use iolite_calib::{Rectification, RectifyCache, Resolution, StereoIntrinsics};
/// use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
/// let cams = StereoIntrinsics::icub(Resolution::Qvga);
/// let at = |x: f64| Isometry3::from_parts(Translation3::new(x, 0.0, 0.0), UnitQuaternion::identity());
/// let mut cache = RectifyCache::new(false);
/// cache.update(&Rectification::new(&at(-0.034), &at(0.034), &cams.left, &cams.right)?)?;
/// // The head turns: both eyes move together, the maps stay.
/// let neck = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3);
/// let (l, r) = (neck * at(-0.034), neck * at(0.034));
/// cache.update(&Rectification::new(&l, &r, &cams.left, &cams.right)?)?;
/// assert_eq!(cache.rebuilds(), 1);
/// # Ok(()) }
/// ```
#[derive(Debug, Clone)]
pub struct RectifyCache {
    apply_distortion: bool,
    tolerance: f64,
    current: Option<Cached>,
    rebuilds: u64,
}

#[derive(Debug, Clone)]
struct Cached {
    rotations: [UnitQuaternion<f64>; 2],
    originals: [Intrinsics; 2],
    rectified: Intrinsics,
    maps: [RectifyMap; 2],
}

impl RectifyCache {
    /// Rotation change (rad) below which the maps are kept, by default.
    pub const DEFAULT_TOLERANCE: f64 = 1e-6;

    /// An empty cache whose maps apply the distortion or not (see [`RectifyMap::new`]).
    pub fn new(apply_distortion: bool) -> Self {
        Self {
            apply_distortion,
            tolerance: Self::DEFAULT_TOLERANCE,
            current: None,
            rebuilds: 0,
        }
    }

    /// Sets the rotation change (rad) below which the maps are kept. A negative or NaN
    /// tolerance rebuilds on every update.
    pub fn with_tolerance(mut self, tolerance: f64) -> Self {
        self.tolerance = tolerance;
        self
    }

    /// The maps (left, right) for `rect`, rebuilt if its rectified-to-camera rotations moved
    /// by more than the tolerance or its intrinsics changed since the maps were built.
    ///
    /// # Errors
    /// The errors of [`RectifyMap::new`]; the previous maps are then dropped.
    pub fn update(
        &mut self,
        rect: &Rectification,
    ) -> Result<(&RectifyMap, &RectifyMap), CalibError> {
        let rotations = Side::BOTH.map(|s| rect.camera_from_rectified(s));
        let originals = Side::BOTH.map(|s| *rect.original(s));
        let keep = self.current.as_ref().is_some_and(|c| {
            c.originals == originals
                && c.rectified == rect.intrinsics
                && c.rotations
                    .iter()
                    .zip(&rotations)
                    .all(|(a, b)| a.angle_to(b) <= self.tolerance)
        });
        if !keep {
            self.current = None;
            let d = self.apply_distortion;
            let (left, right) = rayon::join(
                || RectifyMap::new(rect, Side::Left, d),
                || RectifyMap::new(rect, Side::Right, d),
            );
            let (left, right) = (left?, right?);
            self.rebuilds += 1;
            self.current = Some(Cached {
                rotations,
                originals,
                rectified: rect.intrinsics,
                maps: [left, right],
            });
        }
        let [left, right] = &self
            .current
            .as_ref()
            .expect("the maps were kept or just built")
            .maps;
        Ok((left, right))
    }

    /// The current map of `side`, if [`RectifyCache::update`] has built one.
    pub fn map(&self, side: Side) -> Option<&RectifyMap> {
        self.current.as_ref().map(|c| &c.maps[side.index()])
    }

    /// How many times the maps were built.
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// Whether the maps apply the original cameras' distortion.
    pub fn applies_distortion(&self) -> bool {
        self.apply_distortion
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Resolution, StereoIntrinsics};
    use nalgebra::{Isometry3, Point3, Translation3, Vector3};

    fn verged_pair(vergence_deg: f64) -> (Isometry3<f64>, Isometry3<f64>) {
        // Two cameras 68 mm apart, each turned half the vergence inwards, slightly tilted.
        let tilt = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.1);
        let half = (vergence_deg / 2.0).to_radians();
        let l = Isometry3::from_parts(
            Translation3::new(-0.034, 0.0, 0.0),
            tilt * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), half),
        );
        let r = Isometry3::from_parts(
            Translation3::new(0.034, 0.0, 0.0),
            tilt * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -half),
        );
        (l, r)
    }

    /// A dark image with a Gaussian dot (sigma 1.5 px) centred at (x, y).
    fn dot_image(w: u32, h: u32, x: f64, y: f64) -> Vec<u8> {
        let mut img = vec![0u8; (w * h) as usize];
        for v in 0..h {
            for u in 0..w {
                let d2 = (f64::from(u) - x).powi(2) + (f64::from(v) - y).powi(2);
                img[(v * w + u) as usize] = (250.0 * (-d2 / (2.0 * 1.5 * 1.5)).exp()).round() as u8;
            }
        }
        img
    }

    /// The intensity-weighted centroid of the 11x11 window around the brightest pixel.
    fn centroid(img: &[u8], w: u32) -> (f64, f64) {
        let peak = (0..img.len()).max_by_key(|&i| img[i]).unwrap();
        let (pu, pv) = ((peak as u32 % w) as i64, (peak as u32 / w) as i64);
        let (mut sx, mut sy, mut s) = (0.0, 0.0, 0.0);
        for v in pv - 5..=pv + 5 {
            for u in pu - 5..=pu + 5 {
                let val = f64::from(img[(v * i64::from(w) + u) as usize]);
                sx += val * u as f64;
                sy += val * v as f64;
                s += val;
            }
        }
        (sx / s, sy / s)
    }

    #[test]
    fn a_dot_lands_where_the_rectification_projects_it() {
        let (l, r) = verged_pair(10.0);
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let rect = Rectification::new(&l, &r, &cams.left, &cams.right).unwrap();
        for distort in [false, true] {
            let map = RectifyMap::new(&rect, Side::Left, distort).unwrap();
            for p in [Point3::new(0.02, 0.05, 0.4), Point3::new(-0.08, -0.03, 0.6)] {
                let local = l.inverse_transform_point(&p);
                let (x, y) = if distort {
                    cams.left.project_distorted(&local).unwrap()
                } else {
                    cams.left.project(&local).unwrap()
                };
                let src = dot_image(320, 240, x, y);
                let mut dst = vec![0u8; 320 * 240];
                map.remap_gray(&src, 320, 240, &mut dst).unwrap();
                let (cu, cv) = centroid(&dst, 320);
                let (eu, ev) = rect.project(Side::Left, &p).unwrap();
                let err = ((cu - eu).powi(2) + (cv - ev).powi(2)).sqrt();
                assert!(err < 0.5, "distort {distort}: {cu} {cv} vs {eu} {ev}");
            }
        }
    }

    #[test]
    fn without_distortion_the_map_is_source_pixel() {
        let (l, r) = verged_pair(10.0);
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let rect = Rectification::new(&l, &r, &cams.left, &cams.right).unwrap();
        for side in Side::BOTH {
            let map = RectifyMap::new(&rect, side, false).unwrap();
            assert_eq!((map.width(), map.height()), (320, 240));
            assert_eq!(map.side(), side);
            assert!(!map.applies_distortion());
            for (u, v) in [(0, 0), (160, 120), (319, 239), (40, 200)] {
                let (x, y) = rect.source_pixel(side, f64::from(u), f64::from(v)).unwrap();
                let inside = (0.0..=319.0).contains(&x) && (0.0..=239.0).contains(&y);
                assert_eq!(map.is_valid(u, v), inside, "{u} {v}");
                if let Some((mx, my)) = map.source(u, v) {
                    assert!((f64::from(mx) - x).abs() < 1e-3 && (f64::from(my) - y).abs() < 1e-3);
                }
            }
            // The verged cameras do not cover the whole rectified image.
            assert!(map.valid_count() > 320 * 200 && map.valid_count() < 320 * 240);
            let mask = map.valid_mask();
            assert_eq!(
                mask.iter().filter(|&&m| m == 255).count(),
                map.valid_count()
            );
            assert!(!map.is_valid(320, 0) && map.source(0, 240).is_none());
        }
    }

    #[test]
    fn distortion_round_trip_with_the_shipped_values() {
        let (l, r) = verged_pair(6.0);
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let rect = Rectification::new(&l, &r, &cams.left, &cams.right).unwrap();
        for side in Side::BOTH {
            let cam = rect.original(side);
            assert!(cam.k1 != 0.0 && cam.p1 != 0.0);
            let map = RectifyMap::new(&rect, side, true).unwrap();
            let mut checked = 0;
            for v in (0..240).step_by(7) {
                for u in (0..320).step_by(9) {
                    let Some((x, y)) = map.source(u, v) else {
                        continue;
                    };
                    // Undistorting the raw pixel the map samples gives back the ideal one.
                    let (ux, uy) = cam.undistort_pixel(f64::from(x), f64::from(y)).unwrap();
                    let (ix, iy) = rect.source_pixel(side, f64::from(u), f64::from(v)).unwrap();
                    assert!((ux - ix).abs() < 2e-3 && (uy - iy).abs() < 2e-3, "{u} {v}");
                    checked += 1;
                }
            }
            assert!(checked > 900, "{checked}");
        }
    }

    #[test]
    fn rgb_luma_and_outside_pixels() {
        let (l, r) = verged_pair(10.0);
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let rect = Rectification::new(&l, &r, &cams.left, &cams.right).unwrap();
        let map = RectifyMap::new(&rect, Side::Right, false).unwrap();
        let rgb: Vec<u8> = (0..320 * 240).flat_map(|_| [200u8, 100, 30]).collect();
        let mut dst = vec![7u8; 320 * 240];
        map.remap_rgb_to_gray(&rgb, 320, 240, &mut dst).unwrap();
        let luma = (0.299f64 * 200.0 + 0.587 * 100.0 + 0.114 * 30.0).round() as u8;
        for (i, &g) in dst.iter().enumerate() {
            let (u, v) = ((i % 320) as u32, (i / 320) as u32);
            if map.is_valid(u, v) {
                assert!(g.abs_diff(luma) <= 1, "{g} vs {luma}");
            } else {
                assert_eq!(g, 0);
            }
        }
        // A horizontal ramp is interpolated linearly.
        let ramp: Vec<u8> = (0..320 * 240)
            .map(|i| ((i % 320) * 255 / 319) as u8)
            .collect();
        map.remap_gray(&ramp, 320, 240, &mut dst).unwrap();
        let (x, _) = map.source(100, 100).unwrap();
        let want = f64::from(x) * 255.0 / 319.0;
        assert!((f64::from(dst[100 * 320 + 100]) - want).abs() <= 1.0);
    }

    #[test]
    fn size_mismatches_are_errors() {
        let (l, r) = verged_pair(10.0);
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let rect = Rectification::new(&l, &r, &cams.left, &cams.right).unwrap();
        let map = RectifyMap::new(&rect, Side::Left, false).unwrap();
        let mut dst = vec![0u8; 320 * 240];
        assert_eq!(
            map.remap_gray(&[0; 640 * 480], 640, 480, &mut dst),
            Err(RemapError::SourceSize {
                want_w: 320,
                want_h: 240,
                got_w: 640,
                got_h: 480
            })
        );
        assert_eq!(
            map.remap_gray(&[0; 10], 320, 240, &mut dst),
            Err(RemapError::BufferLength {
                buffer: "source",
                expected: 320 * 240,
                got: 10
            })
        );
        assert!(matches!(
            map.remap_rgb_to_gray(&[0; 320 * 240], 320, 240, &mut dst),
            Err(RemapError::BufferLength {
                buffer: "source",
                ..
            })
        ));
        assert!(matches!(
            map.remap_gray(&[0; 320 * 240], 320, 240, &mut dst[1..]),
            Err(RemapError::BufferLength {
                buffer: "destination",
                ..
            })
        ));
    }

    #[test]
    fn tiny_images_do_not_panic() {
        let one = crate::Intrinsics {
            w: 1,
            h: 1,
            fx: 1.0,
            fy: 1.0,
            cx: 0.0,
            cy: 0.0,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
        };
        let (l, r) = verged_pair(0.0);
        let rect = Rectification::new(&l, &r, &one, &one).unwrap();
        for side in Side::BOTH {
            let map = RectifyMap::new(&rect, side, true).unwrap();
            let mut dst = [9u8];
            map.remap_gray(&[77], 1, 1, &mut dst).unwrap();
            map.remap_rgb_to_gray(&[1, 2, 3], 1, 1, &mut dst).unwrap();
        }
    }

    #[test]
    fn cache_keeps_maps_when_the_head_moves_and_rebuilds_when_the_eyes_verge() {
        let cams = StereoIntrinsics::icub(Resolution::Qvga);
        let rectify = |(l, r): (Isometry3<f64>, Isometry3<f64>)| {
            Rectification::new(&l, &r, &cams.left, &cams.right).unwrap()
        };
        let mut cache = RectifyCache::new(false);
        assert!(cache.map(Side::Left).is_none());
        let first = rectify(verged_pair(10.0));
        let (left0, right0) = cache.update(&first).unwrap();
        let (left0, right0) = (left0.clone(), right0.clone());
        assert_eq!(cache.rebuilds(), 1);
        // Neck and torso: one rigid transform applied to both camera poses.
        let body = Isometry3::from_parts(
            Translation3::new(0.1, -0.3, 0.5),
            UnitQuaternion::from_euler_angles(0.4, -0.2, 1.1),
        );
        let (l, r) = verged_pair(10.0);
        let moved = rectify((body * l, body * r));
        assert!((moved.left.translation.vector - first.left.translation.vector).norm() > 0.1);
        let (left1, right1) = cache.update(&moved).unwrap();
        assert!(left1.same_taps(&left0) && right1.same_taps(&right0));
        assert_eq!(cache.rebuilds(), 1, "a rigid head motion must not rebuild");
        // A map built afresh for the moved head agrees with the kept one.
        let fresh = RectifyMap::new(&moved, Side::Left, false).unwrap();
        assert_eq!(fresh.valid_count(), left0.valid_count());
        for (a, b) in fresh.sources().iter().zip(left0.sources()) {
            assert_eq!(a[0].is_nan(), b[0].is_nan());
            if !a[0].is_nan() {
                assert!((a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3);
            }
        }
        // The eyes verge by half a degree more: rebuilt, and the maps change.
        let verged = rectify(verged_pair(10.5));
        let (left2, _) = cache.update(&verged).unwrap();
        assert!(!left2.same_taps(&left0));
        assert_eq!(cache.rebuilds(), 2);
        cache.update(&verged).unwrap();
        assert_eq!(cache.rebuilds(), 2);
        // Other intrinsics rebuild too; a NaN tolerance rebuilds every time.
        let vga = StereoIntrinsics::icub(Resolution::Vga);
        let (l, r) = verged_pair(10.5);
        let big = Rectification::new(&l, &r, &vga.left, &vga.right).unwrap();
        assert_eq!(cache.update(&big).unwrap().0.width(), 640);
        assert_eq!(cache.rebuilds(), 3);
        let mut always = RectifyCache::new(true).with_tolerance(f64::NAN);
        always.update(&verged).unwrap();
        always.update(&verged).unwrap();
        assert_eq!(always.rebuilds(), 2);
        assert!(always.map(Side::Right).unwrap().applies_distortion());
    }
}

//! The stereo pipeline of `sfm` without ports: one stereo frame (images and encoders) in, its
//! rectified disparity, 3D geometry and root-frame cloud out. The module and offline tools
//! (`iolite eval-seg`) run the same code.

use std::path::{Path, PathBuf};

use iolite_calib::{
    Intrinsics, Rectification, RectifyCache, RectifyMap, Resolution, Side, StereoCalibration,
    StereoExtrinsics, parse_stereo_disparity_ini,
};
use iolite_ports::{CameraView, ModuleError, PixelFormat, PointXyzRgb, StereoHeader};
use iolite_robots::{Head, Kinematics, Version};
use iolite_stereo::{GrayImage, Matcher, Params};

use crate::SfmSettings;
use crate::recalibrate::{Recalibration, extrinsics_of, recalibrate};
use crate::reconstruction::Reconstruction;

/// Errors of the module's configuration.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SfmModuleError {
    /// A setting is wrong.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// A calibration file could not be used.
    #[error("{path}: {reason}")]
    Calibration {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Counters of the pipeline, for `stats`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SfmStats {
    /// Stereo frames matched.
    pub frames: u64,
    /// Pairs dropped because their images were taken too far apart.
    pub dropped_pairs: u64,
    /// Frames refused (bad image layout, sizes without a calibration, non-finite encoders).
    pub bad_frames: u64,
    /// Rectification map rebuilds (the eyes moved relative to each other).
    pub map_rebuilds: u64,
    /// Time of the last frame (rectify, match, publish), seconds.
    pub last_frame_s: f64,
}

/// What became of a stereo frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Matched: its geometry is [`StereoPipeline::last`].
    Matched,
    /// Its images were taken too far apart (counted in [`SfmStats::dropped_pairs`]).
    Dropped,
    /// It cannot be used, for this reason.
    Refused(String),
}

fn calibration_error(path: &Path, reason: impl ToString) -> SfmModuleError {
    SfmModuleError::Calibration {
        path: path.to_owned(),
        reason: reason.to_string(),
    }
}

/// Reads the cameras file (`.ron`: iolite's calibration; else an `icubEyes.ini`) and the
/// SFM file's extrinsics.
fn load_calibration(s: &SfmSettings) -> Result<Option<StereoCalibration>, SfmModuleError> {
    let mut calibration = match &s.cameras_file {
        None => None,
        Some(path) => {
            Some(StereoCalibration::from_file(path).map_err(|e| calibration_error(path, e))?)
        }
    };
    if let Some(path) = &s.sfm_file {
        let text = std::fs::read_to_string(path).map_err(|e| calibration_error(path, e))?;
        let extrinsics: StereoExtrinsics =
            parse_stereo_disparity_ini(&text).map_err(|e| calibration_error(path, e))?;
        match calibration.as_mut() {
            Some(c) => c.extrinsics = Some(extrinsics),
            None => {
                return Err(SfmModuleError::Setting(
                    "sfm_file needs a cameras_file (the intrinsics the extrinsics were calibrated with)"
                        .into(),
                ));
            }
        }
    }
    Ok(calibration)
}

/// Stereo frames to disparity and 3D points, with the calibration, rectification maps and
/// matcher kept from frame to frame.
pub struct StereoPipeline {
    head: Head,
    /// The calibration in use: the configured one, or the default for the last image size.
    calibration: Option<StereoCalibration>,
    /// Whether `calibration` came from the settings (then other image sizes are refused).
    configured_calibration: bool,
    settings: SfmSettings,
    cache: RectifyCache,
    matcher: Option<Matcher>,
    rect_left: Vec<u8>,
    rect_right: Vec<u8>,
    last: Option<Reconstruction>,
    /// Eye tilt, version and vergence of the last matched frame, degrees.
    last_eyes: [f64; 3],
    stats: SfmStats,
}

impl StereoPipeline {
    /// A pipeline with `settings` (head version, calibration files, matcher range, ...).
    ///
    /// # Errors
    /// A bad setting, or a calibration file that cannot be read or parsed.
    pub fn new(s: SfmSettings) -> Result<Self, ModuleError> {
        let version: Version = s.head_version.parse()?;
        if !(s.max_pair_dt.is_finite() && s.max_pair_dt >= 0.0) {
            return Err(SfmModuleError::Setting("max_pair_dt must be >= 0".into()).into());
        }
        if let Some(n) = s.num_disp {
            Params {
                max_disp: n,
                ..Params::default()
            }
            .validate()?;
        }
        let calibration = load_calibration(&s)?;
        let model = Kinematics::new(version, s.urdf.as_deref())
            .map_err(|e| SfmModuleError::Setting(e.to_string()))?;
        let head = model
            .head()
            .map_err(|e| SfmModuleError::Setting(e.to_string()))?;
        log::info!("head: {}", model.describe());
        Ok(Self {
            head,
            configured_calibration: calibration.is_some(),
            calibration,
            cache: RectifyCache::new(s.apply_distortion),
            settings: s,
            matcher: None,
            rect_left: Vec::new(),
            rect_right: Vec::new(),
            last_eyes: [0.0; 3],
            last: None,
            stats: SfmStats::default(),
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &SfmSettings {
        &self.settings
    }

    /// The counters.
    pub fn stats(&self) -> &SfmStats {
        &self.stats
    }

    /// The counters, to update.
    pub fn stats_mut(&mut self) -> &mut SfmStats {
        &mut self.stats
    }

    /// The geometry of the last matched frame.
    pub fn last(&self) -> Option<&Reconstruction> {
        self.last.as_ref()
    }

    /// The matcher, once a frame has been matched.
    pub fn matcher_mut(&mut self) -> Option<&mut Matcher> {
        self.matcher.as_mut()
    }

    /// Searches `n` disparities from the next frame on.
    ///
    /// # Errors
    /// The matcher refuses the range.
    pub fn set_num_disp(&mut self, n: usize) -> Result<(), ModuleError> {
        let mut params = self
            .matcher
            .as_ref()
            .map_or_else(Params::default, |m| *m.params());
        params.max_disp = n;
        params.fill_holes = self.settings.fill_holes;
        params.validate()?;
        self.settings.num_disp = Some(n);
        if let Some(m) = self.matcher.as_mut() {
            m.set_params(params)?;
        }
        Ok(())
    }

    /// The intrinsics (left, right) for images of `w` x `h`: the configured calibration, or
    /// icub-main's default for that size (looked up once per size, not per frame).
    fn intrinsics(&mut self, w: u32, h: u32) -> Result<(Intrinsics, Intrinsics), String> {
        let fits = |c: &StereoCalibration| {
            (c.left.w, c.left.h) == (w, h) && (c.right.w, c.right.h) == (w, h)
        };
        if !self.calibration.as_ref().is_some_and(fits) {
            if self.configured_calibration {
                let c = self.calibration.as_ref().expect("configured");
                return Err(format!(
                    "{w}x{h} images, but the calibration is for {}x{}",
                    c.left.w, c.left.h
                ));
            }
            self.calibration = Some(match (w, h) {
                (320, 240) => StereoCalibration::icub(Resolution::Qvga),
                (640, 480) => StereoCalibration::icub(Resolution::Vga),
                _ => {
                    return Err(format!(
                        "{w}x{h} images: iCub's default calibration is for 320x240 and 640x480; give a cameras_file"
                    ));
                }
            });
        }
        let c = self.calibration.as_ref().expect("set above");
        Ok((c.left, c.right))
    }

    /// Rectifies and matches one frame (`h` and its `payload`: the left rows, then the right
    /// rows), keeping its geometry for [`StereoPipeline::last`]. A dropped or refused frame
    /// leaves the last geometry as it was and is counted.
    ///
    /// # Errors
    /// Only failures of the machinery (a remap or matcher error); a bad frame is an
    /// [`Outcome::Refused`].
    pub fn process(&mut self, h: &StereoHeader, payload: &[u8]) -> Result<Outcome, ModuleError> {
        let outcome = self.match_frame(h, payload)?;
        match &outcome {
            Outcome::Matched => self.stats.frames += 1,
            Outcome::Dropped => self.stats.dropped_pairs += 1,
            Outcome::Refused(_) => self.stats.bad_frames += 1,
        }
        Ok(outcome)
    }

    fn match_frame(&mut self, h: &StereoHeader, payload: &[u8]) -> Result<Outcome, ModuleError> {
        let (l, r) = (h.left, h.right);
        if !l.is_consistent(payload.len())
            || !r.is_consistent(payload.len().saturating_sub(l.byte_len()))
        {
            return Ok(Outcome::Refused(
                "image layout does not match the payload".into(),
            ));
        }
        if (l.width, l.height, l.format) != (r.width, r.height, r.format) {
            return Ok(Outcome::Refused(
                "left and right images differ in size or format".into(),
            ));
        }
        let format = match l.pixel_format() {
            Some(f @ (PixelFormat::Rgb8 | PixelFormat::Mono8)) => f,
            _ => return Ok(Outcome::Refused("images must be rgb or mono".into())),
        };
        let packed = l.width as usize * format.bytes_per_pixel();
        if l.row_bytes as usize != packed || r.row_bytes as usize != packed {
            return Ok(Outcome::Refused(
                "padded image rows are not supported".into(),
            ));
        }
        if (l.stamp - r.stamp).abs() > self.settings.max_pair_dt {
            log::warn!(
                "dropped a pair taken {:.1} ms apart (max_pair_dt {:.1} ms); {} dropped so far",
                (l.stamp - r.stamp).abs() * 1e3,
                self.settings.max_pair_dt * 1e3,
                self.stats.dropped_pairs + 1
            );
            return Ok(Outcome::Dropped);
        }
        let (il, ir) = match self.intrinsics(l.width, l.height) {
            Ok(i) => i,
            Err(why) => return Ok(Outcome::Refused(why)),
        };
        let (left_pose, right_pose) = match self.head.eye_poses(&h.torso, &h.head) {
            Ok(p) => p,
            Err(e) => return Ok(Outcome::Refused(format!("eye poses: {e}"))),
        };
        let eyes = [h.head[3], h.head[4], h.head[5]];
        let right_pose = match self
            .calibration
            .as_ref()
            .and_then(|c| c.extrinsics.as_ref())
        {
            Some(x) => match x.right_pose(&left_pose, eyes) {
                Ok(p) => p,
                Err(e) => return Ok(Outcome::Refused(format!("extrinsics: {e}"))),
            },
            None => right_pose,
        };
        let rect = match Rectification::new(&left_pose, &right_pose, &il, &ir) {
            Ok(rect) => rect,
            Err(e) => return Ok(Outcome::Refused(format!("rectification: {e}"))),
        };
        let (lb, rb) = payload.split_at(l.byte_len());
        let rb = &rb[..r.byte_len()];
        let before = self.cache.rebuilds();
        let (lmap, rmap) = self.cache.update(&rect)?;
        let (w, hh) = (lmap.width() as usize, lmap.height() as usize);
        self.rect_left.resize(w * hh, 0);
        self.rect_right.resize(w * hh, 0);
        if format == PixelFormat::Rgb8 {
            lmap.remap_rgb_to_gray(lb, l.width, l.height, &mut self.rect_left)?;
            rmap.remap_rgb_to_gray(rb, r.width, r.height, &mut self.rect_right)?;
        } else {
            lmap.remap_gray(lb, l.width, l.height, &mut self.rect_left)?;
            rmap.remap_gray(rb, r.width, r.height, &mut self.rect_right)?;
        }
        self.stats.map_rebuilds += self.cache.rebuilds() - before;
        if self.matcher.is_none() {
            // SFM's default range: 96 disparities up to 320 pixels wide, 128 above.
            let max_disp = self
                .settings
                .num_disp
                .unwrap_or(if l.width <= 320 { 96 } else { 128 });
            self.matcher = Some(Matcher::new(Params {
                max_disp,
                fill_holes: self.settings.fill_holes,
                ..Params::default()
            })?);
        }
        let matcher = self.matcher.as_mut().expect("made above");
        let disparity = matcher.compute(
            &GrayImage::new(w, hh, &self.rect_left)?,
            &GrayImage::new(w, hh, &self.rect_right)?,
        )?;
        match &mut self.last {
            Some(last) => last.replace(rect, disparity),
            None => self.last = Some(Reconstruction::new(rect, disparity.clone())),
        }
        self.last_eyes = eyes;
        Ok(Outcome::Matched)
    }

    /// SFM's `calibrate`: estimates the extrinsics again from the last matched pair and uses
    /// them from the next frame on (see [`crate::recalibrate`]).
    ///
    /// # Errors
    /// A reason: no frame yet, or the pair does not allow it.
    pub fn recalibrate(&mut self) -> Result<Recalibration, String> {
        let last = self
            .last
            .as_ref()
            .ok_or("no stereo frame has been matched yet")?;
        let rect = last.rectification();
        let size = (rect.intrinsics.w as usize, rect.intrinsics.h as usize);
        let max_disp = self.matcher.as_ref().map_or(96, |m| m.params().max_disp);
        let found = recalibrate(
            rect,
            &self.rect_left,
            &self.rect_right,
            size,
            max_disp,
            self.last_eyes,
        )?;
        let calibration = self
            .calibration
            .as_mut()
            .ok_or("no calibration is in use")?;
        calibration.extrinsics = Some(found.extrinsics);
        Ok(found)
    }

    /// SFM's `getH`: the extrinsics in use at the last frame's eye angles (calibrated, or the
    /// kinematics' when none is), `None` before the first frame.
    pub fn extrinsics(&self) -> Option<StereoExtrinsics> {
        let last = self.last.as_ref()?;
        let calibrated = self.calibration.as_ref().and_then(|c| c.extrinsics);
        Some(match calibrated {
            Some(x) => StereoExtrinsics {
                hn: x.hn_at(self.last_eyes).ok()?,
                eyes_deg: self.last_eyes,
            },
            None => extrinsics_of(last.rectification(), self.last_eyes),
        })
    }

    /// SFM's `save`: writes the extrinsics in use to `sfm_file` (its `[STEREO_DISPARITY]`
    /// group, the rest of the file kept), the old file kept beside it as a backup. Returns the
    /// file and the backup.
    ///
    /// # Errors
    /// A reason: no frame yet, no `sfm_file`, or the file cannot be written.
    pub fn save_extrinsics(&self) -> Result<(PathBuf, Option<PathBuf>), String> {
        let extrinsics = self
            .extrinsics()
            .ok_or("no stereo frame has been matched yet")?;
        let path = self
            .settings
            .sfm_file
            .clone()
            .ok_or("no sfm_file is set: give one (SFM.ini) to save to")?;
        let backup = iolite_calib::save_stereo_disparity(&path, &extrinsics)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        Ok((path, backup))
    }

    /// The left camera of the last matched frame, as a cloud's [`CameraView`] (its original,
    /// unrectified image: the one segmentation modules label).
    pub fn left_view(&self) -> CameraView {
        self.last
            .as_ref()
            .map_or_else(CameraView::default, |r| camera_view(r.rectification()))
    }

    /// Fills `points` with the root-frame points of every valid pixel of the last matched
    /// frame, coloured from its left image (`h` and `payload` of that frame).
    pub fn fill_cloud(&self, h: &StereoHeader, payload: &[u8], points: &mut Vec<PointXyzRgb>) {
        points.clear();
        if let Some(rec) = &self.last {
            fill_cloud(rec, self.cache.map(Side::Left), h, payload, points);
        }
    }
}

/// The original left camera of a rectified pair as a [`CameraView`].
pub fn camera_view(rect: &Rectification) -> CameraView {
    let pose = rect.camera_pose(Side::Left);
    let i = rect.original(Side::Left);
    let m = pose.rotation.to_rotation_matrix();
    let m = m.matrix();
    let t = pose.translation.vector;
    CameraView {
        rotation: [
            m[(0, 0)],
            m[(0, 1)],
            m[(0, 2)],
            m[(1, 0)],
            m[(1, 1)],
            m[(1, 2)],
            m[(2, 0)],
            m[(2, 1)],
            m[(2, 2)],
        ],
        translation: [t.x, t.y, t.z],
        fx: i.fx,
        fy: i.fy,
        cx: i.cx,
        cy: i.cy,
        width: i.w,
        height: i.h,
    }
}

/// Fills `points` with the root-frame points of every valid rectified pixel, coloured from
/// the left image at the pixel the rectification `map` sampled.
fn fill_cloud(
    rec: &Reconstruction,
    map: Option<&RectifyMap>,
    h: &StereoHeader,
    payload: &[u8],
    points: &mut Vec<PointXyzRgb>,
) {
    let disp = rec.disparity();
    let rgb = h.left.pixel_format() == Some(PixelFormat::Rgb8);
    let (lw, lh) = (h.left.width as usize, h.left.height as usize);
    let colour = |u: usize, v: usize| -> [u8; 3] {
        let Some((x, y)) = map.and_then(|m| m.source(u as u32, v as u32)) else {
            return [0; 3];
        };
        let (x, y) = (x.round() as usize, y.round() as usize);
        if x >= lw || y >= lh {
            return [0; 3];
        }
        if rgb {
            let i = 3 * (y * lw + x);
            [payload[i], payload[i + 1], payload[i + 2]]
        } else {
            [payload[y * lw + x]; 3]
        }
    };
    for v in 0..disp.height {
        for u in 0..disp.width {
            let Some(p) = rec.rectified_point(u as f64, v as f64) else {
                continue;
            };
            let root = rec.rectification().left * p;
            let [r, g, b] = colour(u, v);
            points.push(PointXyzRgb {
                x: root.x as f32,
                y: root.y as f32,
                z: root.z as f32,
                r,
                g,
                b,
                pad: 0,
            });
        }
    }
}

//! The `sfm` module: stereo frames in; disparity and root-frame cloud out; SFM's RPC.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use iolite_calib::{
    Intrinsics, Rectification, RectifyCache, RectifyMap, Resolution, Side, StereoCalibration,
    StereoExtrinsics, parse_stereo_disparity_ini,
};
use iolite_ports::{
    Bottle, Cloud, CloudHeader, Context, Flow, Image, ImageHeader, ImageInfo, Module, ModuleError,
    PixelFormat, PointXyzRgb, PortName, Publisher, Reply, Stereo, StereoHeader, Subscriber, Value,
};
use iolite_robots::math::Point3;
use iolite_robots::{Head, Version};
use iolite_stereo::{GrayImage, Matcher, Params};
use serde::{Deserialize, Serialize};

use crate::reconstruction::{CameraFrame, Reconstruction};
use crate::rpc::{SfmCommand, parse};

/// The module's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SfmSettings {
    /// iCub head version (`v1`, `v2`, `v2.10`, `v3`, ...), for the eye poses.
    pub head_version: String,
    /// The stereo frame port (both images and the encoders of their capture).
    pub stereo: String,
    /// The cameras: a robot's `icubEyes.ini` (intrinsics, and `[STEREO_DISPARITY]` if it has
    /// one) or an iolite calibration in RON. Without it, icub-main's default intrinsics for
    /// the image size (320x240 or 640x480) are used.
    pub cameras_file: Option<PathBuf>,
    /// SFM's extrinsics file (`SFM.ini`, group `[STEREO_DISPARITY]`, as SFM's `SFMFile`);
    /// without extrinsics, both eye poses come from the kinematics.
    pub sfm_file: Option<PathBuf>,
    /// Disparities searched (SFM: 96 up to 320 pixels wide, 128 above).
    pub num_disp: Option<usize>,
    /// Largest stamp difference of the two images of a pair, seconds; further apart, the pair
    /// is dropped and counted.
    pub max_pair_dt: f64,
    /// Apply the calibration's lens distortion when rectifying (off: camcalib's images are
    /// already undistorted, which is also why SFM sets it to zero).
    pub apply_distortion: bool,
    /// Fill invalid disparities from the background side of each row (off: they stay
    /// invalid and give no 3D point).
    pub fill_holes: bool,
    /// Publish the root-frame point cloud on `<name>/cloud:o`.
    pub publish_cloud: bool,
}

impl Default for SfmSettings {
    fn default() -> Self {
        Self {
            head_version: "v2".into(),
            stereo: "/yarpdataplayer/stereo:o".into(),
            cameras_file: None,
            sfm_file: None,
            num_disp: None,
            max_pair_dt: 0.010,
            apply_distortion: false,
            fill_holes: false,
            publish_cloud: true,
        }
    }
}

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

/// Counters of the module, for `stats`.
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
enum Outcome {
    /// Matched: its geometry is the last one.
    Matched,
    /// Its images were taken too far apart.
    Dropped,
    /// It cannot be used, for this reason.
    Refused(String),
}

/// The sfm module.
pub struct SfmModule {
    head: Head,
    stereo_port: PortName,
    stereo_in: Subscriber<Stereo>,
    disp_out: Publisher<Image>,
    cloud_out: Publisher<Cloud>,
    /// The calibration in use: the configured one, or the default for the last image size.
    calibration: Option<StereoCalibration>,
    /// Whether `calibration` came from the settings (then other image sizes are refused).
    configured_calibration: bool,
    /// The points of the last cloud, kept to reuse their memory.
    points: Vec<PointXyzRgb>,
    settings: SfmSettings,
    cache: RectifyCache,
    matcher: Option<Matcher>,
    rect_left: Vec<u8>,
    rect_right: Vec<u8>,
    last: Option<Reconstruction>,
    stats: SfmStats,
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
            let text = std::fs::read_to_string(path).map_err(|e| calibration_error(path, e))?;
            let parsed = if path.extension().is_some_and(|e| e == "ron") {
                StereoCalibration::from_ron(&text)
            } else {
                StereoCalibration::from_icub_eyes_ini(&text)
            };
            Some(parsed.map_err(|e| calibration_error(path, e))?)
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

impl SfmModule {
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

    /// Rectifies and matches one frame, keeping its geometry for the RPC.
    fn process(&mut self, h: &StereoHeader, payload: &[u8]) -> Result<Outcome, ModuleError> {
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
            self.stats.dropped_pairs += 1;
            log::warn!(
                "dropped a pair taken {:.1} ms apart (max_pair_dt {:.1} ms); {} dropped so far",
                (l.stamp - r.stamp).abs() * 1e3,
                self.settings.max_pair_dt * 1e3,
                self.stats.dropped_pairs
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
        Ok(Outcome::Matched)
    }

    /// Publishes the disparity and the cloud of the last frame.
    fn publish(&mut self, h: &StereoHeader, payload: &[u8]) -> Result<(), ModuleError> {
        let Some(rec) = &self.last else {
            return Ok(());
        };
        let disp = rec.disparity();
        let info = ImageInfo::packed(
            disp.width as u32,
            disp.height as u32,
            PixelFormat::Float32,
            h.left.stamp,
        );
        let mut loan = self.disp_out.loan(info.byte_len())?;
        for (out, d) in loan.payload_mut().chunks_exact_mut(4).zip(&disp.data) {
            out.copy_from_slice(&d.to_le_bytes());
        }
        *loan.header_mut() = ImageHeader::new(h.envelope, info);
        loan.set_envelope(h.envelope);
        loan.send()?;
        if !self.settings.publish_cloud {
            return Ok(());
        }
        fill_cloud(
            rec,
            self.cache.map(Side::Left),
            h,
            payload,
            &mut self.points,
        );
        let mut loan = self.cloud_out.loan(self.points.len())?;
        loan.payload_mut().copy_from_slice(&self.points);
        *loan.header_mut() = CloudHeader {
            envelope: h.envelope,
        };
        loan.set_envelope(h.envelope);
        loan.send()?;
        Ok(())
    }

    fn answer(&mut self, cmd: SfmCommand) -> Bottle {
        let mut out = Bottle::new();
        let triplet = |out: &mut Bottle, p: Option<Point3>| {
            let p = p.unwrap_or(Point3::origin());
            for c in [p.x, p.y, p.z] {
                out.push(Value::Float(c));
            }
        };
        let rec = self.last.as_ref();
        let root = |u: f64, v: f64| rec.and_then(|r| r.point(u, v, CameraFrame::Root));
        match cmd {
            SfmCommand::Point(frame, u, v) => {
                triplet(&mut out, rec.and_then(|r| r.point(u, v, frame)));
            }
            SfmCommand::PointAndRight(u, v) => {
                let p = root(u, v);
                triplet(&mut out, p);
                let right = p
                    .zip(rec)
                    .and_then(|(p, r)| r.project(Side::Right, &p))
                    .unwrap_or((0.0, 0.0));
                out.push(Value::Int(right.0 as i64));
                out.push(Value::Int(right.1 as i64));
            }
            SfmCommand::Rect {
                tlx,
                tly,
                w,
                h,
                step,
            } => {
                for u in (tlx..tlx + w).step_by(step as usize) {
                    for v in (tly..tly + h).step_by(step as usize) {
                        triplet(&mut out, root(u as f64, v as f64));
                    }
                }
            }
            SfmCommand::Points(pixels) => {
                for (u, v) in pixels {
                    triplet(&mut out, root(u, v));
                }
            }
            SfmCommand::Flood { u, v, dist } => {
                let limit = rec.map_or(0, |r| r.disparity().data.len());
                match rec.and_then(|r| r.flood(u, v, dist, limit)) {
                    Some(region) => {
                        for (x, y, p) in region {
                            out.push(Value::Int(x));
                            out.push(Value::Int(y));
                            triplet(&mut out, Some(p));
                        }
                    }
                    None => {
                        out.push(Value::String("NACK".into()));
                        out.push(Value::String(if rec.is_none() {
                            "no stereo frame processed yet".into()
                        } else {
                            format!("no valid 3D point at the seed ({u}, {v})")
                        }));
                    }
                }
            }
            SfmCommand::Matches(matches) => {
                for [ul, vl, ur, vr] in matches {
                    triplet(&mut out, rec.and_then(|r| r.triangulate(ul, vl, ur, vr)));
                }
            }
            SfmCommand::Cart2Stereo(p) => {
                let project = |side| rec.and_then(|r| r.project(side, &p)).unwrap_or((0.0, 0.0));
                let (l, r) = (project(Side::Left), project(Side::Right));
                for c in [l.0, l.1, r.0, r.1] {
                    out.push(Value::Float(c));
                }
            }
            SfmCommand::SetNumDisp(n) => {
                if n % 32 == 0 && (32..=256).contains(&n) {
                    let mut params = self
                        .matcher
                        .as_ref()
                        .map_or_else(Params::default, |m| *m.params());
                    params.max_disp = n as usize;
                    params.fill_holes = self.settings.fill_holes;
                    self.settings.num_disp = Some(n as usize);
                    match self.matcher.as_mut().map(|m| m.set_params(params)) {
                        Some(Err(e)) => {
                            out.push(Value::String("NACK".into()));
                            out.push(Value::String(e.to_string()));
                        }
                        _ => out.push(Value::String("ACK".into())),
                    }
                } else {
                    out.push(Value::String(
                        "Num Disparity must be divisible by 32 (32 to 256)".into(),
                    ));
                }
            }
            SfmCommand::Stats => {
                let s = self.stats;
                for (k, v) in [
                    ("frames", Value::Int(s.frames as i64)),
                    ("dropped_pairs", Value::Int(s.dropped_pairs as i64)),
                    ("bad_frames", Value::Int(s.bad_frames as i64)),
                    ("map_rebuilds", Value::Int(s.map_rebuilds as i64)),
                    ("last_frame_ms", Value::Float(s.last_frame_s * 1e3)),
                ] {
                    out.push(Value::List(
                        Bottle::new().with(Value::String(k.into())).with(v),
                    ));
                }
            }
        }
        out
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
    points.clear();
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

impl Module for SfmModule {
    type Settings = SfmSettings;

    const DEFAULT_NAME: &'static str = "/SFM";

    fn configure(ctx: &Context, s: SfmSettings) -> Result<Self, ModuleError> {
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
        let stereo_port = PortName::new(&s.stereo)?;
        Ok(Self {
            head: Head::icub(version)?,
            stereo_in: ctx.subscriber::<Stereo>(stereo_port.as_str())?.create()?,
            stereo_port,
            disp_out: ctx
                .publisher::<Image>(ctx.port("/disp:o")?.as_str())?
                .initial_len(640 * 480 * 4)
                .create()?,
            cloud_out: ctx
                .publisher::<Cloud>(ctx.port("/cloud:o")?.as_str())?
                .initial_len(640 * 480)
                .create()?,
            configured_calibration: calibration.is_some(),
            calibration,
            points: Vec::new(),
            cache: RectifyCache::new(s.apply_distortion),
            settings: s,
            matcher: None,
            rect_left: Vec::new(),
            rect_right: Vec::new(),
            last: None,
            stats: SfmStats::default(),
        })
    }

    fn period(&self) -> Option<Duration> {
        // New frames wake the module; a slow tick keeps it responsive to a late writer.
        Some(Duration::from_millis(200))
    }

    fn wake_on(&self) -> Vec<PortName> {
        vec![self.stereo_port.clone()]
    }

    fn update(&mut self, _ctx: &Context) -> Result<Flow, ModuleError> {
        let Some(m) = self.stereo_in.try_receive_latest()? else {
            return Ok(Flow::Continue);
        };
        let start = Instant::now();
        let header = *m.header();
        let payload = m.payload();
        match self.process(&header, payload)? {
            Outcome::Matched => {}
            Outcome::Dropped => return Ok(Flow::Continue),
            Outcome::Refused(why) => {
                self.stats.bad_frames += 1;
                log::warn!("refused stereo frame {}: {why}", header.envelope.seq);
                return Ok(Flow::Continue);
            }
        }
        self.publish(&header, payload)?;
        self.stats.frames += 1;
        self.stats.last_frame_s = start.elapsed().as_secs_f64();
        Ok(Flow::Continue)
    }

    fn respond(&mut self, _ctx: &Context, command: &Bottle) -> Reply {
        if matches!(
            command.command().as_deref(),
            Some("help" | "quit" | "exit" | "bye")
        ) {
            return Reply::Unknown;
        }
        // SFM answers what it cannot do with the string NACK (not the vocab [nack]); the
        // reason follows it.
        match parse(command) {
            Ok(cmd) => Reply::Send(self.answer(cmd)),
            Err(why) => Reply::Send(
                Bottle::new()
                    .with(Value::String("NACK".into()))
                    .with(Value::String(why)),
            ),
        }
    }

    fn help(&self) -> Vec<String> {
        [
            "Point u v | Left u v: X Y Z, left camera frame (0 0 0 if invalid)",
            "Right u v: X Y Z, right camera frame",
            "Root u v: X Y Z, root frame",
            "u v: X Y Z uR vR (root frame, matching right pixel)",
            "Rect tlx tly w h [step]: root triplets, column by column",
            "Points u1 v1 ... un vn: root triplets",
            "Flood3D u v [dist=0.004]: u v X Y Z ... or NACK for an invalid seed",
            "uL vL uR vR ...: root triplets of triangulated matches",
            "cart2stereo X Y Z: uL vL uR vR",
            "setNumDisp n: multiple of 32",
            "stats: frames, dropped_pairs, bad_frames, map_rebuilds, last_frame_ms",
        ]
        .map(String::from)
        .to_vec()
    }
}

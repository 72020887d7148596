//! The `sfm` module: stereo frames in; disparity and root-frame cloud out; SFM's RPC.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use iolite_calib::Side;
use iolite_ports::{
    Bottle, Cloud, CloudHeader, Context, Flow, Image, ImageHeader, ImageInfo, Module, ModuleError,
    PixelFormat, PointXyzRgb, PortName, Publisher, Reply, Stereo, StereoHeader, Subscriber, Value,
};
use iolite_robots::math::Point3;
use serde::{Deserialize, Serialize};

use crate::pipeline::{Outcome, StereoPipeline};
use crate::reconstruction::CameraFrame;
use crate::rpc::{SfmCommand, parse};

/// The module's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SfmSettings {
    /// iCub head version (`v1`, `v2`, `v2.10`, `v3`, ...), for the eye poses.
    pub head_version: String,
    /// The robot's own URDF for the torso and neck instead of iKin's DH tables (the eyes stay
    /// iKin's: icub-models has none): a file, or a robot name (`iCubGenova04`) looked up in
    /// icub-models folders.
    pub urdf: Option<String>,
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
            urdf: None,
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

/// The sfm module.
pub struct SfmModule {
    stereo_port: PortName,
    stereo_in: Subscriber<Stereo>,
    disp_out: Publisher<Image>,
    cloud_out: Publisher<Cloud>,
    /// The points of the last cloud, kept to reuse their memory.
    points: Vec<PointXyzRgb>,
    pipeline: StereoPipeline,
}

impl SfmModule {
    /// Publishes the disparity and the cloud of the last frame.
    fn publish(&mut self, h: &StereoHeader, payload: &[u8]) -> Result<(), ModuleError> {
        let Some(rec) = self.pipeline.last() else {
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
        if !self.pipeline.settings().publish_cloud {
            return Ok(());
        }
        self.pipeline.fill_cloud(h, payload, &mut self.points);
        let mut loan = self.cloud_out.loan(self.points.len())?;
        loan.payload_mut().copy_from_slice(&self.points);
        *loan.header_mut() = CloudHeader {
            envelope: h.envelope,
            view: self.pipeline.left_view(),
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
        let rec = self.pipeline.last();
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
                    match self.pipeline.set_num_disp(n as usize) {
                        Err(e) => {
                            out.push(Value::String("NACK".into()));
                            out.push(Value::String(e.to_string()));
                        }
                        Ok(()) => out.push(Value::String("ACK".into())),
                    }
                } else {
                    out.push(Value::String(
                        "Num Disparity must be divisible by 32 (32 to 256)".into(),
                    ));
                }
            }
            SfmCommand::Calibrate => match self.pipeline.recalibrate() {
                Ok(found) => {
                    log::info!(
                        "calibrate: {} of {} matches agree; vertical misalignment {:.2} px -> {:.2} px",
                        found.inliers,
                        found.matches,
                        found.misalignment_px.0,
                        found.misalignment_px.1
                    );
                    out.push(Value::String("ACK".into()));
                    for (k, v) in [
                        ("matches", Value::Int(found.matches as i64)),
                        ("inliers", Value::Int(found.inliers as i64)),
                        (
                            "misalignment_before_px",
                            Value::Float(found.misalignment_px.0),
                        ),
                        (
                            "misalignment_after_px",
                            Value::Float(found.misalignment_px.1),
                        ),
                    ] {
                        out.push(Value::List(
                            Bottle::new().with(Value::String(k.into())).with(v),
                        ));
                    }
                }
                Err(why) => {
                    out.push(Value::String("NACK".into()));
                    out.push(Value::String(why));
                }
            },
            SfmCommand::GetH => match self.pipeline.extrinsics() {
                Some(x) => {
                    for r in 0..4 {
                        for c in 0..4 {
                            out.push(Value::Float(x.hn[(r, c)]));
                        }
                    }
                }
                None => {
                    out.push(Value::String("NACK".into()));
                    out.push(Value::String("no stereo frame has been matched yet".into()));
                }
            },
            SfmCommand::Save => match self.pipeline.save_extrinsics() {
                Ok((file, backup)) => {
                    out.push(Value::String("ACK".into()));
                    out.push(Value::String(file.display().to_string()));
                    if let Some(b) = backup {
                        out.push(Value::String(b.display().to_string()));
                    }
                }
                Err(why) => {
                    out.push(Value::String("NACK".into()));
                    out.push(Value::String(why));
                }
            },
            SfmCommand::Stats => {
                let s = *self.pipeline.stats();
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

impl Module for SfmModule {
    type Settings = SfmSettings;

    const DEFAULT_NAME: &'static str = "/SFM";

    fn configure(ctx: &Context, s: SfmSettings) -> Result<Self, ModuleError> {
        let stereo_port = PortName::new(&s.stereo)?;
        Ok(Self {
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
            points: Vec::new(),
            pipeline: StereoPipeline::new(s)?,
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
        match self.pipeline.process(&header, payload)? {
            Outcome::Matched => {}
            Outcome::Dropped => return Ok(Flow::Continue),
            Outcome::Refused(why) => {
                log::warn!("refused stereo frame {}: {why}", header.envelope.seq);
                return Ok(Flow::Continue);
            }
        }
        self.publish(&header, payload)?;
        self.pipeline.stats_mut().last_frame_s = start.elapsed().as_secs_f64();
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
            "calibrate: the extrinsics estimated again from the current pair (ACK and its matches, or NACK why)",
            "getH: the 4x4 right<-left extrinsics in use, row by row",
            "save: the extrinsics in use written to sfm_file, the old file kept as .bak",
        ]
        .map(String::from)
        .to_vec()
    }
}

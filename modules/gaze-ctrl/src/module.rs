//! The `gaze-ctrl` module: encoders in, fixation point and joint state out, gaze queries
//! answered over RPC.

use std::path::PathBuf;
use std::time::Duration;

use iolite_calib::{Intrinsics, Resolution, StereoIntrinsics, parse_icub_eyes_ini};
use iolite_ports::{
    Bottle, Context, Envelope, Flow, Joints, JointsHeader, Module, ModuleError, PortName,
    Publisher, Reply, Subscriber, Value, reply_to,
};
use iolite_robots::math::{Pose, Vector3, pose_to_wire};
use iolite_robots::{GazeLimits, Head, Kinematics, Version, ray_midpoint};
use serde::{Deserialize, Serialize};

use crate::rpc::{Bound, Eye, Frame, GazeCommand, parse};

/// The module's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GazeSettings {
    /// iCub head version (`v1`, `v2`, `v2.10`, `v3`, ...). iKinGazeCtrl's code default is v1.0;
    /// current robots declare v2.x, which is iolite's default.
    pub head_version: String,
    /// The robot's own URDF for the torso and neck instead of iKin's DH tables (the eyes stay
    /// iKin's: icub-models has none): a file, or a robot name (`iCubGenova04`) looked up in
    /// icub-models folders.
    pub urdf: Option<String>,
    /// The head encoders port (6 values, degrees).
    pub head: String,
    /// The torso encoders port (3 values: yaw roll pitch, degrees).
    pub torso: String,
    /// A robot's `icubEyes.ini`; without it, icub-main's default intrinsics are used.
    pub cameras_file: Option<PathBuf>,
    /// Image width of the default intrinsics when no file is given: 320 or 640.
    pub image_width: u32,
    /// Lowest eye tilt, degrees (iKinGazeCtrl's `eye_tilt::min`).
    pub eye_tilt_min: f64,
    /// Highest eye tilt, degrees (`eye_tilt::max`).
    pub eye_tilt_max: f64,
}

impl Default for GazeSettings {
    fn default() -> Self {
        Self {
            head_version: "v2".into(),
            urdf: None,
            head: "/icub/head/state:o".into(),
            torso: "/icub/torso/state:o".into(),
            cameras_file: None,
            image_width: 320,
            eye_tilt_min: -20.0,
            eye_tilt_max: 15.0,
        }
    }
}

/// Errors of the module's configuration.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GazeModuleError {
    /// A setting is wrong.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// The cameras file could not be used.
    #[error("cameras file {path}: {reason}")]
    Cameras {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// The gaze module.
pub struct GazeModule {
    head_model: Head,
    /// The head's limits from the settings, restored by `clear`.
    limits: GazeLimits,
    cameras: StereoIntrinsics,
    head_in: Subscriber<Joints>,
    torso_in: Subscriber<Joints>,
    head_port: PortName,
    torso_port: PortName,
    head: Option<([f64; 6], Envelope)>,
    torso: [f64; 3],
    fixation_out: Publisher<Joints>,
    q_out: Publisher<Joints>,
    qd_out: Publisher<Joints>,
}

fn ack(values: impl IntoIterator<Item = Value>) -> Reply {
    Reply::Send(iolite_ports::ack(values))
}

impl GazeModule {
    fn eye_pose(&self, eye: Eye) -> Result<Pose, String> {
        let (head, _) = self
            .head
            .ok_or_else(|| format!("no head encoders received on {} yet", self.head_port))?;
        let (l, r) = self
            .head_model
            .eye_poses(&self.torso, &head)
            .map_err(|e| e.to_string())?;
        Ok(if eye == Eye::Left { l } else { r })
    }

    fn camera(&self, eye: Eye) -> &Intrinsics {
        if eye == Eye::Left {
            &self.cameras.left
        } else {
            &self.cameras.right
        }
    }

    /// The ray (origin, unit direction) through pixel (u, v) of `eye`, in the root frame.
    fn ray(&self, eye: Eye, u: f64, v: f64) -> Result<(Vector3, Vector3), String> {
        let pose = self.eye_pose(eye)?;
        let p = self
            .camera(eye)
            .back_project(u, v, 1.0)
            .ok_or("pixel must be finite")?;
        Ok((
            pose.translation.vector,
            (pose.rotation * p.coords).normalize(),
        ))
    }

    /// The root-frame point at depth `z` seen at pixel (u, v) of `eye`.
    fn mono_point(
        &self,
        eye: Eye,
        u: f64,
        v: f64,
        z: f64,
    ) -> Result<iolite_robots::math::Point3, String> {
        let p = self
            .camera(eye)
            .back_project(u, v, z)
            .ok_or("depth must be > 0")?;
        Ok(self.eye_pose(eye)? * p)
    }

    /// The root-frame point triangulated from a left and a right pixel.
    fn stereo_point(
        &self,
        [ul, vl, ur, vr]: [f64; 4],
    ) -> Result<iolite_robots::math::Point3, String> {
        let (ol, dl) = self.ray(Eye::Left, ul, vl)?;
        let (or, dr) = self.ray(Eye::Right, ur, vr)?;
        ray_midpoint(&ol, &dl, &or, &dr)
            .ok_or_else(|| "the two rays do not meet in front of the cameras".to_owned())
    }

    fn answer(&mut self, cmd: GazeCommand) -> Result<Reply, String> {
        Ok(match cmd {
            GazeCommand::Pose(frame) => {
                let pose = match frame {
                    Frame::Eye(e) => self.eye_pose(e)?,
                    Frame::Head => {
                        let (head, _) = self.head.ok_or("no head encoders received yet")?;
                        self.head_model
                            .center_pose(&self.torso, &head)
                            .map_err(|e| e.to_string())?
                    }
                };
                let env = self.head.map(|(_, e)| e).unwrap_or_default();
                ack([
                    Value::floats(&pose_to_wire(&pose)),
                    Value::List(Bottle::new().with(env.seq as i64).with(env.stamp)),
                ])
            }
            GazeCommand::To2d(eye, x) => {
                let local = self.eye_pose(eye)?.inverse_transform_point(&x);
                let (u, v) = self
                    .camera(eye)
                    .project(&local)
                    .ok_or("the point is behind the camera")?;
                ack([Value::floats(&[u, v])])
            }
            GazeCommand::Mono(eye, u, v, z) => {
                let x = self.mono_point(eye, u, v, z)?;
                ack([Value::floats(&[x.x, x.y, x.z])])
            }
            GazeCommand::Stereo(pixels) => {
                let x = self.stereo_point(pixels)?;
                ack([Value::floats(&[x.x, x.y, x.z])])
            }
            GazeCommand::Proj(eye, u, v, [a, b, c, d]) => {
                let (o, dir) = self.ray(eye, u, v)?;
                let n = Vector3::new(a, b, c);
                let denom = n.dot(&dir);
                if denom.abs() < 1e-12 {
                    return Err("the ray is parallel to the plane".into());
                }
                let t = -(n.dot(&o) + d) / denom;
                if t <= 0.0 {
                    return Err("the plane is behind the camera".into());
                }
                let x = o + t * dir;
                ack([Value::floats(&[x.x, x.y, x.z])])
            }
            GazeCommand::Fixation => {
                let (head, _) = self.head.ok_or("no head encoders received yet")?;
                let f = self
                    .head_model
                    .fixation_point(&self.torso, &head)
                    .map_err(|e| e.to_string())?;
                ack([Value::floats(&[f.x, f.y, f.z])])
            }
            GazeCommand::LookMono(eye, u, v, z) => {
                let target = self.mono_point(eye, u, v, z)?;
                self.answer(GazeCommand::Look(target))?
            }
            GazeCommand::LookStereo(pixels) => {
                let target = self.stereo_point(pixels)?;
                self.answer(GazeCommand::Look(target))?
            }
            GazeCommand::Bind(which, lo, hi) => {
                let l = &mut self.head_model.limits;
                match which {
                    Bound::Pitch => l.neck_pitch = (lo, hi),
                    Bound::Roll => l.neck_roll = (lo, hi),
                    Bound::Yaw => l.neck_yaw = (lo, hi),
                    Bound::Eyes => {
                        l.version = (0.0, 0.0);
                        l.vergence = (lo, hi);
                    }
                }
                ack([])
            }
            GazeCommand::Clear(which) => {
                let (l, d) = (&mut self.head_model.limits, &self.limits);
                match which {
                    Bound::Pitch => l.neck_pitch = d.neck_pitch,
                    Bound::Roll => l.neck_roll = d.neck_roll,
                    Bound::Yaw => l.neck_yaw = d.neck_yaw,
                    Bound::Eyes => {
                        l.version = d.version;
                        l.vergence = d.vergence;
                    }
                }
                ack([])
            }
            GazeCommand::Solve(target) | GazeCommand::Look(target) => {
                let s = self
                    .head_model
                    .look_at(&self.torso, &target)
                    .map_err(|e| e.to_string())?;
                if !s.ok {
                    return Err(format!(
                        "out of range: the closest fixation is {:.4} m away at ({:.4} {:.4} {:.4})",
                        s.error, s.fixation.x, s.fixation.y, s.fixation.z
                    ));
                }
                if matches!(cmd, GazeCommand::Look(_)) {
                    self.qd_out
                        .publish(JointsHeader::default(), &s.head_deg)
                        .map_err(|e| e.to_string())?;
                    ack([])
                } else {
                    ack([Value::floats(&s.head_deg), Value::Float(s.error)])
                }
            }
            GazeCommand::Stop => ack([]),
        })
    }
}

/// Reads the newest message of a joint port with exactly `N` finite values.
fn latest<const N: usize>(
    sub: &Subscriber<Joints>,
) -> Result<Option<([f64; N], Envelope)>, iolite_ports::PortError> {
    let Some(m) = sub.try_receive_latest()? else {
        return Ok(None);
    };
    let values = m.payload();
    if values.len() < N || !values.iter().all(|v| v.is_finite()) {
        log::warn!(
            "{}: ignored a state of {} values (need {N} finite)",
            sub.name(),
            values.len()
        );
        return Ok(None);
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&values[..N]);
    Ok(Some((out, m.envelope())))
}

impl Module for GazeModule {
    type Settings = GazeSettings;
    const DEFAULT_NAME: &'static str = "/iKinGazeCtrl";

    fn configure(ctx: &Context, s: GazeSettings) -> Result<Self, ModuleError> {
        let version: Version = s.head_version.parse()?;
        let model = Kinematics::new(version, s.urdf.as_deref())
            .map_err(|e| GazeModuleError::Setting(e.to_string()))?;
        let mut head_model = model
            .head()
            .map_err(|e| GazeModuleError::Setting(e.to_string()))?;
        log::info!("head: {}", model.describe());
        if s.eye_tilt_min.partial_cmp(&s.eye_tilt_max) != Some(std::cmp::Ordering::Less) {
            return Err(
                GazeModuleError::Setting("eye_tilt_min must be below eye_tilt_max".into()).into(),
            );
        }
        head_model.limits.tilt = (s.eye_tilt_min, s.eye_tilt_max);
        let limits = head_model.limits;
        let cameras = match &s.cameras_file {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|e| GazeModuleError::Cameras {
                    path: path.clone(),
                    reason: e.to_string(),
                })?;
                parse_icub_eyes_ini(&text).map_err(|e| GazeModuleError::Cameras {
                    path: path.clone(),
                    reason: e.to_string(),
                })?
            }
            None => match s.image_width {
                320 => StereoIntrinsics::icub(Resolution::Qvga),
                640 => StereoIntrinsics::icub(Resolution::Vga),
                w => {
                    return Err(GazeModuleError::Setting(format!(
                        "image_width {w}: use 320 or 640, or a cameras_file"
                    ))
                    .into());
                }
            },
        };
        let head_port = PortName::new(&s.head)?;
        let torso_port = PortName::new(&s.torso)?;
        Ok(Self {
            head_model,
            limits,
            cameras,
            head_in: ctx
                .subscriber::<Joints>(head_port.as_str())?
                .depth(4)
                .create()?,
            torso_in: ctx
                .subscriber::<Joints>(torso_port.as_str())?
                .depth(4)
                .create()?,
            head_port,
            torso_port,
            head: None,
            torso: [0.0; 3],
            fixation_out: ctx.open_publisher::<Joints>(ctx.port("/x:o")?.as_str())?,
            q_out: ctx.open_publisher::<Joints>(ctx.port("/q:o")?.as_str())?,
            qd_out: ctx.open_publisher::<Joints>(ctx.port("/qd:o")?.as_str())?,
        })
    }

    fn period(&self) -> Option<Duration> {
        // A slow tick refreshes connections; new encoders wake the module at once.
        Some(Duration::from_millis(100))
    }

    fn wake_on(&self) -> Vec<PortName> {
        vec![self.head_port.clone(), self.torso_port.clone()]
    }

    fn update(&mut self, _ctx: &Context) -> Result<Flow, ModuleError> {
        if let Some((torso, _)) = latest::<3>(&self.torso_in)? {
            self.torso = torso;
        }
        let Some((head, env)) = latest::<6>(&self.head_in)? else {
            return Ok(Flow::Continue);
        };
        self.head = Some((head, env));
        let mut q = [0.0; 9];
        q[..3].copy_from_slice(&self.torso);
        q[3..].copy_from_slice(&head);
        self.q_out.publish(JointsHeader { envelope: env }, &q)?;
        if let Ok(f) = self.head_model.fixation_point(&self.torso, &head) {
            self.fixation_out
                .publish(JointsHeader { envelope: env }, &[f.x, f.y, f.z])?;
        }
        Ok(Flow::Continue)
    }

    fn respond(&mut self, _ctx: &Context, command: &Bottle) -> Reply {
        reply_to(parse(command), |cmd| self.answer(cmd))
    }

    fn help(&self) -> Vec<String> {
        [
            "get pose left|right|head",
            "get 2D (eye x y z)",
            "get 3D mono (eye u v z)",
            "get 3D stereo (uL vL uR vR)",
            "get 3D proj (eye u v a b c d)",
            "get fixation",
            "look 3D (x y z)",
            "look mono (eye u v z)",
            "look stereo (uL vL uR vR)",
            "bind pitch|roll|yaw min max",
            "bind eyes ver",
            "clear pitch|roll|yaw|eyes",
            "solve 3D (x y z)",
            "stop",
        ]
        .map(String::from)
        .to_vec()
    }
}

//! The interface a grasp planner implements to take part in the virtual GRASPA run, and its
//! RPC form: a planner in another process (any language) that answers one JSON line per
//! request on its standard output.
//!
//! The virtual run renders a layout (or one object of it, in isolation) into a stereo
//! recording, then asks the planner for up to T grasps per object:
//!
//! ```text
//! request  {"layout":0,"recording":"/tmp/run/recording","frame":0,"grasps_per_object":5,
//!           "objects":["YcbBanana"]}
//! reply    {"objects":[{"object":"YcbBanana","grasps":[{"pose":[x,y,z,qx,qy,qz,qw],
//!           "hand":"right","score":0.2}],"why_none":null}]}
//! ```
//!
//! Poses are the frame of the hand model the run closes (`--hand`, see
//! `graspa/hands/README.md`) in the robot's root frame (metres, unit quaternion x y z w):
//! for iCub's hand the origin where the palm meets the object, x along the fingers, z out of
//! the palm towards the object, for either hand; for the parallel jaw the point midway between
//! the pads, z the approach, y the closing axis. The run backs a pose off along -z until the
//! open hand is clear of the object before closing it. `score` is the planner's own (lower is
//! better), `hand` and `why_none` are optional. A reply `{"error":"..."}` is an error for that
//! request.

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use iolite_robots::math::Pose;
use nalgebra::{Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use crate::GraspaError;

/// What the planner is asked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanRequest {
    /// The layout (0, 1 or 2).
    pub layout: u32,
    /// The recording (yarpdataplayer folder) of the scene as the robot sees it.
    pub recording: PathBuf,
    /// The frame to plan on.
    pub frame: usize,
    /// T: how many grasps to plan per object.
    pub grasps_per_object: usize,
    /// The layout's names of the objects in the scene (`YcbBanana`).
    pub objects: Vec<String>,
}

/// One planned grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedGrasp {
    /// The hand model's frame in the root frame, metres (see the module documentation).
    pub pose: Pose,
    /// The hand (`right`, `left`), if the planner says.
    pub hand: Option<String>,
    /// The planner's own score (lower is better), if any.
    pub score: Option<f64>,
}

/// The grasps planned for one object.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectGrasps {
    /// The layout's name of the object.
    pub object: String,
    /// Best first, at most T.
    pub grasps: Vec<PlannedGrasp>,
    /// Why there are none, if there are none.
    pub why_none: Option<String>,
}

/// A grasp planner of the virtual GRASPA run.
pub trait GraspPlanner {
    /// A short name for tables and pictures.
    fn name(&self) -> String;

    /// Plans up to `request.grasps_per_object` grasps for each object of the request.
    ///
    /// # Errors
    /// [`GraspaError::Planner`] when the planner cannot run at all; an object it cannot
    /// grasp is an [`ObjectGrasps`] with no grasps and a reason, not an error.
    fn plan(&mut self, request: &PlanRequest) -> Result<Vec<ObjectGrasps>, GraspaError>;
}

#[derive(Debug, Serialize, Deserialize)]
struct WireGrasp {
    pose: [f64; 7],
    #[serde(default)]
    hand: Option<String>,
    #[serde(default)]
    score: Option<f64>,
}

#[derive(Debug, Serialize, Deserialize)]
struct WireObject {
    object: String,
    #[serde(default)]
    grasps: Vec<WireGrasp>,
    #[serde(default)]
    why_none: Option<String>,
}

#[derive(Debug, Serialize, Deserialize)]
struct WireReply {
    #[serde(default)]
    objects: Vec<WireObject>,
    #[serde(default)]
    error: Option<String>,
}

/// A pose as `[x, y, z, qx, qy, qz, qw]`.
pub fn pose_to_wire(p: &Pose) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

/// `[x, y, z, qx, qy, qz, qw]` as a pose; `None` for a non-finite value or a quaternion far
/// from unit length (more than 1 % off).
pub fn pose_from_wire(v: &[f64; 7]) -> Option<Pose> {
    if !v.iter().all(|x| x.is_finite()) {
        return None;
    }
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    if (q.norm() - 1.0).abs() > 0.01 {
        return None;
    }
    Some(Pose::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

impl ObjectGrasps {
    fn from_wire(w: WireObject, cap: usize) -> Result<Self, GraspaError> {
        let mut grasps = Vec::new();
        for (i, g) in w.grasps.into_iter().take(cap).enumerate() {
            let pose = pose_from_wire(&g.pose).ok_or_else(|| {
                GraspaError::Planner(format!(
                    "grasp {i} of {}: {:?} is not a finite position and unit quaternion",
                    w.object, g.pose
                ))
            })?;
            grasps.push(PlannedGrasp {
                pose,
                hand: g.hand,
                score: g.score,
            });
        }
        Ok(Self {
            object: w.object,
            grasps,
            why_none: w.why_none,
        })
    }
}

/// A planner in another process, spoken to in JSON lines over its standard input and output
/// (see the module documentation). The process is started once and asked once per scene; it
/// is killed when the planner is dropped.
pub struct CommandPlanner {
    program: String,
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl CommandPlanner {
    /// Starts `program` with `args`.
    ///
    /// # Errors
    /// [`GraspaError::Planner`] when it cannot be started.
    pub fn spawn(program: &str, args: &[String]) -> Result<Self, GraspaError> {
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| GraspaError::Planner(format!("cannot start {program}: {e}")))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            let _ = child.kill();
            return Err(GraspaError::Planner(format!("{program}: no pipes")));
        };
        Ok(Self {
            program: program.to_owned(),
            child,
            stdin,
            stdout: BufReader::new(stdout),
        })
    }
}

impl Drop for CommandPlanner {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl GraspPlanner for CommandPlanner {
    fn name(&self) -> String {
        self.program.clone()
    }

    fn plan(&mut self, request: &PlanRequest) -> Result<Vec<ObjectGrasps>, GraspaError> {
        let failed = |what: String| GraspaError::Planner(format!("{}: {what}", self.program));
        let line = serde_json::to_string(request).map_err(|e| failed(e.to_string()))?;
        writeln!(self.stdin, "{line}")
            .and_then(|()| self.stdin.flush())
            .map_err(|e| failed(format!("cannot send the request: {e}")))?;
        let mut reply = String::new();
        let n = self
            .stdout
            .read_line(&mut reply)
            .map_err(|e| failed(format!("cannot read the reply: {e}")))?;
        if n == 0 {
            return Err(failed("it closed its output without replying".into()));
        }
        let w: WireReply = serde_json::from_str(reply.trim()).map_err(|e| {
            failed(format!(
                "its reply is not a GRASPA planner reply ({e}): {}",
                reply.trim()
            ))
        })?;
        if let Some(e) = w.error {
            return Err(failed(format!("it replied with an error: {e}")));
        }
        w.objects
            .into_iter()
            .map(|o| ObjectGrasps::from_wire(o, request.grasps_per_object))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_pose_round_trip_and_refusals() {
        let p = Pose::from_parts(
            Translation3::new(-0.3, 0.1, -0.05),
            UnitQuaternion::from_euler_angles(0.1, -0.4, 2.0),
        );
        let back = pose_from_wire(&pose_to_wire(&p)).unwrap();
        assert!((back.translation.vector - p.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-12);
        assert!(pose_from_wire(&[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 1.0]).is_none());
        assert!(pose_from_wire(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 2.0]).is_none());
    }

    fn request() -> PlanRequest {
        PlanRequest {
            layout: 0,
            recording: PathBuf::from("/nowhere"),
            frame: 0,
            grasps_per_object: 2,
            objects: vec!["YcbBanana".into()],
        }
    }

    #[test]
    fn a_process_answers_in_json_lines() {
        // A planner in sh: reads the request, answers three grasps (capped at two).
        let script = r#"read line; echo '{"objects":[{"object":"YcbBanana","grasps":[{"pose":[-0.3,0.1,0,0,0,0,1],"hand":"right","score":0.5},{"pose":[-0.3,0.1,0.01,0,0,0,1]},{"pose":[0,0,0,0,0,0,1]}]}]}'"#;
        let mut p = CommandPlanner::spawn("sh", &["-c".into(), script.into()]).unwrap();
        let objects = p.plan(&request()).unwrap();
        assert_eq!(objects.len(), 1);
        assert_eq!(objects[0].object, "YcbBanana");
        assert_eq!(objects[0].grasps.len(), 2);
        assert_eq!(objects[0].grasps[0].hand.as_deref(), Some("right"));
        assert!((objects[0].grasps[1].pose.translation.z - 0.01).abs() < 1e-12);
    }

    #[test]
    fn a_bad_planner_is_a_clear_error() {
        for (script, expected) in [
            ("read line; echo not json", "not a GRASPA planner reply"),
            ("read line; exit 0", "closed its output"),
            (r#"read line; echo '{"error":"no cloud"}'"#, "no cloud"),
            (
                r#"read line; echo '{"objects":[{"object":"a","grasps":[{"pose":[0,0,0,0,0,0,5]}]}]}'"#,
                "unit quaternion",
            ),
        ] {
            let mut p = CommandPlanner::spawn("sh", &["-c".into(), script.into()]).unwrap();
            let e = p.plan(&request()).unwrap_err().to_string();
            assert!(e.contains(expected), "{script}: {e}");
        }
        assert!(CommandPlanner::spawn("/no/such/planner", &[]).is_err());
    }
}

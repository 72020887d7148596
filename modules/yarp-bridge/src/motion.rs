//! Moving the robot: a grasp's joints sent to its control boards in position mode, after
//! the joint limits and the speed limit are checked.

use iolite_robots::{Part, Version, icub_chain};
use iolite_yarp::{ControlBoard, MoveLimits, NameServer, YarpVersion};
use serde::{Deserialize, Serialize};

/// How the bridge moves the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionSettings {
    /// The robot's port prefix (`/icub`): parts are `<robot>/<part>`.
    pub robot: String,
    /// The arms' and torso's hardware version, for the joint limits and the torso order.
    pub version: String,
    /// The fastest reference speed a move may ask for, degrees per second.
    pub max_speed_deg_s: f64,
    /// The speed used when a move gives none, degrees per second.
    pub default_speed_deg_s: f64,
}

impl Default for MotionSettings {
    fn default() -> Self {
        Self {
            robot: "/icub".into(),
            version: "v2".into(),
            max_speed_deg_s: 30.0,
            default_speed_deg_s: 10.0,
        }
    }
}

/// The arm chain's limits split into the torso board's (board order) and the arm board's.
fn arm_limits(
    part: Part,
    version: Version,
    max_speed: f64,
) -> Result<(MoveLimits, MoveLimits), String> {
    let chain = icub_chain(part, version).map_err(|e| e.to_string())?;
    let (lo, hi): (Vec<f64>, Vec<f64>) = chain
        .joints()
        .iter()
        .map(|j| (j.min.to_degrees(), j.max.to_degrees()))
        .unzip();
    if lo.len() != 10 {
        return Err(format!("the arm chain has {} joints, not 10", lo.len()));
    }
    let torso = |v: &[f64]| -> Vec<f64> {
        if version.torso_reversed() {
            vec![v[2], v[1], v[0]]
        } else {
            v[..3].to_vec()
        }
    };
    Ok((
        MoveLimits {
            min_deg: torso(&lo),
            max_deg: torso(&hi),
            max_speed_deg_s: max_speed,
        },
        MoveLimits {
            min_deg: lo[3..].to_vec(),
            max_deg: hi[3..].to_vec(),
            max_speed_deg_s: max_speed,
        },
    ))
}

/// Moves an arm and the torso to `q_deg`: the 10 joints of iKin's arm chain (torso then
/// arm), as `cartesian-solver` and `cardinal-points-grasp` give them.
///
/// # Errors
/// The reason the move was refused (nothing is sent to either board then) or failed.
pub fn move_arm(
    ns: &NameServer,
    yarp: YarpVersion,
    from: &str,
    settings: &MotionSettings,
    arm: &str,
    q_deg: &[f64],
    speed: f64,
) -> Result<(), String> {
    let part = match arm {
        "right" | "right_arm" => Part::RightArm,
        "left" | "left_arm" => Part::LeftArm,
        other => return Err(format!("{other:?} is not an arm (right or left)")),
    };
    if q_deg.len() != 10 {
        return Err(format!(
            "an arm chain posture is 10 joints (torso pitch roll yaw, then 7 arm), got {}",
            q_deg.len()
        ));
    }
    let version: Version = settings
        .version
        .parse()
        .map_err(|e: iolite_robots::ModelError| e.to_string())?;
    let (torso_limits, arm_limits) = arm_limits(part, version, settings.max_speed_deg_s)?;
    let torso_q: Vec<f64> = if version.torso_reversed() {
        vec![q_deg[2], q_deg[1], q_deg[0]]
    } else {
        q_deg[..3].to_vec()
    };
    let side = if part == Part::RightArm {
        "right_arm"
    } else {
        "left_arm"
    };
    let mut torso = ControlBoard::open(ns, &format!("{}/torso", settings.robot), from, yarp)
        .map_err(|e| e.to_string())?;
    let mut arm_board = ControlBoard::open(ns, &format!("{}/{side}", settings.robot), from, yarp)
        .map_err(|e| e.to_string())?;
    // Check both before moving either.
    let refused = |e: iolite_yarp::YarpError| e.to_string();
    torso
        .check_move(&torso_q, speed, &torso_limits)
        .map_err(refused)?;
    arm_board
        .check_move(&q_deg[3..], speed, &arm_limits)
        .map_err(refused)?;
    torso
        .move_to(&torso_q, speed, &torso_limits)
        .map_err(|e| e.to_string())?;
    arm_board
        .move_to(&q_deg[3..], speed, &arm_limits)
        .map_err(|e| e.to_string())
}

/// Moves the first joints of `<robot>/<part>` to `q_deg`, within the board's own limits.
///
/// # Errors
/// The reason the move was refused or failed.
pub fn move_part(
    ns: &NameServer,
    yarp: YarpVersion,
    from: &str,
    settings: &MotionSettings,
    part: &str,
    q_deg: &[f64],
    speed: f64,
) -> Result<(), String> {
    let name = if part.starts_with('/') {
        part.to_owned()
    } else {
        format!("{}/{part}", settings.robot)
    };
    let mut board = ControlBoard::open(ns, &name, from, yarp).map_err(|e| e.to_string())?;
    let limits = MoveLimits {
        min_deg: vec![f64::NEG_INFINITY; board.axes()],
        max_deg: vec![f64::INFINITY; board.axes()],
        max_speed_deg_s: settings.max_speed_deg_s,
    };
    board
        .move_to(q_deg, speed, &limits)
        .map_err(|e| e.to_string())
}

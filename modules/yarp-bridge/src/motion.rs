//! Moving the robot: a grasp's joints sent to its control boards in position mode, after
//! the joint limits and the speed limit are checked.

use iolite_robots::{Part, Version, icub_chain, torso_chain_order};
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

/// The torso's three values of an arm chain posture (pitch roll yaw first) in the torso
/// board's order (yaw roll pitch before v3): the same reordering as the board to the chain.
fn torso_board_order(version: Version, chain: &[f64]) -> Vec<f64> {
    torso_chain_order(version, &[chain[0], chain[1], chain[2]]).to_vec()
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
    Ok((
        MoveLimits {
            min_deg: torso_board_order(version, &lo),
            max_deg: torso_board_order(version, &hi),
            max_speed_deg_s: max_speed,
        },
        MoveLimits {
            min_deg: lo[3..].to_vec(),
            max_deg: hi[3..].to_vec(),
            max_speed_deg_s: max_speed,
        },
    ))
}

/// Moves the robot's parts for the bridge: its name server, YARP release, name and settings.
#[derive(Debug, Clone)]
pub struct Mover {
    /// The robot's name server.
    pub ns: NameServer,
    /// Its YARP release.
    pub yarp: YarpVersion,
    /// The name this side introduces itself with to the boards.
    pub from: String,
    /// Which robot, which limits.
    pub settings: MotionSettings,
}

fn text(e: iolite_yarp::YarpError) -> String {
    e.to_string()
}

impl Mover {
    fn board(&self, part: &str) -> Result<ControlBoard, String> {
        let name = if part.starts_with('/') {
            part.to_owned()
        } else {
            format!("{}/{part}", self.settings.robot)
        };
        ControlBoard::open(&self.ns, &name, &self.from, self.yarp).map_err(text)
    }

    /// Moves an arm and the torso to `q_deg`: the 10 joints of iKin's arm chain (torso then
    /// arm), as `cartesian-solver` and `cardinal-points-grasp` give them; at `speed` or the
    /// default speed.
    ///
    /// # Errors
    /// The reason the move was refused (nothing is sent to either board then) or failed.
    pub fn move_arm(&self, arm: &str, q_deg: &[f64], speed: Option<f64>) -> Result<(), String> {
        let (part, side) = match arm {
            "right" | "right_arm" => (Part::RightArm, "right_arm"),
            "left" | "left_arm" => (Part::LeftArm, "left_arm"),
            other => return Err(format!("{other:?} is not an arm (right or left)")),
        };
        if q_deg.len() != 10 {
            return Err(format!(
                "an arm chain posture is 10 joints (torso pitch roll yaw, then 7 arm), got {}",
                q_deg.len()
            ));
        }
        let speed = speed.unwrap_or(self.settings.default_speed_deg_s);
        let version: Version = self
            .settings
            .version
            .parse()
            .map_err(|e: iolite_robots::ModelError| e.to_string())?;
        let (torso_limits, arm_limits) = arm_limits(part, version, self.settings.max_speed_deg_s)?;
        let torso_q = torso_board_order(version, q_deg);
        let mut torso = self.board("torso")?;
        let mut arm_board = self.board(side)?;
        // Both checked before either moves.
        let torso_move = torso
            .check_move(&torso_q, speed, &torso_limits)
            .map_err(text)?;
        let arm_move = arm_board
            .check_move(&q_deg[3..], speed, &arm_limits)
            .map_err(text)?;
        torso.execute(&torso_move).map_err(text)?;
        arm_board.execute(&arm_move).map_err(text)
    }

    /// Moves the first joints of `<robot>/<part>` (or an absolute part name) to `q_deg`,
    /// within the board's own limits.
    ///
    /// # Errors
    /// The reason the move was refused or failed.
    pub fn move_part(&self, part: &str, q_deg: &[f64], speed: Option<f64>) -> Result<(), String> {
        let mut board = self.board(part)?;
        let limits = MoveLimits {
            min_deg: vec![f64::NEG_INFINITY; board.axes()],
            max_deg: vec![f64::INFINITY; board.axes()],
            max_speed_deg_s: self.settings.max_speed_deg_s,
        };
        let speed = speed.unwrap_or(self.settings.default_speed_deg_s);
        board.move_to(q_deg, speed, &limits).map_err(text)
    }
}

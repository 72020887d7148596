//! The `cardinal-points-grasp` module: RPC only, on `<name>/cmd:rpc` as the original.

use std::time::Duration;

use iolite_grasp::{Arm, GraspPlan, GraspSettings, Hand, RankedGrasp, plan, raw_grasp_poses};
use iolite_ports::{Bottle, Context, Module, ModuleError, Reply, Value, reply_to};
use iolite_robots::math::pose_to_wire;
use iolite_robots::{Kinematics, KinematicsError, Version};
use iolite_superquadric::Superquadric;
use serde::{Deserialize, Serialize};

use crate::rpc::{GraspCommand, HandChoice, PlanAnswer, parse, superquadric_from_wire};

/// The module's settings: the robot, which arms it plans for, the table, and the planner's
/// cardinal-points-grasp parameters (`planner`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GraspModuleSettings {
    /// Kinematics version of the arms (`v1`, `v1.7`, `v2`, `v2.7`, `v3`).
    pub robot_version: String,
    /// The robot's own URDF instead of iKin's DH tables: a file, or a robot name
    /// (`iCubGenova04`) looked up in icub-models folders; its joint limits are used.
    pub urdf: Option<String>,
    /// `both`, `left` or `right` (the original's `control-arms`).
    pub control_arms: String,
    /// The table's height, root z in metres (the original's `planar_obstacle (0 0 1 0.15)`).
    pub table_height: f64,
    /// The planner's parameters.
    pub planner: GraspSettings,
}

impl Default for GraspModuleSettings {
    fn default() -> Self {
        Self {
            robot_version: "v2".into(),
            urdf: None,
            control_arms: "both".into(),
            table_height: -0.15,
            planner: GraspSettings::default(),
        }
    }
}

/// A setting the module cannot use.
#[derive(Debug, thiserror::Error)]
#[error("invalid setting: {0}")]
pub struct SettingError(String);

/// The module.
pub struct GraspModule {
    arms: Vec<Arm>,
    settings: GraspModuleSettings,
    obstacles: Vec<Superquadric>,
    halted: bool,
}

fn ack(values: impl IntoIterator<Item = Value>) -> Reply {
    Reply::Send(iolite_ports::ack(values))
}

fn ranked_entry(g: &RankedGrasp) -> Value {
    Value::List(
        Bottle::new()
            .with(g.hand.word())
            .with(g.approach.to_string())
            .with(g.step_deg)
            .with(g.cost)
            .with(g.cost_orientation)
            .with(g.cost_width)
            .with(g.pos_err)
            .with(g.ori_err)
            .with(Value::floats(&g.wire_pose())),
    )
}

impl GraspModule {
    fn arms_for(&self, hands: HandChoice) -> Result<Vec<Arm>, String> {
        let arms: Vec<Arm> = self
            .arms
            .iter()
            .filter(|a| match hands {
                HandChoice::Any => true,
                HandChoice::One(h) => a.hand == h,
            })
            .cloned()
            .collect();
        if arms.is_empty() {
            return Err(format!(
                "this module controls the {} arm(s) only",
                self.settings.control_arms
            ));
        }
        Ok(arms)
    }

    fn plan(&self, sq: &Superquadric, hands: HandChoice) -> Result<GraspPlan, String> {
        if self.halted {
            return Err("halted: send restart first".into());
        }
        let arms = self.arms_for(hands)?;
        let p = plan(
            sq,
            self.settings.table_height,
            &self.obstacles,
            &arms,
            &self.settings.planner,
        )
        .map_err(|e| e.to_string())?;
        log::info!(
            "{} ranked, {} rejected in {:.2} ms; best {:?}",
            p.ranked.len(),
            p.rejected.len(),
            p.time_ms,
            p.best()
                .map(|g| (g.hand.word(), g.approach.to_string(), g.cost))
        );
        Ok(p)
    }

    fn answer(&mut self, cmd: GraspCommand) -> Result<Reply, String> {
        Ok(match cmd {
            GraspCommand::Plan { sq, hands, answer } => {
                let p = self.plan(&sq, hands)?;
                let Some(best) = p.best() else {
                    return Err(format!("no feasible grasp: {}", p.why_none()));
                };
                match answer {
                    PlanAnswer::Hand => ack([Value::from(best.hand.word())]),
                    PlanAnswer::Best => ack([
                        Value::from(best.hand.word()),
                        Value::floats(&best.wire_pose()),
                        Value::keyed("cost", best.cost),
                        Value::keyed("pos_err", best.pos_err),
                        Value::keyed("ori_err", best.ori_err),
                        Value::keyed(
                            "q",
                            Value::floats(
                                &best.q.iter().map(|v| v.to_degrees()).collect::<Vec<_>>(),
                            ),
                        ),
                    ]),
                    PlanAnswer::Ranked => {
                        ack([Value::List(p.ranked.iter().map(ranked_entry).collect())])
                    }
                }
            }
            GraspCommand::Raw { sq, hand } => {
                let poses = raw_grasp_poses(&sq, hand, &self.settings.planner)
                    .map_err(|e| e.to_string())?;
                ack([Value::List(
                    poses
                        .iter()
                        .map(|p| Value::floats(&pose_to_wire(p)))
                        .collect(),
                )])
            }
            GraspCommand::Get(key) => match key.as_str() {
                "table" => ack([Value::Float(self.settings.table_height)]),
                "w" => ack([Value::Float(self.settings.planner.w)]),
                "obstacles" => ack([Value::List(
                    self.obstacles
                        .iter()
                        .map(|o| Value::List(Bottle::parse(&o.reply()).unwrap_or_default()))
                        .collect(),
                )]),
                other => return Err(format!("get: unknown key {other:?} (table, w, obstacles)")),
            },
            GraspCommand::Set(key, values) => match key.as_str() {
                "table" => match values.as_slice() {
                    [v] if v.as_float().is_some_and(f64::is_finite) => {
                        self.settings.table_height = v.as_float().unwrap_or_default();
                        ack([Value::Float(self.settings.table_height)])
                    }
                    _ => return Err("set table <z, metres>".into()),
                },
                "w" => match values.as_slice() {
                    [v] if v.as_float().is_some_and(|w| (0.0..=1.0).contains(&w)) => {
                        self.settings.planner.w = v.as_float().unwrap_or_default();
                        ack([Value::Float(self.settings.planner.w)])
                    }
                    _ => return Err("set w <0 to 1>".into()),
                },
                "obstacles" => {
                    let list = match values.as_slice() {
                        [Value::List(l)] => l.values().to_vec(),
                        v => v.to_vec(),
                    };
                    let obstacles = list
                        .iter()
                        .map(|o| match o {
                            Value::List(l) => superquadric_from_wire(l.values()),
                            _ => Err("set obstacles ((SQ) (SQ) ...)".into()),
                        })
                        .collect::<Result<Vec<_>, _>>()?;
                    self.obstacles = obstacles;
                    ack([Value::Int(self.obstacles.len() as i64)])
                }
                other => return Err(format!("set: unknown key {other:?} (table, w, obstacles)")),
            },
            GraspCommand::ClearObstacles => {
                self.obstacles.clear();
                ack([Value::Int(0)])
            }
            GraspCommand::Halt => {
                self.halted = true;
                ack([])
            }
            GraspCommand::Restart => {
                self.halted = false;
                ack([])
            }
        })
    }
}

impl Module for GraspModule {
    type Settings = GraspModuleSettings;
    const DEFAULT_NAME: &'static str = "/graspProcessor";
    const RPC_SUFFIX: &'static str = "/cmd:rpc";

    fn configure(_ctx: &Context, s: GraspModuleSettings) -> Result<Self, ModuleError> {
        let version: Version = s.robot_version.parse()?;
        let hands: &[Hand] = match s.control_arms.as_str() {
            "both" => &Hand::BOTH,
            "left" => &[Hand::Left],
            "right" => &[Hand::Right],
            other => {
                return Err(SettingError(format!(
                    "control_arms {other:?}: use both, left or right"
                ))
                .into());
            }
        };
        if !s.table_height.is_finite() {
            return Err(SettingError("table_height must be a number".into()).into());
        }
        s.planner.validate()?;
        let model =
            Kinematics::new(version, s.urdf.as_deref()).map_err(|e| SettingError(e.to_string()))?;
        let arms = hands
            .iter()
            .map(|&h| {
                let chain = model.arm(h.arm())?;
                Ok(Arm::with_chain(h, chain, s.planner.torso_roll))
            })
            .collect::<Result<Vec<_>, KinematicsError>>()
            .map_err(|e| SettingError(e.to_string()))?;
        log::info!(
            "{}: {} arm(s), table at z = {}",
            model.describe(),
            arms.len(),
            s.table_height
        );
        Ok(Self {
            arms,
            settings: s,
            obstacles: Vec::new(),
            halted: false,
        })
    }

    fn period(&self) -> Option<Duration> {
        None
    }

    fn respond(&mut self, _ctx: &Context, command: &Bottle) -> Reply {
        reply_to(parse(command), |cmd| self.answer(cmd))
    }

    fn help(&self) -> Vec<String> {
        [
            "get_grasp_pose cx cy cz yaw_deg sx sy sz e1 e2 [left|right|any]",
            "grasp_pose SQ [left|right|any]",
            "get_ranked_grasps SQ [left|right|any]",
            "get_raw_grasp_poses SQ [left|right]",
            "get|set table",
            "get|set w",
            "get|set obstacles ((SQ) ...), clear_obstacles",
            "halt, restart",
        ]
        .map(String::from)
        .to_vec()
    }
}

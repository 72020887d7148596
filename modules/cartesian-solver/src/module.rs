//! The `cartesian-solver` module: one instance per arm, RPC only.

use std::time::Duration;

use iolite_ports::{Bottle, Context, Module, ModuleError, Reply, Value, Vocab, reply_to};
use iolite_robots::{Kinematics, Part, Version};
use serde::{Deserialize, Serialize};

use crate::rpc::{SolverCommand, parse};
use crate::solver::{ArmSolver, PoseMode, WireAnswer};

/// The solver's settings (as iKin's `cartesianSolver.ini`, with iolite's tolerances).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SolverSettings {
    /// `right_arm` or `left_arm`.
    pub part: String,
    /// Kinematics version (`v1`, `v1.7`, `v2`, `v2.7`, `v3`).
    pub robot_version: String,
    /// The robot's own URDF instead of iKin's DH tables: a file, or a robot name
    /// (`iCubGenova04`) looked up in icub-models folders; its joint limits are used.
    pub urdf: Option<String>,
    /// DOF mask, 10 values (1 free, 0 blocked); iKin's configured default frees the arm only.
    pub dof: Vec<i64>,
    /// Rest posture, degrees, 10 values.
    pub rest_pos: Vec<f64>,
    /// Rest weights, 10 values (iKin: torso 1, arm 0).
    pub rest_weights: Vec<f64>,
    /// `full` or `xyz`.
    pub pose: String,
    /// Position tolerance, m.
    pub pos_tol: f64,
    /// Orientation tolerance, rad.
    pub ori_tol: f64,
    /// Iterations per attempt.
    pub max_iter: usize,
    /// Random restarts before giving up.
    pub restarts: usize,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            part: "right_arm".into(),
            robot_version: "v2".into(),
            urdf: None,
            dof: vec![0, 0, 0, 1, 1, 1, 1, 1, 1, 1],
            rest_pos: vec![0.0; 10],
            rest_weights: vec![1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            pose: "full".into(),
            pos_tol: 1e-4,
            ori_tol: 1e-3,
            max_iter: 100,
            restarts: 30,
        }
    }
}

/// A setting the solver cannot use.
#[derive(Debug, thiserror::Error)]
#[error("invalid setting: {0}")]
pub struct SettingError(String);

/// The module.
pub struct SolverModule {
    solver: ArmSolver,
}

fn ack(values: impl IntoIterator<Item = Value>) -> Reply {
    Reply::Send(iolite_ports::ack(values))
}

fn group(key: &str, v: &[f64]) -> Value {
    Value::List(
        Bottle::new()
            .with(Value::Vocab(Vocab::new(key).expect("a short word")))
            .with(Value::floats(v)),
    )
}

fn answer_groups(a: &WireAnswer) -> [Value; 2] {
    [group("x", &a.x), group("q", &a.q_deg)]
}

fn mode_word(m: PoseMode) -> Value {
    Value::Vocab(Vocab::new_const(if m == PoseMode::Full {
        "full"
    } else {
        "xyz"
    }))
}

fn list_numbers(values: &[Value]) -> Option<Vec<f64>> {
    match values {
        [Value::List(l)] => l
            .iter()
            .map(|v| v.as_float().filter(|x| x.is_finite()))
            .collect(),
        _ => values
            .iter()
            .map(|v| v.as_float().filter(|x| x.is_finite()))
            .collect(),
    }
}

impl SolverModule {
    fn answer(&mut self, cmd: SolverCommand) -> Result<Reply, String> {
        let s = &mut self.solver;
        Ok(match cmd {
            SolverCommand::Ask { xd, mode, q } => {
                let a = s.ask(&xd, mode, q.as_deref())?;
                log::debug!(
                    "ask: ok {} pos_err {:.2e} ori_err {:.2e}",
                    a.ok,
                    a.pos_err,
                    a.ori_err
                );
                ack(answer_groups(&a))
            }
            SolverCommand::AskBatch { xds, mode, q } => {
                let answers = s.ask_batch(&xds, mode, q.as_deref())?;
                let list: Bottle = answers
                    .iter()
                    .map(|a| {
                        let [x, q] = answer_groups(a);
                        Value::List(
                            Bottle::new()
                                .with(i64::from(a.ok))
                                .with(a.pos_err)
                                .with(a.ori_err)
                                .with(x)
                                .with(q),
                        )
                    })
                    .collect();
                ack([Value::List(list)])
            }
            SolverCommand::Get(key, arg) => match key.as_str() {
                "dof" => ack([Value::List(s.dof().into_iter().map(Value::Int).collect())]),
                "lim" => {
                    let i = arg
                        .and_then(|i| usize::try_from(i).ok())
                        .ok_or("get lim <joint index>")?;
                    let (lo, hi) = s.limits_deg(i).ok_or_else(|| format!("no joint {i}"))?;
                    ack([Value::Float(lo), Value::Float(hi)])
                }
                "tol" => ack([Value::Float(s.options.pos_tol)]),
                "pose" => ack([mode_word(s.mode)]),
                "rest_pos" => ack([Value::floats(&s.rest().0)]),
                "rest_weights" => ack([Value::floats(&s.rest().1)]),
                other => return Err(format!("get: unknown key {other:?}")),
            },
            SolverCommand::Set(key, values) => match key.as_str() {
                "dof" => {
                    let mask: Option<Vec<i64>> = match values.as_slice() {
                        [Value::List(l)] => l.iter().map(Value::as_int).collect(),
                        _ => None,
                    };
                    s.set_dof(&mask.ok_or("set dof (d0 ... d9)")?)?;
                    ack([Value::List(s.dof().into_iter().map(Value::Int).collect())])
                }
                "lim" => {
                    let n = list_numbers(&values).ok_or("set lim i min max")?;
                    let [i, lo, hi] = n[..] else {
                        return Err("set lim i min max".into());
                    };
                    if i < 0.0 || i.fract() != 0.0 {
                        return Err("the joint index is a whole number".into());
                    }
                    s.set_limits_deg(i as usize, lo, hi)?;
                    ack([Value::Float(lo), Value::Float(hi)])
                }
                "tol" => match list_numbers(&values).as_deref() {
                    Some([t]) if *t > 0.0 => {
                        s.options.pos_tol = *t;
                        ack([Value::Float(*t)])
                    }
                    _ => return Err("set tol <metres > 0>".into()),
                },
                "pose" => {
                    s.mode = match values.first().and_then(Value::as_word).as_deref() {
                        Some("full") => PoseMode::Full,
                        Some("xyz") => PoseMode::Xyz,
                        _ => return Err("set pose full|xyz".into()),
                    };
                    ack([mode_word(s.mode)])
                }
                "rest_pos" | "rest_weights" => {
                    let v = list_numbers(&values).ok_or("expected a list of numbers")?;
                    if key == "rest_pos" {
                        s.set_rest(Some(&v), None)?;
                    } else {
                        s.set_rest(None, Some(&v))?;
                    }
                    let (q, w) = s.rest();
                    ack([Value::floats(if key == "rest_pos" { &q } else { &w })])
                }
                other => return Err(format!("set: unknown key {other:?}")),
            },
        })
    }
}

impl Module for SolverModule {
    type Settings = SolverSettings;
    const DEFAULT_NAME: &'static str = "/cartesianSolver/right_arm";

    fn default_name(settings: &SolverSettings) -> String {
        format!("/cartesianSolver/{}", settings.part)
    }

    fn configure(_ctx: &Context, s: SolverSettings) -> Result<Self, ModuleError> {
        let part: Part = s.part.parse()?;
        let version: Version = s.robot_version.parse()?;
        let model =
            Kinematics::new(version, s.urdf.as_deref()).map_err(|e| SettingError(e.to_string()))?;
        let mut solver = ArmSolver::new(part, &model).map_err(SettingError)?;
        solver.set_dof(&s.dof).map_err(SettingError)?;
        solver
            .set_rest(Some(&s.rest_pos), Some(&s.rest_weights))
            .map_err(SettingError)?;
        solver.mode = match s.pose.as_str() {
            "full" => PoseMode::Full,
            "xyz" => PoseMode::Xyz,
            other => return Err(SettingError(format!("pose {other:?}: use full or xyz")).into()),
        };
        if !(s.pos_tol > 0.0 && s.ori_tol > 0.0) || s.max_iter == 0 {
            return Err(SettingError("pos_tol, ori_tol and max_iter must be > 0".into()).into());
        }
        solver.options.pos_tol = s.pos_tol;
        solver.options.ori_tol = s.ori_tol;
        solver.options.max_iterations = s.max_iter;
        solver.options.restarts = s.restarts;
        log::info!(
            "{part} ({}): {} joints, dof {:?}",
            model.describe(),
            solver.chain().len(),
            solver.dof()
        );
        Ok(Self { solver })
    }

    fn period(&self) -> Option<Duration> {
        None
    }

    fn respond(&mut self, _ctx: &Context, command: &Bottle) -> Reply {
        reply_to(parse(command), |cmd| self.answer(cmd))
    }

    fn help(&self) -> Vec<String> {
        [
            "ask ([xd] (x y z ax ay az theta)) [([pose] [full]|[xyz])] [([q] (...))]",
            "ask (batch ((pose) ...))",
            "get|set dof",
            "get|set lim",
            "get|set tol",
            "get|set pose",
            "get|set rest_pos",
            "get|set rest_weights",
        ]
        .map(String::from)
        .to_vec()
    }
}

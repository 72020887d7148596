//! Inverse kinematics for any [`Chain`]: full-pose or position-only targets, hard joint
//! limits, the chain's DOF mask, an optional rest posture, warm starts, random restarts, and
//! batches solved in parallel.
//!
//! # Algorithm
//!
//! Levenberg-Marquardt on the free joints, with the error `[p_d - p; w · log(R_d Rᵀ)]`
//! (position in metres, orientation as the rotation vector in the root frame, weighed by
//! [`IkOptions::orientation_weight`] metres per radian) and the chain's analytic geometric
//! Jacobian. Joint limits are hard: each step solves the damped normal equations under box
//! bounds with a small active set (joints at a limit that the step pushes outwards are held,
//! joints that would overshoot are stopped at the limit and the rest re-solved), so every
//! iterate is within limits. A rest posture is a second-priority task: while converging, its
//! pull is projected into the null space of the pose task; once the target is reached, Newton
//! steps on the rest cost within the self-motion manifold (each followed by task steps back
//! within the tolerances) polish the posture, and only postures that still meet the
//! tolerances are kept, so it never costs accuracy.
//!
//! An attempt that stalls (its cost not halved in 8 iterations, or a damping that keeps
//! growing) is abandoned for a new start drawn uniformly within the limits, as TRAC-IK does,
//! up to [`IkOptions::restarts`] times. When no attempt reaches the target, the closest one
//! is descended to its local minimum without giving up early, so an unreachable target gets
//! the closest pose found.
//!
//! Linear inequalities on the joints ([`IkOptions::constraints`], e.g. iKin's arm
//! constraints from [`icub_arm_constraints`]) turn each step into a small QP, solved with
//! clarabel, after the start is projected onto the feasible set; every iterate then meets
//! them. Without them no QP is solved: the active-set step is exact enough and much cheaper.
//!
//! # Performance
//! On the iCub v2 arms (10 joints, full pose, 1e-4 m / 1e-3 rad, from the middle of the
//! limits) a solve takes about 8 iterations, 10-20 us median on one core; `iolite bench ik`
//! measures it. With the linear constraints, about 0.6 ms median.
//!
//! # Example
//! ```
//! use iolite_robots::{Part, icub_chain};
//! use iolite_robots::ik::{IkOptions, Target, solve};
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let arm = icub_chain(Part::RightArm, "v2".parse()?)?;
//! let q_goal = [0.1, 0.0, 0.2, -0.8, 0.6, 0.3, 1.2, 0.2, -0.3, 0.1];
//! let target = Target::Pose(arm.fk(&q_goal)?);
//! let q0 = [0.0, 0.0, 0.0, -0.5, 0.5, 0.0, 0.8, 0.0, 0.0, 0.0];
//! let solution = solve(&arm, &target, &q0, &IkOptions::default())?;
//! assert!(solution.ok);
//! assert!(solution.pos_err <= 1e-4 && solution.ori_err <= 1e-3);
//! # Ok(())
//! # }
//! ```

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rayon::prelude::*;
use thiserror::Error;

use crate::chain::Chain;
use crate::math::{Jacobian, Pose, Rotation, Vector3};

/// What the end effector must reach, in the chain's root frame (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Target {
    /// Position and orientation.
    Pose(Pose),
    /// Position only; the orientation is free.
    Position(Vector3),
}

impl Target {
    /// The target position.
    pub fn position(&self) -> Vector3 {
        match self {
            Self::Pose(p) => p.translation.vector,
            Self::Position(p) => *p,
        }
    }

    /// The target orientation, if the target has one.
    pub fn rotation(&self) -> Option<Rotation> {
        match self {
            Self::Pose(p) => Some(p.rotation),
            Self::Position(_) => None,
        }
    }
}

/// A preferred posture, pursued in the null space of the pose task (iKin's 3rd task, e.g. the
/// torso pulled towards 0 with `rest_weights (1 1 1 0 0 0 0 0 0 0)`).
#[derive(Debug, Clone, PartialEq)]
pub struct RestPosture {
    /// The preferred joint values, one per chain joint (radians).
    pub q: Vec<f64>,
    /// How strongly each joint is pulled, one per chain joint: 0 not at all, 1 fully (values
    /// above 1 act as 1). They enter squared, as iKin's `rest_weights` do.
    pub weights: Vec<f64>,
}

/// A linear inequality on the joint values, `lower <= Σ coefficients[i] · q[i] <= upper`
/// (radians), such as iKin's shoulder cable-length and elbow constraints
/// ([`icub_arm_constraints`]). Either bound may be infinite.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearConstraint {
    /// One coefficient per chain joint.
    pub coefficients: Vec<f64>,
    /// Lower bound (`f64::NEG_INFINITY` for none).
    pub lower: f64,
    /// Upper bound (`f64::INFINITY` for none).
    pub upper: f64,
}

impl LinearConstraint {
    /// The constrained value `Σ coefficients[i] · q[i]`.
    pub fn value(&self, q: &[f64]) -> f64 {
        self.coefficients.iter().zip(q).map(|(c, v)| c * v).sum()
    }

    /// Whether `q` satisfies the constraint within `slack`.
    pub fn holds(&self, q: &[f64], slack: f64) -> bool {
        let v = self.value(q);
        v >= self.lower - slack && v <= self.upper + slack
    }
}

/// How far (radians) an answer may be outside a [`LinearConstraint`] and still count as
/// meeting it (the interior-point QP solver meets constraints to about 1e-9).
pub const CONSTRAINT_SLACK: f64 = 1e-7;

/// iKin's linear constraints of the iCub arm (`iCubAdditionalArmConstraints`), for the
/// 10-joint arm chain of [`crate::icub_chain`] (3 torso + 7 arm joints): the shoulder
/// cable-length limits (hardware before v3 only), the upper arm kept off the torso, the
/// shoulder abduction limit (100 deg) and the forearm kept off the upper arm.
pub fn icub_arm_constraints(version: crate::Version) -> Vec<LinearConstraint> {
    const N: usize = 10;
    // Chain indices of shoulder pitch, roll, yaw, elbow and wrist pronosupination.
    let (s0, s1, s2, e, p) = (3, 4, 5, 6, 7);
    let rad = f64::to_radians;
    let row = |terms: &[(usize, f64)], lower: f64, upper: f64| {
        let mut coefficients = vec![0.0; N];
        for &(i, c) in terms {
            coefficients[i] = c;
        }
        LinearConstraint {
            coefficients,
            lower,
            upper,
        }
    };
    let inf = f64::INFINITY;
    let mut out = Vec::new();
    if version.torso_reversed() {
        // Hardware < 3.0: cable lengths.
        out.push(row(&[(s0, 1.71), (s1, -1.71)], rad(-347.0), inf));
        out.push(row(
            &[(s0, 1.71), (s1, -1.71), (s2, -1.71)],
            rad(-366.57),
            rad(112.42),
        ));
        out.push(row(&[(s1, 1.0), (s2, 1.0)], rad(-66.6), rad(213.3)));
    }
    // Upper arm off the torso: on or above the line through (s2, s1) = (-37, 28) and
    // (80, 23) deg.
    let shou_m = (23.0 - 28.0) / (80.0 + 37.0);
    let shou_n = rad(28.0 - shou_m * -37.0);
    out.push(row(&[(s1, 1.0), (s2, -shou_m)], shou_n, inf));
    // Maximum abduction.
    out.push(row(&[(s1, 1.0)], -inf, rad(100.0)));
    // Forearm off the upper arm: the line through (e, p) = (85, 90) and (105, 40) deg.
    let elb_m = (40.0 - 90.0) / (105.0 - 85.0);
    let elb_n = rad(90.0 - elb_m * 85.0);
    out.push(row(&[(e, -elb_m), (p, 1.0)], -inf, elb_n));
    out.push(row(&[(e, elb_m), (p, 1.0)], -elb_n, inf));
    out
}

/// Tuning of [`solve`] and [`solve_batch`].
#[derive(Debug, Clone, PartialEq)]
pub struct IkOptions {
    /// Position tolerance, metres (default 1e-4, iKin's `tol`).
    pub pos_tol: f64,
    /// Orientation tolerance (angle of the rotation error), radians (default 1e-3); unused
    /// for [`Target::Position`].
    pub ori_tol: f64,
    /// Iterations per attempt (the first from `q0`, each restart, and the last descent when
    /// nothing reached the target); default 100.
    pub max_iterations: usize,
    /// Random restarts after the first attempt before giving up; default 30.
    pub restarts: usize,
    /// Optional rest posture, a second-priority task; default none.
    pub rest: Option<RestPosture>,
    /// Metres of position error one radian of orientation error weighs as in the cost
    /// (default 0.2). Only the path depends on it: success is judged on both tolerances.
    pub orientation_weight: f64,
    /// Seed of the restarts' random starts (default 0): a solve is deterministic for a seed.
    pub seed: u64,
    /// Linear inequalities on the joints, on top of the joint limits (default none). With
    /// any, every step is a small QP solved by clarabel (slower: about a millisecond a solve).
    pub constraints: Vec<LinearConstraint>,
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            pos_tol: 1e-4,
            ori_tol: 1e-3,
            max_iterations: 100,
            restarts: 30,
            rest: None,
            orientation_weight: 0.2,
            seed: 0,
            constraints: Vec::new(),
        }
    }
}

impl IkOptions {
    /// The defaults with the given tolerances (metres, radians).
    pub fn with_tolerances(pos_tol: f64, ori_tol: f64) -> Self {
        Self {
            pos_tol,
            ori_tol,
            ..Self::default()
        }
    }
}

/// The answer of [`solve`]: always the best joint vector found, with its pose and errors,
/// also when the target was not reached.
#[derive(Debug, Clone, PartialEq)]
pub struct IkSolution {
    /// Joint values, one per chain joint (blocked joints keep their `q0` value).
    pub q: Vec<f64>,
    /// The end-effector pose at `q`, root frame.
    pub pose: Pose,
    /// Distance from the target position, metres.
    pub pos_err: f64,
    /// Angle of the rotation from the reached to the target orientation, radians (0 for
    /// [`Target::Position`]).
    pub ori_err: f64,
    /// Whether `pos_err <= pos_tol`, `ori_err <= ori_tol` (full pose), the free joints are
    /// within their limits and the linear constraints hold (within [`CONSTRAINT_SLACK`]).
    /// When false, `q` is the closest pose found (least
    /// `pos_err² + (orientation_weight · ori_err)²`).
    pub ok: bool,
    /// Iterations run, all attempts together.
    pub iterations: usize,
    /// Restarts used (0 when the first attempt gave the answer).
    pub restarts: usize,
}

/// Why [`solve`] refused a query.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum IkError {
    /// `q0` (or a rest posture vector) has the wrong length.
    #[error("{what}: expected {expected} joint values, got {got}")]
    WrongLength {
        /// Which vector.
        what: &'static str,
        /// The chain's number of joints.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// A value of `q0` (or of a rest posture vector) is NaN or infinite.
    #[error("{what}: joint {index} is not a finite number ({value})")]
    NotFinite {
        /// Which vector.
        what: &'static str,
        /// Which joint.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The target has a NaN or infinite coordinate.
    #[error("the target is not finite")]
    TargetNotFinite,
    /// The target's quaternion is not of unit norm.
    #[error("the target rotation is not a unit quaternion (norm {norm})")]
    NotARotation {
        /// The quaternion's norm.
        norm: f64,
    },
    /// An option is out of its range.
    #[error("option {option}: {reason}")]
    BadOption {
        /// The option.
        option: &'static str,
        /// What is wrong.
        reason: &'static str,
    },
}

/// Solves the inverse kinematics of `chain` for `target` from `q0`.
///
/// The first attempt starts at `q0` with its free joints clamped into their limits (a warm
/// start); restarts draw the free joints uniformly within their limits, seeded by
/// [`IkOptions::seed`]. Blocked joints (`chain.free()[i] == false`) keep their `q0` value.
///
/// # Errors
/// [`IkError`] for a `q0` of the wrong length or with non-finite values, a non-finite
/// target, a non-unit target quaternion, or options out of range. An unreachable target is
/// not an error: the solution has `ok == false` and the closest pose found.
pub fn solve(
    chain: &Chain,
    target: &Target,
    q0: &[f64],
    options: &IkOptions,
) -> Result<IkSolution, IkError> {
    validate(chain, target, q0, options)?;
    Ok(Solver::new(chain, target, q0, options).run(options.seed))
}

/// Solves many targets from the same `q0`, in parallel (rayon).
///
/// Target `i` is solved with the seed `options.seed.wrapping_add(i)`, so
/// `solve_batch(..)[i]` equals [`solve`] of target `i` with that seed, whatever the number
/// of threads.
pub fn solve_batch(
    chain: &Chain,
    targets: &[Target],
    q0: &[f64],
    options: &IkOptions,
) -> Vec<Result<IkSolution, IkError>> {
    targets
        .par_iter()
        .enumerate()
        .map(|(i, target)| {
            validate(chain, target, q0, options)?;
            let seed = options.seed.wrapping_add(i as u64);
            Ok(Solver::new(chain, target, q0, options).run(seed))
        })
        .collect()
}

fn validate(
    chain: &Chain,
    target: &Target,
    q0: &[f64],
    options: &IkOptions,
) -> Result<(), IkError> {
    let n = chain.len();
    let check = |what: &'static str, v: &[f64]| {
        if v.len() != n {
            return Err(IkError::WrongLength {
                what,
                expected: n,
                got: v.len(),
            });
        }
        match v.iter().position(|x| !x.is_finite()) {
            Some(index) => Err(IkError::NotFinite {
                what,
                index,
                value: v[index],
            }),
            None => Ok(()),
        }
    };
    check("q0", q0)?;
    if !target.position().iter().all(|v| v.is_finite()) {
        return Err(IkError::TargetNotFinite);
    }
    if let Target::Pose(p) = target {
        let c = p.rotation.coords;
        if !c.iter().all(|v| v.is_finite()) {
            return Err(IkError::TargetNotFinite);
        }
        let norm = c.norm();
        if (norm - 1.0).abs() > 1e-6 {
            return Err(IkError::NotARotation { norm });
        }
    }
    let positive = |option: &'static str, v: f64| {
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(IkError::BadOption {
                option,
                reason: "must be a finite number > 0",
            })
        }
    };
    positive("pos_tol", options.pos_tol)?;
    positive("ori_tol", options.ori_tol)?;
    positive("orientation_weight", options.orientation_weight)?;
    for c in &options.constraints {
        check("constraint coefficients", &c.coefficients)?;
        if c.lower.is_nan()
            || c.upper.is_nan()
            || c.lower > c.upper
            || c.lower == f64::INFINITY
            || c.upper == f64::NEG_INFINITY
        {
            return Err(IkError::BadOption {
                option: "constraints",
                reason: "bounds must be ordered, lower < inf and upper > -inf",
            });
        }
    }
    if let Some(rest) = &options.rest {
        check("rest posture q", &rest.q)?;
        check("rest posture weights", &rest.weights)?;
        if rest.weights.iter().any(|w| *w < 0.0) {
            return Err(IkError::BadOption {
                option: "rest.weights",
                reason: "weights must be >= 0",
            });
        }
    }
    Ok(())
}

/// Fraction of the remaining distance to the rest posture pulled per iteration (weight 1).
const REST_GAIN: f64 = 0.5;
/// A rest-posture polish ends when the projected pull is below this (radians).
const REST_DONE: f64 = 1e-4;
/// An attempt is abandoned when its cost fell by less than `STALL_RATIO` over this many
/// iterations.
const STALL_WINDOW: usize = 8;
/// See [`STALL_WINDOW`].
const STALL_RATIO: f64 = 0.5;

/// Weight of the step length in the polish step, next to rest weights of 0 to 1.
const REST_PROXIMAL: f64 = 1e-2;
/// Task steps after a rest pull to get back within the tolerances.
const RESTORE_STEPS: usize = 3;

/// The outcome of a polish cycle.
enum Polish {
    /// Converged with a lower rest cost: kept.
    Better,
    /// Not kept.
    Worse,
    /// The pull is negligible: the posture is polished.
    Done,
}

/// Levenberg-Marquardt damping with Nielsen's update.
struct Damping {
    lambda: f64,
    nu: f64,
}

impl Damping {
    fn new() -> Self {
        Self {
            lambda: -1.0,
            nu: 2.0,
        }
    }

    /// Sets the first damping from the normal matrix's diagonal (m x m, row-major).
    fn start(&mut self, h: &[f64], m: usize) {
        if self.lambda < 0.0 {
            let max_diag = (0..m).map(|k| h[k * m + k]).fold(0.0, f64::max);
            self.lambda = 1e-3 * max_diag.max(1e-12);
        }
    }

    /// After an accepted step: gain ratio `rho` of actual to predicted reduction.
    fn accept(&mut self, cost: f64, new_cost: f64, pred: f64) {
        let rho = if pred > 0.0 {
            (cost - new_cost) / pred
        } else {
            0.0
        };
        self.lambda *= (1.0 - (2.0 * rho - 1.0).powi(3)).max(1.0 / 3.0);
        self.nu = 2.0;
    }

    fn reject(&mut self) {
        self.lambda *= self.nu;
        self.nu *= 2.0;
    }
}

/// The task error at one joint vector.
#[derive(Debug, Clone, Copy)]
struct Eval {
    pose: Pose,
    e: [f64; 6],
    cost: f64,
    pos_err: f64,
    ori_err: f64,
    /// Whether the linear constraints hold (within [`CONSTRAINT_SLACK`]).
    feasible: bool,
}

/// The best answer so far.
#[derive(Debug, Clone)]
struct Best {
    q: Vec<f64>,
    eval: Eval,
    ok: bool,
    rest_cost: f64,
}

/// A linear constraint on the free joints: `lower <= c0 + c · x <= upper`.
struct Lin {
    c: Vec<f64>,
    c0: f64,
    lower: f64,
    upper: f64,
}

struct Solver<'a> {
    chain: &'a Chain,
    goal_p: Vector3,
    goal_r: Option<Rotation>,
    rows: usize,
    w_o: f64,
    pos_tol: f64,
    ori_tol: f64,
    max_iterations: usize,
    restarts: usize,
    /// Chain indices of the free joints.
    free: Vec<usize>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Rest target and per-iteration gain of each free joint.
    rest: Option<(Vec<f64>, Vec<f64>)>,
    /// The linear constraints on the free joints.
    lin: Vec<Lin>,
    /// Set when the joint limits and the linear constraints leave no joint vector.
    infeasible: bool,
    /// Fraction of the rest pull taken: halved when a step is rejected, doubled (up to 1)
    /// when one is accepted.
    pull_scale: f64,
    q: Vec<f64>,
    q_try: Vec<f64>,
    jac: Jacobian,
    jac_try: Jacobian,
    // Work buffers, m = number of free joints.
    js: Vec<f64>,
    h: Vec<f64>,
    g: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
    dx: Vec<f64>,
    fixed: Vec<bool>,
    act: Vec<usize>,
    z: Vec<f64>,
}

impl<'a> Solver<'a> {
    fn new(chain: &'a Chain, target: &Target, q0: &[f64], options: &IkOptions) -> Self {
        let n = chain.len();
        let free: Vec<usize> = (0..n).filter(|&i| chain.free()[i]).collect();
        let m = free.len();
        let joints = chain.joints();
        let lo = free.iter().map(|&i| joints[i].min).collect();
        let hi = free.iter().map(|&i| joints[i].max).collect();
        let rest = options.rest.as_ref().and_then(|r| {
            let gains: Vec<f64> = free
                .iter()
                .map(|&i| REST_GAIN * (r.weights[i] * r.weights[i]).min(1.0))
                .collect();
            gains
                .iter()
                .any(|g| *g > 0.0)
                .then(|| (free.iter().map(|&i| r.q[i]).collect(), gains))
        });
        let lin = options
            .constraints
            .iter()
            .map(|lc| Lin {
                c: free.iter().map(|&i| lc.coefficients[i]).collect(),
                c0: (0..n)
                    .filter(|&i| !chain.free()[i])
                    .map(|i| lc.coefficients[i] * q0[i])
                    .sum(),
                lower: lc.lower,
                upper: lc.upper,
            })
            .collect();
        let mut q = q0.to_vec();
        for &i in &free {
            q[i] = q[i].clamp(joints[i].min, joints[i].max);
        }
        let rows = match target {
            Target::Pose(_) => 6,
            Target::Position(_) => 3,
        };
        Self {
            chain,
            goal_p: target.position(),
            goal_r: target.rotation(),
            rows,
            w_o: options.orientation_weight,
            pos_tol: options.pos_tol,
            ori_tol: options.ori_tol,
            max_iterations: options.max_iterations,
            restarts: options.restarts,
            free,
            lo,
            hi,
            rest,
            lin,
            infeasible: false,
            pull_scale: 1.0,
            q_try: q.clone(),
            q,
            jac: Jacobian::zeros(n),
            jac_try: Jacobian::zeros(n),
            js: vec![0.0; 6 * m],
            h: vec![0.0; m * m],
            g: vec![0.0; m],
            // Also holds the 6 x 6 (at most) task-space system of the rest pull.
            a: vec![0.0; (m * m).max(36)],
            b: vec![0.0; m.max(6)],
            dx: vec![0.0; m],
            fixed: vec![false; m],
            act: Vec::with_capacity(m),
            z: vec![0.0; m],
        }
    }

    /// Pose, Jacobian (into `jac`) and error at `q`.
    fn evaluate(&self, q: &[f64], jac: &mut Jacobian) -> Eval {
        let pose = self.chain.jacobian_into(q, jac);
        let dp = self.goal_p - pose.translation.vector;
        let mut e = [dp.x, dp.y, dp.z, 0.0, 0.0, 0.0];
        let pos_err = dp.norm();
        let mut ori_err = 0.0;
        let mut cost = pos_err * pos_err;
        if let Some(r) = &self.goal_r {
            let w = (r * pose.rotation.inverse()).scaled_axis();
            ori_err = w.norm();
            e[3] = self.w_o * w.x;
            e[4] = self.w_o * w.y;
            e[5] = self.w_o * w.z;
            cost += self.w_o * self.w_o * ori_err * ori_err;
        }
        Eval {
            pose,
            e,
            cost,
            pos_err,
            ori_err,
            feasible: self.feasible(q, CONSTRAINT_SLACK),
        }
    }

    fn converged(&self, ev: &Eval) -> bool {
        ev.feasible
            && ev.pos_err <= self.pos_tol
            && (self.goal_r.is_none() || ev.ori_err <= self.ori_tol)
    }

    /// Whether the joint vector `q` meets the linear constraints within `slack`.
    fn feasible(&self, q: &[f64], slack: f64) -> bool {
        self.lin.iter().all(|l| {
            let v = l.c0
                + self
                    .free
                    .iter()
                    .zip(&l.c)
                    .map(|(&i, c)| c * q[i])
                    .sum::<f64>();
            v >= l.lower - slack && v <= l.upper + slack
        })
    }

    fn rest_cost(&self, q: &[f64]) -> f64 {
        match &self.rest {
            None => 0.0,
            Some((r, gain)) => self
                .free
                .iter()
                .enumerate()
                .map(|(k, &i)| gain[k] * (q[i] - r[k]).powi(2))
                .sum(),
        }
    }

    fn offer(&self, best: &mut Option<Best>, ev: &Eval) {
        let ok = self.converged(ev);
        let rest_cost = self.rest_cost(&self.q);
        let better = match best {
            None => true,
            Some(b) => match (ok, b.ok) {
                (true, false) => true,
                (false, true) => false,
                (true, true) => rest_cost < b.rest_cost,
                (false, false) => ev.cost < b.eval.cost,
            },
        };
        if better {
            *best = Some(Best {
                q: self.q.clone(),
                eval: *ev,
                ok,
                rest_cost,
            });
        }
    }

    fn run(mut self, seed: u64) -> IkSolution {
        let mut best = None;
        let mut iterations = 0;
        let mut restarts = 0;
        let mut rng = None;
        for attempt in 0..=self.restarts {
            if attempt > 0 {
                let rng = rng.get_or_insert_with(|| StdRng::seed_from_u64(seed));
                for (k, &i) in self.free.iter().enumerate() {
                    let u: f64 = rng.random();
                    self.q[i] = (self.lo[k] + u * (self.hi[k] - self.lo[k])).min(self.hi[k]);
                }
                restarts = attempt;
            }
            let done = self.descend(&mut best, &mut iterations, true);
            if done
                || best.as_ref().is_some_and(|b: &Best| b.ok)
                || self.free.is_empty()
                || self.infeasible
            {
                break;
            }
        }
        // Out of reach (or out of attempts): descend from the closest start found to its
        // local minimum, without giving up early.
        if let Some(b) = &best
            && !b.ok
            && !self.free.is_empty()
            && !self.infeasible
        {
            self.q.copy_from_slice(&b.q);
            self.descend(&mut best, &mut iterations, false);
        }
        let best = best.unwrap_or_else(|| {
            // Unreachable in practice (an attempt always offers its end point).
            let mut jac = Jacobian::zeros(self.chain.len());
            let eval = self.evaluate(&self.q, &mut jac);
            Best {
                q: self.q.clone(),
                eval,
                ok: false,
                rest_cost: 0.0,
            }
        });
        let within = self.free.iter().all(|&i| {
            best.q[i] >= self.chain.joints()[i].min && best.q[i] <= self.chain.joints()[i].max
        });
        IkSolution {
            ok: best.ok && within && self.feasible(&best.q, CONSTRAINT_SLACK),
            q: best.q,
            pose: best.eval.pose,
            pos_err: best.eval.pos_err,
            ori_err: best.eval.ori_err,
            iterations,
            restarts,
        }
    }

    /// One attempt from `self.q`. Returns whether the answer is final (converged, and the
    /// rest posture polished). With `give_up`, an attempt that stalls ends early; without, it
    /// runs to a local minimum (or `max_iterations`).
    fn descend(&mut self, best: &mut Option<Best>, iterations: &mut usize, give_up: bool) -> bool {
        if !self.lin.is_empty() && !self.feasible(&self.q, 0.0) && !self.free.is_empty() {
            // Start from the closest joint vector that meets the constraints.
            let m = self.free.len();
            let mut eye = vec![0.0; m * m];
            for k in 0..m {
                eye[k * m + k] = 1.0;
            }
            if self.qp(&eye, &vec![0.0; m]) {
                for (k, &i) in self.free.iter().enumerate() {
                    self.q[i] = (self.q[i] + self.dx[k]).clamp(self.lo[k], self.hi[k]);
                }
            } else {
                self.infeasible = true;
            }
        }
        self.pull_scale = 1.0;
        let mut jac = std::mem::replace(&mut self.jac, Jacobian::zeros(0));
        let mut jac_try = std::mem::replace(&mut self.jac_try, Jacobian::zeros(0));
        let mut cur = self.evaluate(&self.q, &mut jac);
        let mut lm = Damping::new();
        let mut history = [f64::INFINITY; STALL_WINDOW];
        let mut done = false;
        let mut it = 0;
        while !self.free.is_empty() {
            let ok = self.converged(&cur);
            if ok {
                self.offer(best, &cur);
                if self.rest.is_none() {
                    done = true;
                    break;
                }
            }
            if it >= self.max_iterations {
                break;
            }
            if ok {
                // Polish the rest posture: a pull in the null space, then task steps back
                // within the tolerances.
                match self.polish(&mut cur, &mut jac, &mut jac_try, &mut it) {
                    Polish::Better => {
                        self.offer(best, &cur);
                        self.pull_scale = (2.0 * self.pull_scale).min(1.0);
                    }
                    Polish::Worse => {
                        self.pull_scale *= 0.5;
                        if self.pull_scale < 1e-3 {
                            done = true;
                            break;
                        }
                    }
                    Polish::Done => {
                        done = true;
                        break;
                    }
                }
                continue;
            }
            let slot = it % STALL_WINDOW;
            let stall = if give_up { STALL_RATIO } else { 1.0 - 1e-9 };
            if history[slot] < f64::INFINITY && cur.cost > stall * history[slot] {
                break;
            }
            history[slot] = cur.cost;
            it += 1;
            self.normal_equations(&jac, &cur.e);
            lm.start(&self.h, self.free.len());
            let Some(pred) = self.step(lm.lambda) else {
                if !self.lin.is_empty() {
                    break;
                }
                lm.reject();
                continue;
            };
            if self.rest.is_some() {
                // Steer towards the rest posture while converging.
                self.rest_step(None);
            }
            self.q_try.copy_from_slice(&self.q);
            for (k, &i) in self.free.iter().enumerate() {
                self.q_try[i] = (self.q[i] + self.dx[k]).clamp(self.lo[k], self.hi[k]);
            }
            let trial = self.evaluate(&self.q_try, &mut jac_try);
            if trial.cost < cur.cost {
                lm.accept(cur.cost, trial.cost, pred);
                std::mem::swap(&mut self.q, &mut self.q_try);
                std::mem::swap(&mut jac, &mut jac_try);
                cur = trial;
                self.pull_scale = (2.0 * self.pull_scale).min(1.0);
            } else {
                lm.reject();
                // The pull may be what spoilt the step: take less of it next time.
                self.pull_scale *= 0.5;
                if lm.lambda > 1e20 {
                    break;
                }
            }
        }
        if !done {
            self.offer(best, &cur);
        }
        *iterations += it;
        self.jac = jac;
        self.jac_try = jac_try;
        done
    }

    /// The task step: box-constrained without linear constraints, a QP with them.
    fn step(&mut self, lambda: f64) -> Option<f64> {
        if self.lin.is_empty() {
            self.box_step(lambda)
        } else {
            self.qp_step(lambda)
        }
    }

    /// One polish cycle from the converged `cur`: a rest pull projected into the task's null
    /// space, then up to [`RESTORE_STEPS`] task steps back within the tolerances. Keeps the
    /// result if it is converged with a lower rest cost, else goes back to `cur`.
    fn polish(
        &mut self,
        cur: &mut Eval,
        jac: &mut Jacobian,
        jac_try: &mut Jacobian,
        it: &mut usize,
    ) -> Polish {
        let q_prev = self.q.clone();
        let prev = *cur;
        let rest_prev = self.rest_cost(&self.q);
        self.normal_equations(jac, &cur.e);
        self.dx.fill(0.0);
        let pull = self.rest_step(Some(&cur.e));
        if pull < REST_DONE {
            return Polish::Done;
        }
        for (k, &i) in self.free.iter().enumerate() {
            self.q[i] = (self.q[i] + self.dx[k]).clamp(self.lo[k], self.hi[k]);
        }
        *it += 1;
        *cur = self.evaluate(&self.q, jac);
        for _ in 0..RESTORE_STEPS {
            if self.converged(cur) || *it >= self.max_iterations {
                break;
            }
            self.normal_equations(jac, &cur.e);
            let max_diag = (0..self.free.len())
                .map(|k| self.h[k * self.free.len() + k])
                .fold(0.0, f64::max);
            if self.step(1e-6 * max_diag.max(1e-12)).is_none() {
                break;
            }
            self.q_try.copy_from_slice(&self.q);
            for (k, &i) in self.free.iter().enumerate() {
                self.q_try[i] = (self.q[i] + self.dx[k]).clamp(self.lo[k], self.hi[k]);
            }
            *it += 1;
            let trial = self.evaluate(&self.q_try, jac_try);
            if trial.cost >= cur.cost {
                break;
            }
            std::mem::swap(&mut self.q, &mut self.q_try);
            std::mem::swap(jac, jac_try);
            *cur = trial;
        }
        if self.converged(cur) && self.rest_cost(&self.q) < rest_prev {
            Polish::Better
        } else {
            self.q.copy_from_slice(&q_prev);
            *cur = self.evaluate(&self.q, jac);
            debug_assert_eq!(cur.cost, prev.cost);
            Polish::Worse
        }
    }

    /// Fills `js` (rows x m, row-major, orientation rows weighed), `h = jsᵀ js` and
    /// `g = jsᵀ e`.
    fn normal_equations(&mut self, jac: &Jacobian, e: &[f64; 6]) {
        let m = self.free.len();
        let rows = self.rows;
        for r in 0..rows {
            let s = if r < 3 { 1.0 } else { self.w_o };
            for (k, &i) in self.free.iter().enumerate() {
                self.js[r * m + k] = s * jac[(r, i)];
            }
        }
        for i in 0..m {
            let mut gi = 0.0;
            for (r, er) in e.iter().enumerate().take(rows) {
                gi += self.js[r * m + i] * er;
            }
            self.g[i] = gi;
            for j in i..m {
                let mut hij = 0.0;
                for r in 0..rows {
                    hij += self.js[r * m + i] * self.js[r * m + j];
                }
                self.h[i * m + j] = hij;
                self.h[j * m + i] = hij;
            }
        }
    }

    /// The damped Gauss-Newton step `dx` within the box `lo - x <= dx <= hi - x`, by a small
    /// active set. Returns the predicted cost reduction, or `None` if the system is singular.
    fn box_step(&mut self, lambda: f64) -> Option<f64> {
        let m = self.free.len();
        let max_diag = (0..m).map(|k| self.h[k * m + k]).fold(0.0, f64::max);
        let floor = 1e-9 * max_diag.max(1e-12);
        for k in 0..m {
            let x = self.q[self.free[k]];
            self.dx[k] = 0.0;
            self.fixed[k] =
                (x <= self.lo[k] && self.g[k] < 0.0) || (x >= self.hi[k] && self.g[k] > 0.0);
        }
        for _ in 0..=m {
            self.act.clear();
            self.act.extend((0..m).filter(|&k| !self.fixed[k]));
            let na = self.act.len();
            if na == 0 {
                break;
            }
            for (r, &i) in self.act.iter().enumerate() {
                let mut rhs = self.g[i];
                for c in 0..m {
                    if self.fixed[c] && self.dx[c] != 0.0 {
                        rhs -= self.h[i * m + c] * self.dx[c];
                    }
                }
                self.b[r] = rhs;
                for (s, &j) in self.act.iter().enumerate() {
                    self.a[r * na + s] = self.h[i * m + j];
                }
                self.a[r * na + r] += lambda * self.h[i * m + i].max(floor);
            }
            if !cholesky_solve(&mut self.a[..na * na], na, &mut self.b[..na]) {
                return None;
            }
            let mut violated = false;
            for (r, &i) in self.act.iter().enumerate() {
                let x = self.q[self.free[i]];
                let d = self.b[r];
                let (step, hit) = bounded_step(x, d, self.lo[i], self.hi[i]);
                self.dx[i] = step;
                if hit {
                    self.fixed[i] = true;
                    violated = true;
                }
            }
            if !violated {
                break;
            }
        }
        Some(self.predicted())
    }

    /// The model's cost reduction for `dx`: `2 gᵀdx - dxᵀ H dx`.
    fn predicted(&self) -> f64 {
        let m = self.free.len();
        let mut pred = 0.0;
        for i in 0..m {
            let mut hdx = 0.0;
            for j in 0..m {
                hdx += self.h[i * m + j] * self.dx[j];
            }
            pred += 2.0 * self.g[i] * self.dx[i] - self.dx[i] * hdx;
        }
        pred
    }

    /// The damped Gauss-Newton step under the joint limits and the linear constraints, as a
    /// QP solved by clarabel. Returns the predicted cost reduction, or `None` if the QP
    /// failed.
    fn qp_step(&mut self, lambda: f64) -> Option<f64> {
        let m = self.free.len();
        let max_diag = (0..m).map(|k| self.h[k * m + k]).fold(0.0, f64::max);
        let floor = 1e-9 * max_diag.max(1e-12);
        let mut p = self.h.clone();
        for k in 0..m {
            p[k * m + k] += lambda * self.h[k * m + k].max(floor);
        }
        let g = self.g.clone();
        if !self.qp(&p, &g) {
            return None;
        }
        for k in 0..m {
            let x = self.q[self.free[k]] + self.dx[k];
            self.fixed[k] = x <= self.lo[k] + 1e-9 || x >= self.hi[k] - 1e-9;
        }
        Some(self.predicted())
    }

    /// Solves `min ½ dxᵀ P dx - gᵀ dx` (`p` row-major m x m, symmetric positive definite)
    /// within the joint limits and the linear constraints with clarabel, into `dx`
    /// (clamped into the limits). Returns false if clarabel found no solution.
    fn qp(&mut self, p: &[f64], g: &[f64]) -> bool {
        let m = self.free.len();
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for j in 0..m {
            for i in 0..=j {
                rowval.push(i);
                nzval.push(p[i * m + j]);
            }
            colptr.push(rowval.len());
        }
        let pm = CscMatrix::new(m, m, colptr, rowval, nzval);
        let q: Vec<f64> = g.iter().map(|v| -v).collect();
        // Rows of A dx + s = b, s >= 0: the limits, then the finite sides of each constraint.
        let mut a: Vec<Vec<(usize, f64)>> = vec![Vec::new(); m];
        let mut b = Vec::new();
        for (k, col) in a.iter_mut().enumerate() {
            let x = self.q[self.free[k]];
            col.push((b.len(), 1.0));
            b.push(self.hi[k] - x);
            col.push((b.len(), -1.0));
            b.push(x - self.lo[k]);
        }
        for l in &self.lin {
            let v = l.c0
                + self
                    .free
                    .iter()
                    .zip(&l.c)
                    .map(|(&i, c)| c * self.q[i])
                    .sum::<f64>();
            for (bound, sign) in [(l.upper, 1.0), (l.lower, -1.0)] {
                if bound.is_finite() {
                    let r = b.len();
                    for (k, c) in l.c.iter().enumerate() {
                        if *c != 0.0 {
                            a[k].push((r, sign * c));
                        }
                    }
                    b.push(sign * (bound - v));
                }
            }
        }
        let (mut colptr, mut rowval, mut nzval) = (vec![0], Vec::new(), Vec::new());
        for col in &a {
            for &(r, v) in col {
                rowval.push(r);
                nzval.push(v);
            }
            colptr.push(rowval.len());
        }
        let am = CscMatrix::new(b.len(), m, colptr, rowval, nzval);
        let cones = [SupportedConeT::NonnegativeConeT(b.len())];
        let Ok(settings) = DefaultSettingsBuilder::default().verbose(false).build() else {
            return false;
        };
        let Ok(mut solver) = DefaultSolver::new(&pm, &q, &am, &b, &cones, settings) else {
            return false;
        };
        solver.solve();
        if !matches!(
            solver.solution.status,
            SolverStatus::Solved | SolverStatus::AlmostSolved
        ) {
            return false;
        }
        for k in 0..m {
            let x = self.q[self.free[k]];
            self.dx[k] = (x + solver.solution.x[k]).clamp(self.lo[k], self.hi[k]) - x;
        }
        true
    }

    /// Adds the rest posture's pull to `dx`: the projected pull of [`Solver::rest_pull`]
    /// while converging, or with `polish = Some(e)` the step of [`Solver::rest_newton`] for
    /// the task error `e` (which replaces `dx`). Under linear constraints the pull is
    /// shortened until the step stays feasible. Returns the norm of the pull before scaling.
    fn rest_step(&mut self, polish: Option<&[f64; 6]>) -> f64 {
        let pull_of = |s: &mut Self| match polish {
            Some(e) => s.rest_newton(e),
            None => s.rest_pull(),
        };
        if self.lin.is_empty() {
            return pull_of(self);
        }
        // The task step is feasible (a QP solution, or none): halve the pull until the sum
        // is too.
        let task = self.dx.clone();
        let norm = pull_of(self);
        let pull: Vec<f64> = self.dx.iter().zip(&task).map(|(d, t)| d - t).collect();
        let mut alpha = 1.0;
        for _ in 0..8 {
            self.q_try.copy_from_slice(&self.q);
            let mut inside = true;
            for (k, &i) in self.free.iter().enumerate() {
                self.dx[k] = task[k] + alpha * pull[k];
                let x = self.q[i] + self.dx[k];
                inside &= x >= self.lo[k] && x <= self.hi[k];
                self.q_try[i] = x;
            }
            if inside && self.feasible(&self.q_try, 1e-9) {
                return norm;
            }
            alpha *= 0.5;
        }
        self.dx.copy_from_slice(&task);
        0.0
    }

    /// The polish step, replacing `dx`: the step of least
    /// `Σ w_k (x_k + dx_k - r_k)² + ε |dx|²` (`w` the rest weights squared, `ε` a proximal
    /// term) whose linearised task error is zero (`js dx = e`), joints stopped at their limits
    /// by a small active set, scaled by `pull_scale`: a Newton step on the rest cost within
    /// the self-motion manifold. Returns the step's norm before scaling.
    fn rest_newton(&mut self, e: &[f64; 6]) -> f64 {
        let Some((r, gain)) = &self.rest else {
            return 0.0;
        };
        let m = self.free.len();
        let rows = self.rows;
        // d = w + ε, c = -w (x - r).
        let weight = |k: usize| gain[k] / REST_GAIN;
        let d: Vec<f64> = (0..m).map(|k| weight(k) + REST_PROXIMAL).collect();
        let c: Vec<f64> = (0..m)
            .map(|k| -weight(k) * (self.q[self.free[k]] - r[k]))
            .collect();
        self.fixed.fill(false);
        self.dx.fill(0.0);
        for _ in 0..=m {
            self.act.clear();
            self.act.extend((0..m).filter(|&k| !self.fixed[k]));
            // M = J D⁻¹ Jᵀ, y = J D⁻¹ c - (e - J_fixed dx_fixed); μ = M⁻¹ y.
            let mut trace = 0.0;
            for (i, ei) in e.iter().enumerate().take(rows) {
                let mut t = *ei;
                for k in 0..m {
                    if self.fixed[k] {
                        t -= self.js[i * m + k] * self.dx[k];
                    }
                }
                let mut y = -t;
                for &k in &self.act {
                    y += self.js[i * m + k] * c[k] / d[k];
                }
                self.b[i] = y;
                for j in 0..rows {
                    let mut v = 0.0;
                    for &k in &self.act {
                        v += self.js[i * m + k] * self.js[j * m + k] / d[k];
                    }
                    self.a[i * rows + j] = v;
                }
                trace += self.a[i * rows + i];
            }
            for i in 0..rows {
                self.a[i * rows + i] += 1e-9 * trace.max(1e-12);
            }
            if !cholesky_solve(&mut self.a[..rows * rows], rows, &mut self.b[..rows]) {
                self.dx.fill(0.0);
                return 0.0;
            }
            let mut violated = false;
            for &k in &self.act {
                let mut jmu = 0.0;
                for i in 0..rows {
                    jmu += self.js[i * m + k] * self.b[i];
                }
                let x = self.q[self.free[k]];
                let step = (c[k] - jmu) / d[k];
                let (bounded, hit) = bounded_step(x, step, self.lo[k], self.hi[k]);
                self.dx[k] = bounded;
                if hit {
                    self.fixed[k] = true;
                    violated = true;
                }
            }
            if !violated {
                break;
            }
        }
        let norm = self.dx.iter().map(|v| v * v).sum::<f64>().sqrt();
        for v in &mut self.dx {
            *v *= self.pull_scale;
        }
        norm
    }

    /// Adds the rest posture's pull, projected into the null space of the task rows of the
    /// joints the step left free and scaled by `pull_scale`, to `dx`. Returns the norm of the
    /// projected pull before scaling.
    fn rest_pull(&mut self) -> f64 {
        let Some((r, gain)) = &self.rest else {
            return 0.0;
        };
        let m = self.free.len();
        let rows = self.rows;
        self.act.clear();
        self.act.extend((0..m).filter(|&k| !self.fixed[k]));
        for k in 0..m {
            self.z[k] = 0.0;
        }
        for &k in &self.act {
            let x = self.q[self.free[k]] + self.dx[k];
            self.z[k] = -gain[k] * (x - r[k]);
        }
        // M = J Jᵀ (+ε), y = J z, u = M⁻¹ y, P z = z - Jᵀ u.
        let mut trace = 0.0;
        for i in 0..rows {
            for j in 0..rows {
                let mut s = 0.0;
                for &k in &self.act {
                    s += self.js[i * m + k] * self.js[j * m + k];
                }
                self.a[i * rows + j] = s;
            }
            trace += self.a[i * rows + i];
            let mut y = 0.0;
            for &k in &self.act {
                y += self.js[i * m + k] * self.z[k];
            }
            self.b[i] = y;
        }
        let eps = 1e-9 * trace.max(1e-12);
        for i in 0..rows {
            self.a[i * rows + i] += eps;
        }
        if !cholesky_solve(&mut self.a[..rows * rows], rows, &mut self.b[..rows]) {
            return 0.0;
        }
        let mut norm = 0.0;
        for &k in &self.act {
            let mut pz = self.z[k];
            for i in 0..rows {
                pz -= self.js[i * m + k] * self.b[i];
            }
            self.dx[k] += self.pull_scale * pz;
            norm += pz * pz;
        }
        norm.sqrt()
    }
}

/// Solves `a x = b` in place (`a` row-major n x n, symmetric positive definite; `b` becomes
/// `x`). Returns false if `a` is not positive definite.
fn cholesky_solve(a: &mut [f64], n: usize, b: &mut [f64]) -> bool {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= a[i * n + k] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= a[k * n + i] * b[k];
        }
        b[i] = s / a[i * n + i];
    }
    true
}

/// The step `d` from `x` cut at the bounds: the step that lands on the bound it would cross,
/// and whether it hit one.
fn bounded_step(x: f64, d: f64, lo: f64, hi: f64) -> (f64, bool) {
    if x + d < lo {
        (lo - x, true)
    } else if x + d > hi {
        (hi - x, true)
    } else {
        (d, false)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Part, icub_chain};

    fn mid(chain: &Chain) -> Vec<f64> {
        chain
            .joints()
            .iter()
            .map(|j| 0.5 * (j.min + j.max))
            .collect()
    }

    fn random_q(chain: &Chain, rng: &mut StdRng) -> Vec<f64> {
        chain.sample(|| rng.random::<f64>())
    }

    /// Checks a solution independently of the solver: FK, errors, limits.
    fn check_reached(chain: &Chain, target: &Target, s: &IkSolution, o: &IkOptions) {
        let pose = chain.fk(&s.q).unwrap();
        let pos_err = (pose.translation.vector - target.position()).norm();
        assert!((pos_err - s.pos_err).abs() < 1e-12);
        assert!(pos_err <= o.pos_tol, "pos_err {pos_err}");
        if let Some(r) = target.rotation() {
            let ori_err = pose.rotation.angle_to(&r);
            assert!((ori_err - s.ori_err).abs() < 1e-9);
            assert!(ori_err <= o.ori_tol, "ori_err {ori_err}");
        }
        assert!(chain.within_limits(&s.q, 0.0));
        assert!(s.ok);
    }

    #[test]
    fn full_pose_round_trips_on_icub_arms() {
        let o = IkOptions::default();
        for (part, version) in [
            (Part::RightArm, "v2"),
            (Part::LeftArm, "v2"),
            (Part::RightArm, "v1"),
            (Part::LeftArm, "v1.7"),
            (Part::RightArm, "v3"),
            (Part::LeftArm, "v3"),
        ] {
            let chain = icub_chain(part, version.parse().unwrap()).unwrap();
            let mut rng = StdRng::seed_from_u64(1);
            let q0 = mid(&chain);
            for _ in 0..200 {
                let target = Target::Pose(chain.fk(&random_q(&chain, &mut rng)).unwrap());
                let s = solve(&chain, &target, &q0, &o).unwrap();
                check_reached(&chain, &target, &s, &o);
            }
        }
    }

    #[test]
    fn position_only_targets() {
        let o = IkOptions::default();
        let chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        let mut rng = StdRng::seed_from_u64(2);
        let q0 = mid(&chain);
        for _ in 0..200 {
            let p = chain
                .fk(&random_q(&chain, &mut rng))
                .unwrap()
                .translation
                .vector;
            let target = Target::Position(p);
            let s = solve(&chain, &target, &q0, &o).unwrap();
            check_reached(&chain, &target, &s, &o);
            assert_eq!(s.ori_err, 0.0);
        }
    }

    #[test]
    fn blocked_joints_keep_their_values() {
        let o = IkOptions::default();
        let mut chain = icub_chain(Part::LeftArm, "v2".parse().unwrap()).unwrap();
        for i in 0..3 {
            assert!(chain.set_free(i, false));
        }
        let mut rng = StdRng::seed_from_u64(3);
        let mut q0 = mid(&chain);
        q0[0] = 0.2;
        q0[1] = -0.1;
        q0[2] = 0.3;
        for _ in 0..100 {
            let mut q = random_q(&chain, &mut rng);
            q[..3].copy_from_slice(&q0[..3]);
            let target = Target::Pose(chain.fk(&q).unwrap());
            let s = solve(&chain, &target, &q0, &o).unwrap();
            check_reached(&chain, &target, &s, &o);
            assert_eq!(&s.q[..3], &q0[..3]);
        }
    }

    #[test]
    fn few_free_joints_with_a_rest_posture() {
        // 4 free joints (shoulder and elbow), a 3-row task and a 3 x 3 null-space system.
        let mut chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        for i in [0, 1, 2, 7, 8, 9] {
            chain.set_free(i, false);
        }
        let o = IkOptions {
            rest: Some(RestPosture {
                q: vec![0.0; 10],
                weights: vec![1.0; 10],
            }),
            ..IkOptions::default()
        };
        let mut rng = StdRng::seed_from_u64(10);
        let q0 = mid(&chain);
        for _ in 0..50 {
            let mut q = random_q(&chain, &mut rng);
            for i in [0, 1, 2, 7, 8, 9] {
                q[i] = q0[i];
            }
            let target = Target::Position(chain.fk(&q).unwrap().translation.vector);
            let s = solve(&chain, &target, &q0, &o).unwrap();
            check_reached(&chain, &target, &s, &o);
            let full = Target::Pose(chain.fk(&q).unwrap());
            let s = solve(&chain, &full, &q0, &o).unwrap();
            assert!(chain.within_limits(&s.q, 0.0));
        }
    }

    #[test]
    fn warm_start_converges_in_a_few_iterations() {
        let o = IkOptions::default();
        let chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        let mut rng = StdRng::seed_from_u64(4);
        for _ in 0..100 {
            let q = random_q(&chain, &mut rng);
            let target = Target::Pose(chain.fk(&q).unwrap());
            let mut q0: Vec<f64> = q
                .iter()
                .map(|v| v + 0.02 * (rng.random::<f64>() - 0.5))
                .collect();
            chain.clamp(&mut q0);
            let s = solve(&chain, &target, &q0, &o).unwrap();
            check_reached(&chain, &target, &s, &o);
            assert!(s.iterations <= 5, "{} iterations", s.iterations);
            assert_eq!(s.restarts, 0);
        }
    }

    #[test]
    fn unreachable_target_gives_the_closest_pose() {
        let o = IkOptions::default();
        let chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        let goal = Vector3::new(-1.2, 1.4, 0.6); // 1.94 m from the root, in front and right
        let dir = goal.normalize();
        // The best a dense sampling finds; the solver must do at least as well.
        let mut rng = StdRng::seed_from_u64(5);
        let (mut sampled, mut reach) = (f64::INFINITY, 0.0_f64);
        for _ in 0..20_000 {
            let p = chain
                .fk(&random_q(&chain, &mut rng))
                .unwrap()
                .translation
                .vector;
            sampled = sampled.min((goal - p).norm());
            reach = reach.max(p.dot(&dir));
        }
        let target = Target::Position(goal);
        let s = solve(&chain, &target, &mid(&chain), &o).unwrap();
        assert!(!s.ok);
        assert!(chain.within_limits(&s.q, 0.0));
        let fk = chain.fk(&s.q).unwrap();
        assert!(((fk.translation.vector - goal).norm() - s.pos_err).abs() < 1e-12);
        assert!(
            s.pos_err <= sampled + 1e-9,
            "{} vs sampled {sampled}",
            s.pos_err
        );
        assert!(
            (s.pos_err - (goal.norm() - reach)).abs() < 0.02,
            "{} vs {}",
            s.pos_err,
            goal.norm() - reach
        );
        assert_eq!(s.restarts, o.restarts);

        // Full pose: not ok either, and the answer is the closest found, within limits.
        let full = Target::Pose(Pose::from_parts(goal.into(), Rotation::identity()));
        let s = solve(&chain, &full, &mid(&chain), &o).unwrap();
        assert!(!s.ok && chain.within_limits(&s.q, 0.0));
        assert!(s.pos_err < goal.norm() - reach + 0.1, "{}", s.pos_err);
    }

    #[test]
    fn bad_queries_are_refused() {
        let o = IkOptions::default();
        let chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        let q0 = mid(&chain);
        let nan = Target::Position(Vector3::new(0.1, f64::NAN, 0.0));
        assert_eq!(solve(&chain, &nan, &q0, &o), Err(IkError::TargetNotFinite));
        let inf = Target::Pose(Pose::translation(f64::INFINITY, 0.0, 0.0));
        assert_eq!(solve(&chain, &inf, &q0, &o), Err(IkError::TargetNotFinite));
        let skewed = Target::Pose(Pose::from_parts(
            nalgebra::Translation3::new(-0.3, 0.1, 0.0),
            Rotation::new_unchecked(nalgebra::Quaternion::new(1.0, 0.5, 0.0, 0.0)),
        ));
        assert!(matches!(
            solve(&chain, &skewed, &q0, &o),
            Err(IkError::NotARotation { .. })
        ));
        let ok = Target::Position(Vector3::new(-0.3, 0.1, 0.0));
        assert!(matches!(
            solve(&chain, &ok, &q0[..7], &o),
            Err(IkError::WrongLength {
                expected: 10,
                got: 7,
                ..
            })
        ));
        let mut q_nan = q0.clone();
        q_nan[4] = f64::NAN;
        assert!(matches!(
            solve(&chain, &ok, &q_nan, &o),
            Err(IkError::NotFinite { index: 4, .. })
        ));
        let bad = IkOptions {
            pos_tol: 0.0,
            ..IkOptions::default()
        };
        assert!(matches!(
            solve(&chain, &ok, &q0, &bad),
            Err(IkError::BadOption {
                option: "pos_tol",
                ..
            })
        ));
        let bad_rest = IkOptions {
            rest: Some(RestPosture {
                q: vec![0.0; 3],
                weights: vec![1.0; 10],
            }),
            ..IkOptions::default()
        };
        assert!(matches!(
            solve(&chain, &ok, &q0, &bad_rest),
            Err(IkError::WrongLength { got: 3, .. })
        ));
    }

    #[test]
    fn rest_posture_pulls_the_torso_to_zero() {
        let chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        let plain = IkOptions::default();
        let mut weights = vec![0.0; 10];
        weights[..3].fill(1.0);
        let rested = IkOptions {
            rest: Some(RestPosture {
                q: vec![0.0; 10],
                weights,
            }),
            ..IkOptions::default()
        };
        let mut rng = StdRng::seed_from_u64(6);
        let mut q0 = mid(&chain);
        q0[..3].copy_from_slice(&[0.3, 0.2, -0.2]);
        // Summed torso norms (with the rest term, without) over 100 targets the arm reaches
        // with the torso upright.
        let mut torso_norms = |make: &dyn Fn(Pose) -> Target| {
            let (mut with, mut without) = (0.0, 0.0);
            for _ in 0..100 {
                let mut q = random_q(&chain, &mut rng);
                q[..3].fill(0.0);
                let target = make(chain.fk(&q).unwrap());
                let a = solve(&chain, &target, &q0, &plain).unwrap();
                let b = solve(&chain, &target, &q0, &rested).unwrap();
                check_reached(&chain, &target, &a, &plain);
                check_reached(&chain, &target, &b, &rested);
                without += a.q[..3].iter().map(|v| v * v).sum::<f64>().sqrt();
                with += b.q[..3].iter().map(|v| v * v).sum::<f64>().sqrt();
            }
            (with, without)
        };
        let (with, without) = torso_norms(&|p| Target::Position(p.translation.vector));
        assert!(
            with < 0.02 * without,
            "torso norm {with} with rest vs {without} without"
        );
        // Full pose: 4 redundant joints, the torso goes most of the way.
        let (with, without) = torso_norms(&Target::Pose);
        assert!(
            with < 0.1 * without,
            "full pose: torso norm {with} with rest vs {without} without"
        );
    }

    #[test]
    fn batch_equals_single_solves() {
        let o = IkOptions {
            seed: 42,
            ..IkOptions::default()
        };
        let chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        let mut rng = StdRng::seed_from_u64(8);
        let mut targets: Vec<Target> = (0..40)
            .map(|_| Target::Pose(chain.fk(&random_q(&chain, &mut rng)).unwrap()))
            .collect();
        targets.push(Target::Position(Vector3::new(2.0, 0.0, 0.0)));
        targets.push(Target::Position(Vector3::new(f64::NAN, 0.0, 0.0)));
        let q0 = mid(&chain);
        let batch = solve_batch(&chain, &targets, &q0, &o);
        assert_eq!(batch.len(), targets.len());
        for (i, (t, b)) in targets.iter().zip(&batch).enumerate() {
            let single = solve(
                &chain,
                t,
                &q0,
                &IkOptions {
                    seed: 42 + i as u64,
                    ..o.clone()
                },
            );
            assert_eq!(&single, b, "target {i}");
        }
        assert_eq!(batch.last().unwrap(), &Err(IkError::TargetNotFinite));
        assert_eq!(batch, solve_batch(&chain, &targets, &q0, &o));
    }

    #[test]
    fn a_chain_without_free_joints_returns_its_pose() {
        let mut chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        for i in 0..10 {
            chain.set_free(i, false);
        }
        let q0 = mid(&chain);
        let target = Target::Position(Vector3::new(-0.3, 0.1, 0.0));
        let s = solve(&chain, &target, &q0, &IkOptions::default()).unwrap();
        assert_eq!(s.q, q0);
        assert_eq!(s.iterations, 0);
        assert_eq!(s.pose, chain.fk(&q0).unwrap());
    }

    #[test]
    fn icub_arm_constraints_are_met() {
        let chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        let constraints = icub_arm_constraints("v2".parse().unwrap());
        assert_eq!(constraints.len(), 7);
        assert_eq!(icub_arm_constraints("v3".parse().unwrap()).len(), 4);
        // The torso-touch line is s1 + 0.0427 s2 >= 0.461 rad (iKinCartesianSolver's LIC).
        let torso = &constraints[3];
        assert!((torso.coefficients[4] - 1.0).abs() < 1e-12);
        assert!((torso.coefficients[5] - 0.0427).abs() < 1e-4);
        assert!((torso.lower - 0.461).abs() < 1e-3);
        let o = IkOptions {
            constraints: constraints.clone(),
            ..IkOptions::default()
        };
        let holds = |q: &[f64]| constraints.iter().all(|c| c.holds(q, CONSTRAINT_SLACK));
        let mut rng = StdRng::seed_from_u64(9);
        // A start that breaks the abduction limit (shoulder roll 150 deg).
        let mut q0 = mid(&chain);
        q0[4] = 150f64.to_radians();
        assert!(!holds(&q0));
        let mut solved = 0;
        for _ in 0..40 {
            let q = loop {
                let q = random_q(&chain, &mut rng);
                if holds(&q) {
                    break q;
                }
            };
            let target = Target::Pose(chain.fk(&q).unwrap());
            let s = solve(&chain, &target, &q0, &o).unwrap();
            assert!(holds(&s.q));
            assert!(chain.within_limits(&s.q, 0.0));
            if s.ok {
                check_reached(&chain, &target, &s, &o);
                solved += 1;
            }
        }
        assert!(solved >= 39, "{solved}/40");
        // A pose only reachable beyond the abduction limit: the answer still meets it.
        let mut q = mid(&chain);
        q[4] = 155f64.to_radians();
        let target = Target::Pose(chain.fk(&q).unwrap());
        let s = solve(&chain, &target, &mid(&chain), &o).unwrap();
        assert!(holds(&s.q));
        assert!(s.ok == (s.pos_err <= o.pos_tol && s.ori_err <= o.ori_tol));
    }

    #[test]
    fn infeasible_constraints_give_no_ok() {
        let chain = icub_chain(Part::RightArm, "v2".parse().unwrap()).unwrap();
        let mut coefficients = vec![0.0; 10];
        coefficients[6] = 1.0;
        // The elbow above 3 rad: beyond its limit (106 deg).
        let o = IkOptions {
            constraints: vec![LinearConstraint {
                coefficients,
                lower: 3.0,
                upper: f64::INFINITY,
            }],
            ..IkOptions::default()
        };
        let target = Target::Pose(chain.fk(&mid(&chain)).unwrap());
        let s = solve(&chain, &target, &mid(&chain), &o).unwrap();
        assert!(!s.ok);
        assert!(chain.within_limits(&s.q, 0.0));
    }
}

//! `iolite bench ik`: solve rate and time of the iolite IK solver on random reachable
//! full-pose targets, and of the `k` crate's `JacobianIkSolver` on the same chain and
//! targets, in the same run.
//!
//! - Chains: iCub v2 right and left arm (3 torso + 7 arm joints, all free).
//! - Targets: the FK pose of joint vectors drawn uniformly within the limits, seeded by
//!   `--seed` (right arm with `seed`, left arm with `seed + 1`), so every target is reachable.
//! - Start: both solvers start every solve from the middle of the joint limits (no warm start
//!   from an earlier answer).
//! - Success: position error <= 1e-4 m and orientation error <= 1e-3 rad, measured by
//!   iolite's FK on the returned joints, with every joint within its limits. The same check
//!   judges both solvers.
//! - Timing: each solve is timed on its own, on one thread, so the per-solve numbers are
//!   honest latencies. The iolite solver runs with its defaults (`IkOptions::default()`,
//!   seed = target index); k's solver with the same tolerances and its own defaults
//!   otherwise (jacobian multiplier 0.5, 10 iterations, unless `--k-iterations`).
//! - The k chain is built from our joint origins (each joint's DH offset folded into its
//!   origin, the base into the first, the tip as a fixed end link); the benchmark first
//!   checks that k's FK equals ours on random joint vectors and stops if it does not.
//!
//! The table comes first, then the last stdout line: one JSON object, with both arms pooled
//! (`solve_rate` and `k_solve_rate` as fractions 0-1, times in microseconds) and the per-arm
//! numbers under `arms`. Progress goes to stderr.

use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context as _, ensure};
use indicatif::{ProgressBar, ProgressStyle};
use iolite_robots::ik::{IkOptions, Target, solve};
use iolite_robots::math::Pose;
use iolite_robots::{Chain, Kinematics, Part, Version};
use k::InverseKinematicsSolver as _;
use k::nalgebra as kna;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::json;

use crate::cli::BenchIkArgs;
use crate::command::quantile::{nearest_rank, sorted};

/// Position tolerance of both solvers, metres.
const POS_TOL: f64 = 1e-4;
/// Orientation tolerance of both solvers, radians.
const ORI_TOL: f64 = 1e-3;
/// The solve-rate target (fraction).
const RATE_GOAL: f64 = 0.995;
/// The median-time target, microseconds.
const MEDIAN_GOAL_US: f64 = 200.0;

/// Outcomes of one solver on one set of targets.
#[derive(Debug, Default)]
struct Stats {
    solved: usize,
    times_us: Vec<f64>,
    iterations: usize,
}

impl Stats {
    fn add(&mut self, other: &Stats) {
        self.solved += other.solved;
        self.times_us.extend_from_slice(&other.times_us);
        self.iterations += other.iterations;
    }

    fn count(&self) -> usize {
        self.times_us.len()
    }

    fn rate(&self) -> f64 {
        if self.times_us.is_empty() {
            0.0
        } else {
            self.solved as f64 / self.count() as f64
        }
    }

    /// The `p`-quantile (0-1) of the solve times, nearest rank.
    fn quantile(&self, p: f64) -> f64 {
        if self.times_us.is_empty() {
            return 0.0;
        }
        nearest_rank(&sorted(&self.times_us), p)
    }

    fn json(&self) -> serde_json::Value {
        json!({
            "solve_rate": self.rate(),
            "median_us": round(self.quantile(0.5)),
            "p99_us": round(self.quantile(0.99)),
            "max_us": round(self.quantile(1.0)),
        })
    }
}

fn round(v: f64) -> f64 {
    (v * 10.0).round() / 10.0
}

/// Runs the benchmark.
///
/// # Errors
/// When a chain cannot be built or k's FK differs from ours (not the same chain).
pub fn run(args: &BenchIkArgs) -> anyhow::Result<ExitCode> {
    let model = Kinematics::new(Version::default(), args.urdf.as_deref())?;
    let parts = [Part::RightArm, Part::LeftArm];
    let mut k_solver = k::JacobianIkSolver::<f64>::default();
    k_solver.allowable_target_distance = POS_TOL;
    k_solver.allowable_target_angle = ORI_TOL;
    if let Some(n) = args.k_iterations {
        k_solver.num_max_try = n;
    }
    let options = IkOptions::with_tolerances(POS_TOL, ORI_TOL);

    let bar = ProgressBar::new((2 * parts.len() * args.targets) as u64);
    bar.set_style(
        ProgressStyle::with_template("{msg:>18} [{bar:40}] {pos}/{len} ({eta})")
            .context("progress style")?
            .progress_chars("=> "),
    );
    let mut rows = Vec::new();
    for (arm_index, &part) in parts.iter().enumerate() {
        let chain = model
            .arm(part)
            .with_context(|| format!("building the {part} chain"))?;
        let mut rng = StdRng::seed_from_u64(args.seed.wrapping_add(arm_index as u64));
        let targets: Vec<Pose> = (0..args.targets)
            .map(|_| chain.fk(&random_q(&chain, &mut rng)))
            .collect::<Result<_, _>>()?;
        let k_arm = k_chain(&chain);
        same_chain(&chain, &k_arm, &mut rng)?;
        let start: Vec<f64> = chain
            .joints()
            .iter()
            .map(|j| 0.5 * (j.min + j.max))
            .collect();

        bar.set_message(format!("{part} iolite"));
        let mut ours = Stats::default();
        for (i, pose) in targets.iter().enumerate() {
            let opts = IkOptions {
                seed: i as u64,
                ..options.clone()
            };
            let target = Target::Pose(*pose);
            let t0 = Instant::now();
            let solution = solve(&chain, &target, &start, &opts);
            let dt = t0.elapsed();
            let solution = solution.with_context(|| format!("iolite solve of target {i}"))?;
            ours.times_us.push(dt.as_secs_f64() * 1e6);
            ours.iterations += solution.iterations;
            if solution.ok && reached(&chain, &solution.q, pose) {
                ours.solved += 1;
            }
            bar.inc(1);
        }

        bar.set_message(format!("{part} k"));
        let mut theirs = Stats::default();
        for pose in &targets {
            k_arm
                .set_joint_positions(&start)
                .context("k: setting the start")?;
            let target = to_k(pose);
            let t0 = Instant::now();
            let result = k_solver.solve(&k_arm, &target);
            let dt = t0.elapsed();
            theirs.times_us.push(dt.as_secs_f64() * 1e6);
            if result.is_ok() && reached(&chain, &k_arm.joint_positions(), pose) {
                theirs.solved += 1;
            }
            bar.inc(1);
        }
        rows.push((part.word().to_owned(), ours, theirs));
    }
    bar.finish_and_clear();

    let mut all_ours = Stats::default();
    let mut all_theirs = Stats::default();
    for (_, ours, theirs) in &rows {
        all_ours.add(ours);
        all_theirs.add(theirs);
    }

    println!(
        "iolite bench ik: {} random reachable full-pose targets per arm ({}, seed {}), \
         tolerances {POS_TOL:e} m / {ORI_TOL:e} rad, start at the middle of the limits, one thread",
        args.targets,
        model.describe(),
        args.seed
    );
    println!(
        "{:<10} {:<7} {:>13} {:>8} {:>11} {:>9} {:>9} {:>7}",
        "arm", "solver", "solved", "rate %", "median us", "p99 us", "max us", "iters"
    );
    let line = |arm: &str, solver: &str, s: &Stats, iters: Option<f64>| {
        println!(
            "{:<10} {:<7} {:>13} {:>8.2} {:>11.1} {:>9.1} {:>9.1} {:>7}",
            arm,
            solver,
            format!("{}/{}", s.solved, s.count()),
            100.0 * s.rate(),
            s.quantile(0.5),
            s.quantile(0.99),
            s.quantile(1.0),
            iters.map_or_else(|| "-".to_owned(), |v| format!("{v:.1}")),
        );
    };
    let mean_iters = |s: &Stats| s.iterations as f64 / s.count().max(1) as f64;
    for (arm, ours, theirs) in &rows {
        line(arm, "iolite", ours, Some(mean_iters(ours)));
        line(arm, "k", theirs, None);
    }
    line("both", "iolite", &all_ours, Some(mean_iters(&all_ours)));
    line("both", "k", &all_theirs, None);
    let met = all_ours.rate() >= RATE_GOAL && all_ours.quantile(0.5) <= MEDIAN_GOAL_US;
    println!(
        "target (solve rate >= {:.1} %, median <= {MEDIAN_GOAL_US} us): {}",
        100.0 * RATE_GOAL,
        if met { "met" } else { "NOT met" }
    );

    let arms: serde_json::Map<String, serde_json::Value> = rows
        .iter()
        .map(|(arm, ours, theirs)| {
            (
                arm.clone(),
                json!({ "iolite": ours.json(), "k": theirs.json() }),
            )
        })
        .collect();
    let summary = json!({
        "bench": "ik",
        "model": model.describe(),
        "targets": args.targets,
        "seed": args.seed,
        "arms_pooled": parts.iter().map(|p| p.word()).collect::<Vec<_>>(),
        "pos_tol_m": POS_TOL,
        "ori_tol_rad": ORI_TOL,
        "solve_rate": all_ours.rate(),
        "median_us": round(all_ours.quantile(0.5)),
        "p99_us": round(all_ours.quantile(0.99)),
        "max_us": round(all_ours.quantile(1.0)),
        "mean_iterations": round(mean_iters(&all_ours)),
        "k_solve_rate": all_theirs.rate(),
        "k_median_us": round(all_theirs.quantile(0.5)),
        "k_p99_us": round(all_theirs.quantile(0.99)),
        "k_iterations": k_solver.num_max_try,
        "arms": arms,
    });
    println!("{summary}");
    Ok(ExitCode::SUCCESS)
}

/// Joint values drawn uniformly within the limits.
fn random_q(chain: &Chain, rng: &mut StdRng) -> Vec<f64> {
    chain.sample(|| rng.random::<f64>())
}

/// Whether `q` is within the limits and its FK (ours) meets both tolerances.
fn reached(chain: &Chain, q: &[f64], target: &Pose) -> bool {
    let Ok(pose) = chain.fk(q) else {
        return false;
    };
    chain.within_limits(q, 0.0)
        && (pose.translation.vector - target.translation.vector).norm() <= POS_TOL
        && pose.rotation.angle_to(&target.rotation) <= ORI_TOL
}

/// The same chain in k's terms (k has its own nalgebra version: everything goes through
/// plain numbers).
fn k_chain(chain: &Chain) -> k::SerialChain<f64> {
    // Nodes hold their parents weakly: the chain keeps them all.
    let mut nodes: Vec<k::Node<f64>> = Vec::with_capacity(chain.len() + 1);
    for (i, j) in chain.joints().iter().enumerate() {
        // origin · R(axis, q + offset) = (origin · R(axis, offset)) · R(axis, q).
        let mut origin = j.origin * iolite_robots::math::rotation_about(&j.axis, j.offset);
        if i == 0 {
            origin = chain.base() * origin;
        }
        let node = k::NodeBuilder::new()
            .name(&j.name)
            .joint_type(k::JointType::Rotational {
                axis: kna::Unit::new_normalize(kna::Vector3::new(j.axis.x, j.axis.y, j.axis.z)),
            })
            .limits(Some(k::joint::Range::new(j.min, j.max)))
            .origin(to_k(&origin))
            .into_node();
        if let Some(p) = nodes.last() {
            node.set_parent(p);
        }
        nodes.push(node);
    }
    let tip = k::NodeBuilder::new()
        .name("tip")
        .joint_type(k::JointType::Fixed)
        .origin(to_k(chain.tip()))
        .into_node();
    if let Some(p) = nodes.last() {
        tip.set_parent(p);
    }
    nodes.push(tip);
    k::SerialChain::new_unchecked(k::Chain::from_nodes(nodes))
}

/// Our pose as k's.
fn to_k(pose: &Pose) -> kna::Isometry3<f64> {
    let t = pose.translation.vector;
    let r = pose.rotation;
    kna::Isometry3::from_parts(
        kna::Translation3::new(t.x, t.y, t.z),
        kna::UnitQuaternion::from_quaternion(kna::Quaternion::new(r.w, r.i, r.j, r.k)),
    )
}

/// Checks that k's FK equals ours on a few random joint vectors.
fn same_chain(chain: &Chain, k_arm: &k::SerialChain<f64>, rng: &mut StdRng) -> anyhow::Result<()> {
    ensure!(
        k_arm.dof() == chain.len(),
        "k chain has {} joints, ours {}",
        k_arm.dof(),
        chain.len()
    );
    for _ in 0..20 {
        let q = random_q(chain, rng);
        k_arm.set_joint_positions(&q).context("k: setting joints")?;
        let theirs = k_arm.end_transform();
        let ours = to_k(&chain.fk(&q)?);
        let dp = (ours.translation.vector - theirs.translation.vector).norm();
        let dr = ours.rotation.angle_to(&theirs.rotation);
        ensure!(
            dp < 1e-9 && dr < 1e-9,
            "k's FK differs from ours ({dp:e} m, {dr:e} rad): not the same chain"
        );
    }
    Ok(())
}

//! `iolite bench superquadric`: the superquadric fit and the grasp planning, timed, with
//! baselines in the same run.
//!
//! - Clouds: the visible half of known superquadrics (a box, a cylinder, an ellipsoid and
//!   a rounded box, each at several yaws, 3 to 8 cm semi-axes) standing on a table at
//!   z = -0.15 in front of iCub, seen from its head (0, 0, 0.3), with 1 mm gaussian noise and
//!   2% outliers, 300 and 1000 points, seeded by `--seed`; pre-processed as find-superquadric
//!   is (table removal, DBSCAN keeping the largest cluster: eps 2 cm and 5 neighbours for
//!   the sparse 300-point views, the pipelines' 1 cm and 10 for 1000), the table height
//!   given. A cloud the pre-processing or the fit refuses counts as a failure.
//! - Fit: the time of the fit alone ([`iolite_superquadric::Fit::elapsed`]), its residual
//!   (RMS radial distance of the points from the surface) and the centre's error. The
//!   baseline is the same solver minimising the thesis' cost (the volume-regularised
//!   in-out function of find-superquadric) instead of iolite's default normal distance.
//! - Grasps: [`iolite_grasp::plan`] for both arms of a v2 iCub on the true superquadric,
//!   with every candidate's IK in one parallel batch; the baseline solves the same
//!   candidates one after the other on one thread, as the original asks the cartesian
//!   solver once per candidate.
//!
//! The table comes first, then the last stdout line: one JSON object.

use std::process::ExitCode;

use anyhow::ensure;
use indicatif::{ProgressBar, ProgressStyle};
use iolite_grasp::{Arm, GraspSettings, Hand, plan};
use iolite_superquadric::{
    Dbscan, FitOptions, PreprocessOptions, Residual, Superquadric, fit_upright, preprocess,
    synthetic,
};
use nalgebra::{Point3, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::json;

use crate::cli::BenchSuperquadricArgs;
use crate::command::quantile::{nearest_rank, sorted};

/// The table height of the benchmark scenes.
const TABLE_Z: f64 = -0.15;
/// The fit-time target at 300 points, milliseconds.
const FIT_GOAL_MS: f64 = 2.0;
/// The planning-time target for both arms, milliseconds.
const PLAN_GOAL_MS: f64 = 10.0;

/// The median and the 99th percentile of `v`, nearest rank.
fn median_p99(v: &[f64]) -> (f64, f64) {
    let v = sorted(v);
    (nearest_rank(&v, 0.5), nearest_rank(&v, 0.99))
}

/// A random object of one of four shapes standing on the table within the arms' reach.
fn random_object(rng: &mut StdRng) -> Superquadric {
    let (e1, e2) = [(0.1, 0.1), (0.1, 1.0), (1.0, 1.0), (0.5, 0.3)][rng.random_range(0..4)];
    let axes = [
        rng.random_range(0.025..0.04),
        rng.random_range(0.025..0.045),
        rng.random_range(0.03..0.08),
    ];
    let centre = Vector3::new(
        rng.random_range(-0.40..-0.28),
        rng.random_range(-0.20..0.20),
        TABLE_Z + axes[2],
    );
    Superquadric::upright(
        centre,
        rng.random_range(0.0..std::f64::consts::PI),
        axes,
        e1,
        e2,
    )
}

/// Fit times (ms), residuals (m), centre errors (m) and failures of one method.
#[derive(Default)]
struct FitStats {
    times_ms: Vec<f64>,
    residuals: Vec<f64>,
    centre_errors: Vec<f64>,
    failures: usize,
}

impl FitStats {
    fn summary(&self) -> serde_json::Value {
        let (t50, t99) = median_p99(&self.times_ms);
        let (r50, r99) = median_p99(&self.residuals);
        let (c50, c99) = median_p99(&self.centre_errors);
        json!({
            "median_ms": t50, "p99_ms": t99,
            "median_residual_m": r50, "p99_residual_m": r99,
            "median_centre_error_m": c50, "p99_centre_error_m": c99,
            "failures": self.failures,
        })
    }
}

/// Runs the command.
pub fn run(args: &BenchSuperquadricArgs) -> anyhow::Result<ExitCode> {
    ensure!(args.clouds > 0, "--clouds must be positive");
    let iolite_options = FitOptions::default();
    let thesis_options = FitOptions {
        residual: Residual::InOut,
        ..FitOptions::default()
    };
    let viewpoint = Point3::new(0.0, 0.0, 0.3);
    let bar = ProgressBar::new((2 * args.clouds + args.objects) as u64).with_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len}").expect("a valid template"),
    );
    let mut fits = serde_json::Map::new();
    let mut rows = Vec::new();
    for (n, noise, eps, min_points) in [(300usize, 0.001, 0.02, 5), (1000, 0.001, 0.01, 10)] {
        let pre = PreprocessOptions {
            outliers: Some(Dbscan { eps, min_points }),
            ..PreprocessOptions::default()
        };
        bar.set_message(format!("fits of {n} points"));
        let mut rng = StdRng::seed_from_u64(args.seed ^ n as u64);
        let (mut ours, mut thesis) = (FitStats::default(), FitStats::default());
        for i in 0..args.clouds {
            let truth = random_object(&mut rng);
            let cloud = synthetic::partial_cloud(
                &truth,
                n,
                noise,
                0.02,
                args.seed.wrapping_add(i as u64),
                viewpoint,
            );
            let Ok(kept) = preprocess(&cloud, Some(TABLE_Z), &pre) else {
                ours.failures += 1;
                thesis.failures += 1;
                bar.inc(1);
                continue;
            };
            for (stats, options) in [(&mut ours, &iolite_options), (&mut thesis, &thesis_options)] {
                match fit_upright(&kept.points, Some(TABLE_Z), options) {
                    Ok(f) => {
                        stats.times_ms.push(f.elapsed.as_secs_f64() * 1e3);
                        stats.residuals.push(f.rms_radial_distance);
                        stats
                            .centre_errors
                            .push((f.superquadric.centre - truth.centre).norm());
                    }
                    Err(_) => stats.failures += 1,
                }
            }
            bar.inc(1);
        }
        let (o, t) = (ours.summary(), thesis.summary());
        rows.push((n, o.clone(), t.clone()));
        fits.insert(n.to_string(), json!({ "iolite": o, "thesis_cost": t }));
    }

    bar.set_message("grasp plans");
    let v2 = "v2".parse()?;
    let arms = [
        Arm::icub(Hand::Right, v2, false)?,
        Arm::icub(Hand::Left, v2, false)?,
    ];
    let settings = GraspSettings::default();
    let sequential = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut rng = StdRng::seed_from_u64(args.seed.wrapping_add(99));
    let (mut parallel_ms, mut sequential_ms) = (Vec::new(), Vec::new());
    let (mut feasible, mut candidates) = (0usize, 0usize);
    for _ in 0..args.objects {
        let sq = random_object(&mut rng);
        let p = plan(&sq, TABLE_Z, &[], &arms, &settings)?;
        parallel_ms.push(p.time_ms);
        feasible += usize::from(p.best().is_some());
        candidates += p.ranked.len() + p.rejected.len();
        let s = sequential.install(|| plan(&sq, TABLE_Z, &[], &arms, &settings))?;
        ensure!(
            s.best().map(|g| (g.hand, g.approach)) == p.best().map(|g| (g.hand, g.approach)),
            "the one-thread plan chose differently from the parallel one"
        );
        sequential_ms.push(s.time_ms);
        bar.inc(1);
    }
    bar.finish_and_clear();
    let (p50, p99) = median_p99(&parallel_ms);
    let (s50, s99) = median_p99(&sequential_ms);

    println!(
        "superquadric fit ({} clouds per size, 1 mm noise, 2% outliers; the fit alone)",
        args.clouds
    );
    println!(
        "| points | cost | median ms | p99 ms | median residual mm | p99 residual mm | median centre error mm | failures |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (n, o, t) in &rows {
        for (name, s) in [("iolite (normal distance)", o), ("thesis (in-out)", t)] {
            println!(
                "| {n} | {name} | {:.2} | {:.2} | {:.2} | {:.2} | {:.2} | {} |",
                s["median_ms"].as_f64().unwrap_or(f64::NAN),
                s["p99_ms"].as_f64().unwrap_or(f64::NAN),
                s["median_residual_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                s["p99_residual_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                s["median_centre_error_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                s["failures"]
            );
        }
    }
    let fit300 = rows[0].1["median_ms"].as_f64().unwrap_or(f64::NAN);
    println!(
        "fit median at 300 points: {fit300:.2} ms (target <= {FIT_GOAL_MS} ms: {}; \
         find-superquadric with IPOPT: 126-212 ms)",
        if fit300 <= FIT_GOAL_MS {
            "met"
        } else {
            "NOT met"
        }
    );
    println!();
    println!(
        "grasp planning, both arms ({} objects, {} with a feasible grasp, {:.1} candidates each)",
        args.objects,
        feasible,
        candidates as f64 / args.objects as f64
    );
    println!("| IK of the candidates | median ms | p99 ms |");
    println!("|---|---|---|");
    println!("| one parallel batch (iolite) | {p50:.2} | {p99:.2} |");
    println!("| one after the other, one thread | {s50:.2} | {s99:.2} |");
    println!(
        "planning median: {p50:.2} ms (target <= {PLAN_GOAL_MS} ms: {})",
        if p50 <= PLAN_GOAL_MS {
            "met"
        } else {
            "NOT met"
        }
    );
    println!(
        "{}",
        json!({
            "fit": fits,
            "plan": {
                "objects": args.objects,
                "feasible": feasible,
                "median_ms": p50, "p99_ms": p99,
                "sequential_median_ms": s50, "sequential_p99_ms": s99,
            },
            "threads": rayon::current_num_threads(),
        })
    );
    Ok(ExitCode::SUCCESS)
}

//! `iolite bench graspa`: GRASPA's two speed targets, each with a baseline in the same run.
//!
//! - **Scoring**: reading and scoring a whole experiment folder (by default iCub's, the
//!   shared data's `graspa/experiment/icub/icub-superquadrics`) `--runs` times, split into
//!   reading (every XML file parsed into iolite-graspa's types) and scoring (S0-S6, S_k and
//!   S_L from what was read); the baseline is reading alone, the floor any scorer pays.
//!   Target: the whole data set under 1 s.
//! - **S3**: for each hand (`icub`, `parallel-jaw`) and contact model (point contact with
//!   friction, soft finger), one grasp from above and one from the side of each YCB object
//!   of the layouts shipped in `scripts/scenes/objects/`, at the object's centre, across its
//!   narrowest side, backed off until the open hand is clear; the time of GRASPA's S3 with
//!   `--perturbations` perturbed poses. The baseline is the same grasp's unperturbed
//!   closure and quality (what one of the samples costs). Target: under 50 ms a grasp.
//!
//! The tables come first, then the last stdout line: one JSON object.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context as _, ensure};
use iolite_graspa::experiment::Experiment;
use iolite_graspa::quality::{
    ContactModel, HandModel, ObjectModel, PerturbationOptions, QualityOptions, backed_off,
    close_hand, grasp_quality, perturbed_quality,
};
use iolite_graspa::score::{ScoreOptions, score};
use iolite_robots::math::{Pose, Rotation, Vector3};
use nalgebra::Matrix3;
use serde_json::{Value, json};

use crate::cli::BenchGraspaArgs;
use crate::command::quantile::median_p90;

/// The YCB objects timed (folders of `scripts/scenes/objects/`).
const OBJECTS: [&str; 8] = [
    "banana",
    "mustard_bottle",
    "potted_meat_can",
    "tennis_ball",
    "chips_can",
    "gelatin_box",
    "strawberry",
    "cracker_box",
];

/// The scoring target (ms) and the S3 target (ms a grasp).
const SCORE_GOAL_MS: f64 = 1000.0;
const S3_GOAL_MS: f64 = 50.0;

/// The iCub data set of the shared data checkout.
fn default_data() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/graspa/experiment/icub/icub-superquadrics")
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// A pose whose rotation has the columns `x`, `y`, `x cross y` at `origin`.
fn frame(origin: Vector3, x: Vector3, y: Vector3) -> Pose {
    let m = Matrix3::from_columns(&[x, y, x.cross(&y)]);
    Pose::from_parts(
        origin.into(),
        Rotation::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(m)),
    )
}

/// The two grasps of `object` for `hand` (hand frame in the object frame): from above and
/// from the side, both across the narrowest horizontal side, at the centre of the object's
/// bounds, before backing off.
fn grasps(hand: &HandModel, object: &ObjectModel) -> [Pose; 2] {
    let (lo, hi) = object.bounds();
    let mid = (lo.coords + hi.coords) / 2.0;
    let (_, across) = object.narrowest_width();
    let along = Vector3::z().cross(&across);
    let down = -Vector3::z();
    // The side surface's distance from the middle, on the -along side.
    let half = object
        .vertices()
        .iter()
        .map(|v| -(v.coords - mid).dot(&along))
        .fold(0.0, f64::max);
    if hand.name == "parallel-jaw" {
        // TCP between the pads, y the closing axis, z the approach.
        let top = Vector3::new(mid.x, mid.y, hi.z - 0.015);
        let side = mid - along * (half - 0.015);
        [
            frame(top, across.cross(&down), across),
            frame(side, across.cross(&along), across),
        ]
    } else {
        // Palm on the surface, z into the object, x along the fingers.
        let top = Vector3::new(mid.x, mid.y, hi.z);
        let side = mid - along * half;
        [
            frame(top, across, down.cross(&across)),
            frame(side, across, along.cross(&across)),
        ]
    }
}

/// Runs the command.
pub fn run(args: &BenchGraspaArgs) -> anyhow::Result<ExitCode> {
    ensure!(args.runs > 0, "--runs must be positive");
    let data = args.data.clone().unwrap_or_else(default_data);
    ensure!(
        data.is_dir(),
        "no GRASPA experiment folder at {} (give --data DIR)",
        data.display()
    );

    // Scoring.
    let mut read_ms = Vec::new();
    let mut total_ms = Vec::new();
    let mut report = None;
    for _ in 0..args.runs {
        let t = Instant::now();
        let exp = Experiment::read(&data, true)?;
        read_ms.push(ms(t));
        report = Some(score(&exp, &ScoreOptions::default())?);
        total_ms.push(ms(t));
    }
    let (read_p50, _) = median_p90(&read_ms);
    let (total_p50, total_p90) = median_p90(&total_ms);
    let objects: usize = report
        .as_ref()
        .map_or(0, |r| r.layouts.iter().map(|l| l.objects.len()).sum());
    println!(
        "scoring {} ({} objects), {} runs",
        data.display(),
        objects,
        args.runs
    );
    println!("| stage | p50 ms | p90 ms |");
    println!("|---|---|---|");
    println!("| read the files (baseline) | {read_p50:.2} | - |");
    println!("| read and score | {total_p50:.2} | {total_p90:.2} |  target {SCORE_GOAL_MS:.0} ms");
    println!();

    // S3.
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/scenes/objects");
    let mut models = Vec::new();
    for name in OBJECTS {
        let path = scenes.join(name).join("nontextured.stl");
        let model = ObjectModel::from_stl(&path, 1.0)
            .with_context(|| format!("cannot load {}", path.display()))?;
        models.push((name, model));
    }
    let perturbation = PerturbationOptions {
        samples: args.perturbations,
        ..PerturbationOptions::default()
    };
    println!(
        "S3: {} objects x 2 grasps, {} perturbations, {} threads",
        models.len(),
        args.perturbations,
        rayon::current_num_threads()
    );
    println!(
        "| hand | contacts | one sample p50 ms (baseline) | S3 p50 ms | S3 p90 ms | mean S3 | force closure |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut rows: Vec<Value> = Vec::new();
    for hand_name in ["icub", "parallel-jaw"] {
        let hand = HandModel::builtin(hand_name)?;
        for (word, model) in [
            ("point", ContactModel::PointWithFriction),
            ("soft", ContactModel::SoftFinger),
        ] {
            let options = QualityOptions {
                model,
                ..QualityOptions::default()
            };
            let mut one = Vec::new();
            let mut full = Vec::new();
            let mut qualities = Vec::new();
            let mut closures = 0;
            for (_, object) in &models {
                for pose in grasps(&hand, object) {
                    let t = Instant::now();
                    let Some(clear) = backed_off(&hand, object, &pose, 0.005, 0.10)? else {
                        continue;
                    };
                    let closure = close_hand(&hand, object, &clear)?;
                    let nominal = grasp_quality(object, &closure.contacts, &options);
                    one.push(ms(t));
                    closures += usize::from(nominal.force_closure);
                    let t = Instant::now();
                    let q = perturbed_quality(&hand, object, &clear, &perturbation, &options)?;
                    full.push(ms(t));
                    qualities.push(q.collision_free);
                }
            }
            ensure!(
                !full.is_empty(),
                "no grasp of {hand_name} was clear of its object"
            );
            let (one_p50, _) = median_p90(&one);
            let (p50, p90) = median_p90(&full);
            let mean = qualities.iter().sum::<f64>() / qualities.len() as f64;
            println!(
                "| {hand_name} | {word} | {one_p50:.1} | {p50:.1} | {p90:.1} | {mean:.3} | {closures}/{} |",
                full.len()
            );
            rows.push(
                json!({"hand": hand_name, "contacts": word, "grasps": full.len(),
                "one_sample_p50_ms": one_p50, "s3_p50_ms": p50, "s3_p90_ms": p90,
                "mean_s3": mean, "nominal_force_closure": closures}),
            );
        }
    }
    println!("target {S3_GOAL_MS:.0} ms a grasp");
    println!(
        "{}",
        json!({"scoring": {"data": data.display().to_string(), "objects": objects,
            "runs": args.runs, "read_p50_ms": read_p50, "total_p50_ms": total_p50,
            "total_p90_ms": total_p90, "goal_ms": SCORE_GOAL_MS},
            "s3": rows, "s3_goal_ms": S3_GOAL_MS, "perturbations": args.perturbations})
    );
    Ok(ExitCode::SUCCESS)
}

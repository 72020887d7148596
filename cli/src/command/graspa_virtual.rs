//! `iolite graspa virtual`: the GRASPA benchmark of a grasp planner with no robot.
//!
//! # README: `iolite graspa virtual`
//!
//! ```text
//! iolite graspa virtual --layout 0|1|2 --out DIR [--clutter] [--grasps 5]
//!     [--labels mask|truth|lbp] [--hand icub|parallel-jaw|FILE.ron] [--perturbations 10]
//!     [--planner-command PROGRAM [-- ARGS...]] [--json]
//! ```
//!
//! 1. The layout is rendered by `iolite sim` (the board at the default pose in front of
//!    iCub): each object alone (isolation) or all at once (`--clutter`), one stereo frame
//!    each, into `DIR/recording-*`.
//! 2. The planner plans T grasps per object: iolite's cardinal-points planner (sfm,
//!    segmentation, find-superquadric, cardinal-points-grasp in this process, the T best
//!    ranked candidates of both arms), or any program speaking iolite-graspa's planner RPC.
//! 3. **S0**: the right arm's IK on GRASPA's pose sets 1-3 placed on the board, per region
//!    (`iolite reachability`'s rule); an object takes its region's.
//!    **S2**: 1 when the object fits the hand: its narrower horizontal side at most the
//!    hand model's `opening` and its height at least 0.03 m. **S3**: at each planned pose
//!    the hand model is backed off along its approach until the open hand is clear of the
//!    object's mesh (5 mm steps, at most 10 cm, as GRASPA's quality tool does), closed,
//!    and its quality averaged over GRASPA's perturbations (collision-free mean), then
//!    over the object's grasps. S1 is 1 by construction (the simulator's cameras are the model's);
//!    S4-S6 need a real or physically simulated execution and are reported as not measured.
//! 4. `DIR/table.md`, `DIR/layout_N.png` (the board, the objects, each planned grasp as an
//!    arrow along its approach, coloured by its S3), and a JSON line with `--json`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context as _, bail};
use iolite_grasp::{GraspSettings, Hand};
use iolite_graspa::GraspaError;
use iolite_graspa::benchmark;
use iolite_graspa::board::{Board, DEFAULT_BOARD, region_of};
use iolite_graspa::picture::{GraspMark, LayoutView, layout_png};
use iolite_graspa::planner::{
    CommandPlanner, GraspPlanner, ObjectGrasps, PlanRequest, PlannedGrasp,
};
use iolite_graspa::quality::{
    ContactModel, HandModel, ObjectModel, PerturbationOptions, QualityOptions, backed_off,
    perturbed_quality,
};
use iolite_graspa::reaching::{Thresholds, ik_reached, score_set};
use iolite_graspa::score::RegionScores;
use iolite_robots::math::Pose;
use iolite_sim::{Geometry, World, render_frames};
use nalgebra::{Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};

use super::plan_grasp::plan_frame;
use super::sim::{graspa_scene, snake_case, write_recording};
use crate::cli::{ContactKind, GraspaVirtualArgs, PlanGraspArgs, PlanGraspLabels};

/// iolite's cardinal-points planner as a GRASPA planner: one frame through the pipeline of
/// `iolite plan-grasp`, each blob named by the ground truth it covers most, the T best
/// ranked candidates of both arms.
struct CardinalPointsPlanner {
    labels: PlanGraspLabels,
    robot_version: String,
    settings: GraspSettings,
}

/// The GRASPA grasp frame of a cardinal-points grasp: the arm's palm pose `pose` with the
/// hand's grasp transform (cardinal-points-grasp's wrist offset and pitch) taken off again,
/// which gives the candidate on the object's surface, z towards the object, and for the
/// left hand a half turn about that z, so that x runs along its fingers as in the hand model
/// (the left palm's fingers point the other way along the candidate's x).
fn grasp_frame(settings: &GraspSettings, hand: Hand, pose: &Pose) -> Pose {
    let undo = settings
        .hand(hand)
        .transform()
        .map_or_else(Pose::identity, |t| t.inverse());
    let turn = match hand {
        Hand::Right => Pose::identity(),
        Hand::Left => Pose::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI),
        ),
    };
    pose * undo * turn
}

impl GraspPlanner for CardinalPointsPlanner {
    fn name(&self) -> String {
        "cardinal-points (iolite)".to_owned()
    }

    fn plan(&mut self, request: &PlanRequest) -> Result<Vec<ObjectGrasps>, GraspaError> {
        let args = PlanGraspArgs {
            recording: request.recording.clone(),
            frame: request.frame,
            labels: self.labels,
            robot_version: self.robot_version.clone(),
            find_config: None,
            grasp_config: None,
            out: None,
            json: false,
        };
        let frame = plan_frame(&args).map_err(|e| GraspaError::Planner(format!("{e:#}")))?;
        let mut out = Vec::new();
        for object in &request.objects {
            let folder = snake_case(object.trim_start_matches("Ycb"));
            let found = frame.results.iter().position(|r| r.name == folder);
            let Some(k) = found else {
                out.push(ObjectGrasps {
                    object: object.clone(),
                    grasps: Vec::new(),
                    why_none: Some("the segmentation found no blob of it".into()),
                });
                continue;
            };
            let (grasps, why_none) = match &frame.plans[k] {
                Some(p) => (
                    p.ranked
                        .iter()
                        .take(request.grasps_per_object)
                        .map(|g| PlannedGrasp {
                            pose: grasp_frame(&self.settings, g.hand, &g.pose),
                            hand: Some(g.hand.to_string()),
                            score: Some(g.cost),
                        })
                        .collect::<Vec<_>>(),
                    (p.ranked.is_empty()).then(|| format!("no feasible grasp: {}", p.why_none())),
                ),
                None => (Vec::new(), frame.results[k].reason.clone()),
            };
            out.push(ObjectGrasps {
                object: object.clone(),
                grasps,
                why_none,
            });
        }
        Ok(out)
    }
}

/// One object's virtual scores.
struct VirtualObject {
    name: String,
    region: Option<usize>,
    s0: Option<f64>,
    s2: f64,
    s3: Option<f64>,
    grasps: ObjectGrasps,
    qualities: Vec<f64>,
    why: Option<String>,
}

fn hand_model(name: &str) -> anyhow::Result<HandModel> {
    let path = Path::new(name);
    Ok(if path.extension().is_some_and(|e| e == "ron") {
        HandModel::from_file(path)?
    } else {
        HandModel::builtin(name)?
    })
}

fn object_model(world: &World, name: &str) -> anyhow::Result<(ObjectModel, Pose)> {
    let placed = world
        .objects()
        .iter()
        .find(|o| o.name == name)
        .with_context(|| format!("{name} is not in the rendered scene"))?;
    let model = match &placed.geometry {
        Geometry::Mesh(m) => ObjectModel::from_mesh(m.vertices().to_vec(), m.triangles().to_vec())?,
        Geometry::Superquadric(sq) => ObjectModel::cuboid(sq.size)?,
    };
    Ok((model, placed.pose))
}

/// Objects lower than this (m) lie too flat on the table for a grasp from the side or
/// above (scissors, the clamp): not graspable.
const MIN_HEIGHT: f64 = 0.03;

fn contact_word(kind: ContactKind) -> &'static str {
    match kind {
        ContactKind::Soft => "soft-finger",
        ContactKind::Point => "point",
    }
}

/// How far back (m) and in which steps a planned pose may be moved before the hand closes.
const BACK_OFF: (f64, f64) = (0.005, 0.10);

/// S3 of one planned grasp (`pose`: hand frame in the object frame): backed off along the
/// approach until the open hand is clear of the object, as GRASPA's quality tool does, then
/// closed at GRASPA's perturbations (the collision-free mean); 0 when no pose within
/// [`BACK_OFF`] is clear.
fn grasp_s3(
    hand: &HandModel,
    object: &ObjectModel,
    pose: &Pose,
    perturbation: &PerturbationOptions,
    options: &QualityOptions,
) -> Result<f64, iolite_graspa::quality::QualityError> {
    match backed_off(hand, object, pose, BACK_OFF.0, BACK_OFF.1)? {
        Some(clear) => {
            let q = perturbed_quality(hand, object, &clear, perturbation, options)?;
            Ok(q.collision_free)
        }
        None => Ok(0.0),
    }
}

/// Runs `iolite graspa virtual`.
pub fn run(args: &GraspaVirtualArgs) -> anyhow::Result<ExitCode> {
    if args.out.exists() {
        bail!(
            "{} exists: iolite graspa virtual writes into a new folder",
            args.out.display()
        );
    }
    if args.grasps == 0 {
        bail!("--grasps must be at least 1");
    }
    let layout = benchmark::layout(args.layout)?;
    let hand = hand_model(&args.hand)?;
    let mut planner: Box<dyn GraspPlanner> = match &args.planner_command {
        Some(p) => Box::new(CommandPlanner::spawn(p, &args.planner_args)?),
        None => Box::new(CardinalPointsPlanner {
            labels: args.labels,
            robot_version: args.robot_version.clone(),
            settings: GraspSettings::default(),
        }),
    };
    let (scene, scene_path) = graspa_scene(args.layout)?;
    let base = scene_path.parent().map(Path::to_owned).unwrap_or_default();
    let objects: Vec<String> = layout
        .objects
        .iter()
        .filter(|o| o.name.starts_with("Ycb"))
        .map(|o| o.name.clone())
        .collect();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;

    // S0: the right arm's IK on the three pose sets.
    let model = super::ik::model(&args.robot_version, None)?;
    let chain = super::ik::arm_chain(&model, "right", None)?;
    let board = Board::new(DEFAULT_BOARD);
    let mut scores = Vec::new();
    for set in ["1", "2", "3"] {
        let set = benchmark::reachability_set(set)?;
        let poses = set.reachability_poses();
        let reached = ik_reached(&chain, &board, &poses)?;
        scores.extend(score_set(&set, &reached, &Thresholds::default()));
    }
    let s0 = RegionScores::of(scores);

    // Render, plan, score: one scene per object in isolation, one for all in clutter.
    let groups: Vec<Vec<String>> = if args.clutter {
        vec![objects.clone()]
    } else {
        objects.iter().map(|o| vec![o.clone()]).collect()
    };
    let bar = indicatif::ProgressBar::new(groups.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{msg:24} {bar:30} {pos}/{len} scenes {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let perturbation = PerturbationOptions {
        samples: args.perturbations,
        ..PerturbationOptions::default()
    };
    let quality_options = QualityOptions {
        model: match args.contact {
            ContactKind::Soft => ContactModel::SoftFinger,
            ContactKind::Point => ContactModel::PointWithFriction,
        },
        ..QualityOptions::default()
    };
    let mut results: Vec<VirtualObject> = Vec::new();
    let mut s3_ms = Vec::new();
    let start = Instant::now();
    for group in &groups {
        bar.set_message(group.join(", ").chars().take(24).collect::<String>());
        let mut s = scene.clone();
        s.frames = 1;
        s.objects.retain(|o| {
            group
                .iter()
                .any(|g| snake_case(g.trim_start_matches("Ycb")) == o.name)
        });
        let world = World::new(s, &base)?;
        let frames = render_frames(&world, &|| {})?;
        let tag = if args.clutter {
            "all".to_owned()
        } else {
            snake_case(group[0].trim_start_matches("Ycb"))
        };
        let recording = args.out.join(format!("recording-{tag}"));
        write_recording(&world, &frames, &recording)?;
        let planned = planner.plan(&PlanRequest {
            layout: args.layout,
            recording: recording.clone(),
            frame: 0,
            grasps_per_object: args.grasps,
            objects: group.clone(),
        })?;
        for name in group {
            let folder = snake_case(name.trim_start_matches("Ycb"));
            let grasps = planned
                .iter()
                .find(|g| g.object == *name)
                .cloned()
                .unwrap_or(ObjectGrasps {
                    object: name.clone(),
                    grasps: Vec::new(),
                    why_none: Some("the planner did not answer for it".into()),
                });
            let placed = layout.objects.iter().find(|o| o.name == *name);
            let region = placed.and_then(|o| region_of(o.position.x, o.position.y));
            let (object, object_pose) = object_model(&world, &folder)?;
            let (lo, hi) = object.bounds();
            let (width, _) = object.narrowest_width();
            let fits = width <= hand.opening && hi.z - lo.z >= MIN_HEIGHT;
            let mut qualities = Vec::new();
            let mut why = grasps.why_none.clone();
            for g in &grasps.grasps {
                let t = Instant::now();
                match grasp_s3(
                    &hand,
                    &object,
                    &(object_pose.inverse() * g.pose),
                    &perturbation,
                    &quality_options,
                ) {
                    Ok(q) => qualities.push(q),
                    Err(e) => {
                        why = Some(format!("grasp quality: {e}"));
                        qualities.push(0.0);
                    }
                }
                s3_ms.push(t.elapsed().as_secs_f64() * 1e3);
            }
            let s3 = (!qualities.is_empty())
                .then(|| qualities.iter().sum::<f64>() / qualities.len() as f64);
            results.push(VirtualObject {
                name: name.clone(),
                region,
                s0: region.and_then(|r| s0.score(r)),
                s2: if fits { 1.0 } else { 0.0 },
                s3,
                grasps,
                qualities,
                why,
            });
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let total_s = start.elapsed().as_secs_f64();

    let cell = |v: Option<f64>| v.map_or_else(|| "N/A".to_owned(), |v| format!("{v:.2}"));
    let mut table = String::new();
    writeln!(
        table,
        "GRASPA virtual run: layout {} ({}), planner {}, hand {}, {} contacts, T = {}, {} \
         perturbations",
        args.layout,
        if args.clutter { "clutter" } else { "isolation" },
        planner.name(),
        hand.name,
        contact_word(args.contact),
        args.grasps,
        args.perturbations
    )?;
    writeln!(table)?;
    writeln!(
        table,
        "| object | region | S0 | S1 | S2 | grasps | S3 | S4 | S5 | S6 | note |"
    )?;
    writeln!(table, "|---|---|---|---|---|---|---|---|---|---|---|")?;
    for r in &results {
        writeln!(
            table,
            "| {} | {} | {} | 1.00 | {} | {} | {} | not measured | not measured | not measured | {} |",
            super::graspa_score::display_name(&r.name),
            r.region.map_or("-".to_owned(), |k| format!("R{k}")),
            cell(r.s0),
            cell(Some(r.s2)),
            r.grasps.grasps.len(),
            cell(r.s3),
            r.why.as_deref().unwrap_or("")
        )?;
    }
    let mean_s3 = {
        let v: Vec<f64> = results.iter().filter_map(|r| r.s3).collect();
        (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
    };
    let s3_per_grasp = (!s3_ms.is_empty()).then(|| s3_ms.iter().sum::<f64>() / s3_ms.len() as f64);
    writeln!(table)?;
    writeln!(
        table,
        "mean S3 {}; S3 {} ms a grasp ({} grasps); whole run {total_s:.1} s",
        cell(mean_s3),
        s3_per_grasp.map_or("-".to_owned(), |v| format!("{v:.1}")),
        s3_ms.len()
    )?;
    let table_path = args.out.join("table.md");
    std::fs::write(&table_path, &table)
        .with_context(|| format!("cannot write {}", table_path.display()))?;

    let marks: Vec<GraspMark> = results
        .iter()
        .flat_map(|r| {
            r.grasps
                .grasps
                .iter()
                .zip(&r.qualities)
                .enumerate()
                .map(|(rank, (g, q))| GraspMark {
                    object: super::graspa_score::display_name(&r.name),
                    position: g.pose.translation.vector,
                    approach: g.pose.rotation * Vector3::z(),
                    rank,
                    quality: Some(*q),
                })
        })
        .collect();
    let title = format!(
        "GRASPA layout {} ({}): {} grasps of {}",
        args.layout,
        if args.clutter { "clutter" } else { "isolation" },
        marks.len(),
        planner.name()
    );
    let png = layout_png(&LayoutView {
        board: &board,
        layout: &layout,
        grasps: &marks,
        title: &title,
    })?;
    let png_path: PathBuf = args.out.join(format!("layout_{}.png", args.layout));
    std::fs::write(&png_path, png)
        .with_context(|| format!("cannot write {}", png_path.display()))?;
    print!("{table}");
    println!(
        "table: {}, picture: {}",
        table_path.display(),
        png_path.display()
    );
    if args.json {
        let objects: Vec<Value> = results
            .iter()
            .map(|r| {
                json!({"name": super::graspa_score::display_name(&r.name), "id": r.name,
                    "region": r.region, "S0": r.s0, "S1": 1.0, "S2": r.s2, "S3": r.s3,
                    "S4": Value::Null, "S5": Value::Null, "S6": Value::Null,
                    "grasps": r.grasps.grasps.len(), "qualities": r.qualities, "note": r.why})
            })
            .collect();
        println!(
            "{}",
            json!({"layout": args.layout, "clutter": args.clutter, "planner": planner.name(),
                "hand": hand.name, "contact": contact_word(args.contact), "T": args.grasps,
                "objects": objects,
                "mean_S3": mean_s3, "s3_ms_per_grasp": s3_per_grasp, "seconds": total_s})
        );
    }
    Ok(ExitCode::SUCCESS)
}

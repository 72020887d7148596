//! `iolite plan-grasp`: one stereo frame of a recording through sfm, segmentation,
//! find-superquadric and cardinal-points-grasp, in this process, with a picture.
//!
//! 1. The frame is matched by sfm's pipeline: the root-frame cloud and the left camera.
//! 2. It is segmented (the recording's ground-truth labels, `mask-segmentation`'s geometric
//!    source or `lbp-extract`); each blob's points are the cloud points that project into it.
//! 3. The table plane is fitted to the whole cloud (RANSAC, as the geometric source does).
//! 4. Each object's cloud is fitted ([`iolite_find_superquadric::find()`], the table height
//!    under the object given), then its grasp planned for both arms
//!    ([`iolite_grasp::plan`]), the other objects' superquadrics as obstacles.
//!
//! With `--out`, `grasps.png` shows the labels, each superquadric (yellow wireframe), the
//! reachable candidates (green), the rejected ones (red) and the chosen hand frame (x red,
//! y green, z blue), over the left image; `cloud.ply` is the frame's cloud and
//! `object-<id>.ply` each object's.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context as _, bail};
use iolite_find_superquadric::{FindSettings, find};
use iolite_grasp::{Arm, GraspPlan, GraspSettings, Hand, plan};
use iolite_overlay::{GraspPicture, tinted_labels};
use iolite_ports::{CameraView, PixelFormat, PointXyzRgb};
use iolite_recording::{Recording, write_ply};
use iolite_segmentation::lbp::{LbpSegmenter, LbpSettings};
use iolite_segmentation::{
    CloudInput, GeometricSegmenter, GeometricSettings, LabelImage, RgbImage, SegmentationInput,
    Segmenter,
};
use iolite_sfm::{Outcome, SfmSettings, StereoPipeline};
use iolite_superquadric::Superquadric;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use super::eval_seg::read_truth;
use super::recorded_stereo::RecordedStereo;
use super::ron_file::read_ron;
use crate::cli::{PlanGraspArgs, PlanGraspLabels};

/// An object of an `iolite sim` recording's `ground_truth/objects.ron`.
#[derive(Debug, Deserialize)]
struct TruthObject {
    name: String,
    label: u8,
}

/// One object's result, as printed and in the JSON.
#[derive(Debug, Serialize)]
pub struct ObjectResult {
    /// The blob id.
    pub id: u8,
    /// The ground-truth object it covers most, or `blobN`.
    pub name: String,
    /// Its cloud points.
    pub points: usize,
    /// Its superquadric.
    pub superquadric: Option<SuperquadricJson>,
    /// Its best grasp.
    pub grasp: Option<GraspJson>,
    /// Why there is no superquadric or no grasp.
    pub reason: Option<String>,
}

#[derive(Debug, Serialize)]
pub struct SuperquadricJson {
    center: [f64; 3],
    yaw_deg: f64,
    size: [f64; 3],
    eps: [f64; 2],
    residual: f64,
    time_ms: f64,
}

#[derive(Debug, Serialize)]
pub struct GraspJson {
    hand: Hand,
    approach: String,
    pose: [f64; 7],
    cost: f64,
    pos_err: f64,
    ori_err: f64,
    ranked: usize,
    rejected: usize,
    plan_ms: f64,
}

/// The names of the labels of a sim recording's ground truth, if it has them.
fn truth_names(dir: &Path) -> anyhow::Result<Vec<TruthObject>> {
    let path = dir.join("ground_truth").join("objects.ron");
    if !path.exists() {
        return Ok(Vec::new());
    }
    read_ron(&path)
}

/// The name of blob `id` of `labels`: the ground-truth object it covers most, if known.
fn blob_name(
    id: u8,
    labels: &LabelImage,
    truth: Option<&LabelImage>,
    names: &[TruthObject],
) -> String {
    let fallback = format!("blob{id}");
    let Some(truth) = truth else {
        return fallback;
    };
    let mut counts = [0usize; 256];
    for (&l, &t) in labels.data().iter().zip(truth.data()) {
        if l == id && t != 0 {
            counts[usize::from(t)] += 1;
        }
    }
    let best = (1..256).max_by_key(|&t| counts[t]).unwrap_or(0);
    if counts[best] == 0 {
        return fallback;
    }
    names
        .iter()
        .find(|o| usize::from(o.label) == best)
        .map_or(fallback, |o| o.name.clone())
}

/// One frame through sfm, segmentation, find-superquadric and cardinal-points-grasp.
pub struct FramePlan {
    /// The left image's pixels (rgb8, `width` x `height`).
    pub pixels: Vec<u8>,
    /// The left image's width.
    pub width: u32,
    /// The left image's height.
    pub height: u32,
    /// The frame's sequence number.
    pub seq: u64,
    /// The root-frame cloud.
    pub cloud: Vec<PointXyzRgb>,
    /// The left camera.
    pub view: CameraView,
    /// sfm's time, milliseconds.
    pub sfm_ms: f64,
    /// The segmentation.
    pub labels: LabelImage,
    /// Per blob: its result, its cloud points, its superquadric and its grasp plan.
    pub results: Vec<ObjectResult>,
    /// The indices in `cloud` of each blob's points.
    pub object_points: Vec<Vec<usize>>,
    /// Each blob's superquadric.
    pub fitted: Vec<Option<Superquadric>>,
    /// Each blob's grasp plan.
    pub plans: Vec<Option<GraspPlan>>,
    /// The table height under (x, y), NaN where the plane is too steep.
    pub table: iolite_segmentation::Plane,
}

/// Runs frame `args.frame` of `args.recording` through the pipeline (see the module doc).
///
/// # Errors
/// An unreadable recording or config, a frame sfm does not match, no table in the cloud.
pub fn plan_frame(args: &PlanGraspArgs) -> anyhow::Result<FramePlan> {
    let find_settings: FindSettings = match &args.find_config {
        Some(p) => read_ron(p)?,
        None => FindSettings::default(),
    };
    let grasp_settings: GraspSettings = match &args.grasp_config {
        Some(p) => read_ron(p)?,
        None => GraspSettings::default(),
    };
    let rec = Recording::open(&args.recording)?;
    let stereo = RecordedStereo::new(&rec)?;
    let (header, payload) = stereo
        .frame(args.frame)?
        .with_context(|| format!("frame {}: no stereo pair", args.frame))?;
    let left = header.left;
    if left.pixel_format() != Some(PixelFormat::Rgb8) {
        bail!("plan-grasp needs rgb images");
    }
    let start = Instant::now();
    let mut sfm = StereoPipeline::new(SfmSettings::default()).map_err(|e| anyhow::anyhow!(e))?;
    match sfm
        .process(&header, &payload)
        .map_err(|e| anyhow::anyhow!(e))?
    {
        Outcome::Matched => {}
        other => bail!("frame {} was not matched by sfm: {other:?}", args.frame),
    }
    let mut cloud: Vec<PointXyzRgb> = Vec::new();
    sfm.fill_cloud(&header, &payload, &mut cloud);
    let view = sfm.left_view();
    let sfm_ms = start.elapsed().as_secs_f64() * 1e3;
    let image = RgbImage::new(left.width, left.height, &payload[..left.byte_len()])?;
    let seq = header.envelope.seq;
    let truth_path = args
        .recording
        .join("ground_truth")
        .join(format!("{:05}_labels.png", header.envelope.seq));
    let truth = truth_path
        .exists()
        .then(|| read_truth(&truth_path))
        .transpose()?;
    let names = truth_names(&args.recording)?;
    let input = SegmentationInput {
        image,
        cloud: Some(CloudInput {
            points: &cloud,
            view,
        }),
    };
    let labels = match args.labels {
        PlanGraspLabels::Truth => truth
            .clone()
            .context("--labels truth needs an iolite sim recording (ground_truth/)")?,
        PlanGraspLabels::Mask => {
            GeometricSegmenter::new(GeometricSettings::default())?.segment(&input)?
        }
        PlanGraspLabels::Lbp => LbpSegmenter::new(LbpSettings::default())?.segment(&input)?,
    };
    let xyz: Vec<[f32; 3]> = cloud.iter().map(|p| [p.x, p.y, p.z]).collect();
    let camera = Vector3::from(view.translation);
    let table = GeometricSegmenter::new(GeometricSettings::default())?
        .fit_table(&xyz, camera)
        .context("no table plane in the cloud")?;
    // NaN (refused by the fit and the planner) for a table too steep to stand on.
    let table_z_at = |x: f64, y: f64| table.z_at(x, y).unwrap_or(f64::NAN);

    // Each blob's points, then its superquadric.
    let blobs = labels.blobs();
    let mut object_points: Vec<Vec<usize>> = vec![Vec::new(); blobs.len()];
    // The index in `blobs` of each label id.
    let mut blob_of = [None; 256];
    for (k, b) in blobs.iter().enumerate() {
        blob_of[b.id as usize & 0xff] = Some(k);
    }
    for (i, p) in cloud.iter().enumerate() {
        if let Some((u, v)) = view.pixel([p.x, p.y, p.z])
            && let Some(l) = labels.get(u, v)
            && let Some(k) = blob_of[usize::from(l)]
        {
            object_points[k].push(i);
        }
    }
    let mut results = Vec::new();
    let mut fitted: Vec<Option<Superquadric>> = Vec::new();
    for (blob, idx) in blobs.iter().zip(&object_points) {
        let id = blob.id as u8;
        let pts: Vec<Point3<f64>> = idx
            .iter()
            .map(|&i| {
                let p = cloud[i];
                Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z))
            })
            .collect();
        let centroid =
            pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / pts.len().max(1) as f64;
        let mut result = ObjectResult {
            id,
            name: blob_name(id, &labels, truth.as_ref(), &names),
            points: pts.len(),
            superquadric: None,
            grasp: None,
            reason: None,
        };
        match find(
            &pts,
            Some(table_z_at(centroid.x, centroid.y)),
            &find_settings,
        ) {
            Ok(found) => {
                let sq = found.fit.superquadric;
                result.superquadric = Some(SuperquadricJson {
                    center: sq.centre.into(),
                    yaw_deg: sq.yaw.to_degrees().rem_euclid(360.0),
                    size: sq.axes,
                    eps: [sq.e1, sq.e2],
                    residual: found.fit.rms_radial_distance,
                    time_ms: found.fit.elapsed.as_secs_f64() * 1e3,
                });
                fitted.push(Some(sq));
            }
            Err(e) => {
                result.reason = Some(format!("no superquadric: {e}"));
                fitted.push(None);
            }
        }
        results.push(result);
    }

    // Grasps, the other objects as obstacles.
    let version = args.robot_version.parse()?;
    let arms = [
        Arm::icub(Hand::Right, version, grasp_settings.torso_roll)?,
        Arm::icub(Hand::Left, version, grasp_settings.torso_roll)?,
    ];
    let mut plans: Vec<Option<GraspPlan>> = Vec::new();
    for (k, sq) in fitted.iter().enumerate() {
        let Some(sq) = sq else {
            plans.push(None);
            continue;
        };
        let others: Vec<Superquadric> = fitted
            .iter()
            .enumerate()
            .filter(|(j, _)| *j != k)
            .filter_map(|(_, s)| *s)
            .collect();
        let p = plan(
            sq,
            table_z_at(sq.centre.x, sq.centre.y),
            &others,
            &arms,
            &grasp_settings,
        )?;
        let r = &mut results[k];
        match p.best() {
            Some(best) => {
                r.grasp = Some(GraspJson {
                    hand: best.hand,
                    approach: best.approach.to_string(),
                    pose: best.wire_pose(),
                    cost: best.cost,
                    pos_err: best.pos_err,
                    ori_err: best.ori_err,
                    ranked: p.ranked.len(),
                    rejected: p.rejected.len(),
                    plan_ms: p.time_ms,
                });
            }
            None => r.reason = Some(format!("no feasible grasp: {}", p.why_none())),
        }
        plans.push(Some(p));
    }

    let pixels = payload[..left.byte_len()].to_vec();
    Ok(FramePlan {
        pixels,
        width: left.width,
        height: left.height,
        seq,
        cloud,
        view,
        sfm_ms,
        labels,
        results,
        object_points,
        fitted,
        plans,
        table,
    })
}

/// Runs the command.
pub fn run(args: &PlanGraspArgs) -> anyhow::Result<ExitCode> {
    if let Some(out) = &args.out
        && out.exists()
        && std::fs::read_dir(out)?.next().is_some()
    {
        bail!("{} is not empty: choose a new folder", out.display());
    }
    let FramePlan {
        pixels,
        width,
        height,
        seq,
        cloud,
        view,
        sfm_ms,
        labels,
        results,
        object_points,
        fitted,
        plans,
        table,
    } = plan_frame(args)?;
    let image = RgbImage::new(width, height, &pixels)?;
    let table_z_at = |x: f64, y: f64| table.z_at(x, y).unwrap_or(f64::NAN);
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out)?;
        write_picture(
            &out.join("grasps.png"),
            image,
            &labels,
            &view,
            &fitted,
            &plans,
        )?;
        let ply = |path: &Path, idx: &mut dyn ExactSizeIterator<Item = &PointXyzRgb>| {
            let file =
                File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
            write_ply(
                BufWriter::new(file),
                idx.map(|p| ([p.x, p.y, p.z], [p.r, p.g, p.b])),
            )
            .with_context(|| format!("cannot write {}", path.display()))
        };
        ply(&out.join("cloud.ply"), &mut cloud.iter())?;
        for (r, idx) in results.iter().zip(&object_points) {
            let pts: Vec<&PointXyzRgb> = idx.iter().map(|&i| &cloud[i]).collect();
            ply(
                &out.join(format!("object-{}.ply", r.id)),
                &mut pts.into_iter(),
            )?;
        }
    }

    if !args.json {
        println!(
            "frame {} (seq {}): {} points, sfm {sfm_ms:.1} ms; table z {:.3} m under the image centre",
            args.frame,
            seq,
            cloud.len(),
            table_z_at(-0.4, 0.0)
        );
        println!(
            "| id | object | points | centre (m) | semi-axes (m) | e1 e2 | fit ms | hand | approach | pose (x y z ax ay az theta) | cost | IK err mm | plan ms |"
        );
        println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|");
        for r in &results {
            let sq = r.superquadric.as_ref().map_or("-|-|-|-".to_owned(), |s| {
                format!(
                    "{:.3} {:.3} {:.3}|{:.3} {:.3} {:.3}|{:.2} {:.2}|{:.2}",
                    s.center[0],
                    s.center[1],
                    s.center[2],
                    s.size[0],
                    s.size[1],
                    s.size[2],
                    s.eps[0],
                    s.eps[1],
                    s.time_ms
                )
            });
            let g = r.grasp.as_ref().map_or_else(
                || format!("-|-|{}|-|-|-", r.reason.as_deref().unwrap_or("-")),
                |g| {
                    let p = g.pose.map(|v| format!("{v:.3}")).join(" ");
                    format!(
                        "{}|{}|{p}|{:.3}|{:.1}|{:.2}",
                        g.hand,
                        g.approach,
                        g.cost,
                        g.pos_err * 1e3,
                        g.plan_ms
                    )
                },
            );
            println!("| {} | {} | {} | {sq} | {g} |", r.id, r.name, r.points);
        }
    }
    println!(
        "{}",
        serde_json::json!({
            "frame": args.frame,
            "points": cloud.len(),
            "sfm_ms": sfm_ms,
            "objects": results,
        })
    );
    Ok(ExitCode::SUCCESS)
}

fn write_picture(
    path: &Path,
    image: RgbImage<'_>,
    labels: &LabelImage,
    view: &CameraView,
    fitted: &[Option<Superquadric>],
    plans: &[Option<GraspPlan>],
) -> anyhow::Result<()> {
    let (w, h) = (image.width(), image.height());
    let base = image::RgbImage::from_raw(w, h, image.data().to_vec()).context("image size")?;
    let gray = image::GrayImage::from_raw(w, h, labels.data().to_vec()).context("label size")?;
    let project = |p: &Vector3<f64>| view.project([p.x as f32, p.y as f32, p.z as f32]);
    let mut picture = GraspPicture::new(&tinted_labels(&base, &gray), &project);
    for sq in fitted.iter().flatten() {
        picture.superquadric(sq);
    }
    for p in plans.iter().flatten() {
        picture.plan(p);
    }
    picture
        .into_image()
        .save(path)
        .with_context(|| format!("cannot write {}", path.display()))
}

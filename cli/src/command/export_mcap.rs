//! `iolite export-mcap DIR --out FILE.mcap`: a recording, or the output folder of
//! `iolite demo`, as one MCAP file with Foxglove's protobuf schemas (the foxglove crate), so
//! Foxglove and Rerun open it.
//!
//! | source | topic | schema |
//! |---|---|---|
//! | an image part (`left`, `right`, ...) | its port (`/icub/camcalib/left/out`) or `/<part>` | `foxglove.RawImage` (`rgb8`, `mono8`), frame id the part's name |
//! | a Bottle part of numbers only (encoders) | its port or `/<part>` | `foxglove.JointStates` (joints `<part>_<i>`, degrees as recorded) |
//! | another Bottle part | its port or `/<part>` | `foxglove.Log` (the Bottle's text) |
//! | `object-<name>.ply` (demo) | `/iolite/objects/<name>/cloud` | `foxglove.PointCloud` (x y z float32, red green blue uint8), frame `root` |
//! | `results.json` (demo): superquadrics | `/iolite/superquadrics` | `foxglove.SceneUpdate`, one triangle mesh per object, frame `root` |
//! | `results.json` (demo): grasp frames | `/tf` | `foxglove.FrameTransforms`, `root` to `grasp/<name>` |
//!
//! Message times are the recorded stamps (seconds to nanoseconds); the demo's objects take
//! the stamp of the frame they were planned on. The file must not exist yet.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, bail};
use foxglove::messages::{
    Color, FrameTransform, FrameTransforms, JointState, JointStates, Log, PackedElementField,
    Point3 as FgPoint3, PointCloud, Pose as FgPose, Quaternion as FgQuaternion, RawImage,
    SceneEntity, SceneUpdate, Timestamp, TriangleListPrimitive, Vector3 as FgVector3,
};
use foxglove::{Context, Encode};
use iolite_recording::{Part, PartKind, PixelFormat, Recording};
use iolite_robots::math::pose_from_wire;
use iolite_superquadric::Superquadric;

use super::demo::{DemoResults, ObjectResult, RESULTS_FILE};
use crate::cli::ExportMcapArgs;

/// Seconds to a protobuf timestamp and MCAP nanoseconds; negative or non-finite stamps are 0.
fn stamp(seconds: f64) -> (Timestamp, u64) {
    let s = if seconds.is_finite() && seconds > 0.0 {
        seconds
    } else {
        0.0
    };
    let nanos = (s * 1e9).round() as u64;
    let ts = Timestamp::new(
        u32::try_from(nanos / 1_000_000_000).unwrap_or(u32::MAX),
        (nanos % 1_000_000_000) as u32,
    );
    (ts, nanos)
}

fn topic_of(part: &Part) -> String {
    part.port()
        .map_or_else(|| format!("/{}", part.name), str::to_owned)
}

/// Counts what was written, per schema.
#[derive(Default)]
struct Written {
    images: usize,
    joint_states: usize,
    logs: usize,
    clouds: usize,
    superquadrics: usize,
    grasps: usize,
}

fn channel<T: Encode>(ctx: &std::sync::Arc<Context>, topic: &str) -> foxglove::Channel<T> {
    ctx.channel_builder(topic).build::<T>()
}

fn export_part(
    ctx: &std::sync::Arc<Context>,
    part: &Part,
    written: &mut Written,
) -> anyhow::Result<()> {
    let topic = topic_of(part);
    match part.kind() {
        PartKind::Image { .. } => {
            let ch = channel::<RawImage>(ctx, &topic);
            for (i, e) in part.entries.iter().enumerate() {
                let frame = part
                    .load_image(i)
                    .with_context(|| format!("part {}: image {i}", part.name))?;
                let (encoding, channels) = match frame.format {
                    PixelFormat::Rgb8 => ("rgb8", 3),
                    PixelFormat::Mono8 => ("mono8", 1),
                };
                let (ts, nanos) = stamp(e.stamp);
                ch.log_with_time(
                    &RawImage {
                        timestamp: Some(ts),
                        frame_id: part.name.clone(),
                        width: frame.width,
                        height: frame.height,
                        encoding: encoding.to_owned(),
                        step: frame.width * channels,
                        data: frame.data.into(),
                    },
                    nanos,
                );
                written.images += 1;
            }
        }
        PartKind::Bottle => {
            let numbers: Vec<Option<Vec<f64>>> = part
                .entries
                .iter()
                .map(|e| {
                    e.bottle().and_then(|b| {
                        b.split_whitespace()
                            .map(|w| w.parse::<f64>().ok())
                            .collect::<Option<Vec<f64>>>()
                    })
                })
                .collect();
            if !numbers.is_empty() && numbers.iter().all(Option::is_some) {
                let ch = channel::<JointStates>(ctx, &topic);
                for (e, values) in part.entries.iter().zip(numbers.into_iter().flatten()) {
                    let (ts, nanos) = stamp(e.stamp);
                    let joints = values
                        .iter()
                        .enumerate()
                        .map(|(j, v)| JointState {
                            name: format!("{}_{j}", part.name),
                            position: Some(*v),
                            ..JointState::default()
                        })
                        .collect();
                    ch.log_with_time(
                        &JointStates {
                            timestamp: Some(ts),
                            joints,
                        },
                        nanos,
                    );
                    written.joint_states += 1;
                }
            } else {
                let ch = channel::<Log>(ctx, &topic);
                for e in &part.entries {
                    let (ts, nanos) = stamp(e.stamp);
                    ch.log_with_time(
                        &Log {
                            timestamp: Some(ts),
                            level: 2,
                            message: e.bottle().unwrap_or_default().to_owned(),
                            name: part.name.clone(),
                            ..Log::default()
                        },
                        nanos,
                    );
                    written.logs += 1;
                }
            }
        }
        PartKind::Cloud => {
            let ch = channel::<PointCloud>(ctx, &topic);
            for (i, e) in part.entries.iter().enumerate() {
                let path = part
                    .file_path(i)
                    .with_context(|| format!("part {}: cloud {i} has no file", part.name))?;
                let (ts, nanos) = stamp(e.stamp);
                ch.log_with_time(&point_cloud(&path, ts)?, nanos);
                written.clouds += 1;
            }
        }
        PartKind::Depth | PartKind::DepthCompressed => {
            log::warn!("part {}: depth images are not exported to MCAP", part.name);
        }
    }
    Ok(())
}

/// The cloud of `path` as a `foxglove.PointCloud` (x y z float32, then r g b uint8).
fn point_cloud(path: &Path, ts: Timestamp) -> anyhow::Result<PointCloud> {
    let cloud = iolite_superquadric::read_cloud_file(path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut data = Vec::with_capacity(cloud.points.len() * 15);
    for (i, p) in cloud.points.iter().enumerate() {
        for v in [p.x, p.y, p.z] {
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
        let colour = cloud.colours.as_ref().and_then(|c| c.get(i).copied());
        data.extend_from_slice(&colour.unwrap_or([200, 200, 200]));
    }
    let field = |name: &str, offset: u32, t: i32| PackedElementField {
        name: name.to_owned(),
        offset,
        r#type: t,
    };
    // Protobuf enum numbers of foxglove.PackedElementField.NumericType.
    const UINT8: i32 = 1;
    const FLOAT32: i32 = 7;
    Ok(PointCloud {
        timestamp: Some(ts),
        frame_id: "root".to_owned(),
        pose: Some(identity_pose()),
        point_stride: 15,
        fields: vec![
            field("x", 0, FLOAT32),
            field("y", 4, FLOAT32),
            field("z", 8, FLOAT32),
            field("red", 12, UINT8),
            field("green", 13, UINT8),
            field("blue", 14, UINT8),
        ],
        data: data.into(),
    })
}

fn identity_pose() -> FgPose {
    FgPose {
        position: Some(FgVector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }),
        orientation: Some(FgQuaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

/// The superquadric's surface as a triangle list (root frame): a 24 x 48 grid of its
/// parametric form.
fn superquadric_mesh(sq: &Superquadric) -> TriangleListPrimitive {
    const ETA: usize = 24;
    const OMEGA: usize = 48;
    let point = |i: usize, j: usize| {
        let eta = -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / ETA as f64;
        let omega = std::f64::consts::TAU * j as f64 / OMEGA as f64;
        let p = sq.parametric_point(eta, omega);
        FgPoint3 {
            x: p.x,
            y: p.y,
            z: p.z,
        }
    };
    let mut points = Vec::with_capacity(ETA * OMEGA * 6);
    for i in 0..ETA {
        for j in 0..OMEGA {
            let (a, b, c, d) = (
                point(i, j),
                point(i + 1, j),
                point(i + 1, j + 1),
                point(i, j + 1),
            );
            points.extend([a, b, c, a, c, d]);
        }
    }
    TriangleListPrimitive {
        pose: Some(identity_pose()),
        points,
        color: Some(Color {
            r: 0.2,
            g: 0.6,
            b: 1.0,
            a: 0.5,
        }),
        ..TriangleListPrimitive::default()
    }
}

/// The superquadrics and grasp frames of a demo's `results.json`.
fn export_results(
    ctx: &std::sync::Arc<Context>,
    results: &[ObjectResult],
    start: f64,
    written: &mut Written,
) {
    let scene = channel::<SceneUpdate>(ctx, "/iolite/superquadrics");
    let tf = channel::<FrameTransforms>(ctx, "/tf");
    for r in results {
        let (ts, nanos) = stamp(r.frame.map_or(start, |(_, s)| s));
        if let Some(sq) = r.superquadric.as_deref().and_then(Superquadric::from_reply) {
            scene.log_with_time(
                &SceneUpdate {
                    entities: vec![SceneEntity {
                        timestamp: Some(ts),
                        frame_id: "root".to_owned(),
                        id: r.name.clone(),
                        frame_locked: true,
                        triangles: vec![superquadric_mesh(&sq)],
                        ..SceneEntity::default()
                    }],
                    ..SceneUpdate::default()
                },
                nanos,
            );
            written.superquadrics += 1;
        }
        let Some(pose) = r
            .pose
            .as_deref()
            .and_then(|p| <&[f64; 7]>::try_from(p).ok())
            .and_then(pose_from_wire)
        else {
            continue;
        };
        let (t, q) = (pose.translation.vector, pose.rotation);
        tf.log_with_time(
            &FrameTransforms {
                transforms: vec![FrameTransform {
                    timestamp: Some(ts),
                    parent_frame_id: "root".to_owned(),
                    child_frame_id: format!("grasp/{}", r.name),
                    translation: Some(FgVector3 {
                        x: t.x,
                        y: t.y,
                        z: t.z,
                    }),
                    rotation: Some(FgQuaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    }),
                }],
            },
            nanos,
        );
        written.grasps += 1;
    }
}

/// Runs `iolite export-mcap`.
pub fn run(args: &ExportMcapArgs) -> anyhow::Result<ExitCode> {
    if args.out.exists() {
        bail!(
            "{} exists: export-mcap never overwrites a file",
            args.out.display()
        );
    }
    // A demo's output folder names its recording in results.json; else DIR is a recording.
    let (rec_dir, results) = match std::fs::read_to_string(args.dir.join(RESULTS_FILE)) {
        Ok(text) => {
            let saved: DemoResults = serde_json::from_str(&text).with_context(|| {
                format!(
                    "{} is not a demo's results",
                    args.dir.join(RESULTS_FILE).display()
                )
            })?;
            (args.dir.join(saved.recording), saved.objects)
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => (args.dir.clone(), Vec::new()),
        Err(e) => return Err(e).context(format!("cannot read {RESULTS_FILE}")),
    };
    let recording = Recording::open(&rec_dir)
        .with_context(|| format!("{} is not a recording", rec_dir.display()))?;
    let start = recording.time_range().map_or(0.0, |(a, _)| a);

    let ctx = Context::new();
    let writer = ctx
        .mcap_writer()
        .create_new_buffered_file(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let mut written = Written::default();
    let outcome = (|| -> anyhow::Result<()> {
        for part in &recording.parts {
            export_part(&ctx, part, &mut written)?;
        }
        let mut plys: Vec<PathBuf> = std::fs::read_dir(&args.dir)?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().is_some_and(|e| e == "ply")
                    && p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("object-"))
            })
            .collect();
        plys.sort();
        for ply in &plys {
            let name = ply
                .file_stem()
                .and_then(|s| s.to_str())
                .map_or("", |s| s.trim_start_matches("object-"));
            let when = results
                .iter()
                .find(|r| r.name == name)
                .and_then(|r| r.frame)
                .map_or(start, |(_, s)| s);
            let (ts, nanos) = stamp(when);
            channel::<PointCloud>(&ctx, &format!("/iolite/objects/{name}/cloud"))
                .log_with_time(&point_cloud(ply, ts)?, nanos);
            written.clouds += 1;
        }
        export_results(&ctx, &results, start, &mut written);
        Ok(())
    })();
    writer
        .close()
        .with_context(|| format!("cannot finish {}", args.out.display()))?;
    if let Err(e) = outcome {
        let _ = std::fs::remove_file(&args.out);
        return Err(e);
    }
    println!(
        "wrote {}: {} images, {} joint states, {} logs, {} clouds, {} superquadrics, {} grasp frames",
        args.out.display(),
        written.images,
        written.joint_states,
        written.logs,
        written.clouds,
        written.superquadrics,
        written.grasps
    );
    Ok(ExitCode::SUCCESS)
}

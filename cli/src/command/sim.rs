//! `iolite sim`: render a scene into a yarpdataplayer recording with ground truth.
//!
//! The output folder (which must not exist) holds four parts, as a real iCub recording made
//! with yarpdatadumper would: `left` and `right` (`/icub/camcalib/left/out`,
//! `/icub/camcalib/right/out`, PPM frames), `head` (`/icub/head/state:o`, 6 encoders in
//! degrees) and `torso` (`/icub/torso/state:o`, yaw roll pitch in degrees), at 30 frames per
//! second, the encoders stamped 2 ms before the images they were read for. Beside the parts,
//! `ground_truth/` holds per frame:
//! - `NNNNN_disparity.pfm`: the disparity of the left image in the rectified geometry of
//!   that frame (`iolite_calib::Rectification` of the two eye poses), float32, `+inf` where
//!   the ray meets nothing;
//! - `NNNNN_labels.png`: the instance labels of the left camera image (8-bit, 0 = background
//!   and table, object i = i + 1);
//!
//! and `objects.ron` (every object's name, label, pose and centre in the root frame and, for
//! superquadrics, the exact parameters), `frames.ron` (per frame the encoders, both camera
//! poses and the rectification's focal length and baseline) and `scene.ron` (the scene).
//! Beside the parts, `objects.txt` names each object with a pixel of it in the first left
//! image (`name u v` lines), for `iolite demo` to teach.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context as _, bail};
use iolite_calib::Rectification;
use iolite_recording::{
    Clock, FloatImage, Frame, ImageFileFormat, PartKind, PixelFormat, RecordingWriter,
};
use iolite_robots::math::pose_to_wire;
use iolite_sim::{
    Eye, Geometry, Object, Scene, Shape, StereoFrame, Texture, View, World, render_eye,
    render_frames,
};

use iolite_graspa::board::{Board, DEFAULT_BOARD};

use crate::cli::SimArgs;

/// The frame rate of the recordings, Hz.
const FPS: f64 = 30.0;
/// The stamp of frame 0 (seconds, an arbitrary fixed epoch so recordings are reproducible).
const T0: f64 = 1_700_000_000.0;
/// How long before an image its encoders are read, s.
const ENCODER_LEAD: f64 = 0.002;

/// Runs `iolite sim`.
pub fn run(args: &SimArgs) -> anyhow::Result<ExitCode> {
    let (mut scene, path) = match (&args.scene, args.graspa_layout) {
        (Some(given), None) => {
            let path = scene_path(given);
            (Scene::from_file(&path)?, path)
        }
        (None, Some(n)) => graspa_scene(n)?,
        _ => bail!("give either --scene FILE or --graspa-layout 0|1|2"),
    };
    if let Some(n) = args.frames {
        scene.frames = n;
    }
    simulate(scene, &path, &args.out)?;
    Ok(ExitCode::SUCCESS)
}

/// Renders the shipped scene `name` (`scripts/scenes/<name>.ron`) into the new recording
/// folder `out`: deterministic, so the same scene always gives the same files.
pub fn simulate_shipped(name: &str, out: &Path) -> anyhow::Result<()> {
    let path = scene_path(Path::new(name));
    simulate(Scene::from_file(&path)?, &path, out)
}

/// Renders `scene` (read from `path`, against which its mesh files are resolved) into the
/// new recording folder `out`, with a progress bar and a summary line.
fn simulate(scene: Scene, path: &Path, out: &Path) -> anyhow::Result<()> {
    let base = path.parent().map(Path::to_owned).unwrap_or_default();
    let world = World::new(scene, &base)?;
    if out.exists() {
        bail!(
            "{} exists: iolite sim never writes into an existing folder",
            out.display()
        );
    }
    let frames_n = world.scene().frames;
    let bar = indicatif::ProgressBar::new(u64::from(frames_n));
    bar.set_style(
        indicatif::ProgressStyle::with_template("rendering {bar:30} {pos}/{len} frames {elapsed}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let start = Instant::now();
    let frames = render_frames(&world, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let render_s = start.elapsed().as_secs_f64();
    write_recording(&world, &frames, out)?;
    eprintln!(
        "rendered {} stereo frames of {} in {:.2} s ({:.3} s a frame on {} threads); wrote {}",
        frames.len(),
        path.display(),
        render_s,
        render_s / frames.len().max(1) as f64,
        rayon::current_num_threads(),
        out.display()
    );
    Ok(())
}

/// The shipped scenes folder of the source tree.
fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/scenes")
}

/// The scene of GRASPA layout `n` (built into iolite-graspa): the board (60 x 42
/// cm, the region GRASPA scores) is placed at `iolite reachability`'s default board pose, so
/// board x runs to the robot's right and board y away from it, 0.15 m below the root; each
/// object is the YCB mesh of its name (`YcbMustardBottle` -> `objects/mustard_bottle/`) at its
/// layout position and yaw, resting on the board (the simulator centres a mesh on its
/// bounding box). The foam brick, whose mesh GRASPA does not ship, is a 5 x 7.5 x 5 cm
/// rounded box. The eyes fixate the board centre. Returns the scene and a path inside the
/// scenes folder (mesh paths are relative to it).
pub(super) fn graspa_scene(n: u32) -> anyhow::Result<(Scene, PathBuf)> {
    let dir = scenes_dir();
    let layout = iolite_graspa::benchmark::layout(n)?;
    let board = Board::new(DEFAULT_BOARD);
    let centre = board.point_to_root(&nalgebra::Vector3::new(-256.5, 180.5, 0.0));
    let textures = [
        Texture::Printed {
            color: [0.92, 0.9, 0.85],
            ink: [0.75, 0.1, 0.1],
            cell: 0.008,
        },
        Texture::Fabric {
            color: [0.2, 0.35, 0.8],
            thread: 0.005,
        },
        Texture::Printed {
            color: [0.95, 0.8, 0.1],
            ink: [0.2, 0.2, 0.6],
            cell: 0.01,
        },
        Texture::Fabric {
            color: [0.8, 0.9, 0.2],
            thread: 0.005,
        },
        Texture::Printed {
            color: [0.3, 0.7, 0.3],
            ink: [0.95, 0.95, 0.95],
            cell: 0.006,
        },
        Texture::Wood {
            color: [0.5, 0.3, 0.15],
            ring: 0.006,
        },
    ];
    let mut objects = Vec::new();
    for (i, o) in layout
        .objects
        .iter()
        .filter(|o| o.name.starts_with("Ycb"))
        .enumerate()
    {
        let folder = snake_case(o.name.trim_start_matches("Ycb"));
        let shape = if folder == "foam_brick" {
            Shape::Superquadric {
                size: [0.025, 0.0375, 0.025],
                exponents: [0.2, 0.2],
            }
        } else {
            Shape::Mesh {
                file: PathBuf::from(format!("objects/{folder}/nontextured.stl")),
                scale: 1.0,
            }
        };
        let p = board.point_to_root(&o.position);
        let yaw = o.rotation[(1, 0)].atan2(o.rotation[(0, 0)]).to_degrees() + board.yaw_deg;
        objects.push(Object {
            name: folder,
            shape,
            position: [p.x, p.y],
            yaw_deg: yaw,
            texture: textures[i % textures.len()].clone(),
        });
    }
    if objects.is_empty() {
        bail!("GRASPA layout {n} holds no Ycb object");
    }
    let mut scene = Scene::default();
    scene.table.z = board.origin.z;
    scene.table.center = [centre.x, centre.y];
    scene.table.size = [0.42, 0.6];
    scene.objects = objects;
    scene.robot.fixate = Some([centre.x, centre.y, board.origin.z]);
    scene.seed = u64::from(n) + 10;
    Ok((scene, dir.join(format!("graspa_layout_{n}.ron"))))
}

/// `MustardBottle` -> `mustard_bottle`.
pub(super) fn snake_case(camel: &str) -> String {
    let mut out = String::new();
    for (i, c) in camel.chars().enumerate() {
        if c.is_ascii_uppercase() && i > 0 {
            out.push('_');
        }
        out.push(c.to_ascii_lowercase());
    }
    out
}

fn frame_of(img: &iolite_sim::EyeImage) -> anyhow::Result<Frame> {
    Ok(Frame::new(
        img.width,
        img.height,
        PixelFormat::Rgb8,
        img.rgb.clone(),
    )?)
}

fn numbers(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| iolite_ports::Value::Float(*v))
        .collect::<iolite_ports::Bottle>()
        .to_string()
}

/// Writes the recording parts and the ground truth.
pub(super) fn write_recording(
    world: &World,
    frames: &[StereoFrame],
    out: &Path,
) -> anyhow::Result<()> {
    // Connected one frame before the first image: the same scene always gives the same files.
    let rec = RecordingWriter::create_with_clock(out, Clock::Synthetic(T0 - 1.0 / FPS))?;
    let ppm = PartKind::Image {
        format: ImageFileFormat::Ppm,
    };
    // Raw cameras' images come from /icub/cam/*, undistorted ones from camCalib.
    let (left_port, right_port) = if world.scene().distorted {
        ("/icub/cam/left", "/icub/cam/right")
    } else {
        ("/icub/camcalib/left/out", "/icub/camcalib/right/out")
    };
    let mut left = rec.create_part("left", left_port, ppm)?;
    let mut right = rec.create_part("right", right_port, ppm)?;
    let mut head = rec.create_part("head", "/icub/head/state:o", PartKind::Bottle)?;
    let mut torso = rec.create_part("torso", "/icub/torso/state:o", PartKind::Bottle)?;
    let gt = out.join("ground_truth");
    std::fs::create_dir(&gt).with_context(|| format!("cannot create {}", gt.display()))?;
    let mut frames_ron = String::from(
        "// Per frame: encoders (deg), camera poses (x y z ax ay az theta, root frame),\n// rectified focal length (px) and baseline (m) of the ground-truth disparity.\n[\n",
    );
    for f in frames {
        let t = T0 + f64::from(f.frame) / FPS;
        let seq = i64::from(f.frame);
        head.write_bottle(seq, t - ENCODER_LEAD, &numbers(&f.head_deg))?;
        torso.write_bottle(seq, t - ENCODER_LEAD, &numbers(&f.torso_deg))?;
        left.write_image(seq, t, &frame_of(&f.left)?)?;
        right.write_image(seq, t, &frame_of(&f.right)?)?;
        let cameras = world.views(&f.torso_deg, &f.head_deg)?;
        let rect = Rectification::new(
            &f.left_pose,
            &f.right_pose,
            &cameras.0.intrinsics,
            &cameras.1.intrinsics,
        )?;
        let view = View {
            intrinsics: rect.intrinsics,
            pose: rect.left,
        };
        let rectified = render_eye(world, &view, Eye::Left, f.frame);
        let disparity = FloatImage {
            width: rectified.width,
            height: rectified.height,
            data: rectified
                .depth
                .iter()
                .map(|z| {
                    if z.is_finite() {
                        rect.disparity_at_depth(f64::from(*z)) as f32
                    } else {
                        f32::INFINITY
                    }
                })
                .collect(),
        };
        let name = |what: &str| gt.join(format!("{:05}_{what}", f.frame));
        disparity.save_pfm(&name("disparity.pfm"))?;
        let labels: Vec<u8> = f.left.labels.iter().map(|l| (*l).min(255) as u8).collect();
        image::GrayImage::from_raw(f.left.width, f.left.height, labels)
            .context("label image size")?
            .save(name("labels.png"))?;
        let _ = writeln!(
            frames_ron,
            "    (frame: {}, stamp: {t:.6}, torso_deg: {:?}, head_deg: {:?}, left: {:?}, right: {:?}, rect_focal: {}, rect_baseline: {}),",
            f.frame,
            f.torso_deg,
            f.head_deg,
            pose_to_wire(&f.left_pose),
            pose_to_wire(&f.right_pose),
            rect.intrinsics.fx,
            rect.baseline
        );
    }
    frames_ron.push_str("]\n");
    for part in [left, right, head, torso] {
        part.finish()?;
    }
    std::fs::write(gt.join("frames.ron"), frames_ron)?;
    std::fs::write(gt.join("objects.ron"), objects_ron(world))?;
    if let Some(first) = frames.first() {
        std::fs::write(out.join(NAMES_FILE), names_text(world, &first.left))?;
    }
    std::fs::write(gt.join("scene.ron"), world.scene().to_ron())?;
    Ok(())
}

/// The file beside a recording that names its objects for `iolite demo`: `name u v` per
/// line, a pixel of the object in the first left image.
pub const NAMES_FILE: &str = "objects.txt";

/// The teaching file of a rendered recording: for each visible object, the pixel of its
/// label nearest the label's centroid in the first left image.
fn names_text(world: &World, first: &iolite_sim::EyeImage) -> String {
    let mut s = String::from(
        "# The objects of this recording, for `iolite demo` (IOL's `this <name> u v`): one per\n# line, its name and a pixel (u v) of it in the first left image.\n",
    );
    let w = first.width as usize;
    for (i, o) in world.objects().iter().enumerate() {
        let label = i as u16 + 1;
        let pixels: Vec<(f64, f64)> = first
            .labels
            .iter()
            .enumerate()
            .filter(|(_, l)| **l == label)
            .map(|(k, _)| ((k % w) as f64, (k / w) as f64))
            .collect();
        if pixels.is_empty() {
            continue;
        }
        let n = pixels.len() as f64;
        let (cu, cv) = pixels
            .iter()
            .fold((0.0, 0.0), |(a, b), (u, v)| (a + u / n, b + v / n));
        let (u, v) = pixels
            .iter()
            .min_by(|a, b| {
                let d = |p: &&(f64, f64)| (p.0 - cu).powi(2) + (p.1 - cv).powi(2);
                d(a).total_cmp(&d(b))
            })
            .copied()
            .unwrap_or((cu, cv));
        let _ = writeln!(s, "{} {u} {v}", o.name);
    }
    s
}

/// The objects' ground truth as RON text.
fn objects_ron(world: &World) -> String {
    let mut s = String::from(
        "// Objects: label in the label images, pose in the root frame (x y z ax ay az theta),\n// centre (of the superquadric, or of the mesh's bounding box) in the root frame,\n// superquadric parameters (semi-axes m, exponents e1 e2) where the shape is one.\n[\n",
    );
    for (i, o) in world.objects().iter().enumerate() {
        let t = o.pose.translation.vector;
        let centre = match &o.geometry {
            Geometry::Superquadric(_) => [t.x, t.y, t.z],
            Geometry::Mesh(_) => {
                let (lo, hi) = o.bounds();
                [t.x, t.y, t.z + 0.5 * (hi.z - lo.z)]
            }
        };
        let shape = match &o.geometry {
            Geometry::Superquadric(sq) => format!(
                "Superquadric(size: {:?}, exponents: {:?})",
                sq.size, sq.exponents
            ),
            Geometry::Mesh(m) => format!("Mesh(triangles: {})", m.triangles().len()),
        };
        let _ = writeln!(
            s,
            "    (name: {:?}, label: {}, pose: {:?}, centre: {centre:?}, shape: {shape}),",
            o.name,
            i + 1,
            pose_to_wire(&o.pose)
        );
    }
    s.push_str("]\n");
    s
}

/// The scene file: the path as given, or else a shipped scene of that name
/// (`scripts/scenes/<name>.ron` of the source tree, e.g. `isolated`, `clutter`).
pub(crate) fn scene_path(given: &Path) -> PathBuf {
    if given.exists() {
        return given.to_owned();
    }
    let shipped = scenes_dir().join(given).with_extension("ron");
    if shipped.is_file() {
        shipped
    } else {
        given.to_owned()
    }
}

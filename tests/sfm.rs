//! `sfm` on a simulated recording: its disparity and 3D points against the
//! renderer's ground truth, its RPC words, and a pair taken too far apart dropped and counted.

use std::path::Path;
use std::time::{Duration, Instant};

use iceoryx2::prelude::{Node, ipc};
use iolite_calib::{Rectification, Resolution, Side, StereoIntrinsics};
use iolite_ports::{Domain, Image, PortName, Subscriber, SubscriberBuilder};
use iolite_recording::{FloatImage, Recording};
use iolite_robots::math::Point3;
use iolite_robots::{Head, Version};

use crate::util::{Proc, domain, encoders, rpc, simulate, wait_for_port};

/// The rectification of frame `i`, rebuilt from its recorded encoders.
fn rectification(rec: &Recording, i: usize) -> Rectification {
    let (torso, head) = encoders(rec, i);
    let (l, r) = Head::icub(Version::default())
        .unwrap()
        .eye_poses(&torso, &head)
        .unwrap();
    let cams = StereoIntrinsics::icub(Resolution::Qvga);
    Rectification::new(&l, &r, &cams.left, &cams.right).unwrap()
}

/// Numbers of an RPC reply.
fn numbers(reply: &str) -> Vec<f64> {
    reply
        .split_whitespace()
        .map(|w| w.parse().unwrap_or_else(|_| panic!("{w:?} in {reply:?}")))
        .collect()
}

/// Starts a player (paused) and sfm on `dir`, waits for both.
fn start(d: &str, dir: &Path, player_args: &[&str], sfm_args: &[&str]) -> (Proc, Proc) {
    let mut args = vec!["--name", "/sfmt", "--stereo", "/sfp/stereo:o"];
    args.extend_from_slice(sfm_args);
    let sfm = Proc::start("sfm", d, &args);
    let mut args = vec![
        "--name",
        "/sfp",
        "--dir",
        dir.to_str().unwrap(),
        "--autoplay",
        "false",
    ];
    args.extend_from_slice(player_args);
    let player = Proc::start("data-player", d, &args);
    wait_for_port(d, "/sfmt/rpc", Duration::from_secs(20));
    wait_for_port(d, "/sfp/rpc:i", Duration::from_secs(20));
    (sfm, player)
}

/// A reader of the test sfm's disparity port.
fn disparity_reader(node: &Node<ipc::Service>) -> Subscriber<Image> {
    SubscriberBuilder::<Image>::new(node, PortName::new("/sfmt/disp:o").unwrap())
        .depth(4)
        .create()
        .unwrap()
}

/// Steps the player once and returns the next disparity image sfm publishes.
fn step_and_read(d: &str, reader: &Subscriber<Image>) -> (u64, FloatImage) {
    assert_eq!(rpc(d, "/sfp/rpc:i", &["step"]), "[ok]");
    let start = Instant::now();
    loop {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no disparity from sfm"
        );
        if let Some(m) = reader.receive(Some(Duration::from_secs(1))).unwrap() {
            let info = m.header().info();
            let data = m
                .payload()
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            let img = FloatImage {
                width: info.width,
                height: info.height,
                data,
            };
            return (m.envelope().seq, img);
        }
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// How a disparity compares with the ground truth.
struct Score {
    /// Median depth error over the pixels both have, m.
    median_error: f64,
    /// Share of those within 1 cm.
    within_1cm: f64,
    /// Share of the pixels on objects (by the label of the original left pixel each rectified
    /// pixel samples) with a disparity.
    valid_share: f64,
    /// Share of the pixels that see the room (at infinity, disparity 0) given a disparity
    /// above 3 px, i.e. put closer than about 5 m.
    phantom_share: f64,
}

/// Scores a disparity against the ground truth.
fn score(
    rect: &Rectification,
    disp: &FloatImage,
    gt: &FloatImage,
    labels: &image::GrayImage,
) -> Score {
    assert_eq!((disp.width, disp.height), (gt.width, gt.height));
    let (mut errors, mut on_objects, mut valid_on_objects) = (Vec::new(), 0usize, 0usize);
    let (mut phantom, mut empty) = (0usize, 0usize);
    for v in 0..disp.height as usize {
        for u in 0..disp.width as usize {
            let (ours, truth) = (disp.data[v * 320 + u], gt.data[v * 320 + u]);
            if !truth.is_finite() {
                phantom += usize::from(ours.is_finite() && ours > 3.0);
                empty += 1;
                continue;
            }
            if ours.is_finite() {
                let z = |d: f32| rect.depth_of_disparity(f64::from(d));
                errors.push((z(ours) - z(truth)).abs());
            }
            let Some((su, sv)) = rect.source_pixel(Side::Left, u as f64, v as f64) else {
                continue;
            };
            let (su, sv) = (su.round(), sv.round());
            if (0.0..320.0).contains(&su)
                && (0.0..240.0).contains(&sv)
                && labels.get_pixel(su as u32, sv as u32)[0] > 0
            {
                on_objects += 1;
                valid_on_objects += usize::from(ours.is_finite());
            }
        }
    }
    let within_1cm = errors.iter().filter(|e| **e < 0.01).count() as f64 / errors.len() as f64;
    Score {
        median_error: median(errors),
        within_1cm,
        valid_share: valid_on_objects as f64 / on_objects as f64,
        phantom_share: phantom as f64 / empty.max(1) as f64,
    }
}

/// The ground truth of frame `frame` of the recording at `out`: disparity and labels.
fn ground_truth(out: &Path, frame: usize) -> (FloatImage, image::GrayImage) {
    let gt =
        FloatImage::read_pfm(&out.join(format!("ground_truth/{frame:05}_disparity.pfm"))).unwrap();
    let labels = image::open(out.join(format!("ground_truth/{frame:05}_labels.png")))
        .unwrap()
        .into_luma8();
    (gt, labels)
}

#[test]
fn sfm_depth_and_points_match_the_ground_truth() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rec");
    simulate(&out, 2);
    let rec = Recording::open(&out).unwrap();
    let d = domain("sfm");
    let (_sfm, _player) = start(&d, &out, &[], &[]);
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("sfm-test").unwrap();
    let reader = disparity_reader(&node);
    let (seq, disp) = step_and_read(&d, &reader);
    let frame = seq as usize;
    let (gt, labels) = ground_truth(&out, frame);
    let rect = rectification(&rec, frame);
    let Score {
        median_error,
        within_1cm,
        valid_share,
        phantom_share,
    } = score(&rect, &disp, &gt, &labels);
    eprintln!(
        "sfm on isolated frame {frame}: median depth error {:.2} mm, {:.1}% of the valid pixels within 1 cm; {:.1}% of the object pixels valid; {:.1}% of the room pixels put closer than 5 m",
        median_error * 1e3,
        100.0 * within_1cm,
        100.0 * valid_share,
        100.0 * phantom_share
    );
    assert!(median_error < 0.002, "median depth error {median_error} m");
    assert!(within_1cm > 0.95, "{within_1cm} of the pixels within 1 cm");
    assert!(
        valid_share > 0.80,
        "{valid_share} of the object pixels valid"
    );
    assert!(
        phantom_share < 0.03,
        "{phantom_share} of the room pixels brought near"
    );

    // RPC: the root point of an object's centre pixel lies on the ground-truth surface.
    let (mut su, mut sv, mut n) = (0u64, 0u64, 0u64);
    for (x, y, l) in labels.enumerate_pixels() {
        if l[0] == 1 {
            (su, sv, n) = (su + u64::from(x), sv + u64::from(y), n + 1);
        }
    }
    assert!(n > 100, "the first object is in view");
    let (cu, cv) = (su / n, sv / n);
    let (cus, cvs) = (cu.to_string(), cv.to_string());
    let p = numbers(&rpc(&d, "/sfmt/rpc", &["Root", &cus, &cvs]));
    let p = Point3::new(p[0], p[1], p[2]);
    // The ground truth at the same pixel: its rectified pixel and true disparity.
    let ray = {
        let k = &StereoIntrinsics::icub(Resolution::Qvga).left;
        let cam = rect.camera_pose(Side::Left);
        let dir = cam.rotation
            * nalgebra::Vector3::new((cu as f64 - k.cx) / k.fx, (cv as f64 - k.cy) / k.fy, 1.0);
        cam.translation.vector + dir
    };
    let (ur, vr) = rect.project(Side::Left, &Point3::from(ray)).unwrap();
    let g = f64::from(gt.data[vr.round() as usize * 320 + ur.round() as usize]);
    let depth = rect.depth_of_disparity(g);
    let local = rect.left.inverse_transform_point(&p);
    assert!(
        (local.z - depth).abs() < 0.005,
        "Root {cu} {cv}: depth {} m, ground truth {depth} m",
        local.z
    );
    // cart2stereo projects it back onto the queried pixel.
    let (px, py, pz) = (p.x.to_string(), p.y.to_string(), p.z.to_string());
    let uv = numbers(&rpc(&d, "/sfmt/rpc", &["cart2stereo", &px, &py, &pz]));
    assert!(
        (uv[0] - cu as f64).abs() < 1.0 && (uv[1] - cv as f64).abs() < 1.0,
        "cart2stereo -> {uv:?}, queried {cu} {cv}"
    );
    // Flood3D grows over the object; an invalid seed is refused at once.
    let flood = numbers(&rpc(&d, "/sfmt/rpc", &["Flood3D", &cus, &cvs, "0.004"]));
    assert_eq!(flood.len() % 5, 0);
    let region: Vec<(u32, u32)> = flood
        .chunks_exact(5)
        .map(|c| (c[0] as u32, c[1] as u32))
        .collect();
    let on_label = region
        .iter()
        .filter(|(x, y)| labels.get_pixel(*x, *y)[0] == 1)
        .count();
    assert!(region.len() > 50, "{} pixels flooded", region.len());
    assert!(
        on_label as f64 > 0.9 * region.len() as f64,
        "{on_label} of {} flooded pixels on the object",
        region.len()
    );
    let start = Instant::now();
    let refused = rpc(&d, "/sfmt/rpc", &["Flood3D", "-5", "3"]);
    assert!(refused.starts_with("NACK"), "{refused}");
    assert!(start.elapsed() < Duration::from_secs(5));
    // Outside the image: SFM's invalid point.
    assert_eq!(
        numbers(&rpc(&d, "/sfmt/rpc", &["Root", "1000", "5"])),
        vec![0.0; 3]
    );
    // Malformed requests get NACK and the module keeps serving.
    assert!(rpc(&d, "/sfmt/rpc", &["Rect", "0", "0", "4", "4", "0"]).starts_with("NACK"));
    assert!(rpc(&d, "/sfmt/rpc", &["Point", "x", "y"]).starts_with("NACK"));
    assert_eq!(
        numbers(&rpc(&d, "/sfmt/rpc", &["Rect", "150", "110", "3", "2"])).len(),
        18
    );
    assert_eq!(rpc(&d, "/sfmt/rpc", &["setNumDisp", "64"]), "ACK");
    assert!(rpc(&d, "/sfmt/rpc", &["stats"]).contains("(frames 1)"));
}

#[test]
fn a_pair_taken_too_far_apart_is_dropped_and_counted() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rec");
    simulate(&out, 2);
    // Move the right image of frame 1 20 ms later (the player still pairs it: 50 ms allowed).
    let data = out.join("right/data.log");
    let text = std::fs::read_to_string(&data).unwrap();
    let moved: Vec<String> = text
        .lines()
        .map(|line| {
            let mut w: Vec<String> = line.split_whitespace().map(String::from).collect();
            if w[0] == "1" {
                let t: f64 = w[1].parse().unwrap();
                w[1] = format!("{:.6}", t + 0.02);
            }
            w.join(" ")
        })
        .collect();
    std::fs::write(&data, moved.join("\n") + "\n").unwrap();
    let d = domain("sfmdrop");
    let (_sfm, _player) = start(&d, &out, &["--max_pair_dt", "0.05"], &[]);
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("sfm-drop-test").unwrap();
    let reader = disparity_reader(&node);
    let (seq, _) = step_and_read(&d, &reader);
    assert_eq!(seq, 0);
    assert_eq!(rpc(&d, "/sfp/rpc:i", &["step"]), "[ok]");
    let start = Instant::now();
    loop {
        let stats = rpc(&d, "/sfmt/rpc", &["stats"]);
        if stats.contains("(dropped_pairs 1)") {
            assert!(stats.contains("(frames 1)"), "{stats}");
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(10), "{stats}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// The Middlebury pairs beside the checkout (the test fails, loudly, without them).
fn middlebury() -> std::path::PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/stereo/middlebury");
    assert!(
        dir.join("teddy/im2.png").is_file(),
        "{} is missing: the tests need ../shared/data beside the checkout",
        dir.display()
    );
    dir
}

#[test]
fn disparity_and_eval_stereo_commands() {
    let data = middlebury();
    let tmp = tempfile::tempdir().unwrap();
    let pfm = tmp.path().join("teddy.pfm");
    let run = |args: &[&str]| {
        std::process::Command::new(crate::util::bin("iolite"))
            .args(args)
            .output()
            .unwrap()
    };
    let teddy = |f: &str| data.join("teddy").join(f).to_str().unwrap().to_owned();
    let (l, r) = (teddy("im2.png"), teddy("im6.png"));
    let args = [
        "disparity",
        "--left",
        &l,
        "--right",
        &r,
        "--max-disp",
        "64",
        "--out",
        pfm.to_str().unwrap(),
    ];
    let st = run(&args);
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let disp = FloatImage::read_pfm(&pfm).unwrap();
    assert_eq!((disp.width, disp.height), (450, 375));
    // Against the ground truth (x4, 0 unknown): most known pixels within 2 px, the rest
    // invalid (+inf) or wrong.
    let gt = image::open(teddy("disp2.png")).unwrap().into_luma8();
    let (mut known, mut good) = (0, 0);
    for (g, d) in gt.as_raw().iter().zip(&disp.data) {
        if *g > 0 {
            known += 1;
            good += usize::from((d - f32::from(*g) / 4.0).abs() <= 2.0);
        }
    }
    assert!(good as f64 > 0.75 * known as f64, "{good} of {known}");
    // An existing output is never overwritten.
    assert!(!run(&args).status.success());
    // eval-stereo prints a row per pair and variant, on every Middlebury layout (2003, 2005,
    // 2006 and 2014 pairs: their file names, ground-truth scales and disparity ranges).
    let st = run(&[
        "eval-stereo",
        "--dataset",
        data.to_str().unwrap(),
        "--repeat",
        "1",
    ]);
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let text = String::from_utf8_lossy(&st.stdout);
    for pair in [
        "art",
        "cloth3",
        "cones",
        "dolls",
        "motorcycle",
        "reindeer",
        "teddy",
        "wood2",
    ] {
        for variant in ["sfm ", "sfm+fill"] {
            let row = text
                .lines()
                .find(|l| l.starts_with(pair) && l.contains(variant))
                .unwrap_or_else(|| panic!("no {pair} {variant} row in\n{text}"));
            let bad2: f64 = row.split_whitespace().nth(4).unwrap().parse().unwrap();
            assert!(bad2 < 40.0, "{row}");
        }
    }
    let missing = run(&["eval-stereo", "--dataset", "/nonexistent"]);
    assert!(!missing.status.success());
}

/// Starts a player and sfm on `out` (as [`start`]) with a robot's calibration files.
fn start_with_files(d: &str, out: &Path, eyes_ini: &Path, sfm_ini: &Path) -> (Proc, Proc) {
    let files = [
        "--cameras_file",
        eyes_ini.to_str().unwrap(),
        "--sfm_file",
        sfm_ini.to_str().unwrap(),
    ];
    start(d, out, &[], &files)
}

/// icub-main's default 320x240 intrinsics written as a robot's `icubEyes.ini`.
fn write_default_icub_eyes(path: &Path) {
    let cams = StereoIntrinsics::icub(Resolution::Qvga);
    let group = |name: &str, k: &iolite_calib::Intrinsics| {
        format!(
            "[{name}]\nprojection pinhole\ndrawCenterCross 0\nw {}\nh {}\nfx {}\nfy {}\ncx {}\ncy {}\nk1 {}\nk2 {}\np1 {}\np2 {}\n\n",
            k.w, k.h, k.fx, k.fy, k.cx, k.cy, k.k1, k.k2, k.p1, k.p2
        )
    };
    std::fs::write(
        path,
        group("CAMERA_CALIBRATION_LEFT", &cams.left)
            + &group("CAMERA_CALIBRATION_RIGHT", &cams.right),
    )
    .unwrap();
}

/// The right←left extrinsics of frame `i`'s eye poses and its eye angles.
fn true_extrinsics(rec: &Recording, i: usize) -> (nalgebra::Matrix4<f64>, [f64; 3]) {
    let (torso, head) = encoders(rec, i);
    let (l, r) = Head::icub(Version::default())
        .unwrap()
        .eye_poses(&torso, &head)
        .unwrap();
    let eyes = [head[3], head[4], head[5]];
    (
        iolite_calib::StereoExtrinsics::from_poses(&l, &r, eyes).hn,
        eyes,
    )
}

/// An `SFM.ini` holding `hn` measured at `eyes`.
fn sfm_ini_text(hn: &nalgebra::Matrix4<f64>, eyes: [f64; 3]) -> String {
    let values: Vec<String> = (0..4)
        .flat_map(|i| (0..4).map(move |j| (i, j)))
        .map(|(i, j)| format!("{:.12}", hn[(i, j)]))
        .collect();
    format!(
        "[STEREO_DISPARITY]\nHN ({})\neyes ({} {} {})\n",
        values.join(" "),
        eyes[0],
        eyes[1],
        eyes[2]
    )
}

#[test]
fn a_robots_icub_eyes_and_sfm_ini_work_as_they_are() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rec");
    simulate(&out, 1);
    let rec = Recording::open(&out).unwrap();
    // The robot's own files: icub-main's default intrinsics in icubEyes.ini syntax, and the
    // extrinsics SFM's `save` would write for the eye poses of frame 0.
    let eyes_ini = tmp.path().join("icubEyes.ini");
    write_default_icub_eyes(&eyes_ini);
    let (hn, eyes) = true_extrinsics(&rec, 0);
    let sfm_ini = tmp.path().join("SFM.ini");
    std::fs::write(&sfm_ini, sfm_ini_text(&hn, eyes)).unwrap();
    let d = domain("sfmcal");
    let (_sfm, _player) = start_with_files(&d, &out, &eyes_ini, &sfm_ini);
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("sfm-cal-test").unwrap();
    let reader = disparity_reader(&node);
    let (seq, disp) = step_and_read(&d, &reader);
    let (gt, labels) = ground_truth(&out, seq as usize);
    let got = score(&rectification(&rec, seq as usize), &disp, &gt, &labels);
    assert!(
        got.median_error < 0.002,
        "median depth error {} m",
        got.median_error
    );
    assert!(got.valid_share > 0.80, "{}", got.valid_share);
    // A broken calibration file stops the module with the reason, before any port opens.
    let broken = tmp.path().join("broken.ini");
    std::fs::write(&broken, "[STEREO_DISPARITY]\nHN (1 0 0)\n").unwrap();
    let st = std::process::Command::new(crate::util::bin("sfm"))
        .args([
            "--cameras_file",
            eyes_ini.to_str().unwrap(),
            "--sfm_file",
            broken.to_str().unwrap(),
        ])
        .env("IOLITE_DOMAIN", &*d)
        .output()
        .unwrap();
    assert!(!st.status.success());
    assert!(
        String::from_utf8_lossy(&st.stderr).contains("broken.ini"),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
}

/// The real robots' `icubEyes.ini` files of `../shared/data/calib/robots` (fails loudly
/// without them).
fn robot_calibrations() -> Vec<std::path::PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/calib/robots");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| {
            panic!(
                "{}: {e}: the tests need ../shared/data beside the checkout",
                dir.display()
            )
        })
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "ini"))
        .collect();
    files.sort();
    assert!(files.len() >= 5, "{files:?}");
    files
}

/// `key: value` of the first frame in `ground_truth/frames.ron`.
fn frame_value(out: &Path, key: &str) -> f64 {
    let text = std::fs::read_to_string(out.join("ground_truth/frames.ron")).unwrap();
    let at = text.find(&format!("{key}: ")).unwrap() + key.len() + 2;
    let end = text[at..].find([',', ')']).unwrap();
    text[at..at + end].trim().parse().unwrap()
}

/// Every real robot's `icubEyes.ini` (five robots, both resolutions) drives the whole chain:
/// `iolite sim` renders the isolated scene through that robot's cameras (intrinsics, lens
/// distortion and its `[STEREO_DISPARITY]` extrinsics, which differ from the kinematics by
/// up to 15 cm), and sfm, given the same file as it is, finds the rendered depths.
#[test]
fn every_real_robots_icub_eyes_ini_drives_sfm_to_the_true_depths() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scenes = repo.join("scripts/scenes");
    let isolated = std::fs::read_to_string(scenes.join("isolated.ron")).unwrap();
    let tmp = tempfile::tempdir().unwrap();
    // Each robot as camCalib's undistorted images reach sfm; one also as the raw cameras'
    // images, which sfm undistorts itself (`apply_distortion`).
    let files = robot_calibrations();
    let cases = files
        .iter()
        .map(|f| (f, false))
        .chain(std::iter::once((&files[0], true)));
    for (i, (ini, distorted)) in cases.enumerate() {
        let calib = iolite_calib::StereoCalibration::from_file(ini)
            .unwrap_or_else(|e| panic!("{}: {e}", ini.display()));
        let scene = isolated
            .replace(
                "    image: (width: 320, height: 240),",
                &format!(
                    "    cameras: Some({:?}), distorted: {distorted},",
                    ini.to_str().unwrap()
                ),
            )
            .replace(
                "file: \"objects/",
                &format!("file: \"{}/objects/", scenes.display()),
            );
        let scene_file = tmp.path().join(format!("scene{i}.ron"));
        std::fs::write(&scene_file, scene).unwrap();
        let out = tmp.path().join(format!("rec{i}"));
        let mut cmd = std::process::Command::new(crate::util::bin("iolite"));
        cmd.args([
            "sim",
            "--scene",
            scene_file.to_str().unwrap(),
            "--frames",
            "1",
        ])
        .arg("--out")
        .arg(&out);
        let sim = crate::util::output_within(cmd, b"", Duration::from_secs(120));
        assert!(
            sim.status.success(),
            "{}: {}",
            ini.display(),
            String::from_utf8_lossy(&sim.stderr)
        );
        // The scene's disparities (the ground truth's largest, in steps of 16).
        let (focal, baseline) = (
            frame_value(&out, "rect_focal"),
            frame_value(&out, "rect_baseline"),
        );
        let (gt, _) = ground_truth(&out, 0);
        let largest = gt
            .data
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .fold(0.0, f32::max);
        // (at most the matcher's 256: nearer points are then out of its range)
        let num_disp = (((f64::from(largest) + 4.0) / 16.0).ceil() as u32 * 16).min(256);
        let d = domain(&format!("sfmrob{i}"));
        let raw_ports = ["--left", "/icub/cam/left", "--right", "/icub/cam/right"];
        let (_sfm, _player) = start(
            &d,
            &out,
            if distorted { &raw_ports[..] } else { &[] },
            &[
                "--cameras_file",
                ini.to_str().unwrap(),
                "--num_disp",
                &num_disp.to_string(),
                "--apply_distortion",
                &distorted.to_string(),
            ],
        );
        let dom = Domain::named(&d).unwrap();
        let node = dom.node("sfm-robot-test").unwrap();
        let reader = disparity_reader(&node);
        let (_, disp) = step_and_read(&d, &reader);
        assert_eq!(
            (disp.width, disp.height),
            (calib.left.w, calib.left.h),
            "{}",
            ini.display()
        );
        assert_eq!((disp.width, disp.height), (gt.width, gt.height));
        let z = |d: f32| focal * baseline / f64::from(d);
        let (mut errors, mut truth) = (Vec::new(), 0usize);
        for (k, (ours, t)) in disp.data.iter().zip(&gt.data).enumerate() {
            // The scene within 1.5 m (table and objects, not the room behind) that the right
            // camera sees too, right of the first `num_disp` columns, which block matchers
            // (OpenCV's SGBM too) leave out: a 22 cm baseline leaves much of the image so.
            let u = (k % disp.width as usize) as f32;
            let in_range = *t < num_disp as f32;
            if t.is_finite() && in_range && z(*t) < 1.5 && u - *t >= 0.0 && u >= num_disp as f32 {
                truth += 1;
                if ours.is_finite() {
                    errors.push((z(*ours) - z(*t)).abs());
                }
            }
        }
        let valid = errors.len() as f64 / truth as f64;
        let median_error = median(errors);
        println!(
            "{}{}: {}x{}, baseline {baseline:.4} m, {num_disp} disparities: median depth \
             error {median_error:.4} m, {:.1} % of what both cameras see matched",
            ini.file_name().unwrap().to_string_lossy(),
            if distorted { " (raw images)" } else { "" },
            disp.width,
            disp.height,
            100.0 * valid
        );
        // iCubGenova11's files put the eyes 22 cm apart, three times the others: at 0.4 m
        // its views differ so much that occlusions leave half of the shared view unmatched.
        let least = if baseline < 0.1 { 0.8 } else { 0.4 };
        assert!(
            median_error < 0.005 && valid > least,
            "{}: median depth error {median_error} m, {valid} of what both cameras see matched",
            ini.display()
        );
    }
}

#[test]
fn a_broken_icub_eyes_ini_names_the_bad_line() {
    let ini = &robot_calibrations()[0];
    let text = std::fs::read_to_string(ini).unwrap();
    let (n, line) = text
        .lines()
        .enumerate()
        .find(|(_, l)| l.trim_start().starts_with("fx"))
        .unwrap();
    let broken = text.replacen(line, "fx  two-hundred", 1);
    let err = iolite_calib::StereoCalibration::from_icub_eyes_ini(&broken).unwrap_err();
    assert!(
        err.to_string().starts_with(&format!("line {}:", n + 1)),
        "{err}"
    );
    let hn = text.lines().position(|l| l.starts_with("HN")).unwrap();
    let broken = text
        .lines()
        .map(|l| if l.starts_with("HN") { "HN (1 0 0)" } else { l })
        .collect::<Vec<_>>()
        .join("\n");
    let err = iolite_calib::StereoCalibration::from_icub_eyes_ini(&broken).unwrap_err();
    assert!(
        err.to_string().starts_with(&format!("line {}:", hn + 1)),
        "{err}"
    );
    // sfm refuses it at start-up, naming the file and the line.
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("icubEyes.ini");
    std::fs::write(&file, &broken).unwrap();
    let d = domain("sfmbadini");
    let mut cmd = std::process::Command::new(crate::util::bin("sfm"));
    cmd.args(["--cameras_file", file.to_str().unwrap()])
        .env("IOLITE_DOMAIN", &*d);
    let out = crate::util::output_within(cmd, b"", Duration::from_secs(20));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("icubEyes.ini") && stderr.contains(&format!("line {}", hn + 1)),
        "{stderr}"
    );
}

/// Median vertical misalignment (px) of the scene's points (from frame `seq`'s ground truth,
/// through the true cameras) in the rectification of extrinsics `hn` at the true left pose.
fn misalignment(out: &Path, rec: &Recording, seq: usize, hn: &nalgebra::Matrix4<f64>) -> f64 {
    let truth = rectification(rec, seq);
    let (gt, _) = ground_truth(out, seq);
    let (left, right) = (
        *truth.camera_pose(Side::Left),
        *truth.camera_pose(Side::Right),
    );
    let ext = iolite_calib::StereoExtrinsics {
        hn: *hn,
        eyes_deg: [0.0; 3],
    };
    let assumed = ext.right_pose(&left, [0.0; 3]).unwrap();
    let cams = StereoIntrinsics::icub(Resolution::Qvga);
    let rect = Rectification::new(&left, &assumed, &cams.left, &cams.right).unwrap();
    let k = truth.intrinsics;
    let row = |side: Side, camera_point: nalgebra::Vector3<f64>| {
        let r = rect.camera_from_rectified(side).inverse() * camera_point;
        rect.intrinsics.fy * r.y / r.z + rect.intrinsics.cy
    };
    let mut gaps = Vec::new();
    for v in (0..gt.height as usize).step_by(6) {
        for u in (0..gt.width as usize).step_by(6) {
            let d = f64::from(gt.data[v * gt.width as usize + u]);
            if !(d.is_finite() && d > 1.0) {
                continue;
            }
            let z = truth.depth_of_disparity(d);
            let local = Point3::new(
                (u as f64 - k.cx) * z / k.fx,
                (v as f64 - k.cy) * z / k.fy,
                z,
            );
            let p = truth.left * local;
            let l = row(Side::Left, left.inverse_transform_point(&p).coords);
            let r = row(Side::Right, right.inverse_transform_point(&p).coords);
            gaps.push((r - l).abs());
        }
    }
    median(gaps)
}

/// SFM's recalibration: sfm starts with extrinsics knocked by 0.8 deg about the cameras' x
/// axis, 0.5 deg about z and the baseline tilted by 1 deg (what misaligns the rows);
/// `calibrate` on the current pair brings the vertical misalignment of the rectified images
/// (measured on the scene's own points through the true cameras) under 0.5 px and the depth
/// error back to that of the true calibration; `getH` gives the new extrinsics and `save`
/// writes them, keeping the old file.
#[test]
fn calibrate_recovers_knocked_extrinsics_and_save_keeps_the_old_file() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rec");
    simulate(&out, 3);
    let rec = Recording::open(&out).unwrap();
    let eyes_ini = tmp.path().join("icubEyes.ini");
    write_default_icub_eyes(&eyes_ini);
    let (hn, eyes) = true_extrinsics(&rec, 0);
    let knock =
        nalgebra::Rotation3::from_euler_angles(0.8_f64.to_radians(), 0.0, 0.5_f64.to_radians())
            .to_homogeneous();
    let mut knocked = knock * hn;
    // The baseline tilted by 1 deg (its length kept).
    let t = knocked.fixed_view::<3, 1>(0, 3).into_owned();
    let tilt =
        nalgebra::Rotation3::from_axis_angle(&nalgebra::Vector3::z_axis(), 1_f64.to_radians());
    knocked.fixed_view_mut::<3, 1>(0, 3).copy_from(&(tilt * t));
    let sfm_ini = tmp.path().join("SFM.ini");
    let knocked_text = sfm_ini_text(&knocked, eyes);
    std::fs::write(&sfm_ini, &knocked_text).unwrap();
    let d = domain("sfmrecal");
    let (_sfm, _player) = start_with_files(&d, &out, &eyes_ini, &sfm_ini);
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("sfm-recal-test").unwrap();
    let reader = disparity_reader(&node);
    let (seq, disp) = step_and_read(&d, &reader);
    let (gt, labels) = ground_truth(&out, seq as usize);
    let before = score(&rectification(&rec, seq as usize), &disp, &gt, &labels);
    let misaligned = misalignment(&out, &rec, seq as usize, &knocked);

    let reply = rpc(&d, "/sfmt/rpc", &["calibrate"]);
    assert!(
        reply.starts_with("\"ACK\"") || reply.starts_with("ACK"),
        "{reply}"
    );
    let h = numbers(&rpc(&d, "/sfmt/rpc", &["getH"]));
    assert_eq!(h.len(), 16);
    let found = nalgebra::Matrix4::from_row_slice(&h);
    let rot = |m: &nalgebra::Matrix4<f64>| {
        nalgebra::Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned())
    };
    let error_deg = rot(&found).angle_to(&rot(&hn)).to_degrees();
    let axis = (rot(&found) * rot(&hn).inverse())
        .scaled_axis()
        .map(f64::to_degrees);
    println!(
        "rotation error about x y z (deg): {:.3} {:.3} {:.3}",
        axis.x, axis.y, axis.z
    );
    let tdir = |m: &nalgebra::Matrix4<f64>| m.fixed_view::<3, 1>(0, 3).normalize();
    println!(
        "baseline direction error (deg): {:.3}",
        tdir(&found).angle(&tdir(&hn)).to_degrees()
    );
    let aligned = misalignment(&out, &rec, seq as usize, &found);
    let (seq2, disp2) = step_and_read(&d, &reader);
    let (gt2, labels2) = ground_truth(&out, seq2 as usize);
    let after = score(&rectification(&rec, seq2 as usize), &disp2, &gt2, &labels2);
    println!(
        "knocked: misalignment {misaligned:.2} px, median depth error {:.4} m, {:.1} % valid; \
         calibrated ({reply}): rotation {error_deg:.3} deg from the truth, misalignment \
         {aligned:.2} px, median depth error {:.4} m, {:.1} % valid",
        before.median_error,
        100.0 * before.valid_share,
        after.median_error,
        100.0 * after.valid_share
    );
    assert!(
        misaligned > 1.5,
        "the knock misaligns the pair: {misaligned}"
    );
    assert!(
        aligned < 0.5,
        "vertical misalignment after calibrate: {aligned} px"
    );
    assert!(error_deg < 0.1, "rotation {error_deg} deg from the truth");
    // The frame sfm calibrates on depends on how far the replay got (a loaded machine lags):
    // the true calibration gives 1.3-1.5 mm on these frames and the knocked one 12 mm, so
    // 3 mm tells them apart on any of them.
    assert!(
        after.median_error < 0.003 && after.valid_share > 0.8,
        "after calibrate: {} m, {} valid",
        after.median_error,
        after.valid_share
    );

    // save: the file now holds getH's extrinsics, the knocked one is kept beside it.
    let saved = rpc(&d, "/sfmt/rpc", &["save"]);
    assert!(
        saved.contains("ACK") && saved.contains("SFM.ini.bak"),
        "{saved}"
    );
    let backup = tmp.path().join("SFM.ini.bak");
    assert_eq!(std::fs::read_to_string(&backup).unwrap(), knocked_text);
    let written =
        iolite_calib::parse_stereo_disparity_ini(&std::fs::read_to_string(&sfm_ini).unwrap())
            .unwrap();
    let h_now = numbers(&rpc(&d, "/sfmt/rpc", &["getH"]));
    let at_saved = written.hn_at(written.eyes_deg).unwrap();
    for (a, b) in at_saved.transpose().iter().zip(&h_now) {
        assert!((a - b).abs() < 1e-6, "{at_saved} vs {h_now:?}");
    }
    // A second save keeps the first backup and makes another.
    assert!(rpc(&d, "/sfmt/rpc", &["save"]).contains("SFM.ini.bak.2"));
    assert_eq!(std::fs::read_to_string(&backup).unwrap(), knocked_text);
}

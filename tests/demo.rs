//! `iolite demo` end to end: every module its own process, names taught from the file beside
//! the recording, a grasp for every object checked against the scene's ground truth, a module
//! killed mid-run, and the manager's refusals.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use iolite_grasp::{Hand, HandGeometry};
use iolite_robots::math::pose_from_wire;

use crate::util::{Proc, bin, domain, files_under, output_within, rpc, wait_for_port};

/// A watchdog, not a timing assertion: the demo takes seconds.
const WATCHDOG: Duration = Duration::from_secs(240);

/// Runs `iolite demo ARGS --json` in `domain` to completion.
fn demo(domain: &str, args: &[&str]) -> Output {
    let mut command = Command::new(bin("iolite"));
    command
        .arg("demo")
        .args(args)
        .arg("--json")
        .env("IOLITE_DOMAIN", domain);
    output_within(command, b"", WATCHDOG)
}

fn json_of(out: &Output) -> serde_json::Value {
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or("")).unwrap_or_else(|e| {
        panic!(
            "no JSON line ({e}): {text}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    })
}

/// The true centres of a sim recording's objects, by name.
fn true_centres(recording: &Path) -> Vec<(String, [f64; 3])> {
    #[derive(serde::Deserialize)]
    struct Truth {
        name: String,
        centre: Vec<f64>,
    }
    let text = std::fs::read_to_string(recording.join("ground_truth/objects.ron")).unwrap();
    let truth: Vec<Truth> = ron::from_str(&text).unwrap();
    truth
        .into_iter()
        .map(|t| (t.name, [t.centre[0], t.centre[1], t.centre[2]]))
        .collect()
}

#[test]
fn the_demo_grasps_every_object_of_the_default_scene() {
    let d = domain("demoiso");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("a");
    let run = demo(&d, &["--out", out.to_str().unwrap()]);
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let json = json_of(&run);
    let objects = json["objects"].as_array().unwrap();
    let truth = true_centres(&out.join("recording"));
    assert_eq!(objects.len(), truth.len(), "{json}");
    for o in objects {
        let name = o["name"].as_str().unwrap();
        assert_eq!(o["ok"], true, "{name}: {o}");
        assert!(o["ik_pos_err"].as_f64().unwrap() < 0.01, "{o}");
        assert!(o["total_ms"].as_f64().unwrap() > 0.0, "{o}");
        let sq: Vec<f64> = o["superquadric"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let (_, centre) = truth.iter().find(|(n, _)| n == name).unwrap();
        let err = ((sq[0] - centre[0]).powi(2)
            + (sq[1] - centre[1]).powi(2)
            + (sq[2] - centre[2]).powi(2))
        .sqrt();
        assert!(
            err < 0.01,
            "{name}: superquadric centre {:?} is {:.1} mm from {centre:?}",
            &sq[..3],
            err * 1e3
        );
        let pose: Vec<f64> = o["pose"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let hand: Hand = o["hand"].as_str().unwrap().parse().unwrap();
        let pose = pose_from_wire(&pose.try_into().unwrap()).unwrap();
        let bottom = HandGeometry::icub(hand).lowest_corner(&pose);
        assert!(
            bottom >= -0.15 - 1e-3,
            "{name}: the hand box reaches {bottom} under the table at -0.15"
        );
        assert!(out.join(format!("grasp-{name}.png")).exists());
        assert!(out.join(format!("object-{name}.ply")).exists());
    }
    let memory = std::fs::read_to_string(out.join("memory.ron")).unwrap();
    assert!(
        memory.contains("iolite memory") && memory.contains("mustard_bottle"),
        "{memory}"
    );
    // The default recording is rendered the same way every time.
    let again = tmp.path().join("b");
    let second = demo(&d, &["--out", again.to_str().unwrap()]);
    assert!(
        second.status.success(),
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    let (a, b) = (
        files_under(&out.join("recording")),
        files_under(&again.join("recording")),
    );
    assert!(a.len() > 40);
    assert!(a == b, "the two renderings differ");
    // An existing output folder is refused, not written into.
    assert!(!demo(&d, &["--out", out.to_str().unwrap()]).status.success());
}

#[test]
fn the_demo_grasps_in_clutter_with_mask_segmentation_and_names_unnamed_blobs() {
    let d = domain("democlu");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("c");
    let run = demo(
        &d,
        &[
            "--out",
            out.to_str().unwrap(),
            "--scene",
            "clutter",
            "--segmentation",
            "mask",
        ],
    );
    let json = json_of(&run);
    let objects = json["objects"].as_array().unwrap();
    let grasped = objects.iter().filter(|o| o["ok"] == true).count();
    assert!(
        grasped >= objects.len() - 1,
        "{grasped} of {} grasped: {json}",
        objects.len()
    );
    for o in objects.iter().filter(|o| o["ok"] == true) {
        assert!(o["ik_pos_err"].as_f64().unwrap() < 0.01, "{o}");
    }
    // A recording with no names file (as one from a robot): the first frame's blobs are
    // named object1, object2, ... and grasped.
    let recording = out.join("recording");
    std::fs::remove_file(recording.join("objects.txt")).unwrap();
    let unnamed = tmp.path().join("u");
    let run = demo(
        &d,
        &[
            "--out",
            unnamed.to_str().unwrap(),
            "--recording",
            recording.to_str().unwrap(),
        ],
    );
    let json = json_of(&run);
    let objects = json["objects"].as_array().unwrap();
    assert!(objects.len() >= 4, "{json}");
    assert!(
        objects
            .iter()
            .all(|o| o["name"].as_str().unwrap().starts_with("object")),
        "{json}"
    );
    let grasped = objects.iter().filter(|o| o["ok"] == true).count();
    assert!(
        grasped >= objects.len() - 1,
        "{grasped} of {} grasped: {json}",
        objects.len()
    );
}

/// The pid of the process of `binary` (its first 15 characters, as /proc shows them)
/// running in `domain`.
fn pid_of(binary: &str, domain: &str) -> Option<u32> {
    let wanted = format!("IOLITE_DOMAIN={domain}");
    let comm: String = binary.chars().take(15).collect();
    std::fs::read_dir("/proc").ok()?.find_map(|e| {
        let e = e.ok()?;
        let pid: u32 = e.file_name().to_str()?.parse().ok()?;
        let name = std::fs::read_to_string(e.path().join("comm")).ok()?;
        let env = std::fs::read(e.path().join("environ")).ok()?;
        (name.trim() == comm && env.split(|b| *b == 0).any(|v| v == wanted.as_bytes()))
            .then_some(pid)
    })
}

#[test]
fn a_module_killed_mid_run_is_restarted_and_the_demo_completes() {
    let d = domain("demokill");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("k");
    let mut child = Command::new(bin("iolite"))
        .args(["demo", "--json", "--out", out.to_str().unwrap()])
        .env("IOLITE_DOMAIN", &*d)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let mut log = Vec::new();
    let start = Instant::now();
    // Once the names are being taught, every module is up: kill find-superquadric.
    let mut killed = false;
    while start.elapsed() < WATCHDOG {
        let Ok(line) = rx.recv_timeout(Duration::from_secs(1)) else {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            continue;
        };
        if !killed && line.contains("demo: taught") {
            let pid = pid_of("find-superquadric", &d)
                .expect("find-superquadric runs in the demo's domain");
            // SAFETY: kill(2) with a pid just read from /proc; the worst case is ESRCH.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            killed = true;
        }
        log.push(line);
    }
    let output = child.wait_with_output().unwrap();
    let log = log.join("\n");
    assert!(killed, "the demo never taught a name: {log}");
    assert!(output.status.success(), "{log}");
    assert!(
        log.contains("find-superquadric died") && log.contains("restart 1"),
        "{log}"
    );
    let text = String::from_utf8_lossy(&output.stdout);
    let json: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    assert!(
        json["objects"]
            .as_array()
            .unwrap()
            .iter()
            .all(|o| o["ok"] == true),
        "{json}"
    );
}

#[test]
fn the_manager_refuses_malformed_commands_and_unknown_objects() {
    let d = domain("mgrbad");
    let _m = Proc::start("iol-manager", &d, &["--name", "/mgrt"]);
    wait_for_port(&d, "/mgrt/human:rpc", Duration::from_secs(15));
    for (words, needle) in [
        (vec!["grasp"], "grasp <name>"),
        (vec!["grasp", "octopus"], "do not know"),
        (
            vec!["grasp", "octopus", "both", "now"],
            "a hand is left or right",
        ),
        (vec!["this", "octopus"], "this <name>"),
        (vec!["this", "octopus", "10", "20"], "no complete frame"),
        (vec!["what", "ten", "20"], "pixel"),
        (vec!["where"], "where <name>"),
        (vec!["forget", "octopus"], "do not know"),
        (vec!["frobnicate"], "unknown command"),
        (vec!["(1 2)"], "expected a word"),
    ] {
        let r = rpc(&d, "/mgrt/human:rpc", &words);
        assert!(
            r.starts_with("[nack]") && r.contains(needle),
            "{words:?}: {r}"
        );
    }
    assert_eq!(rpc(&d, "/mgrt/human:rpc", &["home"]), "[ack] home");
    assert_eq!(rpc(&d, "/mgrt/human:rpc", &["names"]), "[ack] ()");
}

/// Rewrites the sim recording at `from` as another lab's dumper would have written it into
/// `to`: cameras as JPEG and PNG parts and encoders under other port names, nested folders,
/// CRLF line ends, and both time columns (`--txTime --rxTime`), the second 3 ms later.
fn foreign_copy(from: &Path, to: &Path, with_torso: bool) {
    use iolite_recording::{ImageFileFormat, PartKind, Payload, Recording, RecordingWriter};
    let rec = Recording::open(from).unwrap();
    let writer = RecordingWriter::create(to).unwrap();
    let image = |format| PartKind::Image { format };
    let plan = [
        ("left", "camLeft", "/lab/cam/0", image(ImageFileFormat::Jpg)),
        (
            "right",
            "camRight",
            "/lab/cam/1",
            image(ImageFileFormat::Png),
        ),
        ("head", "neck", "/lab/neck/state:o", PartKind::Bottle),
        ("torso", "waist", "/lab/waist/state:o", PartKind::Bottle),
    ];
    for (source, name, port, kind) in plan {
        if source == "torso" && !with_torso {
            continue;
        }
        let part = rec.part(source).unwrap();
        let mut w = writer.create_part(name, port, kind).unwrap();
        for (i, e) in part.entries.iter().enumerate() {
            match &e.payload {
                Payload::Bottle(text) => w.write_bottle(e.seq, e.stamp, text).unwrap(),
                Payload::Image { .. } => w
                    .write_image(e.seq, e.stamp, &part.load_image(i).unwrap())
                    .unwrap(),
            }
        }
        w.finish().unwrap();
        // Nested: session/robot/<group>/<name>; two time columns; CRLF.
        let group = if kind == PartKind::Bottle {
            "joints"
        } else {
            "cams"
        };
        let nested = to.join("robot").join(group);
        std::fs::create_dir_all(&nested).unwrap();
        std::fs::rename(to.join(name), nested.join(name)).unwrap();
        let dir = nested.join(name);
        let info = std::fs::read_to_string(dir.join("info.log")).unwrap();
        let info = info
            .replace("Stamp: tx;", "Stamp: tx+rx;")
            .replace('\n', "\r\n");
        std::fs::write(dir.join("info.log"), info).unwrap();
        let data = std::fs::read_to_string(dir.join("data.log")).unwrap();
        let data: String = data
            .lines()
            .map(|l| {
                let mut words = l.splitn(3, ' ');
                let (seq, stamp, rest) = (
                    words.next().unwrap(),
                    words.next().unwrap(),
                    words.next().unwrap(),
                );
                let rx: f64 = stamp.parse::<f64>().unwrap() + 0.003;
                format!("{seq} {stamp} {rx:.6} {rest}\r\n")
            })
            .collect();
        std::fs::write(dir.join("data.log"), data).unwrap();
    }
    std::fs::copy(from.join("objects.txt"), to.join("objects.txt")).unwrap();
}

#[test]
fn the_demo_finds_the_cameras_and_encoders_of_a_foreign_recording() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = tmp.path().join("sim");
    crate::util::simulate(&sim, 4);
    let foreign = tmp.path().join("foreign");
    foreign_copy(&sim, &foreign, true);
    let d = domain("demofor");
    let out = tmp.path().join("out");
    let run = demo(
        &d,
        &[
            "--recording",
            foreign.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--time-column",
            "2",
        ],
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "{stderr}");
    for said in [
        "left: part robot_cams_camLeft (/lab/cam/0",
        "right: part robot_cams_camRight (/lab/cam/1",
        "head: part robot_joints_neck (/lab/neck/state:o",
        "by its content",
    ] {
        assert!(stderr.contains(said), "{said:?} not in {stderr}");
    }
    let json = json_of(&run);
    assert!(json["frames"].as_u64().unwrap() >= 1, "{json}");
    let objects = json["objects"].as_array().unwrap();
    assert_eq!(objects.len(), true_centres(&sim).len(), "{json}");
    assert!(objects.iter().all(|o| o["ok"] == true), "{json}");

    // Without a torso part: the demo says what is missing and what there is.
    let lacking = tmp.path().join("lacking");
    foreign_copy(&sim, &lacking, false);
    let run = demo(
        &d,
        &[
            "--recording",
            lacking.to_str().unwrap(),
            "--out",
            tmp.path().join("out2").to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        stderr.contains("lacks torso") && stderr.contains("robot_joints_neck"),
        "{stderr}"
    );
}

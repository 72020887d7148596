//! record -> play -> record gives back identical payloads; stereo pairing by stamp.

use std::path::{Path, PathBuf};
use std::time::Duration;

use iolite_ports::{
    Bottle, Cloud, CloudHeader, Domain, PointXyzRgb, PortName, Stereo, StereoHeader,
    SubscriberBuilder, Value,
};
use iolite_recording::{Frame, ImageFileFormat, PartKind, PixelFormat, Recording, RecordingWriter};

use crate::util::{Proc, domain, eventually, rpc, wait_for_port};

const W: u32 = 32;
const H: u32 = 24;
const WATCHDOG: Duration = Duration::from_secs(20);

/// The recorded ports of [`write_session`].
pub const PORTS: [&str; 5] = [
    "/icub/camcalib/left/out",
    "/icub/camcalib/right/out",
    "/icub/head/state:o",
    "/icub/torso/state:o",
    "/t/notes:o",
];

/// The recorded image of frame `i` of [`write_session`], eye 0 (left) or 1.
pub fn frame(i: usize, eye: u8) -> Frame {
    let data = (0..(W * H * 3) as usize)
        .map(|k| ((k * 7 + i * 13 + eye as usize * 101) % 251) as u8)
        .collect();
    Frame::new(W, H, PixelFormat::Rgb8, data).unwrap()
}

fn numbers(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| Value::Float(*v))
        .collect::<Bottle>()
        .to_string()
}

/// Head encoders of frame `i` (degrees).
pub fn head(i: usize) -> [f64; 6] {
    [-20.0 + i as f64, 0.5, 1.25, -5.0, 2.0 + 0.1 * i as f64, 5.0]
}

/// A 30 Hz session of `n` frames: both eyes, head and torso encoders and a text part, with
/// the right eye 2 ms after the left and encoders read 1 ms before the images.
pub fn write_session(dir: &Path, n: usize) -> PathBuf {
    let root = dir.join("session");
    let w = RecordingWriter::create(&root).unwrap();
    let ppm = PartKind::Image {
        format: ImageFileFormat::Ppm,
    };
    let mut left = w.create_part("left", PORTS[0], ppm).unwrap();
    let mut right = w.create_part("right", PORTS[1], ppm).unwrap();
    let mut headp = w.create_part("head", PORTS[2], PartKind::Bottle).unwrap();
    let mut torso = w.create_part("torso", PORTS[3], PartKind::Bottle).unwrap();
    let mut notes = w.create_part("notes", PORTS[4], PartKind::Bottle).unwrap();
    for i in 0..n {
        let t = 1_700_000_000.0 + i as f64 / 30.0;
        left.write_image(i as i64, t + 0.001, &frame(i, 0)).unwrap();
        right
            .write_image(i as i64, t + 0.003, &frame(i, 1))
            .unwrap();
        headp.write_bottle(i as i64, t, &numbers(&head(i))).unwrap();
        torso
            .write_bottle(i as i64, t, &numbers(&[0.0, 1.0, 2.0 * i as f64]))
            .unwrap();
        notes
            .write_bottle(i as i64, t, &format!("note {i} (\"two words\" 1.5) [ok]"))
            .unwrap();
    }
    for p in [left, right, headp, torso, notes] {
        p.finish().unwrap();
    }
    root
}

/// Plays `src` with data-player while data-recorder records every port into `dst`.
fn replay_and_record(d: &str, src: &Path, dst: &Path, n: usize) {
    let tag = dst.file_name().unwrap().to_str().unwrap();
    let (player_name, recorder_name) = (format!("/play{tag}"), format!("/rec{tag}"));
    let mut args = vec!["--name", &recorder_name, "--dir", dst.to_str().unwrap()];
    for p in PORTS {
        args.extend_from_slice(&["--port", p]);
    }
    let mut recorder = Proc::start("data-recorder", d, &args);
    let src_text = src.to_str().unwrap();
    let _player = Proc::start(
        "data-player",
        d,
        &[
            "--name",
            &player_name,
            "--dir",
            src_text,
            "--autoplay",
            "false",
            "--speed",
            "2",
        ],
    );
    let (player_rpc, recorder_rpc) = (
        format!("{player_name}/rpc:i"),
        format!("{recorder_name}/rpc"),
    );
    wait_for_port(d, &player_rpc, WATCHDOG);
    wait_for_port(d, &recorder_rpc, WATCHDOG);
    eventually("the recorder to connect to every port", WATCHDOG, || {
        rpc(d, &recorder_rpc, &["status"])
            .matches("recording")
            .count()
            == PORTS.len()
    });
    // The recorder's readers connect on their first receive; give them one tick.
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(rpc(d, &player_rpc, &["play"]), "[ok]");
    eventually("the playback to end", WATCHDOG, || {
        rpc(d, &player_rpc, &["getStatus"]) == "stopped"
    });
    let expected = format!("recording {n} 0");
    let mut last = String::new();
    let all = |last: &mut String| {
        *last = rpc(d, &recorder_rpc, &["status"]);
        last.matches(&expected).count() == PORTS.len()
    };
    let start = std::time::Instant::now();
    while !all(&mut last) {
        assert!(
            start.elapsed() < WATCHDOG,
            "not every message was recorded: {last}"
        );
        std::thread::sleep(Duration::from_millis(25));
    }
    let status = recorder.terminate(WATCHDOG).expect("the recorder stops");
    assert!(status.success(), "recorder exit: {status}");
}

/// Asserts that two recordings hold the same messages on the same ports.
fn assert_same(a: &Path, b: &Path) {
    let (a, b) = (Recording::open(a).unwrap(), Recording::open(b).unwrap());
    assert_eq!(a.parts.len(), b.parts.len());
    for pa in &a.parts {
        let port = pa.port().unwrap();
        let pb = b
            .find_by_port(port)
            .unwrap_or_else(|| panic!("{port} was not recorded"));
        assert_eq!(pa.kind(), pb.kind(), "{port}");
        assert_eq!(pa.len(), pb.len(), "{port}");
        for (i, (ea, eb)) in pa.entries.iter().zip(&pb.entries).enumerate() {
            assert_eq!(ea.seq, eb.seq, "{port} #{i}");
            assert_eq!(
                format!("{:.6}", ea.stamp),
                format!("{:.6}", eb.stamp),
                "{port} #{i}"
            );
            match ea.bottle() {
                Some(text) => assert_eq!(Some(text), eb.bottle(), "{port} #{i}"),
                None => assert_eq!(
                    pa.load_image(i).unwrap(),
                    pb.load_image(i).unwrap(),
                    "{port} #{i}"
                ),
            }
        }
    }
}

#[test]
fn record_play_record_round_trip_is_identical() {
    let d = domain("roundtrip");
    let tmp = tempfile::tempdir().unwrap();
    let n = 8;
    let original = write_session(tmp.path(), n);
    let first = tmp.path().join("first");
    replay_and_record(&d, &original, &first, n);
    assert_same(&original, &first);
    let second = tmp.path().join("second");
    replay_and_record(&d, &first, &second, n);
    assert_same(&first, &second);
}

#[test]
fn the_recorder_never_overwrites_a_folder() {
    let d = domain("nooverwrite");
    let tmp = tempfile::tempdir().unwrap();
    let existing = write_session(tmp.path(), 1);
    let before = std::fs::read(existing.join("left/data.log")).unwrap();
    let out = std::process::Command::new(crate::util::bin("data-recorder"))
        .args(["--dir", existing.to_str().unwrap(), "--port", "/a:o"])
        .env("IOLITE_DOMAIN", &*d)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("exists"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        std::fs::read(existing.join("left/data.log")).unwrap(),
        before
    );
}

#[test]
fn player_pairs_eyes_and_encoders_into_stereo_frames() {
    let d = domain("stereo");
    let tmp = tempfile::tempdir().unwrap();
    let session = write_session(tmp.path(), 4);
    let _player = Proc::start(
        "data-player",
        &d,
        &[
            "--name",
            "/ps",
            "--dir",
            session.to_str().unwrap(),
            "--autoplay",
            "false",
        ],
    );
    wait_for_port(&d, "/ps/rpc:i", WATCHDOG);
    let domain = Domain::named(&d).unwrap();
    let node = domain.node("stereo-test").unwrap();
    let reader = SubscriberBuilder::<Stereo>::new(&node, PortName::new("/ps/stereo:o").unwrap())
        .depth(4)
        .create()
        .unwrap();
    // Step until a frame arrives (the first send may precede the connection).
    let mut got = None;
    for _ in 0..4 {
        assert_eq!(rpc(&d, "/ps/rpc:i", &["step"]), "[ok]");
        if let Some(m) = reader.receive(Some(Duration::from_secs(1))).unwrap() {
            got = Some((m.envelope(), *m.header(), m.payload().to_vec()));
            break;
        }
    }
    let (env, h, payload) = got.expect("a stereo frame");
    let i = env.seq as usize;
    let t = 1_700_000_000.0 + i as f64 / 30.0;
    assert!((h.left.stamp - (t + 0.001)).abs() < 1e-6);
    assert!((h.right.stamp - (t + 0.003)).abs() < 1e-6);
    assert_eq!(h.head, head(i), "the encoders read just before the image");
    assert_eq!(h.torso, [0.0, 1.0, 2.0 * i as f64]);
    assert!((h.head_stamp - t).abs() < 1e-6);
    let (l, r) = payload.split_at(h.left.byte_len());
    assert_eq!(l, frame(i, 0).data.as_slice());
    assert_eq!(r, frame(i, 1).data.as_slice());
}

#[test]
fn modules_refuse_bad_settings_with_the_reason() {
    let d = domain("settings");
    let tmp = tempfile::tempdir().unwrap();
    let new = tmp.path().join("new");
    let new = new.to_str().unwrap();
    let missing = tmp.path().join("nothing-here");
    let cases: [(&str, &[&str], &str); 6] = [
        ("data-player", &["--speed", "0"], "speed must be > 0"),
        (
            "data-player",
            &["--dir", missing.to_str().unwrap()],
            "nothing-here",
        ),
        (
            "data-recorder",
            &["--port", "/a:o"],
            "--dir FOLDER is required",
        ),
        ("data-recorder", &["--dir", new], "no --port"),
        (
            "data-recorder",
            &["--dir", new, "--port", "a:o"],
            "invalid port name",
        ),
        (
            "data-recorder",
            &["--dir", new, "--port", "/a", "--image_format", "bmp"],
            "use ppm or png",
        ),
    ];
    for (bin, args, needle) in cases {
        let out = std::process::Command::new(crate::util::bin(bin))
            .args(args)
            .env("IOLITE_DOMAIN", &*d)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{bin} {args:?}: {err}");
        assert!(err.contains(needle), "{bin} {args:?}: {err}");
    }
    assert!(
        !tmp.path().join("new").exists(),
        "a refused start creates no folder"
    );
}

/// A stereo frame and the encoders in it, as a player sends them.
fn first_stereo_frame(d: &str, player: &str) -> (iolite_ports::Envelope, StereoHeader, Vec<u8>) {
    let domain = Domain::named(d).unwrap();
    let node = domain.node("stereo-reader").unwrap();
    let reader = SubscriberBuilder::<Stereo>::new(
        &node,
        PortName::new(&format!("{player}/stereo:o")).unwrap(),
    )
    .depth(4)
    .create()
    .unwrap();
    for _ in 0..8 {
        assert_eq!(rpc(d, &format!("{player}/rpc:i"), &["step"]), "[ok]");
        if let Some(m) = reader.receive(Some(Duration::from_secs(1))).unwrap() {
            return (m.envelope(), *m.header(), m.payload().to_vec());
        }
    }
    panic!("no stereo frame from {player}");
}

#[test]
fn stereo_and_cloud_ports_are_recorded_and_the_stereo_folder_replays() {
    let d = domain("recsc");
    let tmp = tempfile::tempdir().unwrap();
    let session = write_session(tmp.path(), 4);
    let rec = tmp.path().join("rec");
    let _player = Proc::start(
        "data-player",
        &d,
        &[
            "--name",
            "/pst",
            "--dir",
            session.to_str().unwrap(),
            "--autoplay",
            "false",
        ],
    );
    wait_for_port(&d, "/pst/rpc:i", WATCHDOG);
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("cloud-writer").unwrap();
    let clouds =
        iolite_ports::PublisherBuilder::<Cloud>::new(&node, PortName::new("/tc/cloud:o").unwrap())
            .initial_len(64)
            .create()
            .unwrap();
    let mut recorder = Proc::start(
        "data-recorder",
        &d,
        &[
            "--name",
            "/rsc",
            "--dir",
            rec.to_str().unwrap(),
            "--port",
            "/pst/stereo:o",
            "--port",
            "/tc/cloud:o",
        ],
    );
    wait_for_port(&d, "/rsc/rpc", WATCHDOG);
    eventually("the recorder to open both ports", WATCHDOG, || {
        rpc(&d, "/rsc/rpc", &["status"])
            .matches("recording")
            .count()
            == 2
    });
    std::thread::sleep(Duration::from_millis(100));
    assert_eq!(rpc(&d, "/pst/rpc:i", &["play"]), "[ok]");
    eventually("the playback to end", WATCHDOG, || {
        rpc(&d, "/pst/rpc:i", &["getStatus"]) == "stopped"
    });
    let cloud_points = |k: usize| -> Vec<PointXyzRgb> {
        (0..40)
            .map(|i| PointXyzRgb {
                x: -0.3 + 0.001 * i as f32,
                y: 0.01 * k as f32,
                z: 0.05,
                r: i as u8,
                g: 100,
                b: 200,
                pad: 0,
            })
            .collect()
    };
    for k in 0..2 {
        let mut header = CloudHeader {
            envelope: iolite_ports::Envelope {
                seq: 10 + k as u64,
                stamp: 1_700_000_001.0 + k as f64,
            },
            ..Default::default()
        };
        header.view.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        (
            header.view.fx,
            header.view.fy,
            header.view.cx,
            header.view.cy,
        ) = (257.3, 257.3, 160.0, 120.0);
        (header.view.width, header.view.height) = (320, 240);
        clouds.publish(header, &cloud_points(k)).unwrap();
    }
    let mut status = String::new();
    let start = std::time::Instant::now();
    while !(status.contains("/pst/stereo:o recording 4 0")
        && status.contains("/tc/cloud:o recording 2 0"))
    {
        assert!(
            start.elapsed() < WATCHDOG,
            "not everything was recorded: {status}"
        );
        std::thread::sleep(Duration::from_millis(25));
        status = rpc(&d, "/rsc/rpc", &["status"]);
    }
    assert!(
        recorder
            .terminate(WATCHDOG)
            .expect("the recorder stops")
            .success()
    );

    // The stereo port is four parts data-player pairs again: the same frames come out.
    let stereo_dir = rec.join("pst_stereo_o");
    let parts = Recording::open(&stereo_dir).unwrap();
    let names: Vec<&str> = parts.parts.iter().map(|p| p.name.as_str()).collect();
    assert_eq!(names, ["head", "left", "right", "torso"]);
    let d2 = domain("recsc2");
    let _again = Proc::start(
        "data-player",
        &d2,
        &[
            "--name",
            "/pst2",
            "--dir",
            stereo_dir.to_str().unwrap(),
            "--autoplay",
            "false",
        ],
    );
    wait_for_port(&d2, "/pst2/rpc:i", WATCHDOG);
    let (env, h, payload) = first_stereo_frame(&d2, "/pst2");
    let i = env.seq as usize;
    let t = 1_700_000_000.0 + i as f64 / 30.0;
    assert!((h.left.stamp - (t + 0.001)).abs() < 1e-6);
    assert!((h.right.stamp - (t + 0.003)).abs() < 1e-6);
    assert_eq!(h.head, head(i));
    assert_eq!(h.torso, [0.0, 1.0, 2.0 * i as f64]);
    let (l, r) = payload.split_at(h.left.byte_len());
    assert_eq!(l, frame(i, 0).data.as_slice());
    assert_eq!(r, frame(i, 1).data.as_slice());

    // Clouds are PLY files with their camera in a comment.
    let cloud_part = iolite_recording::Part::load(rec.join("tc_cloud_o"), "tc_cloud_o").unwrap();
    assert_eq!(cloud_part.kind(), PartKind::Cloud);
    assert_eq!(cloud_part.len(), 2);
    for k in 0..2 {
        let path = cloud_part.file_path(k).unwrap();
        let read = iolite_superquadric::read_cloud_file(&path).unwrap();
        let want = cloud_points(k);
        assert_eq!(read.points.len(), want.len());
        for (p, w) in read.points.iter().zip(&want) {
            assert!((p.x - f64::from(w.x)).abs() < 1e-7 && (p.y - f64::from(w.y)).abs() < 1e-7);
        }
        let text = String::from_utf8_lossy(&std::fs::read(&path).unwrap()[..400]).into_owned();
        assert!(text.contains("comment iolite camera_view"), "{text}");
        assert!(text.contains("257.3 257.3 160 120 320 240"), "{text}");
    }
    assert_eq!(cloud_part.entries[1].seq, 11);
    drop((clouds, node));
}

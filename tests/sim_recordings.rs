//! `iolite sim` writes a recording that data-player replays with its encoders, and
//! ground-truth disparity that agrees with the geometry of the table.

use std::process::Command;
use std::time::Duration;

use iolite_calib::{Rectification, Resolution, StereoIntrinsics};
use iolite_ports::{Domain, PortName, Stereo, SubscriberBuilder};
use iolite_recording::{FloatImage, Recording};
use iolite_robots::math::{Point3, Vector3};
use iolite_robots::{Head, Version};

use crate::util::{Proc, bin, domain, encoders, rpc, simulate, wait_for_port};

#[test]
fn sim_recording_replays_with_its_encoders_and_is_never_overwritten() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rec");
    simulate(&out, 3);
    let again = Command::new(bin("iolite"))
        .args(["sim", "--scene", "isolated", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!again.status.success(), "an existing folder is refused");
    let rec = Recording::open(&out).unwrap();
    assert_eq!(rec.parts.len(), 4);
    let d = domain("simplay");
    let _player = Proc::start(
        "data-player",
        &d,
        &[
            "--name",
            "/sp",
            "--dir",
            out.to_str().unwrap(),
            "--autoplay",
            "false",
        ],
    );
    wait_for_port(&d, "/sp/rpc:i", Duration::from_secs(20));
    let dom = Domain::named(&d).unwrap();
    let node = dom.node("sim-test").unwrap();
    let reader = SubscriberBuilder::<Stereo>::new(&node, PortName::new("/sp/stereo:o").unwrap())
        .depth(4)
        .create()
        .unwrap();
    let mut got = None;
    for _ in 0..3 {
        assert_eq!(rpc(&d, "/sp/rpc:i", &["step"]), "[ok]");
        if let Some(m) = reader.receive(Some(Duration::from_secs(1))).unwrap() {
            got = Some((m.envelope().seq as usize, *m.header()));
            break;
        }
    }
    let (i, h) = got.expect("a stereo frame from the simulated recording");
    let (torso, head) = encoders(&rec, i);
    assert_eq!(h.head, head);
    assert_eq!(h.torso, torso);
    assert_eq!((h.left.width, h.left.height), (320, 240));
}

#[test]
fn ground_truth_disparity_agrees_with_the_table_plane() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("rec");
    simulate(&out, 1);
    let rec = Recording::open(&out).unwrap();
    let (torso, head) = encoders(&rec, 0);
    // The rectified geometry, rebuilt from the recorded encoders alone.
    let eyes = Head::icub(Version::default())
        .unwrap()
        .eye_poses(&torso, &head)
        .unwrap();
    let cams = StereoIntrinsics::icub(Resolution::Qvga);
    let rect = Rectification::new(&eyes.0, &eyes.1, &cams.left, &cams.right).unwrap();
    let gt = FloatImage::read_pfm(&out.join("ground_truth/00000_disparity.pfm")).unwrap();
    assert_eq!((gt.width, gt.height), (320, 240));
    // The table of the isolated scene: z = -0.15, x in [-0.72, -0.12], y in [-0.5, 0.5].
    let (mut table, mut equal, mut behind) = (0, 0, 0);
    for v in 0..240_usize {
        for u in 0..320_usize {
            let ray = rect
                .intrinsics
                .back_project(u as f64, v as f64, 1.0)
                .unwrap();
            let dir: Vector3 = rect.left.rotation * ray.coords;
            let o = rect.left.translation.vector;
            if dir.z >= -1e-9 {
                continue;
            }
            let t = (-0.15 - o.z) / dir.z;
            let p = Point3::from(o + t * dir);
            if !(-0.72..=-0.12).contains(&p.x) || !(-0.5..=0.5).contains(&p.y) {
                continue;
            }
            let expected = rect.disparity_at_depth(t) as f32; // t is the depth: ray z is 1
            let got = gt.data[v * 320 + u];
            table += 1;
            if (got - expected).abs() < 0.05 {
                equal += 1;
            } else if got < expected - 0.05 {
                behind += 1;
            }
        }
    }
    assert!(
        table > 30_000,
        "the table fills most of the view ({table} pixels)"
    );
    assert_eq!(behind, 0, "nothing is seen behind the table");
    assert!(
        equal as f64 > 0.8 * table as f64,
        "{equal} of {table} table pixels match; the rest are objects in front"
    );
}

#[test]
fn graspa_layouts_render_their_objects() {
    let tmp = tempfile::tempdir().unwrap();
    for n in 0..3 {
        let out = tmp.path().join(format!("layout{n}"));
        let st = Command::new(bin("iolite"))
            .args([
                "sim",
                "--graspa-layout",
                &n.to_string(),
                "--frames",
                "1",
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "layout {n}: {}",
            String::from_utf8_lossy(&st.stderr)
        );
        let labels = image::open(out.join("ground_truth/00000_labels.png"))
            .unwrap()
            .to_luma8();
        let mut seen: Vec<u8> = labels.pixels().map(|p| p.0[0]).filter(|l| *l > 0).collect();
        seen.sort_unstable();
        seen.dedup();
        assert!(seen.len() >= 3, "layout {n}: objects in view {seen:?}");
        let objects = std::fs::read_to_string(out.join("ground_truth/objects.ron")).unwrap();
        assert!(
            objects.contains("mustard_bottle"),
            "every layout has the mustard bottle"
        );
    }
    let bad = Command::new(bin("iolite"))
        .args(["sim", "--graspa-layout", "7", "--out"])
        .arg(tmp.path().join("x"))
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("layouts 0, 1 and 2"));
}

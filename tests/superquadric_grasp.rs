//! find-superquadric and cardinal-points-grasp across processes: the original's RPC words,
//! a cloud port, malformed requests, and `iolite plan-grasp` / `iolite fit-superquadric` on a
//! simulated scene whose objects are known.

use std::path::Path;
use std::time::Duration;

use iolite_ports::{
    BottleText, Cloud, CloudHeader, Domain, PointXyzRgb, PortName, PublisherBuilder,
    SubscriberBuilder,
};
use iolite_superquadric::{Superquadric, synthetic};
use nalgebra::{Point3, Vector3};

use crate::util::{Proc, domain, eventually, iolite, rpc, simulate_scene, wait_for_port};

/// A partial view of a 6 x 8 x 10 cm box standing on the table at z = -0.15, as dense as
/// sfm's clouds of such an object (about 2000 points).
fn box_cloud(n: usize) -> (Superquadric, Vec<Point3<f64>>) {
    let truth = Superquadric::upright(
        Vector3::new(-0.33, 0.1, -0.1),
        0.3,
        [0.03, 0.04, 0.05],
        0.2,
        0.2,
    );
    let cloud = synthetic::partial_cloud(&truth, n, 0.001, 0.0, 5, Point3::new(0.0, 0.0, 0.3));
    (truth, cloud)
}

fn numbers(reply: &str) -> Vec<f64> {
    reply
        .split_whitespace()
        .map(|w| {
            w.parse()
                .unwrap_or_else(|_| panic!("not a number {w:?} in {reply:?}"))
        })
        .collect()
}

#[test]
fn find_superquadric_answers_clouds_files_and_bad_requests() {
    let d = domain("fsqrpc");
    let _m = Proc::start(
        "find-superquadric",
        &d,
        &["--name", "/fsq", "--table_height", "-0.15"],
    );
    wait_for_port(&d, "/fsq/points:rpc", Duration::from_secs(15));
    let (truth, cloud) = box_cloud(2000);
    let text: Vec<String> = cloud
        .iter()
        .map(|p| format!("({} {} {})", p.x, p.y, p.z))
        .collect();
    let reply = rpc(&d, "/fsq/points:rpc", &["fit", &text.join(" ")]);
    let v = numbers(&reply);
    assert_eq!(v.len(), 9, "{reply}");
    let centre = Vector3::new(v[0], v[1], v[2]);
    assert!((centre - truth.centre).norm() < 0.01, "{reply}");
    assert!(
        v[2] - v[6] >= -0.15 - 1e-6,
        "the bottom is under the table: {reply}"
    );
    // The bare form, a Bottle of points, is the original's request.
    assert_eq!(
        numbers(&rpc(&d, "/fsq/points:rpc", &[&text.join(" ")])).len(),
        9
    );
    assert!(rpc(&d, "/fsq/points:rpc", &["stats"]).starts_with("[ack] (residual"));
    let file =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/clouds/icub/box.xyzrgb");
    assert!(
        file.exists(),
        "{} is missing: the tests need ../shared/data",
        file.display()
    );
    assert_eq!(
        numbers(&rpc(
            &d,
            "/fsq/points:rpc",
            &["fit_file", file.to_str().unwrap()]
        ))
        .len(),
        9
    );
    for (words, needle) in [
        (vec!["fit", "(1 2)"], "3 to 7 numbers"),
        (vec!["fit", "(0 0 0) (0 0 0.001) (0 0.001 0)"], "need 15"),
        (vec!["fit_file", "/no/such/cloud.xyz"], "/no/such/cloud.xyz"),
        (vec!["set", "random-sample", "2"], "random-sample"),
        (vec!["set", "colour", "red"], "unknown key"),
    ] {
        let r = rpc(&d, "/fsq/points:rpc", &words);
        assert!(
            r.starts_with("[nack]") && r.contains(needle),
            "{words:?}: {r}"
        );
    }
    assert_eq!(
        rpc(&d, "/fsq/points:rpc", &["set", "table", "none"]),
        "[ack]"
    );
    assert_eq!(rpc(&d, "/fsq/points:rpc", &["get", "table"]), "[ack] none");
}

#[test]
fn find_superquadric_fits_every_cloud_on_its_port() {
    let d = domain("fsqport");
    let _m = Proc::start(
        "find-superquadric",
        &d,
        &[
            "--name",
            "/fsqp",
            "--cloud",
            "/objects/cloud:o",
            "--table_height",
            "-0.15",
        ],
    );
    wait_for_port(&d, "/fsqp/points:rpc", Duration::from_secs(15));
    let node = Domain::named(&d).unwrap().node("fsqtest").unwrap();
    let publisher =
        PublisherBuilder::<Cloud>::new(&node, PortName::new("/objects/cloud:o").unwrap())
            .create()
            .unwrap();
    let reader =
        SubscriberBuilder::<BottleText>::new(&node, PortName::new("/fsqp/superquadric:o").unwrap())
            .depth(4)
            .create()
            .unwrap();
    let (truth, cloud) = box_cloud(2000);
    let points: Vec<PointXyzRgb> = cloud
        .iter()
        .map(|p| PointXyzRgb {
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            ..PointXyzRgb::default()
        })
        .collect();
    let mut header = CloudHeader::default();
    header.envelope.seq = 41;
    let mut got = None;
    eventually(
        "a superquadric for the published cloud",
        Duration::from_secs(20),
        || {
            publisher.publish(header, &points).unwrap();
            std::thread::sleep(Duration::from_millis(100));
            if let Some(m) = reader.try_receive().unwrap() {
                got = Some((
                    m.envelope().seq,
                    String::from_utf8_lossy(m.payload()).into_owned(),
                ));
            }
            got.is_some()
        },
    );
    let (seq, text) = got.unwrap();
    assert_eq!(seq, 41, "the superquadric keeps the cloud's envelope");
    let v = numbers(&text);
    assert!(
        (Vector3::new(v[0], v[1], v[2]) - truth.centre).norm() < 0.01,
        "{text}"
    );
}

#[test]
fn cardinal_points_grasp_ranks_both_hands_and_refuses_what_it_cannot_do() {
    let d = domain("cpgrpc");
    let _m = Proc::start("cardinal-points-grasp", &d, &["--name", "/gp"]);
    wait_for_port(&d, "/gp/cmd:rpc", Duration::from_secs(15));
    // A can 6 cm wide on the table, right of the robot, then left of it.
    let right = rpc(
        &d,
        "/gp/cmd:rpc",
        &["get_grasp_pose", "-0.3 0.12 -0.1 0 0.03 0.03 0.05 0.2 1.0"],
    );
    assert!(right.starts_with("[ack] right ("), "{right}");
    assert!(
        right.contains("(pos_err") && right.contains("(q ("),
        "{right}"
    );
    let left = rpc(
        &d,
        "/gp/cmd:rpc",
        &["grasp_pose", "-0.3 -0.12 -0.1 0 0.03 0.03 0.05 0.2 1.0"],
    );
    assert_eq!(left, "[ack] left");
    let forced = rpc(
        &d,
        "/gp/cmd:rpc",
        &[
            "grasp_pose",
            "-0.3 0.12 -0.1 0 0.03 0.03 0.05 0.2 1.0",
            "left",
        ],
    );
    assert_eq!(forced, "[ack] left");
    let ranked = rpc(
        &d,
        "/gp/cmd:rpc",
        &[
            "get_ranked_grasps",
            "(-0.3 0.12 -0.1 0 0.03 0.03 0.05 0.2 1.0)",
        ],
    );
    assert!(
        ranked.starts_with("[ack] ((right") || ranked.starts_with("[ack] ((left"),
        "{ranked}"
    );
    let raw = rpc(
        &d,
        "/gp/cmd:rpc",
        &[
            "get_raw_grasp_poses",
            "-0.3 0.12 -0.1 0 0.03 0.03 0.05 0.2 1.0",
            "right",
        ],
    );
    assert_eq!(raw.matches('(').count(), 25, "24 poses in one list: {raw}");
    for (words, needle) in [
        (
            vec!["get_grasp_pose", "-1.3 0.0 -0.1 0 0.03 0.03 0.05 0.2 1.0"],
            "unreachable",
        ),
        (
            vec!["get_grasp_pose", "-0.3 0.1 -0.05 0 0.15 0.15 0.1 0.2 0.2"],
            "too wide",
        ),
        (vec!["get_grasp_pose", "-0.3 0.1"], "9 or 12"),
        (vec!["grasp_pose", "mustard", "right"], "iol-manager"),
        (vec!["grasp", "mustard", "right"], "actionsRenderingEngine"),
        (vec!["set", "w", "2"], "set w"),
    ] {
        let r = rpc(&d, "/gp/cmd:rpc", &words);
        assert!(
            r.starts_with("[nack]") && r.contains(needle),
            "{words:?}: {r}"
        );
    }
    assert_eq!(
        rpc(&d, "/gp/cmd:rpc", &["set", "table", "-0.16"]),
        "[ack] -0.16"
    );
    assert_eq!(rpc(&d, "/gp/cmd:rpc", &["halt"]), "[ack]");
    assert!(
        rpc(
            &d,
            "/gp/cmd:rpc",
            &["grasp_pose", "-0.3 0.12 -0.1 0 0.03 0.03 0.05 0.2 1.0"]
        )
        .contains("halted")
    );
    assert_eq!(rpc(&d, "/gp/cmd:rpc", &["restart"]), "[ack]");
    assert!(
        rpc(
            &d,
            "/gp/cmd:rpc",
            &["grasp_pose", "-0.3 0.12 -0.1 0 0.03 0.03 0.05 0.2 1.0"]
        )
        .starts_with("[ack]")
    );
}

#[test]
fn plan_grasp_recovers_the_simulated_objects_and_grasps_them() {
    let d = domain("plangrasp");
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("isolated");
    simulate_scene(&rec, "isolated", 1);
    let out = tmp.path().join("grasps");
    let run = iolite(
        &d,
        &[
            "plan-grasp",
            "--recording",
            rec.to_str().unwrap(),
            "--labels",
            "truth",
            "--out",
            out.to_str().unwrap(),
            "--json",
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let text = String::from_utf8_lossy(&run.stdout);
    let json: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    let objects = json["objects"].as_array().unwrap();
    assert_eq!(objects.len(), 5, "{json}");
    // The scene's superquadric objects: (name, centre, semi-axes).
    let known = [
        ("box", [-0.36, -0.16, -0.105], [0.03, 0.025, 0.045]),
        ("cylinder", [-0.42, -0.05, -0.10], [0.025, 0.025, 0.05]),
    ];
    for o in objects {
        let name = o["name"].as_str().unwrap();
        assert!(o["grasp"].is_object(), "{name} has no grasp: {o}");
        assert!(o["grasp"]["pos_err"].as_f64().unwrap() < 0.01, "{o}");
        let sq = &o["superquadric"];
        let bottom = sq["center"][2].as_f64().unwrap() - sq["size"][2].as_f64().unwrap();
        assert!(
            bottom >= -0.15 - 0.005,
            "{name} goes through the table: {o}"
        );
        if let Some((_, centre, size)) = known.iter().find(|(n, ..)| *n == name) {
            let c: Vec<f64> = (0..3).map(|k| sq["center"][k].as_f64().unwrap()).collect();
            let err = ((c[0] - centre[0]).powi(2)
                + (c[1] - centre[1]).powi(2)
                + (c[2] - centre[2]).powi(2))
            .sqrt();
            assert!(err < 0.015, "{name}: centre {c:?}, truth {centre:?}");
            let height = sq["size"][2].as_f64().unwrap();
            assert!(
                (height - size[2]).abs() < 0.01,
                "{name}: height {height}, truth {}",
                size[2]
            );
        }
    }
    for file in ["grasps.png", "cloud.ply", "object-1.ply"] {
        assert!(out.join(file).exists(), "{file} missing");
    }
    // The PLY it wrote is a cloud fit-superquadric reads back.
    let fit = iolite(
        &d,
        &[
            "fit-superquadric",
            "--cloud",
            out.join("object-2.ply").to_str().unwrap(),
            "--table",
            "-0.15",
            "--json",
        ],
    );
    assert!(
        fit.status.success(),
        "{}",
        String::from_utf8_lossy(&fit.stderr)
    );
    let j: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&fit.stdout).trim()).unwrap();
    for key in [
        "center",
        "yaw_deg",
        "size",
        "eps",
        "residual",
        "points_used",
        "time_ms",
    ] {
        assert!(!j[key].is_null(), "{key} missing: {j}");
    }
    // The 6D-pose fit of the same cloud answers its orientation and the 12-number reply.
    let posed = iolite(
        &d,
        &[
            "fit-superquadric",
            "--cloud",
            out.join("object-2.ply").to_str().unwrap(),
            "--posed",
            "--json",
        ],
    );
    assert!(
        posed.status.success(),
        "{}",
        String::from_utf8_lossy(&posed.stderr)
    );
    let j: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&posed.stdout).trim()).unwrap();
    assert_eq!(j["orientation"].as_array().map(Vec::len), Some(4), "{j}");
    assert_eq!(
        j["reply"].as_str().unwrap().split_whitespace().count(),
        12,
        "{j}"
    );
    // A folder that holds something is never written into.
    let again = iolite(
        &d,
        &[
            "plan-grasp",
            "--recording",
            rec.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
    );
    assert!(!again.status.success());
}

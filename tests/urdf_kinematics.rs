//! iolite's kinematics of real robots' URDFs (icub-models) against iDynTree's, both from PyPI
//! in the repo's `.venv` (`scripts/python/setup-venv.sh`; the tests fail, not skip, without
//! it): forward kinematics of both arms and the neck on random postures within the URDF's
//! limits, robots found by name as a user names them, and `iolite ik --urdf ROBOT` solutions
//! put through iDynTree's forward kinematics.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Duration;

use iolite_robots::math::{Pose, pose_to_wire};
use iolite_robots::urdf::ROOT_LINK;
use iolite_robots::{Chain, Kinematics, Part, chain_from_urdf_file, find_robot_urdf};
use nalgebra::Matrix4;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde_json::{Value, json};

use crate::util::{
    Proc, bin, domain, output_within, python, reply_group, repo, rpc, wait_for_port,
};

/// icub-models robots of the two generations iCub labs run (2.5, 2.7 and real robots).
const ROBOTS: [&str; 5] = [
    "iCubGenova04",
    "iCubGenova02",
    "iCubGazeboV2_5",
    "iCubGazeboV2_7",
    "iCubGenova11",
];

/// The folder of icub-models robots in the repo's `.venv`.
fn models_folder() -> PathBuf {
    python();
    let folder = repo().join(".venv/share/iCub/robots");
    assert!(
        folder.is_dir(),
        "{} is missing: icub-models is not installed in .venv",
        folder.display()
    );
    folder
}

/// iDynTree's pose of `tip` in `root_link` for each posture of the named joints, and the
/// URDF file icub-models gave it for `robot`.
fn idyntree_fk(
    robot: &str,
    tip: &str,
    joints: &[String],
    postures: &[Vec<f64>],
) -> (PathBuf, Vec<Matrix4<f64>>) {
    let request = json!({
        "robot": robot, "root": ROOT_LINK, "tip": tip, "joints": joints, "postures": postures,
    });
    let mut cmd = Command::new(python());
    cmd.arg(repo().join("scripts/python/idyntree_fk.py"));
    let out = output_within(
        cmd,
        request.to_string().as_bytes(),
        Duration::from_secs(120),
    );
    assert!(
        out.status.success(),
        "idyntree_fk.py failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let reply: Value = serde_json::from_slice(&out.stdout).expect("idyntree_fk.py prints JSON");
    let poses = reply["poses"]
        .as_array()
        .expect("poses")
        .iter()
        .map(|m| {
            let rows: Vec<Vec<f64>> = serde_json::from_value(m.clone()).expect("a 4x4 matrix");
            Matrix4::from_fn(|r, c| rows[r][c])
        })
        .collect();
    (PathBuf::from(reply["urdf"].as_str().expect("urdf")), poses)
}

/// The largest position (m) and rotation-matrix entry differences between two poses.
fn gaps(ours: &Pose, theirs: &Matrix4<f64>) -> (f64, f64) {
    let m = ours.to_homogeneous();
    let position = (m.fixed_view::<3, 1>(0, 3) - theirs.fixed_view::<3, 1>(0, 3)).norm();
    let rotation = (m.fixed_view::<3, 3>(0, 0) - theirs.fixed_view::<3, 3>(0, 0)).amax();
    (position, rotation)
}

fn names(chain: &Chain) -> Vec<String> {
    chain.joints().iter().map(|j| j.name.clone()).collect()
}

fn same_file(a: &Path, b: &Path) -> bool {
    a.canonicalize().ok() == b.canonicalize().ok()
}

#[test]
fn iolite_fk_of_icub_models_robots_equals_idyntree() {
    let folder = models_folder();
    let mut rng = StdRng::seed_from_u64(11);
    for robot in ROBOTS {
        let path =
            find_robot_urdf(robot, std::slice::from_ref(&folder)).unwrap_or_else(|e| panic!("{e}"));
        let model = Kinematics::new("v2".parse().unwrap(), Some(path.to_str().unwrap())).unwrap();
        let neck = chain_from_urdf_file(&path, ROOT_LINK, "head").unwrap();
        let chains = [
            ("r_hand_dh_frame", model.arm(Part::RightArm).unwrap()),
            ("l_hand_dh_frame", model.arm(Part::LeftArm).unwrap()),
            ("head", neck),
        ];
        for (tip, chain) in chains {
            let postures: Vec<Vec<f64>> = (0..40)
                .map(|_| chain.sample(|| rng.random::<f64>()))
                .collect();
            let (theirs_file, theirs) = idyntree_fk(robot, tip, &names(&chain), &postures);
            assert!(
                same_file(&theirs_file, &path),
                "{robot}: iolite found {}, icub-models says {}",
                path.display(),
                theirs_file.display()
            );
            for (q, m) in postures.iter().zip(&theirs) {
                let (dp, dr) = gaps(&chain.fk(q).unwrap(), m);
                assert!(
                    dp < 1e-9 && dr < 1e-9,
                    "{robot} {tip} at {q:?}: {dp:e} m, {dr:e} apart from iDynTree"
                );
            }
        }
    }
}

#[test]
fn the_limits_of_a_urdf_robot_are_its_own() {
    let path = find_robot_urdf("iCubGenova04", &[models_folder()]).unwrap();
    let urdf = Kinematics::new("v2".parse().unwrap(), Some(path.to_str().unwrap())).unwrap();
    let dh = Kinematics::dh("v2".parse().unwrap());
    let degrees = |model: &Kinematics, name: &str| {
        let arm = model.arm(Part::RightArm).unwrap();
        let j = arm
            .joints()
            .iter()
            .find(|j| j.name == name)
            .unwrap()
            .clone();
        (j.min.to_degrees().round(), j.max.to_degrees().round())
    };
    // ../shared/reference/urdf-vs-dh.md: iKin v2 lets the shoulder yaw reach 100 deg and the
    // elbow fold to 5.5; the real robot's URDF says 80 and 15.
    assert_eq!(degrees(&dh, "r_shoulder_yaw").1, 100.0);
    assert_eq!(degrees(&urdf, "r_shoulder_yaw").1, 80.0);
    assert_eq!(degrees(&urdf, "r_elbow").0, 15.0);
}

#[test]
fn iolite_ik_on_a_robot_named_by_the_user_is_right_by_idyntree() {
    let folder = models_folder();
    let path = find_robot_urdf("iCubGenova04", std::slice::from_ref(&folder)).unwrap();
    let chain = Kinematics::new("v2".parse().unwrap(), Some(path.to_str().unwrap()))
        .unwrap()
        .arm(Part::RightArm)
        .unwrap();
    // Reachable targets: the poses of random postures.
    let mut rng = StdRng::seed_from_u64(5);
    let targets: Vec<Pose> = (0..60)
        .map(|_| chain.fk(&chain.sample(|| rng.random::<f64>())).unwrap())
        .collect();
    let batch: String = targets
        .iter()
        .map(|p| {
            let w = pose_to_wire(p);
            format!("{}\n", w.map(|v| v.to_string()).join(" "))
        })
        .collect();
    // The user's way: a robot name, the models folder in the environment.
    let mut cmd = Command::new(bin("iolite"));
    cmd.args(["ik", "--urdf", "iCubGenova04", "--batch", "-"])
        .env("IOLITE_ROBOT_MODELS", &folder);
    let out = output_within(cmd, batch.as_bytes(), Duration::from_secs(120));
    assert!(
        out.status.success(),
        "iolite ik failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let answers: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect();
    assert_eq!(answers.len(), targets.len());
    let solved: Vec<(usize, Vec<f64>)> = answers
        .iter()
        .enumerate()
        .filter(|(_, a)| a["ok"] == true)
        .map(|(i, a)| {
            let q: Vec<f64> = serde_json::from_value(a["q_deg"].clone()).unwrap();
            (i, q.iter().map(|d| d.to_radians()).collect())
        })
        .collect();
    assert!(
        solved.len() * 100 >= targets.len() * 98,
        "solved {} of {}",
        solved.len(),
        targets.len()
    );
    let postures: Vec<Vec<f64>> = solved.iter().map(|(_, q)| q.clone()).collect();
    let (_, reached) = idyntree_fk("iCubGenova04", "r_hand_dh_frame", &names(&chain), &postures);
    for ((i, q), m) in solved.iter().zip(&reached) {
        assert!(
            chain.within_limits(q, 1e-6),
            "target {i}: outside the URDF's limits"
        );
        let (dp, dr) = gaps(&targets[*i], m);
        // iolite's tolerances: 1e-4 m and 1e-3 rad (a rotation-matrix entry moves less).
        assert!(
            dp < 1.01e-4 && dr < 1.01e-3,
            "target {i}: iDynTree puts the hand {dp} m, {dr} away"
        );
    }
}

/// `name` started in the domain `d` with `args`, icub-models' folder in its environment.
fn module_with_models(name: &str, d: &str, args: &[&str], folder: &Path) -> Command {
    let mut cmd = Command::new(bin(name));
    cmd.args(args)
        .env("IOLITE_DOMAIN", d)
        .env("IOLITE_ROBOT_MODELS", folder)
        .env("RUST_LOG", "info");
    cmd
}

#[test]
fn every_module_with_a_kinematic_model_takes_the_robots_urdf() {
    let folder = models_folder();
    let path = find_robot_urdf("iCubGenova04", std::slice::from_ref(&folder)).unwrap();
    let d = domain("urdfmod");
    let file = path.to_str().unwrap();
    let _solver = Proc::spawn(module_with_models(
        "cartesian-solver",
        &d,
        &["--name", "/cs", "--urdf", file],
        &folder,
    ));
    let by_name = ["--urdf", "iCubGenova04"];
    let started = [
        ("gaze-ctrl", "/gz", "/gz/rpc"),
        ("sfm", "/sf", "/sf/rpc"),
        ("cardinal-points-grasp", "/gp", "/gp/cmd:rpc"),
    ]
    .map(|(module, name, port)| {
        let args = [&["--name", name][..], &by_name[..]].concat();
        (
            Proc::spawn(module_with_models(module, &d, &args, &folder)),
            port,
        )
    });
    wait_for_port(&d, "/cs/rpc", Duration::from_secs(20));
    for (_, port) in &started {
        wait_for_port(&d, port, Duration::from_secs(20));
    }
    // The elbow's range is the URDF's (15..106 deg on this robot; iKin v2: 5.5..106).
    let lim = rpc(&d, "/cs/rpc", &["get lim 6"]);
    let lim: Vec<f64> = lim
        .trim_start_matches("[ack]")
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        (lim[0] - 15.0).abs() < 1e-9 && (lim[1] - 106.0).abs() < 1e-9,
        "{lim:?}"
    );
    // The solver's answer, put through iDynTree: the hand is where the solver says.
    let reply = rpc(
        &d,
        "/cs/rpc",
        &["ask ([xd] (-0.3 0.15 0.05 0.0 0.0 1.0 3.14)) ([pose] [xyz])"],
    );
    let b = iolite_ports::Bottle::parse(&reply).unwrap();
    assert!(b.get(0).unwrap().is_word("ack"), "{reply}");
    let (x, q_deg) = (reply_group(&b, "x"), reply_group(&b, "q"));
    let chain = Kinematics::new("v2".parse().unwrap(), Some(file))
        .unwrap()
        .arm(Part::RightArm)
        .unwrap();
    let q: Vec<f64> = q_deg.iter().map(|v| v.to_radians()).collect();
    let (_, reached) = idyntree_fk("iCubGenova04", "r_hand_dh_frame", &names(&chain), &[q]);
    let at = reached[0].fixed_view::<3, 1>(0, 3).into_owned();
    let said = nalgebra::Vector3::new(x[0], x[1], x[2]);
    assert!(
        (at - said).norm() < 1e-5,
        "iDynTree: {at:?}, solver: {said:?}"
    );

    // A robot that is not there: the module stops and says why.
    let cmd = module_with_models(
        "cartesian-solver",
        &d,
        &["--name", "/cs2", "--urdf", "iCubNowhere01"],
        &folder,
    );
    let out = output_within(cmd, b"", Duration::from_secs(20));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("no URDF for the robot \"iCubNowhere01\""),
        "{err}"
    );
}

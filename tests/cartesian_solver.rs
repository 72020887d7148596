//! the cartesian-solver module (askForPose in iKin's wire form) and `iolite ik`.

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::Duration;

use iolite_ports::{Bottle, Value};
use iolite_robots::{Part, Version, icub_chain};

use crate::util::{Proc, bin, domain, reply_group as group, rpc, wait_for_port};

const WATCHDOG: Duration = Duration::from_secs(20);

/// `x y z ax ay az theta` of the right palm at joints `q_deg`.
fn palm(q_deg: &[f64; 10]) -> [f64; 7] {
    let chain = icub_chain(Part::RightArm, Version::default()).unwrap();
    let q: Vec<f64> = q_deg.iter().map(|d| d.to_radians()).collect();
    let p = chain.fk(&q).unwrap();
    let (axis, angle) = p.rotation.axis_angle().unwrap();
    let t = p.translation.vector;
    [t.x, t.y, t.z, axis.x, axis.y, axis.z, angle]
}

fn words(v: &[f64]) -> String {
    v.iter()
        .map(|x| format!("{x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn ask_for_pose_in_ikins_wire_form() {
    let d = domain("solver");
    let _solver = Proc::start(
        "cartesian-solver",
        &d,
        &["--part", "right_arm", "--name", "/cs"],
    );
    wait_for_port(&d, "/cs/rpc", WATCHDOG);
    let goal = palm(&[0.0, 0.0, 0.0, -45.0, 35.0, 10.0, 70.0, -10.0, -15.0, 5.0]);
    let reply = rpc(
        &d,
        "/cs/rpc",
        &[&format!("[ask] ([xd] ({})) ([pose] [full])", words(&goal))],
    );
    let b = Bottle::parse(&reply).unwrap();
    assert!(b.get(0).unwrap().is_word("ack"), "{reply}");
    let x = group(&b, "x");
    let q = group(&b, "q");
    assert_eq!(q.len(), 10);
    assert!(
        q[..3].iter().all(|v| *v == 0.0),
        "torso blocked by the default dof: {q:?}"
    );
    let err =
        ((x[0] - goal[0]).powi(2) + (x[1] - goal[1]).powi(2) + (x[2] - goal[2]).powi(2)).sqrt();
    assert!(err <= 1e-4, "position error {err}");
    let reached = palm(&q.clone().try_into().unwrap());
    for (a, b) in reached.iter().zip(&x).take(3) {
        assert!(
            (a - b).abs() < 1e-6,
            "x is the FK of q: {reached:?} vs {x:?}"
        );
    }

    // Release the torso, then ask a batch: a reachable and an unreachable pose, in order.
    assert_eq!(
        rpc(&d, "/cs/rpc", &["set dof (1 1 1 1 1 1 1 1 1 1)"]),
        "[ack] (1 1 1 1 1 1 1 1 1 1)"
    );
    let far = [-1.5, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let reply = rpc(
        &d,
        "/cs/rpc",
        &[&format!(
            "ask (batch (({}) ({})))",
            words(&goal),
            words(&far)
        )],
    );
    let b = Bottle::parse(&reply).unwrap();
    let items = b
        .get(1)
        .and_then(Value::as_list)
        .expect("a list of answers");
    assert_eq!(items.len(), 2);
    let ok: Vec<i64> = items
        .iter()
        .map(|i| i.as_list().unwrap().get(0).unwrap().as_int().unwrap())
        .collect();
    assert_eq!(ok, [1, 0], "{reply}");
    let far_err = items
        .get(1)
        .unwrap()
        .as_list()
        .unwrap()
        .get(1)
        .unwrap()
        .as_float()
        .unwrap();
    assert!(far_err > 0.9, "the closest pose is still far: {far_err}");

    assert_eq!(rpc(&d, "/cs/rpc", &["get lim 6"]), "[ack] 5.5 106.0");
    for bad in [
        "ask ([xd] (1 2 3))",
        "ask ([xd] (nan 0 0 0 0 1 0))",
        "set dof (1 1)",
        "get lim 42",
        "ask",
    ] {
        assert!(rpc(&d, "/cs/rpc", &[bad]).starts_with("[nack]"), "{bad}");
    }
}

#[test]
fn ik_command_single_and_batch() {
    let goal = palm(&[10.0, -5.0, 15.0, -30.0, 40.0, 20.0, 50.0, 10.0, -10.0, 5.0]);
    let pose: Vec<String> = goal.iter().map(|v| v.to_string()).collect();
    let mut args = vec![
        "ik".to_owned(),
        "--arm".into(),
        "right".into(),
        "--pose".into(),
    ];
    args.extend(pose.iter().cloned());
    let out = Command::new(bin("iolite")).args(&args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("reached"));

    let mut child = Command::new(bin("iolite"))
        .args(["ik", "--arm", "right", "--batch", "-"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let input = format!(
        "{}\n-1.5 0 0 0 0 1 0\n1 2 three\n{}\n",
        pose.join(" "),
        pose.join(" ")
    );
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "a malformed line gives exit code 2"
    );
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 4, "one object per target line, in order");
    assert_eq!(lines[0]["ok"], true);
    assert_eq!(lines[0]["q_deg"].as_array().unwrap().len(), 10);
    assert!(lines[0]["pos_err"].as_f64().unwrap() <= 1e-4);
    assert_eq!(lines[1]["ok"], false);
    assert!(lines[1]["pos_err"].as_f64().unwrap() > 0.9);
    assert!(lines[2]["error"].as_str().unwrap().contains("line 3"));
    assert_eq!(lines[3]["ok"], true);
}

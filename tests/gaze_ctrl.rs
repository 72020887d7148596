//! the gaze-ctrl module answers iKinGazeCtrl's queries from live encoders.

use std::time::Duration;

use iolite_ports::Bottle;

use crate::util::{Proc, domain, eventually, rpc, wait_for_port};

const WATCHDOG: Duration = Duration::from_secs(20);

/// The numbers of the first list in a reply such as `[ack] (1.0 2.0 3.0)`.
fn numbers(reply: &str) -> Vec<f64> {
    let b = Bottle::parse(reply).unwrap_or_else(|e| panic!("{reply}: {e}"));
    assert!(b.get(0).is_some_and(|v| v.is_word("ack")), "{reply}");
    b.get(1)
        .and_then(|v| v.as_list())
        .expect("a list")
        .iter()
        .map(|v| v.as_float().unwrap())
        .collect()
}

#[test]
fn gaze_ctrl_projects_triangulates_and_fixates() {
    let d = domain("gaze");
    let _gaze = Proc::start(
        "gaze-ctrl",
        &d,
        &[
            "--name",
            "/g",
            "--head",
            "/tg/head:o",
            "--torso",
            "/tg/torso:o",
        ],
    );
    wait_for_port(&d, "/g/rpc", WATCHDOG);
    let r = rpc(&d, "/g/rpc", &["get", "pose", "left"]);
    assert!(
        r.starts_with("[nack]") && r.contains("no head encoders"),
        "{r}"
    );

    let mut head = Proc::start("iolite", &d, &["port", "write", "/tg/head:o"]);
    let mut torso = Proc::start("iolite", &d, &["port", "write", "/tg/torso:o"]);
    eventually("the encoders to arrive", WATCHDOG, || {
        head.send_line("0 0 0 0 0 10");
        torso.send_line("0 0 0");
        rpc(&d, "/g/rpc", &["get", "fixation"]).starts_with("[ack]")
    });
    // 10 deg of vergence: the fixation point is straight ahead, 0.034 / tan(5 deg) from the eyes.
    let f = numbers(&rpc(&d, "/g/rpc", &["get", "fixation"]));
    let l = numbers(&rpc(&d, "/g/rpc", &["get", "pose", "left"]));
    let dist = ((f[0] - l[0]).powi(2) + (f[1] - l[1]).powi(2) + (f[2] - l[2]).powi(2)).sqrt();
    let expected = (0.034_f64.powi(2) + (0.034 / 5.0_f64.to_radians().tan()).powi(2)).sqrt();
    assert!((dist - expected).abs() < 1e-6, "{dist} vs {expected}");
    assert!(f[1].abs() < 1e-9, "centred: {f:?}");

    // A point seen by both cameras: project it, then triangulate it back.
    let p = "-0.35 0.05 0.02";
    let uvl = numbers(&rpc(&d, "/g/rpc", &["get", "2D", &format!("(left {p})")]));
    let uvr = numbers(&rpc(&d, "/g/rpc", &["get", "2D", &format!("(right {p})")]));
    let pixels = format!("({} {} {} {})", uvl[0], uvl[1], uvr[0], uvr[1]);
    let x = numbers(&rpc(&d, "/g/rpc", &["get", "3D", "stereo", &pixels]));
    for (a, b) in x.iter().zip([-0.35, 0.05, 0.02]) {
        assert!((a - b).abs() < 1e-9, "{x:?}");
    }
    // Mono back-projection at a depth, and projection of the result, meet at the same pixel.
    let m = numbers(&rpc(
        &d,
        "/g/rpc",
        &["get", "3D", "mono", "(left 100 80 0.4)"],
    ));
    let back = numbers(&rpc(
        &d,
        "/g/rpc",
        &["get", "2D", &format!("(left {} {} {})", m[0], m[1], m[2])],
    ));
    assert!(
        (back[0] - 100.0).abs() < 1e-6 && (back[1] - 80.0).abs() < 1e-6,
        "{back:?}"
    );

    // Angles that fixate a table point, and a point it cannot fixate.
    let s = rpc(&d, "/g/rpc", &["solve", "3D", "(-0.35 0.1 0.0)"]);
    assert!(s.starts_with("[ack]"), "{s}");
    assert!(
        rpc(&d, "/g/rpc", &["solve", "3D", "(0.5 0.0 0.3)"]).starts_with("[nack] \"out of range")
    );
    assert!(rpc(&d, "/g/rpc", &["get", "2D", "(left 0.5 0 0.3)"]).contains("behind the camera"));

    // Bound joints stay where they are bound.
    assert_eq!(rpc(&d, "/g/rpc", &["bind", "yaw", "0", "0"]), "[ack]");
    let s = Bottle::parse(&rpc(&d, "/g/rpc", &["solve", "3D", "(-0.4 0.0 0.0)"])).unwrap();
    let angles = s.get(1).and_then(|v| v.as_list()).unwrap();
    assert_eq!(
        angles.get(2).unwrap().as_float(),
        Some(0.0),
        "neck yaw bound at 0: {s}"
    );
    assert_eq!(rpc(&d, "/g/rpc", &["clear", "yaw"]), "[ack]");
    assert!(rpc(&d, "/g/rpc", &["look", "mono", "(left 160 120 0.4)"]).starts_with("[ack]"));
    assert!(rpc(&d, "/g/rpc", &["bind", "pitch", "5", "-5"]).starts_with("[nack]"));
    assert!(rpc(&d, "/g/rpc", &["get", "3D", "mono", "(left 1 2)"]).starts_with("[nack]"));
}

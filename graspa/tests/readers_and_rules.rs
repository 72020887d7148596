//! GRASPA's readers, regions, board placement and reached-pose rule on small hand-written
//! files with known answers.

use std::path::Path;

use iolite_graspa::GraspaError;
use iolite_graspa::board::{Board, DEFAULT_BOARD, parse_board, region_of, regions_of};
use iolite_graspa::reaching::{
    OriMetric, Thresholds, rotation_angle, s0, score_pose, score_set, script_angle, tally,
};
use iolite_graspa::scene::{Scene, SceneObject, is_reachability_pose, parse_scene};
use nalgebra::{Matrix3, Rotation3, Vector3};

const SET: &str = r#"<?xml version="1.0"?>
<Scene name="Set">
  <ManipulationObject name='Reachable_frame00'>
    <GlobalPose><Transform><Matrix4x4>
      <row1 c1='0' c2='0' c3='-1' c4='0'/>
      <row2 c1='1' c2='0' c3='0' c4='0'/>
      <row3 c1='0' c2='-1' c3='0' c4='150'/>
      <row4 c1='0' c2='0' c3='0' c4='1'/>
    </Matrix4x4></Transform></GlobalPose>
  </ManipulationObject>
  <ManipulationObject name='Reachable_frame13'>
    <GlobalPose><Transform><Matrix4x4>
      <row1 c1='1' c2='0' c3='0' c4='-544'/>
      <row2 c1='0' c2='1' c3='0' c4='123.33'/>
      <row3 c1='0' c2='0' c3='1' c4='150'/>
      <row4 c1='0' c2='0' c3='0' c4='1'/>
    </Matrix4x4></Transform></GlobalPose>
  </ManipulationObject>
  <ManipulationObject name='Other'>
    <GlobalPose><Transform><Matrix4x4>
      <row1 c1='1' c2='0' c3='0' c4='0'/>
      <row2 c1='0' c2='1' c3='0' c4='0'/>
      <row3 c1='0' c2='0' c3='1' c4='0'/>
      <row4 c1='0' c2='0' c3='0' c4='1'/>
    </Matrix4x4></Transform></GlobalPose>
  </ManipulationObject>
  <Obstacle name='Table'><GlobalPose><Transform><Matrix4x4>
      <row1 c1='1' c2='0' c3='0' c4='-256.5'/>
      <row2 c1='0=' c2='1' c3='0' c4='180.5'/>
  </Matrix4x4></Transform></GlobalPose></Obstacle>
</Scene>"#;

fn parse(text: &str) -> Result<Scene, GraspaError> {
    parse_scene(text, Path::new("test.xml"), false)
}

#[test]
fn names_and_regions() {
    assert!(is_reachability_pose("Reachable_frame00"));
    assert!(is_reachability_pose("Reachable_frame33"));
    assert!(!is_reachability_pose("Reachable_frame34"));
    assert!(!is_reachability_pose("Reachable_frame0"));
    assert!(!is_reachability_pose("Other"));
    assert_eq!(region_of(0.0, 0.0), Some(1));
    assert_eq!(region_of(-544.0, 0.0), Some(2));
    assert_eq!(region_of(-181.33, 246.66), Some(3));
    assert_eq!(region_of(-362.66, 123.33), Some(4));
    assert_eq!(region_of(0.0, 370.0), Some(5));
    assert_eq!(region_of(-544.0, 370.0), Some(6));
    assert_eq!(region_of(40.5, -29.5), Some(1)); // bounds are inclusive
    assert_eq!(region_of(-256.5, 0.0), Some(1)); // shared bound: the first region wins
    assert_eq!(region_of(41.0, 0.0), None);
    assert_eq!(region_of(0.0, 400.0), None);
}

#[test]
fn parses_a_scene() {
    let s = parse(SET).unwrap();
    assert_eq!(s.name.as_deref(), Some("Set"));
    assert_eq!(s.objects.len(), 3);
    let poses = s.reachability_poses();
    assert_eq!(poses.len(), 2);
    assert_eq!(poses[1].position, Vector3::new(-544.0, 123.33, 150.0));
    assert!((poses[0].rotation[(1, 0)] - 1.0).abs() < 1e-12);
}

#[test]
fn malformed_input_is_an_error() {
    let e = parse("<Scene><ManipulationObject name='a'></Scene>").unwrap_err();
    assert!(format!("{e:#}").contains("malformed XML"), "{e:#}");
    let e = parse(&SET.replace("c4='123.33'", "c4='NaN'")).unwrap_err();
    assert!(format!("{e:#}").contains("not a finite number"), "{e:#}");
    let e = parse(&SET.replace("c4='123.33'", "c4='x'")).unwrap_err();
    assert!(format!("{e:#}").contains("Reachable_frame13"), "{e:#}");
    let e = parse(&SET.replace(
        "c1='1' c2='0' c3='0' c4='-544'",
        "c1='2' c2='0' c3='0' c4='-544'",
    ))
    .unwrap_err();
    assert!(format!("{e:#}").contains("not a rotation"), "{e:#}");
    assert!(parse("<Other/>").is_err());
}

#[test]
fn lenient_keeps_complete_objects() {
    // Truncated as GRASPA's reached_poses3.xml: the last object is never closed.
    let cut = SET.replace(
        "  </ManipulationObject>\n  <ManipulationObject name='Other'>",
        "  <ManipulationObject name='Other'>",
    );
    assert!(parse(&cut).is_err());
    let s = parse_scene(&cut, Path::new("t.xml"), true).unwrap();
    assert_eq!(s.objects.len(), 2);
    assert_eq!(s.objects[0].name, "Reachable_frame00");
    assert_eq!(s.skipped.len(), 2, "{:?}", s.skipped);
}

#[test]
fn scores_with_graspa_rule() {
    let s = parse(SET).unwrap();
    let th = Thresholds::default();
    // Identical: all reached.
    let scores = score_set(&s, &s.objects, &th);
    assert_eq!(scores.len(), 2);
    assert!(scores.iter().all(|p| p.reached && p.pos_err == 0.0));
    let t = tally(&scores);
    assert_eq!(t[0], (1, 1, 1));
    assert_eq!(t[3], (1, 1, 1));
    assert_eq!(s0(t[0].0, t[0].1), Some(1.0));
    assert_eq!(s0(t[1].0, t[1].1), None);
    // 19 mm and 25 deg off: reached; 21 mm: missed; 40 deg: missed (sin 0.64).
    let d = s.objects[1].clone();
    let rot = |deg: f64| *Rotation3::from_axis_angle(&Vector3::x_axis(), deg.to_radians()).matrix();
    let moved = |dx: f64, deg: f64| SceneObject {
        position: d.position + Vector3::new(dx, 0.0, 0.0),
        rotation: rot(deg) * d.rotation,
        ..d.clone()
    };
    assert!(score_pose(&d, Some(&moved(19.0, 25.0)), &th).reached);
    assert!(!score_pose(&d, Some(&moved(21.0, 0.0)), &th).reached);
    assert!(!score_pose(&d, Some(&moved(0.0, 40.0)), &th).reached);
    // sin folds: 160 deg counts as 20 deg would; the angle metric does not fold.
    assert!(score_pose(&d, Some(&moved(0.0, 160.0)), &th).reached);
    let angle = Thresholds {
        metric: OriMetric::Angle,
        ..th
    };
    assert!(!score_pose(&d, Some(&moved(0.0, 160.0)), &angle).reached);
    // Missing reached pose: missed.
    assert!(!score_pose(&d, None, &th).reached);
}

#[test]
fn script_angle_is_elementwise() {
    let i = Matrix3::identity();
    assert!(script_angle(&i, &i).abs() < 1e-12);
    // Set 1's rotation: R ∘ Rᵀ element-wise is the zero matrix, whose scipy quaternion
    // is (1, 0, 0, 0), a half turn, while the true error is 0; sin(pi) ~ 0 passes anyway.
    let p = Matrix3::new(0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    assert!(rotation_angle(&(p * p.transpose())).abs() < 1e-9);
    let q = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    assert_eq!(rotation_angle(&(q * q.transpose())), 0.0);
    let half = *Rotation3::from_axis_angle(&Vector3::y_axis(), 3.0).matrix();
    assert!((rotation_angle(&half) - 3.0).abs() < 1e-12);
    assert!((script_angle(&p, &p) - std::f64::consts::PI).abs() < 1e-12);
    // A small real error: the element-wise product is no rotation at all.
    let tilt = *Rotation3::from_axis_angle(&Vector3::x_axis(), 0.2).matrix() * p;
    assert!((rotation_angle(&(p * tilt.transpose())) - 0.2).abs() < 1e-12);
    assert!((script_angle(&p, &tilt) - 0.2).abs() > 0.1);
}

#[test]
fn board_round_trip_and_parse() {
    let b = parse_board("-0.15 0.25, -0.15 90").unwrap();
    assert_eq!(b, Board::new(DEFAULT_BOARD));
    // Board x is root +y, board y is root -x.
    let p = b.point_to_root(&Vector3::new(100.0, 0.0, 0.0));
    assert!((p - Vector3::new(-0.15, 0.35, -0.15)).norm() < 1e-12);
    let p = b.point_to_root(&Vector3::new(0.0, 100.0, 0.0));
    assert!((p - Vector3::new(-0.25, 0.25, -0.15)).norm() < 1e-12);
    let s = parse(SET).unwrap();
    let o = &s.objects[0];
    let back = b.pose_from_root(&o.name, &b.pose_to_root(o));
    assert!((back.position - o.position).norm() < 1e-9);
    assert!((back.rotation - o.rotation).abs().max() < 1e-9);
    for bad in [
        "",
        "1 2 3",
        "1 2 3 4 5",
        "1 2 x 4",
        "1 2 NaN 4",
        "1 inf 3 4",
    ] {
        assert!(parse_board(bad).is_err(), "{bad:?}");
    }
}

#[test]
fn a_pose_on_a_boundary_counts_in_both_regions() {
    assert_eq!(regions_of(-256.5, 0.0).collect::<Vec<_>>(), [1, 2]);
    assert_eq!(regions_of(-256.5, 110.5).collect::<Vec<_>>(), [1, 2, 3, 4]);
    assert_eq!(regions_of(0.0, 400.0).count(), 0);
    let set = parse(&SET.replace("c4='-544'", "c4='-256.5'")).unwrap();
    let th = Thresholds::default();
    let scores: Vec<_> = set
        .reachability_poses()
        .into_iter()
        .map(|d| score_pose(d, Some(d), &th))
        .collect();
    let t = tally(&scores);
    // Frame 00 at (0, 0) is in R1; frame 13 at (-256.5, 123.33) is on the R3/R4 boundary.
    assert_eq!(t.map(|x| x.0), [1, 0, 1, 1, 0, 0]);
    assert_eq!(t.map(|x| x.1), [1, 0, 1, 1, 0, 0]);
}

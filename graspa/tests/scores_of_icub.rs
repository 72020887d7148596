//! GRASPA's scores of the real iCub (robotology/GRASPA-test's data) against thesis table
//! 4.4, and of a synthetic parallel-jaw robot whose answers are known by hand.

use std::path::{Path, PathBuf};

use iolite_graspa::experiment::Experiment;
use iolite_graspa::reference::{compare, thesis_icub};
use iolite_graspa::score::{CountRule, Modality, Report, ScoreOptions, score};

fn icub() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/graspa/experiment/icub/icub-superquadrics");
    assert!(
        p.is_dir(),
        "GRASPA's iCub data {} is missing: these tests need ../shared/data beside the checkout",
        p.display()
    );
    p
}

fn icub_report() -> Report {
    let exp = Experiment::read(&icub(), true).unwrap();
    score(&exp, &ScoreOptions::default()).unwrap()
}

fn object<'a>(r: &'a Report, layout: u32, name: &str) -> &'a iolite_graspa::score::ObjectScore {
    r.layouts
        .iter()
        .find(|l| l.layout == layout)
        .and_then(|l| l.objects.iter().find(|o| o.name == name))
        .unwrap_or_else(|| panic!("no {name} in layout {layout}"))
}

fn close(a: Option<f64>, b: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() < 1e-6)
}

#[test]
fn icub_grasp_scores_are_the_files_and_eq_4_19() {
    let r = icub_report();
    // Banana, layout 0, by hand from YcbBanana_grasp.xml: quality_collision_free
    // 0.356294 0.087419 0.372756 0.352874 0.411738, Grasped 1 1 1 0 0, stability
    // 0.25 0.25 0.5 0 0.
    let b = object(&r, 0, "YcbBanana");
    assert!(close(b.s3, 1.581081 / 5.0), "{b:?}");
    assert!(close(b.s4, 0.6), "{b:?}");
    assert!(close(b.s5, 0.2), "{b:?}");
    let sk = (0.356294 + 0.25) + (0.087419 + 0.25) + (0.372756 + 0.5);
    assert!(close(b.trial_score, sk / 5.0), "{b:?}");
    // The tennis ball of layout 2 lists a sixth Grasped entry for five planned grasps: it
    // is left out, so S4 is 2 of 5, as the thesis prints (0.4).
    let t = object(&r, 2, "YcbTennisBall");
    assert_eq!(t.trials, 5);
    assert!(close(t.s4, 0.4), "{t:?}");
    // Not graspable: no S3..S_k.
    let m = object(&r, 2, "YcbMasterChefCan");
    assert_eq!(m.s2, 0.0);
    assert_eq!(m.s3, None);
    assert!(m.counted.is_err());
    assert!(
        r.notes.iter().any(|n| n.contains("Grasp 5")),
        "{:?}",
        r.notes
    );
    assert!(
        r.notes.iter().any(|n| n.contains("reached_poses3.xml")),
        "{:?}",
        r.notes
    );
}

#[test]
fn icub_against_thesis_table_names_each_disagreement() {
    let r = icub_report();
    let c = compare(&r, &thesis_icub());
    assert!(c.cells > 150, "{c:?}");
    let find = |layout: u32, object: &str, column: &str| {
        c.disagreements
            .iter()
            .find(|d| d.layout == layout && d.object == object && d.column == column)
    };
    // What the thesis and the data agree on: S2 everywhere it has both, S3 of the banana
    // (0.32), S5 and S_k of the banana (0.36, eq. 4.19 per trial).
    assert!(find(0, "YcbBanana", "S3").is_none());
    assert!(find(0, "YcbBanana", "S5").is_none());
    assert!(find(0, "YcbBanana", "S_k").is_none());
    assert!(find(0, "YcbMustardBottle", "S2").is_none());
    // The banana's printed S4 (0.8) is not its file's (3 of 5 grasped).
    let d = find(0, "YcbBanana", "S4").expect("the banana's S4 disagrees");
    assert_eq!(d.published, Some(0.8));
    assert!(close(d.data, 0.6));
    assert!(d.why.contains("Grasped"), "{d:?}");
    // The thesis' layout 1 has a hammer and no mustard bottle; the data the other way.
    assert!(find(1, "YcbHammer", "S0").is_some());
    assert!(
        find(1, "YcbMustardBottle", "S3").is_some_and(|d| d.why.contains("no row")),
        "{c:?}"
    );
    // Every disagreement says which rule gives the data's value.
    assert!(c.disagreements.iter().all(|d| !d.why.is_empty()));
}

#[test]
fn counting_rules_differ_only_at_the_threshold() {
    let exp = Experiment::read(&icub(), true).unwrap();
    let at_least = score(&exp, &ScoreOptions::default()).unwrap();
    let above = score(
        &exp,
        &ScoreOptions {
            rule: CountRule::Above,
            ..ScoreOptions::default()
        },
    )
    .unwrap();
    for (a, b) in at_least.layouts.iter().zip(&above.layouts) {
        assert_eq!(a.s_l, b.s_l_other_rule);
        assert_eq!(b.s_l, a.s_l_other_rule);
        for (x, y) in a.objects.iter().zip(&b.objects) {
            if x.counted.is_ok() != y.counted.is_ok() {
                // Only an object whose region scores exactly the threshold changes side.
                assert!(x.s0 == Some(0.5) || x.s1 == Some(0.5), "{x:?}");
            }
        }
    }
}

#[test]
fn strict_reading_refuses_the_truncated_reached_file() {
    let e = Experiment::read(&icub(), false).unwrap_err().to_string();
    assert!(
        e.contains("reached_poses3.xml") && e.contains("malformed"),
        "{e}"
    );
}

// ---- a synthetic robot: a parallel-jaw arm with hand-made results ----

const MATRIX: &str = "<Transform><Matrix4x4>\
    <row1 c1='1' c2='0' c3='0' c4='{x}'/><row2 c1='0' c2='1' c3='0' c4='{y}'/>\
    <row3 c1='0' c2='0' c3='1' c4='150'/><row4 c1='0' c2='0' c3='0' c4='1'/>\
    </Matrix4x4></Transform>";

/// A scene file whose poses are `set`'s, moved by `offset_mm` along x.
fn reached_copy(set: &iolite_graspa::scene::Scene, offset_mm: f64, name: &str) -> String {
    let mut out = format!("<?xml version='1.0'?>\n<Scene name='{name}'>\n");
    for o in &set.objects {
        let r = o.rotation;
        out += &format!(
            "<ManipulationObject name='{}'><GlobalPose><Transform><Matrix4x4>\
             <row1 c1='{}' c2='{}' c3='{}' c4='{}'/><row2 c1='{}' c2='{}' c3='{}' c4='{}'/>\
             <row3 c1='{}' c2='{}' c3='{}' c4='{}'/><row4 c1='0' c2='0' c3='0' c4='1'/>\
             </Matrix4x4></Transform></GlobalPose></ManipulationObject>\n",
            o.name,
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            o.position.x + offset_mm,
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            o.position.y,
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
            o.position.z,
        );
    }
    out + "</Scene>\n"
}

fn grasp_file(object: &str, layout: u32, rows: &[(f64, f64, f64, f64)]) -> String {
    let mut planned = String::new();
    let (mut grasped, mut stable, mut hits, mut quality) =
        (String::new(), String::new(), String::new(), String::new());
    for (i, (g, s, h, q)) in rows.iter().enumerate() {
        planned += &format!(
            "<Grasp name='Grasp {i}'>{}</Grasp>",
            MATRIX.replace("{x}", "0").replace("{y}", "0")
        );
        grasped += &format!("<Grasp name='Grasp {i}' quality='{g}'/>");
        stable += &format!("<Grasp name='Grasp {i}' quality='{s}'/>");
        hits += &format!("<Grasp name='Grasp {i}' quality='{h}'/>");
        quality += &format!(
            "<Grasp name='Grasp {i}' quality_collision_free='{q}' quality_overall='{q}'/>"
        );
    }
    format!(
        "<?xml version='1.0'?><grasp_data><ManipulationObject name='{object}'>\
         <GraspSet EndEffector='Franka Hand' RobotType='Panda' name='Benchmark_Layout_{layout}'>\
         {planned}</GraspSet></ManipulationObject><Graspable quality='1'/>\
         <Grasped>{grasped}</Grasped><GraspStability>{stable}</GraspStability>\
         <ObstacleAvoidance>{hits}</ObstacleAvoidance>\
         <ComputedQuality>{quality}</ComputedQuality></grasp_data>"
    )
}

fn write(path: &Path, text: &str) {
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, text).unwrap();
}

#[test]
fn another_robot_with_the_same_layout_is_scored_unchanged() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // Reached every pose of sets 1 and 2 exactly; the camera saw every pose 10 mm off
    // (within 0.045 m).
    for (n, set) in [(1, "1"), (2, "2")] {
        let s = iolite_graspa::benchmark::reachability_set(set).unwrap();
        write(
            &d.join(format!("reaching_test/reached_poses{n}.xml")),
            &reached_copy(&s, 0.0, &format!("Set_Poses_{n}")),
        );
    }
    let cam = iolite_graspa::benchmark::camera_calibration_poses().unwrap();
    write(
        &d.join("camera_calibration/cam_calibration_test_output.xml"),
        &reached_copy(&cam, 10.0, "Camera"),
    );
    // Layout 0: the banana, 2 trials: (grasped, stability, hits, quality).
    write(
        &d.join("grasps_data/layout_0/YcbBanana_grasp.xml"),
        &grasp_file("banana", 0, &[(1.0, 0.5, 1.0, 0.4), (0.0, 0.0, 0.0, 0.2)]),
    );
    write(
        &d.join("grasps_data/layout_0/YcbMustardBottle_grasp.xml"),
        &grasp_file("mustard", 0, &[(1.0, 1.0, 0.0, 0.1)]),
    );
    let exp = Experiment::read(d, false).unwrap();
    let r = score(&exp, &ScoreOptions::default()).unwrap();
    for k in 1..=6 {
        assert_eq!(r.s0.score(k), Some(1.0), "R{k}");
        assert_eq!(r.s1.score(k), Some(1.0), "R{k}");
    }
    let l = &r.layouts[0];
    assert_eq!(l.layout, 0);
    let banana = l.objects.iter().find(|o| o.name == "YcbBanana").unwrap();
    // S_k = mean(1 * (0.4 + 0.5), 0 * (0.2 + 0)) = 0.45; mustard 1.1; S_L = 0.775.
    assert!(close(banana.s_k(), 0.45), "{banana:?}");
    assert!(close(banana.s3, 0.3));
    assert!(close(l.s_l, (0.45 + 1.1) / 2.0), "{l:?}");
    assert_eq!(l.missing.len(), 3, "{l:?}");
    // In clutter the banana hit one of the layout's four other objects in trial 0:
    // S6_0 = 1 - 1/4, S_k = mean(1 * (0.4 + 0.5 + 0.75), 0) = 0.825.
    let clutter = score(
        &exp,
        &ScoreOptions {
            modality: Modality::Clutter,
            ..ScoreOptions::default()
        },
    )
    .unwrap();
    let banana = clutter.layouts[0]
        .objects
        .iter()
        .find(|o| o.name == "YcbBanana")
        .unwrap();
    assert!(close(banana.s6, (0.75 + 1.0) / 2.0), "{banana:?}");
    assert!(close(banana.s_k(), 0.825), "{banana:?}");
    // A grasp file in the wrong layout's folder is refused.
    write(
        &d.join("grasps_data/layout_1/YcbBanana_grasp.xml"),
        &grasp_file("banana", 0, &[(1.0, 0.5, 0.0, 0.4)]),
    );
    let exp = Experiment::read(d, false).unwrap();
    let e = score(&exp, &ScoreOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("Benchmark_Layout_0") && e.contains("Benchmark_Layout_1"),
        "{e}"
    );
}

#[test]
fn a_folder_that_is_not_an_experiment_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let e = Experiment::read(dir.path(), false).unwrap_err().to_string();
    assert!(e.contains("reaching_test"), "{e}");
    write(
        &dir.path().join("reaching_test/reached_poses1.xml"),
        "<Scene name='x'",
    );
    std::fs::create_dir_all(dir.path().join("camera_calibration")).unwrap();
    std::fs::create_dir_all(dir.path().join("grasps_data")).unwrap();
    let e = Experiment::read(dir.path(), false).unwrap_err().to_string();
    assert!(e.contains("malformed"), "{e}");
}

//! `iolite reachability`, GRASPA's S0 per board region, on GRASPA's own data.

use std::path::PathBuf;
use std::process::{Command, Output};

use crate::util::{bin, last_json, text};

/// A file of GRASPA's data (`../shared/data/graspa` beside the workspace); panics, naming
/// the path, when it is missing.
fn graspa(rel: &str) -> PathBuf {
    let path = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/graspa"
    ))
    .join(rel);
    assert!(
        path.is_file(),
        "GRASPA data file {} is missing: these tests need ../shared/data/graspa beside the \
         workspace",
        path.display()
    );
    path
}

fn set(n: &str) -> PathBuf {
    graspa(&format!(
        "scenes/reachability/reachability_set_poses_{n}.xml"
    ))
}

fn reached(n: u32) -> PathBuf {
    graspa(&format!(
        "experiment/icub/icub-superquadrics/reaching_test/reached_poses{n}.xml"
    ))
}

fn reachability(args: &[&str], dir: &std::path::Path) -> Output {
    Command::new(bin("iolite"))
        .arg("reachability")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("iolite runs")
}

fn s0s(v: &serde_json::Value) -> Vec<Option<f64>> {
    (1..=6).map(|r| v[format!("s0_{r}")].as_f64()).collect()
}

#[test]
fn reachability_scores_the_real_icub_data() {
    let dir = tempfile::tempdir().unwrap();
    let (s, r) = (set("1"), reached(1));
    let o = reachability(
        &[
            "--poses",
            s.to_str().unwrap(),
            "--reached",
            r.to_str().unwrap(),
            "--no-png",
        ],
        dir.path(),
    );
    let j = last_json(&o);
    let (out, _) = text(&o);
    // Poses per region, counted by hand from reachability_set_poses_1.xml: columns at
    // x = 0, -181.33 (R1/3/5) and -362.66, -544 (R2/4/6); rows at y = 0 (R1/2),
    // 123.33 and 246.66 (R3/4), 370 (R5/6).
    let counts: Vec<usize> = out
        .lines()
        .filter(|l| l.starts_with('R'))
        .map(|l| l.split_whitespace().nth(1).unwrap().parse().unwrap())
        .collect();
    assert_eq!(counts, [2, 2, 4, 4, 2, 2], "{out}");
    let real = s0s(&j["real"]);
    assert!(
        real.iter()
            .all(|v| v.is_some_and(|v| (0.0..=1.0).contains(&v))),
        "{j}"
    );
    // By hand: frames 00, 01 (R1), 02 (R2), 10, 11, 20, 21 (R3), 12, 22 (R4) within 20 mm
    // and sin(angle) 0.5; 03, 13, 23 and the far row are not.
    assert_eq!(
        real,
        [
            Some(1.0),
            Some(0.5),
            Some(1.0),
            Some(0.5),
            Some(0.0),
            Some(0.0)
        ],
        "{out}"
    );
    assert_eq!(j["real"]["poses"], 16);
    assert_eq!(j["thresholds"]["pos_m"], 0.02);
    assert_eq!(j["thresholds"]["ori"], 0.5);
    assert_eq!(j["arm"], "right");
    assert!(j["board"]["yaw_deg"].is_number(), "{j}");
}

#[test]
fn reachability_of_a_set_against_itself_is_one() {
    let dir = tempfile::tempdir().unwrap();
    let s = set("2");
    let s = s.to_str().unwrap();
    let j = last_json(&reachability(
        &["--poses", s, "--reached", s, "--no-png"],
        dir.path(),
    ));
    assert_eq!(s0s(&j["real"]), vec![Some(1.0); 6], "{j}");
}

#[test]
fn reachability_truncated_real_file_needs_lenient() {
    let dir = tempfile::tempdir().unwrap();
    let (s, r) = (set("3"), reached(3));
    let args = [
        "--poses",
        s.to_str().unwrap(),
        "--reached",
        r.to_str().unwrap(),
        "--no-png",
    ];
    let o = reachability(&args, dir.path());
    let (_, err) = text(&o);
    assert!(!o.status.success());
    assert!(
        err.contains("malformed XML") && err.contains("--lenient"),
        "{err}"
    );
    let mut lenient = args.to_vec();
    lenient.push("--lenient");
    let o = reachability(&lenient, dir.path());
    let j = last_json(&o);
    assert!(
        text(&o).0.contains("Reachable_frame33"),
        "the skipped pose is reported"
    );
    assert_eq!(j["real"]["poses"], 16);
}

#[test]
fn reachability_ik_run_writes_a_png() {
    let dir = tempfile::tempdir().unwrap();
    let s = set("1");
    let o = reachability(
        &["--arm", "right", "--poses", s.to_str().unwrap()],
        dir.path(),
    );
    let j = last_json(&o);
    let s0 = s0s(&j);
    assert!(
        s0.iter()
            .all(|v| v.is_some_and(|v| (0.0..=1.0).contains(&v))),
        "{j}"
    );
    assert_eq!(j["poses"], 16);
    let png = dir.path().join("reachability.png");
    let img = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
    assert!(img.width() >= 100 && img.height() >= 100);
    // Never overwritten without --force.
    let before = std::fs::read(&png).unwrap();
    let o = reachability(&["--poses", s.to_str().unwrap()], dir.path());
    assert!(!o.status.success());
    assert!(text(&o).1.contains("--force"), "{}", text(&o).1);
    assert_eq!(std::fs::read(&png).unwrap(), before);
    let o = reachability(&["--poses", s.to_str().unwrap(), "--force"], dir.path());
    assert!(o.status.success(), "{}", text(&o).1);
}

#[test]
fn reachability_bad_inputs_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let s = set("1");
    let s = s.to_str().unwrap();
    let broken = dir.path().join("broken.xml");
    std::fs::write(
        &broken,
        "<Scene><ManipulationObject name='Reachable_frame00'></Scene>",
    )
    .unwrap();
    let empty = dir.path().join("empty.xml");
    std::fs::write(&empty, "<Scene name='x'></Scene>").unwrap();
    let nan = dir.path().join("nan.xml");
    let text_nan = std::fs::read_to_string(s)
        .unwrap()
        .replacen("c4='150'", "c4='NaN'", 1);
    std::fs::write(&nan, text_nan).unwrap();
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--poses", "no/such/file.xml"], "no/such/file.xml"),
        (vec!["--poses", broken.to_str().unwrap()], "malformed XML"),
        (
            vec!["--poses", empty.to_str().unwrap()],
            "no GRASPA reachability poses",
        ),
        (
            vec!["--poses", nan.to_str().unwrap()],
            "not a finite number",
        ),
        (vec!["--poses", s, "--board", "1 2 3"], "--board"),
        (vec!["--poses", s, "--board", "a b c d"], "--board"),
        (vec!["--poses", s, "--board", "0 0 NaN 0"], "--board"),
        (vec!["--poses", s, "--ori-metric", "cos"], "--ori-metric"),
        (
            vec!["--poses", s, "--reached", s, "--reached", s],
            "--reached",
        ),
        (vec!["--poses", s, "--arm", "middle"], "arm"),
    ];
    for (mut args, needle) in cases {
        args.push("--no-png");
        let o = reachability(&args, dir.path());
        let (out, err) = text(&o);
        assert!(!o.status.success(), "{args:?} succeeded: {out}");
        assert!(err.contains(needle), "{args:?}: {err:?} lacks {needle:?}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

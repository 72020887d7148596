//! `iolite graspa score` on iCub's real GRASPA results and `iolite graspa virtual` on a
//! rendered layout, through the command line a user types.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use crate::util::{bin, last_json, text};

/// iCub's GRASPA results in the shared data beside the workspace; panics, naming the path,
/// when they are missing.
fn icub_results() -> PathBuf {
    let path = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/graspa/experiment/icub/icub-superquadrics"
    ));
    assert!(
        path.join("grasps_data").is_dir(),
        "GRASPA results {} are missing: these tests need ../shared/data/graspa beside the \
         workspace",
        path.display()
    );
    path
}

fn graspa(args: &[&str], dir: &Path) -> Output {
    Command::new(bin("iolite"))
        .arg("graspa")
        .args(args)
        .current_dir(dir)
        .output()
        .expect("iolite runs")
}

fn object<'a>(layout: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    layout["objects"]
        .as_array()
        .and_then(|v| v.iter().find(|o| o["name"] == name))
        .unwrap_or_else(|| panic!("no {name} in {layout}"))
}

fn near(v: &serde_json::Value, want: f64) -> bool {
    v.as_f64().is_some_and(|x| (x - want).abs() < 0.006)
}

#[test]
fn graspa_score_of_icub_gives_the_files_scores_and_names_the_thesis_disagreements() {
    let dir = tempfile::tempdir().unwrap();
    let data = icub_results();
    let data = data.to_str().unwrap();
    let o = graspa(
        &[
            "score",
            "--data",
            data,
            "--thesis",
            "--csv",
            "scores.csv",
            "--json",
        ],
        dir.path(),
    );
    let j = last_json(&o);
    let (out, _) = text(&o);
    let layouts = j["layouts"].as_array().expect("layouts");
    assert_eq!(layouts.len(), 3, "{j}");
    // Layout 0 from the files: banana S3 = mean quality_collision_free (0.316), S4 = 3 of 5
    // grasped, S_k = eq. 4.19 per trial (0.36); S_L the mean over the three counted objects.
    let banana = object(&layouts[0], "banana");
    assert!(near(&banana["S3"], 0.316), "{banana}");
    assert!(near(&banana["S4"], 0.6), "{banana}");
    assert!(near(&banana["S_k"], 0.363), "{banana}");
    assert!(near(&layouts[0]["S_L"], 0.598), "{}", layouts[0]);
    // The thesis prints 0.8 for the banana's S4: both values and the rule are printed.
    assert!(
        out.contains("| 0 | banana | S4 | 0.80 | 0.60 |"),
        "the S4 disagreement is not printed:\n{out}"
    );
    assert!(out.contains("thesis table 4.4"), "{out}");
    // Layout 1's data has no hammer but a mustard bottle: said, not hidden.
    assert!(out.contains("no grasp file for hammer"), "{out}");
    // The CSV has the table's rows and is never overwritten without --force.
    let csv = dir.path().join("scores.csv");
    let before = std::fs::read_to_string(&csv).unwrap();
    assert!(
        before.starts_with("layout,S_L,object,S0,S1,S2,S3,S4,S5,S_k"),
        "{before}"
    );
    assert_eq!(before.lines().count(), 1 + 22, "{before}");
    let again = graspa(
        &["score", "--data", data, "--csv", "scores.csv"],
        dir.path(),
    );
    assert!(!again.status.success());
    assert!(text(&again).1.contains("--force"), "{}", text(&again).1);
    assert_eq!(std::fs::read_to_string(&csv).unwrap(), before);
}

#[test]
fn graspa_score_of_a_folder_that_is_not_an_experiment_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let o = graspa(&["score", "--data", "."], dir.path());
    assert!(!o.status.success());
    let (_, err) = text(&o);
    assert!(err.contains("reaching_test"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn graspa_virtual_run_plans_and_scores_a_layout_with_no_robot() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let args = [
        "virtual",
        "--layout",
        "0",
        "--out",
        out.to_str().unwrap(),
        "--grasps",
        "2",
        "--perturbations",
        "3",
        "--json",
    ];
    let j = last_json(&graspa(&args, dir.path()));
    let objects = j["objects"].as_array().expect("objects");
    assert_eq!(objects.len(), 5, "{j}");
    for o in objects {
        let s0 = o["S0"].as_f64().expect("S0 per object");
        assert!((0.0..=1.0).contains(&s0), "{o}");
        assert!(
            o["S4"].is_null() && o["S5"].is_null() && o["S6"].is_null(),
            "{o}"
        );
        assert!(o["grasps"].as_u64().unwrap() <= 2, "{o}");
    }
    // Every object of layout 0 fits iCub's hand, and the planner grasps most of them.
    assert!(objects.iter().all(|o| o["S2"] == 1.0), "{j}");
    let planned = objects.iter().filter(|o| o["grasps"] != 0).count();
    assert!(planned >= 4, "{j}");
    assert!(
        objects
            .iter()
            .any(|o| o["S3"].as_f64().is_some_and(|q| q > 0.0)),
        "no grasp with a positive quality: {j}"
    );
    let png = out.join("layout_0.png");
    let img = image::open(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
    assert!(img.width() >= 400 && img.height() >= 400);
    let table = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(
        table.contains("| banana |") && table.contains("not measured"),
        "{table}"
    );
    // A run never writes into an existing folder.
    let o = graspa(&args, dir.path());
    assert!(!o.status.success());
    assert!(text(&o).1.contains("exists"), "{}", text(&o).1);
}

#[test]
fn graspa_virtual_run_asks_another_planner_over_its_rpc() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // A planner that answers every request, grasping nothing.
    let o = graspa(
        &[
            "virtual",
            "--layout",
            "0",
            "--out",
            out.to_str().unwrap(),
            "--planner-command",
            "sh",
            "--json",
            "--",
            "-c",
            "while read -r line; do echo '{\"objects\":[]}'; done",
        ],
        dir.path(),
    );
    let j = last_json(&o);
    let objects = j["objects"].as_array().expect("objects");
    assert_eq!(objects.len(), 5, "{j}");
    for o in objects {
        assert_eq!(o["grasps"], 0, "{o}");
        assert!(o["S3"].is_null(), "{o}");
        assert!(
            o["note"].as_str().unwrap_or("").contains("did not answer"),
            "{o}"
        );
    }
    // A planner that dies is an error naming it, not a hang.
    let o = graspa(
        &[
            "virtual",
            "--layout",
            "1",
            "--out",
            dir.path().join("dead").to_str().unwrap(),
            "--planner-command",
            "sh",
            "--",
            "-c",
            "exit 3",
        ],
        dir.path(),
    );
    assert!(!o.status.success());
    let (_, err) = text(&o);
    assert!(err.contains("planner"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

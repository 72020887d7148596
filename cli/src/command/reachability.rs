//! `iolite reachability`: GRASPA's reachability score S0 of an iCub arm, predicted with
//! iolite's IK and, when the real robot's reached poses are given, measured on them.
//!
//! # README: `iolite reachability`
//!
//! ```text
//! iolite reachability --arm right --poses SET.xml [--poses SET2.xml ...]
//!     [--reached REACHED.xml ...] [--layout LAYOUT.xml ...] [--board "X Y Z YAW"]
//!     [--pos-threshold 0.02] [--ori-threshold 0.5] [--ori-metric sin|angle]
//!     [--png reachability.png | --no-png] [--force] [--lenient] [--details]
//! ```
//!
//! It reads GRASPA reachability pose sets (`scenes/reachability/reachability_set_poses_*.xml`:
//! 4x4 homogeneous hand poses, millimetres, board frame), places the board in iCub's root
//! frame (x backward, y right, z up, metres), solves the arm's IK for each pose (all 10 joints,
//! torso included, tolerances 1 mm / 0.01 rad) and scores the closest hand pose the IK found
//! with GRASPA's rule. It prints, per board region R1..R6, the poses, the reached ones and S0,
//! and as its last line one JSON object (`s0_1`..`s0_6`, arm, board pose, thresholds; `null`
//! for a region without poses). It writes a PNG top view (robot's view: forward is up, the
//! robot's right is right): the board and its six regions, each pose a dot (green reached,
//! red missed; a grey line to the position the IK reached), a ring around it for the real
//! robot's outcome when `--reached` is given, and the robot's root as a black dot. An existing
//! PNG is never overwritten without `--force`.
//!
//! ## Scoring (GRASPA's rule)
//! * Only the 16 poses named `Reachable_frame{0..3}{0..3}` count; other objects are ignored.
//! * A pose belongs to the region its desired position is in (board frame, mm, bounds
//!   inclusive; a pose on a shared boundary counts in both regions, as in GRASPA's
//!   script): R1 x∈[-256.5, 40.5] y∈[-29.5, 110.5],
//!   R2 x∈[-553.5, -256.5] y∈[-29.5, 110.5], R3 and R4 the same x ranges with
//!   y∈[110.5, 250.5], R5 and R6 with y∈[250.5, 390.5].
//! * A pose is reached when ‖p_d − p_r‖ ≤ `--pos-threshold` (m, default 0.02) and the
//!   orientation error ≤ `--ori-threshold` (default 0.5). S0 of a region = reached / poses,
//!   pooled over all the sets given.
//! * The orientation error is GRASPA's `sin(|rotvec(R_d R_rᵀ)|)` by default. The sine folds:
//!   an error of 150 deg scores as 30 deg would, so a hand turned upside down may count as
//!   reached; `--ori-metric angle` uses the angle itself (radians) instead.
//! * **Difference from GRASPA's evaluation script**: the script multiplies the two rotation
//!   matrices element-wise (numpy `*`), not as a matrix product. iolite uses the matrix
//!   product. When `--reached` is given, the S0 the script's element-wise version would give
//!   is printed beside (its quaternion taken from the element-wise matrix as scipy's
//!   `Rotation.from_matrix` does), so the two can be compared on the real data.
//! * `--reached FILE` (one per `--poses`, same order) scores the real robot's reached poses
//!   (GRASPA's `experiment/.../reaching_test/reached_poses*.xml`, board frame) against the
//!   set, matched by name; a set pose missing from the reached file counts as missed.
//! * `--layout FILE` prints, for each object of a GRASPA layout, the S0 of its region (the
//!   per-object S0 of GRASPA's grasping tables).
//!
//! ## Default board pose: `--board "-0.15 0.25 -0.15 90"`
//! The board frame's origin is at x = -0.15, y = 0.25, z = -0.15 m in the root frame, rotated
//! by 90 deg about root z: board x points to the robot's right (root +y), board y away from
//! the robot (root -x), board z up. So the board lies on the table 0.15 m below the root
//! (iCub's usual table height), its near edge 0.12 m in front of the robot, its centre
//! (board (-256.5, 180.5) mm) 0.33 m in front on the robot's mid-plane (root y = -0.007), and
//! the set poses 0.15 m above it at root z = 0. Why:
//! * the orientation of the sets is iCub's own hand-frame convention only with this yaw:
//!   set 2 is then the right hand palm down with the fingers forward (hand x = -root x,
//!   hand z = -root z, the top grasp of iCub's Cartesian tutorials), set 1 the palm facing
//!   the robot's left, and set "2l" the left hand palm down;
//! * the real iCub missed the poses far from the robot (board y = 370 mm) and those to its
//!   left (board x = -544 mm), as the right arm would with this yaw;
//! * among placements on a 25 mm / 5 deg grid (x -0.25..-0.05, y 0.15..0.35, z -0.2..-0.05,
//!   yaw 80..100 deg), this round one has all 45 complete real reached poses of GRASPA's
//!   `reached_poses1..3.xml` reachable by iolite's right-arm model (within 5 mm / 0.05 rad)
//!   with one of the smallest residuals, and the table at the expected height. The fit is
//!   flat within about ±25 mm and ±5 deg, so treat the predicted S0 as that uncertain.
//!
//! `--board "x y z yaw"` (metres, degrees) overrides it.
//!
//! ## Data quirks
//! GRASPA's `reached_poses3.xml` is truncated (its last `<ManipulationObject>`,
//! `Reachable_frame33`, is never closed): it is rejected as malformed XML unless `--lenient`
//! is given, which keeps every object that parses on its own and reports the others (the
//! missing pose then counts as missed). The scene names inside the set files are swapped
//! (`reachability_set_poses_2.xml` says `Set_Poses_3`); pair sets and reached files by file
//! number, as their orientations confirm.

use std::fmt::Write as _;
use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context as _, bail};
use iolite_graspa::board::{Board, DEFAULT_BOARD, parse_board, region_of};
use iolite_graspa::picture::{ReachabilityView, reachability_png};
use iolite_graspa::reaching::{
    OriMetric, PoseScore, Thresholds, ik_reached, missing_pose_notes, s0, score_set, tally,
};
use iolite_graspa::scene::{Scene, read_scene};
use nalgebra::Vector3;
use serde_json::{Value, json};

use crate::cli::ReachabilityArgs;

fn fmt_s0(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.2}"))
}

fn json_s0(v: Option<f64>) -> Value {
    v.map_or(Value::Null, |v| json!((v * 1e4).round() / 1e4))
}

/// Runs `iolite reachability`.
pub fn run(args: &ReachabilityArgs) -> anyhow::Result<ExitCode> {
    let board = match &args.board {
        Some(text) => parse_board(text).map_err(anyhow::Error::msg)?,
        None => Board::new(DEFAULT_BOARD),
    };
    let metric = match args.ori_metric.as_str() {
        "sin" => OriMetric::Sin,
        "angle" => OriMetric::Angle,
        other => bail!("--ori-metric is sin or angle, not {other:?}"),
    };
    for (what, v) in [
        ("--pos-threshold", args.pos_threshold),
        ("--ori-threshold", args.ori_threshold),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            bail!("{what} must be a finite number >= 0, got {v}");
        }
    }
    let th = Thresholds {
        pos: args.pos_threshold,
        ori: args.ori_threshold,
        metric,
    };
    if !args.reached.is_empty() && args.reached.len() != args.poses.len() {
        bail!(
            "--reached: give one reached file per --poses, in the same order ({} sets, {} reached files)",
            args.poses.len(),
            args.reached.len()
        );
    }
    let png = (!args.no_png).then_some(args.png.as_path());
    if let Some(p) = png
        && p.exists()
        && !args.force
    {
        bail!(
            "{} exists: give another --png, --force to overwrite it, or --no-png",
            p.display()
        );
    }
    let model = super::ik::model(&args.version, args.urdf.as_deref())?;
    let chain = super::ik::arm_chain(&model, &args.arm, None)?;

    let mut notes = Vec::new();
    let read = |p: &Path, notes: &mut Vec<String>| -> anyhow::Result<Scene> {
        let s = read_scene(p, args.lenient)?;
        for skip in &s.skipped {
            notes.push(format!("{}: skipped {skip}", p.display()));
        }
        Ok(s)
    };
    let mut sets = Vec::new();
    for p in &args.poses {
        let s = read(p, &mut notes)?;
        if s.reachability_poses().is_empty() {
            bail!(
                "{}: no GRASPA reachability poses (<ManipulationObject name=\"Reachable_frameXY\">, X and Y in 0..3)",
                p.display()
            );
        }
        sets.push(s);
    }
    let mut reached_files = Vec::new();
    for p in &args.reached {
        reached_files.push(read(p, &mut notes)?);
    }

    let mut predicted: Vec<Vec<PoseScore>> = Vec::new();
    let mut real: Vec<Vec<PoseScore>> = Vec::new();
    for (i, set) in sets.iter().enumerate() {
        let poses = set.reachability_poses();
        let ik = ik_reached(&chain, &board, &poses)?;
        predicted.push(score_set(set, &ik, &th));
        if let Some(r) = reached_files.get(i) {
            let scores = score_set(set, &r.objects, &th);
            notes.extend(missing_pose_notes(&r.path, &scores));
            real.push(scores);
        }
    }
    let all_pred: Vec<PoseScore> = predicted.iter().flatten().cloned().collect();
    let all_real: Vec<PoseScore> = real.iter().flatten().cloned().collect();
    let t_pred = tally(&all_pred);
    let t_real = tally(&all_real);
    let has_real = !real.is_empty();

    let mut out = String::new();
    let b = &board;
    writeln!(
        out,
        "GRASPA reachability: {} ({}), board at x {:.3} y {:.3} z {:.3} m, yaw {:.1} deg in the root frame{}",
        chain.name(),
        model.describe(),
        b.origin.x,
        b.origin.y,
        b.origin.z,
        b.yaw_deg,
        if args.board.is_none() {
            " (default)"
        } else {
            ""
        }
    )?;
    writeln!(
        out,
        "thresholds: position {} m, orientation {} {} ({}); orientation error from the matrix product R_d R_r^T (GRASPA's script multiplies element-wise)",
        th.pos,
        th.metric.word(),
        th.ori,
        if th.metric == OriMetric::Sin {
            "GRASPA's sin(angle), folds above 90 deg"
        } else {
            "radians"
        }
    )?;
    for (i, s) in sets.iter().enumerate() {
        writeln!(
            out,
            "set {}: {} ({} poses){}",
            i + 1,
            s.path.display(),
            s.reachability_poses().len(),
            reached_files
                .get(i)
                .map(|r| format!(", real: {}", r.path.display()))
                .unwrap_or_default()
        )?;
    }
    for n in &notes {
        writeln!(out, "note: {n}")?;
    }
    if args.details {
        for (i, scores) in predicted.iter().enumerate() {
            for (k, s) in scores.iter().enumerate() {
                let r = real.get(i).and_then(|r| r.get(k));
                writeln!(
                    out,
                    "  set {} {:<18} R{} IK: pos {:.4} m ori {:.3} {}{}",
                    i + 1,
                    s.name,
                    s.region.map_or("-".into(), |r| r.to_string()),
                    s.pos_err,
                    s.ori_err,
                    if s.reached { "reached" } else { "missed" },
                    r.map(|r| format!(
                        "  real: pos {:.4} m ori {:.3} {} (script: {})",
                        r.pos_err,
                        r.ori_err,
                        if r.reached { "reached" } else { "missed" },
                        if r.reached_by_script {
                            "reached"
                        } else {
                            "missed"
                        }
                    ))
                    .unwrap_or_default()
                )?;
            }
        }
    }
    write!(out, "region  poses  reached(IK)  S0(IK)")?;
    if has_real {
        write!(out, "  reached(real)  S0(real)  S0(real, script)")?;
    }
    writeln!(out)?;
    for r in 0..6 {
        let (n, k, _) = t_pred[r];
        write!(
            out,
            "R{}      {n:>5}  {k:>11}  {:>6}",
            r + 1,
            fmt_s0(s0(n, k))
        )?;
        if has_real {
            let (n, k, ks) = t_real[r];
            write!(
                out,
                "  {k:>13}  {:>8}  {:>16}",
                fmt_s0(s0(n, k)),
                fmt_s0(s0(n, ks))
            )?;
        }
        writeln!(out)?;
    }
    let total = |t: &[(usize, usize, usize); 6]| {
        t.iter()
            .fold((0, 0, 0), |a, x| (a.0 + x.0, a.1 + x.1, a.2 + x.2))
    };
    let (n, k, _) = total(&t_pred);
    write!(out, "all     {n:>5}  {k:>11}  {:>6}", fmt_s0(s0(n, k)))?;
    if has_real {
        let (n, k, ks) = total(&t_real);
        write!(
            out,
            "  {k:>13}  {:>8}  {:>16}",
            fmt_s0(s0(n, k)),
            fmt_s0(s0(n, ks))
        )?;
    }
    writeln!(out)?;

    let mut layouts_json = Vec::new();
    for p in &args.layout {
        let layout = read(p, &mut notes)?;
        writeln!(out, "layout {}:", p.display())?;
        let mut objects = Vec::new();
        for o in &layout.objects {
            let region = region_of(o.position.x, o.position.y);
            let pred = region.and_then(|r| s0(t_pred[r - 1].0, t_pred[r - 1].1));
            let re = region.and_then(|r| s0(t_real[r - 1].0, t_real[r - 1].1));
            let rs = region.and_then(|r| s0(t_real[r - 1].0, t_real[r - 1].2));
            writeln!(
                out,
                "  {:<24} at ({:>7.1}, {:>6.1}) mm  {:<7}  S0(IK) {}{}",
                o.name,
                o.position.x,
                o.position.y,
                region.map_or("outside".to_owned(), |r| format!("R{r}")),
                fmt_s0(pred),
                if has_real {
                    format!("  S0(real) {}  S0(real, script) {}", fmt_s0(re), fmt_s0(rs))
                } else {
                    String::new()
                }
            )?;
            objects.push(
                json!({"name": o.name, "region": region, "s0": json_s0(pred),
                "real_s0": if has_real { json_s0(re) } else { Value::Null },
                "real_script_s0": if has_real { json_s0(rs) } else { Value::Null }}),
            );
        }
        layouts_json.push(json!({"file": p.display().to_string(), "objects": objects}));
    }

    if let Some(p) = png {
        let arm: Vec<Vector3<f64>> = std::iter::once(Vector3::zeros())
            .chain(
                chain
                    .frames(&vec![0.0; chain.len()])
                    .map(|f| {
                        f.into_iter()
                            .map(|f| f.translation.vector)
                            .collect::<Vec<_>>()
                    })
                    .unwrap_or_default(),
            )
            .collect();
        let title = format!("GRASPA reachability: {}", chain.name());
        let bytes = reachability_png(&ReachabilityView {
            board: &board,
            predicted: &predicted,
            real: &real,
            arm: &arm,
            title: &title,
        })?;
        let mut file = if args.force {
            std::fs::File::create(p)
        } else {
            std::fs::File::create_new(p)
        }
        .with_context(|| format!("cannot create {}", p.display()))?;
        std::io::Write::write_all(&mut file, &bytes)
            .with_context(|| format!("cannot write {}", p.display()))?;
        writeln!(out, "top view: {}", p.display())?;
    }

    let mut j = json!({
        "arm": args.arm,
        "chain": chain.name(),
        "version": args.version,
        "model": model.describe(),
        "board": {"x": b.origin.x, "y": b.origin.y, "z": b.origin.z, "yaw_deg": b.yaw_deg},
        "thresholds": {"pos_m": th.pos, "ori": th.ori, "ori_metric": th.metric.word()},
        "poses": total(&t_pred).0,
        "reached": total(&t_pred).1,
    });
    for r in 0..6 {
        j[format!("s0_{}", r + 1)] = json_s0(s0(t_pred[r].0, t_pred[r].1));
    }
    if has_real {
        let mut rj = json!({"poses": total(&t_real).0, "reached": total(&t_real).1});
        let mut sj = json!({});
        for r in 0..6 {
            rj[format!("s0_{}", r + 1)] = json_s0(s0(t_real[r].0, t_real[r].1));
            sj[format!("s0_{}", r + 1)] = json_s0(s0(t_real[r].0, t_real[r].2));
        }
        j["real"] = rj;
        j["real_script"] = sj;
    }
    if !layouts_json.is_empty() {
        j["layouts"] = Value::Array(layouts_json);
    }
    j["png"] = png.map_or(Value::Null, |p| json!(p.display().to_string()));
    print!("{out}");
    println!("{j}");
    Ok(ExitCode::SUCCESS)
}

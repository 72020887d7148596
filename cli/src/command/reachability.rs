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
//!   inclusive, the first matching region wins): R1 x∈[-256.5, 40.5] y∈[-29.5, 110.5],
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
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context as _, bail};
use iolite_robots::Chain;
use iolite_robots::ik::{IkOptions, Target, solve_batch};
use iolite_robots::math::Pose;
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde_json::{Value, json};

use crate::cli::ReachabilityArgs;

/// The default board pose in the root frame: x, y, z (metres) and yaw about root z
/// (degrees). See the module documentation for why.
pub const DEFAULT_BOARD: [f64; 4] = [-0.15, 0.25, -0.15, 90.0];

/// GRASPA's six layout regions, board frame, millimetres: `[x_min, x_max, y_min, y_max]`.
pub const REGIONS: [[f64; 4]; 6] = [
    [-256.5, 40.5, -29.5, 110.5],
    [-553.5, -256.5, -29.5, 110.5],
    [-256.5, 40.5, 110.5, 250.5],
    [-553.5, -256.5, 110.5, 250.5],
    [-256.5, 40.5, 250.5, 390.5],
    [-553.5, -256.5, 250.5, 390.5],
];

/// One object of a GRASPA scene file: its name and pose (board frame, millimetres).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneObject {
    /// The `name` attribute of the `<ManipulationObject>`.
    pub name: String,
    /// The rotation (orthonormalised: the files round to 3 decimals).
    pub rotation: Matrix3<f64>,
    /// The translation, millimetres.
    pub position: Vector3<f64>,
}

/// The objects of a scene file and what was skipped reading it.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The file.
    pub path: PathBuf,
    /// The `name` attribute of `<Scene>`, if any.
    pub name: Option<String>,
    /// Every `<ManipulationObject>` read, in file order.
    pub objects: Vec<SceneObject>,
    /// Objects left out by `--lenient` reading, with why.
    pub skipped: Vec<String>,
}

impl Scene {
    /// The GRASPA reachability poses of the scene: `Reachable_frame{0..3}{0..3}` only.
    pub fn reachability_poses(&self) -> Vec<&SceneObject> {
        self.objects
            .iter()
            .filter(|o| is_reachability_pose(&o.name))
            .collect()
    }
}

/// Whether `name` is one of GRASPA's 16 scored poses, `Reachable_frame{0..3}{0..3}`.
pub fn is_reachability_pose(name: &str) -> bool {
    name.strip_prefix("Reachable_frame").is_some_and(|rest| {
        let b = rest.as_bytes();
        b.len() == 2 && (b'0'..=b'3').contains(&b[0]) && (b'0'..=b'3').contains(&b[1])
    })
}

/// The region (1..=6) a board position (millimetres) is in, if any.
pub fn region_of(x: f64, y: f64) -> Option<usize> {
    REGIONS
        .iter()
        .position(|r| x >= r[0] && x <= r[1] && y >= r[2] && y <= r[3])
        .map(|i| i + 1)
}

/// Reads a GRASPA scene file.
///
/// # Errors
/// A missing or unreadable file, malformed XML (unless `lenient`), a malformed or
/// non-finite matrix, a rotation block that is not a rotation.
pub fn read_scene(path: &Path, lenient: bool) -> anyhow::Result<Scene> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    parse_scene(&text, path, lenient)
}

/// Parses the text of a GRASPA scene file (see [`read_scene`]).
///
/// # Errors
/// As [`read_scene`].
pub fn parse_scene(text: &str, path: &Path, lenient: bool) -> anyhow::Result<Scene> {
    let shown = path.display();
    match roxmltree::Document::parse(text) {
        Ok(doc) => {
            let root = doc.root_element();
            if root.tag_name().name() != "Scene" {
                bail!(
                    "{shown}: not a GRASPA scene (root element <{}>, expected <Scene>)",
                    root.tag_name().name()
                );
            }
            let mut objects = Vec::new();
            for node in root
                .children()
                .filter(|n| n.has_tag_name("ManipulationObject"))
            {
                objects.push(object_of(node).with_context(|| format!("{shown}"))?);
            }
            Ok(Scene {
                path: path.to_owned(),
                name: root.attribute("name").map(str::to_owned),
                objects,
                skipped: Vec::new(),
            })
        }
        Err(e) if !lenient => bail!(
            "{shown}: malformed XML: {e} (--lenient keeps the objects that parse on their own)"
        ),
        Err(e) => {
            let mut scene = Scene {
                path: path.to_owned(),
                name: None,
                objects: Vec::new(),
                skipped: vec![format!("the file is malformed XML ({e})")],
            };
            const OPEN: &str = "<ManipulationObject";
            const CLOSE: &str = "</ManipulationObject>";
            let starts: Vec<usize> = text.match_indices(OPEN).map(|(i, _)| i).collect();
            for (k, &start) in starts.iter().enumerate() {
                let next = starts.get(k + 1).copied().unwrap_or(text.len());
                let block = &text[start..next];
                let parsed = block
                    .find(CLOSE)
                    .ok_or_else(|| anyhow::anyhow!("never closed"))
                    .and_then(|end| {
                        let doc = roxmltree::Document::parse(&block[..end + CLOSE.len()])
                            .map_err(|e| anyhow::anyhow!("{e}"))?;
                        object_of(doc.root_element())
                    });
                match parsed {
                    Ok(o) => scene.objects.push(o),
                    Err(e) => {
                        let line = text[..start].matches('\n').count() + 1;
                        scene
                            .skipped
                            .push(format!("the object at line {line} ({e:#})"));
                    }
                }
            }
            Ok(scene)
        }
    }
}

fn object_of(node: roxmltree::Node) -> anyhow::Result<SceneObject> {
    let name = node.attribute("name").unwrap_or("").to_owned();
    let child = |n, tag: &str| child_of(n, tag, &name);
    let matrix = child(child(child(node, "GlobalPose")?, "Transform")?, "Matrix4x4")?;
    let mut m = [[0.0; 4]; 4];
    for (r, row) in m.iter_mut().enumerate() {
        let tag = format!("row{}", r + 1);
        let row_node = child(matrix, &tag)?;
        for (c, v) in row.iter_mut().enumerate() {
            let key = format!("c{}", c + 1);
            let text = row_node
                .attribute(key.as_str())
                .ok_or_else(|| anyhow::anyhow!("object {name:?}: <{tag}> has no {key}"))?;
            *v = text
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "object {name:?}: <{tag} {key}={text:?}> is not a finite number"
                    )
                })?;
        }
    }
    let raw = Matrix3::from_fn(|r, c| m[r][c]);
    let rotation = nearest_rotation(&raw).ok_or_else(|| {
        anyhow::anyhow!("object {name:?}: the 3x3 block of its matrix is not a rotation")
    })?;
    Ok(SceneObject {
        name,
        rotation,
        position: Vector3::new(m[0][3], m[1][3], m[2][3]),
    })
}

fn child_of<'a, 'i>(
    n: roxmltree::Node<'a, 'i>,
    tag: &str,
    name: &str,
) -> anyhow::Result<roxmltree::Node<'a, 'i>> {
    n.children()
        .find(|c| c.has_tag_name(tag))
        .ok_or_else(|| anyhow::anyhow!("object {name:?}: no <{tag}>"))
}

/// The rotation nearest to `m` (SVD), or `None` when `m` is more than 0.05 off a rotation
/// (element-wise in `mᵀm - I`) or a reflection.
pub fn nearest_rotation(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let off = (m.transpose() * m - Matrix3::identity()).abs().max();
    if off.is_nan() || off > 0.05 || m.determinant() <= 0.0 {
        return None;
    }
    let svd = m.svd(true, true);
    let r = svd.u? * svd.v_t?;
    (r.determinant() > 0.0).then_some(r)
}

/// The angle (radians, in [0, pi]) of the rotation matrix `m` (orthonormal).
fn rotation_angle(m: &Matrix3<f64>) -> f64 {
    // atan2 of the sine (from the skew part) and the cosine (from the trace): exact near 0
    // and pi, and never NaN from a trace rounded above 3.
    let s = Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
    .norm()
        / 2.0;
    s.atan2((m.trace() - 1.0) / 2.0)
}

/// The rotation angle GRASPA's script computes for a rotation error: it multiplies `r_d`
/// and `r_rᵀ` element-wise (numpy `*` on arrays), then takes the quaternion of that matrix
/// as scipy's `Rotation.from_matrix` does (largest of the trace and diagonal, normalised)
/// and the norm of its rotation vector.
pub fn script_angle(r_d: &Matrix3<f64>, r_r: &Matrix3<f64>) -> f64 {
    let m = r_d.component_mul(&r_r.transpose());
    let decision = [m[(0, 0)], m[(1, 1)], m[(2, 2)], m.trace()];
    // numpy's argmax: the first of equal maxima.
    let mut choice = 0;
    for (k, d) in decision.iter().enumerate() {
        if *d > decision[choice] {
            choice = k;
        }
    }
    let mut q = [0.0; 4]; // x y z w
    if choice == 3 {
        q[0] = m[(2, 1)] - m[(1, 2)];
        q[1] = m[(0, 2)] - m[(2, 0)];
        q[2] = m[(1, 0)] - m[(0, 1)];
        q[3] = 1.0 + decision[3];
    } else {
        let i = choice;
        let j = (i + 1) % 3;
        let k = (j + 1) % 3;
        q[i] = 1.0 - decision[3] + 2.0 * m[(i, i)];
        q[j] = m[(j, i)] + m[(i, j)];
        q[k] = m[(k, i)] + m[(i, k)];
        q[3] = m[(k, j)] - m[(j, k)];
    }
    let v = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
    if v == 0.0 && q[3] == 0.0 {
        return 0.0;
    }
    2.0 * v.atan2(q[3].abs())
}

/// How the orientation error is measured.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OriMetric {
    /// GRASPA's `sin(angle)` (folds above 90 deg).
    Sin,
    /// The rotation angle, radians.
    Angle,
}

impl OriMetric {
    fn of(self, angle: f64) -> f64 {
        match self {
            Self::Sin => angle.sin(),
            Self::Angle => angle,
        }
    }

    fn word(self) -> &'static str {
        match self {
            Self::Sin => "sin",
            Self::Angle => "angle",
        }
    }
}

/// GRASPA's thresholds of a reached pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Thresholds {
    /// Position, metres.
    pub pos: f64,
    /// Orientation, in the unit of `metric`.
    pub ori: f64,
    /// The orientation error measure.
    pub metric: OriMetric,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self {
            pos: 0.02,
            ori: 0.5,
            metric: OriMetric::Sin,
        }
    }
}

/// The score of one pose.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseScore {
    /// The pose's name.
    pub name: String,
    /// Its region (1..=6), if in one.
    pub region: Option<usize>,
    /// The desired position, board frame, millimetres.
    pub desired: Vector3<f64>,
    /// The reached position, board frame, millimetres (`None`: no reached pose).
    pub reached_at: Option<Vector3<f64>>,
    /// Position error, metres (infinite without a reached pose).
    pub pos_err: f64,
    /// Orientation error in the thresholds' metric (infinite without a reached pose).
    pub ori_err: f64,
    /// Whether both errors are within the thresholds.
    pub reached: bool,
    /// Whether GRASPA's script (element-wise rotation product) would count it reached.
    pub reached_by_script: bool,
}

/// Scores a desired pose against a reached one (board frame, millimetres) with GRASPA's rule.
pub fn score_pose(
    desired: &SceneObject,
    reached: Option<&SceneObject>,
    th: &Thresholds,
) -> PoseScore {
    let region = region_of(desired.position.x, desired.position.y);
    let Some(r) = reached else {
        return PoseScore {
            name: desired.name.clone(),
            region,
            desired: desired.position,
            reached_at: None,
            pos_err: f64::INFINITY,
            ori_err: f64::INFINITY,
            reached: false,
            reached_by_script: false,
        };
    };
    let pos_err = (desired.position - r.position).norm() / 1000.0;
    let angle = rotation_angle(&(desired.rotation * r.rotation.transpose()));
    let ori_err = th.metric.of(angle);
    let script_ori = th.metric.of(script_angle(&desired.rotation, &r.rotation));
    PoseScore {
        name: desired.name.clone(),
        region,
        desired: desired.position,
        reached_at: Some(r.position),
        pos_err,
        ori_err,
        reached: pos_err <= th.pos && ori_err <= th.ori,
        reached_by_script: pos_err <= th.pos && script_ori <= th.ori,
    }
}

/// Scores every GRASPA pose of `set` against the object of the same name in `reached`.
pub fn score_set(set: &Scene, reached: &[SceneObject], th: &Thresholds) -> Vec<PoseScore> {
    set.reachability_poses()
        .into_iter()
        .map(|d| score_pose(d, reached.iter().find(|r| r.name == d.name), th))
        .collect()
}

/// Per region (index 0 = R1): (poses, reached, reached by GRASPA's script).
pub fn tally(scores: &[PoseScore]) -> [(usize, usize, usize); 6] {
    let mut t = [(0, 0, 0); 6];
    for s in scores {
        if let Some(r) = s.region {
            t[r - 1].0 += 1;
            t[r - 1].1 += usize::from(s.reached);
            t[r - 1].2 += usize::from(s.reached_by_script);
        }
    }
    t
}

/// S0 = reached / poses, `None` without poses.
pub fn s0(poses: usize, reached: usize) -> Option<f64> {
    (poses > 0).then(|| reached as f64 / poses as f64)
}

/// The board pose in the root frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    /// Origin, metres.
    pub origin: Vector3<f64>,
    /// Yaw about root z, degrees.
    pub yaw_deg: f64,
}

impl Board {
    /// From `[x, y, z, yaw_deg]`.
    pub fn new(v: [f64; 4]) -> Self {
        Self {
            origin: Vector3::new(v[0], v[1], v[2]),
            yaw_deg: v[3],
        }
    }

    fn rz(&self) -> Matrix3<f64> {
        *Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_deg.to_radians()).matrix()
    }

    /// A board point (millimetres) in the root frame (metres).
    pub fn point_to_root(&self, p_mm: &Vector3<f64>) -> Vector3<f64> {
        self.origin + self.rz() * p_mm / 1000.0
    }

    /// A board pose (millimetres) in the root frame (metres).
    pub fn pose_to_root(&self, o: &SceneObject) -> Pose {
        let r = Rotation3::from_matrix_unchecked(self.rz() * o.rotation);
        Pose::from_parts(
            Translation3::from(self.point_to_root(&o.position)),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    /// A root-frame pose as a board pose (millimetres).
    pub fn pose_from_root(&self, name: &str, p: &Pose) -> SceneObject {
        let rzt = self.rz().transpose();
        SceneObject {
            name: name.to_owned(),
            rotation: rzt * p.rotation.to_rotation_matrix().matrix(),
            position: rzt * (p.translation.vector - self.origin) * 1000.0,
        }
    }
}

/// Parses `--board "x y z yaw"` (metres, degrees; spaces or commas).
///
/// # Errors
/// Not 4 numbers, or a non-finite one.
pub fn parse_board(text: &str) -> anyhow::Result<Board> {
    let words: Vec<&str> = text
        .split([' ', ',', '\t'])
        .filter(|w| !w.is_empty())
        .collect();
    let values: Vec<f64> = words
        .iter()
        .map(|w| {
            w.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| anyhow::anyhow!("--board: {w:?} is not a finite number"))
        })
        .collect::<anyhow::Result<_>>()?;
    let v: [f64; 4] = values.try_into().map_err(|_| {
        anyhow::anyhow!(
            "--board takes 4 numbers \"x y z yaw\" (metres, degrees), got {:?}",
            text
        )
    })?;
    Ok(Board::new(v))
}

/// The closest hand poses the IK finds for `poses` (board frame), back in the board frame.
fn ik_reached(
    chain: &Chain,
    board: &Board,
    poses: &[&SceneObject],
) -> anyhow::Result<Vec<SceneObject>> {
    let targets: Vec<Target> = poses
        .iter()
        .map(|o| Target::Pose(board.pose_to_root(o)))
        .collect();
    let q0: Vec<f64> = chain
        .joints()
        .iter()
        .map(|j| 0.0_f64.clamp(j.min, j.max))
        .collect();
    let options = IkOptions::with_tolerances(1e-3, 1e-2);
    solve_batch(chain, &targets, &q0, &options)
        .into_iter()
        .zip(poses)
        .map(|(s, o)| {
            let s = s.with_context(|| format!("IK of {}", o.name))?;
            Ok(board.pose_from_root(&o.name, &s.pose))
        })
        .collect()
}

fn fmt_s0(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_owned(), |v| format!("{v:.2}"))
}

fn json_s0(v: Option<f64>) -> Value {
    v.map_or(Value::Null, |v| json!((v * 1e4).round() / 1e4))
}

/// Runs `iolite reachability`.
pub fn run(args: &ReachabilityArgs) -> anyhow::Result<ExitCode> {
    let board = match &args.board {
        Some(text) => parse_board(text)?,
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
            for s in scores.iter().filter(|s| s.reached_at.is_none()) {
                notes.push(format!(
                    "{}: no reached pose {} (counted as missed)",
                    r.path.display(),
                    s.name
                ));
            }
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
        let image = top_view(&board, &sets, &predicted, &real, &chain);
        let mut bytes = Vec::new();
        image
            .write_to(
                &mut std::io::Cursor::new(&mut bytes),
                image::ImageFormat::Png,
            )
            .context("encoding the PNG")?;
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

// ---- the PNG top view ----

const GREEN: image::Rgb<u8> = image::Rgb([0, 160, 0]);
const RED: image::Rgb<u8> = image::Rgb([210, 0, 0]);

/// 3x5 bitmaps of the digits, one row per 3 bits (most significant = left).
const DIGITS: [[u8; 5]; 10] = [
    [7, 5, 5, 5, 7],
    [2, 6, 2, 2, 7],
    [7, 1, 7, 4, 7],
    [7, 1, 7, 1, 7],
    [5, 5, 7, 1, 1],
    [7, 4, 7, 1, 7],
    [7, 4, 7, 5, 7],
    [7, 1, 1, 1, 1],
    [7, 5, 7, 5, 7],
    [7, 5, 7, 1, 7],
];

struct Canvas {
    img: image::RgbImage,
    /// Root-frame x of the image's top row (the most forward), metres.
    x_top: f64,
    /// Root-frame y of the image's left column, metres.
    y_left: f64,
    /// Pixels per metre.
    scale: f64,
}

impl Canvas {
    /// Pixel of a root-frame point: forward (-x) is up, the robot's right (+y) is right.
    fn px(&self, p: Vector3<f64>) -> (f64, f64) {
        (
            (p.y - self.y_left) * self.scale,
            (p.x - self.x_top) * self.scale,
        )
    }

    fn put(&mut self, x: i64, y: i64, c: image::Rgb<u8>) {
        if x >= 0 && y >= 0 && (x as u32) < self.img.width() && (y as u32) < self.img.height() {
            self.img.put_pixel(x as u32, y as u32, c);
        }
    }

    fn line(&mut self, a: (f64, f64), b: (f64, f64), c: image::Rgb<u8>) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let x = a.0 + (b.0 - a.0) * t;
            let y = a.1 + (b.1 - a.1) * t;
            self.put(x.round() as i64, y.round() as i64, c);
        }
    }

    fn disc(&mut self, c0: (f64, f64), r: f64, inner: f64, c: image::Rgb<u8>) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let d = ((dx * dx + dy * dy) as f64).sqrt();
                if d <= r && d >= inner {
                    self.put(c0.0.round() as i64 + dx, c0.1.round() as i64 + dy, c);
                }
            }
        }
    }

    fn digit(&mut self, at: (f64, f64), d: usize, size: i64, c: image::Rgb<u8>) {
        let (x0, y0) = (
            at.0.round() as i64 - size * 3 / 2,
            at.1.round() as i64 - size * 5 / 2,
        );
        for (row, bits) in DIGITS[d % 10].iter().enumerate() {
            for col in 0..3 {
                if bits & (4 >> col) != 0 {
                    for sy in 0..size {
                        for sx in 0..size {
                            self.put(x0 + col * size + sx, y0 + row as i64 * size + sy, c);
                        }
                    }
                }
            }
        }
    }
}

fn top_view(
    board: &Board,
    sets: &[Scene],
    predicted: &[Vec<PoseScore>],
    real: &[Vec<PoseScore>],
    chain: &Chain,
) -> image::RgbImage {
    let corners = [
        (-553.5, -29.5),
        (40.5, -29.5),
        (40.5, 390.5),
        (-553.5, 390.5),
    ];
    let root_pts: Vec<Vector3<f64>> = corners
        .iter()
        .map(|&(x, y)| board.point_to_root(&Vector3::new(x, y, 0.0)))
        .chain(std::iter::once(Vector3::zeros()))
        .collect();
    let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in &root_pts {
        xmin = xmin.min(p.x);
        xmax = xmax.max(p.x);
        ymin = ymin.min(p.y);
        ymax = ymax.max(p.y);
    }
    let (w, h, margin) = (800.0, 800.0, 50.0);
    let scale = ((w - 2.0 * margin) / (ymax - ymin).max(1e-3))
        .min((h - 2.0 * margin) / (xmax - xmin).max(1e-3));
    let cv0 = Canvas {
        img: image::RgbImage::from_pixel(w as u32, h as u32, image::Rgb([255, 255, 255])),
        x_top: xmin - margin / scale,
        y_left: ymin - margin / scale,
        scale,
    };
    let mut cv = cv0;
    let board_px =
        |cv: &Canvas, x: f64, y: f64| cv.px(board.point_to_root(&Vector3::new(x, y, 0.0)));
    let grey = image::Rgb([190, 190, 190]);
    for r in &REGIONS {
        let c = [(r[0], r[2]), (r[1], r[2]), (r[1], r[3]), (r[0], r[3])];
        for k in 0..4 {
            let a = board_px(&cv, c[k].0, c[k].1);
            let b = board_px(&cv, c[(k + 1) % 4].0, c[(k + 1) % 4].1);
            cv.line(a, b, grey);
        }
    }
    for (i, r) in REGIONS.iter().enumerate() {
        let at = board_px(&cv, (r[0] + r[1]) / 2.0, (r[2] + r[3]) / 2.0);
        cv.digit((at.0, at.1 + 25.0), i + 1, 4, image::Rgb([150, 150, 220]));
    }
    let dark = image::Rgb([60, 60, 60]);
    for k in 0..4 {
        let a = board_px(&cv, corners[k].0, corners[k].1);
        let b = board_px(&cv, corners[(k + 1) % 4].0, corners[(k + 1) % 4].1);
        cv.line(a, b, dark);
    }
    // The robot: its root, a forward arrow, and the arm at q = 0 seen from above.
    let origin = cv.px(Vector3::zeros());
    cv.disc(origin, 6.0, 0.0, image::Rgb([0, 0, 0]));
    let fwd = cv.px(Vector3::new(-0.08, 0.0, 0.0));
    cv.line(origin, fwd, image::Rgb([0, 0, 0]));
    if let Ok(frames) = chain.frames(&vec![0.0; chain.len()]) {
        let mut prev = origin;
        for f in frames {
            let p = cv.px(f.translation.vector);
            cv.line(prev, p, image::Rgb([120, 80, 0]));
            prev = p;
        }
    }
    let n = sets.len().max(1) as f64;
    for (i, scores) in predicted.iter().enumerate() {
        let a = std::f64::consts::TAU * i as f64 / n;
        let off = if n > 1.0 {
            (9.0 * a.cos(), 9.0 * a.sin())
        } else {
            (0.0, 0.0)
        };
        for (k, s) in scores.iter().enumerate() {
            let d = board_px(&cv, s.desired.x, s.desired.y);
            let at = (d.0 + off.0, d.1 + off.1);
            if let Some(r) = s.reached_at {
                let rp = board_px(&cv, r.x, r.y);
                cv.line(at, (rp.0 + off.0, rp.1 + off.1), grey);
            }
            if let Some(r) = real.get(i).and_then(|r| r.get(k)) {
                cv.disc(at, 8.0, 6.5, if r.reached { GREEN } else { RED });
            }
            cv.disc(at, 4.5, 0.0, if s.reached { GREEN } else { RED });
        }
    }
    cv.img
}

#[cfg(test)]
mod tests {
    use super::*;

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

    fn parse(text: &str) -> anyhow::Result<Scene> {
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
        let rot =
            |deg: f64| *Rotation3::from_axis_angle(&Vector3::x_axis(), deg.to_radians()).matrix();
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
}

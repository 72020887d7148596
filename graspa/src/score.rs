//! GRASPA's scores from a robot's experiment folder.
//!
//! - **S0** (reachability) and **S1** (camera calibration) per board region: the share of the
//!   region's poses reached within the thresholds ([`crate::reaching`]). A pose on the
//!   boundary of two regions counts in both; an object takes the score of the first region
//!   it is in (R1 before R2...), as GRASPA's script does.
//! - **S2** graspability (0 or 1, from the file), **S3** grasp quality (mean of
//!   `quality_collision_free`), **S4** success (mean of `Grasped`), **S5** stability (mean of
//!   `GraspStability`), **S6** obstacle avoidance in clutter (mean over trials of
//!   1 − hits / (objects − 1)): each the mean over the object's T planned grasps.
//! - **S_k** (thesis eq. 4.19-4.20): the mean over trials of `S4_t (S3_t + S5_t)` in
//!   isolation, `S4_t (S3_t + S5_t + S6_t)` in clutter, for an object that is graspable and
//!   whose region's S0 and S1 pass the counting rule; **S_L** (eq. 4.18): the mean of the
//!   counted objects' S_k.
//!
//! The counting rule: GRASPA's script counts an object when S0 ≥ 0.5 and S1 ≥ 0.5
//! ([`CountRule::AtLeast`], the default: it is what thesis table 4.4 did, which counts the
//! chips can at 0.5); the thesis' protocol text says S0 > 0.5 and S1 > 0.5
//! ([`CountRule::Above`]). Both layout scores are reported.
//!
//! GRASPA's script uses the raw number of objects hit in S_k and divides S6 by the number
//! of layout files it loaded; iolite normalises by the layout's other objects in both.

use std::path::Path;

use crate::GraspaError;
use crate::benchmark;
use crate::board::region_of;
use crate::experiment::{Experiment, GraspFile};
use crate::reaching::{OriMetric, PoseScore, Thresholds, missing_pose_notes, score_set, tally};
use crate::scene::Scene;

/// Which objects enter the layout score.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CountRule {
    /// S0 ≥ threshold and S1 ≥ threshold (GRASPA's script, thesis table 4.4).
    AtLeast,
    /// S0 > threshold and S1 > threshold (the thesis' protocol text).
    Above,
}

impl CountRule {
    fn passes(self, value: f64, threshold: f64) -> bool {
        match self {
            Self::AtLeast => value >= threshold,
            Self::Above => value > threshold,
        }
    }
}

/// Isolation (one object on the board at a time) or clutter (the whole layout).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Modality {
    /// One object at a time: S6 is not scored.
    Isolation,
    /// The whole layout at once: S6 enters S_k.
    Clutter,
}

impl Modality {
    /// `isolation` or `clutter`.
    pub fn word(self) -> &'static str {
        match self {
            Self::Isolation => "isolation",
            Self::Clutter => "clutter",
        }
    }
}

/// The thresholds and rules of a score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoreOptions {
    /// A reached pose of the reachability test (iCub: 0.02 m, 0.5).
    pub reach: Thresholds,
    /// A reached pose of the camera-calibration test (iCub: 0.045 m, 0.8).
    pub calib: Thresholds,
    /// The S0 and S1 an object's region needs to be counted (GRASPA: 0.5).
    pub region_threshold: f64,
    /// How `region_threshold` is applied to the layout score.
    pub rule: CountRule,
    /// Isolation or clutter.
    pub modality: Modality,
}

impl Default for ScoreOptions {
    fn default() -> Self {
        Self {
            reach: Thresholds::default(),
            calib: Thresholds {
                pos: 0.045,
                ori: 0.8,
                metric: OriMetric::Sin,
            },
            region_threshold: 0.5,
            rule: CountRule::AtLeast,
            modality: Modality::Isolation,
        }
    }
}

/// A test's outcome per region R1..R6 (index 0 = R1).
#[derive(Debug, Clone, PartialEq)]
pub struct RegionScores {
    /// Poses per region (a boundary pose in each of its regions).
    pub poses: [usize; 6],
    /// Reached poses per region.
    pub reached: [usize; 6],
    /// Reached poses per region by GRASPA's script's element-wise rotation error.
    pub reached_by_script: [usize; 6],
    /// Every pose scored.
    pub scores: Vec<PoseScore>,
}

impl RegionScores {
    /// Tallies scored poses per region.
    pub fn of(scores: Vec<PoseScore>) -> Self {
        let t = tally(&scores);
        Self {
            poses: t.map(|x| x.0),
            reached: t.map(|x| x.1),
            reached_by_script: t.map(|x| x.2),
            scores,
        }
    }

    /// The score of region `r` (1..=6), `None` without poses.
    pub fn score(&self, r: usize) -> Option<f64> {
        let n = self.poses[r - 1];
        (n > 0).then(|| self.reached[r - 1] as f64 / n as f64)
    }

    /// The score of region `r` by GRASPA's script's rotation error.
    pub fn score_by_script(&self, r: usize) -> Option<f64> {
        let n = self.poses[r - 1];
        (n > 0).then(|| self.reached_by_script[r - 1] as f64 / n as f64)
    }
}

/// One object's scores.
#[derive(Debug, Clone, PartialEq)]
pub struct ObjectScore {
    /// The layout's name of it (`YcbBanana`).
    pub name: String,
    /// Its region, `None` when it is not in the layout or off the regions.
    pub region: Option<usize>,
    /// S0 of its region.
    pub s0: Option<f64>,
    /// S1 of its region.
    pub s1: Option<f64>,
    /// S2: graspable (1) or not (0).
    pub s2: f64,
    /// S3: mean grasp quality (`None` when not graspable).
    pub s3: Option<f64>,
    /// S4: grasp success rate.
    pub s4: Option<f64>,
    /// S5: grasp stability.
    pub s5: Option<f64>,
    /// S6: obstacle avoidance (clutter only).
    pub s6: Option<f64>,
    /// S_k: the mean trial score (eq. 4.19/4.20), whether or not the object is counted.
    pub trial_score: Option<f64>,
    /// Whether the object enters S_L, and if not why.
    pub counted: Result<(), String>,
    /// The trials (planned grasps).
    pub trials: usize,
}

impl ObjectScore {
    /// S_k as the layout score counts it: the trial score of a counted object.
    pub fn s_k(&self) -> Option<f64> {
        self.counted.as_ref().ok().and(self.trial_score)
    }
}

/// One layout's scores.
#[derive(Debug, Clone, PartialEq)]
pub struct LayoutScore {
    /// 0, 1 or 2.
    pub layout: u32,
    /// S_L by the options' rule (`None`: no object counted).
    pub s_l: Option<f64>,
    /// S_L by the other counting rule, for comparison.
    pub s_l_other_rule: Option<f64>,
    /// The objects with a grasp file, in file order.
    pub objects: Vec<ObjectScore>,
    /// Objects of the layout without a grasp file.
    pub missing: Vec<String>,
}

/// A whole experiment's scores.
#[derive(Debug, Clone)]
pub struct Report {
    /// S0 per region.
    pub s0: RegionScores,
    /// S1 per region.
    pub s1: RegionScores,
    /// Per layout.
    pub layouts: Vec<LayoutScore>,
    /// How files were paired and read, and what was odd in them.
    pub notes: Vec<String>,
}

fn mean(values: impl Iterator<Item = f64>) -> Option<f64> {
    let (n, sum) = values.fold((0usize, 0.0), |(n, s), v| (n + 1, s + v));
    (n > 0).then(|| sum / n as f64)
}

/// The set a reached file's name gives: what follows its first digit's position
/// (`reached_poses2.xml` -> `2`, `reached_poses2l.xml` -> `2l`).
fn file_number(path: &Path) -> Option<String> {
    let stem = path.file_stem()?.to_str()?;
    let rest = stem.trim_start_matches(|c: char| !c.is_ascii_digit());
    (!rest.is_empty()).then(|| rest.to_owned())
}

/// The pose set a reached file answers: by the number in its file name (GRASPA-test names
/// them `reached_posesN.xml`), else by its `<Scene name="Set_Poses_N">`.
fn set_of(reached: &Scene, notes: &mut Vec<String>) -> Result<Scene, GraspaError> {
    let by_name = reached
        .name
        .as_deref()
        .and_then(|n| n.strip_prefix("Set_Poses_"))
        .map(str::to_owned);
    let by_file = file_number(&reached.path);
    let which = by_file
        .clone()
        .or(by_name.clone())
        .ok_or_else(|| GraspaError::Malformed {
            path: reached.path.clone(),
            what: "cannot tell which pose set it answers: name it reached_posesN.xml or \
                   give it <Scene name=\"Set_Poses_N\">"
                .into(),
        })?;
    if let (Some(f), Some(n)) = (&by_file, &by_name)
        && f != n
    {
        notes.push(format!(
            "{}: paired with set {f} by its file name; its <Scene name> says Set_Poses_{n} \
             (GRASPA's script would pair it with set {n})",
            reached.path.display()
        ));
    }
    benchmark::reachability_set(&which)
}

fn trial_scores(file: &GraspFile, modality: Modality, others: usize) -> [Option<f64>; 5] {
    if file.graspable <= 0.0 {
        return [None; 5];
    }
    let t = &file.trials;
    let s3 = mean(t.iter().map(|t| t.quality_collision_free.unwrap_or(0.0)));
    let s4 = mean(t.iter().map(|t| t.grasped.unwrap_or(0.0)));
    let s5 = mean(t.iter().map(|t| t.stability.unwrap_or(0.0)));
    let avoid = |hits: Option<f64>| {
        if others == 0 {
            1.0
        } else {
            (1.0 - hits.unwrap_or(0.0) / others as f64).clamp(0.0, 1.0)
        }
    };
    let s6 = (modality == Modality::Clutter)
        .then(|| mean(t.iter().map(|t| avoid(t.obstacles_hit))).unwrap_or(0.0));
    let sk = mean(t.iter().map(|t| {
        let extra = match modality {
            Modality::Isolation => 0.0,
            Modality::Clutter => avoid(t.obstacles_hit),
        };
        t.grasped.unwrap_or(0.0)
            * (t.quality_collision_free.unwrap_or(0.0) + t.stability.unwrap_or(0.0) + extra)
    }));
    [s3, s4, s5, s6, sk]
}

/// Scores a robot's experiment.
///
/// # Errors
/// [`GraspaError::Invalid`] for thresholds that are not finite and ≥ 0, a reached file that
/// cannot be paired with a set, a grasp file whose layout is not the folder's.
pub fn score(exp: &Experiment, opts: &ScoreOptions) -> Result<Report, GraspaError> {
    for (what, v) in [
        ("reach position threshold", opts.reach.pos),
        ("reach orientation threshold", opts.reach.ori),
        ("calibration position threshold", opts.calib.pos),
        ("calibration orientation threshold", opts.calib.ori),
        ("region threshold", opts.region_threshold),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return Err(GraspaError::Invalid(format!(
                "the {what} must be a finite number >= 0, got {v}"
            )));
        }
    }
    let mut notes = Vec::new();
    let mut reach_scores = Vec::new();
    for reached in &exp.reached {
        for s in &reached.skipped {
            notes.push(format!("{}: skipped {s}", reached.path.display()));
        }
        let set = set_of(reached, &mut notes)?;
        let scores = score_set(&set, &reached.objects, &opts.reach);
        notes.extend(missing_pose_notes(&reached.path, &scores));
        reach_scores.extend(scores);
    }
    let s0 = RegionScores::of(reach_scores);
    for s in &exp.camera.skipped {
        notes.push(format!("{}: skipped {s}", exp.camera.path.display()));
    }
    let calib_set = benchmark::camera_calibration_poses()?;
    let s1 = RegionScores::of(score_set(&calib_set, &exp.camera.objects, &opts.calib));

    let other_rule = match opts.rule {
        CountRule::AtLeast => CountRule::Above,
        CountRule::Above => CountRule::AtLeast,
    };
    let mut layouts = Vec::new();
    for (n, files) in &exp.grasps {
        let layout = benchmark::layout(*n)?;
        let layout_name = layout.name.clone().unwrap_or_default();
        let in_layout: Vec<&str> = layout
            .objects
            .iter()
            .map(|o| o.name.as_str())
            .filter(|o| o.starts_with("Ycb"))
            .collect();
        let mut objects = Vec::new();
        for f in files {
            for note in &f.notes {
                notes.push(format!("{}: {note}", f.path.display()));
            }
            if let Some(l) = &f.layout
                && *l != layout_name
            {
                return Err(GraspaError::Invalid(format!(
                    "{}: its grasps were planned on {l}, but it is in the folder of {layout_name}",
                    f.path.display()
                )));
            }
            let placed = layout.objects.iter().find(|o| o.name == f.object);
            let region = placed.and_then(|o| region_of(o.position.x, o.position.y));
            if placed.is_none() {
                notes.push(format!(
                    "{}: {} is not an object of {layout_name} ({}): no region, not counted",
                    f.path.display(),
                    f.object,
                    in_layout.join(", ")
                ));
            }
            let s0r = region.and_then(|r| s0.score(r));
            let s1r = region.and_then(|r| s1.score(r));
            let [s3, s4, s5, s6, trial_score] =
                trial_scores(f, opts.modality, in_layout.len().saturating_sub(1));
            objects.push(ObjectScore {
                name: f.object.clone(),
                region,
                s0: s0r,
                s1: s1r,
                s2: f.graspable,
                s3,
                s4,
                s5,
                s6,
                trial_score,
                counted: Ok(()),
                trials: f.trials.len(),
            });
        }
        let counted = |o: &ObjectScore, rule: CountRule| -> Result<(), String> {
            let th = opts.region_threshold;
            match (o.s0, o.s1) {
                _ if o.s2 < 1.0 => Err("not graspable (S2 = 0)".into()),
                (None, _) | (_, None) => Err("not in a scored region".into()),
                (Some(a), _) if !rule.passes(a, th) => Err(format!("S0 {a:.2} below {th}")),
                (_, Some(b)) if !rule.passes(b, th) => Err(format!("S1 {b:.2} below {th}")),
                _ => Ok(()),
            }
        };
        let s_l = |rule| {
            mean(
                objects
                    .iter()
                    .filter(|o| counted(o, rule).is_ok())
                    .filter_map(|o| o.trial_score),
            )
        };
        let (main, other) = (s_l(opts.rule), s_l(other_rule));
        for o in &mut objects {
            o.counted = counted(o, opts.rule);
        }
        let missing = in_layout
            .iter()
            .filter(|name| !objects.iter().any(|o| o.name == **name))
            .map(|name| (*name).to_owned())
            .collect();
        layouts.push(LayoutScore {
            layout: *n,
            s_l: main,
            s_l_other_rule: other,
            objects,
            missing,
        });
    }
    Ok(Report {
        s0,
        s1,
        layouts,
        notes,
    })
}

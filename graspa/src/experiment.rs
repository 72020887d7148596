//! A robot's GRASPA results, in the folder layout of robotology/GRASPA-test:
//!
//! ```text
//! DIR/reaching_test/reached_poses1.xml ...    the reachability test: poses the arm reached
//! DIR/camera_calibration/*.xml                 the camera-calibration test: poses vision saw
//! DIR/grasps_data/layout_N/<Object>_grasp.xml  one file per object and layout
//! ```
//!
//! A grasp file holds the planned grasps (`<GraspSet name="Benchmark_Layout_N">`, hand poses
//! in millimetres) and what the experiment measured of each, by grasp name: `<Graspable>`
//! (S2), `<Grasped>` (S4, 0 or 1), `<GraspStability>` (S5), `<ObstacleAvoidance>` (objects
//! hit, clutter only) and `<ComputedQuality quality_collision_free quality_overall>` (S3).
//! The trials are the planned grasps; a measurement naming a grasp that was not planned is
//! reported in [`GraspFile::notes`] and left out (GRASPA's `YcbTennisBall` of layout 2 lists
//! six `Grasped` entries for five planned grasps).

use std::path::{Path, PathBuf};

use nalgebra::Matrix4;

use crate::GraspaError;
use crate::scene::{Scene, read_scene};

/// One planned grasp and what was measured of it.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspTrial {
    /// The grasp's name (`Grasp 0`...).
    pub name: String,
    /// The planned hand pose (millimetres), if the file gives it.
    pub pose: Option<Matrix4<f64>>,
    /// `<Grasped>`: 1 when the object was lifted (S4).
    pub grasped: Option<f64>,
    /// `<GraspStability>`: in [0, 1] (S5).
    pub stability: Option<f64>,
    /// `<ObstacleAvoidance>`: how many other objects the hand hit (clutter).
    pub obstacles_hit: Option<f64>,
    /// `<ComputedQuality quality_collision_free>` (S3).
    pub quality_collision_free: Option<f64>,
    /// `<ComputedQuality quality_overall>`.
    pub quality_overall: Option<f64>,
}

/// One object's grasp file.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspFile {
    /// The file.
    pub path: PathBuf,
    /// The object, as the layout names it: the file name less `_grasp.xml` (`YcbBanana`).
    pub object: String,
    /// The `<GraspSet name>`: the layout the grasps were planned on (`Benchmark_Layout_0`).
    pub layout: Option<String>,
    /// The `<GraspSet RobotType>`.
    pub robot: Option<String>,
    /// `<Graspable quality>` (S2).
    pub graspable: f64,
    /// The planned grasps, in file order.
    pub trials: Vec<GraspTrial>,
    /// What was odd in the file and how it was read.
    pub notes: Vec<String>,
}

fn number(node: roxmltree::Node, key: &str) -> Result<Option<f64>, String> {
    match node.attribute(key) {
        None => Ok(None),
        Some(t) => t
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .map(Some)
            .ok_or_else(|| {
                format!(
                    "<{} {key}={t:?}> is not a finite number",
                    node.tag_name().name()
                )
            }),
    }
}

fn matrix(node: roxmltree::Node) -> Result<Option<Matrix4<f64>>, String> {
    let Some(m) = node.descendants().find(|n| n.has_tag_name("Matrix4x4")) else {
        return Ok(None);
    };
    let mut out = Matrix4::identity();
    for r in 0..4 {
        let tag = format!("row{}", r + 1);
        let row = m
            .children()
            .find(|n| n.has_tag_name(tag.as_str()))
            .ok_or_else(|| format!("a <Matrix4x4> has no <{tag}>"))?;
        for c in 0..4 {
            out[(r, c)] = number(row, &format!("c{}", c + 1))?
                .ok_or_else(|| format!("<{tag}> has no c{}", c + 1))?;
        }
    }
    Ok(Some(out))
}

/// Reads one grasp file (`<Object>_grasp.xml`).
///
/// # Errors
/// An unreadable file, malformed XML, no `<Graspable>`, no planned grasp, a value that is
/// not a finite number.
pub fn read_grasp_file(path: &Path) -> Result<GraspFile, GraspaError> {
    let text = std::fs::read_to_string(path).map_err(|source| GraspaError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse_grasp_file(&text, path)
}

/// Parses the text of a grasp file (see [`read_grasp_file`]).
///
/// # Errors
/// As [`read_grasp_file`].
pub fn parse_grasp_file(text: &str, path: &Path) -> Result<GraspFile, GraspaError> {
    let bad = |what: String| GraspaError::Malformed {
        path: path.to_owned(),
        what,
    };
    let doc = roxmltree::Document::parse(text).map_err(|e| bad(format!("malformed XML: {e}")))?;
    let root = doc.root_element();
    if root.tag_name().name() != "grasp_data" {
        return Err(bad(format!(
            "not a GRASPA grasp file (root element <{}>, expected <grasp_data>)",
            root.tag_name().name()
        )));
    }
    let stem = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    let object = stem
        .strip_suffix("_grasp.xml")
        .or_else(|| stem.strip_suffix(".xml"))
        .unwrap_or(stem)
        .to_owned();
    let section = |tag: &str| root.children().find(|n| n.has_tag_name(tag));
    let graspable = section("Graspable")
        .ok_or_else(|| bad("no <Graspable quality>".into()))
        .and_then(|n| {
            number(n, "quality")
                .map_err(&bad)?
                .ok_or_else(|| bad("<Graspable> has no quality".into()))
        })?;
    let set = root.descendants().find(|n| n.has_tag_name("GraspSet"));
    let mut trials = Vec::new();
    for g in set
        .iter()
        .flat_map(|s| s.children())
        .filter(|n| n.has_tag_name("Grasp"))
    {
        trials.push(GraspTrial {
            name: g.attribute("name").unwrap_or_default().to_owned(),
            pose: matrix(g).map_err(&bad)?,
            grasped: None,
            stability: None,
            obstacles_hit: None,
            quality_collision_free: None,
            quality_overall: None,
        });
    }
    let mut notes = Vec::new();
    if trials.is_empty() {
        return Err(bad("no planned grasp (<GraspSet><Grasp>)".into()));
    }
    for tag in [
        "Grasped",
        "GraspStability",
        "ObstacleAvoidance",
        "ComputedQuality",
    ] {
        let Some(node) = section(tag) else {
            notes.push(format!("no <{tag}>"));
            continue;
        };
        let entries: Vec<roxmltree::Node> = node
            .children()
            .filter(|n| n.has_tag_name("Grasp"))
            .collect();
        let planned: Vec<Option<usize>> = entries
            .iter()
            .map(|g| {
                let name = g.attribute("name").unwrap_or_default();
                trials.iter().position(|t| t.name == name)
            })
            .collect();
        let by_order = entries.len() == trials.len() && planned.iter().any(Option::is_none);
        if by_order {
            notes.push(format!(
                "<{tag}> names grasps the <GraspSet> does not plan; its {} entries are paired \
                 with the planned grasps in order",
                entries.len()
            ));
        }
        for (k, g) in entries.iter().enumerate() {
            let index = if by_order { Some(k) } else { planned[k] };
            let Some(trial) = index.map(|i| &mut trials[i]) else {
                notes.push(format!(
                    "<{tag}> names {:?}, which is not a planned grasp: left out",
                    g.attribute("name").unwrap_or_default()
                ));
                continue;
            };
            let value = |key| number(*g, key).map_err(&bad);
            match tag {
                "Grasped" => trial.grasped = value("quality")?,
                "GraspStability" => trial.stability = value("quality")?,
                "ObstacleAvoidance" => trial.obstacles_hit = value("quality")?,
                _ => {
                    trial.quality_collision_free = value("quality_collision_free")?;
                    trial.quality_overall = value("quality_overall")?;
                }
            }
        }
    }
    Ok(GraspFile {
        path: path.to_owned(),
        object,
        layout: set.and_then(|s| s.attribute("name")).map(str::to_owned),
        robot: set
            .and_then(|s| s.attribute("RobotType"))
            .map(str::to_owned),
        graspable,
        trials,
        notes,
    })
}

/// A robot's whole experiment folder.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// The folder.
    pub dir: PathBuf,
    /// `reaching_test/*.xml`, by file name.
    pub reached: Vec<Scene>,
    /// `camera_calibration/*.xml` (the first, by file name).
    pub camera: Scene,
    /// `grasps_data/layout_N/*.xml`, per layout number, by file name.
    pub grasps: Vec<(u32, Vec<GraspFile>)>,
}

fn xml_files(dir: &Path) -> Result<Vec<PathBuf>, GraspaError> {
    let read = |source| GraspaError::Read {
        path: dir.to_owned(),
        source,
    };
    let mut files = Vec::new();
    for e in std::fs::read_dir(dir).map_err(read)? {
        let p = e.map_err(read)?.path();
        if p.is_file() && p.extension().is_some_and(|x| x == "xml") {
            files.push(p);
        }
    }
    files.sort();
    Ok(files)
}

impl Experiment {
    /// Reads an experiment folder. `lenient` keeps what parses of a truncated scene file
    /// (GRASPA's own `reached_poses3.xml` is one); what it skipped is in the scenes'
    /// `skipped`.
    ///
    /// # Errors
    /// [`GraspaError::Missing`] naming the folders looked for, or a file's error.
    pub fn read(dir: &Path, lenient: bool) -> Result<Self, GraspaError> {
        let missing = |what: String| GraspaError::Missing {
            path: dir.to_owned(),
            what,
        };
        for sub in ["reaching_test", "camera_calibration", "grasps_data"] {
            if !dir.join(sub).is_dir() {
                return Err(missing(format!(
                    "no {sub}/ folder: a GRASPA experiment folder holds reaching_test/, \
                     camera_calibration/ and grasps_data/layout_N/"
                )));
            }
        }
        let reached = xml_files(&dir.join("reaching_test"))?
            .iter()
            .map(|p| read_scene(p, lenient))
            .collect::<Result<Vec<_>, _>>()?;
        if reached.is_empty() {
            return Err(missing("reaching_test/ holds no .xml file".into()));
        }
        let camera_files = xml_files(&dir.join("camera_calibration"))?;
        let camera = match camera_files.as_slice() {
            [] => return Err(missing("camera_calibration/ holds no .xml file".into())),
            [one] => read_scene(one, lenient)?,
            more => {
                return Err(missing(format!(
                    "camera_calibration/ holds {} .xml files; GRASPA's test writes one",
                    more.len()
                )));
            }
        };
        let mut grasps = Vec::new();
        for n in 0..3 {
            let layout_dir = dir.join("grasps_data").join(format!("layout_{n}"));
            if layout_dir.is_dir() {
                let files = xml_files(&layout_dir)?
                    .iter()
                    .map(|p| read_grasp_file(p))
                    .collect::<Result<Vec<_>, _>>()?;
                grasps.push((n, files));
            }
        }
        if grasps.is_empty() {
            return Err(missing(
                "grasps_data/ holds no layout_0, layout_1 or layout_2".into(),
            ));
        }
        Ok(Self {
            dir: dir.to_owned(),
            reached,
            camera,
            grasps,
        })
    }
}

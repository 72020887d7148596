//! GRASPA's scene files: layouts, reachability and camera-calibration pose sets, and the
//! reached-pose files of an experiment. All are Simox scenes: `<ManipulationObject>`s with a
//! 4x4 homogeneous `GlobalPose` (millimetres, board frame).
//!
//! GRASPA's `reached_poses3.xml` is truncated (its last `<ManipulationObject>` is never
//! closed): strict reading rejects it, `lenient` reading keeps every object that parses on its
//! own and lists the others in [`Scene::skipped`].

use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, Vector3};

use crate::GraspaError;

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

/// Reads a GRASPA scene file.
///
/// # Errors
/// A missing or unreadable file, malformed XML (unless `lenient`), a malformed or
/// non-finite matrix, a rotation block that is not a rotation.
pub fn read_scene(path: &Path, lenient: bool) -> Result<Scene, GraspaError> {
    let text = std::fs::read_to_string(path).map_err(|source| GraspaError::Read {
        path: path.to_owned(),
        source,
    })?;
    parse_scene(&text, path, lenient)
}

/// Parses the text of a GRASPA scene file (see [`read_scene`]).
///
/// # Errors
/// As [`read_scene`].
pub fn parse_scene(text: &str, path: &Path, lenient: bool) -> Result<Scene, GraspaError> {
    let bad = |what: String| GraspaError::Malformed {
        path: path.to_owned(),
        what,
    };
    match roxmltree::Document::parse(text) {
        Ok(doc) => {
            let root = doc.root_element();
            if root.tag_name().name() != "Scene" {
                return Err(bad(format!(
                    "not a GRASPA scene (root element <{}>, expected <Scene>)",
                    root.tag_name().name()
                )));
            }
            let mut objects = Vec::new();
            for node in root
                .children()
                .filter(|n| n.has_tag_name("ManipulationObject"))
            {
                objects.push(object_of(node).map_err(bad)?);
            }
            Ok(Scene {
                path: path.to_owned(),
                name: root.attribute("name").map(str::to_owned),
                objects,
                skipped: Vec::new(),
            })
        }
        Err(e) if !lenient => Err(bad(format!(
            "malformed XML: {e} (--lenient keeps the objects that parse on their own)"
        ))),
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
                    .ok_or_else(|| "never closed".to_owned())
                    .and_then(|end| {
                        let doc = roxmltree::Document::parse(&block[..end + CLOSE.len()])
                            .map_err(|e| e.to_string())?;
                        object_of(doc.root_element())
                    });
                match parsed {
                    Ok(o) => scene.objects.push(o),
                    Err(e) => {
                        let line = text[..start].matches('\n').count() + 1;
                        scene
                            .skipped
                            .push(format!("the object at line {line} ({e})"));
                    }
                }
            }
            Ok(scene)
        }
    }
}

fn object_of(node: roxmltree::Node) -> Result<SceneObject, String> {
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
                .ok_or_else(|| format!("object {name:?}: <{tag}> has no {key}"))?;
            *v = text
                .trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    format!("object {name:?}: <{tag} {key}={text:?}> is not a finite number")
                })?;
        }
    }
    let raw = Matrix3::from_fn(|r, c| m[r][c]);
    let rotation = nearest_rotation(&raw)
        .ok_or_else(|| format!("object {name:?}: the 3x3 block of its matrix is not a rotation"))?;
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
) -> Result<roxmltree::Node<'a, 'i>, String> {
    n.children()
        .find(|c| c.has_tag_name(tag))
        .ok_or_else(|| format!("object {name:?}: no <{tag}>"))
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

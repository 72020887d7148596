//! The benchmark's own files, built into the crate: the three layouts, the reachability pose
//! sets and the camera-calibration poses of GRASPA 1.0 (`graspa/data/`, from
//! robotology/GRASPA-benchmark `data/scenes/`; see `graspa/data/README.md`).

use std::path::Path;

use crate::GraspaError;
use crate::scene::{Scene, parse_scene};

const LAYOUTS: [(&str, &str); 3] = [
    ("layout_0.xml", include_str!("../data/layouts/layout_0.xml")),
    ("layout_1.xml", include_str!("../data/layouts/layout_1.xml")),
    ("layout_2.xml", include_str!("../data/layouts/layout_2.xml")),
];

const REACHABILITY_SETS: [(&str, &str); 4] = [
    (
        "reachability_set_poses_1.xml",
        include_str!("../data/reachability/reachability_set_poses_1.xml"),
    ),
    (
        "reachability_set_poses_2.xml",
        include_str!("../data/reachability/reachability_set_poses_2.xml"),
    ),
    (
        "reachability_set_poses_2l.xml",
        include_str!("../data/reachability/reachability_set_poses_2l.xml"),
    ),
    (
        "reachability_set_poses_3.xml",
        include_str!("../data/reachability/reachability_set_poses_3.xml"),
    ),
];

const CAMERA_CALIBRATION_POSES: (&str, &str) = (
    "camera_calibration_poses.xml",
    include_str!("../data/camera_calibration/camera_calibration_poses.xml"),
);

fn parse_builtin((name, text): (&str, &str)) -> Result<Scene, GraspaError> {
    parse_scene(text, &Path::new("graspa/data").join(name), false)
}

/// GRASPA layout `n` (0, 1 or 2): the objects' poses on the board (millimetres). Its scene
/// name is `Benchmark_Layout_N`, as grasp files name their layout.
///
/// # Errors
/// [`GraspaError::Invalid`] for another `n`.
pub fn layout(n: u32) -> Result<Scene, GraspaError> {
    let file = LAYOUTS
        .get(n as usize)
        .ok_or_else(|| GraspaError::Invalid(format!("GRASPA has layouts 0, 1 and 2, not {n}")))?;
    parse_builtin(*file)
}

/// The layout number of a scene name `Benchmark_Layout_N`.
pub fn layout_number(scene_name: &str) -> Option<u32> {
    let n: u32 = scene_name.strip_prefix("Benchmark_Layout_")?.parse().ok()?;
    (n < 3).then_some(n)
}

/// Reachability pose set `which` (`1`, `2`, `2l` for the left arm, or `3`).
///
/// # Errors
/// [`GraspaError::Invalid`] for another name.
pub fn reachability_set(which: &str) -> Result<Scene, GraspaError> {
    let file = format!("reachability_set_poses_{which}.xml");
    let entry = REACHABILITY_SETS
        .iter()
        .find(|(name, _)| *name == file)
        .ok_or_else(|| {
            GraspaError::Invalid(format!(
                "GRASPA's reachability sets are 1, 2, 2l and 3, not {which:?}"
            ))
        })?;
    parse_builtin(*entry)
}

/// The poses of the camera-calibration test (the right arm's; millimetres, board frame).
///
/// # Errors
/// Never for the built-in file; the `Result` is the reader's.
pub fn camera_calibration_poses() -> Result<Scene, GraspaError> {
    parse_builtin(CAMERA_CALIBRATION_POSES)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_file_parses() {
        for n in 0..3 {
            let l = layout(n).unwrap();
            assert_eq!(
                l.name.as_deref(),
                Some(format!("Benchmark_Layout_{n}").as_str())
            );
            assert_eq!(layout_number(l.name.as_deref().unwrap()), Some(n));
        }
        assert!(layout(3).is_err());
        for s in ["1", "2", "2l", "3"] {
            assert_eq!(reachability_set(s).unwrap().reachability_poses().len(), 16);
        }
        assert!(reachability_set("4").is_err());
        assert_eq!(
            camera_calibration_poses()
                .unwrap()
                .reachability_poses()
                .len(),
            16
        );
        assert_eq!(layout_number("Benchmark_Layout_3"), None);
    }
}

//! Where a robot's kinematics come from: iKin's DH tables of an iCub version (the default), or
//! the robot's own URDF, given as a file or as a robot name looked up in icub-models folders.
//!
//! A URDF gives the torso, arms and neck with the robot's own link lengths and joint limits.
//! icub-models' URDFs stop at the `head` link (they model no eye joints), so the eyes (tilt,
//! pan and the cameras) are iKin's, mounted on the URDF's head where iKin puts them.

use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::chain::{Chain, ChainError, Joint};
use crate::gaze::{GazeError, Head, eye_tables};
use crate::math::Pose;
use crate::model::{ModelError, Part, Version, icub_chain};
use crate::urdf::{ROOT_LINK, UrdfError, chain_from_urdf_file, tip_link};

/// The link of an iCub URDF the eyes are mounted on (after the neck's three joints).
pub const HEAD_LINK: &str = "head";

/// The environment variable naming a folder of robot models (`<NAME>/model.urdf`), searched
/// first.
pub const MODELS_ENV: &str = "IOLITE_ROBOT_MODELS";

/// The torso joints in the order iCub 2's chains (iKin's and the URDF's) take them.
const TORSO_JOINTS: [&str; 3] = ["torso_pitch", "torso_roll", "torso_yaw"];

/// Why a robot's kinematics could not be loaded.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum KinematicsError {
    /// A robot name matched no `model.urdf` in the folders searched.
    #[error(
        "no URDF for the robot {name:?}: searched {searched}{available} (install icub-models, \
         e.g. `pip install icub-models`, set ${MODELS_ENV} to a folder of <NAME>/model.urdf, or \
         give the file's path)"
    )]
    RobotNotFound {
        /// The name given.
        name: String,
        /// The folders searched, joined.
        searched: String,
        /// The robot names found there, as a sentence part (empty when none).
        available: String,
    },
    /// The URDF could not be read or has no chain between the links iolite needs.
    #[error("{path}: {source}")]
    Urdf {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: UrdfError,
    },
    /// The URDF's torso joints are not iCub 2's.
    #[error(
        "{path}: the chain to {tip} starts with joints {found:?}, not iCub's torso_pitch, \
         torso_roll, torso_yaw"
    )]
    NotAnIcub {
        /// The file.
        path: PathBuf,
        /// The chain's tip link.
        tip: String,
        /// Its first joint names.
        found: Vec<String>,
    },
    /// iolite's own model could not be built.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// iolite's own head could not be built.
    #[error(transparent)]
    Gaze(#[from] GazeError),
    /// A composed chain was refused.
    #[error(transparent)]
    Chain(#[from] ChainError),
}

/// A robot's kinematics: iKin's DH tables at `version`, or a URDF (with iKin's eyes at
/// `version`, since icub-models has none).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Kinematics {
    /// The iCub version: the DH tables, or the eyes and encoder conventions of a URDF robot.
    pub version: Version,
    /// The robot's URDF, when it has one.
    pub urdf: Option<PathBuf>,
}

impl Kinematics {
    /// iKin's DH model of iCub `version`.
    pub fn dh(version: Version) -> Self {
        Self {
            version,
            urdf: None,
        }
    }

    /// The model `urdf` names (a file, or a robot name looked up with [`find_robot_urdf`]),
    /// or iKin's DH tables when it is `None`.
    ///
    /// # Errors
    /// [`KinematicsError::RobotNotFound`] for a name that is no file and no known robot.
    pub fn new(version: Version, urdf: Option<&str>) -> Result<Self, KinematicsError> {
        let urdf = match urdf {
            None => None,
            Some(spec) if Path::new(spec).is_file() || spec.ends_with(".urdf") => {
                Some(PathBuf::from(spec))
            }
            Some(name) => Some(find_robot_urdf(name, &model_folders())?),
        };
        Ok(Self { version, urdf })
    }

    /// What the model is, for logs and replies: `iKin DH v2` or the URDF's path.
    pub fn describe(&self) -> String {
        match &self.urdf {
            None => format!("iKin DH {}", self.version),
            Some(path) => format!("URDF {}", path.display()),
        }
    }

    /// The arm chain of `part` (10 joints, root to palm, iKin's order and end effector: the
    /// URDF's `root_link` to `r_hand_dh_frame`/`l_hand_dh_frame`), with the model's limits.
    ///
    /// # Errors
    /// [`KinematicsError`] when the model cannot be read or lacks the chain.
    pub fn arm(&self, part: Part) -> Result<Chain, KinematicsError> {
        match &self.urdf {
            None => Ok(icub_chain(part, self.version)?),
            Some(path) => icub_urdf_chain(path, tip_link(part)),
        }
    }

    /// The head: both eye chains and the head centre. With a URDF, the torso and neck are the
    /// URDF's (the neck's joint limits included) and the eyes iKin's, mounted on the URDF's
    /// `head` link.
    ///
    /// # Errors
    /// [`KinematicsError`] when the model cannot be read or lacks the neck.
    pub fn head(&self) -> Result<Head, KinematicsError> {
        let Some(path) = &self.urdf else {
            return Ok(Head::icub(self.version)?);
        };
        let neck = icub_urdf_chain(path, HEAD_LINK)?;
        let [left, right, center] =
            eye_tables(self.version)?.map(|t| t.to_chain().and_then(|c| mount_eye(&neck, &c)));
        let mut head = Head::from_chains(self.version, left?, right?, center?);
        // The neck's limits are the URDF's (joints 4 to 6 of the chain to the head).
        let range = |i: usize| {
            let j = &neck.joints()[i];
            (j.min.to_degrees(), j.max.to_degrees())
        };
        head.limits.neck_pitch = range(3);
        head.limits.neck_roll = range(4);
        head.limits.neck_yaw = range(5);
        Ok(head)
    }
}

/// The chain from an iCub URDF's `root_link` to `tip`, checked to start with iCub 2's torso.
fn icub_urdf_chain(path: &Path, tip: &str) -> Result<Chain, KinematicsError> {
    let chain =
        chain_from_urdf_file(path, ROOT_LINK, tip).map_err(|source| KinematicsError::Urdf {
            path: path.to_owned(),
            source,
        })?;
    let first: Vec<String> = chain
        .joints()
        .iter()
        .take(3)
        .map(|j| j.name.clone())
        .collect();
    if first != TORSO_JOINTS {
        return Err(KinematicsError::NotAnIcub {
            path: path.to_owned(),
            tip: tip.to_owned(),
            found: first,
        });
    }
    Ok(chain)
}

/// iKin's eye chain `dh_eye` (torso 3, neck 3, tilt, pan) with its first six joints replaced
/// by `neck` (a URDF's root to head, six joints): the eye part keeps the place iKin gives it
/// relative to the frame after the neck's last joint, which is fixed to the URDF's head.
fn mount_eye(neck: &Chain, dh_eye: &Chain) -> Result<Chain, ChainError> {
    const NECK_JOINTS: usize = 6;
    let zeros = [0.0; NECK_JOINTS];
    // Both models at the zero posture: the URDF's head and iKin's frame after the neck yaw.
    let urdf_head = neck.fk_unchecked(&zeros);
    let dh_neck = Chain::new(
        "dh neck",
        *dh_eye.base(),
        dh_eye.joints()[..NECK_JOINTS].to_vec(),
        Pose::identity(),
    )?;
    let dh_head = dh_neck.fk_unchecked(&zeros);
    let head_to_dh = urdf_head.inverse() * dh_head;
    let mut joints: Vec<Joint> = neck.joints().to_vec();
    let mut eye_joints = dh_eye.joints()[NECK_JOINTS..].to_vec();
    if let Some(tilt) = eye_joints.first_mut() {
        tilt.origin = *neck.tip() * head_to_dh * tilt.origin;
    }
    joints.extend(eye_joints);
    Chain::new(
        format!("{} + {}", neck.name(), dh_eye.name()),
        *neck.base(),
        joints,
        *dh_eye.tip(),
    )
}

/// The folders searched for `<NAME>/model.urdf`, in order: `$IOLITE_ROBOT_MODELS`, each
/// `$YARP_DATA_DIRS` entry's `robots/`, then `share/iCub/robots` (where `pip install
/// icub-models` puts them) under `$VIRTUAL_ENV`, `$CONDA_PREFIX`, `./.venv`, `~/.local`,
/// `/usr/local` and `/usr`.
pub fn model_folders() -> Vec<PathBuf> {
    let var = |name: &str| std::env::var_os(name).filter(|v| !v.is_empty());
    let mut folders: Vec<PathBuf> = var(MODELS_ENV).map(PathBuf::from).into_iter().collect();
    if let Some(dirs) = var("YARP_DATA_DIRS") {
        folders.extend(std::env::split_paths(&dirs).map(|d| d.join("robots")));
    }
    let mut prefixes: Vec<PathBuf> = ["VIRTUAL_ENV", "CONDA_PREFIX"]
        .iter()
        .filter_map(|v| var(v).map(PathBuf::from))
        .collect();
    prefixes.push(PathBuf::from(".venv"));
    if let Some(home) = var("HOME") {
        prefixes.push(PathBuf::from(home).join(".local"));
    }
    prefixes.extend(["/usr/local", "/usr"].map(PathBuf::from));
    folders.extend(prefixes.into_iter().map(|p| p.join("share/iCub/robots")));
    folders
}

/// The `model.urdf` of the robot `name` (`iCubGenova04`) in the first of `folders` that has
/// `<folder>/<name>/model.urdf`.
///
/// # Errors
/// [`KinematicsError::RobotNotFound`] with the folders searched and the robots found there.
pub fn find_robot_urdf(name: &str, folders: &[PathBuf]) -> Result<PathBuf, KinematicsError> {
    let plain = !name.is_empty() && !name.contains(['/', '\\']) && name != "." && name != "..";
    if plain
        && let Some(found) = folders
            .iter()
            .map(|f| f.join(name).join("model.urdf"))
            .find(|p| p.is_file())
    {
        return Ok(found.canonicalize().unwrap_or(found));
    }
    let mut known: Vec<String> = folders
        .iter()
        .filter_map(|f| std::fs::read_dir(f).ok())
        .flatten()
        .flatten()
        .filter(|e| e.path().join("model.urdf").is_file())
        .filter_map(|e| e.file_name().into_string().ok())
        .collect();
    known.sort();
    known.dedup();
    let available = if known.is_empty() {
        String::new()
    } else {
        format!("; robots there: {}", known.join(", "))
    };
    Err(KinematicsError::RobotNotFound {
        name: name.to_owned(),
        searched: folders
            .iter()
            .map(|f| f.display().to_string())
            .collect::<Vec<_>>()
            .join(", "),
        available,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::urdf::icub_urdf;

    /// iolite's own v2 URDF, written as a robot folder `<dir>/iCubTest/model.urdf`.
    fn robot_folder() -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        let robot = dir.path().join("iCubTest");
        std::fs::create_dir(&robot).unwrap();
        let mut text = icub_urdf("v2".parse::<Version>().unwrap()).unwrap();
        // icub-models names the link after the neck yaw `head`.
        text = text.replace("\"neck_yaw_link\"", "\"head\"");
        std::fs::write(robot.join("model.urdf"), text).unwrap();
        dir
    }

    #[test]
    fn eyes_mounted_on_a_urdf_head_match_ikin_where_the_urdf_is_ikin() {
        // iolite's v2 URDF is iKin's tables, so the composed eyes must equal iKin's exactly.
        let dir = robot_folder();
        let v2 = "v2".parse::<Version>().unwrap();
        let path = dir.path().join("iCubTest/model.urdf");
        let urdf = Kinematics::new(v2, Some(path.to_str().unwrap())).unwrap();
        let (from_urdf, dh) = (urdf.head().unwrap(), Kinematics::dh(v2).head().unwrap());
        let mut seed = 7u64;
        let mut unit = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..50 {
            let torso: [f64; 3] = std::array::from_fn(|_| unit() * 40.0 - 20.0);
            let head: [f64; 6] = std::array::from_fn(|_| unit() * 40.0 - 20.0);
            let (l1, r1) = from_urdf.eye_poses(&torso, &head).unwrap();
            let (l2, r2) = dh.eye_poses(&torso, &head).unwrap();
            for (a, b) in [(l1, l2), (r1, r2)] {
                let gap = (a.inverse() * b).to_homogeneous() - nalgebra::Matrix4::identity();
                assert!(gap.abs().max() < 1e-9, "{gap}");
            }
        }
        let arm = urdf.arm(Part::RightArm).unwrap();
        assert_eq!(arm.len(), 10);
        assert!(urdf.describe().contains("model.urdf"));
    }

    #[test]
    fn robots_are_found_by_name_and_unknown_ones_listed() {
        let dir = robot_folder();
        let folders = vec![PathBuf::from("/nowhere"), dir.path().to_owned()];
        let found = find_robot_urdf("iCubTest", &folders).unwrap();
        assert_eq!(found, dir.path().join("iCubTest/model.urdf"));
        let err = find_robot_urdf("iCubNowhere01", &folders)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("iCubNowhere01") && err.contains("iCubTest"),
            "{err}"
        );
        assert!(find_robot_urdf("../iCubTest", &folders).is_err());
    }
}

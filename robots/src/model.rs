//! The iCub models shipped with iolite (`robots/icub/*.ron`, embedded in the binary) and the
//! version rules iKin applies to pick one.

use std::fmt;
use std::str::FromStr;

use thiserror::Error;

use crate::chain::{Chain, ChainError};
use crate::dh::DhTable;

/// A kinematic chain of iCub.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Part {
    /// 3 torso + 7 right-arm joints, root to the right palm.
    RightArm,
    /// 3 torso + 7 left-arm joints, root to the left palm.
    LeftArm,
    /// 3 torso + 3 neck + tilt + pan joints, root to the right camera.
    RightEye,
    /// 3 torso + 3 neck + tilt + pan joints, root to the left camera.
    LeftEye,
    /// The 3 torso joints.
    Torso,
}

impl Part {
    /// The word used in file names and on the command line (`right_arm`).
    pub fn word(self) -> &'static str {
        match self {
            Self::RightArm => "right_arm",
            Self::LeftArm => "left_arm",
            Self::RightEye => "right_eye",
            Self::LeftEye => "left_eye",
            Self::Torso => "torso",
        }
    }
}

impl fmt::Display for Part {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.word())
    }
}

/// Why a model could not be built.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The part name is unknown.
    #[error(
        "unknown part {0:?} (use right_arm, left_arm, right_eye, left_eye or torso; `right` and `left` mean the arms)"
    )]
    UnknownPart(String),
    /// The version text is not `v<major>.<minor>`.
    #[error("unknown version {0:?} (use e.g. v1, v1.7, v2, v2.7, v2.10, v3)")]
    UnknownVersion(String),
    /// A model file is malformed.
    #[error("model {name}: {reason}")]
    Malformed {
        /// Model or file name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// The chain is inconsistent.
    #[error(transparent)]
    Chain(#[from] ChainError),
}

impl FromStr for Part {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self, ModelError> {
        Ok(match s {
            "right_arm" | "right" => Self::RightArm,
            "left_arm" | "left" => Self::LeftArm,
            "right_eye" => Self::RightEye,
            "left_eye" => Self::LeftEye,
            "torso" => Self::Torso,
            other => return Err(ModelError::UnknownPart(other.to_owned())),
        })
    }
}

/// A hardware version as iKin reads it: `v<major>.<minor>` with integer parts, so `v2.10` is
/// newer than `v2.8`. Default `v2` (what current robots declare; iKin's own code default is v1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Version {
    /// Major number.
    pub major: u32,
    /// Minor number.
    pub minor: u32,
}

impl Default for Version {
    fn default() -> Self {
        Self { major: 2, minor: 0 }
    }
}

impl FromStr for Version {
    type Err = ModelError;
    fn from_str(s: &str) -> Result<Self, ModelError> {
        let bad = || ModelError::UnknownVersion(s.to_owned());
        let body = s.strip_prefix('v').unwrap_or(s);
        let (major, minor) = match body.split_once('.') {
            Some((a, b)) => (a, b),
            None => (body, "0"),
        };
        let major = major.parse().map_err(|_| bad())?;
        let minor = minor.parse().map_err(|_| bad())?;
        Ok(Self { major, minor })
    }
}

impl fmt::Display for Version {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "v{}.{}", self.major, self.minor)
    }
}

impl Version {
    const fn new(major: u32, minor: u32) -> Self {
        Self { major, minor }
    }

    /// The table family a part uses at this version, as `iKinFwd.cpp` selects it.
    fn table(self, part: Part) -> &'static str {
        let v = self;
        match part {
            Part::RightArm | Part::LeftArm => {
                if v >= Self::new(3, 0) {
                    "v3"
                } else if v >= Self::new(2, 0) {
                    "v2"
                } else if v >= Self::new(1, 7) {
                    "v1.7"
                } else {
                    "v1"
                }
            }
            Part::RightEye | Part::LeftEye => {
                if v >= Self::new(3, 0) {
                    "v3"
                } else if v == Self::new(2, 10) {
                    "v2.10"
                } else if v >= Self::new(2, 0) {
                    "v2"
                } else {
                    "v1"
                }
            }
            Part::Torso => {
                if v >= Self::new(3, 0) {
                    "v3"
                } else {
                    "v2"
                }
            }
        }
    }

    /// Whether the torso joints are in reverse order in the chain relative to the torso
    /// control board (`yaw roll pitch` on the board, `pitch roll yaw` in the chain), which is
    /// the case before v3.
    pub fn torso_reversed(self) -> bool {
        self < Self::new(3, 0)
    }
}

macro_rules! tables {
    ($($file:literal),* $(,)?) => {
        /// The embedded model files: (file stem, RON text).
        const TABLES: &[(&str, &str)] = &[$(($file, include_str!(concat!("../icub/", $file, ".ron")))),*];
    };
}

tables!(
    "right_arm_v1",
    "right_arm_v1.7",
    "right_arm_v2",
    "right_arm_v3",
    "left_arm_v1",
    "left_arm_v1.7",
    "left_arm_v2",
    "left_arm_v3",
    "right_eye_v1",
    "right_eye_v2",
    "right_eye_v2.10",
    "right_eye_v3",
    "left_eye_v1",
    "left_eye_v2",
    "left_eye_v2.10",
    "left_eye_v3",
    "torso_v2",
    "torso_v3",
);

/// Parses a DH table file.
///
/// # Errors
/// [`ModelError::Malformed`] with the line and column of the problem.
pub fn parse_table(text: &str, name: &str) -> Result<DhTable, ModelError> {
    ron::from_str(text).map_err(|e| ModelError::Malformed {
        name: name.to_owned(),
        reason: format!("{}:{}: {}", e.span.start.line, e.span.start.col, e.code),
    })
}

/// The DH table of `part` at `version`, as shipped in `robots/icub/`.
///
/// # Errors
/// [`ModelError::Malformed`] only if a shipped file is broken (a bug, caught by the tests).
pub fn icub_table(part: Part, version: Version) -> Result<DhTable, ModelError> {
    let stem = format!("{}_{}", part.word(), version.table(part));
    let (_, text) =
        TABLES
            .iter()
            .find(|(s, _)| *s == stem)
            .ok_or_else(|| ModelError::Malformed {
                name: stem.clone(),
                reason: "no such embedded table".into(),
            })?;
    let mut table = parse_table(text, &stem)?;
    // v2.8 eyes (event cameras) have their image plane 1 cm behind the v2 camera frame.
    if matches!(part, Part::RightEye | Part::LeftEye) && version == Version::new(2, 8) {
        table.hn = Some(vec![
            vec![1.0, 0.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0, 0.0],
            vec![0.0, 0.0, 1.0, -0.01],
            vec![0.0, 0.0, 0.0, 1.0],
        ]);
    }
    Ok(table)
}

/// The chain of `part` at `version`, every joint free.
///
/// # Errors
/// As [`icub_table`].
///
/// # Example
/// ```
/// use iolite_robots::{Part, icub_chain};
/// let arm = icub_chain(Part::RightArm, "v2".parse()?)?;
/// let palm = arm.fk(&[0.0; 10])?.translation.vector;
/// assert!((palm.y - 0.084136).abs() < 1e-6); // the right palm is at y > 0 (right)
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn icub_chain(part: Part, version: Version) -> Result<Chain, ModelError> {
    Ok(icub_table(part, version)?.to_chain()?)
}

/// The eye chain's 8 joint values (radians) from the torso (3: yaw roll pitch, as
/// `/icub/torso/state:o`) and head (6: neck pitch roll yaw, eyes tilt version vergence, as
/// `/icub/head/state:o`) encoders in **degrees**: left pan = version + vergence / 2, right
/// pan = version - vergence / 2, as iKinGazeCtrl does.
pub fn eye_joints(
    eye: Part,
    version: Version,
    torso_deg: &[f64; 3],
    head_deg: &[f64; 6],
) -> [f64; 8] {
    let torso = torso_chain_order(version, torso_deg);
    let half = head_deg[5] / 2.0;
    let pan = if eye == Part::LeftEye {
        head_deg[4] + half
    } else {
        head_deg[4] - half
    };
    [
        torso[0],
        torso[1],
        torso[2],
        head_deg[0],
        head_deg[1],
        head_deg[2],
        head_deg[3],
        pan,
    ]
    .map(f64::to_radians)
}

/// The torso encoders (board order yaw, roll, pitch) in the chain's order (degrees).
pub fn torso_chain_order(version: Version, torso_deg: &[f64; 3]) -> [f64; 3] {
    if version.torso_reversed() {
        [torso_deg[2], torso_deg[1], torso_deg[0]]
    } else {
        *torso_deg
    }
}

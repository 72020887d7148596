//! URDF files: a chain from any URDF (a user's icub-models file works as is), and the URDF of
//! iolite's own iCub model, generated from the DH tables so both forms agree exactly.

use std::fmt::Write as _;
use std::path::Path;

use thiserror::Error;

use crate::chain::{Chain, ChainError, Joint};
use crate::dh::{DhTable, dh_fixed};
use crate::math::{Pose, Rotation, Vector3, rotation_about};
use crate::model::{ModelError, Part, Version, icub_table};

/// Why a chain could not be read from a URDF.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum UrdfError {
    /// The file could not be read or parsed.
    #[error("cannot read the URDF {origin}")]
    Parse {
        /// The file, or "text".
        origin: String,
        /// The parser's error.
        #[source]
        source: urdf_rs::UrdfError,
    },
    /// A named link is not in the file.
    #[error("the URDF has no link named {0:?}")]
    MissingLink(String),
    /// The tip is not below the root.
    #[error("no joint path leads from {root:?} down to {tip:?}")]
    NoPath {
        /// The root link.
        root: String,
        /// The tip link.
        tip: String,
    },
    /// A joint on the path is neither revolute, continuous nor fixed.
    #[error("joint {joint:?} is {kind}; only revolute, continuous and fixed joints are supported")]
    Unsupported {
        /// The joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// The chain is inconsistent (limits, axes).
    #[error(transparent)]
    Chain(#[from] ChainError),
}

fn pose_of(origin: &urdf_rs::Pose) -> Pose {
    let [x, y, z] = *origin.xyz;
    let [r, p, yaw] = *origin.rpy;
    Pose::from_parts(
        nalgebra::Translation3::new(x, y, z),
        Rotation::from_euler_angles(r, p, yaw),
    )
}

/// The chain from link `root` to link `tip` of a URDF text. Fixed joints are folded into the
/// next joint's origin (or the tip); continuous joints get limits of ±2π.
///
/// # Errors
/// [`UrdfError`] naming the missing link, the unsupported joint or the parse failure.
pub fn chain_from_urdf(text: &str, root: &str, tip: &str) -> Result<Chain, UrdfError> {
    let robot = urdf_rs::read_from_string(text).map_err(|source| UrdfError::Parse {
        origin: "text".into(),
        source,
    })?;
    chain_from_robot(&robot, root, tip)
}

/// [`chain_from_urdf`] for a file.
///
/// # Errors
/// As [`chain_from_urdf`].
pub fn chain_from_urdf_file(path: &Path, root: &str, tip: &str) -> Result<Chain, UrdfError> {
    let robot = urdf_rs::read_file(path).map_err(|source| UrdfError::Parse {
        origin: path.display().to_string(),
        source,
    })?;
    chain_from_robot(&robot, root, tip)
}

fn chain_from_robot(robot: &urdf_rs::Robot, root: &str, tip: &str) -> Result<Chain, UrdfError> {
    for name in [root, tip] {
        if !robot.links.iter().any(|l| l.name == name) {
            return Err(UrdfError::MissingLink(name.to_owned()));
        }
    }
    // Walk up from the tip to the root through each link's parent joint.
    let mut path = Vec::new();
    let mut link = tip.to_owned();
    while link != root {
        let joint = robot
            .joints
            .iter()
            .find(|j| j.child.link == link)
            .ok_or_else(|| UrdfError::NoPath {
                root: root.into(),
                tip: tip.into(),
            })?;
        path.push(joint);
        link = joint.parent.link.clone();
        if path.len() > robot.joints.len() {
            return Err(UrdfError::NoPath {
                root: root.into(),
                tip: tip.into(),
            });
        }
    }
    path.reverse();
    let mut joints = Vec::new();
    let mut pending = Pose::identity();
    for j in path {
        let origin = pending * pose_of(&j.origin);
        let (min, max) = match j.joint_type {
            urdf_rs::JointType::Revolute => (j.limit.lower, j.limit.upper),
            urdf_rs::JointType::Continuous => (-std::f64::consts::TAU, std::f64::consts::TAU),
            urdf_rs::JointType::Fixed => {
                pending = origin;
                continue;
            }
            ref other => {
                return Err(UrdfError::Unsupported {
                    joint: j.name.clone(),
                    kind: format!("{other:?}").to_lowercase(),
                });
            }
        };
        let [ax, ay, az] = *j.axis.xyz;
        joints.push(Joint {
            name: j.name.clone(),
            origin,
            axis: Vector3::new(ax, ay, az),
            offset: 0.0,
            min,
            max,
        });
        pending = Pose::identity();
    }
    Ok(Chain::new(
        format!("{root}->{tip}"),
        Pose::identity(),
        joints,
        pending,
    )?)
}

/// The root link of iolite's iCub URDF.
pub const ROOT_LINK: &str = "root_link";

/// The tip link of a part in iolite's iCub URDF.
pub fn tip_link(part: Part) -> &'static str {
    match part {
        Part::RightArm => "r_hand_dh_frame",
        Part::LeftArm => "l_hand_dh_frame",
        Part::RightEye => "r_eye_dh_frame",
        Part::LeftEye => "l_eye_dh_frame",
        Part::Torso => "chest_dh_frame",
    }
}

/// One joint of the URDF tree being generated.
struct TreeJoint {
    name: String,
    parent: String,
    child: String,
    origin: Pose,
    limits: Option<(f64, f64)>,
}

/// The URDF of iCub at `version`, generated from the DH tables: one tree with the torso, both
/// arms, the neck, the shared eye tilt and both eye pans; iKin's joint offsets are folded into
/// the fixed origins. `robots/icub/icub_v2.urdf` is this text for v2.
///
/// # Errors
/// [`ModelError::Malformed`] when the tables do not share their common (torso, neck) links.
pub fn icub_urdf(version: Version) -> Result<String, ModelError> {
    let tables = [Part::RightArm, Part::LeftArm, Part::RightEye, Part::LeftEye]
        .map(|p| icub_table(p, version).map(|t| (p, t)));
    let mut joints: Vec<TreeJoint> = Vec::new();
    for table in tables {
        let (part, table) = table?;
        add_branch(&mut joints, &table, tip_link(part))?;
    }
    let mut out = String::new();
    let _ = writeln!(out, "<?xml version=\"1.0\"?>");
    let _ = writeln!(
        out,
        "<!-- iCub {version} kinematics generated by iolite from iKin's DH tables (robots/icub/*.ron). -->"
    );
    let _ = writeln!(
        out,
        "<!-- Frames *_dh_frame are iKin's end effectors: palm (arms) and camera (eyes). -->"
    );
    let _ = writeln!(out, "<robot name=\"iCub_{version}\">");
    let mut links = vec![ROOT_LINK.to_owned()];
    links.extend(joints.iter().map(|j| j.child.clone()));
    for l in &links {
        let _ = writeln!(out, "  <link name=\"{l}\"/>");
    }
    for j in &joints {
        let (r, p, y) = j.origin.rotation.euler_angles();
        let t = j.origin.translation.vector;
        let kind = if j.limits.is_some() {
            "revolute"
        } else {
            "fixed"
        };
        let _ = writeln!(out, "  <joint name=\"{}\" type=\"{kind}\">", j.name);
        let _ = writeln!(
            out,
            "    <parent link=\"{}\"/>\n    <child link=\"{}\"/>",
            j.parent, j.child
        );
        let _ = writeln!(
            out,
            "    <origin xyz=\"{:e} {:e} {:e}\" rpy=\"{:e} {:e} {:e}\"/>",
            t.x, t.y, t.z, r, p, y
        );
        if let Some((lo, hi)) = j.limits {
            let _ = writeln!(
                out,
                "    <axis xyz=\"0 0 1\"/>\n    <limit lower=\"{lo:e}\" upper=\"{hi:e}\" effort=\"50000\" velocity=\"50000\"/>"
            );
        }
        let _ = writeln!(out, "  </joint>");
    }
    let _ = writeln!(out, "</robot>");
    Ok(out)
}

/// Adds the joints of one DH chain to the tree, reusing the joints it shares with chains
/// already added (same name: the origin must match).
fn add_branch(joints: &mut Vec<TreeJoint>, table: &DhTable, tip: &str) -> Result<(), ModelError> {
    let chain = table.to_chain()?;
    let mut parent = ROOT_LINK.to_owned();
    // Offsets rotate about z, so Rz(q + offset) D = Rz(q) (Rz(offset) D): fold each offset
    // into the fixed transform that follows the joint.
    let mut origin = *chain.base();
    for (i, (link, joint)) in table.links.iter().zip(chain.joints()).enumerate() {
        let child = format!("{}_link", link.joint);
        match joints.iter().find(|j| j.name == link.joint) {
            Some(existing) => {
                let gap = (existing.origin.inverse() * origin).to_homogeneous()
                    - nalgebra::Matrix4::identity();
                if gap.abs().max() > 1e-12 || existing.parent != parent {
                    return Err(ModelError::Malformed {
                        name: table.name.clone(),
                        reason: format!(
                            "joint {} differs from the one of another chain",
                            link.joint
                        ),
                    });
                }
            }
            None => joints.push(TreeJoint {
                name: link.joint.clone(),
                parent: parent.clone(),
                child: child.clone(),
                origin,
                limits: Some((joint.min, joint.max)),
            }),
        }
        // The last link's fixed part is the chain's tip (it includes HN).
        let fixed = if i + 1 == table.links.len() {
            *chain.tip()
        } else {
            dh_fixed(link.a, link.d, link.alpha.to_radians())
        };
        origin = rotation_about(&Vector3::z(), joint.offset) * fixed;
        parent = child;
    }
    joints.push(TreeJoint {
        name: format!("{tip}_fixed_joint"),
        parent,
        child: tip.to_owned(),
        origin,
        limits: None,
    });
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::icub_chain;

    fn lcg(state: &mut u64) -> f64 {
        *state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    #[test]
    fn generated_urdf_chains_equal_the_dh_chains() {
        for version in ["v1", "v2", "v2.10", "v3"] {
            let v: Version = version.parse().unwrap();
            let text = icub_urdf(v).unwrap();
            for part in [Part::RightArm, Part::LeftArm, Part::RightEye, Part::LeftEye] {
                let dh = icub_chain(part, v).unwrap();
                let urdf = chain_from_urdf(&text, ROOT_LINK, tip_link(part)).unwrap();
                assert_eq!(urdf.len(), dh.len(), "{part} {version}");
                let mut seed = 42;
                for _ in 0..50 {
                    let q = dh.sample(|| lcg(&mut seed));
                    let a = dh.fk(&q).unwrap().to_homogeneous();
                    let b = urdf.fk(&q).unwrap().to_homogeneous();
                    assert!((a - b).abs().max() < 1e-9, "{part} {version}: {a} vs {b}");
                }
                for (jd, ju) in dh.joints().iter().zip(urdf.joints()) {
                    assert!((jd.min - ju.min).abs() < 1e-12 && (jd.max - ju.max).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn the_shipped_urdf_is_the_generated_one() {
        let shipped = include_str!("../icub/icub_v2.urdf");
        assert_eq!(
            shipped,
            icub_urdf(Version::default()).unwrap(),
            "regenerate robots/icub/icub_v2.urdf"
        );
    }

    #[test]
    fn bad_urdfs_are_refused_by_name() {
        let text = icub_urdf(Version::default()).unwrap();
        assert!(
            matches!(chain_from_urdf(&text, ROOT_LINK, "nope"), Err(UrdfError::MissingLink(n)) if n == "nope")
        );
        assert!(matches!(
            chain_from_urdf(&text, "r_hand_dh_frame", ROOT_LINK),
            Err(UrdfError::NoPath { .. })
        ));
        assert!(matches!(
            chain_from_urdf("<robot", ROOT_LINK, "x"),
            Err(UrdfError::Parse { .. })
        ));
        let prismatic = r#"<robot name="p"><link name="a"/><link name="b"/>
            <joint name="s" type="prismatic"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
            <limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>"#;
        assert!(matches!(
            chain_from_urdf(prismatic, "a", "b"),
            Err(UrdfError::Unsupported { .. })
        ));
    }
}

//! Denavit-Hartenberg tables as iKin writes them, and their conversion to a [`Chain`].

use serde::{Deserialize, Serialize};

use crate::chain::{Chain, ChainError, Joint};
use crate::math::{Matrix4, Pose, Vector3, pose_from_matrix};

/// One DH link, in the units of the tables: metres and **degrees**.
///
/// iKin's link transform is `Rz(q + offset) · Tz(d) · Tx(a) · Rx(alpha)` (standard DH).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhLink {
    /// The joint's name.
    pub joint: String,
    /// Link length, m.
    pub a: f64,
    /// Link offset, m.
    pub d: f64,
    /// Twist, deg.
    pub alpha: f64,
    /// Joint angle offset, deg.
    pub offset: f64,
    /// Lower limit, deg.
    pub min: f64,
    /// Upper limit, deg.
    pub max: f64,
}

/// A chain as a DH table: iKin's `H0`, links and `HN` (row-major 4x4 matrices).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DhTable {
    /// Name (`right_arm_v2`).
    pub name: String,
    /// Root frame to the first link's base frame (4 rows of 4).
    pub h0: Vec<Vec<f64>>,
    /// Last link frame to the end effector (4 rows of 4); identity when absent.
    #[serde(default)]
    pub hn: Option<Vec<Vec<f64>>>,
    /// The links, base first.
    pub links: Vec<DhLink>,
}

fn matrix(rows: &[Vec<f64>]) -> Option<Matrix4> {
    (rows.len() == 4 && rows.iter().all(|r| r.len() == 4))
        .then(|| Matrix4::from_fn(|r, c| rows[r][c]))
}

/// The fixed part `Tz(d) · Tx(a) · Rx(alpha)` of a DH link (alpha in radians).
pub fn dh_fixed(a: f64, d: f64, alpha: f64) -> Pose {
    Pose::translation(0.0, 0.0, d)
        * Pose::translation(a, 0.0, 0.0)
        * crate::math::rotation_about(&Vector3::x(), alpha)
}

impl DhTable {
    /// Converts the table to a chain: joint `i` rotates about z after the fixed part of
    /// link `i - 1`; the last fixed part and `HN` form the tip.
    ///
    /// # Errors
    /// [`ChainError::BadJoint`] for a non-rigid `H0`/`HN`, inverted limits or non-finite
    /// numbers.
    pub fn to_chain(&self) -> Result<Chain, ChainError> {
        let rigid = |m: &[Vec<f64>], what: &str| {
            matrix(m)
                .as_ref()
                .and_then(pose_from_matrix)
                .ok_or_else(|| ChainError::BadJoint {
                    name: self.name.clone(),
                    reason: format!("{what} is not a 4x4 rigid transform"),
                })
        };
        let base = rigid(&self.h0, "h0")?;
        let hn = match &self.hn {
            Some(m) => rigid(m, "hn")?,
            None => Pose::identity(),
        };
        let mut joints = Vec::with_capacity(self.links.len());
        let mut previous = Pose::identity();
        for l in &self.links {
            if ![l.a, l.d, l.alpha, l.offset].iter().all(|v| v.is_finite()) {
                return Err(ChainError::BadJoint {
                    name: l.joint.clone(),
                    reason: "non-finite DH parameter".into(),
                });
            }
            joints.push(Joint {
                name: l.joint.clone(),
                origin: previous,
                axis: Vector3::z(),
                offset: l.offset.to_radians(),
                min: l.min.to_radians(),
                max: l.max.to_radians(),
            });
            previous = dh_fixed(l.a, l.d, l.alpha.to_radians());
        }
        Chain::new(self.name.clone(), base, joints, previous * hn)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_link_matches_the_dh_matrix() {
        let (a, d, alpha, offset, q) = (0.1_f64, -0.2_f64, 60.0_f64, 30.0_f64, 0.4_f64);
        let table = DhTable {
            name: "one".into(),
            h0: vec![
                vec![1.0, 0.0, 0.0, 0.0],
                vec![0.0, 1.0, 0.0, 0.0],
                vec![0.0, 0.0, 1.0, 0.0],
                vec![0.0, 0.0, 0.0, 1.0],
            ],
            hn: None,
            links: vec![DhLink {
                joint: "j".into(),
                a,
                d,
                alpha,
                offset,
                min: -90.0,
                max: 90.0,
            }],
        };
        let t = table.to_chain().unwrap().fk(&[q]).unwrap().to_homogeneous();
        let th = q + offset.to_radians();
        let al = alpha.to_radians();
        let expected = Matrix4::new(
            th.cos(),
            -th.sin() * al.cos(),
            th.sin() * al.sin(),
            th.cos() * a,
            th.sin(),
            th.cos() * al.cos(),
            -th.cos() * al.sin(),
            th.sin() * a,
            0.0,
            al.sin(),
            al.cos(),
            d,
            0.0,
            0.0,
            0.0,
            1.0,
        );
        assert!((t - expected).abs().max() < 1e-14, "{t} vs {expected}");
    }
}

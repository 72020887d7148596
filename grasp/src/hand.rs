//! The hands: which one, and the numbers cardinal-points-grasp keeps per hand (its
//! `config-icub.ini` values).

use std::fmt;
use std::str::FromStr;

use iolite_robots::Part;
use iolite_robots::math::{Pose, pose_from_wire};
use serde::{Deserialize, Serialize};

/// One of iCub's two hands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Hand {
    /// The left hand (left arm chain).
    Left,
    /// The right hand (right arm chain).
    Right,
}

impl Hand {
    /// Both hands, right first.
    pub const BOTH: [Hand; 2] = [Hand::Right, Hand::Left];

    /// The word on the wire: `left` or `right`.
    pub fn word(self) -> &'static str {
        match self {
            Hand::Left => "left",
            Hand::Right => "right",
        }
    }

    /// The arm chain that carries it.
    pub fn arm(self) -> Part {
        match self {
            Hand::Left => Part::LeftArm,
            Hand::Right => Part::RightArm,
        }
    }

    /// The sign that mirrors a right-hand quantity to this hand (+1 right, -1 left).
    pub fn sign(self) -> f64 {
        match self {
            Hand::Left => -1.0,
            Hand::Right => 1.0,
        }
    }
}

impl fmt::Display for Hand {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.word())
    }
}

impl FromStr for Hand {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "left" => Ok(Hand::Left),
            "right" => Ok(Hand::Right),
            other => Err(format!("a hand is left or right, not {other:?}")),
        }
    }
}

/// The numbers cardinal-points-grasp keeps per hand, in the hand (palm) frame of the arm
/// chain: x along the fingers, y from the thumb side, z out of the right palm (into the left
/// palm). Lengths in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HandGeometry {
    /// The transform post-multiplied to every candidate (`grasp_trsfm_*`): translation and
    /// axis-angle, `x y z ax ay az theta` (right: 1 cm back along x and -38 deg about y,
    /// the wrist pitch that keeps the thumb clear).
    pub grasp_transform: [f64; 7],
    /// The hand's box in its frame, `xmin xmax ymin ymax zmin zmax`
    /// (`grasp_bounding_box_*`): checked against the table and the other objects.
    pub bounding_box: [f64; 6],
    /// The approach offset handed on with a grasp (`approach_*`, actionsRenderingEngine's
    /// `dx dy dz pitch_deg` in the hand frame).
    pub approach: [f64; 4],
}

impl HandGeometry {
    /// cardinal-points-grasp's `config-icub.ini` values for `hand`.
    pub fn icub(hand: Hand) -> Self {
        match hand {
            Hand::Right => Self {
                grasp_transform: [-0.01, 0.0, 0.0, 0.0, 1.0, 0.0, -0.663_225_116],
                bounding_box: [0.0, 0.05, -0.05, 0.05, 0.0, 0.05],
                approach: [-0.05, 0.0, -0.05, 0.0],
            },
            Hand::Left => Self {
                grasp_transform: [0.01, 0.0, 0.0, 0.0, 1.0, 0.0, -2.478_367_538],
                bounding_box: [0.0, 0.05, -0.05, 0.05, -0.05, 0.0],
                approach: [-0.05, 0.0, 0.05, 0.0],
            },
        }
    }

    /// The grasp transform as a pose, `None` if it is not finite or its axis is zero.
    pub fn transform(&self) -> Option<Pose> {
        pose_from_wire(&self.grasp_transform)
    }

    /// The height (root z) of the lowest corner of the hand's box with the hand at `pose`.
    pub fn lowest_corner(&self, pose: &Pose) -> f64 {
        let b = self.bounding_box;
        let mut lowest = f64::INFINITY;
        for &x in &b[0..2] {
            for &y in &b[2..4] {
                for &z in &b[4..6] {
                    lowest = lowest.min((pose * nalgebra::Point3::new(x, y, z)).z);
                }
            }
        }
        lowest
    }

    /// The box's half extents and its centre in the hand frame.
    pub fn box_half_extents_and_centre(&self) -> ([f64; 3], [f64; 3]) {
        let b = self.bounding_box;
        (
            [
                0.5 * (b[1] - b[0]),
                0.5 * (b[3] - b[2]),
                0.5 * (b[5] - b[4]),
            ],
            [
                0.5 * (b[0] + b[1]),
                0.5 * (b[2] + b[3]),
                0.5 * (b[4] + b[5]),
            ],
        )
    }
}

impl Default for HandGeometry {
    fn default() -> Self {
        Self::icub(Hand::Right)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_words_round_trip_and_bad_words_are_errors() {
        for h in Hand::BOTH {
            assert_eq!(h.word().parse::<Hand>().unwrap(), h);
        }
        assert!("both".parse::<Hand>().is_err());
    }

    #[test]
    fn the_right_transform_pitches_the_wrist_by_38_degrees() {
        let t = HandGeometry::icub(Hand::Right).transform().unwrap();
        assert!((t.rotation.angle().to_degrees() - 38.0).abs() < 1e-6);
        assert!((t.translation.vector.x + 0.01).abs() < 1e-12);
        let (half, centre) = HandGeometry::icub(Hand::Left).box_half_extents_and_centre();
        assert_eq!(half, [0.025, 0.05, 0.025]);
        assert_eq!(centre, [0.025, 0.0, -0.025]);
    }
}

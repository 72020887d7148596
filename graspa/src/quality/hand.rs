//! Hand models as data: a palm box and fingers, each a rigid body that slides (gripper pads)
//! or turns about one joint (iCub's fingers) until it touches the object. Read from RON files
//! (`graspa/hands/*.ron`, described in `graspa/hands/README.md`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::QualityError;

/// A hand: a palm and fingers, all in the hand frame (m, rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandModel {
    /// The name, e.g. `parallel-jaw`.
    pub name: String,
    /// The palm (it never moves, and only counts for collisions).
    pub palm: BoxShape,
    /// The widest object (m) the open hand closes around: an object whose narrower
    /// horizontal side is wider is not graspable (S2 = 0) in the virtual benchmark.
    pub opening: f64,
    /// How far (m) a pad's grid point may be from the surface and still count as touching
    /// (the pad's compliance). Default 0.002.
    #[serde(default = "default_tolerance")]
    pub contact_tolerance: f64,
    /// The fingers, closing all at once with equal velocity, each stopping at its first
    /// contact with the object.
    pub fingers: Vec<Finger>,
}

fn default_tolerance() -> f64 {
    0.002
}

/// An axis-aligned box in the hand frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxShape {
    /// Its centre (m).
    pub center: [f64; 3],
    /// Its half extents along x, y, z (m).
    pub half_extents: [f64; 3],
}

/// The rigid body of a finger, at its open position, in the hand frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum FingerShape {
    /// A capsule: the segment from `a` to `b` swept by a ball of `radius` (m).
    Capsule {
        /// One end of the axis.
        a: [f64; 3],
        /// The other end (the fingertip).
        b: [f64; 3],
        /// The radius.
        radius: f64,
    },
    /// An axis-aligned box (a gripper pad).
    Box(BoxShape),
}

/// How a finger closes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Motion {
    /// Translation along `direction` (normalised on load) by at most `travel` (m).
    Prismatic {
        /// The closing direction.
        direction: [f64; 3],
        /// The largest travel.
        travel: f64,
    },
    /// Rotation by at most `range` (rad, right-hand rule) about the axis through `origin`
    /// along `axis` (normalised on load).
    Revolute {
        /// A point of the joint axis.
        origin: [f64; 3],
        /// The axis direction.
        axis: [f64; 3],
        /// The largest rotation.
        range: f64,
    },
}

/// Where a finger's contacts come from.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum ContactSampling {
    /// One contact at the first touch point (GraspStudio's contacts).
    #[default]
    Single,
    /// A `rows` x `cols` grid of points over the box face that leads the motion; each point
    /// within [`HandModel::contact_tolerance`] of the surface along the closing direction is a
    /// contact (GRASPA thesis 4.5.2: single point contacts misjudge flat pads). Box and
    /// prismatic fingers only.
    Grid {
        /// Points along the first in-face axis (the lower-index hand axis of the face).
        rows: usize,
        /// Points along the second in-face axis.
        cols: usize,
    },
}

/// One finger.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Finger {
    /// The name, e.g. `index`.
    pub name: String,
    /// The body at the open position.
    pub shape: FingerShape,
    /// How it closes.
    pub motion: Motion,
    /// Where its contacts come from (default [`ContactSampling::Single`]).
    #[serde(default)]
    pub contacts: ContactSampling,
}

const PARALLEL_JAW: &str = include_str!("../../hands/parallel_jaw.ron");
const ICUB: &str = include_str!("../../hands/icub_hand.ron");

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (finite(&v) && n > 1e-12).then(|| v.map(|x| x / n))
}

impl HandModel {
    /// A hand from RON text, checked and with its directions normalised.
    ///
    /// # Errors
    /// [`QualityError::HandParse`] when the text is not a hand, [`QualityError::InvalidHand`]
    /// when a value is unusable.
    pub fn from_ron(text: &str) -> Result<Self, QualityError> {
        let hand: HandModel = ron::from_str(text).map_err(|source| QualityError::HandParse {
            path: None,
            source: Box::new(source),
        })?;
        hand.validated()
    }

    /// A hand from a RON file.
    ///
    /// # Errors
    /// [`QualityError::Io`] when the file cannot be read, [`QualityError::HandParse`] (with
    /// the path, line and column) when it is not a hand, else as [`HandModel::from_ron`].
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, QualityError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| QualityError::Io {
            path: path.to_owned(),
            source,
        })?;
        let hand: HandModel = ron::from_str(&text).map_err(|source| QualityError::HandParse {
            path: Some(path.to_owned()),
            source: Box::new(source),
        })?;
        log::debug!("hand {:?} from {}", hand.name, path.display());
        hand.validated()
    }

    /// A hand shipped with the crate: `parallel-jaw` (`hands/parallel_jaw.ron`) or `icub`
    /// (`hands/icub_hand.ron`).
    ///
    /// # Errors
    /// [`QualityError::UnknownHand`] for another name.
    pub fn builtin(name: &str) -> Result<Self, QualityError> {
        match name {
            "parallel-jaw" => Self::from_ron(PARALLEL_JAW),
            "icub" => Self::from_ron(ICUB),
            other => Err(QualityError::UnknownHand(other.to_owned())),
        }
    }

    /// A parallel-jaw gripper in the layout of `hands/parallel_jaw.ron`: pads of `pad_width`
    /// (along x) by `pad_height` (along z), 8 mm thick, their inner faces `opening` apart
    /// (along y) when open, each with a `grid` x `grid` contact grid.
    ///
    /// # Errors
    /// [`QualityError::InvalidHand`] for non-positive sizes or a zero grid.
    pub fn parallel_jaw(
        opening: f64,
        pad_width: f64,
        pad_height: f64,
        grid: usize,
    ) -> Result<Self, QualityError> {
        let mut hand = Self::builtin("parallel-jaw")?;
        let t = 0.004;
        for (finger, side) in hand.fingers.iter_mut().zip([1.0, -1.0]) {
            finger.shape = FingerShape::Box(BoxShape {
                center: [0.0, side * (0.5 * opening + t), 0.0],
                half_extents: [0.5 * pad_width, t, 0.5 * pad_height],
            });
            finger.motion = Motion::Prismatic {
                direction: [0.0, -side, 0.0],
                travel: 0.5 * opening,
            };
            finger.contacts = ContactSampling::Grid {
                rows: grid,
                cols: grid,
            };
        }
        hand.palm.half_extents[1] = hand.palm.half_extents[1].max(0.5 * opening + 2.0 * t);
        hand.opening = opening;
        hand.validated()
    }

    fn validated(mut self) -> Result<Self, QualityError> {
        let bad = |what: String| Err(QualityError::InvalidHand(what));
        let box_ok = |b: &BoxShape| {
            finite(&b.center) && b.half_extents.iter().all(|&h| h > 0.0 && h.is_finite())
        };
        if !box_ok(&self.palm) {
            return bad("the palm needs a finite centre and positive half extents".into());
        }
        if !(self.opening > 0.0 && self.opening.is_finite()) {
            return bad("opening must be a positive width in metres".into());
        }
        if !(self.contact_tolerance >= 0.0 && self.contact_tolerance.is_finite()) {
            return bad("contact_tolerance must be finite and not negative".into());
        }
        if self.fingers.is_empty() {
            return bad("a hand needs at least one finger".into());
        }
        for f in &mut self.fingers {
            let name = f.name.clone();
            match &f.shape {
                FingerShape::Capsule { a, b, radius } => {
                    if !(finite(a) && finite(b) && *radius > 0.0 && radius.is_finite()) {
                        return bad(format!(
                            "finger {name}: capsule ends must be finite, radius positive"
                        ));
                    }
                }
                FingerShape::Box(b) => {
                    if !box_ok(b) {
                        return bad(format!("finger {name}: box needs positive half extents"));
                    }
                }
            }
            match &mut f.motion {
                Motion::Prismatic { direction, travel } => {
                    let Some(d) = unit(*direction) else {
                        return bad(format!(
                            "finger {name}: the direction is zero or not finite"
                        ));
                    };
                    *direction = d;
                    if !(*travel > 0.0 && travel.is_finite()) {
                        return bad(format!("finger {name}: travel must be positive"));
                    }
                }
                Motion::Revolute {
                    origin,
                    axis,
                    range,
                } => {
                    let Some(d) = unit(*axis) else {
                        return bad(format!("finger {name}: the axis is zero or not finite"));
                    };
                    *axis = d;
                    if !(finite(origin) && *range > 0.0 && range.is_finite()) {
                        return bad(format!("finger {name}: origin finite, range positive"));
                    }
                }
            }
            if let ContactSampling::Grid { rows, cols } = f.contacts {
                if !(1..=32).contains(&rows) || !(1..=32).contains(&cols) {
                    return bad(format!("finger {name}: grid rows and cols in 1..=32"));
                }
                if !matches!(
                    (&f.shape, &f.motion),
                    (FingerShape::Box(_), Motion::Prismatic { .. })
                ) {
                    return bad(format!(
                        "finger {name}: a contact grid needs a box on a prismatic joint"
                    ));
                }
            }
        }
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_hands_load() {
        let pj = HandModel::builtin("parallel-jaw").unwrap();
        assert_eq!(pj.fingers.len(), 2);
        let icub = HandModel::builtin("icub").unwrap();
        assert_eq!(icub.fingers.len(), 4);
        assert!(matches!(
            HandModel::builtin("shadow"),
            Err(QualityError::UnknownHand(_))
        ));
    }

    #[test]
    fn unknown_keys_and_bad_values_are_refused() {
        let text = PARALLEL_JAW.replacen("contact_tolerance", "contact_tolerence", 1);
        assert!(matches!(
            HandModel::from_ron(&text),
            Err(QualityError::HandParse { .. })
        ));
        let text = PARALLEL_JAW.replacen("travel: 0.04", "travel: -0.04", 1);
        assert!(matches!(
            HandModel::from_ron(&text),
            Err(QualityError::InvalidHand(_))
        ));
    }

    #[test]
    fn custom_parallel_jaw() {
        let h = HandModel::parallel_jaw(0.1, 0.03, 0.02, 4).unwrap();
        let FingerShape::Box(b) = h.fingers[0].shape else {
            panic!("a box pad")
        };
        assert!((b.center[1] - b.half_extents[1] - 0.05).abs() < 1e-12);
        assert_eq!(h.opening, 0.1);
        assert!(HandModel::parallel_jaw(0.1, 0.0, 0.02, 3).is_err());
    }
}

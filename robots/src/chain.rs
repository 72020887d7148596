//! Serial kinematic chains of revolute joints: forward kinematics and geometric Jacobians.
//!
//! A chain is `base · Π (origin_i · R(axis_i, q_i + offset_i)) · tip`. Denavit-Hartenberg
//! tables (iKin) and URDF joint lists both map onto it, so every algorithm works on either.

use thiserror::Error;

use crate::math::{Jacobian, Pose, Vector3, rotation_about};

/// One revolute joint.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name (`r_shoulder_pitch`, ...).
    pub name: String,
    /// Fixed transform from the previous joint's frame (after its rotation), or from the
    /// chain base, to this joint's frame.
    pub origin: Pose,
    /// Rotation axis in this joint's frame (unit).
    pub axis: Vector3,
    /// Added to the joint value before rotating (iKin's DH offset), radians.
    pub offset: f64,
    /// Lowest joint value, radians.
    pub min: f64,
    /// Highest joint value, radians.
    pub max: f64,
}

/// Why a chain or a joint vector was refused.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum ChainError {
    /// The joint vector has the wrong length.
    #[error("expected {expected} joint values, got {got}")]
    WrongLength {
        /// The chain's number of joints.
        expected: usize,
        /// The number given.
        got: usize,
    },
    /// A joint value is NaN or infinite.
    #[error("joint {index} is not a finite number ({value})")]
    NotFinite {
        /// Which joint.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// A joint's limits are inverted or not finite, or its axis is zero.
    #[error("joint {name}: {reason}")]
    BadJoint {
        /// The joint.
        name: String,
        /// What is wrong.
        reason: String,
    },
}

/// A serial chain of revolute joints with limits and a mask of free joints.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    name: String,
    base: Pose,
    joints: Vec<Joint>,
    tip: Pose,
    free: Vec<bool>,
}

impl Chain {
    /// A chain from its base transform (iKin's H0), joints and tip transform (HN). All
    /// joints start free.
    ///
    /// # Errors
    /// [`ChainError::BadJoint`] for a zero axis or limits that are inverted or not finite.
    pub fn new(
        name: impl Into<String>,
        base: Pose,
        joints: Vec<Joint>,
        tip: Pose,
    ) -> Result<Self, ChainError> {
        let mut joints = joints;
        for j in &mut joints {
            let bad = |reason: &str| ChainError::BadJoint {
                name: j.name.clone(),
                reason: reason.to_owned(),
            };
            if !(j.min.is_finite() && j.max.is_finite() && j.min <= j.max) {
                return Err(bad("limits must be finite with min <= max"));
            }
            let norm = j.axis.norm();
            if !(norm > 1e-12 && norm.is_finite() && j.offset.is_finite()) {
                return Err(bad("the axis must be non-zero and the offset finite"));
            }
            j.axis /= norm;
        }
        let free = vec![true; joints.len()];
        Ok(Self {
            name: name.into(),
            base,
            joints,
            tip,
            free,
        })
    }

    /// The chain's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Number of joints.
    pub fn len(&self) -> usize {
        self.joints.len()
    }

    /// Whether the chain has no joint.
    pub fn is_empty(&self) -> bool {
        self.joints.is_empty()
    }

    /// The joints, base first.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The base transform (root frame to the first joint's parent frame).
    pub fn base(&self) -> &Pose {
        &self.base
    }

    /// The tip transform (last joint frame to the end effector).
    pub fn tip(&self) -> &Pose {
        &self.tip
    }

    /// Replaces the tip transform (e.g. a tool or the camera alignment of `icubEyes.ini`).
    pub fn set_tip(&mut self, tip: Pose) {
        self.tip = tip;
    }

    /// Which joints are free (iKin's DOF mask); blocked joints keep the value they are given.
    pub fn free(&self) -> &[bool] {
        &self.free
    }

    /// Frees or blocks joint `index`; out-of-range indices are ignored and reported as false.
    pub fn set_free(&mut self, index: usize, free: bool) -> bool {
        match self.free.get_mut(index) {
            Some(f) => {
                *f = free;
                true
            }
            None => false,
        }
    }

    /// Sets every joint's limits, radians.
    ///
    /// # Errors
    /// [`ChainError::WrongLength`] or [`ChainError::BadJoint`]; the chain is unchanged then.
    pub fn set_limits(&mut self, limits: &[(f64, f64)]) -> Result<(), ChainError> {
        if limits.len() != self.joints.len() {
            return Err(ChainError::WrongLength {
                expected: self.joints.len(),
                got: limits.len(),
            });
        }
        if let Some((j, _)) = self
            .joints
            .iter()
            .zip(limits)
            .find(|(_, (lo, hi))| !(lo.is_finite() && hi.is_finite() && lo <= hi))
        {
            return Err(ChainError::BadJoint {
                name: j.name.clone(),
                reason: "limits must be finite with min <= max".into(),
            });
        }
        for (j, (lo, hi)) in self.joints.iter_mut().zip(limits) {
            j.min = *lo;
            j.max = *hi;
        }
        Ok(())
    }

    /// Checks a joint vector's length and values.
    ///
    /// # Errors
    /// [`ChainError::WrongLength`] or [`ChainError::NotFinite`].
    pub fn check(&self, q: &[f64]) -> Result<(), ChainError> {
        if q.len() != self.joints.len() {
            return Err(ChainError::WrongLength {
                expected: self.joints.len(),
                got: q.len(),
            });
        }
        match q.iter().position(|v| !v.is_finite()) {
            Some(index) => Err(ChainError::NotFinite {
                index,
                value: q[index],
            }),
            None => Ok(()),
        }
    }

    /// Whether every joint value is within its limits (with `slack` radians of tolerance).
    pub fn within_limits(&self, q: &[f64], slack: f64) -> bool {
        q.len() == self.joints.len()
            && self
                .joints
                .iter()
                .zip(q)
                .all(|(j, v)| *v >= j.min - slack && *v <= j.max + slack)
    }

    /// A joint vector inside the limits: joint `i` is `min + u_i (max - min)` for the values
    /// `u_i` in [0, 1] that `unit` returns in turn (e.g. a seeded random number generator's,
    /// for uniformly random postures).
    pub fn sample(&self, mut unit: impl FnMut() -> f64) -> Vec<f64> {
        self.joints
            .iter()
            .map(|j| (j.min + unit().clamp(0.0, 1.0) * (j.max - j.min)).min(j.max))
            .collect()
    }

    /// Clamps a joint vector into the limits.
    pub fn clamp(&self, q: &mut [f64]) {
        for (j, v) in self.joints.iter().zip(q.iter_mut()) {
            *v = v.clamp(j.min, j.max);
        }
    }

    /// The end-effector pose in the root frame.
    ///
    /// # Errors
    /// [`ChainError`] for a joint vector of the wrong length or with a non-finite value.
    ///
    /// # Example
    /// ```
    /// use iolite_robots::{Chain, Joint, math::{Pose, Vector3}};
    /// let link = |x: f64| Joint {
    ///     name: "j".into(), origin: Pose::translation(x, 0.0, 0.0), axis: Vector3::z(),
    ///     offset: 0.0, min: -3.0, max: 3.0,
    /// };
    /// // A planar two-link arm of 1 m links, tip 1 m beyond the second joint.
    /// let arm = Chain::new("planar", Pose::identity(), vec![link(0.0), link(1.0)], Pose::translation(1.0, 0.0, 0.0))?;
    /// let p = arm.fk(&[std::f64::consts::FRAC_PI_2, 0.0])?.translation.vector;
    /// assert!((p.y - 2.0).abs() < 1e-12 && p.x.abs() < 1e-12);
    /// # Ok::<(), iolite_robots::ChainError>(())
    /// ```
    pub fn fk(&self, q: &[f64]) -> Result<Pose, ChainError> {
        self.check(q)?;
        Ok(self.fk_unchecked(q))
    }

    /// [`Chain::fk`] without the checks, for inner loops whose `q` is known to be valid.
    pub fn fk_unchecked(&self, q: &[f64]) -> Pose {
        let mut t = self.base;
        for (j, v) in self.joints.iter().zip(q) {
            t = t * j.origin * rotation_about(&j.axis, v + j.offset);
        }
        t * self.tip
    }

    /// The pose of every joint frame (after its rotation), base first; the last entry is the
    /// end effector. `frames(q)[i]` is the frame of link `i` in iKin's numbering.
    ///
    /// # Errors
    /// As [`Chain::fk`].
    pub fn frames(&self, q: &[f64]) -> Result<Vec<Pose>, ChainError> {
        self.check(q)?;
        let mut t = self.base;
        let mut out = Vec::with_capacity(self.joints.len() + 1);
        for (j, v) in self.joints.iter().zip(q) {
            t = t * j.origin * rotation_about(&j.axis, v + j.offset);
            out.push(t);
        }
        out.push(t * self.tip);
        Ok(out)
    }

    /// The end-effector pose and the geometric Jacobian (6 x n, root frame: linear velocity
    /// of the end effector, then angular velocity) at `q`. Columns of blocked joints are
    /// included; solvers drop them.
    ///
    /// # Errors
    /// As [`Chain::fk`].
    pub fn jacobian(&self, q: &[f64]) -> Result<(Pose, Jacobian), ChainError> {
        self.check(q)?;
        let mut j = Jacobian::zeros(self.joints.len());
        Ok((self.jacobian_into(q, &mut j), j))
    }

    /// Writes the Jacobian at `q` into `out` (6 x n) and returns the end-effector pose, with
    /// no checks and no allocation.
    pub fn jacobian_into(&self, q: &[f64], out: &mut Jacobian) -> Pose {
        let n = self.joints.len();
        let mut t = self.base;
        // Joint origins and world axes, kept in the output columns until the tip is known.
        let mut origins = [Vector3::zeros(); 32];
        let mut heap = Vec::new();
        let store: &mut [Vector3] = if n <= origins.len() {
            &mut origins[..n]
        } else {
            heap.resize(n, Vector3::zeros());
            &mut heap
        };
        for (i, (jt, v)) in self.joints.iter().zip(q).enumerate() {
            t *= jt.origin;
            let z = t.rotation * jt.axis;
            store[i] = t.translation.vector;
            out[(3, i)] = z.x;
            out[(4, i)] = z.y;
            out[(5, i)] = z.z;
            t *= rotation_about(&jt.axis, v + jt.offset);
        }
        let end = t * self.tip;
        let pe = end.translation.vector;
        for (i, o) in store.iter().enumerate() {
            let z = Vector3::new(out[(3, i)], out[(4, i)], out[(5, i)]);
            let lin = z.cross(&(pe - o));
            out[(0, i)] = lin.x;
            out[(1, i)] = lin.y;
            out[(2, i)] = lin.z;
        }
        end
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn wiggly() -> Chain {
        let joint = |i: usize| Joint {
            name: format!("j{i}"),
            origin: Pose::from_parts(
                nalgebra::Translation3::new(0.1 * i as f64, 0.05, -0.02 * i as f64),
                UnitQuaternion::from_euler_angles(0.3 * i as f64, -0.2, 0.1 * i as f64),
            ),
            axis: Vector3::new(0.2 * i as f64, 1.0, 0.5),
            offset: 0.1 * i as f64,
            min: -2.0,
            max: 2.0,
        };
        Chain::new(
            "wiggly",
            Pose::translation(0.0, 0.0, 0.3),
            (0..7).map(joint).collect(),
            Pose::translation(0.05, 0.0, 0.1),
        )
        .unwrap()
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let chain = wiggly();
        let q = [0.3, -0.5, 0.8, 0.1, -1.2, 0.6, 0.2];
        let (pose, j) = chain.jacobian(&q).unwrap();
        let h = 1e-7;
        for i in 0..q.len() {
            let mut qp = q;
            qp[i] += h;
            let p2 = chain.fk(&qp).unwrap();
            let dp = (p2.translation.vector - pose.translation.vector) / h;
            let dr = (p2.rotation * pose.rotation.inverse()).scaled_axis() / h;
            for k in 0..3 {
                assert!((dp[k] - j[(k, i)]).abs() < 1e-6, "linear {k} of joint {i}");
                assert!(
                    (dr[k] - j[(3 + k, i)]).abs() < 1e-6,
                    "angular {k} of joint {i}"
                );
            }
        }
    }

    #[test]
    fn frames_end_at_the_fk_pose() {
        let chain = wiggly();
        let q = [0.1; 7];
        let frames = chain.frames(&q).unwrap();
        assert_eq!(frames.len(), 8);
        let fk = chain.fk(&q).unwrap();
        assert!((frames[7].translation.vector - fk.translation.vector).norm() < 1e-15);
    }

    #[test]
    fn bad_input_is_refused() {
        let chain = wiggly();
        assert_eq!(
            chain.fk(&[0.0; 3]),
            Err(ChainError::WrongLength {
                expected: 7,
                got: 3
            })
        );
        let mut q = [0.0; 7];
        q[4] = f64::NAN;
        assert!(matches!(
            chain.fk(&q),
            Err(ChainError::NotFinite { index: 4, .. })
        ));
        let bad = Joint {
            name: "x".into(),
            origin: Pose::identity(),
            axis: Vector3::zeros(),
            offset: 0.0,
            min: 0.0,
            max: 1.0,
        };
        assert!(Chain::new("bad", Pose::identity(), vec![bad], Pose::identity()).is_err());
    }
}

//! The solver's state (chain, DOF mask, tolerances, rest posture) and its queries, with
//! iKin's units on the wire: poses `x y z ax ay az theta` (m, axis-angle rad), joints in
//! degrees.

use iolite_robots::ik::{IkOptions, IkSolution, RestPosture, Target, solve, solve_batch};
use iolite_robots::math::{self, Pose, pose_to_wire};
use iolite_robots::{Chain, Kinematics, Part};

/// Full pose or position only, as iKin's `pose full|xyz`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoseMode {
    /// Position and orientation.
    Full,
    /// Position only.
    Xyz,
}

/// An arm's solver.
#[derive(Debug, Clone)]
pub struct ArmSolver {
    chain: Chain,
    /// IK options (tolerances, iterations, rest posture).
    pub options: IkOptions,
    /// Default pose mode of `ask` requests without a `pose` group.
    pub mode: PoseMode,
    /// The last solution, the warm start of the next request that gives no `q`.
    last_q: Vec<f64>,
}

/// One answer on the wire: the reached pose (7 values) and the joints (degrees).
#[derive(Debug, Clone, PartialEq)]
pub struct WireAnswer {
    /// `x y z ax ay az theta`.
    pub x: [f64; 7],
    /// Joint values, degrees, chain order.
    pub q_deg: Vec<f64>,
    /// The solver's verdict.
    pub ok: bool,
    /// Position error, m.
    pub pos_err: f64,
    /// Orientation error, rad.
    pub ori_err: f64,
}

/// A pose in iKin's wire form `x y z ax ay az theta`.
///
/// # Errors
/// A reason when a value is not finite or the axis is zero with a non-zero angle.
pub fn pose_from_wire(v: &[f64; 7]) -> Result<Pose, String> {
    math::pose_from_wire(v)
        .ok_or_else(|| "the pose has a non-finite value or a zero rotation axis".to_owned())
}

impl ArmSolver {
    /// The solver of `part` (an arm) of `model`, with iKin's configured defaults: torso
    /// blocked (`dof (0 0 0 1 1 1 1 1 1 1)`) and pulled towards 0 when released.
    ///
    /// # Errors
    /// A reason for a part that is not an arm or a broken model.
    pub fn new(part: Part, model: &Kinematics) -> Result<Self, String> {
        if !matches!(part, Part::RightArm | Part::LeftArm) {
            return Err(format!("{part} is not an arm"));
        }
        let mut chain = model.arm(part).map_err(|e| e.to_string())?;
        for i in 0..3 {
            chain.set_free(i, false);
        }
        let n = chain.len();
        let mut weights = vec![0.0; n];
        weights[..3].fill(1.0);
        let options = IkOptions {
            rest: Some(RestPosture {
                q: vec![0.0; n],
                weights,
            }),
            ..IkOptions::default()
        };
        let mut last_q = vec![0.0; n];
        chain.clamp(&mut last_q);
        Ok(Self {
            chain,
            options,
            mode: PoseMode::Full,
            last_q,
        })
    }

    /// The chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// The DOF mask, 1 free / 0 blocked.
    pub fn dof(&self) -> Vec<i64> {
        self.chain.free().iter().map(|f| i64::from(*f)).collect()
    }

    /// Sets the DOF mask (iKin: 1 free, 0 blocked, 2 unchanged).
    ///
    /// # Errors
    /// A reason for a mask of the wrong length or with other values.
    pub fn set_dof(&mut self, mask: &[i64]) -> Result<(), String> {
        if mask.len() != self.chain.len() {
            return Err(format!("dof needs {} values", self.chain.len()));
        }
        if let Some(bad) = mask.iter().find(|m| !(0..=2).contains(*m)) {
            return Err(format!("dof values are 0, 1 or 2, not {bad}"));
        }
        for (i, m) in mask.iter().enumerate() {
            if *m != 2 {
                self.chain.set_free(i, *m == 1);
            }
        }
        Ok(())
    }

    /// Limits of joint `i`, degrees.
    pub fn limits_deg(&self, i: usize) -> Option<(f64, f64)> {
        self.chain
            .joints()
            .get(i)
            .map(|j| (j.min.to_degrees(), j.max.to_degrees()))
    }

    /// Sets the limits of joint `i`, degrees.
    ///
    /// # Errors
    /// A reason for an unknown joint or inverted limits.
    pub fn set_limits_deg(&mut self, i: usize, min: f64, max: f64) -> Result<(), String> {
        let mut limits: Vec<(f64, f64)> =
            self.chain.joints().iter().map(|j| (j.min, j.max)).collect();
        let slot = limits.get_mut(i).ok_or_else(|| format!("no joint {i}"))?;
        *slot = (min.to_radians(), max.to_radians());
        self.chain.set_limits(&limits).map_err(|e| e.to_string())
    }

    fn q0(&self, q_deg: Option<&[f64]>) -> Result<Vec<f64>, String> {
        match q_deg {
            None => Ok(self.last_q.clone()),
            Some(q) if q.len() == self.chain.len() && q.iter().all(|v| v.is_finite()) => {
                Ok(q.iter().map(|v| v.to_radians()).collect())
            }
            Some(q) => Err(format!(
                "q needs {} finite values, got {}",
                self.chain.len(),
                q.len()
            )),
        }
    }

    fn target(&self, x: &[f64; 7], mode: PoseMode) -> Result<Target, String> {
        let pose = pose_from_wire(x)?;
        Ok(match mode {
            PoseMode::Full => Target::Pose(pose),
            PoseMode::Xyz => Target::Position(pose.translation.vector),
        })
    }

    fn wire(&self, s: IkSolution) -> WireAnswer {
        WireAnswer {
            x: pose_to_wire(&s.pose),
            q_deg: s.q.iter().map(|v| v.to_degrees()).collect(),
            ok: s.ok,
            pos_err: s.pos_err,
            ori_err: s.ori_err,
        }
    }

    /// `askForPose`: the joints that reach `x` from `q_deg` (or the last solution).
    ///
    /// # Errors
    /// A reason for a malformed pose or q.
    pub fn ask(
        &mut self,
        x: &[f64; 7],
        mode: Option<PoseMode>,
        q_deg: Option<&[f64]>,
    ) -> Result<WireAnswer, String> {
        let q0 = self.q0(q_deg)?;
        let target = self.target(x, mode.unwrap_or(self.mode))?;
        let s = solve(&self.chain, &target, &q0, &self.options).map_err(|e| e.to_string())?;
        self.last_q = s.q.clone();
        Ok(self.wire(s))
    }

    /// Many targets at once, in parallel, all from the same start.
    ///
    /// # Errors
    /// A reason for a malformed pose or q (the whole batch is refused).
    pub fn ask_batch(
        &self,
        xs: &[[f64; 7]],
        mode: Option<PoseMode>,
        q_deg: Option<&[f64]>,
    ) -> Result<Vec<WireAnswer>, String> {
        let q0 = self.q0(q_deg)?;
        let mode = mode.unwrap_or(self.mode);
        let targets: Vec<Target> = xs
            .iter()
            .map(|x| self.target(x, mode))
            .collect::<Result<_, _>>()?;
        solve_batch(&self.chain, &targets, &q0, &self.options)
            .into_iter()
            .map(|r| r.map(|s| self.wire(s)).map_err(|e| e.to_string()))
            .collect()
    }

    /// The rest posture as (degrees, weights).
    pub fn rest(&self) -> (Vec<f64>, Vec<f64>) {
        match &self.options.rest {
            Some(r) => (
                r.q.iter().map(|v| v.to_degrees()).collect(),
                r.weights.clone(),
            ),
            None => (vec![0.0; self.chain.len()], vec![0.0; self.chain.len()]),
        }
    }

    /// Sets the rest posture (degrees) or its weights; `None` keeps the other part.
    ///
    /// # Errors
    /// A reason for a vector of the wrong length or with non-finite values.
    pub fn set_rest(
        &mut self,
        q_deg: Option<&[f64]>,
        weights: Option<&[f64]>,
    ) -> Result<(), String> {
        let n = self.chain.len();
        let (mut q, mut w) = self.rest();
        for (v, src, what) in [
            (&mut q, q_deg, "rest_pos"),
            (&mut w, weights, "rest_weights"),
        ] {
            if let Some(s) = src {
                if s.len() != n
                    || !s
                        .iter()
                        .all(|x| x.is_finite() && (what == "rest_pos" || *x >= 0.0))
                {
                    return Err(format!(
                        "{what} needs {n} finite values{}",
                        if what == "rest_weights" { " >= 0" } else { "" }
                    ));
                }
                *v = s.to_vec();
            }
        }
        self.options.rest = Some(RestPosture {
            q: q.iter().map(|v| v.to_radians()).collect(),
            weights: w,
        });
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iolite_robots::Version;

    #[test]
    fn ask_reaches_a_reachable_pose_and_reports_an_unreachable_one() {
        let mut s = ArmSolver::new(Part::RightArm, &Kinematics::dh(Version::default())).unwrap();
        let q_deg = [0.0, 0.0, 0.0, -40.0, 30.0, 20.0, 60.0, 10.0, -20.0, 5.0];
        let q: Vec<f64> = q_deg.iter().map(|v: &f64| v.to_radians()).collect();
        let goal = pose_to_wire(&s.chain().fk(&q).unwrap());
        let a = s.ask(&goal, None, None).unwrap();
        assert!(a.ok, "{a:?}");
        assert!(a.pos_err <= 1e-4 && a.ori_err <= 1e-3);
        assert!(
            a.q_deg[..3].iter().all(|v| *v == 0.0),
            "the torso is blocked by default"
        );
        let far = [-2.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let b = s.ask(&far, Some(PoseMode::Xyz), Some(&q_deg)).unwrap();
        assert!(!b.ok && b.pos_err > 1.0);
        assert!(
            s.ask(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0], None, None)
                .is_err()
        );
        assert!(s.ask(&goal, None, Some(&[0.0; 3])).is_err());
    }

    #[test]
    fn settings_round_trip() {
        let mut s = ArmSolver::new(Part::LeftArm, &Kinematics::dh(Version::default())).unwrap();
        s.set_dof(&[1, 0, 1, 2, 2, 2, 2, 2, 2, 2]).unwrap();
        assert_eq!(s.dof(), vec![1, 0, 1, 1, 1, 1, 1, 1, 1, 1]);
        assert!(s.set_dof(&[1, 0]).is_err());
        assert!(s.set_dof(&[3; 10]).is_err());
        s.set_limits_deg(3, -50.0, 0.0).unwrap();
        assert_eq!(s.limits_deg(3), Some((-50.0, 0.0)));
        assert!(s.set_limits_deg(3, 10.0, 0.0).is_err());
        s.set_rest(Some(&[1.0; 10]), None).unwrap();
        assert!((s.rest().0[0] - 1.0).abs() < 1e-12);
        assert_eq!(s.rest().1[0], 1.0);
        assert!(ArmSolver::new(Part::RightEye, &Kinematics::dh(Version::default())).is_err());
    }

    #[test]
    fn wire_poses_round_trip() {
        let x = [0.1, -0.2, 0.3, 0.0, 0.6, 0.8, 1.2];
        let back = pose_to_wire(&pose_from_wire(&x).unwrap());
        for (a, b) in x.iter().zip(back) {
            assert!((a - b).abs() < 1e-12);
        }
        assert!(pose_from_wire(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]).is_err());
        assert!(pose_from_wire(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]).is_err());
    }
}

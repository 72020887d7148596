//! The 11-parameter (6D pose) least-squares problem of Vezzani et al., on SO(3).
//!
//! Coordinates: `[cx, cy, cz, w1, w2, w3, a1, a2, a3, e1, e2]`, where `w` is a rotation
//! increment applied on the right of the current orientation (`R <- R exp([w]x)`) and read
//! as 0 after every step, so there is no Euler singularity and no clipped start. The
//! residual is a [`Residual`] as in the upright problem; there is no table constraint (the
//! pose is free).

use nalgebra::{Point3, Rotation3, SMatrix, SVector, Vector3};

use crate::in_out::Shape;
use crate::lm::LeastSquares;
use crate::residual::Residual;
use crate::superquadric::Superquadric;
use crate::upright::sum_of_squares;

/// Number of coordinates.
pub(crate) const N: usize = 11;

/// An iterate: the coordinates (rotation increment kept at 0) and the orientation.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PosedState {
    /// `[cx, cy, cz, 0, 0, 0, a1, a2, a3, e1, e2]`.
    pub(crate) x: SVector<f64, N>,
    /// Local to root.
    pub(crate) rotation: Rotation3<f64>,
}

/// The problem over one cloud.
pub(crate) struct PosedProblem<'a> {
    /// The points fitted.
    pub(crate) points: &'a [Point3<f64>],
    /// What is minimised.
    pub(crate) residual: Residual,
    /// `sqrt` of the weight of points inside the surface.
    pub(crate) sqrt_inside_penalty: f64,
    /// `sqrt(size_prior * points)`: the weight of the pull on the three semi-axes (0: none).
    pub(crate) size_pull: f64,
    /// Lower bounds of the coordinates (infinite for the increment).
    pub(crate) lower: SVector<f64, N>,
    /// Upper bounds of the coordinates (infinite for the increment).
    pub(crate) upper: SVector<f64, N>,
}

struct Frame {
    centre: Vector3<f64>,
    rotation: Rotation3<f64>,
    shape: Shape,
    sqrt_volume: f64,
}

impl PosedProblem<'_> {
    fn frame(&self, s: &PosedState) -> Frame {
        let axes = [s.x[6], s.x[7], s.x[8]];
        Frame {
            centre: Vector3::new(s.x[0], s.x[1], s.x[2]),
            rotation: s.rotation,
            shape: Shape::new(axes, s.x[9], s.x[10]),
            sqrt_volume: (axes[0] * axes[1] * axes[2]).sqrt(),
        }
    }

    /// The residual of point `p` and its gradient with respect to the coordinates.
    fn residual(&self, f: &Frame, p: &Point3<f64>) -> (f64, [f64; N]) {
        let q = f.rotation.inverse_transform_vector(&(p.coords - f.centre));
        let k = self
            .residual
            .at(&f.shape, f.sqrt_volume, self.sqrt_inside_penalty, &q);
        let dc = -(f.rotation * k.dq);
        let dw = k.dq.cross(&q);
        let jac = [
            dc.x, dc.y, dc.z, dw.x, dw.y, dw.z, k.da[0], k.da[1], k.da[2], k.de1, k.de2,
        ];
        (k.r, jac)
    }

    /// The superquadric of iterate `s`.
    pub(crate) fn superquadric(&self, s: &PosedState) -> Superquadric {
        let f = self.frame(s);
        Superquadric::posed(
            f.centre,
            nalgebra::UnitQuaternion::from_rotation_matrix(&f.rotation),
            f.shape.axes,
            s.x[9],
            s.x[10],
        )
    }
}

impl LeastSquares<N> for PosedProblem<'_> {
    type State = PosedState;

    fn normal_equations(
        &self,
        s: &Self::State,
        jtj: &mut SMatrix<f64, N, N>,
        jtr: &mut SVector<f64, N>,
    ) -> Option<f64> {
        let f = self.frame(s);
        let prior = [6, 7, 8].map(|k| {
            let mut j = [0.0; N];
            j[k] = self.size_pull;
            (self.size_pull * s.x[k], j)
        });
        sum_of_squares(
            self.points
                .iter()
                .map(|p| self.residual(&f, p))
                .chain(prior),
            jtj,
            jtr,
        )
    }

    fn coordinates(&self, s: &Self::State) -> SVector<f64, N> {
        s.x
    }

    fn bounds(&self) -> (&SVector<f64, N>, &SVector<f64, N>) {
        (&self.lower, &self.upper)
    }

    fn step(&self, s: &Self::State, delta: &SVector<f64, N>) -> Self::State {
        let increment = Vector3::new(delta[3], delta[4], delta[5]);
        let mut x = (s.x + delta).sup(&self.lower).inf(&self.upper);
        x.fixed_rows_mut::<3>(3).fill(0.0);
        let mut rotation = s.rotation * Rotation3::new(increment);
        rotation.renormalize();
        PosedState { x, rotation }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn analytic_jacobian_matches_finite_differences() {
        let truth = Superquadric::upright(
            Vector3::new(-0.35, 0.01, -0.1),
            0.3,
            [0.03, 0.04, 0.05],
            0.4,
            0.7,
        )
        .tilted(&Vector3::x_axis(), 0.5);
        let mut points = truth.sample_surface(40);
        for (i, p) in points.iter_mut().enumerate() {
            let scale = 0.7 + 0.021 * i as f64;
            *p = Point3::from(truth.centre + (p.coords - truth.centre) * scale);
        }
        for residual in [Residual::InOut, Residual::Radial, Residual::Normal] {
            let problem = PosedProblem {
                size_pull: 0.3,
                residual,
                points: &points,
                sqrt_inside_penalty: 1.5,
                lower: SVector::repeat(f64::NEG_INFINITY),
                upper: SVector::repeat(f64::INFINITY),
            };
            let state = PosedState {
                x: SVector::<f64, N>::from([
                    -0.352, 0.012, -0.097, 0.0, 0.0, 0.0, 0.032, 0.037, 0.052, 0.45, 0.65,
                ]),
                rotation: Rotation3::from_euler_angles(0.45, 0.1, 0.35),
            };
            let f = problem.frame(&state);
            for p in &points {
                let (_, j) = problem.residual(&f, p);
                for k in 0..N {
                    let h = 1e-6 * state.x[k].abs().max(1e-2);
                    let mut delta = SVector::<f64, N>::zeros();
                    delta[k] = h;
                    let rp = problem
                        .residual(&problem.frame(&problem.step(&state, &delta)), p)
                        .0;
                    let rm = problem
                        .residual(&problem.frame(&problem.step(&state, &-delta)), p)
                        .0;
                    let fd = (rp - rm) / (2.0 * h);
                    assert!(
                        (fd - j[k]).abs() <= 1e-5 * fd.abs() + 1e-8,
                        "{residual:?} coordinate {k}: {fd} vs {}",
                        j[k]
                    );
                }
            }
        }
    }
}

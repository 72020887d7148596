//! The 9-parameter, table-constrained least-squares problem of find-superquadric.
//!
//! Coordinates: `[cx, cy, gap, yaw, a1, a2, a3, e1, e2]`, with the centre height
//! `cz = table_z + gap + a3`, so the table constraint `cz - a3 >= table_z` is the box
//! bound `gap >= 0`. The residual of a point is a [`Residual`], times the root of the
//! inside penalty for points inside the surface.

use nalgebra::{Point3, SMatrix, SVector, Vector3};

use crate::in_out::Shape;
use crate::lm::LeastSquares;
use crate::residual::Residual;
use crate::superquadric::Superquadric;

/// Number of coordinates.
pub(crate) const N: usize = 9;

/// The problem over one cloud.
pub(crate) struct UprightProblem<'a> {
    /// The points fitted.
    pub(crate) points: &'a [Point3<f64>],
    /// The support height the bottom may not go below (m).
    pub(crate) table_z: f64,
    /// What is minimised.
    pub(crate) residual: Residual,
    /// `sqrt` of the weight of points inside the surface.
    pub(crate) sqrt_inside_penalty: f64,
    /// `sqrt(size_prior * points)`: the weight of the pull on the horizontal semi-axes
    /// (0: none).
    pub(crate) size_pull: f64,
    /// Lower bounds of the coordinates.
    pub(crate) lower: SVector<f64, N>,
    /// Upper bounds of the coordinates.
    pub(crate) upper: SVector<f64, N>,
}

/// What every residual of one iterate shares.
struct Frame {
    centre: Vector3<f64>,
    cos: f64,
    sin: f64,
    shape: Shape,
    sqrt_volume: f64,
}

impl UprightProblem<'_> {
    fn frame(&self, x: &SVector<f64, N>) -> Frame {
        let axes = [x[4], x[5], x[6]];
        let (sin, cos) = x[3].sin_cos();
        Frame {
            centre: Vector3::new(x[0], x[1], self.table_z + x[2] + x[6]),
            cos,
            sin,
            shape: Shape::new(axes, x[7], x[8]),
            sqrt_volume: (axes[0] * axes[1] * axes[2]).sqrt(),
        }
    }

    /// The residual of point `p` and its gradient with respect to the coordinates.
    fn residual(&self, f: &Frame, p: &Point3<f64>) -> (f64, [f64; N]) {
        let d = p.coords - f.centre;
        let x = f.cos * d.x + f.sin * d.y;
        let y = -f.sin * d.x + f.cos * d.y;
        let k = self.residual.at(
            &f.shape,
            f.sqrt_volume,
            self.sqrt_inside_penalty,
            &Vector3::new(x, y, d.z),
        );
        let dcz = -k.dq.z;
        let jac = [
            -(f.cos * k.dq.x - f.sin * k.dq.y),
            -(f.sin * k.dq.x + f.cos * k.dq.y),
            dcz,
            k.dq.x * y - k.dq.y * x,
            k.da[0],
            k.da[1],
            k.da[2] + dcz,
            k.de1,
            k.de2,
        ];
        (k.r, jac)
    }

    /// The superquadric at coordinates `x`.
    pub(crate) fn superquadric(&self, x: &SVector<f64, N>) -> Superquadric {
        let f = self.frame(x);
        Superquadric::upright(f.centre, x[3], f.shape.axes, x[7], x[8])
    }
}

/// Adds `r` and its gradient `j` into the upper triangle of `J^T J` and into `J^T r`.
fn accumulate<const M: usize>(jtj: &mut [[f64; M]; M], jtr: &mut [f64; M], r: f64, j: &[f64; M]) {
    for a in 0..M {
        jtr[a] += j[a] * r;
        for b in a..M {
            jtj[a][b] += j[a] * j[b];
        }
    }
}

/// The normal equations of the sum of squares of `residuals` (each a value and its
/// gradient): writes `J^T J` and `J^T r`, returns the cost; `None` when any is not finite.
pub(crate) fn sum_of_squares<const M: usize>(
    residuals: impl Iterator<Item = (f64, [f64; M])>,
    jtj: &mut SMatrix<f64, M, M>,
    jtr: &mut SVector<f64, M>,
) -> Option<f64> {
    let mut upper = [[0.0; M]; M];
    let mut g = [0.0; M];
    let mut cost = 0.0;
    for (r, j) in residuals {
        cost += r * r;
        accumulate(&mut upper, &mut g, r, &j);
    }
    if !cost.is_finite() || g.iter().any(|v| !v.is_finite()) {
        return None;
    }
    *jtj = SMatrix::from_fn(|a, b| if a <= b { upper[a][b] } else { upper[b][a] });
    *jtr = SVector::from(g);
    Some(cost)
}

impl LeastSquares<N> for UprightProblem<'_> {
    type State = SVector<f64, N>;

    fn normal_equations(
        &self,
        x: &Self::State,
        jtj: &mut SMatrix<f64, N, N>,
        jtr: &mut SVector<f64, N>,
    ) -> Option<f64> {
        let f = self.frame(x);
        let prior = [4, 5].map(|k| {
            let mut j = [0.0; N];
            j[k] = self.size_pull;
            (self.size_pull * x[k], j)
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

    fn coordinates(&self, x: &Self::State) -> SVector<f64, N> {
        *x
    }

    fn bounds(&self) -> (&SVector<f64, N>, &SVector<f64, N>) {
        (&self.lower, &self.upper)
    }

    fn step(&self, x: &Self::State, delta: &SVector<f64, N>) -> Self::State {
        (x + delta).sup(&self.lower).inf(&self.upper)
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
        );
        let mut points = truth.sample_surface(40);
        // Points off the surface, inside and out, and one on a local axis plane.
        for (i, p) in points.iter_mut().enumerate() {
            let scale = 0.7 + 0.021 * i as f64;
            *p = Point3::from(truth.centre + (p.coords - truth.centre) * scale);
        }
        points.push(Point3::from(truth.centre + Vector3::new(0.0, 0.0, 0.02)));
        for residual in [Residual::InOut, Residual::Radial, Residual::Normal] {
            let problem = UprightProblem {
                size_pull: 0.3,
                residual,
                points: &points,
                table_z: -0.16,
                sqrt_inside_penalty: 2f64.sqrt(),
                lower: SVector::repeat(f64::NEG_INFINITY),
                upper: SVector::repeat(f64::INFINITY),
            };
            let x = SVector::<f64, N>::from([
                -0.352, 0.012, 0.004, 0.25, 0.032, 0.037, 0.052, 0.45, 0.65,
            ]);
            let f = problem.frame(&x);
            for p in &points {
                let (_, j) = problem.residual(&f, p);
                for k in 0..N {
                    let h = 1e-6 * x[k].abs().max(1e-2);
                    let mut xp = x;
                    let mut xm = x;
                    xp[k] += h;
                    xm[k] -= h;
                    let rp = problem.residual(&problem.frame(&xp), p).0;
                    let rm = problem.residual(&problem.frame(&xm), p).0;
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

//! The inside-outside function of a superquadric in its own frame, and its analytic
//! derivatives: the one kernel shared by the model, the fits and the synthetic views.
//!
//! For a point `q` in the superquadric frame, semi-axes `a` and exponents `e1`, `e2`:
//!
//! ```text
//! F(q) = ( |x/a1|^(2/e2) + |y/a2|^(2/e2) )^(e2/e1) + |z/a3|^(2/e1)
//! G(q) = F(q)^e1
//! ```
//!
//! Everything is evaluated in the log domain (`ln F` by log-sum-exp), so far points with
//! small exponents neither overflow nor turn into NaN, and a point on a local axis plane
//! (a zero coordinate, where the original's `0 * log 0` gives NaN) has exact, finite
//! derivatives.

use nalgebra::Vector3;

/// The shape part of a superquadric: semi-axes and exponents, with the logarithms the
/// kernel needs once per evaluation rather than once per point.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shape {
    /// Semi-axes along the local x, y, z (m).
    pub(crate) axes: [f64; 3],
    /// Vertical ("north-south") exponent.
    pub(crate) e1: f64,
    /// Horizontal exponent.
    pub(crate) e2: f64,
    /// `1 / a_k`.
    pub(crate) inv_axes: [f64; 3],
    /// `1 / e1`.
    pub(crate) inv_e1: f64,
    /// `1 / e2`.
    pub(crate) inv_e2: f64,
    ln_axes: [f64; 3],
}

/// `G = F^e1` at one point and its derivatives with respect to the local coordinates, the
/// semi-axes and the exponents.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct InOutGradient {
    /// `F^e1`: 1 on the surface, below 1 inside.
    pub(crate) g: f64,
    /// dG/dq (local x, y, z).
    pub(crate) dq: [f64; 3],
    /// dG/da (a1, a2, a3).
    pub(crate) da: [f64; 3],
    /// dG/de1.
    pub(crate) de1: f64,
    /// dG/de2.
    pub(crate) de2: f64,
    /// The intermediate logs and shares, for derivatives of the gradient.
    pub(crate) terms: Terms,
}

/// The logs and shares `G` is built from: `ln|q_k / a_k|`, `ln A`, `ln B - ln C`, the
/// shares `tx/A`, `ty/A` of `A = tx + ty` and `B/F`, `C/F` of `F = B + C`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub(crate) struct Terms {
    /// `ln |q_k / a_k|` (`-inf` on a local axis plane).
    pub(crate) l: [f64; 3],
    /// `1 / q_k`, 0 on a local axis plane (see [`inv`]).
    pub(crate) inv_q: [f64; 3],
    /// `ln A`.
    pub(crate) ln_a: f64,
    /// `ln B - ln C`.
    pub(crate) ln_b_minus_c: f64,
    /// `tx / A`.
    pub(crate) sx: f64,
    /// `ty / A`.
    pub(crate) sy: f64,
    /// `B / F`.
    pub(crate) sb: f64,
    /// `C / F`.
    pub(crate) sc: f64,
}

/// `ln(e^a + e^b)` with the shares `e^a / (e^a + e^b)` and `e^b / (e^a + e^b)`; both
/// shares are 0 when both terms are 0 (`a = b = -inf`).
///
/// The smaller term relative to the larger, `t <= 1`, enters as `ln(1 + t)` rather than
/// `ln_1p(t)` (about twice as fast): where they differ, `t` is below the rounding of
/// `1 + t`, an absolute error under 1.2e-16 in the log, i.e. a relative one of that
/// size in every power taken from it.
fn log_sum_exp(a: f64, b: f64) -> (f64, f64, f64) {
    if a == f64::NEG_INFINITY && b == f64::NEG_INFINITY {
        return (f64::NEG_INFINITY, 0.0, 0.0);
    }
    let (big, t) = if a >= b {
        (a, (b - a).exp())
    } else {
        (b, (a - b).exp())
    };
    let sum = 1.0 + t;
    let share_big = 1.0 / sum;
    let share_small = t * share_big;
    let ln = big + sum.ln();
    if a >= b {
        (ln, share_big, share_small)
    } else {
        (ln, share_small, share_big)
    }
}

/// `1 / v`, 0 for a `v` so close to 0 that its inverse would overflow (`v = 0`: a point on
/// a local axis plane, where every term divided by `v` has a vanishing share).
pub(crate) fn inv(v: f64) -> f64 {
    if v.abs() >= f64::MIN_POSITIVE {
        1.0 / v
    } else {
        0.0
    }
}

/// `share * log`, taken as 0 when the share is 0 (the limit of `t ln t`).
pub(crate) fn weighted_log(share: f64, log: f64) -> f64 {
    if share > 0.0 { share * log } else { 0.0 }
}

impl Shape {
    /// A shape; the semi-axes must be positive and the exponents positive.
    pub(crate) fn new(axes: [f64; 3], e1: f64, e2: f64) -> Self {
        Self {
            axes,
            e1,
            e2,
            inv_axes: axes.map(|a| 1.0 / a),
            inv_e1: 1.0 / e1,
            inv_e2: 1.0 / e2,
            ln_axes: axes.map(f64::ln),
        }
    }

    /// `ln |q_k / a_k|` for the three coordinates (`-inf` on a local axis plane).
    fn ln_ratios(&self, q: &Vector3<f64>) -> [f64; 3] {
        [
            q.x.abs().ln() - self.ln_axes[0],
            q.y.abs().ln() - self.ln_axes[1],
            q.z.abs().ln() - self.ln_axes[2],
        ]
    }

    /// `ln F(q)`; `-inf` at the centre.
    pub(crate) fn ln_f(&self, q: &Vector3<f64>) -> f64 {
        let l = self.ln_ratios(q);
        let p2 = 2.0 / self.e2;
        let (ln_a, _, _) = log_sum_exp(p2 * l[0], p2 * l[1]);
        let ln_b = (self.e2 / self.e1) * ln_a;
        let ln_c = (2.0 / self.e1) * l[2];
        log_sum_exp(ln_b, ln_c).0
    }

    /// `G = F^e1` and its analytic derivatives at the local point `q`.
    pub(crate) fn g_with_gradient(&self, q: &Vector3<f64>) -> InOutGradient {
        let (e1, ie1, ie2) = (self.e1, self.inv_e1, self.inv_e2);
        let l = self.ln_ratios(q);
        let p2 = 2.0 * ie2;
        // A = tx + ty, with the shares tx/A and ty/A.
        let (ln_a, sx, sy) = log_sum_exp(p2 * l[0], p2 * l[1]);
        let ratio = self.e2 * ie1;
        let ln_b = ratio * ln_a;
        let ln_c = 2.0 * ie1 * l[2];
        // F = B + C, with the shares B/F and C/F.
        let (ln_f, sb, sc) = log_sum_exp(ln_b, ln_c);
        if ln_f == f64::NEG_INFINITY {
            // The centre: G = 0 and every derivative vanishes (exponents <= 2).
            return InOutGradient {
                g: 0.0,
                dq: [0.0; 3],
                da: [0.0; 3],
                de1: 0.0,
                de2: 0.0,
                terms: Terms::default(),
            };
        }
        let g = (e1 * ln_f).exp();
        // q_k dG/dq_k.
        let gx = 2.0 * g * sb * sx;
        let gy = 2.0 * g * sb * sy;
        let gz = 2.0 * g * sc;
        let inv_q = [inv(q.x), inv(q.y), inv(q.z)];
        let dq = [gx * inv_q[0], gy * inv_q[1], gz * inv_q[2]];
        let da = [
            -gx * self.inv_axes[0],
            -gy * self.inv_axes[1],
            -gz * self.inv_axes[2],
        ];
        // (dB/de1) / F and (dC/de1) / F.
        let b_e1 = -(ratio * ie1) * weighted_log(sb, ln_a);
        let c_e1 = -(2.0 * ie1 * ie1) * weighted_log(sc, l[2]);
        let de1 = g * (ln_f + e1 * (b_e1 + c_e1));
        // (dA/de2) / A, then (dB/de2) / F.
        let a_e2 = -(p2 * ie2) * (weighted_log(sx, l[0]) + weighted_log(sy, l[1]));
        let b_e2 = if sb > 0.0 {
            sb * (ln_a * ie1 + ratio * a_e2)
        } else {
            0.0
        };
        let de2 = e1 * g * b_e2;
        let terms = Terms {
            l,
            inv_q,
            ln_a,
            ln_b_minus_c: ln_b - ln_c,
            sx,
            sy,
            sb,
            sc,
        };
        InOutGradient {
            g,
            dq,
            da,
            de1,
            de2,
            terms,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn g_of(q: Vector3<f64>, axes: [f64; 3], e1: f64, e2: f64) -> f64 {
        (e1 * Shape::new(axes, e1, e2).ln_f(&q)).exp()
    }

    fn check(q: Vector3<f64>, axes: [f64; 3], e1: f64, e2: f64) {
        let a = Shape::new(axes, e1, e2).g_with_gradient(&q);
        assert!((a.g - g_of(q, axes, e1, e2)).abs() < 1e-12 * a.g.max(1.0));
        let h = 1e-7;
        let tol = |x: f64| 1e-5 * x.abs().max(1.0);
        for k in 0..3 {
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            let fd = (g_of(qp, axes, e1, e2) - g_of(qm, axes, e1, e2)) / (2.0 * h);
            assert!(
                (fd - a.dq[k]).abs() < tol(fd),
                "dq[{k}] {fd} vs {}",
                a.dq[k]
            );
            let mut ap = axes;
            let mut am = axes;
            ap[k] += h;
            am[k] -= h;
            let fd = (g_of(q, ap, e1, e2) - g_of(q, am, e1, e2)) / (2.0 * h);
            assert!(
                (fd - a.da[k]).abs() < tol(fd),
                "da[{k}] {fd} vs {}",
                a.da[k]
            );
        }
        let fd = (g_of(q, axes, e1 + h, e2) - g_of(q, axes, e1 - h, e2)) / (2.0 * h);
        assert!((fd - a.de1).abs() < tol(fd), "de1 {fd} vs {}", a.de1);
        let fd = (g_of(q, axes, e1, e2 + h) - g_of(q, axes, e1, e2 - h)) / (2.0 * h);
        assert!((fd - a.de2).abs() < tol(fd), "de2 {fd} vs {}", a.de2);
    }

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        let axes = [0.03, 0.05, 0.08];
        for (e1, e2) in [(1.0, 1.0), (0.3, 0.7), (0.1, 1.0), (0.8, 0.2)] {
            for q in [
                Vector3::new(0.02, -0.01, 0.05),
                Vector3::new(-0.04, 0.06, -0.02),
                Vector3::new(0.001, 0.002, 0.09),
                Vector3::new(0.01, 0.01, 0.01),
            ] {
                check(q, axes, e1, e2);
            }
        }
    }

    #[test]
    fn zero_coordinates_give_finite_derivatives() {
        let s = Shape::new([0.03, 0.04, 0.05], 0.4, 0.6);
        for q in [
            Vector3::new(0.0, 0.02, 0.01),
            Vector3::new(0.02, 0.0, 0.0),
            Vector3::new(0.0, 0.0, 0.06),
            Vector3::zeros(),
        ] {
            let d = s.g_with_gradient(&q);
            let all = [
                d.g, d.de1, d.de2, d.dq[0], d.dq[1], d.dq[2], d.da[0], d.da[1], d.da[2],
            ];
            assert!(all.iter().all(|v| v.is_finite()), "{q:?}: {d:?}");
        }
        // On the z axis only the z terms remain: G = (z / a3)^2.
        let d = s.g_with_gradient(&Vector3::new(0.0, 0.0, 0.1));
        assert!((d.g - 4.0).abs() < 1e-12);
        assert!((d.dq[2] - 2.0 * 0.1 / 0.0025).abs() < 1e-9);
    }

    #[test]
    fn far_points_do_not_overflow() {
        let s = Shape::new([0.01, 0.01, 0.01], 0.1, 0.1);
        let d = s.g_with_gradient(&Vector3::new(10.0, -7.0, 3.0));
        assert!(d.g.is_finite() && d.g > 1e5);
        assert!(d.de1.is_finite() && d.de2.is_finite());
    }
}

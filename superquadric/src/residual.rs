//! The per-point residuals a fit can minimise, with their gradients.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::in_out::{InOutGradient, Shape, weighted_log};

/// What a fit minimises, point by point (squared and summed, inside points weighted by
/// the inside penalty).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Residual {
    /// The thesis cost of find-superquadric and Vezzani et al.:
    /// `sqrt(a1 a2 a3) (F^e1 - 1)`, the volume-regularised in-out function. On a partial
    /// view its noise term shrinks as the unseen depth grows, so boxes and cylinders seen
    /// from one side come out stretched away from the camera.
    InOut,
    /// The radial distance to the surface, `|q| (1 - F^(-e1/2))` (m, signed: positive
    /// outside), the alternative the thesis notes list. Measured along the ray from the
    /// centre, it overstates the distance where the ray meets the surface obliquely (near
    /// the edges of boxy shapes), which again favours stretched fits.
    Radial,
    /// The distance along the surface normal, to first order (m, signed): with the
    /// degree-1 homogeneous `H = F^(e1/2)`, `(H - 1) / |grad H|`, i.e. the radial distance
    /// times the cosine between ray and normal. Unbiased for noise on any face, so
    /// partial views keep their depth.
    #[default]
    Normal,
}

/// One point's residual and its gradient with respect to the local coordinates, the
/// semi-axes and the exponents.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PointResidual {
    /// The residual (weight included).
    pub(crate) r: f64,
    /// dr/dq.
    pub(crate) dq: Vector3<f64>,
    /// dr/da.
    pub(crate) da: [f64; 3],
    /// dr/de1.
    pub(crate) de1: f64,
    /// dr/de2.
    pub(crate) de2: f64,
}

impl Residual {
    /// The residual of the local point `q`; `sqrt_volume` is `sqrt(a1 a2 a3)`,
    /// `sqrt_inside_penalty` the weight's root for points inside.
    pub(crate) fn at(
        self,
        shape: &Shape,
        sqrt_volume: f64,
        sqrt_inside_penalty: f64,
        q: &Vector3<f64>,
    ) -> PointResidual {
        let k = shape.g_with_gradient(q);
        let w = if k.g < 1.0 { sqrt_inside_penalty } else { 1.0 };
        match self {
            Residual::InOut => {
                let s = w * sqrt_volume;
                let m = k.g - 1.0;
                let axes = shape.inv_axes;
                PointResidual {
                    r: s * m,
                    dq: Vector3::from(k.dq) * s,
                    da: [0, 1, 2].map(|i| s * (k.da[i] + 0.5 * m * axes[i])),
                    de1: s * k.de1,
                    de2: s * k.de2,
                }
            }
            Residual::Normal => normal_distance(shape, &k, w),
            Residual::Radial => {
                let norm = q.norm();
                if k.g == 0.0 || norm == 0.0 {
                    return at_centre(shape, w);
                }
                // r = |q| (1 - G^(-1/2)); d(1 - G^(-1/2)) = (h / 2G) dG with h = G^(-1/2).
                let h = 1.0 / k.g.sqrt();
                let c = w * norm * 0.5 * h / k.g;
                PointResidual {
                    r: w * norm * (1.0 - h),
                    dq: q * (w * (1.0 - h) / norm) + Vector3::from(k.dq) * c,
                    da: k.da.map(|d| c * d),
                    de1: c * k.de1,
                    de2: c * k.de2,
                }
            }
        }
    }
}

/// The residual at the centre (for the distance residuals): minus the smallest semi-axis,
/// flat in every direction to first order.
fn at_centre(shape: &Shape, w: f64) -> PointResidual {
    let inner = shape.axes.iter().copied().fold(f64::INFINITY, f64::min);
    PointResidual {
        r: -w * inner,
        dq: Vector3::zeros(),
        da: [0.0; 3],
        de1: 0.0,
        de2: 0.0,
    }
}

/// [`Residual::Normal`]: `r = w (1 - G^(-1/2)) / psi` with `psi = |grad G| / (2 G)`, and
/// its exact gradient.
///
/// `grad G = 2 G (sb sx / x, sb sy / y, sc / z)`, so `psi` is the norm of
/// `c = (sb sx / x, sb sy / y, sc / z)`. Each `ln c_k` changes through the logistic shares
/// `sx = s(p2 (lu - lv))` and `sb = s(ln B - ln C)`, whose derivatives are
/// `ds = s (1 - s) d(argument)`; the two arguments' derivatives over the eight variables
/// (x, y, z, a1, a2, a3, e1, e2) are `dxy` and `dbc` below (finite everywhere: a term
/// that would not be has a vanishing share and is left out). Then
/// `psi dpsi = sum_k c_k^2 d ln c_k = k_bc dbc + k_xy dxy - (c_k^2 / q_k on q_k)`.
fn normal_distance(shape: &Shape, k: &InOutGradient, w: f64) -> PointResidual {
    if k.g == 0.0 {
        return at_centre(shape, w);
    }
    let t = &k.terms;
    let [ix, iy, iz] = t.inv_q;
    let [ia1, ia2, ia3] = shape.inv_axes;
    let (ie1, ie2) = (shape.inv_e1, shape.inv_e2);
    let p2 = 2.0 * ie2;
    let p1 = 2.0 * ie1;
    let c = [
        t.sb * t.sx * ix.abs(),
        t.sb * t.sy * iy.abs(),
        t.sc * iz.abs(),
    ];
    let c2 = [c[0] * c[0], c[1] * c[1], c[2] * c[2]];
    let psi = (c2[0] + c2[1] + c2[2]).sqrt();
    if psi.is_nan() || psi <= 0.0 {
        return at_centre(shape, w);
    }
    let dxy = [
        p2 * ix,
        -p2 * iy,
        0.0,
        -p2 * ia1,
        p2 * ia2,
        0.0,
        0.0,
        if t.sx > 0.0 && t.sy > 0.0 {
            -(p2 * ie2) * (t.l[0] - t.l[1])
        } else {
            0.0
        },
    ];
    let dbc = [
        p1 * t.sx * ix,
        p1 * t.sy * iy,
        -p1 * iz,
        -p1 * t.sx * ia1,
        -p1 * t.sy * ia2,
        p1 * ia3,
        if t.sb > 0.0 && t.sc > 0.0 {
            -t.ln_b_minus_c * ie1
        } else {
            0.0
        },
        if t.sb > 0.0 {
            t.ln_a * ie1 - (p1 * ie2) * (weighted_log(t.sx, t.l[0]) + weighted_log(t.sy, t.l[1]))
        } else {
            0.0
        },
    ];
    let k_bc = t.sc * (c2[0] + c2[1]) - t.sb * c2[2];
    let k_xy = t.sy * c2[0] - t.sx * c2[1];
    let own = [c2[0] * ix, c2[1] * iy, c2[2] * iz];
    let inv_psi = 1.0 / psi;
    let h = 1.0 / k.g.sqrt();
    let base = 1.0 - h;
    let dg = [
        k.dq[0], k.dq[1], k.dq[2], k.da[0], k.da[1], k.da[2], k.de1, k.de2,
    ];
    let a = w * 0.5 * h / k.g * inv_psi;
    let r = w * base * inv_psi;
    let b = r * inv_psi * inv_psi;
    let dr: [f64; 8] = std::array::from_fn(|v| {
        let own_v = if v < 3 { own[v] } else { 0.0 };
        a * dg[v] - b * (k_bc * dbc[v] + k_xy * dxy[v] - own_v)
    });
    PointResidual {
        r,
        dq: Vector3::new(dr[0], dr[1], dr[2]),
        da: [dr[3], dr[4], dr[5]],
        de1: dr[6],
        de2: dr[7],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every residual's gradient against central differences, at points around a shape,
    /// some on its local axis planes.
    #[test]
    fn gradients_match_finite_differences() {
        let points = [
            Vector3::new(0.02, -0.01, 0.05),
            Vector3::new(-0.04, 0.06, -0.02),
            Vector3::new(0.031, 0.002, 0.01),
            Vector3::new(0.0, 0.03, 0.02),
            Vector3::new(0.01, 0.0, 0.0),
            Vector3::new(0.005, 0.004, -0.07),
        ];
        for residual in [Residual::InOut, Residual::Radial, Residual::Normal] {
            for (e1, e2) in [(1.0, 1.0), (0.3, 0.7), (0.1, 0.1), (0.8, 0.2)] {
                let axes = [0.03, 0.045, 0.06];
                for q in &points {
                    let at = |axes: [f64; 3], e1: f64, e2: f64, q: &Vector3<f64>| {
                        let s = Shape::new(axes, e1, e2);
                        residual
                            .at(&s, (axes[0] * axes[1] * axes[2]).sqrt(), 1.3, q)
                            .r
                    };
                    let k = residual.at(
                        &Shape::new(axes, e1, e2),
                        (axes[0] * axes[1] * axes[2]).sqrt(),
                        1.3,
                        q,
                    );
                    let analytic = [
                        k.dq.x, k.dq.y, k.dq.z, k.da[0], k.da[1], k.da[2], k.de1, k.de2,
                    ];
                    for (v, want) in analytic.iter().enumerate() {
                        let h = 1e-7;
                        let (mut ap, mut am, mut qp, mut qm) = (axes, axes, *q, *q);
                        let (mut e1p, mut e1m, mut e2p, mut e2m) = (e1, e1, e2, e2);
                        match v {
                            0..=2 => {
                                qp[v] += h;
                                qm[v] -= h;
                            }
                            3..=5 => {
                                ap[v - 3] += h;
                                am[v - 3] -= h;
                            }
                            6 => {
                                e1p += h;
                                e1m -= h;
                            }
                            _ => {
                                e2p += h;
                                e2m -= h;
                            }
                        }
                        let fd = (at(ap, e1p, e2p, &qp) - at(am, e1m, e2m, &qm)) / (2.0 * h);
                        assert!(
                            (fd - want).abs() <= 1e-4 * fd.abs() + 1e-6,
                            "{residual:?} e ({e1}, {e2}) q {q:?} variable {v}: {fd} vs {want}"
                        );
                    }
                }
            }
        }
    }
}

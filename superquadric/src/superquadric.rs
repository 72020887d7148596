//! The superquadric model: pose, semi-axes, exponents, and what can be asked of it.

use nalgebra::{Point3, Rotation3, Unit, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use crate::in_out::Shape;
use crate::special::beta;

/// A superquadric in the root frame (x backward, y right, z up; metres, radians).
///
/// By default it stands upright, as in find-superquadric: its local z is the root z and
/// the only rotation is [`yaw`](Self::yaw) about it (the 9-parameter, table-constrained
/// model). With [`orientation`](Self::orientation) set it takes a full 6D pose (the
/// 11-parameter model of Vezzani et al.); `yaw` then holds the heading of its local x
/// axis, kept for the wire reply.
///
/// In its own frame the surface is `F(q) = 1` with
/// `F(q) = ( |x/a1|^(2/e2) + |y/a2|^(2/e2) )^(e2/e1) + |z/a3|^(2/e1)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Superquadric {
    /// Centre in the root frame (m).
    pub centre: Vector3<f64>,
    /// Rotation about the root z axis (rad).
    pub yaw: f64,
    /// Semi-axes `[a1, a2, a3]` along the local x, y, z (m).
    pub axes: [f64; 3],
    /// Vertical ("north-south") exponent: the profile along the local z.
    pub e1: f64,
    /// Horizontal exponent: the cross-section in the local x-y plane.
    pub e2: f64,
    /// The full orientation (local to root) in 6D-pose mode; `None` for an upright one.
    pub orientation: Option<UnitQuaternion<f64>>,
}

impl Superquadric {
    /// An upright superquadric (local z = root z), turned by `yaw` about z.
    pub fn upright(centre: Vector3<f64>, yaw: f64, axes: [f64; 3], e1: f64, e2: f64) -> Self {
        Self {
            centre,
            yaw,
            axes,
            e1,
            e2,
            orientation: None,
        }
    }

    /// A superquadric in a full 6D pose; [`yaw`](Self::yaw) is set to the heading of the
    /// local x axis.
    pub fn posed(
        centre: Vector3<f64>,
        orientation: UnitQuaternion<f64>,
        axes: [f64; 3],
        e1: f64,
        e2: f64,
    ) -> Self {
        let x = orientation * Vector3::x();
        Self {
            centre,
            yaw: x.y.atan2(x.x),
            axes,
            e1,
            e2,
            orientation: Some(orientation),
        }
    }

    /// The rotation from the local frame to the root frame.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        self.orientation
            .unwrap_or_else(|| UnitQuaternion::from_axis_angle(&Vector3::z_axis(), self.yaw))
    }

    /// The point `p` (root frame) in the superquadric's own frame.
    pub fn to_local(&self, p: &Point3<f64>) -> Vector3<f64> {
        self.rotation()
            .inverse_transform_vector(&(p.coords - self.centre))
    }

    pub(crate) fn shape(&self) -> Shape {
        Shape::new(self.axes, self.e1, self.e2)
    }

    /// The inside-outside function `F(p)`: below 1 inside, 1 on the surface, above 1
    /// outside (`+inf` only for points absurdly far away).
    pub fn in_out(&self, p: &Point3<f64>) -> f64 {
        self.shape().ln_f(&self.to_local(p)).exp()
    }

    /// The radial distance of `p` from the surface (m): the distance, along the ray from
    /// the centre through `p`, between `p` and the surface, `|q| |1 - F(q)^(-e1/2)|`. At
    /// the centre itself it is the smallest semi-axis.
    pub fn radial_distance(&self, p: &Point3<f64>) -> f64 {
        let q = self.to_local(p);
        let ln_f = self.shape().ln_f(&q);
        if ln_f == f64::NEG_INFINITY {
            return self.axes.iter().copied().fold(f64::INFINITY, f64::min);
        }
        q.norm() * (1.0 - (-0.5 * self.e1 * ln_f).exp()).abs()
    }

    /// The point of the surface on the ray from the centre along the local direction `d`
    /// (not zero), in the local frame.
    pub(crate) fn local_surface_point(&self, d: &Vector3<f64>) -> Vector3<f64> {
        d * (-0.5 * self.e1 * self.shape().ln_f(d)).exp()
    }

    /// The surface point of latitude `eta` (-pi/2 to pi/2) and longitude `omega` (0 to 2 pi)
    /// of the superquadric's parametric form (root frame):
    /// `(a1 c(eta)^e1 c(omega)^e2, a2 c(eta)^e1 s(omega)^e2, a3 s(eta)^e1)`, signed powers,
    /// turned and placed. A grid of it draws the surface.
    pub fn parametric_point(&self, eta: f64, omega: f64) -> Vector3<f64> {
        let signed_pow = |v: f64, e: f64| v.signum() * v.abs().powf(e);
        let [a1, a2, a3] = self.axes;
        let ce = signed_pow(eta.cos(), self.e1);
        let local = Vector3::new(
            a1 * ce * signed_pow(omega.cos(), self.e2),
            a2 * ce * signed_pow(omega.sin(), self.e2),
            a3 * signed_pow(eta.sin(), self.e1),
        );
        self.centre + self.rotation() * local
    }

    /// `n` points of the surface (root frame), the radial projections of `n` directions
    /// spread evenly over the sphere (a Fibonacci lattice). Deterministic; the density
    /// per area is even for an ellipsoid of equal axes and grows towards the flat faces'
    /// middles for boxy shapes.
    pub fn sample_surface(&self, n: usize) -> Vec<Point3<f64>> {
        let rotation = self.rotation();
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
                let r = (1.0 - z * z).sqrt();
                let phi = golden * i as f64;
                let d = Vector3::new(r * phi.cos(), r * phi.sin(), z);
                Point3::from(self.centre + rotation * self.local_surface_point(&d))
            })
            .collect()
    }

    /// The height of the lowest point of the surface (m, root z).
    ///
    /// Exact for exponents up to 2 (convex shapes): the support function of the
    /// superquadric, a nested l_p norm, is the nested dual norm of the downward direction.
    pub fn bottom_z(&self) -> f64 {
        let down = self.rotation().inverse_transform_vector(&Vector3::z());
        let dual = |e: f64| {
            let p = 2.0 / e;
            p / (p - 1.0)
        };
        let (q1, q2) = (dual(self.e1), dual(self.e2));
        let [a1, a2, a3] = self.axes;
        let xy = ((a1 * down.x).abs().powf(q2) + (a2 * down.y).abs().powf(q2)).powf(1.0 / q2);
        let h = (xy.powf(q1) + (a3 * down.z).abs().powf(q1)).powf(1.0 / q1);
        self.centre.z - h
    }

    /// The enclosed volume (m^3): `2 a1 a2 a3 e1 e2 B(e1/2 + 1, e1) B(e2/2, e2/2)`.
    pub fn volume(&self) -> f64 {
        let [a1, a2, a3] = self.axes;
        2.0 * a1
            * a2
            * a3
            * self.e1
            * self.e2
            * beta(0.5 * self.e1 + 1.0, self.e1)
            * beta(0.5 * self.e2, 0.5 * self.e2)
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        self.centre.iter().all(|v| v.is_finite())
            && self.yaw.is_finite()
            && self.axes.iter().all(|v| v.is_finite())
            && self.e1.is_finite()
            && self.e2.is_finite()
            && self
                .orientation
                .is_none_or(|q| q.coords.iter().all(|v| v.is_finite()))
    }

    /// find-superquadric's reply, `cx cy cz yaw_deg sx sy sz e1 e2` (metres, the yaw in
    /// degrees within [0, 360)). A 6D pose is reduced to its heading.
    pub fn to_original_reply(&self) -> String {
        let yaw_deg = self.yaw.to_degrees().rem_euclid(360.0);
        let c = self.centre;
        let [a1, a2, a3] = self.axes;
        format!(
            "{} {} {} {yaw_deg} {a1} {a2} {a3} {} {}",
            c.x, c.y, c.z, self.e1, self.e2
        )
    }

    /// The wire reply: find-superquadric's 9 numbers for an upright superquadric
    /// ([`to_original_reply`](Self::to_original_reply)), the 12 numbers `cx cy cz ax ay az
    /// theta sx sy sz e1 e2` (axis-angle orientation, cardinal-points-grasp's form) for a
    /// posed one.
    pub fn reply(&self) -> String {
        let Some(q) = self.orientation else {
            return self.to_original_reply();
        };
        let (axis, angle) = q
            .axis_angle()
            .map_or(([0.0, 0.0, 1.0], 0.0), |(a, t)| ([a.x, a.y, a.z], t));
        let c = self.centre;
        let [a1, a2, a3] = self.axes;
        format!(
            "{} {} {} {} {} {} {angle} {a1} {a2} {a3} {} {}",
            c.x, c.y, c.z, axis[0], axis[1], axis[2], self.e1, self.e2
        )
    }

    /// The superquadric of a [`reply`](Self::reply): 9 numbers (upright, yaw in degrees) or
    /// 12 (axis-angle; upright when its local z is the root z). `None` for another count or
    /// a zero rotation axis; the numbers are not otherwise checked.
    pub fn from_reply(n: &[f64]) -> Option<Self> {
        match *n {
            [cx, cy, cz, yaw_deg, a1, a2, a3, e1, e2] => Some(Self::upright(
                Vector3::new(cx, cy, cz),
                yaw_deg.to_radians(),
                [a1, a2, a3],
                e1,
                e2,
            )),
            [cx, cy, cz, ax, ay, az, theta, a1, a2, a3, e1, e2] => {
                let axis = Unit::try_new(Vector3::new(ax, ay, az), 1e-12)?;
                let r = UnitQuaternion::from_axis_angle(&axis, theta);
                let centre = Vector3::new(cx, cy, cz);
                Some(if (r * Vector3::z()).z > 1.0 - 1e-9 {
                    let x = r * Vector3::x();
                    Self::upright(centre, x.y.atan2(x.x), [a1, a2, a3], e1, e2)
                } else {
                    Self::posed(centre, r, [a1, a2, a3], e1, e2)
                })
            }
            _ => None,
        }
    }

    /// The same shape with the yaw folded into [-pi/4, pi/4): a quarter turn swaps a1
    /// and a2, a half turn changes nothing. Only for upright superquadrics; a posed one is
    /// returned unchanged.
    pub fn canonical(mut self) -> Self {
        if self.orientation.is_some() {
            return self;
        }
        let quarter = std::f64::consts::FRAC_PI_2;
        let turns = (self.yaw / quarter).round();
        self.yaw -= turns * quarter;
        if self.yaw >= 0.5 * quarter {
            self.yaw -= quarter;
            self.axes.swap(0, 1);
        }
        if (turns as i64).rem_euclid(2) == 1 {
            self.axes.swap(0, 1);
        }
        self
    }

    /// The same superquadric tilted by `angle` (rad) about the root-frame `axis`, about
    /// its centre; the result is posed.
    pub fn tilted(&self, axis: &Unit<Vector3<f64>>, angle: f64) -> Self {
        let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_axis_angle(axis, angle));
        Self::posed(
            self.centre,
            r * self.rotation(),
            self.axes,
            self.e1,
            self.e2,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sq() -> Superquadric {
        Superquadric::upright(
            Vector3::new(-0.35, 0.02, -0.1),
            0.4,
            [0.03, 0.05, 0.06],
            0.3,
            0.8,
        )
    }

    #[test]
    fn surface_samples_are_on_the_surface() {
        let s = sq();
        for p in s.sample_surface(200) {
            assert!((s.in_out(&p) - 1.0).abs() < 1e-9);
            assert!(s.radial_distance(&p) < 1e-12);
        }
    }

    #[test]
    fn radial_distance_of_a_scaled_point() {
        let s = sq();
        let local = s.local_surface_point(&Vector3::new(0.3, -0.2, 0.5));
        let p = Point3::from(s.centre + s.rotation() * (2.0 * local));
        assert!((s.radial_distance(&p) - local.norm()).abs() < 1e-12);
        assert_eq!(s.radial_distance(&Point3::from(s.centre)), 0.03);
    }

    #[test]
    fn volume_of_sphere_and_box() {
        let ball = Superquadric::upright(Vector3::zeros(), 0.0, [0.1; 3], 1.0, 1.0);
        assert!((ball.volume() - 4.0 / 3.0 * std::f64::consts::PI * 1e-3).abs() < 1e-15);
        let cube = Superquadric::upright(Vector3::zeros(), 0.0, [0.1, 0.2, 0.3], 0.01, 0.01);
        assert!((cube.volume() / (8.0 * 0.006) - 1.0).abs() < 0.02);
    }

    #[test]
    fn bottom_of_upright_and_tilted() {
        let s = sq();
        assert!((s.bottom_z() - (s.centre.z - 0.06)).abs() < 1e-12);
        let t = s.tilted(&Vector3::y_axis(), 0.6);
        let sampled = t
            .sample_surface(200_000)
            .iter()
            .map(|p| p.z)
            .fold(f64::INFINITY, f64::min);
        assert!(t.bottom_z() <= sampled + 1e-9);
        assert!(
            sampled - t.bottom_z() < 2e-4,
            "{} vs {}",
            t.bottom_z(),
            sampled
        );
    }

    #[test]
    fn original_reply_in_degrees() {
        let s = Superquadric::upright(
            Vector3::new(-0.3, 0.1, -0.05),
            -0.5 * std::f64::consts::PI,
            [0.02, 0.03, 0.04],
            0.5,
            1.0,
        );
        assert_eq!(
            s.to_original_reply(),
            "-0.3 0.1 -0.05 270 0.02 0.03 0.04 0.5 1"
        );
    }

    #[test]
    fn canonical_yaw_keeps_the_shape() {
        for yaw in [-3.0, -1.0, -0.2, 0.5, 0.9, 2.0, 4.0, 7.5] {
            let s = Superquadric { yaw, ..sq() };
            let c = s.canonical();
            assert!((-std::f64::consts::FRAC_PI_4..std::f64::consts::FRAC_PI_4).contains(&c.yaw));
            for p in s.sample_surface(50) {
                assert!((c.in_out(&p) - 1.0).abs() < 1e-9, "yaw {yaw}");
            }
        }
    }
}

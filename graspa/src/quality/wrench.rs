//! Contact wrenches, the grasp wrench space (GWS) and its largest origin-centred ball.
//!
//! A contact at `p` with inward unit normal `n` (the direction the finger pushes) contributes the
//! edges of its linearised friction cone, `f_j = n + mu (cos a_j t1 + sin a_j t2)`,
//! `a_j = 2 pi j / k`, each with a normal component of exactly 1 (GraspStudio's unit force). Its
//! wrench is `(f_j, (p - c) x f_j / L)`, with `c` the object's centre of mass and `L` its length
//! scale (largest distance of a vertex from `c`), so that forces and torques are comparable.
//!
//! The soft-finger model adds the torsional friction moment about the normal, bounded by
//! `gamma * f_n` (`gamma` = [`QualityOptions::torsional_friction`], metres): every cone edge
//! appears twice, with `+gamma n / L` and `-gamma n / L` added to its torque (the vertices of the
//! product of the friction polygon and the torsion interval).
//!
//! The GWS is the convex hull of the union of all contact wrenches (the L-infinity or
//! "max" form, as GraspStudio builds it; the Minkowski-sum L1 form is not built). Its quality is
//! the radius of the largest ball centred at the origin inside it, divided by the same radius
//! of the object wrench space (OWS) so that 1 is an "ideal" grasp.

use nalgebra::{Matrix6, SymmetricEigen};
use serde::{Deserialize, Serialize};

use super::hull::{HullError, W6, hull_min_offset};
use iolite_robots::math::{Point3, Vector3};

/// A contact between a finger and the object, in the object frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// The contact point on the object surface (m).
    pub position: Point3,
    /// The inward unit surface normal of the object there: the direction the finger pushes.
    pub normal: Vector3,
    /// The index of the finger (in [`super::HandModel::fingers`]) that made it; `usize::MAX`
    /// for contacts made up by hand.
    pub finger: usize,
}

impl Contact {
    /// A contact from a point and an inward normal (normalised here), not tied to a finger.
    pub fn new(position: Point3, normal: Vector3) -> Self {
        Self {
            position,
            normal: normal.try_normalize(0.0).unwrap_or(normal),
            finger: usize::MAX,
        }
    }
}

/// How a contact transmits wrenches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum ContactModel {
    /// Point contact with Coulomb friction: forces inside the friction cone, no moment.
    #[default]
    PointWithFriction,
    /// Soft finger: the friction cone plus a torsional moment about the normal, up to
    /// `torsional_friction` times the normal force.
    SoftFinger,
}

/// Parameters of the grasp wrench space.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QualityOptions {
    /// Coulomb friction coefficient. Default 0.35, GraspStudio's default
    /// (`GraspQualityMeasure(object, unitForce = 1, frictionConeCoeff = 0.35,
    /// frictionConeSamples = 8)`), which GRASPA's `compute-grasp-quality` keeps.
    pub friction: f64,
    /// Edges of the linearised friction cone (default 8, as GraspStudio).
    pub cone_edges: usize,
    /// The contact model (default point contact with friction, as GraspStudio).
    pub model: ContactModel,
    /// Soft finger only: the largest torsional moment per unit normal force (m). Default
    /// 0.005 m, the friction of a 1 cm radius contact patch at mu = 0.5 (a uniform pressure
    /// patch of radius a gives a torsional limit of 2/3 mu a f_n; rounded up).
    pub torsional_friction: f64,
}

impl Default for QualityOptions {
    fn default() -> Self {
        Self {
            friction: 0.35,
            cone_edges: 8,
            model: ContactModel::PointWithFriction,
            torsional_friction: 0.005,
        }
    }
}

impl QualityOptions {
    /// The defaults with another friction coefficient.
    pub fn with_friction(friction: f64) -> Self {
        Self {
            friction,
            ..Self::default()
        }
    }
}

/// Why a quality is zero (or could not be computed).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[non_exhaustive]
pub enum ZeroQuality {
    /// No contact at all.
    NoContacts,
    /// A contact position or normal is not finite, or a normal is zero.
    InvalidContact,
    /// The options are unusable (negative friction, fewer than 3 cone edges, non-finite values).
    InvalidOptions,
    /// The contact wrenches span only `rank` < 6 dimensions: some wrench cannot be resisted.
    RankDeficient {
        /// Dimension of the span of the wrenches.
        rank: usize,
    },
    /// The origin is not strictly inside the GWS: no force closure.
    NoForceClosure,
    /// The hull computation failed.
    Hull(String),
    /// The hand collides with the object before closing (perturbation samples only).
    InitialCollision,
}

/// The quality of one set of contacts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QualityResult {
    /// GWS ball radius over OWS ball radius; 0 without force closure.
    pub quality: f64,
    /// Radius of the largest origin-centred ball in the GWS (signed: negative when the origin
    /// is outside; 0 when it could not be computed).
    pub gws_radius: f64,
    /// The object's OWS ball radius used as normaliser.
    pub ows_radius: f64,
    /// Number of contacts.
    pub contacts: usize,
    /// Number of distinct wrenches in the hull.
    pub wrenches: usize,
    /// Whether the origin is strictly inside the GWS.
    pub force_closure: bool,
    /// Why the quality is zero, when it is.
    pub reason: Option<ZeroQuality>,
}

impl QualityResult {
    pub(crate) fn zero(contacts: usize, ows_radius: f64, reason: ZeroQuality) -> Self {
        Self {
            quality: 0.0,
            gws_radius: 0.0,
            ows_radius,
            contacts,
            wrenches: 0,
            force_closure: false,
            reason: Some(reason),
        }
    }
}

/// Two unit tangents completing `n` to a right-handed frame: `t1` is the world axis least
/// aligned with `n` (first on ties) crossed with `n`, `t2 = n x t1`.
pub(crate) fn tangents(n: &Vector3) -> (Vector3, Vector3) {
    let a = n.abs();
    let axis = if a.x <= a.y && a.x <= a.z {
        Vector3::x()
    } else if a.y <= a.z {
        Vector3::y()
    } else {
        Vector3::z()
    };
    let t1 = axis.cross(n).normalize();
    let t2 = n.cross(&t1);
    (t1, t2)
}

/// Checks the options, `None` when they are unusable.
fn options_ok(o: &QualityOptions) -> bool {
    o.friction.is_finite()
        && o.friction >= 0.0
        && o.cone_edges >= 3
        && o.cone_edges <= 64
        && o.torsional_friction.is_finite()
        && o.torsional_friction >= 0.0
}

/// The wrenches of `contacts` about `centre`, torques divided by `length`, deduplicated.
pub(crate) fn contact_wrenches(
    contacts: &[Contact],
    centre: &Point3,
    length: f64,
    options: &QualityOptions,
) -> Vec<W6> {
    let k = options.cone_edges;
    let contacts = outline(contacts);
    let mut out: Vec<W6> = Vec::with_capacity(contacts.len() * k * 2);
    for c in &contacts {
        let n = c.normal;
        let (t1, t2) = tangents(&n);
        let arm = (c.position - centre) / length;
        for j in 0..k {
            let a = std::f64::consts::TAU * j as f64 / k as f64;
            let f = n + options.friction * (a.cos() * t1 + a.sin() * t2);
            let tau = arm.cross(&f);
            match options.model {
                ContactModel::PointWithFriction => {
                    out.push([f.x, f.y, f.z, tau.x, tau.y, tau.z]);
                }
                ContactModel::SoftFinger => {
                    let twist = n * (options.torsional_friction / length);
                    for t in [tau + twist, tau - twist] {
                        out.push([f.x, f.y, f.z, t.x, t.y, t.z]);
                    }
                }
            }
        }
    }
    dedup(out)
}

/// The contacts that can add to the grasp wrench space. Contacts sharing one normal and one
/// plane (to 1e-6: a pad's contact grid on a flat face) give wrenches linear in their position, so a
/// contact inside the polygon of the others gives convex combinations of theirs: only the
/// corners of each such group's convex polygon are kept, which leaves the hull, and so the
/// quality, unchanged.
pub(crate) fn outline(contacts: &[Contact]) -> Vec<Contact> {
    let mut groups: Vec<Vec<Contact>> = Vec::new();
    for c in contacts {
        let same = groups.iter_mut().find(|g| {
            let a = &g[0];
            (a.normal - c.normal).norm() < 1e-6
                && (c.position - a.position).dot(&a.normal).abs() < 1e-6
        });
        match same {
            Some(g) => g.push(*c),
            None => groups.push(vec![*c]),
        }
    }
    groups
        .into_iter()
        .flat_map(|g| {
            if g.len() <= 3 {
                return g;
            }
            let (t1, t2) = tangents(&g[0].normal);
            let flat: Vec<(f64, f64)> = g
                .iter()
                .map(|c| (c.position.coords.dot(&t1), c.position.coords.dot(&t2)))
                .collect();
            polygon_corners(&flat).into_iter().map(|i| g[i]).collect()
        })
        .collect()
}

/// The indices of the corners of the convex polygon of `points` (Andrew's monotone chain;
/// points on an edge are not corners).
fn polygon_corners(points: &[(f64, f64)]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..points.len()).collect();
    order.sort_by(|&a, &b| {
        points[a]
            .0
            .total_cmp(&points[b].0)
            .then(points[a].1.total_cmp(&points[b].1))
    });
    let cross = |o: usize, a: usize, b: usize| {
        let (o, a, b) = (points[o], points[a], points[b]);
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut hull: Vec<usize> = Vec::with_capacity(2 * order.len());
    for pass in [order.clone(), order.iter().rev().copied().collect()] {
        let start = hull.len();
        for i in pass {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], i) <= 1e-15
            {
                hull.pop();
            }
            hull.push(i);
        }
        hull.pop();
    }
    hull.sort_unstable();
    hull.dedup();
    hull
}

/// Drops wrenches closer than 1e-9 (per coordinate) to one already kept.
pub(crate) fn dedup(points: Vec<W6>) -> Vec<W6> {
    let mut seen = std::collections::HashSet::with_capacity(points.len());
    points
        .into_iter()
        .filter(|p| seen.insert(p.map(|x| (x * 1e9).round() as i64)))
        .collect()
}

/// Dimension of the linear span of the wrenches (eigenvalues of `W W^T` above 1e-12 of the
/// largest).
pub(crate) fn span_rank(points: &[W6]) -> usize {
    let mut m = Matrix6::<f64>::zeros();
    for p in points {
        for i in 0..6 {
            for j in 0..6 {
                m[(i, j)] += p[i] * p[j];
            }
        }
    }
    let e = SymmetricEigen::new(m).eigenvalues;
    let max = e.iter().fold(0.0f64, |a, &b| a.max(b));
    if max <= 0.0 {
        return 0;
    }
    e.iter().filter(|&&x| x > 1e-12 * max).count()
}

/// The origin-centred ball radius of the hull of `points`, or why there is none.
pub(crate) fn ball_radius(points: &[W6]) -> Result<f64, ZeroQuality> {
    let rank = span_rank(points);
    if rank < 6 {
        return Err(ZeroQuality::RankDeficient { rank });
    }
    match hull_min_offset(points) {
        Ok(h) => {
            log::trace!(
                "hull of {} wrenches: {} facets ({} made)",
                points.len(),
                h.facets,
                h.created
            );
            Ok(h.min_offset)
        }
        Err(HullError::Degenerate) => Err(ZeroQuality::NoForceClosure),
        Err(e) => Err(ZeroQuality::Hull(e.to_string())),
    }
}

/// The GWS quality of `contacts` about `centre` with length scale `length`, normalised by
/// `ows_radius`.
pub(crate) fn quality_of(
    contacts: &[Contact],
    centre: &Point3,
    length: f64,
    ows_radius: f64,
    options: &QualityOptions,
) -> QualityResult {
    let n = contacts.len();
    if n == 0 {
        return QualityResult::zero(0, ows_radius, ZeroQuality::NoContacts);
    }
    if !options_ok(options) {
        return QualityResult::zero(n, ows_radius, ZeroQuality::InvalidOptions);
    }
    if contacts.iter().any(|c| {
        !c.position.iter().all(|x| x.is_finite())
            || !c.normal.iter().all(|x| x.is_finite())
            || (c.normal.norm() - 1.0).abs() > 1e-6
    }) {
        return QualityResult::zero(n, ows_radius, ZeroQuality::InvalidContact);
    }
    let w = contact_wrenches(contacts, centre, length, options);
    let wrenches = w.len();
    match ball_radius(&w) {
        Ok(r) => {
            // "Strictly inside": a margin well above the hull's joggle.
            let force_closure = r > 1e-7;
            QualityResult {
                quality: if force_closure { r / ows_radius } else { 0.0 },
                gws_radius: r,
                ows_radius,
                contacts: n,
                wrenches,
                force_closure,
                reason: (!force_closure).then_some(ZeroQuality::NoForceClosure),
            }
        }
        Err(reason) => QualityResult {
            wrenches,
            ..QualityResult::zero(n, ows_radius, reason)
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tangents_are_orthonormal() {
        for n in [
            Vector3::x(),
            -Vector3::z(),
            Vector3::new(0.3, -0.4, 0.866).normalize(),
        ] {
            let (a, b) = tangents(&n);
            assert!(a.dot(&n).abs() < 1e-12 && b.dot(&n).abs() < 1e-12 && a.dot(&b).abs() < 1e-12);
            assert!((a.norm() - 1.0).abs() < 1e-12 && (b.norm() - 1.0).abs() < 1e-12);
            assert!((a.cross(&b) - n).norm() < 1e-12);
        }
    }

    #[test]
    fn a_contact_grid_keeps_its_corners_and_the_same_ball() {
        // A 3 x 3 grid on the face z = 0.02 of a cube and one contact opposite it.
        let mut contacts = Vec::new();
        for i in -1..=1 {
            for j in -1..=1 {
                let p = Point3::new(0.005 * f64::from(i), 0.005 * f64::from(j), 0.02);
                contacts.push(Contact::new(p, -Vector3::z()));
            }
        }
        contacts.push(Contact::new(Point3::new(0.0, 0.0, -0.02), Vector3::z()));
        let kept = outline(&contacts);
        assert_eq!(kept.len(), 5, "{kept:?}");
        let options = QualityOptions {
            model: ContactModel::SoftFinger,
            ..QualityOptions::default()
        };
        let all: Vec<W6> = contacts
            .iter()
            .flat_map(|c| {
                contact_wrenches(std::slice::from_ref(c), &Point3::origin(), 0.03, &options)
            })
            .collect();
        let fewer = contact_wrenches(&contacts, &Point3::origin(), 0.03, &options);
        assert!(fewer.len() < all.len());
        let a = ball_radius(&all).unwrap();
        let b = ball_radius(&fewer).unwrap();
        assert!(a > 0.0 && (a - b).abs() < 1e-6 * a, "{a} {b}");
    }

    #[test]
    fn dedup_merges_near_identical_wrenches() {
        let a = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        let b = [1.0 + 1e-12, 0.0, 0.0, 0.0, 0.0, 0.0];
        assert_eq!(dedup(vec![a, b, a]).len(), 1);
    }

    #[test]
    fn rank_of_frictionless_contacts_is_small() {
        let c = [
            Contact::new(Point3::new(1.0, 0.0, 0.0), -Vector3::x()),
            Contact::new(Point3::new(-1.0, 0.0, 0.0), Vector3::x()),
        ];
        let w = contact_wrenches(
            &c,
            &Point3::origin(),
            1.0,
            &QualityOptions::with_friction(0.0),
        );
        assert_eq!(w.len(), 2);
        assert_eq!(span_rank(&w), 1);
    }
}

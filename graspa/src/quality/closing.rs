//! Closing a hand on an object mesh with parry3d: every finger moves from its open position
//! (prismatic fingers by a linear shape cast, revolute ones turned about their joint axis in
//! steps no larger than the finger is thick, each step a parry3d intersection test, the first
//! colliding step bisected to 1 mrad) and stops at its first contact; the contacts are read off
//! the f64 mesh.
//!
//! Fingers do not interact with each other (no finger-finger collisions, no coupled joints):
//! since each stops at its own first contact, "equal velocity" only orders the contacts in
//! time and does not change them.

use parry3d::math::{Pose as GPose, Rot3, Vec3 as GVec3};
use parry3d::query::{self, PointQuery, PointQueryWithLocation, Ray, RayCast, ShapeCastOptions};
use parry3d::shape::{Capsule, Cuboid, Shape};
use serde::{Deserialize, Serialize};

use super::QualityError;
use super::hand::{BoxShape, ContactSampling, FingerShape, HandModel, Motion};
use super::object::{ObjectModel, from_glam, to_glam, vec_to_glam};
use super::wrench::Contact;
use iolite_robots::math::{Point3, Pose, Vector3};

/// What one finger did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FingerClosure {
    /// The finger's name.
    pub name: String,
    /// Whether it stopped on the object (else it ran its whole travel or range).
    pub touched: bool,
    /// How far it moved: metres for a prismatic finger, radians for a revolute one.
    pub travel: f64,
    /// How many contacts it made.
    pub contacts: usize,
}

/// The hand closed on the object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Closure {
    /// All contacts, object frame.
    pub contacts: Vec<Contact>,
    /// Per finger, in the order of [`HandModel::fingers`].
    pub fingers: Vec<FingerClosure>,
    /// Whether the open hand (palm or a finger) already intersects or encloses the object, as
    /// for a box wider than the gripper's opening. The fingers are closed anyway (those
    /// already in contact stop at once), as GraspStudio does.
    pub initial_collision: bool,
}

impl Closure {
    /// Number of fingers that touched the object.
    pub fn touching_fingers(&self) -> usize {
        self.fingers.iter().filter(|f| f.touched).count()
    }

    /// The mean of the contact points (GraspStudio's grasp centre), `None` without contacts.
    pub fn contact_centre(&self) -> Option<Point3> {
        if self.contacts.is_empty() {
            return None;
        }
        let sum = self
            .contacts
            .iter()
            .fold(Vector3::zeros(), |s, c| s + c.position.coords);
        Some(Point3::from(sum / self.contacts.len() as f64))
    }
}

fn gpose(p: &Pose) -> GPose {
    let q = p.rotation.quaternion();
    GPose::from_parts(
        vec_to_glam(&p.translation.vector),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    )
}

fn v3(a: &[f64; 3]) -> Vector3 {
    Vector3::new(a[0], a[1], a[2])
}

/// A body's parry shape and its pose in the hand frame.
fn body(shape: &FingerShape) -> (Box<dyn Shape>, Pose) {
    match shape {
        FingerShape::Capsule { a, b, radius } => (
            Box::new(Capsule::new(
                vec_to_glam(&v3(a)),
                vec_to_glam(&v3(b)),
                *radius as f32,
            )),
            Pose::identity(),
        ),
        FingerShape::Box(b) => box_body(b),
    }
}

fn box_body(b: &BoxShape) -> (Box<dyn Shape>, Pose) {
    (
        Box::new(Cuboid::new(vec_to_glam(&v3(&b.half_extents)))),
        Pose::translation(b.center[0], b.center[1], b.center[2]),
    )
}

fn geometry(e: query::Unsupported) -> QualityError {
    QualityError::Geometry(format!("parry3d: {e}"))
}

/// Whether a body at `pose` (object frame) intersects or encloses the object, or sits inside it.
fn collides(shape: &dyn Shape, pose: &Pose, object: &ObjectModel) -> Result<bool, QualityError> {
    let g = gpose(pose);
    let mesh = object.trimesh();
    if query::intersection_test(&g, shape, &GPose::IDENTITY, mesh)
        .map_err(geometry)?
        .intersecting
    {
        return Ok(true);
    }
    // No surface crossing: either apart, or one inside the other.
    let centre = to_glam(&Point3::from(pose.translation.vector));
    if mesh.contains_local_point(centre) {
        return Ok(true);
    }
    Ok(object
        .vertices()
        .first()
        .is_some_and(|v| shape.contains_point(&g, to_glam(v))))
}

/// Whether the open hand at `pose` (hand frame in the object frame) collides with the object.
///
/// # Errors
/// [`QualityError::NonFinitePose`] for a pose with NaN or infinite entries.
pub fn hand_collides(
    hand: &HandModel,
    object: &ObjectModel,
    pose: &Pose,
) -> Result<bool, QualityError> {
    check_pose(pose)?;
    let (palm, palm_local) = box_body(&hand.palm);
    if collides(palm.as_ref(), &(pose * palm_local), object)? {
        return Ok(true);
    }
    for f in &hand.fingers {
        let (shape, local) = body(&f.shape);
        if collides(shape.as_ref(), &(pose * local), object)? {
            return Ok(true);
        }
    }
    Ok(false)
}

/// The grasp pose backed off along the hand's -z (out of the palm, away from the object)
/// until the open hand no longer collides with the object: `pose` itself when it is clear,
/// else the first of `step`, `2 step`, ... up to `max` metres back that is; `None` when none
/// is. GRASPA's quality tool does the same before closing the hand (a planned pose touches
/// or enters the real surface wherever the planner's model of the object was too small).
///
/// # Errors
/// [`QualityError::NonFinitePose`] for a pose with NaN or infinite entries or a step that is
/// not positive.
pub fn backed_off(
    hand: &HandModel,
    object: &ObjectModel,
    pose: &Pose,
    step: f64,
    max: f64,
) -> Result<Option<Pose>, QualityError> {
    check_pose(pose)?;
    if !(step > 0.0 && step.is_finite() && max.is_finite()) {
        return Err(QualityError::NonFinitePose);
    }
    let steps = (max / step).floor().max(0.0) as usize;
    for k in 0..=steps {
        let back = pose * Pose::translation(0.0, 0.0, -(k as f64) * step);
        if !hand_collides(hand, object, &back)? {
            return Ok(Some(back));
        }
    }
    Ok(None)
}

fn check_pose(pose: &Pose) -> Result<(), QualityError> {
    let ok = pose.translation.vector.iter().all(|x| x.is_finite())
        && pose.rotation.coords.iter().all(|x| x.is_finite());
    if ok {
        Ok(())
    } else {
        Err(QualityError::NonFinitePose)
    }
}

/// Angular resolution of a revolute finger's stop (rad).
const ANGLE_TOLERANCE: f64 = 1e-3;

/// The largest angular step (rad) a revolute finger may take between two collision tests:
/// its farthest point from the joint moves at most the finger's thickness (its radius, or
/// its box's smallest half extent), so consecutive positions overlap and no surface can pass
/// between them.
fn revolute_step(shape: &FingerShape, joint: &Vector3) -> f64 {
    let (thickness, reach) = match shape {
        FingerShape::Capsule { a, b, radius } => (
            *radius,
            (v3(a) - joint).norm().max((v3(b) - joint).norm()) + radius,
        ),
        FingerShape::Box(b) => {
            let h = v3(&b.half_extents);
            (h.min(), (v3(&b.center) - joint).norm() + h.norm())
        }
    };
    (thickness / reach.max(1e-9)).clamp(1e-3, 0.1)
}

/// A finger body turning about its joint (everything in the object frame).
struct Sweep<'a> {
    shape: &'a dyn Shape,
    /// The body's pose at angle 0.
    start: &'a Pose,
    joint: &'a Point3,
    /// The joint axis (right-hand rule).
    axis: nalgebra::Unit<Vector3>,
    /// The angle between two collision tests.
    step: f64,
}

impl Sweep<'_> {
    fn at(&self, angle: f64) -> Pose {
        let turn = nalgebra::UnitQuaternion::from_axis_angle(&self.axis, angle);
        let about = Pose::from_parts(self.joint.coords.into(), turn)
            * Pose::translation(-self.joint.x, -self.joint.y, -self.joint.z);
        about * self.start
    }

    fn touches(&self, angle: f64, mesh: &dyn Shape) -> Result<bool, QualityError> {
        Ok(
            query::intersection_test(&gpose(&self.at(angle)), self.shape, &GPose::IDENTITY, mesh)
                .map_err(geometry)?
                .intersecting,
        )
    }

    /// The first angle in `[0, range]` where the body touches `mesh` (to
    /// [`ANGLE_TOLERANCE`]) and the mesh point it touches there; `None` if it never does.
    /// Stepped collision tests, then bisection of the first step that collides: parry3d's
    /// nonlinear shape cast gives the same stop on a triangle mesh at many times the cost.
    fn first_contact(
        &self,
        range: f64,
        mesh: &dyn Shape,
    ) -> Result<Option<(f64, Point3)>, QualityError> {
        let steps = (range / self.step).ceil().max(1.0) as usize;
        let mut free = 0.0;
        let mut hit = None;
        for k in 0..=steps {
            let angle = (k as f64 * self.step).min(range);
            if self.touches(angle, mesh)? {
                hit = Some(angle);
                break;
            }
            free = angle;
        }
        let Some(mut blocked) = hit else {
            return Ok(None);
        };
        if blocked > 0.0 {
            while blocked - free > ANGLE_TOLERANCE {
                let mid = 0.5 * (free + blocked);
                if self.touches(mid, mesh)? {
                    blocked = mid;
                } else {
                    free = mid;
                }
            }
        }
        let stop = if blocked == 0.0 { 0.0 } else { free };
        let c = query::contact(
            &gpose(&self.at(blocked)),
            self.shape,
            &GPose::IDENTITY,
            mesh,
            0.0,
        )
        .map_err(geometry)?;
        Ok(c.map(|c| (stop, Point3::from(from_glam(c.point2)))))
    }
}

/// The contact at an object-frame surface point `p` (the nearest triangle's inward normal);
/// `push` is the finger's direction of motion there, the fallback normal.
fn contact_at(object: &ObjectModel, p: Point3, push: Vector3, finger: usize) -> Contact {
    let (_, (tri, _)) = object
        .trimesh()
        .project_local_point_and_get_location(to_glam(&p), false);
    let n = -object.face_normal(tri as usize);
    let normal = if n.norm() > 0.5 {
        n
    } else {
        push.try_normalize(0.0).unwrap_or_else(Vector3::z)
    };
    Contact {
        position: p,
        normal,
        finger,
    }
}

/// The grid contacts of a box pad stopped at `pad_pose` (object frame), moving along `dir`
/// (object frame, unit): rays from the leading face's grid points along `dir`, kept when the
/// surface is within the tolerance of the face and faces the pad.
fn grid_contacts(
    object: &ObjectModel,
    b: &BoxShape,
    pad_pose: &Pose,
    (dir_hand, dir): (&Vector3, &Vector3),
    (rows, cols): (usize, usize),
    tolerance: f64,
    finger: usize,
) -> Vec<Contact> {
    // The leading face: the box axis most aligned with the motion.
    let d = dir_hand.abs();
    let i = if d.x >= d.y && d.x >= d.z {
        0
    } else if d.y >= d.z {
        1
    } else {
        2
    };
    let (j, k) = match i {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let h = b.half_extents;
    let mut out = Vec::new();
    let tol = tolerance.max(1e-4);
    for r in 0..rows {
        for c in 0..cols {
            let mut q = Vector3::zeros();
            q[i] = dir_hand[i].signum() * h[i];
            q[j] = ((r as f64 + 0.5) / rows as f64 - 0.5) * 2.0 * h[j];
            q[k] = ((c as f64 + 0.5) / cols as f64 - 0.5) * 2.0 * h[k];
            // q is in the box's local frame (its centre); into the object frame.
            let start = pad_pose * Point3::from(q) - dir * tol;
            let ray = Ray::new(to_glam(&start), vec_to_glam(dir));
            let Some(hit) =
                object
                    .trimesh()
                    .cast_local_ray_and_get_normal(&ray, (2.0 * tol) as f32, false)
            else {
                continue;
            };
            let p = start + dir * f64::from(hit.time_of_impact);
            let contact = contact_at(object, p, *dir, finger);
            if contact.normal.dot(dir) > 0.0 {
                out.push(contact);
            }
        }
    }
    out
}

/// Closes `hand` at `pose` (its hand frame in the object frame, m) on `object`.
///
/// # Errors
/// [`QualityError::NonFinitePose`] for a NaN or infinite pose; [`QualityError::Geometry`] if
/// parry3d cannot cast a finger shape on the mesh.
pub fn close_hand(
    hand: &HandModel,
    object: &ObjectModel,
    pose: &Pose,
) -> Result<Closure, QualityError> {
    close(hand, object, pose, true)
}

/// [`close_hand`], the collision test of the open hand skipped (reported as no collision)
/// when `check_collision` is false.
pub(crate) fn close(
    hand: &HandModel,
    object: &ObjectModel,
    pose: &Pose,
    check_collision: bool,
) -> Result<Closure, QualityError> {
    check_pose(pose)?;
    let initial_collision = check_collision && hand_collides(hand, object, pose)?;
    let mesh = object.trimesh();
    let mut contacts = Vec::new();
    let mut fingers = Vec::with_capacity(hand.fingers.len());
    for (fi, finger) in hand.fingers.iter().enumerate() {
        let (shape, local) = body(&finger.shape);
        let start = pose * local;
        let before = contacts.len();
        let (touched, travel) = match finger.motion {
            Motion::Prismatic { direction, travel } => {
                let dir_hand = v3(&direction);
                let dir = pose.rotation * dir_hand;
                let options = ShapeCastOptions {
                    max_time_of_impact: travel as f32,
                    target_distance: 0.0,
                    stop_at_penetration: true,
                    compute_impact_geometry_on_penetration: true,
                };
                let hit = query::cast_shapes(
                    &gpose(&start),
                    vec_to_glam(&dir),
                    shape.as_ref(),
                    &GPose::IDENTITY,
                    GVec3::ZERO,
                    mesh,
                    options,
                )
                .map_err(geometry)?;
                match hit {
                    Some(hit) => {
                        let s = f64::from(hit.time_of_impact).clamp(0.0, travel);
                        let at = Pose::from_parts((dir * s).into(), Default::default()) * start;
                        if let (FingerShape::Box(b), ContactSampling::Grid { rows, cols }) =
                            (&finger.shape, finger.contacts)
                        {
                            contacts.extend(grid_contacts(
                                object,
                                b,
                                &at,
                                (&dir_hand, &dir),
                                (rows, cols),
                                hand.contact_tolerance,
                                fi,
                            ));
                        }
                        if contacts.len() == before {
                            let p = Point3::from(from_glam(hit.witness2));
                            contacts.push(contact_at(object, p, dir, fi));
                        }
                        (true, s)
                    }
                    None => (false, travel),
                }
            }
            Motion::Revolute {
                origin,
                axis,
                range,
            } => {
                let axis_obj = pose.rotation * v3(&axis);
                let joint = pose * Point3::from(v3(&origin));
                let sweep = Sweep {
                    shape: shape.as_ref(),
                    start: &start,
                    joint: &joint,
                    axis: nalgebra::Unit::new_normalize(axis_obj),
                    step: revolute_step(&finger.shape, &v3(&origin)),
                };
                match sweep.first_contact(range, mesh)? {
                    Some((angle, p)) => {
                        // The finger's velocity at the contact: axis x (p - joint).
                        let push = axis_obj.cross(&(p - joint));
                        contacts.push(contact_at(object, p, push, fi));
                        (true, angle)
                    }
                    None => (false, range),
                }
            }
        };
        fingers.push(FingerClosure {
            name: finger.name.clone(),
            touched,
            travel,
            contacts: contacts.len() - before,
        });
    }
    Ok(Closure {
        contacts,
        fingers,
        initial_collision,
    })
}

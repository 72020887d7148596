//! The hand box against the table and the other objects, with parry3d: the table is a
//! half-space, each neighbour the convex hull of points on its superquadric (convex for
//! exponents up to 2, which the fits keep to).

use iolite_robots::math::{Pose, Vector3};
use iolite_superquadric::Superquadric;
use nalgebra::Translation3;
use parry3d::math::{Pose3, Rot3, Vec3};
use parry3d::query::{contact, intersection_test};
use parry3d::shape::{ConvexPolyhedron, Cuboid, HalfSpace};

use crate::hand::HandGeometry;

/// Points sampled on a neighbour's surface for its hull.
const HULL_POINTS: usize = 200;

/// The scene the hand must keep clear of: the table plane and the other objects.
pub struct Obstacles {
    table_z: f64,
    neighbours: Vec<(Pose3, ConvexPolyhedron)>,
}

impl Obstacles {
    /// The table at height `table_z` (root z, its normal up) and the superquadrics of the
    /// other objects; a neighbour whose hull cannot be built (a degenerate shape) is left
    /// out with a warning.
    pub fn new(table_z: f64, neighbours: &[Superquadric]) -> Self {
        let neighbours = neighbours
            .iter()
            .enumerate()
            .filter_map(|(i, sq)| {
                let points: Vec<Vec3> = sq
                    .sample_surface(HULL_POINTS)
                    .iter()
                    .map(|p| to_vec3(&(p.coords - sq.centre)))
                    .collect();
                let hull = ConvexPolyhedron::from_convex_hull(&points);
                if hull.is_none() {
                    log::warn!("obstacle {i}: no convex hull of its superquadric, ignored");
                }
                hull.map(|h| (Pose3::from_translation(to_vec3(&sq.centre)), h))
            })
            .collect();
        Self {
            table_z,
            neighbours,
        }
    }

    /// The table height.
    pub fn table_z(&self) -> f64 {
        self.table_z
    }

    /// How far (metres, along root +z) the hand at `pose` must rise for its box to clear
    /// the table by `safety`; 0 when the box is above the table already.
    pub fn table_lift(&self, pose: &Pose, hand: &HandGeometry, safety: f64) -> f64 {
        let (hand_pose, cuboid) = hand_box(pose, hand);
        let table = HalfSpace::new(Vec3::Z);
        let table_pose = Pose3::from_translation(Vec3::new(0.0, 0.0, self.table_z as f32));
        // The half-space first: parry's cuboid-first dispatch measures a depth that grows as
        // the box rises.
        match contact(&table_pose, &table, &hand_pose, &cuboid, 0.0) {
            Ok(Some(c)) if c.dist < 0.0 => -f64::from(c.dist) + safety,
            _ => 0.0,
        }
    }

    /// The first neighbour the hand box at `pose` intersects.
    pub fn hit(&self, pose: &Pose, hand: &HandGeometry) -> Option<usize> {
        let (hand_pose, cuboid) = hand_box(pose, hand);
        self.neighbours.iter().position(|(p, hull)| {
            intersection_test(&hand_pose, &cuboid, p, hull).is_ok_and(|r| r.intersecting)
        })
    }
}

/// The hand's box as a parry cuboid and its pose in the root frame.
fn hand_box(pose: &Pose, hand: &HandGeometry) -> (Pose3, Cuboid) {
    let (half, centre) = hand.box_half_extents_and_centre();
    let centre_pose = pose * Translation3::new(centre[0], centre[1], centre[2]);
    let q = centre_pose.rotation;
    let p = Pose3::from_parts(
        to_vec3(&centre_pose.translation.vector),
        Rot3::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32),
    );
    let cuboid = Cuboid::new(Vec3::new(half[0] as f32, half[1] as f32, half[2] as f32));
    (p, cuboid)
}

fn to_vec3(v: &Vector3) -> Vec3 {
    Vec3::new(v.x as f32, v.y as f32, v.z as f32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hand::Hand;
    use iolite_robots::math::Rotation;

    fn at(x: f64, y: f64, z: f64) -> Pose {
        Pose::from_parts(Translation3::new(x, y, z), Rotation::identity())
    }

    #[test]
    fn a_box_below_the_table_is_lifted_by_its_depth() {
        let obstacles = Obstacles::new(-0.15, &[]);
        let right = HandGeometry::icub(Hand::Right);
        // The right box spans z 0..0.05 in the hand frame: at z = -0.17 its bottom is 2 cm
        // under the table.
        let lift = obstacles.table_lift(&at(-0.3, 0.0, -0.17), &right, 0.005);
        assert!((lift - 0.025).abs() < 1e-4, "{lift}");
        assert_eq!(
            obstacles.table_lift(&at(-0.3, 0.0, -0.1), &right, 0.005),
            0.0
        );
    }

    #[test]
    fn the_hand_box_hits_a_neighbour_it_overlaps() {
        let can = Superquadric::upright(
            Vector3::new(-0.3, 0.1, -0.1),
            0.0,
            [0.03, 0.03, 0.05],
            0.1,
            1.0,
        );
        let obstacles = Obstacles::new(-0.15, &[can]);
        let right = HandGeometry::icub(Hand::Right);
        assert_eq!(obstacles.hit(&at(-0.3, 0.06, -0.1), &right), Some(0));
        assert_eq!(obstacles.hit(&at(-0.3, -0.1, -0.1), &right), None);
    }
}

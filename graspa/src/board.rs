//! The GRASPA board: its six regions and its placement in the robot's root frame.
//!
//! The board frame is GRASPA's: millimetres, origin at the board's marker corner, x along
//! the board's long side, y away from the robot, z up. Regions R1..R6 split the scored area
//! (60 x 42 cm) in two columns and three rows.

use iolite_robots::math::Pose;
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::scene::SceneObject;

/// The default board pose in the root frame: x, y, z (metres) and yaw about root z
/// (degrees). See the module documentation for why.
pub const DEFAULT_BOARD: [f64; 4] = [-0.15, 0.25, -0.15, 90.0];

/// GRASPA's six layout regions, board frame, millimetres: `[x_min, x_max, y_min, y_max]`.
pub const REGIONS: [[f64; 4]; 6] = [
    [-256.5, 40.5, -29.5, 110.5],
    [-553.5, -256.5, -29.5, 110.5],
    [-256.5, 40.5, 110.5, 250.5],
    [-553.5, -256.5, 110.5, 250.5],
    [-256.5, 40.5, 250.5, 390.5],
    [-553.5, -256.5, 250.5, 390.5],
];

/// The region (1..=6) a board position (millimetres) is in, if any: the first of
/// [`regions_of`], which is how GRASPA's script places an object.
pub fn region_of(x: f64, y: f64) -> Option<usize> {
    regions_of(x, y).next()
}

/// Every region (1..=6) a board position (millimetres) is in, bounds inclusive: two for a
/// point on a shared boundary, four at a shared corner. GRASPA's script counts a pose in each.
pub fn regions_of(x: f64, y: f64) -> impl Iterator<Item = usize> {
    REGIONS
        .iter()
        .enumerate()
        .filter(move |(_, r)| x >= r[0] && x <= r[1] && y >= r[2] && y <= r[3])
        .map(|(i, _)| i + 1)
}

/// The board pose in the root frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Board {
    /// Origin, metres.
    pub origin: Vector3<f64>,
    /// Yaw about root z, degrees.
    pub yaw_deg: f64,
}

impl Board {
    /// From `[x, y, z, yaw_deg]`.
    pub fn new(v: [f64; 4]) -> Self {
        Self {
            origin: Vector3::new(v[0], v[1], v[2]),
            yaw_deg: v[3],
        }
    }

    fn rz(&self) -> Matrix3<f64> {
        *Rotation3::from_axis_angle(&Vector3::z_axis(), self.yaw_deg.to_radians()).matrix()
    }

    /// A board point (millimetres) in the root frame (metres).
    pub fn point_to_root(&self, p_mm: &Vector3<f64>) -> Vector3<f64> {
        self.origin + self.rz() * p_mm / 1000.0
    }

    /// A board pose (millimetres) in the root frame (metres).
    pub fn pose_to_root(&self, o: &SceneObject) -> Pose {
        let r = Rotation3::from_matrix_unchecked(self.rz() * o.rotation);
        Pose::from_parts(
            Translation3::from(self.point_to_root(&o.position)),
            UnitQuaternion::from_rotation_matrix(&r),
        )
    }

    /// A root-frame pose as a board pose (millimetres).
    pub fn pose_from_root(&self, name: &str, p: &Pose) -> SceneObject {
        let rzt = self.rz().transpose();
        SceneObject {
            name: name.to_owned(),
            rotation: rzt * p.rotation.to_rotation_matrix().matrix(),
            position: rzt * (p.translation.vector - self.origin) * 1000.0,
        }
    }
}

/// Parses `--board "x y z yaw"` (metres, degrees; spaces or commas).
///
/// # Errors
/// Not 4 numbers, or a non-finite one.
pub fn parse_board(text: &str) -> Result<Board, String> {
    let words: Vec<&str> = text
        .split([' ', ',', '\t'])
        .filter(|w| !w.is_empty())
        .collect();
    let values: Vec<f64> = words
        .iter()
        .map(|w| {
            w.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("--board: {w:?} is not a finite number"))
        })
        .collect::<Result<_, String>>()?;
    let v: [f64; 4] = values.try_into().map_err(|_| {
        format!("--board takes 4 numbers \"x y z yaw\" (metres, degrees), got {text:?}")
    })?;
    Ok(Board::new(v))
}

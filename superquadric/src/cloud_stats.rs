//! Bounding box and principal axes of a cloud: what the fits start from.

use nalgebra::{Matrix2, Matrix3, Point3, Rotation3, SymmetricEigen, Vector3};

/// Axis-aligned extent and covariance of a non-empty cloud.
#[derive(Debug, Clone, Copy)]
pub(crate) struct CloudStats {
    /// Smallest coordinates.
    pub(crate) min: Vector3<f64>,
    /// Largest coordinates.
    pub(crate) max: Vector3<f64>,
    /// Covariance about the mean.
    pub(crate) covariance: Matrix3<f64>,
}

impl CloudStats {
    /// The statistics of `points`; `None` when empty.
    pub(crate) fn new(points: &[Point3<f64>]) -> Option<Self> {
        let first = points.first()?.coords;
        let (mut min, mut max, mut sum) = (first, first, Vector3::zeros());
        for p in points {
            min = min.inf(&p.coords);
            max = max.sup(&p.coords);
            sum += p.coords;
        }
        let mean = sum / points.len() as f64;
        let mut covariance = Matrix3::zeros();
        for p in points {
            let d = p.coords - mean;
            covariance += d * d.transpose();
        }
        covariance /= points.len() as f64;
        Some(Self {
            min,
            max,
            covariance,
        })
    }

    /// Extent along each root axis.
    pub(crate) fn extent(&self) -> Vector3<f64> {
        self.max - self.min
    }

    /// The heading of the largest horizontal spread (rad): the principal axis of the x-y
    /// covariance.
    pub(crate) fn horizontal_heading(&self) -> f64 {
        let c = Matrix2::new(
            self.covariance[(0, 0)],
            self.covariance[(0, 1)],
            self.covariance[(1, 0)],
            self.covariance[(1, 1)],
        );
        0.5 * (2.0 * c[(0, 1)]).atan2(c[(0, 0)] - c[(1, 1)])
    }

    /// The principal axes (columns, by decreasing variance) as a proper rotation, and the
    /// variances.
    pub(crate) fn principal_axes(&self) -> (Rotation3<f64>, Vector3<f64>) {
        let eigen = SymmetricEigen::new(self.covariance);
        let mut order = [0, 1, 2];
        order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
        let x = eigen.eigenvectors.column(order[0]).into_owned();
        let y = eigen.eigenvectors.column(order[1]).into_owned();
        let z = x.cross(&y);
        let m = Matrix3::from_columns(&[x, y, z]);
        let variances = Vector3::new(
            eigen.eigenvalues[order[0]],
            eigen.eigenvalues[order[1]],
            eigen.eigenvalues[order[2]],
        );
        (Rotation3::from_matrix_unchecked(m), variances)
    }
}

/// The box of `points` in the frame turned by `rotation` (local to root): its centre in
/// the root frame and its half extents along the local axes.
pub(crate) fn rotated_box(
    points: &[Point3<f64>],
    rotation: &Rotation3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let mut min = Vector3::repeat(f64::INFINITY);
    let mut max = Vector3::repeat(f64::NEG_INFINITY);
    for p in points {
        let q = rotation.inverse_transform_vector(&p.coords);
        min = min.inf(&q);
        max = max.sup(&q);
    }
    (rotation * (0.5 * (min + max)), 0.5 * (max - min))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heading_and_axes_of_a_turned_segment() {
        let dir = Vector3::new(0.6f64.cos(), 0.6f64.sin(), 0.0);
        let side = Vector3::new(-dir.y, dir.x, 0.0);
        let points: Vec<_> = (0..50)
            .map(|i| Point3::from(dir * (i as f64 * 0.002) + side * (0.001 * (i % 3) as f64)))
            .collect();
        let stats = CloudStats::new(&points).unwrap();
        assert!((stats.horizontal_heading() - 0.6).abs() < 0.02);
        let (r, v) = stats.principal_axes();
        assert!((r * Vector3::x()).dot(&dir).abs() > 0.999);
        assert!(v[0] > v[1] && v[1] >= v[2]);
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-9);
        let (_, half) = rotated_box(
            &points,
            &Rotation3::from_axis_angle(&Vector3::z_axis(), 0.6),
        );
        assert!((half.x - 0.049).abs() < 1e-3, "{half:?}");
    }
}

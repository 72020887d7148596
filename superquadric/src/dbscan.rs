//! DBSCAN clustering on a k-d tree (kiddo): O(N log N) for the neighbourhood queries,
//! where the iCub ctrlLib version compares every pair.

use std::collections::VecDeque;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::Point3;

/// The indices (ascending) of the largest DBSCAN cluster of `points`, empty when every
/// point is noise.
///
/// A point is a core point when at least `min_points` other points lie within `eps` (m)
/// of it, as in ctrlLib; a cluster is every point reachable from a core point through
/// core points, plus the border points within `eps` of them. A tie between clusters of
/// equal size goes to the one found first (lowest first index).
pub fn largest_cluster(points: &[Point3<f64>], eps: f64, min_points: usize) -> Vec<usize> {
    let coords: Vec<[f64; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    let Ok(tree) = ImmutableKdTree::<f64, 3>::new_from_slice(&coords) else {
        return Vec::new();
    };
    let r2 = eps * eps;
    let neighbours = |i: usize| -> Vec<usize> {
        tree.query(&coords[i])
            .within::<SquaredEuclidean<f64>>(r2)
            .unsorted()
            .execute()
            .into_iter()
            .map(|n| n.item as usize)
            .collect()
    };
    // The query includes the point itself.
    let core: Vec<bool> = (0..points.len())
        .map(|i| neighbours(i).len() > min_points)
        .collect();
    let mut label = vec![usize::MAX; points.len()];
    let mut best: (usize, usize) = (0, 0); // (cluster id, size)
    let mut queue = VecDeque::new();
    let mut next_id = 0;
    for start in 0..points.len() {
        if !core[start] || label[start] != usize::MAX {
            continue;
        }
        let id = next_id;
        next_id += 1;
        label[start] = id;
        queue.push_back(start);
        let mut size = 0;
        while let Some(i) = queue.pop_front() {
            size += 1;
            if !core[i] {
                continue;
            }
            for j in neighbours(i) {
                if label[j] == usize::MAX {
                    label[j] = id;
                    queue.push_back(j);
                }
            }
        }
        if size > best.1 {
            best = (id, size);
        }
    }
    if best.1 == 0 {
        return Vec::new();
    }
    (0..points.len()).filter(|&i| label[i] == best.0).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blob(centre: [f64; 3], n: usize, step: f64) -> Vec<Point3<f64>> {
        (0..n)
            .map(|i| {
                let (a, b) = ((i % 10) as f64, (i / 10) as f64);
                Point3::new(centre[0] + a * step, centre[1] + b * step, centre[2])
            })
            .collect()
    }

    #[test]
    fn keeps_the_largest_cluster_and_drops_noise() {
        let mut points = blob([0.0, 0.0, 0.0], 100, 0.003);
        points.extend(blob([0.5, 0.0, 0.0], 60, 0.003));
        points.push(Point3::new(0.2, 0.2, 0.2));
        points.push(Point3::new(-0.3, 0.1, 0.0));
        let kept = largest_cluster(&points, 0.01, 10);
        assert_eq!(kept, (0..100).collect::<Vec<_>>());
    }

    #[test]
    fn all_noise_gives_nothing() {
        let points: Vec<_> = (0..20).map(|i| Point3::new(i as f64, 0.0, 0.0)).collect();
        assert!(largest_cluster(&points, 0.01, 2).is_empty());
        assert!(largest_cluster(&[], 0.01, 2).is_empty());
    }

    #[test]
    fn border_points_join_the_cluster() {
        // A dense row plus one point just within eps of its end, itself not a core point.
        let mut points: Vec<_> = (0..30)
            .map(|i| Point3::new(i as f64 * 0.001, 0.0, 0.0))
            .collect();
        points.push(Point3::new(0.029 + 0.009, 0.0, 0.0));
        let kept = largest_cluster(&points, 0.01, 5);
        assert_eq!(kept.len(), 31);
    }
}

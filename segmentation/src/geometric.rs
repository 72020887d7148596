//! Instance masks from 3D geometry, with no model: the table plane is fitted to the `sfm`
//! cloud (RANSAC, then least squares), the points above it are grouped by Euclidean
//! clustering (a k-d tree), and each cluster is projected back into the left camera image.
//!
//! Objects whose outlines touch in the image are separated as long as they are apart in 3D
//! (by more than `cluster_tolerance`). Stereo leaves holes where it finds no texture (a plain
//! object's interior) and beside objects (occlusions): a hole whose border is almost all one
//! object is filled with it, and object labels grow a few pixels into the other unknown
//! pixels whose colour matches the object's.
//!
//! Some objects leave stereo almost nothing to match: a repetitive pattern (a knitted or
//! striped surface), or a thin flat object far from the cameras whose few points fall apart
//! into fragments. The texture method ([`LbpSegmenter`]) still sees them against the table, so
//! its blobs that no 3D cluster explains are added as objects of their own
//! ([`GeometricSettings::texture_completion`]). 3D decides how touching objects are split;
//! texture only adds what 3D missed.

use std::collections::VecDeque;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::labels::{BlobFilter, LabelImage, SegmentationError};
use crate::lbp::{LbpSegmenter, LbpSettings};
use crate::segmenter::{CloudInput, SegmentationInput, Segmenter};

/// Settings of [`GeometricSegmenter`]; lengths in metres, in the cloud's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometricSettings {
    /// Largest distance of a table point from the plane.
    pub plane_threshold: f64,
    /// RANSAC hypotheses.
    pub ransac_iterations: u32,
    /// Points the RANSAC scores each hypothesis on (a random subset of the cloud).
    pub ransac_sample: usize,
    /// The direction the table's normal is expected along (root +z), `None` for any plane.
    pub up: Option<[f64; 3]>,
    /// Largest angle between the table's normal and `up`, degrees.
    pub max_tilt_deg: f64,
    /// Points closer to the plane than this are the table's.
    pub min_height: f64,
    /// Points higher above the plane than this are not on the table.
    pub max_height: f64,
    /// Points further from the camera than this are ignored (the room behind the table).
    pub max_range: f64,
    /// Points closer than this belong to the same object.
    pub cluster_tolerance: f64,
    /// Smallest cluster, points.
    pub min_cluster_points: usize,
    /// Cell of the footprint grids on the table, metres: a cluster whose footprint lies
    /// mostly within a larger one's is part of the same object (the shadowed bottom or the
    /// top of an object that stereo cut off from the rest), since objects on a table stand
    /// side by side.
    pub footprint_cell: f64,
    /// A hole (connected unknown pixels) is filled with an object when at least this share
    /// of its border is that object.
    pub hole_border_share: f64,
    /// Holes larger than this (pixels) are never filled whole.
    pub max_hole_area: usize,
    /// Width of the band along each object's outline whose pixels are checked against the
    /// object's and the table's colour models, pixels.
    pub edge_band: u32,
    /// Pixels object labels grow into unknown pixels whose colour is more the object's than
    /// the table's.
    pub grow_iterations: u32,
    /// Clusters whose image regions touch merge when their colour histograms are at least
    /// this alike (Bhattacharyya coefficient, 0 to 1; above 1: never): the pieces stereo cuts
    /// a flat or holed object into (scissors' loops) look alike, different objects seldom do.
    pub merge_similarity: f64,
    /// Seed of the RANSAC sampling (the same cloud gives the same labels).
    pub seed: u64,
    /// Which clusters become blobs.
    pub filter: BlobFilter,
    /// The texture segmentation whose blobs complete the 3D clusters (objects stereo found
    /// too few points on); `None` keeps the 3D clusters alone.
    pub texture_completion: Option<LbpSettings>,
    /// A texture blob becomes an object of its own when at most this share of its pixels
    /// already belongs to a 3D cluster's object (0 to 1).
    pub completion_overlap: f64,
}

impl Default for GeometricSettings {
    fn default() -> Self {
        Self {
            plane_threshold: 0.006,
            ransac_iterations: 200,
            ransac_sample: 2000,
            up: Some([0.0, 0.0, 1.0]),
            max_tilt_deg: 30.0,
            min_height: 0.006,
            max_height: 0.40,
            max_range: 1.5,
            cluster_tolerance: 0.0035,
            min_cluster_points: 30,
            footprint_cell: 0.005,
            hole_border_share: 0.8,
            max_hole_area: 4000,
            edge_band: 4,
            grow_iterations: 6,
            merge_similarity: 0.8,
            seed: 1,
            filter: BlobFilter {
                min_area: 100,
                max_area: 40_000,
                top_bound: 0,
                bb_offset: 0,
                border: 3,
            },
            texture_completion: Some(LbpSettings::default()),
            completion_overlap: 0.3,
        }
    }
}

impl GeometricSettings {
    /// Checks the numbers.
    ///
    /// # Errors
    /// [`SegmentationError::Setting`] naming the bad one.
    pub fn validate(&self) -> Result<(), SegmentationError> {
        let positive = [
            ("plane_threshold", self.plane_threshold),
            ("max_height", self.max_height),
            ("max_range", self.max_range),
            ("cluster_tolerance", self.cluster_tolerance),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(SegmentationError::Setting(format!(
                    "{name} must be positive, not {v}"
                )));
            }
        }
        if !(self.min_height.is_finite() && self.min_height >= 0.0) {
            return Err(SegmentationError::Setting("min_height must be >= 0".into()));
        }
        if !(0.0..=90.0).contains(&self.max_tilt_deg) {
            return Err(SegmentationError::Setting(
                "max_tilt_deg must be within 0 to 90".into(),
            ));
        }
        for (name, v) in [
            ("hole_border_share", self.hole_border_share),
            ("completion_overlap", self.completion_overlap),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(SegmentationError::Setting(format!(
                    "{name} must be within 0 to 1, not {v}"
                )));
            }
        }
        if let Some(texture) = &self.texture_completion {
            texture.validate()?;
        }
        if self.ransac_iterations == 0 || self.ransac_sample < 3 {
            return Err(SegmentationError::Setting(
                "ransac_iterations must be positive and ransac_sample at least 3".into(),
            ));
        }
        if let Some(up) = self.up
            && !(up.iter().all(|c| c.is_finite()) && Vector3::from(up).norm() > 1e-9)
        {
            return Err(SegmentationError::Setting(
                "up must be a non-zero direction".into(),
            ));
        }
        self.filter.validate()
    }
}

/// A plane `normal . p = offset`, `normal` of unit length pointing to the camera's side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal.
    pub normal: Vector3<f64>,
    /// Offset along the normal.
    pub offset: f64,
}

impl Plane {
    /// Signed distance of `p` from the plane, positive on the normal's side.
    pub fn height(&self, p: &Vector3<f64>) -> f64 {
        self.normal.dot(p) - self.offset
    }

    /// The plane's z at (x, y); `None` for a plane within 60 degrees of vertical.
    pub fn z_at(&self, x: f64, y: f64) -> Option<f64> {
        let n = self.normal;
        (n.z.abs() > 0.5).then(|| (self.offset - n.x * x - n.y * y) / n.z)
    }
}

/// What one frame's segmentation found, for logs and pictures.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GeometricReport {
    /// The table plane, if one was found.
    pub table: Option<Plane>,
    /// Points of the cloud used (finite, within range).
    pub points: usize,
    /// Of those, the table's.
    pub table_points: usize,
    /// Clusters kept (before the blob filter).
    pub clusters: usize,
    /// Objects added from the texture segmentation (no 3D cluster explained them).
    pub texture_objects: usize,
}

/// Pixel states while painting the label image.
const UNKNOWN: u32 = 0;
/// A pixel that sees the table (or something that is no object).
const NOT_OBJECT: u32 = u32::MAX;

/// The geometric segmenter, reusing its buffers from frame to frame.
pub struct GeometricSegmenter {
    settings: GeometricSettings,
    rng: StdRng,
    report: GeometricReport,
    candidates: Vec<[f32; 3]>,
    regions: Vec<u32>,
    texture: Option<LbpSegmenter>,
}

impl GeometricSegmenter {
    /// A segmenter with `settings`.
    ///
    /// # Errors
    /// [`SegmentationError::Setting`] for invalid settings.
    pub fn new(settings: GeometricSettings) -> Result<Self, SegmentationError> {
        settings.validate()?;
        Ok(Self {
            rng: StdRng::seed_from_u64(settings.seed),
            texture: settings
                .texture_completion
                .map(LbpSegmenter::new)
                .transpose()?,
            settings,
            report: GeometricReport::default(),
            candidates: Vec::new(),
            regions: Vec::new(),
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &GeometricSettings {
        &self.settings
    }

    /// What the last frame's segmentation found.
    pub fn report(&self) -> GeometricReport {
        self.report
    }

    /// Fits the table plane to `points` (RANSAC on a random subset, refined by least squares
    /// on the inliers), its normal towards `camera`; `None` when no plane within the tilt
    /// limit holds at least 3 points.
    pub fn fit_table(&mut self, points: &[[f32; 3]], camera: Vector3<f64>) -> Option<Plane> {
        let s = self.settings;
        if points.len() < 3 {
            return None;
        }
        let sample: Vec<Vector3<f64>> = if points.len() <= s.ransac_sample {
            points.iter().map(to_vector).collect()
        } else {
            (0..s.ransac_sample)
                .map(|_| to_vector(&points[self.rng.random_range(0..points.len())]))
                .collect()
        };
        let up = s.up.map(|u| Vector3::from(u).normalize());
        let min_cos = s.max_tilt_deg.to_radians().cos();
        let mut best: Option<(usize, Plane)> = None;
        for _ in 0..s.ransac_iterations {
            let pick = |rng: &mut StdRng| sample[rng.random_range(0..sample.len())];
            let (a, b, c) = (
                pick(&mut self.rng),
                pick(&mut self.rng),
                pick(&mut self.rng),
            );
            let n = (b - a).cross(&(c - a));
            let norm = n.norm();
            if norm < 1e-9 {
                continue;
            }
            let n = n / norm;
            if up.is_some_and(|u| n.dot(&u).abs() < min_cos) {
                continue;
            }
            let plane = Plane {
                normal: n,
                offset: n.dot(&a),
            };
            let inliers = sample
                .iter()
                .filter(|p| plane.height(p).abs() <= s.plane_threshold)
                .count();
            if best.is_none_or(|(count, _)| inliers > count) {
                best = Some((inliers, plane));
            }
        }
        let (_, rough) = best?;
        let refined = refine_plane(points, &rough, s.plane_threshold).unwrap_or(rough);
        Some(if refined.height(&camera) < 0.0 {
            Plane {
                normal: -refined.normal,
                offset: -refined.offset,
            }
        } else {
            refined
        })
    }

    fn segment_cloud(
        &mut self,
        input: &SegmentationInput<'_>,
        cloud: &CloudInput<'_>,
    ) -> Result<LabelImage, SegmentationError> {
        // The texture segmentation needs only the image: it runs beside the 3D clustering.
        let mut texture = self.texture.take();
        let (texture_blobs, clusters) = rayon::join(
            || texture.as_mut().map(|t| t.segment(input)).transpose(),
            || self.paint_clusters(input, cloud),
        );
        self.texture = texture;
        if let Some(blobs) = texture_blobs? {
            self.report.texture_objects = add_unexplained(
                &mut self.regions,
                &blobs,
                clusters as u32 + 1,
                self.settings.completion_overlap,
            );
        }
        for r in &mut self.regions {
            if *r == NOT_OBJECT {
                *r = 0;
            }
        }
        self.settings
            .filter
            .apply(input.image.width(), input.image.height(), &self.regions)
    }

    /// Paints `self.regions` with the cloud's clusters (ids from 1), the table's pixels
    /// `NOT_OBJECT`; returns how many clusters there are.
    fn paint_clusters(&mut self, input: &SegmentationInput<'_>, cloud: &CloudInput<'_>) -> usize {
        let s = self.settings;
        let (width, height) = (input.image.width(), input.image.height());
        let rgb = input.image.data();
        let view = cloud.view;
        let camera = Vector3::from(view.translation);
        let max_range2 = s.max_range * s.max_range;
        self.candidates.clear();
        self.candidates
            .extend(cloud.points.iter().map(|p| [p.x, p.y, p.z]).filter(|p| {
                p.iter().all(|c| c.is_finite())
                    && (to_vector(p) - camera).norm_squared() <= max_range2
            }));
        let n_pixels = width as usize * height as usize;
        self.regions.clear();
        self.regions.resize(n_pixels, UNKNOWN);
        let candidates = std::mem::take(&mut self.candidates);
        let table = self.fit_table(&candidates, camera);
        self.report = GeometricReport {
            table,
            points: candidates.len(),
            ..GeometricReport::default()
        };
        // Points on the table mark their pixels as not-object; points above it are the
        // objects' candidates.
        let mut above: Vec<[f32; 3]> = Vec::new();
        for p in &candidates {
            let h = table.map_or(f64::INFINITY, |t| t.height(&to_vector(p)));
            if h.abs() < s.min_height || h < 0.0 || h > s.max_height {
                if let Some((u, v)) = view.pixel(*p) {
                    self.regions[v as usize * width as usize + u as usize] = NOT_OBJECT;
                }
                self.report.table_points += usize::from(h.abs() < s.min_height);
            } else {
                above.push(*p);
            }
        }
        self.candidates = candidates;
        let mut clusters = euclidean_clusters(&above, s.cluster_tolerance, s.min_cluster_points);
        if let Some(table) = table {
            merge_stacked(&mut clusters, &above, &table, s.footprint_cell);
        }
        self.report.clusters = clusters.len();
        for (k, cluster) in clusters.iter().enumerate() {
            for &i in cluster {
                if let Some((u, v)) = view.pixel(above[i]) {
                    self.regions[v as usize * width as usize + u as usize] = k as u32 + 1;
                }
            }
        }
        fill_holes(
            &mut self.regions,
            width as usize,
            height as usize,
            s.hole_border_share,
            s.max_hole_area,
        );
        snap_to_colour(
            &mut self.regions,
            width as usize,
            height as usize,
            rgb,
            clusters.len(),
            s.edge_band,
            s.grow_iterations,
        );
        merge_alike_neighbours(
            &mut self.regions,
            width as usize,
            height as usize,
            rgb,
            clusters.len(),
            s.merge_similarity,
        );
        clusters.len()
    }
}

impl Segmenter for GeometricSegmenter {
    fn segment(&mut self, input: &SegmentationInput<'_>) -> Result<LabelImage, SegmentationError> {
        let Some(cloud) = input.cloud else {
            return Err(SegmentationError::Input(
                "the geometric method needs the sfm cloud of the frame".into(),
            ));
        };
        let (w, h) = (input.image.width(), input.image.height());
        if !cloud.view.is_known() {
            return Err(SegmentationError::Input(
                "the cloud carries no camera view to project it into the image".into(),
            ));
        }
        if (cloud.view.width, cloud.view.height) != (w, h) {
            return Err(SegmentationError::Input(format!(
                "the cloud was seen by a {}x{} camera, the image is {w}x{h}",
                cloud.view.width, cloud.view.height
            )));
        }
        self.segment_cloud(input, &cloud)
    }
}

/// Adds each blob of `texture` whose pixels are at most `overlap` (a share) objects' already
/// to `regions` as a new object, numbered from `first_id`, on its pixels that are no
/// object's yet; returns how many were added.
fn add_unexplained(
    regions: &mut [u32],
    texture: &LabelImage,
    first_id: u32,
    overlap: f64,
) -> usize {
    let is_object = |r: u32| r != UNKNOWN && r != NOT_OBJECT;
    // Per texture id: its pixels, and those of them already an object's.
    let mut counts = [[0usize; 2]; 256];
    for (&t, &r) in texture.data().iter().zip(regions.iter()) {
        if t != 0 {
            counts[usize::from(t)][0] += 1;
            counts[usize::from(t)][1] += usize::from(is_object(r));
        }
    }
    let mut new_id = [0u32; 256];
    let mut next = first_id;
    for (id, [total, explained]) in counts.iter().enumerate() {
        if *total > 0 && (*explained as f64) <= overlap * *total as f64 {
            new_id[id] = next;
            next += 1;
        }
    }
    for (&t, r) in texture.data().iter().zip(regions.iter_mut()) {
        let id = new_id[usize::from(t)];
        if id != 0 && !is_object(*r) {
            *r = id;
        }
    }
    (next - first_id) as usize
}

fn to_vector(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

/// The least-squares plane of the points within `threshold` of `rough` (the normal of the
/// smallest eigenvalue of their covariance).
fn refine_plane(points: &[[f32; 3]], rough: &Plane, threshold: f64) -> Option<Plane> {
    let mut n = 0usize;
    let mut sum = Vector3::zeros();
    let mut outer = Matrix3::zeros();
    for p in points {
        let v = to_vector(p);
        if rough.height(&v).abs() <= threshold {
            n += 1;
            sum += v;
            outer += v * v.transpose();
        }
    }
    if n < 3 {
        return None;
    }
    let mean = sum / n as f64;
    let cov = outer / n as f64 - mean * mean.transpose();
    let eigen = SymmetricEigen::new(cov);
    let i = eigen.eigenvalues.imin();
    let mut normal: Vector3<f64> = eigen.eigenvectors.column(i).into_owned();
    if normal.dot(&rough.normal) < 0.0 {
        normal = -normal;
    }
    Some(Plane {
        normal,
        offset: normal.dot(&mean),
    })
}

/// Groups `points` into clusters whose members are linked by chains of points closer than
/// `tolerance` (breadth-first over a k-d tree's radius queries); clusters under `min_points`
/// are dropped. Each cluster lists indices into `points`, largest cluster first.
pub fn euclidean_clusters(
    points: &[[f32; 3]],
    tolerance: f64,
    min_points: usize,
) -> Vec<Vec<usize>> {
    if points.is_empty() {
        return Vec::new();
    }
    let Ok(tree) = ImmutableKdTree::<f32, 3>::new_from_slice(points) else {
        return Vec::new();
    };
    let r2 = (tolerance * tolerance) as f32;
    let mut visited = vec![false; points.len()];
    let mut clusters = Vec::new();
    let mut queue = VecDeque::new();
    for start in 0..points.len() {
        if visited[start] {
            continue;
        }
        visited[start] = true;
        queue.push_back(start);
        let mut members = Vec::new();
        while let Some(i) = queue.pop_front() {
            members.push(i);
            let near = tree
                .query(&points[i])
                .within::<SquaredEuclidean<f32>>(r2)
                .unsorted()
                .execute();
            for n in near {
                let j = n.item as usize;
                if !visited[j] {
                    visited[j] = true;
                    queue.push_back(j);
                }
            }
        }
        if members.len() >= min_points {
            clusters.push(members);
        }
    }
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    clusters
}

/// Merges each cluster whose footprint on the table (its points projected on the plane,
/// in cells of `cell`) lies at least half within the footprint of a larger cluster, grown by
/// one cell, into that cluster. `clusters` are largest first and stay so.
fn merge_stacked(clusters: &mut Vec<Vec<usize>>, points: &[[f32; 3]], table: &Plane, cell: f64) {
    if clusters.len() < 2 || cell.is_nan() || cell <= 0.0 {
        return;
    }
    // Two directions spanning the plane.
    let n = table.normal;
    let a = if n.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = n.cross(&a).normalize();
    let e2 = n.cross(&e1);
    let key = |i: usize| {
        let p = to_vector(&points[i]);
        (
            (p.dot(&e1) / cell).floor() as i64,
            (p.dot(&e2) / cell).floor() as i64,
        )
    };
    let footprints: Vec<std::collections::HashSet<(i64, i64)>> = clusters
        .iter()
        .map(|c| c.iter().map(|&i| key(i)).collect())
        .collect();
    let mut owner: Vec<usize> = (0..clusters.len()).collect();
    for small in (1..clusters.len()).rev() {
        let cells = &footprints[small];
        let holder = footprints[..small].iter().position(|big| {
            let inside = cells
                .iter()
                .filter(|&&(x, y)| {
                    (-1..=1).any(|dx| (-1..=1).any(|dy| big.contains(&(x + dx, y + dy))))
                })
                .count();
            2 * inside >= cells.len()
        });
        if let Some(big) = holder {
            owner[small] = big;
        }
    }
    for small in (1..clusters.len()).rev() {
        let mut target = owner[small];
        while owner[target] != target {
            target = owner[target];
        }
        if target != small {
            let moved = std::mem::take(&mut clusters[small]);
            clusters[target].extend(moved);
        }
    }
    clusters.retain(|c| !c.is_empty());
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
}

/// Fills each 4-connected component of unknown pixels that holds at most `max_area` pixels
/// and whose border is at least `share` one object with that object.
fn fill_holes(regions: &mut [u32], w: usize, h: usize, share: f64, max_area: usize) {
    let mut seen = vec![false; regions.len()];
    let mut component = Vec::new();
    let mut border: std::collections::HashMap<u32, usize> = Default::default();
    for start in 0..regions.len() {
        if seen[start] || regions[start] != UNKNOWN {
            continue;
        }
        component.clear();
        border.clear();
        let mut touches_edge = false;
        seen[start] = true;
        let mut stack = vec![start];
        while let Some(i) = stack.pop() {
            component.push(i);
            let (u, v) = (i % w, i / w);
            if u == 0 || v == 0 || u + 1 == w || v + 1 == h {
                touches_edge = true;
            }
            for j in neighbours4(i, w, h) {
                match regions[j] {
                    UNKNOWN if !seen[j] => {
                        seen[j] = true;
                        stack.push(j);
                    }
                    UNKNOWN => {}
                    label => *border.entry(label).or_default() += 1,
                }
            }
        }
        if touches_edge || component.len() > max_area {
            continue;
        }
        let total: usize = border.values().sum();
        let best = border
            .iter()
            .filter(|(l, _)| **l != NOT_OBJECT)
            .max_by_key(|(_, n)| **n);
        if let Some((&label, &n)) = best
            && total > 0
            && n as f64 >= share * total as f64
        {
            for &i in &component {
                regions[i] = label;
            }
        }
    }
}

/// How much more likely (natural log) under an object's colour model than under the
/// table's a table pixel must be to join the object.
const TABLE_MARGIN: f32 = 2.0;

/// Colour bins per channel of the colour models (8 x 8 x 8).
const BINS: usize = 8;

/// The colour bin of pixel `i`.
fn bin(rgb: &[u8], i: usize) -> usize {
    let q = |c: u8| usize::from(c) * BINS / 256;
    (q(rgb[3 * i]) * BINS + q(rgb[3 * i + 1])) * BINS + q(rgb[3 * i + 2])
}

/// Normalised colour histograms with a floor, as log probabilities.
fn log_model(counts: &[u32]) -> Vec<f32> {
    let total: u32 = counts.iter().sum();
    let floor = 0.5f32;
    let norm = total as f32 + floor * counts.len() as f32;
    counts
        .iter()
        .map(|&c| ((c as f32 + floor) / norm).ln())
        .collect()
}

/// Moves object boundaries to the colour edges, as a trimap refinement: each object's colour
/// model is learnt from its pixels more than `band` pixels inside its outline, the table's
/// from the table's pixels; pixels of the band that look more like the table go (stereo
/// puts a near object's depth on the background pixels beside it), then unknown pixels next
/// to an object that look more like it than like the table join it, `iterations` deep.
fn snap_to_colour(
    regions: &mut [u32],
    w: usize,
    h: usize,
    rgb: &[u8],
    objects: usize,
    band: u32,
    iterations: u32,
) {
    if objects == 0 {
        return;
    }
    let is_object = |r: u32| r != UNKNOWN && r != NOT_OBJECT && (r as usize) <= objects;
    // Distance (in 4-steps, up to band + 1) of each object pixel from its outline.
    let far = band + 1;
    let mut depth: Vec<u32> = (0..regions.len())
        .map(|i| {
            let r = regions[i];
            let edge =
                neighbours4(i, w, h).count() < 4 || neighbours4(i, w, h).any(|j| regions[j] != r);
            if !is_object(r) || edge { 0 } else { far }
        })
        .collect();
    for d in 1..=band {
        for i in 0..regions.len() {
            if depth[i] == far && neighbours4(i, w, h).any(|j| depth[j] == d - 1) {
                depth[i] = d;
            }
        }
    }
    let mut table = vec![0u32; BINS * BINS * BINS];
    let mut counts = vec![vec![0u32; BINS * BINS * BINS]; objects + 1];
    for (i, &r) in regions.iter().enumerate() {
        if r == NOT_OBJECT {
            table[bin(rgb, i)] += 1;
        } else if is_object(r) && depth[i] > band {
            counts[r as usize][bin(rgb, i)] += 1;
        }
    }
    let table = log_model(&table);
    let models: Vec<Vec<f32>> = counts.iter().map(|c| log_model(c)).collect();
    for (i, r) in regions.iter_mut().enumerate() {
        if is_object(*r) && depth[i] <= band {
            let b = bin(rgb, i);
            if table[b] > models[*r as usize][b] {
                *r = UNKNOWN;
            }
        }
    }
    let mut changes = Vec::new();
    for _ in 0..iterations {
        changes.clear();
        for (i, &r) in regions.iter().enumerate() {
            // Unmatched pixels join on a colour that is more the object's; table pixels (flat
            // parts of an object, under `min_height`) only on one much more the object's.
            let margin = match r {
                UNKNOWN => 0.0,
                NOT_OBJECT => TABLE_MARGIN,
                _ => continue,
            };
            let b = bin(rgb, i);
            let best = neighbours4(i, w, h)
                .map(|j| regions[j])
                .filter(|&l| is_object(l))
                .max_by(|&a, &c| models[a as usize][b].total_cmp(&models[c as usize][b]));
            if let Some(l) = best
                && models[l as usize][b] > table[b] + margin
            {
                changes.push((i, l));
            }
        }
        if changes.is_empty() {
            break;
        }
        for &(i, l) in &changes {
            regions[i] = l;
        }
    }
}

/// Merges object regions that share at least [`MIN_CONTACT`] pixel edges in the image and
/// whose coarse colour histograms (4 x 4 x 4 bins) have a Bhattacharyya coefficient of at
/// least `similarity`.
fn merge_alike_neighbours(
    regions: &mut [u32],
    w: usize,
    h: usize,
    rgb: &[u8],
    objects: usize,
    similarity: f64,
) {
    if objects < 2 || similarity > 1.0 {
        return;
    }
    let is_object = |r: u32| r != UNKNOWN && r != NOT_OBJECT && (r as usize) <= objects;
    let coarse = |i: usize| {
        let q = |c: u8| usize::from(c) / 64;
        (q(rgb[3 * i]) * 4 + q(rgb[3 * i + 1])) * 4 + q(rgb[3 * i + 2])
    };
    let mut hist = vec![[0f64; 64]; objects + 1];
    let mut contact: std::collections::HashMap<(u32, u32), usize> = Default::default();
    for i in 0..regions.len() {
        let r = regions[i];
        if !is_object(r) {
            continue;
        }
        hist[r as usize][coarse(i)] += 1.0;
        let (u, v) = (i % w, i / w);
        for j in [(u + 1 < w).then(|| i + 1), (v + 1 < h).then(|| i + w)]
            .into_iter()
            .flatten()
        {
            let q = regions[j];
            if is_object(q) && q != r {
                *contact.entry((r.min(q), r.max(q))).or_default() += 1;
            }
        }
    }
    for hs in &mut hist {
        let total: f64 = hs.iter().sum();
        if total > 0.0 {
            hs.iter_mut().for_each(|x| *x /= total);
        }
    }
    let mut parent: Vec<u32> = (0..=objects as u32).collect();
    fn root(parent: &mut [u32], mut x: u32) -> u32 {
        while parent[x as usize] != x {
            parent[x as usize] = parent[parent[x as usize] as usize];
            x = parent[x as usize];
        }
        x
    }
    let mut pairs: Vec<(&(u32, u32), &usize)> = contact.iter().collect();
    pairs.sort();
    for (&(a, b), &n) in pairs {
        if n < MIN_CONTACT {
            continue;
        }
        let bc: f64 = hist[a as usize]
            .iter()
            .zip(&hist[b as usize])
            .map(|(x, y)| (x * y).sqrt())
            .sum();
        if bc >= similarity {
            let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
            parent[ra.max(rb) as usize] = ra.min(rb);
        }
    }
    for r in regions.iter_mut() {
        if is_object(*r) {
            *r = root(&mut parent, *r);
        }
    }
}

/// Pixel edges two regions must share to be merged by colour.
const MIN_CONTACT: usize = 5;

/// The 4-neighbours of pixel `i` of a `w` x `h` image.
fn neighbours4(i: usize, w: usize, h: usize) -> impl Iterator<Item = usize> {
    let (u, v) = (i % w, i / w);
    [
        (u > 0).then(|| i - 1),
        (u + 1 < w).then(|| i + 1),
        (v > 0).then(|| i - w),
        (v + 1 < h).then(|| i + w),
    ]
    .into_iter()
    .flatten()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segmenter::RgbImage;
    use iolite_ports::{CameraView, PointXyzRgb};

    /// A camera 0.6 m above the origin looking straight down (camera x = root +y, camera y =
    /// root +x, z down), 320x240, f = 250.
    fn down_view() -> CameraView {
        CameraView {
            rotation: [0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0],
            translation: [0.0, 0.0, 0.6],
            fx: 250.0,
            fy: 250.0,
            cx: 160.0,
            cy: 120.0,
            width: 320,
            height: 240,
        }
    }

    /// The points seen through every pixel of `view` of a table at z = 0 with boxes standing
    /// on it (centre x, y, half size, height), with holes where `hole` says.
    fn scene(
        view: &CameraView,
        boxes: &[(f64, f64, f64, f64)],
        hole: impl Fn(u32, u32) -> bool,
    ) -> (Vec<PointXyzRgb>, Vec<u32>) {
        let mut points = Vec::new();
        let mut truth = vec![0u32; 320 * 240];
        for v in 0..240u32 {
            for u in 0..320u32 {
                // The ray through the pixel: camera (x, y, 1) = root (y, x, -1) direction.
                let dx = (f64::from(v) - view.cy) / view.fy;
                let dy = (f64::from(u) - view.cx) / view.fx;
                let mut hit = (dx * 0.6, dy * 0.6, 0.0, 0u32);
                for (k, &(bx, by, half, top)) in boxes.iter().enumerate() {
                    let t = 0.6 - top;
                    let (x, y) = (dx * t, dy * t);
                    if (x - bx).abs() <= half && (y - by).abs() <= half {
                        hit = (x, y, top, k as u32 + 1);
                    }
                }
                truth[(v * 320 + u) as usize] = hit.3;
                if !hole(u, v) {
                    points.push(PointXyzRgb {
                        x: hit.0 as f32,
                        y: hit.1 as f32,
                        z: hit.2 as f32,
                        r: if hit.3 > 0 { 200 } else { 90 },
                        g: 90,
                        b: 90,
                        pad: 0,
                    });
                }
            }
        }
        (points, truth)
    }

    fn rgb_of(truth: &[u32]) -> Vec<u8> {
        truth
            .iter()
            .flat_map(|&t| if t > 0 { [200, 90, 90] } else { [90, 90, 90] })
            .collect()
    }

    #[test]
    fn boxes_touching_in_the_image_but_apart_in_3d_are_two_blobs() {
        let view = down_view();
        // Two boxes 1 cm apart, the nearer (taller) one hiding the gap in the image.
        let boxes = [(0.0, -0.03, 0.02, 0.10), (0.0, 0.015, 0.02, 0.04)];
        let (points, truth) = scene(&view, &boxes, |_, _| false);
        let rgb = rgb_of(&truth);
        let image = RgbImage::new(320, 240, &rgb).unwrap();
        let mut seg = GeometricSegmenter::new(GeometricSettings::default()).unwrap();
        let labels = seg
            .segment(&SegmentationInput {
                image,
                cloud: Some(CloudInput {
                    points: &points,
                    view,
                }),
            })
            .unwrap();
        let table = seg.report().table.expect("a table");
        assert!(table.normal.z > 0.999 && table.offset.abs() < 1e-6);
        let blobs = labels.blobs();
        assert_eq!(blobs.len(), 2, "{blobs:?}");
        let truth8: Vec<u8> = truth.iter().map(|&t| t as u8).collect();
        let truth = LabelImage::from_raw(320, 240, truth8).unwrap();
        let score = crate::score_frame(&labels, &truth, 1).unwrap();
        assert_eq!((score.missed, score.merged), (0, 0));
        assert!(score.objects.iter().all(|o| o.iou > 0.97), "{score:?}");
    }

    #[test]
    fn texture_blobs_no_cluster_explains_become_objects() {
        // A 6x4 image: cluster 1 on the left columns, table on the right; texture blob 1 lies
        // on the cluster (explained), texture blob 2 on the table and unknown pixels.
        let (w, h) = (6usize, 4usize);
        let mut regions = vec![NOT_OBJECT; w * h];
        let mut texture = LabelImage::new(w as u32, h as u32);
        for v in 0..h {
            for u in 0..w {
                let i = v * w + u;
                if u < 2 {
                    regions[i] = 1;
                    texture.data_mut()[i] = 1;
                } else if u >= 4 {
                    texture.data_mut()[i] = 2;
                    if v < 2 {
                        regions[i] = UNKNOWN;
                    }
                }
            }
        }
        // Blob 2 overlaps the cluster on one pixel of its 9: within the allowed share.
        texture.data_mut()[1] = 2;
        let added = add_unexplained(&mut regions, &texture, 2, 0.3);
        assert_eq!(added, 1);
        for v in 0..h {
            for u in 0..w {
                let expected = match u {
                    0 | 1 => 1,
                    4 | 5 => 2,
                    _ => NOT_OBJECT,
                };
                assert_eq!(regions[v * w + u], expected, "pixel ({u}, {v})");
            }
        }
        // With no overlap allowed, blob 2 is explained enough to be left out.
        let mut regions2 = regions.clone();
        for r in &mut regions2 {
            if *r == 2 {
                *r = NOT_OBJECT;
            }
        }
        assert_eq!(add_unexplained(&mut regions2, &texture, 2, 0.0), 0);
    }

    #[test]
    fn holes_inside_an_untextured_object_are_filled() {
        let view = down_view();
        let boxes = [(0.0, 0.0, 0.04, 0.08)];
        // No stereo match inside the box top but along a 5-pixel rim.
        let (points, truth) = scene(&view, &boxes, |u, v| {
            (146..174).contains(&u) && (106..134).contains(&v)
        });
        let rgb = rgb_of(&truth);
        let mut seg = GeometricSegmenter::new(GeometricSettings::default()).unwrap();
        let labels = seg
            .segment(&SegmentationInput {
                image: RgbImage::new(320, 240, &rgb).unwrap(),
                cloud: Some(CloudInput {
                    points: &points,
                    view,
                }),
            })
            .unwrap();
        let truth8: Vec<u8> = truth.iter().map(|&t| t as u8).collect();
        let truth = LabelImage::from_raw(320, 240, truth8).unwrap();
        let score = crate::score_frame(&labels, &truth, 1).unwrap();
        assert!(score.objects[0].iou > 0.97, "{score:?}");
    }

    #[test]
    fn an_empty_table_gives_no_blob_and_bad_input_is_refused() {
        let view = down_view();
        let (points, truth) = scene(&view, &[], |_, _| false);
        let rgb = rgb_of(&truth);
        let image = RgbImage::new(320, 240, &rgb).unwrap();
        let mut seg = GeometricSegmenter::new(GeometricSettings::default()).unwrap();
        let cloud = Some(CloudInput {
            points: &points,
            view,
        });
        let labels = seg.segment(&SegmentationInput { image, cloud }).unwrap();
        assert!(labels.blobs().is_empty());
        // No points at all, NaN points: no blob, no panic.
        let nan = [PointXyzRgb {
            x: f32::NAN,
            ..PointXyzRgb::default()
        }];
        for pts in [&[][..], &nan[..]] {
            let cloud = Some(CloudInput { points: pts, view });
            let labels = seg.segment(&SegmentationInput { image, cloud }).unwrap();
            assert!(labels.blobs().is_empty());
        }
        assert!(
            seg.segment(&SegmentationInput { image, cloud: None })
                .is_err()
        );
        let other = CameraView { width: 640, ..view };
        let cloud = Some(CloudInput {
            points: &points,
            view: other,
        });
        assert!(seg.segment(&SegmentationInput { image, cloud }).is_err());
        let bad = GeometricSettings {
            cluster_tolerance: f64::NAN,
            ..GeometricSettings::default()
        };
        assert!(GeometricSegmenter::new(bad).is_err());
    }

    #[test]
    fn clusters_split_at_the_tolerance() {
        let line = |x0: f32, n: usize| (0..n).map(move |i| [x0 + i as f32 * 0.002, 0.0, 0.0]);
        let points: Vec<[f32; 3]> = line(0.0, 50).chain(line(0.2, 30)).collect();
        let c = euclidean_clusters(&points, 0.005, 10);
        assert_eq!(c.iter().map(Vec::len).collect::<Vec<_>>(), [50, 30]);
        assert_eq!(euclidean_clusters(&points, 0.005, 40).len(), 1);
        assert!(euclidean_clusters(&[], 0.005, 1).is_empty());
    }
}

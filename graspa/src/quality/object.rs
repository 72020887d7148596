//! The object side of the measure: the mesh (f64 for the wrenches, a parry3d `TriMesh` for the
//! geometric queries), its centre of mass, length scale and object wrench space.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use parry3d::math::Vec3 as GVec3;
use parry3d::shape::{TriMesh, TriMeshFlags};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::QualityError;
use super::wrench::{Contact, QualityOptions, ball_radius, contact_wrenches};
use iolite_robots::math::{Point3, Vector3};

/// How the object wrench space is sampled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OwsOptions {
    /// Surface points sampled (area-weighted) for the OWS. Default 64: with 8 cone edges, 512
    /// wrenches, whose hull takes a fraction of a second; the OWS radius is a normaliser that
    /// changes by a few per cent with more points.
    pub samples: usize,
    /// The friction cones at the sampled points (GraspStudio builds its OWS from the same
    /// cones as the GWS). Default: [`QualityOptions::default`].
    pub cones: QualityOptions,
    /// Seed of the surface sampling.
    pub seed: u64,
}

impl Default for OwsOptions {
    fn default() -> Self {
        Self {
            samples: 64,
            cones: QualityOptions::default(),
            seed: 0x0005_1A5D,
        }
    }
}

/// An object ready for grasp quality: mesh, centre of mass, length scale, OWS.
#[derive(Clone)]
pub struct ObjectModel {
    vertices: Vec<Point3>,
    triangles: Vec<[u32; 3]>,
    normals: Vec<Vector3>,
    centre: Point3,
    length: f64,
    ows_radius: f64,
    trimesh: TriMesh,
}

impl std::fmt::Debug for ObjectModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObjectModel")
            .field("triangles", &self.triangles.len())
            .field("centre", &self.centre)
            .field("length", &self.length)
            .field("ows_radius", &self.ows_radius)
            .finish()
    }
}

pub(crate) fn to_glam(p: &Point3) -> GVec3 {
    GVec3::new(p.x as f32, p.y as f32, p.z as f32)
}

pub(crate) fn vec_to_glam(v: &Vector3) -> GVec3 {
    GVec3::new(v.x as f32, v.y as f32, v.z as f32)
}

pub(crate) fn from_glam(v: GVec3) -> Vector3 {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

impl ObjectModel {
    /// An object from an STL file (binary or ASCII), vertices scaled by `scale` (m per file
    /// unit; GRASPA's YCB meshes are in metres, `scale = 1`).
    ///
    /// # Errors
    /// [`QualityError::Io`] when the file cannot be opened, [`QualityError::Mesh`] when it does
    /// not parse, else as [`ObjectModel::from_mesh`].
    pub fn from_stl(path: impl AsRef<Path>, scale: f64) -> Result<Self, QualityError> {
        let path = path.as_ref();
        let file = File::open(path).map_err(|source| QualityError::Io {
            path: path.to_owned(),
            source,
        })?;
        let mesh = iolite_sim::Mesh::from_stl(&mut BufReader::new(file), scale)
            .map_err(QualityError::Mesh)?;
        Self::from_mesh(mesh.vertices().to_vec(), mesh.triangles().to_vec())
    }

    /// An object from vertices (m, object frame) and triangles, with the default OWS.
    ///
    /// # Errors
    /// As [`ObjectModel::from_mesh_with`].
    pub fn from_mesh(
        vertices: Vec<Point3>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Self, QualityError> {
        Self::from_mesh_with(vertices, triangles, &OwsOptions::default())
    }

    /// An object from vertices and triangles, its OWS sampled as `ows` says.
    ///
    /// Triangles are re-wound outward when the mesh's signed volume is negative. The centre
    /// of mass is the volume-weighted centroid (area-weighted for an open mesh of no volume);
    /// the length scale is the largest distance of a vertex from it.
    ///
    /// # Errors
    /// [`QualityError::Object`] for no triangles, a bad index, a non-finite vertex, a mesh
    /// of no area or an OWS that does not enclose the origin; [`QualityError::Geometry`] when
    /// parry3d refuses the triangles.
    pub fn from_mesh_with(
        vertices: Vec<Point3>,
        mut triangles: Vec<[u32; 3]>,
        ows: &OwsOptions,
    ) -> Result<Self, QualityError> {
        if triangles.is_empty() {
            return Err(QualityError::Object("the mesh has no triangles"));
        }
        if !vertices.iter().all(|v| v.iter().all(|x| x.is_finite())) {
            return Err(QualityError::Object("a vertex is not finite"));
        }
        if triangles
            .iter()
            .flatten()
            .any(|&i| i as usize >= vertices.len())
        {
            return Err(QualityError::Object("a triangle index is out of range"));
        }
        let tri = |t: &[u32; 3]| t.map(|i| vertices[i as usize]);
        let signed_volume: f64 = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = tri(t);
                a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
            })
            .sum();
        if signed_volume < 0.0 {
            for t in &mut triangles {
                t.swap(1, 2);
            }
        }
        let mut area = 0.0;
        let mut area_centre = Vector3::zeros();
        let mut volume = 0.0;
        let mut volume_centre = Vector3::zeros();
        let mut normals = Vec::with_capacity(triangles.len());
        let mut areas = Vec::with_capacity(triangles.len());
        for t in &triangles {
            let [a, b, c] = tri(t);
            let cr = (b - a).cross(&(c - a));
            let ar = 0.5 * cr.norm();
            area += ar;
            areas.push(ar);
            area_centre += ar * (a.coords + b.coords + c.coords) / 3.0;
            normals.push(cr.try_normalize(0.0).unwrap_or_else(Vector3::zeros));
            let v = a.coords.dot(&b.coords.cross(&c.coords)) / 6.0;
            volume += v;
            volume_centre += v * (a.coords + b.coords + c.coords) / 4.0;
        }
        if area.is_nan() || area <= 0.0 {
            return Err(QualityError::Object("the mesh has no area"));
        }
        let scale = vertices
            .iter()
            .map(|v| v.coords.norm())
            .fold(0.0f64, f64::max);
        let centre = if volume.abs() > 1e-9 * scale.powi(3).max(1e-30) {
            Point3::from(volume_centre / volume)
        } else {
            Point3::from(area_centre / area)
        };
        let length = vertices
            .iter()
            .map(|v| (v - centre).norm())
            .fold(0.0f64, f64::max);
        if length.is_nan() || length <= 0.0 {
            return Err(QualityError::Object("the mesh is a single point"));
        }
        let flags = TriMeshFlags::ORIENTED;
        let glam_vertices: Vec<GVec3> = vertices.iter().map(to_glam).collect();
        let trimesh = TriMesh::with_flags(glam_vertices.clone(), triangles.clone(), flags)
            .or_else(|_| TriMesh::new(glam_vertices, triangles.clone()))
            .map_err(|e| QualityError::Geometry(e.to_string()))?;

        // The OWS: area-weighted surface samples, each with the friction cone of its face.
        let mut cumulative = Vec::with_capacity(areas.len());
        let mut acc = 0.0;
        for a in &areas {
            acc += a;
            cumulative.push(acc);
        }
        let mut rng = StdRng::seed_from_u64(ows.seed);
        let mut samples = Vec::with_capacity(ows.samples);
        for _ in 0..ows.samples.max(8) {
            let r: f64 = rng.random::<f64>() * acc;
            let i = cumulative
                .partition_point(|&c| c < r)
                .min(triangles.len() - 1);
            if normals[i] == Vector3::zeros() {
                continue;
            }
            let [a, b, c] = tri(&triangles[i]);
            let (mut u, mut v): (f64, f64) = (rng.random(), rng.random());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            let p = a + u * (b - a) + v * (c - a);
            samples.push(Contact::new(p, -normals[i]));
        }
        let wrenches = contact_wrenches(&samples, &centre, length, &ows.cones);
        let ows_radius = match ball_radius(&wrenches) {
            Ok(r) if r > 0.0 => r,
            _ => {
                return Err(QualityError::Object(
                    "the object wrench space does not enclose the origin",
                ));
            }
        };
        log::debug!(
            "object: {} triangles, centre {:?}, length {length:.4} m, OWS radius {ows_radius:.4} \
             from {} wrenches",
            triangles.len(),
            centre,
            wrenches.len()
        );
        Ok(Self {
            vertices,
            triangles,
            normals,
            centre,
            length,
            ows_radius,
            trimesh,
        })
    }

    /// An axis-aligned box centred at the origin (12 triangles), with the default OWS.
    ///
    /// # Errors
    /// As [`ObjectModel::from_mesh`] (e.g. for a zero or non-finite extent).
    pub fn cuboid(half_extents: [f64; 3]) -> Result<Self, QualityError> {
        let [x, y, z] = half_extents;
        let vertices = (0..8)
            .map(|i| {
                Point3::new(
                    if i & 1 == 1 { x } else { -x },
                    if i & 2 == 2 { y } else { -y },
                    if i & 4 == 4 { z } else { -z },
                )
            })
            .collect();
        let quads = [
            [0, 2, 6, 4],
            [1, 5, 7, 3],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 1, 3, 2],
            [4, 6, 7, 5],
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Self::from_mesh(vertices, triangles)
    }

    /// A UV sphere of `radius` centred at the origin, `stacks` x `slices` quads, with the
    /// default OWS.
    ///
    /// # Errors
    /// As [`ObjectModel::from_mesh`].
    pub fn uv_sphere(radius: f64, stacks: usize, slices: usize) -> Result<Self, QualityError> {
        let (stacks, slices) = (stacks.max(2), slices.max(3));
        let mut vertices = vec![Point3::new(0.0, 0.0, radius)];
        for i in 1..stacks {
            let th = std::f64::consts::PI * i as f64 / stacks as f64;
            for j in 0..slices {
                let ph = std::f64::consts::TAU * j as f64 / slices as f64;
                vertices.push(Point3::new(
                    radius * th.sin() * ph.cos(),
                    radius * th.sin() * ph.sin(),
                    radius * th.cos(),
                ));
            }
        }
        vertices.push(Point3::new(0.0, 0.0, -radius));
        let south = (vertices.len() - 1) as u32;
        let ring = |i: usize, j: usize| (1 + (i - 1) * slices + j % slices) as u32;
        let mut triangles = Vec::new();
        for j in 0..slices {
            triangles.push([0, ring(1, j), ring(1, j + 1)]);
            triangles.push([south, ring(stacks - 1, j + 1), ring(stacks - 1, j)]);
        }
        for i in 1..stacks - 1 {
            for j in 0..slices {
                let (a, b, c, d) = (
                    ring(i, j),
                    ring(i + 1, j),
                    ring(i + 1, j + 1),
                    ring(i, j + 1),
                );
                triangles.push([a, b, c]);
                triangles.push([a, c, d]);
            }
        }
        Self::from_mesh(vertices, triangles)
    }

    /// The centre of mass (volume-weighted centroid), object frame.
    pub fn centre(&self) -> Point3 {
        self.centre
    }

    /// The length scale torques are divided by: the largest distance of a vertex from
    /// [`ObjectModel::centre`] (m).
    pub fn length_scale(&self) -> f64 {
        self.length
    }

    /// The radius of the largest origin-centred ball in the object wrench space.
    pub fn ows_radius(&self) -> f64 {
        self.ows_radius
    }

    /// The vertices (m, object frame).
    pub fn vertices(&self) -> &[Point3] {
        &self.vertices
    }

    /// The triangles, wound outward.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The outward unit normal of triangle `i` (zero for a degenerate triangle).
    pub(crate) fn face_normal(&self, i: usize) -> Vector3 {
        self.normals.get(i).copied().unwrap_or_else(Vector3::zeros)
    }

    pub(crate) fn trimesh(&self) -> &TriMesh {
        &self.trimesh
    }

    /// The axis-aligned bounds of the vertices.
    pub fn bounds(&self) -> (Point3, Point3) {
        let mut lo = Point3::from([f64::INFINITY; 3]);
        let mut hi = Point3::from([f64::NEG_INFINITY; 3]);
        for v in &self.vertices {
            for i in 0..3 {
                lo[i] = lo[i].min(v[i]);
                hi[i] = hi[i].max(v[i]);
            }
        }
        (lo, hi)
    }

    /// The narrowest horizontal width (m) of the object, z up: the smallest extent of its
    /// vertices over horizontal directions, one each degree, and that direction (a unit
    /// vector in the object's x-y plane). The object fits a hand across it when the width is
    /// at most the hand's opening.
    pub fn narrowest_width(&self) -> (f64, Vector3) {
        (0..180)
            .map(|deg| {
                let (s, c) = f64::from(deg).to_radians().sin_cos();
                let (lo, hi) =
                    self.vertices
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                            let d = c * v.x + s * v.y;
                            (lo.min(d), hi.max(d))
                        });
                (hi - lo, Vector3::new(c, s, 0.0))
            })
            .fold((f64::INFINITY, Vector3::x()), |best, w| {
                if w.0 < best.0 { w } else { best }
            })
    }
}

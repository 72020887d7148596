//! Ray–mesh intersection through parry3d's BVH. This is the one file that speaks parry's
//! types (glam `Vec3`, f32): the BVH finds the triangle, then the hit is recomputed in f64 on
//! that triangle (Möller–Trumbore), so hit points are as exact as for the other shapes.

use std::io::{Read, Seek};

use parry3d::math::Vec3 as GVec3;
use parry3d::query::{Ray as GRay, RayCast};
use parry3d::shape::TriMesh;
use thiserror::Error;

use super::{Hit, Ray};
use iolite_robots::math::{Point3, Vector3};

/// Why a mesh could not be built.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum MeshError {
    /// The STL data does not parse.
    #[error("not a readable STL file: {0}")]
    Stl(std::io::Error),
    /// The OBJ text is malformed.
    #[error("line {line} of the OBJ file: {reason}")]
    Obj {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// The mesh has no triangles or a non-finite vertex.
    #[error("{0}")]
    Degenerate(&'static str),
    /// parry3d refused the triangles.
    #[error("bad triangles: {0}")]
    Build(String),
}

/// A triangle mesh in its object frame, with a BVH.
#[derive(Clone)]
pub struct Mesh {
    vertices: Vec<Point3>,
    triangles: Vec<[u32; 3]>,
    bvh: TriMesh,
}

impl std::fmt::Debug for Mesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mesh")
            .field("vertices", &self.vertices.len())
            .field("triangles", &self.triangles.len())
            .finish()
    }
}

fn to_glam(p: &Point3) -> GVec3 {
    GVec3::new(p.x as f32, p.y as f32, p.z as f32)
}

impl Mesh {
    /// A mesh from vertices (m, object frame) and triangles (vertex indices).
    ///
    /// # Errors
    /// [`MeshError::Degenerate`] for no triangles, a bad index or a non-finite vertex;
    /// [`MeshError::Build`] when parry3d refuses the triangles.
    pub fn new(vertices: Vec<Point3>, triangles: Vec<[u32; 3]>) -> Result<Self, MeshError> {
        if triangles.is_empty() {
            return Err(MeshError::Degenerate("the mesh has no triangles"));
        }
        if !vertices.iter().all(|v| v.iter().all(|x| x.is_finite())) {
            return Err(MeshError::Degenerate("a vertex is not finite"));
        }
        if triangles
            .iter()
            .flatten()
            .any(|&i| i as usize >= vertices.len())
        {
            return Err(MeshError::Degenerate("a triangle index is out of range"));
        }
        let bvh = TriMesh::new(vertices.iter().map(to_glam).collect(), triangles.clone())
            .map_err(|e| MeshError::Build(e.to_string()))?;
        Ok(Self {
            vertices,
            triangles,
            bvh,
        })
    }

    /// A mesh from STL data (binary or ASCII), vertices scaled by `scale` (m per file unit).
    ///
    /// # Errors
    /// [`MeshError::Stl`] when the data does not parse, else as [`Mesh::new`].
    pub fn from_stl<R: Read + Seek>(reader: &mut R, scale: f64) -> Result<Self, MeshError> {
        let stl = stl_io::read_stl(reader).map_err(MeshError::Stl)?;
        let vertices = stl
            .vertices
            .iter()
            .map(|v| Point3::new(v[0] as f64, v[1] as f64, v[2] as f64) * scale)
            .collect();
        let mut triangles = Vec::with_capacity(stl.faces.len());
        for f in &stl.faces {
            let [a, b, c] = f.vertices;
            if a == b || b == c || a == c {
                continue; // a degenerate facet
            }
            triangles.push([a as u32, b as u32, c as u32]);
        }
        Self::new(vertices, triangles)
    }

    /// A mesh from Wavefront OBJ text (`v x y z` vertices and `f` faces, polygons split into
    /// triangle fans, `i/j/k` and negative indices accepted; other records ignored),
    /// vertices scaled by `scale`.
    ///
    /// # Errors
    /// [`MeshError::Obj`] naming the line of a malformed record, else as [`Mesh::new`].
    pub fn from_obj(text: &str, scale: f64) -> Result<Self, MeshError> {
        let mut vertices: Vec<Point3> = Vec::new();
        let mut triangles = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            let bad = |reason: &str| MeshError::Obj {
                line: i + 1,
                reason: reason.to_owned(),
            };
            let mut words = raw.split_whitespace();
            match words.next() {
                Some("v") => {
                    let c: Vec<f64> = words
                        .take(3)
                        .map(str::parse)
                        .collect::<Result<_, _>>()
                        .map_err(|_| bad("a vertex needs 3 numbers"))?;
                    let [x, y, z] = c[..] else {
                        return Err(bad("a vertex needs 3 numbers"));
                    };
                    vertices.push(Point3::new(x, y, z) * scale);
                }
                Some("f") => {
                    let n = vertices.len() as i64;
                    let idx: Vec<u32> = words
                        .map(|w| {
                            let k: i64 = w
                                .split('/')
                                .next()
                                .unwrap_or("")
                                .parse()
                                .map_err(|_| bad("bad face index"))?;
                            let k = if k < 0 { n + k } else { k - 1 };
                            u32::try_from(k)
                                .ok()
                                .filter(|k| i64::from(*k) < n)
                                .ok_or_else(|| bad("face index out of range"))
                        })
                        .collect::<Result<_, _>>()?;
                    if idx.len() < 3 {
                        return Err(bad("a face needs 3 vertices"));
                    }
                    for k in 1..idx.len() - 1 {
                        let t = [idx[0], idx[k], idx[k + 1]];
                        if t[0] != t[1] && t[1] != t[2] && t[0] != t[2] {
                            triangles.push(t);
                        }
                    }
                }
                _ => {}
            }
        }
        Self::new(vertices, triangles)
    }

    /// The vertices, object frame, m.
    pub fn vertices(&self) -> &[Point3] {
        &self.vertices
    }

    /// The triangles (indices into [`Mesh::vertices`]).
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The same mesh with every vertex moved by `offset`.
    ///
    /// # Errors
    /// As [`Mesh::new`].
    pub fn translated(&self, offset: &Vector3) -> Result<Self, MeshError> {
        Self::new(
            self.vertices.iter().map(|v| v + offset).collect(),
            self.triangles.clone(),
        )
    }

    /// The axis-aligned bounding box (min, max) of the vertices.
    pub fn bounds(&self) -> (Point3, Point3) {
        let mut lo = Point3::from([f64::INFINITY; 3]);
        let mut hi = Point3::from([f64::NEG_INFINITY; 3]);
        for v in &self.vertices {
            lo = lo.inf(v);
            hi = hi.sup(v);
        }
        (lo, hi)
    }

    /// The first hit of `ray` (in the mesh frame), from either side of the triangles.
    pub fn intersect(&self, ray: &Ray) -> Option<Hit> {
        let gray = GRay::new(to_glam(&ray.origin), to_glam(&Point3::from(ray.dir)));
        let hit = self
            .bvh
            .cast_local_ray_and_get_normal(&gray, f32::MAX, false)?;
        let tri = self.triangles.get(hit.subshape as usize)?;
        let [a, b, c] = tri.map(|i| self.vertices[i as usize]);
        // Möller–Trumbore in f64 on the triangle the BVH found.
        let (e1, e2) = (b - a, c - a);
        let p = ray.dir.cross(&e2);
        let det = e1.dot(&p);
        let t = if det.abs() > 1e-18 {
            let s: Vector3 = ray.origin - a;
            let q = s.cross(&e1);
            e2.dot(&q) / det
        } else {
            hit.time_of_impact as f64
        };
        let mut normal = e1.cross(&e2).try_normalize(1e-300).unwrap_or(-ray.dir);
        if normal.dot(&ray.dir) > 0.0 {
            normal = -normal;
        }
        Some(Hit {
            t,
            point: ray.at(t),
            normal,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_faces_become_triangles_like_the_same_cube() {
        let mut text = String::from("# a cube of side 2\no cube\n");
        for i in 0..8 {
            let s = |b: usize| if i & b != 0 { 1.0 } else { -1.0 };
            text.push_str(&format!("v {} {} {}\n", s(1), s(2), s(4)));
        }
        for q in [
            [0, 1, 3, 2],
            [4, 6, 7, 5],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 2, 6, 4],
        ] {
            text.push_str(&format!(
                "f {}/1 {}/1 {}/1 {}/1\n",
                q[0] + 1,
                q[1] + 1,
                q[2] + 1,
                q[3] + 1
            ));
        }
        text.push_str("f -7 -3 -1 -5\n"); // the last face with negative indices: 1 5 7 3 (0-based)
        let m = Mesh::from_obj(&text, 0.5).unwrap();
        assert_eq!(m.triangles().len(), 12);
        let (lo, hi) = m.bounds();
        assert!((hi.x - 0.5).abs() < 1e-12 && (lo.z + 0.5).abs() < 1e-12);
        assert!(matches!(
            Mesh::from_obj("v 1 2\n", 1.0),
            Err(MeshError::Obj { line: 1, .. })
        ));
        assert!(matches!(
            Mesh::from_obj("v 0 0 0\nf 1 2 3\n", 1.0),
            Err(MeshError::Obj { line: 2, .. })
        ));
    }

    /// A cube of side 2 centred at the origin.
    pub(crate) fn cube() -> Mesh {
        let v: Vec<Point3> = (0..8)
            .map(|i| {
                let s = |b: usize| if i & b != 0 { 1.0 } else { -1.0 };
                Point3::new(s(1), s(2), s(4))
            })
            .collect();
        let quads = [
            [0, 1, 3, 2],
            [4, 6, 7, 5],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 2, 6, 4],
            [1, 5, 7, 3],
        ];
        let tris = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Mesh::new(v, tris).unwrap()
    }

    #[test]
    fn cube_hits() {
        let m = cube();
        let ray = Ray::new(Point3::new(0.3, -0.2, 5.0), -Vector3::z());
        let hit = m.intersect(&ray).unwrap();
        assert!((hit.t - 4.0).abs() < 1e-12, "{}", hit.t);
        assert!((hit.normal - Vector3::z()).norm() < 1e-12);
        assert!(
            m.intersect(&Ray::new(Point3::new(1.5, 0.0, 5.0), -Vector3::z()))
                .is_none()
        );
        let (lo, hi) = m.bounds();
        assert_eq!((lo.x, hi.z), (-1.0, 1.0));
    }

    #[test]
    fn bad_meshes_are_errors() {
        assert!(Mesh::new(vec![], vec![]).is_err());
        assert!(Mesh::new(vec![Point3::origin(); 3], vec![[0, 1, 5]]).is_err());
        let mut bad = std::io::Cursor::new(b"nonsense".to_vec());
        assert!(Mesh::from_stl(&mut bad, 1.0).is_err());
    }
}

//! A scene made ready to render: meshes loaded, objects placed on the table, the head
//! encoders solved, the cameras set up.

use std::path::Path;
use std::sync::Arc;

use iolite_calib::{Intrinsics, Resolution, StereoCalibration};
use iolite_robots::Head;
use iolite_robots::math::{Point3, Pose, Rotation, Vector3};

use crate::scene::{Scene, SceneError, Shape, Texture};
use crate::shapes::{Hit, Mesh, Ray, Superquadric, TableTop, ray_box};

/// One camera: intrinsics and the pose of the camera frame in the root frame (z forward
/// along the optical axis, x right, y down in the image).
///
/// Pixel convention (OpenCV's, and iKinGazeCtrl's `get3DPoint`): integer coordinates are
/// pixel centres, so pixel `(i, j)` is the ray through `(u, v) = (i, j)` and a point that
/// [`Intrinsics::project`] puts at `(u, v)` falls in pixel `(u.round(), v.round())`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// Intrinsics, lens distortion included (the raw image a camera gives).
    pub intrinsics: Intrinsics,
    /// Camera frame to root frame.
    pub pose: Pose,
}

impl View {
    /// The ray (root frame) through the pixel coordinates `(u, v)` of the raw image (through
    /// the lens distortion, when the intrinsics have any).
    pub fn ray(&self, u: f64, v: f64) -> Ray {
        let k = &self.intrinsics;
        // Where the distortion model cannot be inverted (far outside the image) the pinhole
        // ray stands in.
        let (u, v) = if self.distorted() {
            k.undistort_pixel(u, v).unwrap_or((u, v))
        } else {
            (u, v)
        };
        let d = Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0);
        Ray::new(
            Point3::from(self.pose.translation.vector),
            self.pose.rotation * d,
        )
    }

    /// The raw-image pixel coordinates of a root-frame point, if it is in front of the camera.
    pub fn project(&self, p: &Point3) -> Option<(f64, f64)> {
        let local = self.pose.inverse_transform_point(p);
        if self.distorted() {
            self.intrinsics.project_distorted(&local)
        } else {
            self.intrinsics.project(&local)
        }
    }

    /// Whether the intrinsics have lens distortion.
    fn distorted(&self) -> bool {
        let k = &self.intrinsics;
        [k.k1, k.k2, k.p1, k.p2].iter().any(|c| *c != 0.0)
    }
}

/// What a ray met in the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneHit {
    /// Distance, point and normal in the root frame.
    pub hit: Hit,
    /// 0 for the table, `i + 1` for object `i` (the label image's convention).
    pub label: u16,
    /// The hit point in the frame of what was hit (the texture coordinates).
    pub local: Point3,
}

/// The geometry of a placed object, in its frame.
#[derive(Debug, Clone)]
pub enum Geometry {
    /// A superquadric centred at the frame origin.
    Superquadric(Superquadric),
    /// A triangle mesh; the frame origin is the centre of the bottom of its bounding box.
    Mesh(Arc<Mesh>),
}

/// An object placed in the root frame.
#[derive(Debug, Clone)]
pub struct Placed {
    /// Its name.
    pub name: String,
    /// Its geometry in the object frame.
    pub geometry: Geometry,
    /// Object frame to root frame.
    pub pose: Pose,
    /// Its texture.
    pub texture: Texture,
    lo: Point3,
    hi: Point3,
}

impl Placed {
    /// The axis-aligned bounding box (min, max) in the root frame.
    pub fn bounds(&self) -> (Point3, Point3) {
        (self.lo, self.hi)
    }

    fn intersect(&self, ray: &Ray) -> Option<(Hit, Point3)> {
        ray_box(ray, &self.lo, &self.hi)?;
        let local = Ray {
            origin: self.pose.inverse_transform_point(&ray.origin),
            dir: self.pose.inverse_transform_vector(&ray.dir),
        };
        let h = match &self.geometry {
            Geometry::Superquadric(s) => s.intersect(&local),
            Geometry::Mesh(m) => m.intersect(&local),
        }?;
        Some((
            Hit {
                t: h.t,
                point: ray.at(h.t),
                normal: self.pose.transform_vector(&h.normal),
            },
            h.point,
        ))
    }
}

/// A scene ready to render.
#[derive(Debug, Clone)]
pub struct World {
    scene: Scene,
    head: Head,
    calibration: StereoCalibration,
    head_deg: [f64; 6],
    table: TableTop,
    table_origin: Point3,
    objects: Vec<Placed>,
    light: Vector3,
}

impl World {
    /// Builds the world of a validated scene: mesh files are read relative to `base_dir`
    /// (the scene file's folder), and the gaze solver fixates `robot.fixate` if given.
    ///
    /// # Errors
    /// [`SceneError::Invalid`] for a bad value, [`SceneError::Mesh`] naming a mesh file that
    /// is missing or broken, [`SceneError::Version`] or [`SceneError::Gaze`].
    pub fn new(scene: Scene, base_dir: &Path) -> Result<Self, SceneError> {
        scene.validate()?;
        let version = scene.robot.version.parse()?;
        let head = Head::icub(version)?;
        let head_deg = match scene.robot.fixate {
            Some(p) => {
                head.look_at(&scene.robot.torso_deg, &Point3::from(p))?
                    .head_deg
            }
            None => scene.robot.head_deg,
        };
        let mut calibration = match &scene.cameras {
            Some(file) => {
                let path = base_dir.join(file);
                StereoCalibration::from_file(&path).map_err(|e| SceneError::Cameras {
                    path: path.clone(),
                    reason: e.to_string(),
                })?
            }
            None if scene.image.width == 640 => StereoCalibration::icub(Resolution::Vga),
            None => StereoCalibration::icub(Resolution::Qvga),
        };
        if !scene.distorted {
            // camCalib's output: the same cameras with the distortion taken out.
            for k in [&mut calibration.left, &mut calibration.right] {
                (k.k1, k.k2, k.p1, k.p2) = (0.0, 0.0, 0.0, 0.0);
            }
        }
        let t = &scene.table;
        let table_z = t.z;
        let mut objects = Vec::with_capacity(scene.objects.len());
        for o in &scene.objects {
            let rotation = Rotation::from_axis_angle(&Vector3::z_axis(), o.yaw_deg.to_radians());
            let (geometry, local_lo, local_hi, z) = match &o.shape {
                Shape::Superquadric { size, exponents } => {
                    let s = Superquadric {
                        size: *size,
                        exponents: *exponents,
                    };
                    let hi = Point3::from(*size);
                    (Geometry::Superquadric(s), -hi, hi, table_z + size[2])
                }
                Shape::Mesh { file, scale } => {
                    let path = base_dir.join(file);
                    let bad = |reason: String| SceneError::Mesh {
                        object: o.name.clone(),
                        path: path.clone(),
                        reason,
                    };
                    let is_obj = path
                        .extension()
                        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
                    let raw = if is_obj {
                        let text =
                            std::fs::read_to_string(&path).map_err(|e| bad(e.to_string()))?;
                        Mesh::from_obj(&text, *scale)
                    } else {
                        let f = std::fs::File::open(&path).map_err(|e| bad(e.to_string()))?;
                        Mesh::from_stl(&mut std::io::BufReader::new(f), *scale)
                    }
                    .map_err(|e| bad(e.to_string()))?;
                    let (lo, hi) = raw.bounds();
                    let offset = Vector3::new(-(lo.x + hi.x) / 2.0, -(lo.y + hi.y) / 2.0, -lo.z);
                    let mesh = raw.translated(&offset).map_err(|e| bad(e.to_string()))?;
                    let (lo, hi) = mesh.bounds();
                    let extent = (hi - lo).max();
                    if !(0.005..=2.0).contains(&extent) {
                        log::warn!(
                            "object {}: mesh {} is {extent} m across: is scale {scale} right?",
                            o.name,
                            path.display()
                        );
                    }
                    (Geometry::Mesh(Arc::new(mesh)), lo, hi, table_z)
                }
            };
            let pose = Pose::from_parts(
                nalgebra::Translation3::new(o.position[0], o.position[1], z),
                rotation,
            );
            let (lo, hi) = world_box(&pose, &local_lo, &local_hi);
            objects.push(Placed {
                name: o.name.clone(),
                geometry,
                pose,
                texture: o.texture.clone(),
                lo,
                hi,
            });
        }
        let light = Vector3::from(scene.light.direction).normalize();
        Ok(Self {
            head,
            calibration,
            head_deg,
            table: TableTop {
                half: [t.size[0] / 2.0, t.size[1] / 2.0],
            },
            table_origin: Point3::new(t.center[0], t.center[1], t.z),
            objects,
            light,
            scene,
        })
    }

    /// The scene it was built from.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The placed objects; object `i` has label `i + 1`.
    pub fn objects(&self) -> &[Placed] {
        &self.objects
    }

    /// The robot's head model.
    pub fn head(&self) -> &Head {
        &self.head
    }

    /// Unit direction towards the light, root frame.
    pub fn light(&self) -> Vector3 {
        self.light
    }

    /// Torso and head encoders (degrees) of frame `frame`: the scene's (or the fixating)
    /// head angles plus the small sinusoidal head motion, if any (vergence never moves).
    pub fn encoders(&self, frame: u32) -> ([f64; 3], [f64; 6]) {
        let m = &self.scene.head_motion;
        let mut head = self.head_deg;
        if m.amplitude_deg > 0.0 {
            let phase = std::f64::consts::TAU * frame as f64 / m.period_frames;
            for (j, h) in head.iter_mut().take(5).enumerate() {
                *h += m.amplitude_deg * (phase + 1.3 * j as f64).sin();
            }
        }
        (self.scene.robot.torso_deg, head)
    }

    /// The left and right views for the given encoders.
    ///
    /// # Errors
    /// [`SceneError::Gaze`] for non-finite encoders.
    pub fn views(
        &self,
        torso_deg: &[f64; 3],
        head_deg: &[f64; 6],
    ) -> Result<(View, View), SceneError> {
        let (l, r) = self.head.eye_poses(torso_deg, head_deg)?;
        // A calibrated pair puts the right eye where the calibration says, relative to the
        // left one at these eye angles (as sfm reads it back).
        let r = match &self.calibration.extrinsics {
            Some(x) => x
                .right_pose(&l, [head_deg[3], head_deg[4], head_deg[5]])
                .map_err(|e| SceneError::Cameras {
                    path: self.scene.cameras.clone().unwrap_or_default(),
                    reason: e.to_string(),
                })?,
            None => r,
        };
        Ok((
            View {
                intrinsics: self.calibration.left,
                pose: l,
            },
            View {
                intrinsics: self.calibration.right,
                pose: r,
            },
        ))
    }

    /// The views of frame `frame` (encoders from [`World::encoders`]).
    ///
    /// # Errors
    /// As [`World::views`].
    pub fn frame_views(&self, frame: u32) -> Result<(View, View), SceneError> {
        let (t, h) = self.encoders(frame);
        self.views(&t, &h)
    }

    /// The nearest table or object hit of a root-frame ray.
    pub fn cast(&self, ray: &Ray) -> Option<SceneHit> {
        let mut best: Option<SceneHit> = None;
        let local = Ray {
            origin: ray.origin - self.table_origin.coords,
            dir: ray.dir,
        };
        if let Some(h) = self.table.intersect(&local) {
            best = Some(SceneHit {
                hit: Hit {
                    t: h.t,
                    point: ray.at(h.t),
                    normal: h.normal,
                },
                label: 0,
                local: h.point,
            });
        }
        for (i, o) in self.objects.iter().enumerate() {
            if let Some((hit, local)) = o.intersect(ray)
                && best.is_none_or(|b| hit.t < b.hit.t)
            {
                best = Some(SceneHit {
                    hit,
                    label: i as u16 + 1,
                    local,
                });
            }
        }
        best
    }

    /// Whether a root-frame ray meets any object (shadow rays).
    pub fn occluded(&self, ray: &Ray) -> bool {
        self.objects.iter().any(|o| o.intersect(ray).is_some())
    }
}

/// The root-frame bounding box of a local box moved by `pose`.
fn world_box(pose: &Pose, lo: &Point3, hi: &Point3) -> (Point3, Point3) {
    let mut wlo = Point3::from([f64::INFINITY; 3]);
    let mut whi = Point3::from([f64::NEG_INFINITY; 3]);
    for i in 0..8 {
        let c = Point3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        );
        let w = pose.transform_point(&c);
        wlo = wlo.inf(&w);
        whi = whi.sup(&w);
    }
    let pad = Vector3::repeat(1e-6);
    (wlo - pad, whi + pad)
}

//! Scene files: what is on the table, how the robot looks at it, and how the cameras see it.
//!
//! A scene is RON (see the crate doc for an example). Every struct takes
//! `#[serde(default, deny_unknown_fields)]`: a partial file is valid, a misspelt key is an
//! error reported as `path:line:col`. Units are SI (metres) in the iCub root frame (x backward,
//! y right, z up), except the encoders and the yaw, in degrees as on the wire.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

use iolite_robots::{GazeError, ModelError};

/// The default height of the table top in the root frame, m: 0.15 m below the root
/// (the waist), as in the IOL setups of iCub Genova.
pub const DEFAULT_TABLE_Z: f64 = -0.15;

/// A whole scene: the table, the objects, the robot and the cameras.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scene {
    /// The table.
    pub table: Table,
    /// The objects on the table; object `i` has label `i + 1` in the label images.
    pub objects: Vec<Object>,
    /// The robot version and where it looks.
    pub robot: Robot,
    /// Image size: 320x240 (default) or 640x480. Ignored when `cameras` is given.
    pub image: ImageSize,
    /// A robot's camera calibration to render with (an `icubEyes.ini`, or iolite's
    /// calibration RON; relative to the scene file): each camera's intrinsics and lens
    /// distortion, the image size, and the `[STEREO_DISPARITY]` extrinsics when it has them.
    /// Default: icub-main's intrinsics at `image`'s size, no distortion, the eyes where the
    /// kinematics put them.
    pub cameras: Option<PathBuf>,
    /// Render the raw cameras' images, through the lens distortion of `cameras`, as
    /// `/icub/cam/left` and `/icub/cam/right` give them. Default (false): camCalib's
    /// undistorted images, as `/icub/camcalib/*/out` give them.
    pub distorted: bool,
    /// The light.
    pub light: Light,
    /// Number of stereo frames to render (at least 1).
    pub frames: u32,
    /// Seed of the sensor noise.
    pub seed: u64,
    /// Standard deviation of the gaussian sensor noise, grey levels (0-255).
    pub noise_sigma: f64,
    /// Exposure gain of the left and right eye (1.0: none).
    pub exposure: [f64; 2],
    /// Whether objects cast hard shadows.
    pub shadows: bool,
    /// Small head motion over the frames.
    pub head_motion: HeadMotion,
}

impl Default for Scene {
    fn default() -> Self {
        Self {
            table: Table::default(),
            objects: Vec::new(),
            robot: Robot::default(),
            image: ImageSize::default(),
            cameras: None,
            distorted: false,
            light: Light::default(),
            frames: 1,
            seed: 0,
            noise_sigma: 2.0,
            exposure: [1.0, 0.97],
            shadows: true,
            head_motion: HeadMotion::default(),
        }
    }
}

/// The table: a horizontal rectangle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Table {
    /// Height of the top in the root frame, m (default [`DEFAULT_TABLE_Z`]).
    pub z: f64,
    /// Centre of the top (x, y) in the root frame, m.
    pub center: [f64; 2],
    /// Extent along x and y, m.
    pub size: [f64; 2],
    /// Texture of the top, evaluated in the table frame (origin at the centre of the top).
    pub texture: Texture,
}

impl Default for Table {
    fn default() -> Self {
        Self {
            z: DEFAULT_TABLE_Z,
            center: [-0.45, 0.0],
            size: [0.6, 1.2],
            texture: Texture::Wood {
                color: [0.62, 0.42, 0.24],
                ring: 0.012,
            },
        }
    }
}

/// One object resting on the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Object {
    /// Name (as the memory module would know it).
    pub name: String,
    /// Geometry.
    pub shape: Shape,
    /// Position on the table in the root frame (x, y), m: the superquadric centre, or the
    /// centre of the mesh's bounding box.
    pub position: [f64; 2],
    /// Rotation about the vertical axis, degrees.
    pub yaw_deg: f64,
    /// Surface texture, evaluated in the object frame so that it sticks to the object.
    pub texture: Texture,
}

impl Default for Object {
    fn default() -> Self {
        Self {
            name: "object".into(),
            shape: Shape::default(),
            position: [-0.35, 0.0],
            yaw_deg: 0.0,
            texture: Texture::default(),
        }
    }
}

/// The geometry of an object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Shape {
    /// A superquadric `(|x/a1|^(2/e2) + |y/a2|^(2/e2))^(e2/e1) + |z/a3|^(2/e1) = 1`; its
    /// bottom (`z = -a3` in the object frame) rests on the table.
    Superquadric {
        /// Semi-axes a1 a2 a3, m.
        size: [f64; 3],
        /// Exponents e1 (vertical) and e2 (horizontal), each in (0.1, 2].
        exponents: [f64; 2],
    },
    /// A triangle mesh from an STL file (binary or ASCII) or a Wavefront OBJ file (by its
    /// `.obj` extension); its lowest vertex rests on the table. A mesh whose
    /// scaled extent is under 5 mm or over 2 m is accepted with a warning in the log (a
    /// wrong `scale`, most likely).
    Mesh {
        /// The STL file (binary or ASCII), relative to the scene file's folder.
        file: PathBuf,
        /// Metres per file unit (default 1.0: the YCB meshes shipped with GRASPA are in
        /// metres, although GRASPA's layout files give positions in millimetres; use 0.001
        /// for a mesh in millimetres).
        #[serde(default = "default_mesh_scale")]
        scale: f64,
    },
}

fn default_mesh_scale() -> f64 {
    1.0
}

impl Default for Shape {
    fn default() -> Self {
        Self::Superquadric {
            size: [0.03, 0.03, 0.03],
            exponents: [1.0, 1.0],
        }
    }
}

/// A procedural texture; colours are linear RGB in [0, 1]. Scales are in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub enum Texture {
    /// Wood: growth rings with noise and fine grain.
    Wood {
        /// Base colour.
        color: [f64; 3],
        /// Spacing of the rings, m.
        ring: f64,
    },
    /// Fabric: a plain weave of coloured threads.
    Fabric {
        /// Thread colour.
        color: [f64; 3],
        /// Thread width, m.
        thread: f64,
    },
    /// Printed packaging: text-like blocks of ink on a background.
    Printed {
        /// Background colour.
        color: [f64; 3],
        /// Ink colour.
        ink: [f64; 3],
        /// Size of a block of "text", m.
        cell: f64,
    },
    /// A plain colour with fine noise.
    Plain {
        /// Colour.
        color: [f64; 3],
    },
}

impl Default for Texture {
    fn default() -> Self {
        Self::Printed {
            color: [0.85, 0.82, 0.75],
            ink: [0.1, 0.15, 0.5],
            cell: 0.012,
        }
    }
}

impl Texture {
    fn validate(&self, what: &str) -> Result<(), SceneError> {
        let (colors, scale): (Vec<&[f64; 3]>, Option<f64>) = match self {
            Self::Wood { color, ring } => (vec![color], Some(*ring)),
            Self::Fabric { color, thread } => (vec![color], Some(*thread)),
            Self::Printed { color, ink, cell } => (vec![color, ink], Some(*cell)),
            Self::Plain { color } => (vec![color], None),
        };
        if colors
            .iter()
            .flat_map(|c| c.iter())
            .any(|v| !(0.0..=1.0).contains(v))
        {
            return invalid(what, "colours must be in [0, 1]");
        }
        if let Some(s) = scale
            && !(s.is_finite() && s > 1e-5 && s < 10.0)
        {
            return invalid(what, "the texture scale must be in (1e-5, 10) m");
        }
        Ok(())
    }
}

/// The robot: version and head pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Robot {
    /// iCub hardware version, as iKin reads it (`v2`, `v2.5`, `v3`).
    pub version: String,
    /// Torso encoders (yaw, roll, pitch), degrees.
    pub torso_deg: [f64; 3],
    /// Head encoders (neck pitch, roll, yaw, eyes tilt, version, vergence), degrees; used
    /// when `fixate` is `None`.
    pub head_deg: [f64; 6],
    /// A point (root frame, m) to fixate: the head encoders then come from the gaze solver.
    pub fixate: Option<[f64; 3]>,
}

impl Default for Robot {
    fn default() -> Self {
        Self {
            version: "v2".into(),
            torso_deg: [0.0; 3],
            head_deg: [0.0; 6],
            fixate: Some([-0.35, 0.0, DEFAULT_TABLE_Z]),
        }
    }
}

/// Image size in pixels; the intrinsics are iCub's defaults at that size.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImageSize {
    /// Width (320 or 640).
    pub width: u32,
    /// Height (240 or 480).
    pub height: u32,
}

impl Default for ImageSize {
    fn default() -> Self {
        Self {
            width: 320,
            height: 240,
        }
    }
}

/// One directional light plus ambient light.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Light {
    /// Direction towards the light in the root frame (need not be unit).
    pub direction: [f64; 3],
    /// Ambient part, in [0, 1]; the directional part is `1 - ambient`.
    pub ambient: f64,
}

impl Default for Light {
    fn default() -> Self {
        Self {
            direction: [0.4, 0.3, 1.0],
            ambient: 0.35,
        }
    }
}

/// A small sinusoidal deviation of the head encoders over the frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeadMotion {
    /// Amplitude, degrees (0: no motion; at most 5).
    pub amplitude_deg: f64,
    /// Period, frames.
    pub period_frames: f64,
}

impl Default for HeadMotion {
    fn default() -> Self {
        Self {
            amplitude_deg: 0.0,
            period_frames: 30.0,
        }
    }
}

/// Why a scene could not be loaded or built.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum SceneError {
    /// The file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The reason.
        source: std::io::Error,
    },
    /// The RON text does not parse or has an unknown key.
    #[error("{}:{line}:{col}: {message}", path.display())]
    Syntax {
        /// The file (or the name given to the text).
        path: PathBuf,
        /// Line, from 1.
        line: usize,
        /// Column, from 1.
        col: usize,
        /// What the parser says.
        message: String,
    },
    /// A value is out of range.
    #[error("{what}: {reason}")]
    Invalid {
        /// The offending entry (`objects[2] (mug).shape.size`).
        what: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A mesh file could not be read or is not a usable mesh.
    #[error("object {object}: mesh {}: {reason}", path.display())]
    Mesh {
        /// The object's name.
        object: String,
        /// The mesh file, as resolved.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The camera calibration file could not be read.
    #[error("cameras {}: {reason}", path.display())]
    Cameras {
        /// The file, as resolved.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The robot version is unknown.
    #[error("robot.version: {0}")]
    Version(#[from] ModelError),
    /// The gaze solver failed.
    #[error("robot: {0}")]
    Gaze(#[from] GazeError),
}

fn invalid<T>(what: &str, reason: &str) -> Result<T, SceneError> {
    Err(SceneError::Invalid {
        what: what.to_owned(),
        reason: reason.to_owned(),
    })
}

impl Scene {
    /// Parses and validates a scene from RON text; `path` names the text in errors.
    ///
    /// # Errors
    /// [`SceneError::Syntax`] as `path:line:col`, or [`SceneError::Invalid`].
    pub fn from_ron(text: &str, path: &Path) -> Result<Self, SceneError> {
        let scene: Self = ron::from_str(text).map_err(|e| SceneError::Syntax {
            path: path.to_owned(),
            line: e.span.start.line,
            col: e.span.start.col,
            message: e.code.to_string(),
        })?;
        scene.validate()?;
        Ok(scene)
    }

    /// Reads, parses and validates a scene file.
    ///
    /// # Errors
    /// [`SceneError::Io`], [`SceneError::Syntax`] or [`SceneError::Invalid`].
    pub fn from_file(path: &Path) -> Result<Self, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::from_ron(&text, path)
    }

    /// The scene in RON.
    pub fn to_ron(&self) -> String {
        ron::ser::to_string_pretty(self, ron::ser::PrettyConfig::default())
            .expect("a scene is plain data and always serialises")
    }

    /// Checks every value (mesh files are checked when the world is built).
    ///
    /// # Errors
    /// [`SceneError::Invalid`] naming the entry, or [`SceneError::Version`].
    pub fn validate(&self) -> Result<(), SceneError> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let t = &self.table;
        if !finite(&[t.z, t.center[0], t.center[1]]) {
            return invalid("table", "z and center must be finite");
        }
        if !t
            .size
            .iter()
            .all(|s| s.is_finite() && *s > 0.0 && *s < 100.0)
        {
            return invalid("table.size", "must be positive and finite");
        }
        t.texture.validate("table.texture")?;
        for (i, o) in self.objects.iter().enumerate() {
            let what = |field: &str| format!("objects[{i}] ({}).{field}", o.name);
            if !finite(&o.position) || !o.yaw_deg.is_finite() {
                return invalid(&what("position"), "position and yaw_deg must be finite");
            }
            match &o.shape {
                Shape::Superquadric { size, exponents } => {
                    if !size.iter().all(|s| s.is_finite() && *s > 1e-4 && *s < 10.0) {
                        return invalid(
                            &what("shape.size"),
                            &format!("semi-axes must be in (1e-4, 10) m, got {size:?}"),
                        );
                    }
                    if !exponents.iter().all(|e| *e > 0.1 && *e <= 2.0) {
                        return invalid(
                            &what("shape.exponents"),
                            &format!("exponents must be in (0.1, 2], got {exponents:?}"),
                        );
                    }
                }
                Shape::Mesh { scale, .. } => {
                    if !(scale.is_finite() && *scale > 0.0) {
                        return invalid(&what("shape.scale"), "must be positive and finite");
                    }
                }
            }
            o.texture.validate(&what("texture"))?;
        }
        let r = &self.robot;
        let _: iolite_robots::Version = r.version.parse()?;
        if !finite(&r.torso_deg) || !finite(&r.head_deg) {
            return invalid("robot", "encoders must be finite");
        }
        if let Some(p) = r.fixate
            && !finite(&p)
        {
            return invalid("robot.fixate", "must be finite");
        }
        if self.distorted && self.cameras.is_none() {
            return invalid(
                "distorted",
                "needs cameras (a calibration with lens distortion)",
            );
        }
        let ImageSize { width, height } = self.image;
        if self.cameras.is_none() && !matches!((width, height), (320, 240) | (640, 480)) {
            return invalid(
                "image",
                &format!("size must be 320x240 or 640x480, got {width}x{height}"),
            );
        }
        let l = &self.light;
        if !finite(&l.direction) || l.direction.iter().all(|v| *v == 0.0) {
            return invalid("light.direction", "must be finite and non-zero");
        }
        if !(0.0..=1.0).contains(&l.ambient) {
            return invalid("light.ambient", "must be in [0, 1]");
        }
        if self.frames == 0 {
            return invalid("frames", "must be at least 1");
        }
        if !(self.noise_sigma.is_finite() && (0.0..=100.0).contains(&self.noise_sigma)) {
            return invalid("noise_sigma", "must be in [0, 100]");
        }
        if !self
            .exposure
            .iter()
            .all(|g| g.is_finite() && *g > 0.0 && *g < 10.0)
        {
            return invalid("exposure", "gains must be in (0, 10)");
        }
        let m = &self.head_motion;
        if !(m.amplitude_deg.is_finite() && (0.0..=5.0).contains(&m.amplitude_deg)) {
            return invalid("head_motion.amplitude_deg", "must be in [0, 5]");
        }
        if !(m.period_frames.is_finite() && m.period_frames >= 1.0) {
            return invalid("head_motion.period_frames", "must be at least 1");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scene_round_trips() {
        let s = Scene::default();
        let back = Scene::from_ron(&s.to_ron(), Path::new("x.ron")).unwrap();
        assert_eq!(back, s);
    }

    #[test]
    fn partial_file_and_errors() {
        let s = Scene::from_ron(
            "(objects: [(name: \"ball\", shape: Superquadric(size: (0.03, 0.03, 0.03), \
             exponents: (1.0, 1.0)))], frames: 3)",
            Path::new("a.ron"),
        )
        .unwrap();
        assert_eq!(s.frames, 3);
        assert_eq!(s.objects[0].name, "ball");

        let e = Scene::from_ron("(frames: 2,\n  colour: 3)", Path::new("b.ron")).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with("b.ron:2:"), "{msg}");

        let e = Scene::from_ron(
            "(objects: [(name: \"bad\", shape: Superquadric(size: (0.03, NaN, 0.03), \
             exponents: (1.0, 1.0)))])",
            Path::new("c.ron"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("objects[0] (bad).shape.size"), "{e}");

        let e = Scene::from_ron(
            "(objects: [(shape: Superquadric(size: (0.03, 0.03, 0.03), \
             exponents: (0.05, 1.0)))])",
            Path::new("d.ron"),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("exponents"), "{e}");

        let e = Scene::from_ron("(image: (width: 100, height: 100))", Path::new("e.ron"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("320x240"), "{e}");
    }
}

//! The message types of the pipeline and their shared-memory layouts.
//!
//! Every message is an iceoryx2 sample made of a `#[repr(C)]` **header** (iceoryx2's "user
//! header") followed by a **payload slice** of plain elements. Headers begin with an
//! [`Envelope`]. All numbers are little-endian (the machines iolite runs on), `f64` are IEEE 754.
//! Another language reads a port by opening the iceoryx2 service with the type names below
//! (`iolite::ImageHeader`, ...) and the same layouts.
//!
//! | kind | header type name | header layout (offset: field) | payload elements |
//! |---|---|---|---|
//! | [`Image`] | `iolite::ImageHeader` | 0: envelope, 16: width u32, 20: height u32, 24: format u32, 28: row_bytes u32 (32 B) | `u8`, `row_bytes * height` |
//! | [`Stereo`] | `iolite::StereoHeader` | 0: envelope, 16: left [`ImageInfo`], 40: right [`ImageInfo`], 64: head [f64; 6] (deg), 112: torso [f64; 3] (deg), 136: head_stamp f64, 144: torso_stamp f64 (152 B) | `u8`: left rows then right rows |
//! | [`Cloud`] | `iolite::CloudHeader` | 0: envelope, 16: view [`CameraView`] (152 B) | [`PointXyzRgb`], 16 B each |
//! | [`Joints`] | `iolite::JointsHeader` | 0: envelope (16 B) | `f64`, one per joint |
//! | [`Blobs`] | `iolite::BlobsHeader` | 0: envelope, 16: width u32, 20: height u32 (24 B) | [`Blob`], 40 B each |
//! | [`BottleText`] | `iolite::BottleHeader` | 0: envelope (16 B) | `u8`, a Bottle in YARP text form (UTF-8) |
//!
//! [`Envelope`] is `seq u64` at 0 and `stamp f64` (seconds) at 8. [`ImageInfo`] is
//! `stamp f64, width u32, height u32, format u32, row_bytes u32` (24 B). [`CameraView`] is
//! `rotation [f64; 9]` (row-major, camera to root) at 0, `translation [f64; 3]` at 72, `fx fy
//! cx cy f64` at 96, `width u32` at 128, `height u32` at 132 (136 B). [`Blob`] is `tlx tly brx
//! bry f64` at 0, `id u32` at 32, `area u32` at 36 (40 B).
//!
//! ## The segmentation contract
//!
//! `lbp-extract` and `mask-segmentation` publish the same three things, so either can feed
//! what comes after them (the manager, the grasp planner, a viewer) unchanged:
//!
//! - **`<name>/blobs:o`**, a [`Blobs`] message per processed frame: one [`Blob`] per object
//!   (its box in pixels of the left camera image, as lbpExtract's `(tlx tly brx bry)`, plus its
//!   `id` in the label image and its `area` in pixels), in increasing `id` order. A frame with
//!   no object publishes an **empty list** (lbpExtract published nothing and left the reader to
//!   time out). Its Bottle form ([`blobs_bottle`]) is lbpExtract's `((tlx tly brx bry) ...)`
//!   with the id as a fifth element, which readers of the four-number form ignore, and `empty`
//!   for no blob.
//! - **`<name>/labels:o`**, an [`Image`] in [`PixelFormat::Mono8`] of the size of the left
//!   camera image: the blob `id` of every pixel, 0 for the background. Ids run 1 to 255.
//! - Both carry the **envelope of the left image** they were computed from (lbpExtract sent a
//!   blank stamp), so a reader pairs them with the image, the `sfm` cloud and each other by
//!   `seq` and `stamp`.
//! - RPC on **`<name>/rpc`**: `get_component_around u v` answers the pixels of the blob at
//!   (u, v) as `((u v) ...)` (lbpExtract's reply; empty when the pixel is background),
//!   `get_blob u v` answers that blob's `id` and box, and `get_mask id` its pixels as
//!   run-length rows `((v u_start u_end) ...)`.
//!
//! **An object's 3D points.** The `sfm` cloud ([`Cloud`] on `/SFM/cloud:o`) carries the
//! [`CameraView`] of the left camera it was seen from. A consumer cuts one object's points out
//! of it by projecting each point into the left image ([`CameraView::project`]) and keeping
//! those whose pixel has the blob's id in the label image of the same envelope: no RPC, no
//! copy of the cloud. The original's way also works: `get_component_around u v` for the
//! pixels, then `Points u1 v1 ...` on `/SFM/rpc` for their root-frame points.

use std::fmt::Debug;

use bytemuck::{Pod, Zeroable};
use iceoryx2::prelude::ZeroCopySend;

/// The YARP envelope (`yarp::os::Stamp`): a sequence number and the capture time.
///
/// Modules copy the envelope of their input into their output, so a result can be traced to
/// the frames it came from. `stamp` is seconds, on the clock of the device that captured the
/// data (the recorded time when replaying).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct Envelope {
    /// Sequence number, counted by the first writer of the data.
    pub seq: u64,
    /// Capture time in seconds.
    pub stamp: f64,
}

/// Pixel formats of image payloads (the `format` field of [`ImageHeader`] and [`ImageInfo`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum PixelFormat {
    /// 3 bytes a pixel, red first (YARP `rgb`).
    Rgb8 = 1,
    /// 1 byte a pixel (YARP `mono`).
    Mono8 = 2,
    /// One little-endian `f32` a pixel (YARP `mono_float`), e.g. disparity.
    Float32 = 3,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> usize {
        match self {
            Self::Rgb8 => 3,
            Self::Mono8 => 1,
            Self::Float32 => 4,
        }
    }

    /// The format with this wire code, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::Rgb8),
            2 => Some(Self::Mono8),
            3 => Some(Self::Float32),
            _ => None,
        }
    }

    /// The YARP pixel-code word (`rgb`, `mono`, `mono_float`).
    pub fn yarp_code(self) -> &'static str {
        match self {
            Self::Rgb8 => "rgb",
            Self::Mono8 => "mono",
            Self::Float32 => "mono_float",
        }
    }
}

/// Geometry of one image inside a message.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct ImageInfo {
    /// Capture time of this image in seconds.
    pub stamp: f64,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// [`PixelFormat`] code.
    pub format: u32,
    /// Bytes per row (at least `width * bytes_per_pixel`).
    pub row_bytes: u32,
}

impl ImageInfo {
    /// A tightly packed image of the given size and format, captured at `stamp`.
    pub fn packed(width: u32, height: u32, format: PixelFormat, stamp: f64) -> Self {
        Self {
            stamp,
            width,
            height,
            format: format as u32,
            row_bytes: width * format.bytes_per_pixel() as u32,
        }
    }

    /// Number of payload bytes the image occupies.
    pub fn byte_len(&self) -> usize {
        self.row_bytes as usize * self.height as usize
    }

    /// The pixel format, if the code is known.
    pub fn pixel_format(&self) -> Option<PixelFormat> {
        PixelFormat::from_code(self.format)
    }

    /// Checks that the fields describe a well-formed image of `available` payload bytes.
    pub fn is_consistent(&self, available: usize) -> bool {
        match self.pixel_format() {
            Some(f) => {
                (self.row_bytes as usize) >= self.width as usize * f.bytes_per_pixel()
                    && self.byte_len() <= available
            }
            None => false,
        }
    }
}

/// Header of an [`Image`] message.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("iolite::ImageHeader")]
pub struct ImageHeader {
    /// Sequence number and capture time.
    pub envelope: Envelope,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// [`PixelFormat`] code.
    pub format: u32,
    /// Bytes per row.
    pub row_bytes: u32,
}

impl ImageHeader {
    /// The image geometry, with the envelope's stamp.
    pub fn info(&self) -> ImageInfo {
        ImageInfo {
            stamp: self.envelope.stamp,
            width: self.width,
            height: self.height,
            format: self.format,
            row_bytes: self.row_bytes,
        }
    }

    /// A header for an image of geometry `info`, stamped with `envelope`.
    pub fn new(envelope: Envelope, info: ImageInfo) -> Self {
        Self {
            envelope,
            width: info.width,
            height: info.height,
            format: info.format,
            row_bytes: info.row_bytes,
        }
    }
}

/// Header of a [`Stereo`] message: both eyes and the encoders read when they were captured.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("iolite::StereoHeader")]
pub struct StereoHeader {
    /// Envelope of the pair (the left image's).
    pub envelope: Envelope,
    /// Left image, first in the payload.
    pub left: ImageInfo,
    /// Right image, right after the left one.
    pub right: ImageInfo,
    /// Head encoders in degrees (neck pitch, roll, yaw, eyes tilt, version, vergence).
    pub head: [f64; 6],
    /// Torso encoders in degrees (yaw, roll, pitch, as `/icub/torso/state:o` sends them).
    pub torso: [f64; 3],
    /// Time the head encoders were read.
    pub head_stamp: f64,
    /// Time the torso encoders were read.
    pub torso_stamp: f64,
}

/// Header of a [`Cloud`] message.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("iolite::CloudHeader")]
pub struct CloudHeader {
    /// Sequence number and capture time of the data the cloud came from.
    pub envelope: Envelope,
    /// The camera the points were seen from (for `sfm`, the left camera of that frame), to
    /// project them back into its image; all zero ([`CameraView::is_known`] false) when the
    /// cloud has no camera.
    pub view: CameraView,
}

/// A pinhole camera: its pose in the cloud's frame and its intrinsics, so a point of the
/// cloud can be projected into the camera's image (PCL keeps a cloud's sensor origin the
/// same way).
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct CameraView {
    /// Rotation from the camera frame (z forward, x right, y down) to the cloud's frame,
    /// row-major.
    pub rotation: [f64; 9],
    /// The camera centre in the cloud's frame, metres.
    pub translation: [f64; 3],
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Image width, pixels (0: no camera).
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
}

impl CameraView {
    /// Whether the view describes a camera (a non-empty image and positive focal lengths).
    pub fn is_known(&self) -> bool {
        self.width > 0 && self.height > 0 && self.fx > 0.0 && self.fy > 0.0
    }

    /// The pixel (u, v) at which the camera sees point `p` (the cloud's frame), ignoring lens
    /// distortion; `None` for a point behind the camera, a non-finite one or an unknown view.
    /// The pixel may lie outside the image.
    pub fn project(&self, p: [f32; 3]) -> Option<(f64, f64)> {
        if !self.is_known() {
            return None;
        }
        let r = &self.rotation;
        let d = [
            f64::from(p[0]) - self.translation[0],
            f64::from(p[1]) - self.translation[1],
            f64::from(p[2]) - self.translation[2],
        ];
        // Camera coordinates: the transposed rotation times the offset from the centre.
        let x = r[0] * d[0] + r[3] * d[1] + r[6] * d[2];
        let y = r[1] * d[0] + r[4] * d[1] + r[7] * d[2];
        let z = r[2] * d[0] + r[5] * d[1] + r[8] * d[2];
        (z > 0.0 && x.is_finite() && y.is_finite())
            .then(|| (self.fx * x / z + self.cx, self.fy * y / z + self.cy))
    }

    /// The image pixel (column, row) containing the projection of `p`, `None` outside the
    /// image (see [`CameraView::project`]).
    pub fn pixel(&self, p: [f32; 3]) -> Option<(u32, u32)> {
        let (u, v) = self.project(p)?;
        let (u, v) = (u.round(), v.round());
        (u >= 0.0 && v >= 0.0 && u < f64::from(self.width) && v < f64::from(self.height))
            .then_some((u as u32, v as u32))
    }
}

/// One point of a [`Cloud`]: position in metres (root frame unless a port says otherwise)
/// and colour.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct PointXyzRgb {
    /// x in metres.
    pub x: f32,
    /// y in metres.
    pub y: f32,
    /// z in metres.
    pub z: f32,
    /// Red.
    pub r: u8,
    /// Green.
    pub g: u8,
    /// Blue.
    pub b: u8,
    /// Padding, keeps points 16 bytes; write 0.
    pub pad: u8,
}

/// Header of a [`Joints`] message.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("iolite::JointsHeader")]
pub struct JointsHeader {
    /// Sequence number and time the encoders were read.
    pub envelope: Envelope,
}

/// Header of a [`Blobs`] message.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("iolite::BlobsHeader")]
pub struct BlobsHeader {
    /// Envelope of the image the blobs were found in.
    pub envelope: Envelope,
    /// Width of that image in pixels.
    pub width: u32,
    /// Height of that image in pixels.
    pub height: u32,
}

/// One object found by a segmentation module: its bounding box in image pixels, as
/// lbpExtract's `(tlx tly brx bry)`, its id in the label image and its area.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
pub struct Blob {
    /// Top-left x.
    pub tlx: f64,
    /// Top-left y.
    pub tly: f64,
    /// Bottom-right x.
    pub brx: f64,
    /// Bottom-right y.
    pub bry: f64,
    /// The blob's value in the label image (1 to 255).
    pub id: u32,
    /// Pixels of the blob in the label image.
    pub area: u32,
}

/// The Bottle form of a blob list: lbpExtract's `((tlx tly brx bry) ...)` with each blob's id
/// as a fifth element, or the single word `empty` for no blob (as IOL's manager reads it).
pub fn blobs_bottle(blobs: &[Blob]) -> crate::Bottle {
    use crate::{Bottle, Value};
    if blobs.is_empty() {
        return Bottle::new().with(Value::String("empty".into()));
    }
    blobs
        .iter()
        .map(|b| {
            Value::List(
                Bottle::new()
                    .with(b.tlx)
                    .with(b.tly)
                    .with(b.brx)
                    .with(b.bry)
                    .with(Value::Int(i64::from(b.id))),
            )
        })
        .collect()
}

/// Header of a [`BottleText`] message.
#[derive(Debug, Default, Clone, Copy, PartialEq, ZeroCopySend, Pod, Zeroable)]
#[repr(C)]
#[type_name("iolite::BottleHeader")]
pub struct BottleHeader {
    /// Sequence number and time.
    pub envelope: Envelope,
}

/// A kind of message that can travel on a streaming port.
///
/// It ties a header type to an element type; both are stored in the iceoryx2 service, so a
/// reader that expects another kind is refused with a clear error instead of misreading.
pub trait Message: 'static {
    /// The `#[repr(C)]` header.
    type Header: Debug + Default + Pod + ZeroCopySend + 'static;
    /// The element type of the payload slice.
    type Element: Debug + Default + Pod + ZeroCopySend + 'static;
    /// Which kind this is.
    const KIND: MessageKind;
    /// The envelope inside a header.
    fn envelope(header: &Self::Header) -> Envelope;
    /// Replaces the envelope inside a header.
    fn set_envelope(header: &mut Self::Header, envelope: Envelope);
}

/// The message kinds, as discovered on a running system.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MessageKind {
    /// [`Image`].
    Image,
    /// [`Stereo`].
    Stereo,
    /// [`Cloud`].
    Cloud,
    /// [`Joints`].
    Joints,
    /// [`Blobs`].
    Blobs,
    /// [`BottleText`].
    Bottle,
}

impl MessageKind {
    /// Every kind.
    pub const ALL: [Self; 6] = [
        Self::Image,
        Self::Stereo,
        Self::Cloud,
        Self::Joints,
        Self::Blobs,
        Self::Bottle,
    ];

    /// The iceoryx2 type name of the kind's header.
    pub fn header_type_name(self) -> &'static str {
        match self {
            Self::Image => "iolite::ImageHeader",
            Self::Stereo => "iolite::StereoHeader",
            Self::Cloud => "iolite::CloudHeader",
            Self::Joints => "iolite::JointsHeader",
            Self::Blobs => "iolite::BlobsHeader",
            Self::Bottle => "iolite::BottleHeader",
        }
    }

    /// The kind whose header has this iceoryx2 type name.
    pub fn from_header_type_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.header_type_name() == name)
    }

    /// A short lower-case name (`image`, `stereo`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Self::Image => "image",
            Self::Stereo => "stereo",
            Self::Cloud => "cloud",
            Self::Joints => "joints",
            Self::Blobs => "blobs",
            Self::Bottle => "bottle",
        }
    }

    /// Whether the kind carries camera-sized data (images, stereo pairs, clouds).
    pub fn is_bulky(self) -> bool {
        matches!(self, Self::Image | Self::Stereo | Self::Cloud)
    }
}

macro_rules! message_kind {
    ($(#[$doc:meta])* $name:ident, $header:ty, $element:ty, $kind:expr) => {
        $(#[$doc])*
        #[derive(Debug, Clone, Copy)]
        pub struct $name;

        impl Message for $name {
            type Header = $header;
            type Element = $element;
            const KIND: MessageKind = $kind;
            fn envelope(header: &Self::Header) -> Envelope {
                header.envelope
            }
            fn set_envelope(header: &mut Self::Header, envelope: Envelope) {
                header.envelope = envelope;
            }
        }
    };
}

message_kind!(
    /// A camera image: [`ImageHeader`] plus its rows.
    Image, ImageHeader, u8, MessageKind::Image
);
message_kind!(
    /// A stereo frame: [`StereoHeader`] plus the left rows then the right rows.
    Stereo, StereoHeader, u8, MessageKind::Stereo
);
message_kind!(
    /// A point cloud: [`CloudHeader`] plus [`PointXyzRgb`] points.
    Cloud, CloudHeader, PointXyzRgb, MessageKind::Cloud
);
message_kind!(
    /// A joint state (encoders): [`JointsHeader`] plus one `f64` a joint, in the part's units
    /// (degrees for iCub control boards).
    Joints, JointsHeader, f64, MessageKind::Joints
);
message_kind!(
    /// A blob list: [`BlobsHeader`] plus [`Blob`] boxes. An empty list is sent explicitly.
    Blobs, BlobsHeader, Blob, MessageKind::Blobs
);
message_kind!(
    /// A Bottle in YARP text form: [`BottleHeader`] plus UTF-8 bytes.
    BottleText, BottleHeader, u8, MessageKind::Bottle
);

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{align_of, offset_of, size_of};

    #[test]
    fn layouts_match_the_documented_table() {
        assert_eq!(size_of::<Envelope>(), 16);
        assert_eq!(offset_of!(Envelope, stamp), 8);
        assert_eq!(size_of::<ImageInfo>(), 24);
        assert_eq!(size_of::<ImageHeader>(), 32);
        assert_eq!(offset_of!(ImageHeader, format), 24);
        assert_eq!(offset_of!(StereoHeader, left), 16);
        assert_eq!(offset_of!(StereoHeader, right), 40);
        assert_eq!(offset_of!(StereoHeader, head), 64);
        assert_eq!(offset_of!(StereoHeader, torso), 112);
        assert_eq!(offset_of!(StereoHeader, head_stamp), 136);
        assert_eq!(size_of::<StereoHeader>(), 152);
        assert_eq!(size_of::<PointXyzRgb>(), 16);
        assert_eq!(size_of::<Blob>(), 40);
        assert_eq!(offset_of!(Blob, id), 32);
        assert_eq!(offset_of!(Blob, area), 36);
        assert_eq!(size_of::<CameraView>(), 136);
        assert_eq!(offset_of!(CameraView, translation), 72);
        assert_eq!(offset_of!(CameraView, fx), 96);
        assert_eq!(offset_of!(CameraView, width), 128);
        assert_eq!(offset_of!(CloudHeader, view), 16);
        assert_eq!(size_of::<CloudHeader>(), 152);
        assert_eq!(size_of::<BlobsHeader>(), 24);
        assert_eq!(align_of::<StereoHeader>(), 8);
    }

    #[test]
    fn a_camera_view_projects_its_optical_axis_to_the_principal_point() {
        // A camera at (1, 0, 0) looking along root -x: camera z = -x, camera x = +y,
        // camera y = -z (columns of the rotation are the camera axes in root).
        let view = CameraView {
            rotation: [0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, -1.0, 0.0],
            translation: [1.0, 0.0, 0.0],
            fx: 200.0,
            fy: 200.0,
            cx: 160.0,
            cy: 120.0,
            width: 320,
            height: 240,
        };
        assert_eq!(view.project([0.0, 0.0, 0.0]), Some((160.0, 120.0)));
        // 0.1 m to the right (root +y) at 1 m depth: 20 px to the right.
        assert_eq!(view.pixel([0.0, 0.1, 0.0]), Some((180, 120)));
        // 0.1 m up (root +z): 20 px up.
        assert_eq!(view.pixel([0.0, 0.0, 0.1]), Some((160, 100)));
        assert_eq!(view.project([2.0, 0.0, 0.0]), None, "behind the camera");
        assert_eq!(view.project([f32::NAN, 0.0, 0.0]), None);
        assert_eq!(view.pixel([0.0, 5.0, 0.0]), None, "outside the image");
        assert_eq!(CameraView::default().project([0.0, 0.0, -1.0]), None);
    }

    #[test]
    fn blob_lists_print_in_lbpextract_form_with_their_ids() {
        let blob = Blob {
            tlx: 10.0,
            tly: 20.0,
            brx: 30.0,
            bry: 40.0,
            id: 3,
            area: 99,
        };
        assert_eq!(blobs_bottle(&[blob]).to_string(), "(10.0 20.0 30.0 40.0 3)");
        assert_eq!(blobs_bottle(&[]).to_string(), "empty");
    }

    #[test]
    fn kinds_round_trip_through_type_names() {
        for kind in MessageKind::ALL {
            assert_eq!(
                MessageKind::from_header_type_name(kind.header_type_name()),
                Some(kind)
            );
        }
        assert_eq!(MessageKind::from_header_type_name("u8"), None);
    }

    #[test]
    fn image_info_checks_its_payload() {
        let info = ImageInfo::packed(320, 240, PixelFormat::Rgb8, 1.5);
        assert_eq!(info.byte_len(), 320 * 240 * 3);
        assert!(info.is_consistent(320 * 240 * 3));
        assert!(!info.is_consistent(320 * 240 * 3 - 1));
        let bad = ImageInfo { format: 9, ..info };
        assert!(!bad.is_consistent(usize::MAX));
    }
}

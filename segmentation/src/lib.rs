//! # iolite-segmentation
//!
//! Finding the objects on the table, for `lbp-extract` and `mask-segmentation`, which publish
//! the same result (the segmentation contract of [`iolite_ports::message`]): a [`LabelImage`]
//! (one blob id per pixel of the left camera image, 0 for the background) and its blob list.
//!
//! - [`labels`]: the label image, the blob list made from it ([`LabelImage::blobs`]), the
//!   pixels of one blob ([`LabelImage::component_around`]) and the area and position filter
//!   every segmenter ends with ([`BlobFilter`], lbpExtract's `minArea`, `maxArea`, `topBound`,
//!   `bbOffset`).
//! - [`segmenter`]: what every method takes (the left image, optionally the `sfm` cloud with
//!   its camera) and the [`Segmenter`] trait they implement.
//! - [`geometric`]: instance masks from the `sfm` cloud with no model: table plane
//!   (RANSAC), Euclidean clustering (k-d tree) of what stands on it, projected back into the
//!   image, holes of untextured objects filled.
//! - [`lbp`]: the `lbp-extract` method, objects as what differs from the table in texture
//!   and colour, cut out by a graph cut ([`LbpSegmenter`], [`LbpSettings`]).
//! - [`output`]: the contract on ports ([`SegmentationOutput`]: `<name>/blobs:o`,
//!   `<name>/labels:o` and the RPC words that read them), shared by both modules.
//! - [`eval`]: scores a label image against ground truth: IoU per object matched by best
//!   overlap, missed and merged objects.
//! - `onnx` (feature `onnx`, on by default): any instance-segmentation ONNX model run with
//!   tract, Mask R-CNN or YOLO-seg outputs decoded into a region map for the [`BlobFilter`]
//!   (`OnnxSegmenter`, `OnnxOptions`).
//!
//! ```
//! use iolite_segmentation::{BlobFilter, LabelImage};
//!
//! // Two square regions of 20 x 20 pixels on a 64 x 48 image, and a speck of 4 pixels.
//! let mut regions = vec![0u32; 64 * 48];
//! for v in 10..30 {
//!     for u in 5..25 { regions[v * 64 + u] = 7; }
//!     for u in 35..55 { regions[v * 64 + u] = 9; }
//! }
//! for v in 40..42 { for u in 0..2 { regions[v * 64 + u] = 3; } }
//! let filter = BlobFilter { min_area: 100, max_area: 1000, top_bound: 0, ..BlobFilter::default() };
//! let labels = filter.apply(64, 48, &regions).unwrap();
//! let blobs = labels.blobs();
//! assert_eq!(blobs.len(), 2, "the speck is under min_area");
//! assert_eq!((blobs[0].id, blobs[0].area), (1, 400));
//! assert_eq!((blobs[0].tlx, blobs[0].bry), (5.0, 29.0));
//! assert_eq!(labels.component_around(40, 20).len(), 400);
//! ```

pub mod eval;
pub mod geometric;
pub mod labels;
pub mod lbp;
#[cfg(feature = "onnx")]
pub mod onnx;
pub mod output;
pub mod segmenter;

pub use eval::{FrameScore, ObjectScore, Score, score_frame};
pub use geometric::{GeometricReport, GeometricSegmenter, GeometricSettings, Plane};
pub use labels::{BlobFilter, LabelImage, MAX_BLOBS, SegmentationError};
pub use lbp::{LbpSegmenter, LbpSettings};
#[cfg(feature = "onnx")]
pub use onnx::{OnnxDetections, OnnxInstance, OnnxLayout, OnnxOptions, OnnxSegmenter};
pub use output::{
    OutputStats, SegmentationModule, SegmentationOutput, SettingCommand, parse_setting,
};
pub use segmenter::{CloudInput, RgbImage, SegmentationInput, Segmenter, packed_rgb};

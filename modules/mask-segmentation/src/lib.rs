//! # mask-segmentation
//!
//! Instance masks for the IOL pipeline, published under the same segmentation contract as
//! `lbp-extract` (see [`iolite_ports::message`]): `<name>/blobs:o`, `<name>/labels:o` with the
//! left image's envelope, `get_component_around u v` on `<name>/rpc`. The masks come from one
//! of three sources, chosen by the `source` setting:
//!
//! - `geometric` (default, no model): the `sfm` cloud (`/SFM/cloud:o`), its table plane
//!   fitted by RANSAC and what stands on it clustered in 3D, projected into the left image
//!   ([`iolite_segmentation::GeometricSegmenter`]);
//! - `onnx`: an instance-segmentation model (Mask R-CNN or YOLO-seg output layout) run on
//!   every left image with tract ([`iolite_segmentation::OnnxSegmenter`]);
//! - `external`: label images another process publishes (e.g. a Python detector through
//!   iceoryx2's Python bindings, `scripts/python/publish_mask.py`), filtered and republished.

pub mod module;

pub use module::{MaskSegmentationModule, MaskSettings, MaskSource};

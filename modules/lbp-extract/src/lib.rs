//! # lbp-extract
//!
//! robotology/segmentation's lbpExtract as an iolite module: every left camera image
//! (`/icub/camcalib/left/out`) is segmented by [`iolite_segmentation::lbp::LbpSegmenter`]
//! (LBP texture and colour against a model of the table, then a graph cut per candidate)
//! into object blobs, published under the segmentation contract of
//! [`iolite_ports::message`]: `<name>/blobs:o` and `<name>/labels:o`, with the image's
//! envelope, and `get_component_around u v` on `<name>/rpc`. lbpExtract's parameters are
//! settings (`lbp.min_area`, ...) and RPC words (`setMinArea 250`, `getMinArea`).

pub mod module;

pub use module::{LbpExtractModule, LbpExtractSettings};

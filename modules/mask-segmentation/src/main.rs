//! `mask-segmentation`: instance masks (geometric, ONNX or external) as blobs and labels.

use std::process::ExitCode;

const USAGE: &str = "mask-segmentation [--name /maskSegmentation] \
[--source geometric|onnx|external] [--image /icub/camcalib/left/out] [--cloud /SFM/cloud:o] \
[--onnx_model model.onnx] [--external_port /detector/masks:o] [--from file.ron [--context name]]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_mask_segmentation::MaskSegmentationModule>(
        "mask-segmentation",
        USAGE,
    )
}

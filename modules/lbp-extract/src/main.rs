//! `lbp-extract`: LBP texture segmentation of the left image into blobs and a label image.

use std::process::ExitCode;

const USAGE: &str = "lbp-extract [--name /lbpExtract] [--image /icub/camcalib/left/out] \
[--lbp.min_area 300] [--lbp.max_area 6000] [--lbp.radius 5] ... [--from file.ron [--context name]]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_lbp_extract::LbpExtractModule>("lbp-extract", USAGE)
}

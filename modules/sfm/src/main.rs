//! `sfm`: stereo frames to disparity and root-frame 3D points, with SFM's RPC words.

use std::process::ExitCode;

const USAGE: &str = "sfm [--name /SFM] [--stereo /yarpdataplayer/stereo:o] [--head_version v2] [--urdf FILE|ROBOT] \
[--cameras_file icubEyes.ini|calibration.ron] [--sfm_file SFM.ini] [--num_disp 96] \
[--max_pair_dt 0.01] [--fill_holes false] [--from file.ron [--context name]]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_sfm::SfmModule>("sfm", USAGE)
}

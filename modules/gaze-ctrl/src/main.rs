//! `gaze-ctrl`: iKinGazeCtrl's geometry on iolite ports.

use std::process::ExitCode;

const USAGE: &str = "gaze-ctrl [--name /iKinGazeCtrl] [--head_version v2] [--urdf FILE|ROBOT] [--cameras_file icubEyes.ini] \
[--head /icub/head/state:o] [--torso /icub/torso/state:o] [--from file.ron [--context name]]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_gaze_ctrl::GazeModule>("gaze-ctrl", USAGE)
}

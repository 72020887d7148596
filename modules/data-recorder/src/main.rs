//! `data-recorder`: record iolite ports into a new recording folder (yarpdatadumper).

use std::process::ExitCode;

const USAGE: &str = "data-recorder --dir NEW_FOLDER --port /a [--port /b ...] \
[--image_format ppm|png] [--name /yarpdatadumper] [--from file.ron [--context name]]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_data_recorder::RecorderModule>("data-recorder", USAGE)
}

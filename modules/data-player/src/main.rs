//! `data-player`: replay a recording folder on iolite ports (yarpdataplayer).

use std::process::ExitCode;

const USAGE: &str = "data-player [--name /yarpdataplayer] [--dir FOLDER] [--speed 1.0] \
[--loop true] [--autoplay false] [--from file.ron [--context name]] [--key value ...]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_data_player::PlayerModule>("data-player", USAGE)
}

//! `find-superquadric`: superquadrics of partial clouds on iolite ports.

use std::process::ExitCode;

const USAGE: &str = "find-superquadric [--name /find-superquadric] [--cloud /iolManager/cloud:o] \
[--table_height -0.15] [--preprocess.sample_fraction 0.2] [--from file.ron]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_find_superquadric::FindSuperquadricModule>(
        "find-superquadric",
        USAGE,
    )
}

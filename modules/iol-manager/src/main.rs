//! `iol-manager`: IOL's state machine handler on iolite ports.

use std::process::ExitCode;

const USAGE: &str = "iol-manager [--name /iolStateMachineHandler] [--labels /segmentation/labels:o] \
[--snapshots DIR] [--from file.ron]";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_iol_manager::ManagerModule>("iol-manager", USAGE)
}

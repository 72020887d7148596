//! `zenoh-bridge`: iolite ports across hosts over zenoh.

use std::process::ExitCode;

const USAGE: &str = "zenoh-bridge [--name /zenoh-bridge] [--from bridge.ron] \
[--listen '[\"tcp/0.0.0.0:7447\"]'] [--connect '[\"tcp/10.0.0.2:7447\"]'] \
(export/import/rpc_export/rpc_import lists are set in the RON file)";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_zenoh_bridge::ZenohBridgeModule>("zenoh-bridge", USAGE)
}

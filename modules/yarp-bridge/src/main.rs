//! `yarp-bridge`: iolite ports to and from a live YARP network.

use std::process::ExitCode;

const USAGE: &str = "yarp-bridge [--name /yarp-bridge] [--yarp_server 127.0.0.1:10000] [--yarp_version 3] \
[--from bridge.ron]   (import/export/rpc_import/rpc_export lists are set in the RON file)";

fn main() -> ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    iolite_ports::module_main::<iolite_yarp_bridge::BridgeModule>("yarp-bridge", USAGE)
}

//! System tests: real module binaries talking over shared memory, each test in its own
//! domain so they run in parallel and leave nothing behind.
//!
//! `cargo test` builds a package's binaries only for that package's own integration tests,
//! so every module crate keeps a `tests/lib.rs` of its own (its command line); that is what
//! puts `data-player`, `gaze-ctrl`, ... beside this test binary.

mod util;
mod yarp_network;

mod cartesian_solver;
mod demo;
mod gaze_ctrl;
mod graspa_benchmark;
mod mcap_export;
mod memory;
mod ports_publish_subscribe;
mod python_mask_publisher;
mod python_ports;
mod reachability;
mod real_icub_pair;
mod record_and_replay;
mod rpc_round_trips;
mod run_application;
mod segmentation;
mod sfm;
mod sim_recordings;
mod superquadric_grasp;
mod urdf_kinematics;
mod yarp_bridge;
mod zenoh_bridge;

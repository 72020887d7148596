//! System tests: real module binaries talking over shared memory, each test in its own
//! domain so they run in parallel and leave nothing behind.
//!
//! `cargo test` builds a package's binaries only for that package's own integration tests,
//! so every module crate keeps a `tests/lib.rs` of its own (its command line); that is what
//! puts `data-player`, `gaze-ctrl`, ... beside this test binary.

mod util;

mod issue_2_ports;
mod issue_2_recording;
mod issue_2_rpc;
mod issue_2_run;
mod issue_3_gaze;
mod issue_3_reachability;
mod issue_3_solver;
mod issue_4_sim;
mod issue_5_sfm;

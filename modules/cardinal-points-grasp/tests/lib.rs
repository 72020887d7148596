//! The `cardinal-points-grasp` binary's command line: help, and malformed settings refused
//! before any port is opened. (The planning over RPC is tested across processes in the
//! workspace's `tests/`.)

use std::process::Command;

#[test]
fn help_and_malformed_settings() {
    let exe = env!("CARGO_BIN_EXE_cardinal-points-grasp");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--control_arms"));
    let bad = Command::new(exe)
        .args(["--control_arms", "three"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("three"));
}

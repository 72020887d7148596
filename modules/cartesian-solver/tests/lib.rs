//! The `cartesian-solver` binary's command line: help, and malformed settings refused before
//! any port is opened. (askForPose is tested across processes in the workspace's `tests/`.)

use std::process::Command;

#[test]
fn help_and_malformed_settings() {
    let exe = env!("CARGO_BIN_EXE_cartesian-solver");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--part"));
    let bad = Command::new(exe)
        .args(["--pos_tol", "tiny"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--pos_tol tiny"));
}

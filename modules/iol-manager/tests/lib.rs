//! The `iol-manager` binary's command line: help, and malformed settings refused before any
//! port is opened. (Its words are tested across processes in the workspace's `tests/`.)

use std::process::Command;

#[test]
fn help_and_malformed_settings() {
    let exe = env!("CARGO_BIN_EXE_iol-manager");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--snapshots"));
    let bad = Command::new(exe)
        .args(["--max_distance", "far"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--max_distance far"));
}

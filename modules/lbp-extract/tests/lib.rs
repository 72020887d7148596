//! The `lbp-extract` binary's command line: help, and an unknown setting refused before any
//! port is opened. (Its ports and RPC are tested across processes in the workspace's
//! `tests/`.)

use std::process::Command;

#[test]
fn help_and_unknown_settings() {
    let exe = env!("CARGO_BIN_EXE_lbp-extract");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--image"));
    let bad = Command::new(exe)
        .args(["--lbp.min_areas", "3"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("min_areas"));
}

//! The `sfm` binary's command line: help, and an unknown setting refused before any port is
//! opened. (Its ports and RPC are tested across processes in the workspace's `tests/`.)

use std::process::Command;

#[test]
fn help_and_unknown_settings() {
    let exe = env!("CARGO_BIN_EXE_sfm");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--num_disp"));
    let bad = Command::new(exe)
        .args(["--num_disps", "3"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("num_disps"));
}

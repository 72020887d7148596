//! The `data-recorder` binary's command line: help, and an unknown setting refused before
//! any port or folder is made. (The rest is tested across processes in `tests/`.)

use std::process::Command;

#[test]
fn help_and_unknown_settings() {
    let exe = env!("CARGO_BIN_EXE_data-recorder");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--port"));
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("new");
    let bad = Command::new(exe)
        .args([
            "--dir",
            dir.to_str().unwrap(),
            "--port",
            "/a:o",
            "--colour",
            "red",
        ])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("colour"));
    assert!(!dir.exists(), "a refused start creates no folder");
}

//! The `mask-segmentation` binary's command line: help, an unknown setting and a missing
//! ONNX model refused before any port is opened. (Its ports and RPC are tested across
//! processes in the workspace's `tests/`.)

use std::process::Command;

#[test]
fn help_and_bad_settings() {
    let exe = env!("CARGO_BIN_EXE_mask-segmentation");
    let help = Command::new(exe).arg("--help").output().unwrap();
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--source"));
    let bad = Command::new(exe)
        .args(["--sources", "onnx"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("sources"));
    let domain = format!("t{}maskcli", std::process::id());
    let missing = Command::new(exe)
        .args([
            "--source",
            "onnx",
            "--onnx_model",
            "/nonexistent/model.onnx",
        ])
        .env("IOLITE_DOMAIN", &domain)
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&missing.stderr);
    assert!(stderr.contains("/nonexistent/model.onnx"), "{stderr}");
    if let Ok(d) = iolite_ports::Domain::named(&domain) {
        // SAFETY: the domain is this test's alone and its process has exited.
        unsafe { d.release() };
    }
}

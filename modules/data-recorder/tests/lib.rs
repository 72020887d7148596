//! The `data-recorder` binary refuses bad settings with a clear message and a failure code.
//! (Its cross-process behaviour is tested in the workspace's `tests/`.)

use std::process::Command;

fn recorder(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_data-recorder"))
        .args(args)
        .env("IOLITE_DOMAIN", format!("rc{}", std::process::id()))
        .output()
        .expect("run data-recorder");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_settings_fail_with_the_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let new = tmp.path().join("new");
    let new = new.to_str().unwrap();
    let cases: [(&[&str], &str); 4] = [
        (&["--port", "/a:o"], "--dir FOLDER is required"),
        (&["--dir", new], "no --port"),
        (&["--dir", new, "--port", "a:o"], "invalid port name"),
        (
            &["--dir", new, "--port", "/a", "--image_format", "bmp"],
            "use ppm or png",
        ),
    ];
    for (args, needle) in cases {
        let (ok, err) = recorder(args);
        assert!(!ok, "{args:?} must fail");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    assert!(
        !tmp.path().join("new").exists(),
        "a refused start creates no folder"
    );
}

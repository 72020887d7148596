//! The `data-player` binary refuses bad settings with a clear message and a failure code.
//! (Its cross-process behaviour is tested in the workspace's `tests/`.)

use std::process::Command;

fn player(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_data-player"))
        .args(args)
        .env("IOLITE_DOMAIN", format!("pl{}", std::process::id()))
        .output()
        .expect("run data-player");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_settings_fail_with_the_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let missing = tmp.path().join("nothing-here");
    let cases: [(&[&str], &str); 4] = [
        (&["--speed", "0"], "speed must be > 0"),
        (&["--speed", "fast"], "--speed fast"),
        (&["--nosuchkey", "1"], "nosuchkey"),
        (&["--dir", missing.to_str().unwrap()], "nothing-here"),
    ];
    for (args, needle) in cases {
        let (ok, err) = player(args);
        assert!(!ok, "{args:?} must fail");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn help_lists_the_main_flags() {
    let out = Command::new(env!("CARGO_BIN_EXE_data-player"))
        .arg("--help")
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("--dir"));
}

//! The `data-player` binary's command line: help, and bad flags refused before any port is
//! opened. (Everything else is tested across processes in the workspace's `tests/`.)

use std::process::{Command, Output};

fn player(args: &[&str]) -> Output {
    let exe = env!("CARGO_BIN_EXE_data-player");
    Command::new(exe)
        .args(args)
        .output()
        .expect("run data-player")
}

#[test]
fn help_and_bad_flags() {
    let help = player(&["--help"]);
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--speed"));
    let bad = player(&["--speed", "fast"]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--speed fast"));
    assert_eq!(player(&["stray-word"]).status.code(), Some(2));
}

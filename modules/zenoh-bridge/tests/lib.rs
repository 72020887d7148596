//! The `zenoh-bridge` binary's command line: help, and settings refused with a clear reason
//! (`--key value` overrides are JSON, files are RON).
//! (Two bridges carrying ports and RPC between two hosts are tested in the workspace's
//! `tests/`.)

use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use iolite_ports::Domain;

fn bridge(tag: &str, args: &[&str]) -> Output {
    let domain = format!("zb{}{tag}", std::process::id());
    let mut child = Command::new(env!("CARGO_BIN_EXE_zenoh-bridge"))
        .args(args)
        .env("IOLITE_DOMAIN", &domain)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run zenoh-bridge");
    // A watchdog: a bridge that accepted its settings runs until stopped.
    let start = Instant::now();
    while child.try_wait().expect("wait for zenoh-bridge").is_none() {
        if start.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("zenoh-bridge {args:?} did not exit: its settings were accepted");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let out = child.wait_with_output().expect("zenoh-bridge's output");
    // SAFETY: the domain is this test's alone and its one process has exited.
    unsafe { Domain::named(&domain).unwrap().release() };
    out
}

fn refused(tag: &str, args: &[&str], reason: &str) {
    let out = bridge(tag, args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
    assert!(stderr.contains(reason), "{args:?}: {stderr}");
}

#[test]
fn help_names_the_settings() {
    let help = bridge("help", &["--help"]);
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--connect"));
}

#[test]
fn bad_settings_are_refused_with_a_reason() {
    refused("mode", &["--mode", "mesh"], "use peer, client or router");
    refused(
        "comp",
        &["--export", r#"[{"port": "/a:o", "compression": "zip"}]"#],
        "export /a:o: compression \"zip\"",
    );
    refused("port", &["--import", r#"["no-slash"]"#], "no-slash");
    refused(
        "key",
        &["--rpc_import", r#"["/a/rpc"]"#, "--key_prefix", "x/*"],
        "zenoh key",
    );
    refused("endp", &["--listen", r#"["nonsense"]"#], "zenoh");
    refused(
        "rate",
        &["--export", r#"[{"port": "/a:o", "max_rate_hz": -1}]"#],
        "max_rate_hz",
    );
}

#[test]
fn the_shipped_two_host_settings_load() {
    for side in ["robot", "laptop"] {
        let file = format!(
            "{}/../../scripts/settings/zenoh-bridge-{side}.ron",
            env!("CARGO_MANIFEST_DIR")
        );
        // The settings load; only the (deliberately bad) mode given after them is refused.
        refused(
            side,
            &["--from", &file, "--mode", "none"],
            "use peer, client or router",
        );
    }
}

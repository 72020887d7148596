//! The `yarp-bridge` binary's command line: help, and settings refused with a clear reason.
//! (The bridge against real YARP programs is tested in the workspace's `tests/`.)

use std::process::{Command, Output};

use iolite_ports::Domain;

fn bridge(tag: &str, args: &[&str]) -> Output {
    let domain = format!("yb{}{tag}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_yarp-bridge"))
        .args(args)
        .env("IOLITE_DOMAIN", &domain)
        .env("YARP_CONFIG_HOME", "/nonexistent-yarp-conf")
        .output()
        .expect("run yarp-bridge");
    // SAFETY: the domain is this test's alone and its one process has exited.
    unsafe { Domain::named(&domain).unwrap().release() };
    out
}

#[test]
fn help_names_the_settings() {
    let help = bridge("help", &["--help"]);
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--yarp_server"));
}

#[test]
fn bad_settings_are_refused_with_a_reason() {
    let version = bridge(
        "ver",
        &["--yarp_version", "5", "--yarp_server", "127.0.0.1:1"],
    );
    assert_eq!(version.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&version.stderr).contains('5'),
        "{}",
        String::from_utf8_lossy(&version.stderr)
    );
    let server = bridge("srv", &["--yarp_server", "nonsense"]);
    assert_eq!(server.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&server.stderr).contains("host:port"));
    let conf = bridge("conf", &[]);
    assert_eq!(conf.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&conf.stderr).contains("/nonexistent-yarp-conf/yarp.conf"));
}

#[test]
fn the_shipped_icub_settings_load() {
    let file = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../scripts/settings/yarp-bridge-icub.ron"
    );
    // The settings load; only the (deliberately bad) server given after them is refused.
    let out = bridge("icub", &["--from", file, "--yarp_server", "nonsense"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("host:port"), "{stderr}");
}

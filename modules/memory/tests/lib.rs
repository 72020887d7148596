//! The `memory` binary's command line: help, a malformed setting refused, and a database file
//! it did not write refused and left untouched. (The RPC words are tested across processes in
//! the workspace's `tests/`.)

use std::process::{Command, Output};

use iolite_ports::Domain;

/// Runs `memory` in a domain of this test's own, released afterwards.
fn memory(tag: &str, args: &[&str]) -> Output {
    let domain = format!("m{}{tag}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_memory"))
        .args(args)
        .env("IOLITE_DOMAIN", &domain)
        .output()
        .expect("run memory");
    // SAFETY: the domain is this test's alone and its one process has exited.
    unsafe { Domain::named(&domain).unwrap().release() };
    out
}

#[test]
fn help_and_malformed_settings() {
    let help = memory("help", &["--help"]);
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--db"));
    let bad = memory("bad", &["--no_save_db", "maybe"]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--no_save_db maybe"));
    assert_eq!(memory("stray", &["stray-word"]).status.code(), Some(2));
}

#[test]
fn a_foreign_db_file_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("memory_iol.ini");
    let foreign = "[objects]\n(id 0) (name octopus)\n";
    std::fs::write(&path, foreign).unwrap();
    for flags in [&[][..], &["--no_load_db"][..]] {
        let mut args = vec!["--name", "/memfor", "--db", path.to_str().unwrap()];
        args.extend_from_slice(flags);
        let out = memory("for", &args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{flags:?}: {stderr}");
        assert!(
            stderr.contains("not an iolite memory database") && stderr.contains("refusing"),
            "{stderr}"
        );
        assert_eq!(std::fs::read_to_string(&path).unwrap(), foreign);
    }
}

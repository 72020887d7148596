//! `iolite run` starts an application, restarts a module that dies, stops all.

use std::time::Duration;

use crate::record_and_replay::write_session;
use crate::util::{Proc, domain, eventually, rpc, wait_for_port};

const WATCHDOG: Duration = Duration::from_secs(20);

/// Pids of running processes whose command line contains every one of `words`.
fn pids_with(words: &[&str]) -> Vec<i32> {
    let mut pids = Vec::new();
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = entry.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(cmd) = std::fs::read(entry.path().join("cmdline")) else {
            continue;
        };
        let cmd = String::from_utf8_lossy(&cmd).replace('\0', " ");
        let state = std::fs::read_to_string(entry.path().join("stat")).unwrap_or_default();
        let zombie = state.split_whitespace().nth(2) == Some("Z");
        if !zombie && words.iter().all(|w| cmd.contains(w)) {
            pids.push(pid);
        }
    }
    pids
}

#[test]
fn run_restarts_a_module_that_dies_and_stops_everything_on_sigterm() {
    let d = domain("runapp");
    let tmp = tempfile::tempdir().unwrap();
    let session = write_session(tmp.path(), 4);
    let name = format!("/rp{}", std::process::id());
    let app = tmp.path().join("app.ron");
    std::fs::write(
        &app,
        format!(
            r#"(
    name: "test-app",
    modules: [
        (
            binary: "data-player",
            args: ["--name", "{name}", "--dir", "{}", "--loop", "true"],
            wait_for: ["{name}/rpc:i", "{name}/stereo:o"],
            restart: true,
        ),
    ],
)"#,
            session.display()
        ),
    )
    .unwrap();
    let mut run = Proc::start("iolite", &d, &["run", app.to_str().unwrap()]);
    let rpc_port = format!("{name}/rpc:i");
    wait_for_port(&d, &rpc_port, WATCHDOG);
    assert_eq!(rpc(&d, &rpc_port, &["getStatus"]), "playing");
    let first = pids_with(&["data-player", &name]);
    assert_eq!(first.len(), 1, "one player: {first:?}");

    // SAFETY: kill(2) on the player the application started.
    unsafe { libc::kill(first[0], libc::SIGKILL) };
    eventually("the player to be restarted", WATCHDOG, || {
        let now = pids_with(&["data-player", &name]);
        now.len() == 1 && now[0] != first[0]
    });
    eventually("the restarted player to serve", WATCHDOG, || {
        crate::util::iolite(&d, &["port", "rpc", &rpc_port, "getStatus"])
            .status
            .success()
    });

    let status = run.terminate(WATCHDOG).expect("iolite run stops");
    assert!(status.success(), "iolite run: {status}");
    assert!(
        pids_with(&["data-player", &name]).is_empty(),
        "the player was stopped too"
    );
}

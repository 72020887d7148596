//! Helpers for the system tests: real binaries, one isolated domain per test, no leftovers.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Output, Stdio};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use iolite_ports::Domain;

/// A binary of the workspace, built beside the test executable.
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test knows its own path");
    let dir = exe
        .parent()
        .and_then(|d| d.parent())
        .expect("target/<profile>/deps/..");
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is missing: the system tests run the real binaries; build them with \
         `cargo build --release --workspace` (cargo test --workspace builds them too)",
        path.display()
    );
    path
}

/// The repository root (the test binary belongs to `cli/`).
pub fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("cli/ sits in the repository root")
        .to_path_buf()
}

/// The Python interpreter with the pinned packages of `scripts/python/requirements.txt`
/// (iceoryx2's bindings, iDynTree, icub-models): `$IOLITE_PYTHON`, else the repo's `.venv`,
/// which `scripts/python/setup-venv.sh` makes or brings up to date once per test run (from
/// PyPI). The tests that need it fail, not skip, when it cannot be had.
pub fn python() -> PathBuf {
    static SETUP: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    let (path, origin) = match std::env::var_os("IOLITE_PYTHON") {
        Some(p) => (PathBuf::from(p), "$IOLITE_PYTHON"),
        None => {
            let made = SETUP.get_or_init(|| {
                let out = Command::new("bash")
                    .arg(repo().join("scripts/python/setup-venv.sh"))
                    .output()
                    .map_err(|e| format!("cannot run setup-venv.sh: {e}"))?;
                if out.status.success() {
                    Ok(())
                } else {
                    Err(String::from_utf8_lossy(&out.stderr).into_owned())
                }
            });
            if let Err(why) = made {
                panic!("scripts/python/setup-venv.sh failed (it needs python3 and PyPI): {why}");
            }
            (repo().join(".venv/bin/python"), "the default")
        }
    };
    assert!(
        path.is_file(),
        "no Python interpreter at {} ({origin}): run `scripts/python/setup-venv.sh` to create \
         .venv with the pinned packages, or set IOLITE_PYTHON to a python that has them",
        path.display()
    );
    path
}

/// A fresh domain for one test, so tests run in parallel without sharing ports. When it is
/// dropped (after the test's processes, which are declared later), whatever dead processes
/// left in shared memory is removed, and the domain's one bookkeeping file with it.
pub struct TestDomain(String);

impl TestDomain {
    /// The domain `t<pid><tag>`.
    pub fn new(tag: &str) -> Self {
        let name = format!("t{}{}", std::process::id(), tag);
        Self(name.chars().take(iolite_ports::MAX_DOMAIN_LEN).collect())
    }
}

impl std::ops::Deref for TestDomain {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl Drop for TestDomain {
    fn drop(&mut self) {
        if let Ok(d) = Domain::named(&self.0) {
            // SAFETY: the domain is this test's alone, and its processes (declared after the
            // domain) have been stopped by now.
            unsafe { d.release() };
        }
    }
}

/// Shorthand for [`TestDomain::new`].
pub fn domain(tag: &str) -> TestDomain {
    TestDomain::new(tag)
}

/// A child process that is stopped (SIGTERM, then SIGKILL) when dropped.
pub struct Proc {
    child: Option<Child>,
    /// Lines the child printed on stdout, as they come.
    pub lines: Option<Receiver<String>>,
    /// The child's stdin, when piped.
    pub stdin: Option<ChildStdin>,
}

impl Proc {
    /// Starts `bin(name)` with `args` in `domain`, stdout captured line by line.
    pub fn start(name: &str, domain: &str, args: &[&str]) -> Self {
        let mut command = Command::new(bin(name));
        command
            .args(args)
            .env("IOLITE_DOMAIN", domain)
            .env("RUST_LOG", "info");
        Self::spawn(command)
    }

    /// Starts `command` with stdin piped and stdout captured line by line (stderr as the
    /// command says).
    pub fn spawn(mut command: Command) -> Self {
        let mut child = command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {:?}: {e}", command.get_program()));
        let stdout = child.stdout.take().expect("stdout is piped");
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let stdin = child.stdin.take();
        Self {
            child: Some(child),
            lines: Some(rx),
            stdin,
        }
    }

    /// Writes one line to the child's stdin.
    pub fn send_line(&mut self, line: &str) {
        let stdin = self.stdin.as_mut().expect("stdin is piped");
        writeln!(stdin, "{line}").expect("the child reads its stdin");
        stdin.flush().expect("flush stdin");
    }

    /// The next stdout line, waiting at most `timeout`.
    pub fn next_line(&self, timeout: Duration) -> Option<String> {
        self.lines.as_ref()?.recv_timeout(timeout).ok()
    }

    /// Kills the child with SIGKILL, as a crash would.
    pub fn kill9(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// Closes stdin, sends SIGTERM and waits for the exit status (SIGKILL after `grace`).
    pub fn terminate(&mut self, grace: Duration) -> Option<std::process::ExitStatus> {
        self.stdin = None;
        let mut c = self.child.take()?;
        // SAFETY: kill(2) on the pid of our own child, which has not been waited for yet.
        unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
        let start = Instant::now();
        loop {
            if let Ok(Some(status)) = c.try_wait() {
                return Some(status);
            }
            if start.elapsed() > grace {
                let _ = c.kill();
                return c.wait().ok();
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits for the child to exit by itself.
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<std::process::ExitStatus> {
        let start = Instant::now();
        let c = self.child.as_mut()?;
        loop {
            if let Ok(Some(status)) = c.try_wait() {
                self.child = None;
                return Some(status);
            }
            if start.elapsed() > timeout {
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.terminate(Duration::from_secs(3));
    }
}

/// Runs `iolite` to completion in `domain` (a watchdog kills it after 20 s).
pub fn iolite(domain: &str, args: &[&str]) -> Output {
    let mut command = Command::new(bin("iolite"));
    command.args(args).env("IOLITE_DOMAIN", domain);
    output_within(command, b"", Duration::from_secs(20))
}

/// Runs `command` to completion with `input` on its stdin and returns what it printed;
/// a watchdog (not a timing assertion) kills it after `timeout`. Both outputs are read while
/// it runs, so a talkative program never blocks on a full pipe.
pub fn output_within(mut command: Command, input: &[u8], timeout: Duration) -> Output {
    let mut child = command
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {:?}: {e}", command.get_program()));
    let pid = child.id() as i32;
    let mut stdin = child.stdin.take().expect("stdin is piped");
    let input = input.to_vec();
    // Dropping stdin once written closes it: the program sees the end of its input.
    std::thread::spawn(move || drop(stdin.write_all(&input)));
    let (tx, rx) = channel();
    std::thread::spawn(move || drop(tx.send(child.wait_with_output())));
    let out = rx.recv_timeout(timeout).unwrap_or_else(|_| {
        // SAFETY: kill(2) on our own child, not yet reaped (its waiter holds it).
        unsafe { libc::kill(pid, libc::SIGKILL) };
        rx.recv().expect("the child ends once killed")
    });
    out.expect("collect the child's output")
}

/// `iolite port rpc NAME WORDS...` and its reply text.
pub fn rpc(domain: &str, port: &str, words: &[&str]) -> String {
    // A watchdog, not a timing assertion: a loaded CI machine may take seconds to answer.
    let mut args = vec!["port", "rpc", "--timeout", "60", port];
    args.extend_from_slice(words);
    let out = iolite(domain, &args);
    assert!(
        out.status.success(),
        "rpc {words:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_owned()
}

/// Waits until `port` exists in `domain`; panics after `timeout` (a watchdog, not a timing
/// assertion).
pub fn wait_for_port(domain: &str, port: &str, timeout: Duration) {
    let d = Domain::named(domain).expect("valid test domain");
    let start = Instant::now();
    while d.find_port(port).expect("list ports").is_none() {
        assert!(
            start.elapsed() < timeout,
            "port {port} did not appear within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Polls `f` until it returns true; panics after `timeout` with `what`.
pub fn eventually(what: &str, timeout: Duration, mut f: impl FnMut() -> bool) {
    let start = Instant::now();
    while !f() {
        assert!(start.elapsed() < timeout, "timed out waiting for: {what}");
        std::thread::sleep(Duration::from_millis(25));
    }
}

/// Renders `frames` frames of the shipped `isolated` scene into the new folder `out`.
pub fn simulate(out: &Path, frames: u32) {
    simulate_scene(out, "isolated", frames);
}

/// Renders `frames` frames of `scene` (a shipped scene's name or a RON file) into the new
/// folder `out`.
pub fn simulate_scene(out: &Path, scene: &str, frames: u32) {
    let st = Command::new(bin("iolite"))
        .args([
            "sim",
            "--scene",
            scene,
            "--frames",
            &frames.to_string(),
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "iolite sim: {}",
        String::from_utf8_lossy(&st.stderr)
    );
}

/// The encoders recorded for frame `i`: (torso yaw roll pitch, head 6), degrees.
pub fn encoders(rec: &iolite_recording::Recording, i: usize) -> ([f64; 3], [f64; 6]) {
    let values = |port: &str| -> Vec<f64> {
        let part = rec.find_by_port(port).unwrap();
        part.entries[i]
            .bottle()
            .unwrap()
            .split_whitespace()
            .map(|w| w.parse().unwrap())
            .collect()
    };
    (
        values("/icub/torso/state:o").try_into().unwrap(),
        values("/icub/head/state:o").try_into().unwrap(),
    )
}

/// Every file under `dir`, as (path relative to it, contents), sorted.
pub fn files_under(dir: &Path) -> Vec<(std::path::PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_owned()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                let rel = path.strip_prefix(dir).unwrap().to_owned();
                out.push((rel, std::fs::read(&path).unwrap()));
            }
        }
    }
    out.sort();
    out
}

/// The numbers of the `(key (n ...))` group of an RPC reply (iKin's wire form).
pub fn reply_group(reply: &iolite_ports::Bottle, key: &str) -> Vec<f64> {
    let g = reply
        .iter()
        .filter_map(iolite_ports::Value::as_list)
        .find(|g| g.get(0).is_some_and(|w| w.is_word(key)))
        .unwrap_or_else(|| panic!("no ({key} ...) in {reply}"));
    g.get(1)
        .and_then(iolite_ports::Value::as_list)
        .unwrap()
        .iter()
        .map(|v| v.as_float().unwrap())
        .collect()
}

/// The stdout and stderr of a finished command, as text.
pub fn text(o: &Output) -> (String, String) {
    (
        String::from_utf8_lossy(&o.stdout).into_owned(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// The JSON object on the last line of stdout of a command that succeeded; panics with
/// its output otherwise.
pub fn last_json(o: &Output) -> serde_json::Value {
    let (out, err) = text(o);
    assert!(o.status.success(), "failed: {err}\n{out}");
    let line = out.lines().last().expect("some output");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("last line is not JSON ({e}): {line}"))
}

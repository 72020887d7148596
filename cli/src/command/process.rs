//! Module processes started by `iolite run` and `iolite demo`: found beside `iolite`,
//! started in a domain, watched, and stopped with SIGTERM (SIGKILL when they do not end).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use iolite_ports::{Context, Domain};

/// One module binary with its arguments, and its process while it runs.
pub struct ModuleProcess {
    exe: PathBuf,
    args: Vec<String>,
    child: Option<Child>,
    /// What the process is doing, for status lines.
    pub state: String,
}

impl ModuleProcess {
    /// A module to start: `binary` is a path, a file beside this executable, or a name on
    /// `PATH`.
    pub fn new(binary: &str, args: Vec<String>) -> anyhow::Result<Self> {
        Ok(ModuleProcess {
            exe: find_binary(binary)?,
            args,
            child: None,
            state: "not started".into(),
        })
    }

    /// Starts the process in `domain`.
    pub fn spawn(&mut self, domain: &Domain) -> anyhow::Result<()> {
        let mut cmd = Command::new(&self.exe);
        cmd.args(&self.args);
        if let Some(d) = domain.name() {
            cmd.env("IOLITE_DOMAIN", d);
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("cannot start {}", self.exe.display()))?;
        self.state = format!("running (pid {})", child.id());
        self.child = Some(child);
        Ok(())
    }

    /// Whether the process was started and has not been seen to end.
    pub fn is_running(&self) -> bool {
        self.child.is_some()
    }

    /// The exit status if the process has ended since the last look (it is then no longer
    /// running).
    pub fn exited(&mut self) -> Option<ExitStatus> {
        let status = self.child.as_mut()?.try_wait().ok()??;
        self.child = None;
        Some(status)
    }

    /// Stops the process: SIGTERM, so the module runs its interrupt and close, then SIGKILL
    /// after `grace`.
    pub fn stop(&mut self, grace: Duration) {
        let Some(mut child) = self.child.take() else {
            return;
        };
        self.state = match stop_child(&mut child, grace) {
            Some(status) => format!("stopped ({status})"),
            None => "killed (did not stop on SIGTERM)".into(),
        };
    }

    /// Waits until `ports` exist in `domain`; false (with the reason in [`Self::state`]) if
    /// the process died or `wait` ran out.
    pub fn wait_for_ports(
        &mut self,
        ctx: &Context,
        domain: &Domain,
        ports: &[String],
        wait: Duration,
    ) -> anyhow::Result<bool> {
        let start = Instant::now();
        loop {
            let existing = domain.ports()?;
            let missing: Vec<&String> = ports
                .iter()
                .filter(|w| !existing.iter().any(|p| &p.name == *w))
                .collect();
            if missing.is_empty() {
                return Ok(true);
            }
            if let Some(status) = self.exited() {
                self.state = format!("exited during start-up ({status})");
                return Ok(false);
            }
            if start.elapsed() > wait {
                self.state = format!("ports missing after {wait:?}: {missing:?}");
                return Ok(false);
            }
            if ctx.node().wait(Duration::from_millis(50)).is_err() {
                bail!("interrupted during start-up");
            }
        }
    }
}

impl Drop for ModuleProcess {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(3));
    }
}

/// Stops `child`: SIGTERM, then SIGKILL when it has not ended after `grace`. The exit
/// status when it ended on SIGTERM, `None` when it had to be killed.
pub fn stop_child(child: &mut Child, grace: Duration) -> Option<ExitStatus> {
    if let Ok(pid) = i32::try_from(child.id()) {
        // SAFETY: plain kill(2) on the pid of a child this process started and still owns
        // (not yet reaped, so the pid cannot have been reused).
        unsafe { libc::kill(pid, libc::SIGTERM) };
    }
    let start = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return Some(status),
            Ok(None) if start.elapsed() < grace => std::thread::sleep(Duration::from_millis(20)),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
        }
    }
}

/// A module binary: a path, a file beside this executable, or a name on `PATH`.
fn find_binary(name: &str) -> anyhow::Result<PathBuf> {
    let path = Path::new(name);
    if path.components().count() > 1 {
        return Ok(path.to_owned());
    }
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        let beside = dir.join(name);
        if beside.is_file() {
            return Ok(beside);
        }
    }
    if let Some(paths) = std::env::var_os("PATH") {
        for dir in std::env::split_paths(&paths) {
            let candidate = dir.join(name);
            if candidate.is_file() {
                return Ok(candidate);
            }
        }
    }
    if let Some(built) = build_with_cargo(name)? {
        return Ok(built);
    }
    bail!(
        "module binary {name:?} not found beside iolite or on PATH (build it with `cargo build --release --workspace`)"
    )
}

/// Under `cargo run` (which sets `CARGO`), builds the workspace binary `name` into this
/// executable's own target folder and profile, so that `cargo run --release -p iolite --
/// demo` on a fresh clone finds the modules it starts; `None` when not run by cargo.
fn build_with_cargo(name: &str) -> anyhow::Result<Option<PathBuf>> {
    let Some(cargo) = std::env::var_os("CARGO") else {
        return Ok(None);
    };
    let exe = std::env::current_exe()?;
    let (Some(dir), Some(profile)) = (exe.parent(), exe.parent().and_then(|d| d.file_name()))
    else {
        return Ok(None);
    };
    let Some(target_dir) = dir.parent() else {
        return Ok(None);
    };
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR")).join("../Cargo.toml");
    let mut cmd = Command::new(cargo);
    cmd.arg("build")
        .arg("--manifest-path")
        .arg(&manifest)
        .args(["--bin", name])
        .arg("--target-dir")
        .arg(target_dir);
    match profile.to_str() {
        Some("debug") => {}
        Some("release") => {
            cmd.arg("--release");
        }
        Some(other) => {
            cmd.args(["--profile", other]);
        }
        None => return Ok(None),
    }
    eprintln!("iolite: building the module {name} (first run)");
    let status = cmd
        .status()
        .with_context(|| format!("cannot run cargo to build {name}"))?;
    if !status.success() {
        bail!("cargo could not build {name} ({status})");
    }
    let built = dir.join(name);
    Ok(built.is_file().then_some(built))
}

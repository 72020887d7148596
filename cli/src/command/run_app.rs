//! `iolite run APP.ron`: start an application's modules, watch them, stop them cleanly.
//!
//! An application file lists modules in start order (the spirit of a yarpmanager XML file
//! or a copperconfig.ron):
//!
//! ```ron
//! (
//!     name: "replay",
//!     modules: [
//!         (binary: "data-player", args: ["--dir", "session", "--loop", "true"],
//!          wait_for: ["/yarpdataplayer/rpc:i"], restart: true),
//!     ],
//! )
//! ```

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use iolite_ports::{Context, Domain, ModuleName};
use serde::Deserialize;

use crate::cli::RunArgs;

/// An application file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct App {
    /// Shown in the status lines.
    name: String,
    /// The modules, started in this order.
    modules: Vec<ModuleSpec>,
}

/// One module of an application.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ModuleSpec {
    /// The executable: a module binary (`data-player`) found beside `iolite` or on `PATH`,
    /// or a path.
    binary: String,
    /// Its arguments.
    #[serde(default)]
    args: Vec<String>,
    /// Ports that exist once the module is up; the next module starts after them.
    #[serde(default)]
    wait_for: Vec<String>,
    /// Restart the module when it dies.
    #[serde(default)]
    restart: bool,
}

/// Restarts allowed per module before giving up on it.
const MAX_RESTARTS: u32 = 5;

/// A started module.
struct Running {
    spec: ModuleSpec,
    exe: PathBuf,
    child: Option<Child>,
    restarts: u32,
    state: String,
}

impl Running {
    fn spawn(&mut self, domain: &Domain) -> anyhow::Result<()> {
        let mut cmd = Command::new(&self.exe);
        cmd.args(&self.spec.args);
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

    fn stop(&mut self, grace: Duration) {
        let Some(mut child) = self.child.take() else {
            return;
        };
        // SIGTERM first so the module runs interrupt and close; SIGKILL if it does not end.
        if let Ok(pid) = i32::try_from(child.id()) {
            // SAFETY: plain kill(2) on the pid of a child this process started and still owns.
            unsafe { libc::kill(pid, libc::SIGTERM) };
        }
        let start = Instant::now();
        loop {
            match child.try_wait() {
                Ok(Some(status)) => {
                    self.state = format!("stopped ({status})");
                    return;
                }
                Ok(None) if start.elapsed() < grace => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                _ => {
                    let _ = child.kill();
                    let _ = child.wait();
                    self.state = "killed (did not stop on SIGTERM)".into();
                    return;
                }
            }
        }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop(Duration::from_secs(3));
    }
}

/// Runs an application until Ctrl-C, `--duration`, or every module has ended.
pub fn run(domain: Option<&str>, args: &RunArgs) -> anyhow::Result<ExitCode> {
    let text = std::fs::read_to_string(&args.app)
        .with_context(|| format!("cannot read {}", args.app.display()))?;
    let app: App = ron::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}:{}:{}: {}",
            args.app.display(),
            e.span.start.line,
            e.span.start.col,
            e.code
        )
    })?;
    let domain = Domain::from_option(domain)?;
    // The tool's own node: it installs the SIGINT/SIGTERM handlers the wait below honours.
    let ctx = Context::new(
        ModuleName::new(&format!("/iolite/run{}", std::process::id()))?,
        domain.clone(),
    )?;
    let mut modules = Vec::new();
    for spec in app.modules {
        let exe = find_binary(&spec.binary)?;
        modules.push(Running {
            spec,
            exe,
            child: None,
            restarts: 0,
            state: "not started".into(),
        });
    }
    let deadline =
        (args.duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(args.duration));
    for i in 0..modules.len() {
        modules[i].spawn(&domain)?;
        let wait = Duration::from_secs_f64(args.startup_timeout);
        if !wait_for_ports(&ctx, &domain, &mut modules[i], wait)? {
            show(&app.name, &modules);
            return Ok(ExitCode::FAILURE);
        }
    }
    show(&app.name, &modules);
    let mut code = ExitCode::SUCCESS;
    loop {
        if ctx.node().wait(Duration::from_millis(100)).is_err() {
            eprintln!("{}: stopping on signal", app.name);
            break;
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        let mut changed = false;
        for m in &mut modules {
            let Some(child) = m.child.as_mut() else {
                continue;
            };
            let Ok(Some(status)) = child.try_wait() else {
                continue;
            };
            m.child = None;
            changed = true;
            if m.spec.restart && m.restarts < MAX_RESTARTS {
                m.restarts += 1;
                eprintln!(
                    "{}: {} died ({status}); restart {} of {MAX_RESTARTS}",
                    app.name, m.spec.binary, m.restarts
                );
                m.spawn(&domain)?;
            } else {
                m.state = format!("exited ({status})");
                if !status.success() {
                    code = ExitCode::FAILURE;
                }
            }
        }
        if changed {
            show(&app.name, &modules);
        }
        if modules.iter().all(|m| m.child.is_none()) {
            break;
        }
    }
    // Stop in reverse start order, as yarpmanager does.
    for m in modules.iter_mut().rev() {
        m.stop(Duration::from_secs(5));
    }
    show(&app.name, &modules);
    Ok(code)
}

/// Waits until the module's ports exist; false if it died or the time ran out.
fn wait_for_ports(
    ctx: &Context,
    domain: &Domain,
    m: &mut Running,
    wait: Duration,
) -> anyhow::Result<bool> {
    let start = Instant::now();
    loop {
        let ports = domain.ports()?;
        let missing: Vec<&String> = m
            .spec
            .wait_for
            .iter()
            .filter(|w| !ports.iter().any(|p| &p.name == *w))
            .collect();
        if missing.is_empty() {
            return Ok(true);
        }
        if let Some(child) = m.child.as_mut()
            && let Ok(Some(status)) = child.try_wait()
        {
            m.child = None;
            m.state = format!("exited during start-up ({status})");
            return Ok(false);
        }
        if start.elapsed() > wait {
            m.state = format!("ports missing after {wait:?}: {missing:?}");
            return Ok(false);
        }
        if ctx.node().wait(Duration::from_millis(50)).is_err() {
            bail!("interrupted during start-up");
        }
    }
}

fn show(app: &str, modules: &[Running]) {
    eprintln!("{app}:");
    for m in modules {
        eprintln!("  {:<24} {}", m.spec.binary, m.state);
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
    bail!(
        "module binary {name:?} not found beside iolite or on PATH (build it with `cargo build --release --workspace`)"
    )
}

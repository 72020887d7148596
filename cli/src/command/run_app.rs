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

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::bail;
use iolite_ports::{Context, Domain, ModuleName};
use serde::Deserialize;

use crate::cli::RunArgs;
use crate::command::process::ModuleProcess;
use crate::command::ron_file::read_ron;

/// An application file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct App {
    /// Shown in the status lines.
    pub name: String,
    /// The modules, started in this order.
    pub modules: Vec<ModuleSpec>,
}

/// One module of an application.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModuleSpec {
    /// The executable: a module binary (`data-player`) found beside `iolite` or on `PATH`,
    /// or a path.
    pub binary: String,
    /// Its arguments.
    #[serde(default)]
    pub args: Vec<String>,
    /// Ports that exist once the module is up; the next module starts after them.
    #[serde(default)]
    pub wait_for: Vec<String>,
    /// Restart the module when it dies.
    #[serde(default)]
    pub restart: bool,
}

/// Restarts allowed per module before giving up on it.
const MAX_RESTARTS: u32 = 5;

/// A started module.
struct Running {
    spec: ModuleSpec,
    process: ModuleProcess,
    restarts: u32,
}

/// An application's modules, started in order and watched.
pub struct Application {
    name: String,
    domain: Domain,
    modules: Vec<Running>,
    failed: bool,
}

impl Application {
    /// Starts `app`'s modules in `domain` in order, each after the ports of the one before
    /// exist (within `startup_timeout` each).
    ///
    /// # Errors
    /// A module that cannot be spawned or does not open its ports in time; the modules
    /// already started are stopped.
    pub fn start(
        app: App,
        ctx: &Context,
        domain: &Domain,
        startup_timeout: Duration,
    ) -> anyhow::Result<Self> {
        let mut this = Self {
            name: app.name,
            domain: domain.clone(),
            modules: Vec::new(),
            failed: false,
        };
        for spec in app.modules {
            let process = ModuleProcess::new(&spec.binary, spec.args.clone())?;
            this.modules.push(Running {
                spec,
                process,
                restarts: 0,
            });
        }
        for i in 0..this.modules.len() {
            let m = &mut this.modules[i];
            m.process.spawn(domain)?;
            if !m
                .process
                .wait_for_ports(ctx, domain, &m.spec.wait_for, startup_timeout)?
            {
                this.show();
                let binary = this.modules[i].spec.binary.clone();
                this.stop();
                bail!("{}: {binary} did not start", this.name);
            }
        }
        Ok(this)
    }

    /// Restarts the modules that died and may be restarted; returns whether any changed.
    ///
    /// # Errors
    /// A module that cannot be spawned again.
    pub fn watch(&mut self) -> anyhow::Result<bool> {
        let mut changed = false;
        for m in &mut self.modules {
            let Some(status) = m.process.exited() else {
                continue;
            };
            changed = true;
            if m.spec.restart && m.restarts < MAX_RESTARTS {
                m.restarts += 1;
                eprintln!(
                    "{}: {} died ({status}); restart {} of {MAX_RESTARTS}",
                    self.name, m.spec.binary, m.restarts
                );
                m.process.spawn(&self.domain)?;
            } else {
                m.process.state = format!("exited ({status})");
                self.failed |= !status.success();
            }
        }
        Ok(changed)
    }

    /// Whether every module has ended.
    pub fn all_ended(&self) -> bool {
        self.modules.iter().all(|m| !m.process.is_running())
    }

    /// Restarts done, per module binary, in start order.
    pub fn restarts(&self) -> Vec<(String, u32)> {
        self.modules
            .iter()
            .map(|m| (m.spec.binary.clone(), m.restarts))
            .collect()
    }

    /// Stops the modules in reverse start order, as yarpmanager does.
    pub fn stop(&mut self) {
        for m in self.modules.iter_mut().rev() {
            m.process.stop(Duration::from_secs(5));
        }
    }

    /// Prints the modules' states.
    pub fn show(&self) {
        show(&self.name, &self.modules);
    }
}

/// Runs an application until Ctrl-C, `--duration`, or every module has ended.
pub fn run(domain: Option<&str>, args: &RunArgs) -> anyhow::Result<ExitCode> {
    let app = read_app(&args.app)?;
    let domain = Domain::from_option(domain)?;
    // The tool's own node: it installs the SIGINT/SIGTERM handlers the wait below honours.
    let ctx = Context::new(
        ModuleName::new(&format!("/iolite/run{}", std::process::id()))?,
        domain.clone(),
    )?;
    let deadline =
        (args.duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(args.duration));
    let mut application = match Application::start(
        app,
        &ctx,
        &domain,
        Duration::from_secs_f64(args.startup_timeout),
    ) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("{e:#}");
            return Ok(ExitCode::FAILURE);
        }
    };
    application.show();
    loop {
        if ctx.node().wait(Duration::from_millis(100)).is_err() {
            eprintln!("{}: stopping on signal", application.name);
            break;
        }
        if deadline.is_some_and(|d| Instant::now() >= d) {
            break;
        }
        if application.watch()? {
            application.show();
        }
        if application.all_ended() {
            break;
        }
    }
    application.stop();
    application.show();
    Ok(if application.failed {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

/// Reads an application file; errors name the file, line and column.
pub fn read_app(path: &std::path::Path) -> anyhow::Result<App> {
    read_ron(path)
}

fn show(app: &str, modules: &[Running]) {
    eprintln!("{app}:");
    for m in modules {
        eprintln!("  {:<24} {}", m.spec.binary, m.process.state);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_application_files_parse() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/apps");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let app = read_app(&path).unwrap_or_else(|e| panic!("{e:#}"));
            assert!(!app.modules.is_empty(), "{}", path.display());
            n += 1;
        }
        assert!(n >= 2, "{n} application files in {}", dir.display());
        let bad = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(bad.path(), "(name: \"x\", modules: [(binary: 3)])").unwrap();
        assert!(format!("{:#}", read_app(bad.path()).unwrap_err()).contains(":1:"));
    }
}

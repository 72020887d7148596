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

use iolite_ports::{Context, Domain, ModuleName};
use serde::Deserialize;

use crate::cli::RunArgs;
use crate::command::process::ModuleProcess;
use crate::command::ron_file::read_ron;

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
    process: ModuleProcess,
    restarts: u32,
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
    let mut modules = Vec::new();
    for spec in app.modules {
        let process = ModuleProcess::new(&spec.binary, spec.args.clone())?;
        modules.push(Running {
            spec,
            process,
            restarts: 0,
        });
    }
    let deadline =
        (args.duration > 0.0).then(|| Instant::now() + Duration::from_secs_f64(args.duration));
    for i in 0..modules.len() {
        let m = &mut modules[i];
        m.process.spawn(&domain)?;
        let wait = Duration::from_secs_f64(args.startup_timeout);
        if !m
            .process
            .wait_for_ports(&ctx, &domain, &m.spec.wait_for, wait)?
        {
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
            let Some(status) = m.process.exited() else {
                continue;
            };
            changed = true;
            if m.spec.restart && m.restarts < MAX_RESTARTS {
                m.restarts += 1;
                eprintln!(
                    "{}: {} died ({status}); restart {} of {MAX_RESTARTS}",
                    app.name, m.spec.binary, m.restarts
                );
                m.process.spawn(&domain)?;
            } else {
                m.process.state = format!("exited ({status})");
                if !status.success() {
                    code = ExitCode::FAILURE;
                }
            }
        }
        if changed {
            show(&app.name, &modules);
        }
        if modules.iter().all(|m| !m.process.is_running()) {
            break;
        }
    }
    // Stop in reverse start order, as yarpmanager does.
    for m in modules.iter_mut().rev() {
        m.process.stop(Duration::from_secs(5));
    }
    show(&app.name, &modules);
    Ok(code)
}

/// Reads an application file; errors name the file, line and column.
fn read_app(path: &std::path::Path) -> anyhow::Result<App> {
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

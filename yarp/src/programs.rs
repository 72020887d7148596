//! The programs of a YARP install (`yarpserver`, `yarp`, `yarpdev`, a lab's own), run with
//! the environment YARP needs and a name server port of their own: what tests and
//! benchmarks against the real YARP stand on.
//!
//! A YARP program finds its name server through `$YARP_CONFIG_HOME/yarp.conf`, registers on
//! the address `$YARP_IP`, and finds its plugins through `$YARP_DATA_DIRS`; [`YarpEnv`] sets
//! all three (and `LD_LIBRARY_PATH`, for installs without an rpath).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use crate::{NameServer, YarpError};

/// A YARP install: a folder with `bin/` and `lib/`.
#[derive(Debug, Clone)]
pub struct YarpInstall {
    prefix: PathBuf,
}

impl YarpInstall {
    /// The install at `prefix`.
    ///
    /// # Errors
    /// [`YarpError::Refused`] for a folder without `bin/yarpserver` and `bin/yarp`.
    pub fn at(prefix: &Path) -> Result<Self, YarpError> {
        for needed in ["bin/yarpserver", "bin/yarp"] {
            if !prefix.join(needed).is_file() {
                return Err(YarpError::Refused(format!(
                    "{} has no {needed}: not a YARP install (a prefix with bin/ and lib/)",
                    prefix.display()
                )));
            }
        }
        Ok(Self {
            prefix: prefix.to_owned(),
        })
    }

    /// Unpacks the tarball `file` into `into` and returns the install in it (the folder with
    /// `bin/`, at the top or one level down).
    ///
    /// # Errors
    /// [`YarpError::Io`] when `tar` cannot run; [`YarpError::Refused`] when it fails or the
    /// tarball holds no install.
    pub fn unpack(file: &Path, into: &Path) -> Result<Self, YarpError> {
        std::fs::create_dir_all(into)
            .map_err(|e| YarpError::io(format!("cannot create {}", into.display()), e))?;
        let out = Command::new("tar")
            .arg("xzf")
            .arg(file)
            .arg("-C")
            .arg(into)
            .output()
            .map_err(|e| YarpError::io("cannot run tar", e))?;
        if !out.status.success() {
            return Err(YarpError::Refused(format!(
                "cannot unpack {} ({}): {}",
                file.display(),
                out.status,
                String::from_utf8_lossy(&out.stderr).trim()
            )));
        }
        let below = std::fs::read_dir(into)
            .map_err(|e| YarpError::io(format!("cannot read {}", into.display()), e))?
            .filter_map(|e| e.ok().map(|e| e.path()));
        std::iter::once(into.to_owned())
            .chain(below)
            .find(|dir| dir.join("bin").is_dir())
            .ok_or_else(|| {
                YarpError::Refused(format!(
                    "{} holds no YARP install (no folder with bin/)",
                    file.display()
                ))
            })
            .and_then(|prefix| Self::at(&prefix))
    }

    /// The install's folder.
    pub fn prefix(&self) -> &Path {
        &self.prefix
    }
}

/// The environment of a run's YARP programs: an install and a name server port, with a
/// `YARP_CONFIG_HOME` of the run's own that names it.
#[derive(Debug, Clone)]
pub struct YarpEnv {
    install: YarpInstall,
    config: PathBuf,
    port: u16,
}

impl YarpEnv {
    /// Writes `scratch/yarp-config/yarp.conf` naming `127.0.0.1:port`.
    ///
    /// # Errors
    /// [`YarpError::Io`] when the file cannot be written.
    pub fn new(install: YarpInstall, scratch: &Path, port: u16) -> Result<Self, YarpError> {
        let config = scratch.join("yarp-config");
        let write = |e| YarpError::io(format!("cannot write {}", config.display()), e);
        std::fs::create_dir_all(config.join("data")).map_err(write)?;
        std::fs::write(config.join("yarp.conf"), format!("127.0.0.1 {port} yarp\n"))
            .map_err(write)?;
        Ok(Self {
            install,
            config,
            port,
        })
    }

    /// The install.
    pub fn install(&self) -> &YarpInstall {
        &self.install
    }

    /// The name server's port.
    pub fn port(&self) -> u16 {
        self.port
    }

    /// The name server as `host:port`.
    pub fn server_addr(&self) -> String {
        format!("127.0.0.1:{}", self.port)
    }

    /// A client of the name server.
    pub fn name_server(&self) -> NameServer {
        NameServer::at(([127, 0, 0, 1], self.port).into())
    }

    /// The install's `bin/<program>` (or any path) with the run's YARP environment.
    pub fn command(&self, program: impl AsRef<Path>) -> Command {
        let prefix = &self.install.prefix;
        let mut c = Command::new(prefix.join("bin").join(program));
        c.env("YARP_CONFIG_HOME", &self.config)
            .env("YARP_DATA_HOME", self.config.join("data"))
            .env("YARP_DATA_DIRS", prefix.join("share/yarp"))
            .env("YARP_IP", "127.0.0.1")
            .env("YARP_COLORED_OUTPUT", "0")
            .env("LD_LIBRARY_PATH", prefix.join("lib"))
            .env_remove("YARP_NAMESPACE");
        c
    }

    /// `yarpserver` on the run's port (3.12 needs `--socket` next to `--read`).
    pub fn server_command(&self) -> Command {
        let mut c = self.command("yarpserver");
        c.args(["--read", "--socket", &self.port.to_string()]);
        c
    }

    /// Waits until the name server answers, while `alive()` says its process still runs.
    ///
    /// # Errors
    /// [`YarpError::NoNameServer`] when it died or did not answer within `timeout`.
    pub fn wait_for_server(
        &self,
        timeout: Duration,
        mut alive: impl FnMut() -> bool,
    ) -> Result<(), YarpError> {
        let ns = self.name_server();
        let start = Instant::now();
        while ns.query("/root").ok().flatten().is_none() {
            if !alive() {
                return Err(YarpError::NoNameServer(
                    "yarpserver ended during start-up".into(),
                ));
            }
            if start.elapsed() > timeout {
                return Err(YarpError::NoNameServer(format!(
                    "yarpserver did not answer within {timeout:?}"
                )));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        Ok(())
    }
}

/// The first port of `len` consecutive free loopback ports in 20000-32000 (YARP's name
/// server hands out the ports above its own), each call of a process starting elsewhere.
///
/// The range stays below Linux's ephemeral ports (32768 and up), which the kernel gives
/// to outgoing connections at any time: a range checked free there could be taken before
/// the name server hands it out.
pub fn free_port_range(len: u16) -> Option<u16> {
    static CALLS: AtomicU32 = AtomicU32::new(0);
    let slots = 12000 / u32::from(len.max(1));
    let first = std::process::id().wrapping_mul(7919);
    (0..slots).find_map(|_| {
        let slot = first.wrapping_add(CALLS.fetch_add(1, Ordering::Relaxed)) % slots;
        let base = 20000 + (slot * u32::from(len)) as u16;
        (base..base + len)
            .all(|p| std::net::TcpListener::bind(("127.0.0.1", p)).is_ok())
            .then_some(base)
    })
}

//! The harness for tests against the real YARP programs: a YARP build unpacked from
//! `../shared/tools/yarp`, a name server or a whole fake iCub (`fake-robot.sh`) on loopback
//! ports of the test's own, and the `yarp` companion run with the environment YARP needs.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU16, Ordering};
use std::sync::mpsc::{Receiver, channel};
use std::time::{Duration, Instant};

use iolite_yarp::NameServer;

/// The YARP releases shipped for tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Release {
    /// 3.12.3, what iCub setups run.
    V3,
    /// 4.0 (master ffec1a83).
    V4,
}

impl Release {
    fn folder(self) -> &'static str {
        match self {
            Self::V3 => "yarp-3.12.3-fake-robot",
            Self::V4 => "yarp-4.0.0dev-ffec1a83-fake-robot",
        }
    }

    /// The bridge's `yarp_version` for this release.
    pub fn number(self) -> u8 {
        match self {
            Self::V3 => 3,
            Self::V4 => 4,
        }
    }
}

/// A YARP build unpacked into a temporary folder.
pub struct YarpInstall {
    dir: tempfile::TempDir,
    prefix: PathBuf,
}

impl YarpInstall {
    /// Unpacks `release` from `../shared/tools/yarp`; panics (the test fails) when the
    /// tarball is missing.
    pub fn unpack(release: Release) -> Self {
        let tools = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/tools/yarp");
        let tarball = tools.join(format!("{}.tar.gz", release.folder()));
        assert!(
            tarball.is_file(),
            "{} is missing: the YARP tests need the real YARP builds in ../shared/tools/yarp",
            tarball.display()
        );
        let dir = tempfile::tempdir().expect("a temporary folder");
        let status = Command::new("tar")
            .arg("xzf")
            .arg(&tarball)
            .arg("-C")
            .arg(dir.path())
            .status()
            .expect("run tar");
        assert!(status.success(), "cannot unpack {}", tarball.display());
        let prefix = dir.path().join(release.folder());
        Self { dir, prefix }
    }

    /// A scratch folder beside the install, removed with it.
    pub fn scratch(&self, name: &str) -> PathBuf {
        let p = self.dir.path().join(name);
        std::fs::create_dir_all(&p).expect("scratch folder");
        p
    }
}

/// A base port no other test of this run uses: YARP hands out ports from base + 1.
fn base_port() -> u16 {
    static NEXT: AtomicU16 = AtomicU16::new(0);
    loop {
        let slot = NEXT.fetch_add(1, Ordering::Relaxed);
        let base = 20000 + (std::process::id() as u16 % 200) * 150 + slot * 50;
        let free = (base..base + 40).all(|p| std::net::TcpListener::bind(("127.0.0.1", p)).is_ok());
        if free {
            return base;
        }
    }
}

/// A YARP network on loopback: a name server, or a fake iCub with its own name server.
pub struct YarpNet {
    install: YarpInstall,
    conf: PathBuf,
    port: u16,
    server: Option<Child>,
    robot: Option<Child>,
    _robot_lines: Option<Receiver<String>>,
}

impl YarpNet {
    fn new(install: YarpInstall) -> Self {
        let port = base_port();
        let conf = install.scratch("conf");
        std::fs::write(conf.join("yarp.conf"), format!("127.0.0.1 {port} yarp\n"))
            .expect("yarp.conf");
        Self {
            install,
            conf,
            port,
            server: None,
            robot: None,
            _robot_lines: None,
        }
    }

    /// A name server alone.
    pub fn server(release: Release) -> Self {
        let mut net = Self::new(YarpInstall::unpack(release));
        net.start_server();
        net
    }

    /// A fake iCub (`fake-robot.sh` with `args`, e.g. `--size 640x480`), up and registered.
    pub fn robot(release: Release, args: &[&str]) -> Self {
        let mut net = Self::new(YarpInstall::unpack(release));
        let run = net.install.scratch("robot");
        let mut child = Command::new(net.install.prefix.join("fake-robot.sh"))
            .args(["-b", &net.port.to_string(), "-d"])
            .arg(&run)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start fake-robot.sh");
        let out = child.stdout.take().expect("piped");
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send(line);
            }
        });
        net.robot = Some(child);
        let start = Instant::now();
        loop {
            match rx.recv_timeout(Duration::from_secs(1)) {
                Ok(line) if line.contains("READY") => break,
                Ok(_) | Err(_) => {}
            }
            assert!(
                start.elapsed() < Duration::from_secs(90),
                "the fake robot did not start; see {}",
                run.display()
            );
        }
        net._robot_lines = Some(rx);
        net
    }

    /// Starts (or restarts) the name server.
    pub fn start_server(&mut self) {
        let child = self
            .command("yarpserver")
            .args(["--read", "--socket", &self.port.to_string()])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start yarpserver");
        self.server = Some(child);
        let ns = self.ns();
        let start = Instant::now();
        while ns.query("/root").ok().flatten().is_none() {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "yarpserver did not start"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// Kills the name server, as a crash would.
    pub fn kill_server(&mut self) {
        if let Some(mut c) = self.server.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }

    /// The name server's `host:port`.
    pub fn server_addr(&self) -> String {
        format!("127.0.0.1:{}", self.port)
    }

    /// A client of the name server.
    pub fn ns(&self) -> NameServer {
        NameServer::locate(Some(&self.server_addr())).expect("valid address")
    }

    /// A YARP program (`yarp`, `yarpserver`) with the environment it needs.
    pub fn command(&self, program: &str) -> Command {
        let bin = self.install.prefix.join("bin");
        let mut c = Command::new(bin.join(program));
        c.env("YARP_CONFIG_HOME", &self.conf)
            .env("YARP_DATA_HOME", self.conf.join("data"))
            .env("YARP_DATA_DIRS", self.install.prefix.join("share/yarp"))
            .env("YARP_IP", "127.0.0.1")
            .env("YARP_COLORED_OUTPUT", "0")
            .env("LD_LIBRARY_PATH", self.install.prefix.join("lib"))
            .env_remove("YARP_NAMESPACE");
        c
    }

    /// Waits until `name` is registered.
    pub fn wait_registered(&self, name: &str, timeout: Duration) {
        let ns = self.ns();
        let start = Instant::now();
        while ns.query(name).ok().flatten().is_none() {
            assert!(start.elapsed() < timeout, "{name} never registered");
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    /// A scratch folder of this network's.
    pub fn scratch(&self, name: &str) -> PathBuf {
        self.install.scratch(name)
    }
}

impl Drop for YarpNet {
    fn drop(&mut self) {
        if let Some(mut c) = self.robot.take() {
            // SIGTERM only: the script stops its yarpdevs and server by PID.
            // SAFETY: kill(2) on our own child, not yet waited for.
            unsafe { libc::kill(c.id() as i32, libc::SIGTERM) };
            let start = Instant::now();
            while c.try_wait().ok().flatten().is_none() && start.elapsed() < Duration::from_secs(20)
            {
                std::thread::sleep(Duration::from_millis(50));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
        self.kill_server();
    }
}

/// A YARP program whose stdout lines arrive on a channel; killed when dropped.
pub struct YarpProc {
    child: Child,
    lines: Receiver<String>,
}

impl YarpProc {
    /// Starts `command` with stdin and stdout piped.
    pub fn start(mut command: Command) -> Self {
        let mut child = command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start a YARP program");
        let out = child.stdout.take().expect("piped");
        let (tx, lines) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Self { child, lines }
    }

    /// Writes a line to the program's stdin.
    pub fn send_line(&mut self, line: &str) {
        use std::io::Write;
        let stdin = self.child.stdin.as_mut().expect("piped");
        writeln!(stdin, "{line}").expect("the program reads its stdin");
        stdin.flush().expect("flush");
    }

    /// The next stdout line that is not one of YARP's log lines.
    pub fn next_data_line(&self, timeout: Duration) -> Option<String> {
        let end = Instant::now() + timeout;
        loop {
            let left = end.checked_duration_since(Instant::now())?;
            let line = self.lines.recv_timeout(left).ok()?;
            if !line.starts_with('[') || line.starts_with("[mat]") || !line.contains('|') {
                return Some(line);
            }
        }
    }
}

impl Drop for YarpProc {
    fn drop(&mut self) {
        // SAFETY: kill(2) on our own child, not yet waited for.
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let start = Instant::now();
        while self.child.try_wait().ok().flatten().is_none()
            && start.elapsed() < Duration::from_secs(3)
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

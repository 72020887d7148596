//! The harness for tests against the real YARP programs: a YARP build unpacked from
//! `../shared/tools/yarp`, a name server or a whole fake iCub (`fake-robot.sh`) on loopback
//! ports of the test's own, and YARP's programs run with the environment they need
//! ([`iolite_yarp::programs`]).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iolite_yarp::NameServer;
use iolite_yarp::programs::{YarpEnv, YarpInstall, free_port_range};

use crate::util::Proc;

/// The YARP releases shipped for tests.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Release {
    /// 3.12.3, what iCub setups run.
    V3,
    /// 4.0 (master ffec1a83).
    V4,
}

impl Release {
    fn tarball(self) -> PathBuf {
        let name = match self {
            Self::V3 => "yarp-3.12.3-fake-robot.tar.gz",
            Self::V4 => "yarp-4.0.0dev-ffec1a83-fake-robot.tar.gz",
        };
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../shared/tools/yarp")
            .join(name)
    }

    /// The bridge's `yarp_version` for this release.
    pub fn number(self) -> u8 {
        match self {
            Self::V3 => 3,
            Self::V4 => 4,
        }
    }
}

/// A YARP network on loopback: a name server, or a fake iCub with its own name server.
/// Everything it started is stopped when it is dropped, and its folder removed.
pub struct YarpNet {
    env: YarpEnv,
    dir: tempfile::TempDir,
    server: Option<Child>,
    robot: Option<Proc>,
}

impl YarpNet {
    /// `release` unpacked into a folder of the test's own, with a free name server port;
    /// panics (the test fails) when the tarball is missing.
    fn new(release: Release) -> Self {
        let tarball = release.tarball();
        assert!(
            tarball.is_file(),
            "{} is missing: the YARP tests need the real YARP builds in ../shared/tools/yarp",
            tarball.display()
        );
        let dir = tempfile::tempdir().expect("a temporary folder");
        let install = YarpInstall::unpack(&tarball, dir.path()).expect("unpack YARP");
        let port = free_port_range(50).expect("a free range of loopback ports");
        let env = YarpEnv::new(install, dir.path(), port).expect("YARP's configuration");
        Self {
            env,
            dir,
            server: None,
            robot: None,
        }
    }

    /// A name server alone.
    pub fn server(release: Release) -> Self {
        let mut net = Self::new(release);
        net.start_server();
        net
    }

    /// A fake iCub (`fake-robot.sh` with `args`, e.g. `--size 640x480`), up and registered.
    pub fn robot(release: Release, args: &[&str]) -> Self {
        let mut net = Self::new(release);
        let run = net.scratch("robot");
        let mut command = Command::new(net.env.install().prefix().join("fake-robot.sh"));
        command
            .args(["-b", &net.env.port().to_string(), "-d"])
            .arg(&run)
            .args(args)
            .stderr(std::fs::File::create(run.join("stderr.txt")).expect("the robot's stderr"));
        let robot = net.robot.insert(Proc::spawn(command));
        let start = Instant::now();
        while !robot
            .next_line(Duration::from_secs(1))
            .is_some_and(|l| l.contains("READY"))
        {
            assert!(
                start.elapsed() < Duration::from_secs(180),
                "the fake robot did not start within {:?}:\n{}",
                start.elapsed(),
                robot_logs(&run)
            );
        }
        net
    }

    /// Starts (or restarts) the name server.
    pub fn start_server(&mut self) {
        let mut command = self.env.server_command();
        command.stdout(Stdio::null()).stderr(Stdio::null());
        let server = self
            .server
            .insert(command.spawn().expect("start yarpserver"));
        self.env
            .wait_for_server(Duration::from_secs(20), || {
                server.try_wait().ok().flatten().is_none()
            })
            .expect("yarpserver answers");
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
        self.env.server_addr()
    }

    /// A client of the name server.
    pub fn ns(&self) -> NameServer {
        self.env.name_server()
    }

    /// A YARP program (`yarp`, `yarpserver`) with the environment it needs.
    pub fn command(&self, program: &str) -> Command {
        self.env.command(program)
    }

    /// `yarp ARGS` running, its data lines readable with [`next_data_line`].
    pub fn yarp(&self, args: &[&str]) -> Proc {
        let mut command = self.command("yarp");
        command.args(args).stderr(Stdio::null());
        Proc::spawn(command)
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
        let p = self.dir.path().join(name);
        std::fs::create_dir_all(&p).expect("scratch folder");
        p
    }
}

impl Drop for YarpNet {
    fn drop(&mut self) {
        // SIGTERM only, with time: the script stops its yarpdevs and server by PID.
        if let Some(mut robot) = self.robot.take() {
            robot.terminate(Duration::from_secs(20));
        }
        self.kill_server();
    }
}

/// The next line a YARP program printed on stdout that is not one of YARP's log lines
/// (`[INFO] |yarp.os.Port|...`).
pub fn next_data_line(program: &Proc, timeout: Duration) -> Option<String> {
    let end = Instant::now() + timeout;
    loop {
        let left = end.checked_duration_since(Instant::now())?;
        let line = program.next_line(left)?;
        if !line.starts_with('[') || line.starts_with("[mat]") || !line.contains('|') {
            return Some(line);
        }
    }
}

/// The fake robot's stderr and the last lines of each of its logs, for a failure message.
fn robot_logs(run: &Path) -> String {
    let mut files = vec![run.join("stderr.txt")];
    if let Ok(dir) = std::fs::read_dir(run.join("logs")) {
        let mut logs: Vec<_> = dir.flatten().map(|e| e.path()).collect();
        logs.sort();
        files.extend(logs);
    }
    files
        .iter()
        .map(|f| {
            let text = std::fs::read_to_string(f).unwrap_or_default();
            let lines: Vec<&str> = text.lines().collect();
            let tail = lines[lines.len().saturating_sub(8)..].join("\n");
            format!("--- {}\n{tail}", f.display())
        })
        .collect::<Vec<_>>()
        .join("\n")
}

//! `iolite bench yarp`: the one-way latency of RGB images through `yarp-bridge` (a YARP
//! output port republished as an iolite port), against YARP to YARP, on a real YARP install.
//!
//! Everything runs on loopback in a temporary folder: a YARP tarball is unpacked there, the
//! C++ sender and receiver of `scripts/bench/` are built there, and a `yarpserver` of the
//! run's own (a free port, its own `YARP_CONFIG_HOME`) serves both runs:
//!
//! 1. Baseline: `yarp_image_sender` → `yarp_image_receiver` (a strict `BufferedPort`, tcp);
//!    the receiver prints its quantiles as a JSON line.
//! 2. Bridge: `yarp_image_sender` → `yarp-bridge` (importing `/bench/img:o`, in a private
//!    iolite domain) → the iolite port `/bench/img:o`, read in this process.
//!
//! Both take the latency as the receive time minus the envelope time the sender stamped
//! right before its write, and skip the first [`WARMUP`] images. Every process started is
//! stopped on the way out, on error paths too, and the private domain is released.

use std::fs;
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail, ensure};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use iolite_ports::{Context, Domain, Image, MessageKind, ModuleName, PixelFormat, Qos, now_stamp};
use iolite_yarp::programs::{YarpEnv, YarpInstall, free_port_range};
use serde_json::json;

use crate::cli::BenchYarpArgs;
use crate::command::process::{ModuleProcess, stop_child};
use crate::command::quantile::{nearest_rank, sorted};

/// Images at the start of a run that are not measured (as the C++ receiver's `--warmup`).
pub const WARMUP: usize = 10;

/// The YARP port the sender writes, and the iolite port the bridge republishes it as.
const PORT: &str = "/bench/img:o";

/// The bridge's module name (prefix of its own ports).
const BRIDGE: &str = "/yarp-bridge";

/// The YARP tarball used without `--yarp`, relative to the current folder.
const DEFAULT_YARP: &str = "../shared/tools/yarp/yarp-3.12.3-fake-robot.tar.gz";

/// Ports checked free above the name server's (YARP hands out PORT+1, PORT+2, ...).
const PORT_RANGE: u16 = 64;

/// Runs the command.
pub fn run(args: &BenchYarpArgs) -> anyhow::Result<ExitCode> {
    let (width, height) = parse_size(&args.size)?;
    ensure!(
        args.frames > WARMUP,
        "--frames must be more than the {WARMUP} warm-up images"
    );
    ensure!(
        args.rate > 0.0 && args.rate.is_finite(),
        "--rate must be positive"
    );
    let scratch = tempfile::Builder::new()
        .prefix("iolite-bench-yarp-")
        .tempdir()
        .context("cannot create a temporary folder")?;
    let install = yarp_install(args.yarp.as_deref(), scratch.path())?;
    let bin = scratch.path().join("bin");
    build_programs(install.prefix(), &bin)?;
    let plan = Plan {
        width,
        height,
        frames: args.frames,
        rate: args.rate,
        version: args.yarp_version,
        quiet: args.json,
    };
    let yarp_env = BenchEnv::new(install, scratch.path())?;
    let server = start_server(&yarp_env)?;
    let baseline = run_baseline(&plan, &yarp_env, &bin)?;
    let bridged = run_bridge(&plan, &yarp_env, &bin)?;
    drop(server);
    report(&plan, &baseline, &bridged);
    Ok(ExitCode::SUCCESS)
}

/// `WIDTHxHEIGHT`.
fn parse_size(spec: &str) -> anyhow::Result<(u32, u32)> {
    let parsed = spec
        .split_once(['x', 'X'])
        .and_then(|(w, h)| Some((w.trim().parse().ok()?, h.trim().parse().ok()?)));
    match parsed {
        Some((w, h)) if w > 0 && h > 0 => Ok((w, h)),
        _ => bail!("--size {spec:?}: expected WIDTHxHEIGHT, e.g. 640x480"),
    }
}

/// What both runs share.
struct Plan {
    width: u32,
    height: u32,
    frames: usize,
    rate: f64,
    version: u8,
    quiet: bool,
}

impl Plan {
    /// The sender's command-line arguments.
    fn sender_args(&self) -> Vec<String> {
        [
            "--name",
            PORT,
            "--width",
            &self.width.to_string(),
            "--height",
            &self.height.to_string(),
            "--count",
            &self.frames.to_string(),
            "--rate",
            &self.rate.to_string(),
            "--wait-for",
            "1",
        ]
        .map(str::to_owned)
        .to_vec()
    }

    /// How long a run may take, connections and start-up included.
    fn run_timeout(&self) -> Duration {
        Duration::from_secs_f64(self.frames as f64 / self.rate + 40.0)
    }

    /// A progress bar over one run's images (hidden with `--json`).
    fn progress(&self, what: &str) -> ProgressBar {
        let bar = ProgressBar::new(self.frames as u64);
        if self.quiet {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        bar.set_style(
            ProgressStyle::with_template("{msg:28} [{bar:30}] {pos}/{len} {elapsed}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
        );
        bar.set_message(what.to_owned());
        bar
    }
}

// ------------------------------------------------------------------------------------------
// The YARP install, the C++ programs, the name server
// ------------------------------------------------------------------------------------------

/// The YARP install: `given` (a prefix, or a tarball unpacked into `scratch`), or the
/// default tarball.
fn yarp_install(given: Option<&Path>, scratch: &Path) -> anyhow::Result<YarpInstall> {
    let path = match given {
        Some(p) => p.to_owned(),
        None => {
            let repo_relative = Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("..")
                .join(DEFAULT_YARP);
            [PathBuf::from(DEFAULT_YARP), repo_relative]
                .into_iter()
                .find(|p| p.is_file())
                .with_context(|| {
                    format!(
                        "no YARP install given and {DEFAULT_YARP} not found: pass --yarp PATH, a YARP \
                         install prefix (with bin/, lib/ and include/) or a YARP .tar.gz such as \
                         yarp-3.12.3-fake-robot.tar.gz"
                    )
                })?
        }
    };
    let install = if path.is_dir() {
        YarpInstall::at(&fs::canonicalize(&path)?)?
    } else if path.is_file() {
        YarpInstall::unpack(&path, &scratch.join("yarp"))?
    } else {
        bail!(
            "--yarp {}: no such file or folder (a YARP prefix or .tar.gz)",
            path.display()
        );
    };
    ensure!(
        install.prefix().join("include/yarp/os/Network.h").is_file(),
        "{} has no include/yarp/os/Network.h: the C++ sender and receiver need YARP's headers",
        install.prefix().display()
    );
    Ok(install)
}

/// `scripts/bench/build-yarp-bench.sh`, from the current folder or the source tree.
fn build_script() -> anyhow::Result<PathBuf> {
    let rel = Path::new("scripts/bench/build-yarp-bench.sh");
    let in_tree = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel);
    [rel.to_owned(), in_tree]
        .into_iter()
        .find(|p| p.is_file())
        .with_context(|| {
            format!(
                "{} not found in the current folder nor in the source tree: run from the iolite repository",
                rel.display()
            )
        })
}

/// Builds `yarp_image_sender` and `yarp_image_receiver` against `yarp` into `out`.
fn build_programs(yarp: &Path, out: &Path) -> anyhow::Result<()> {
    let script = build_script()?;
    let cxx = std::env::var("CXX").unwrap_or_else(|_| "g++".into());
    let found = Command::new(&cxx)
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    ensure!(
        found,
        "the C++ compiler {cxx:?} is missing: install g++ (or set CXX) to build the YARP sender and receiver"
    );
    let built = Command::new("bash")
        .arg(&script)
        .arg(yarp)
        .arg(out)
        .output()
        .with_context(|| format!("cannot run {}", script.display()))?;
    ensure!(
        built.status.success(),
        "{} failed ({}):\n{}{}",
        script.display(),
        built.status,
        String::from_utf8_lossy(&built.stdout),
        String::from_utf8_lossy(&built.stderr)
    );
    Ok(())
}

/// The run's folder and the environment of its YARP programs.
struct BenchEnv {
    yarp: YarpEnv,
    scratch: PathBuf,
}

impl BenchEnv {
    /// A name server port and a `YARP_CONFIG_HOME` of the run's own, under `scratch`.
    fn new(install: YarpInstall, scratch: &Path) -> anyhow::Result<Self> {
        let port = free_port_range(PORT_RANGE)
            .with_context(|| format!("no free range of {PORT_RANGE} TCP ports on 127.0.0.1"))?;
        Ok(Self {
            yarp: YarpEnv::new(install, scratch, port)?,
            scratch: scratch.to_owned(),
        })
    }

    /// A command for `program` with the YARP environment, run in the scratch folder.
    fn command(&self, program: &Path) -> Command {
        let mut cmd = self.yarp.command(program);
        cmd.current_dir(&self.scratch).stdin(Stdio::null());
        cmd
    }

    /// The log file of a process called `name`.
    fn log(&self, name: &str) -> PathBuf {
        self.scratch.join(format!("{name}.log"))
    }
}

/// A process of the run; stopped (SIGTERM, then SIGKILL) when dropped.
struct Guarded {
    name: String,
    log: PathBuf,
    child: Option<Child>,
}

impl Guarded {
    /// Starts `cmd` with stderr (and stdout, unless piped by the caller) into `log`.
    fn spawn(
        name: &str,
        mut cmd: Command,
        log: PathBuf,
        pipe_stdout: bool,
    ) -> anyhow::Result<Self> {
        let file = fs::File::create(&log)?;
        cmd.stderr(file.try_clone()?);
        if pipe_stdout {
            cmd.stdout(Stdio::piped());
        } else {
            cmd.stdout(file);
        }
        let child = cmd
            .spawn()
            .with_context(|| format!("cannot start {name}"))?;
        Ok(Self {
            name: name.to_owned(),
            log,
            child: Some(child),
        })
    }

    /// The exit status if the process has ended.
    fn exited(&mut self) -> Option<ExitStatus> {
        self.child.as_mut()?.try_wait().ok()?
    }

    /// Waits up to `timeout` for the process to end; its status and piped stdout.
    fn finish(&mut self, timeout: Duration) -> anyhow::Result<(ExitStatus, String)> {
        let start = Instant::now();
        let status = loop {
            if let Some(status) = self.exited() {
                break status;
            }
            if start.elapsed() > timeout {
                self.stop();
                bail!(
                    "{} did not end within {timeout:?}{}",
                    self.name,
                    self.log_tail()
                );
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        let mut stdout = String::new();
        if let Some(mut out) = self.child.take().and_then(|mut c| c.stdout.take()) {
            let _ = out.read_to_string(&mut stdout);
        }
        Ok((status, stdout))
    }

    /// The last lines of the process's log, for error messages.
    fn log_tail(&self) -> String {
        let text = fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        let tail = lines[lines.len().saturating_sub(12)..].join("\n");
        if tail.is_empty() {
            String::new()
        } else {
            format!("; its last output:\n{tail}")
        }
    }

    /// SIGTERM, then SIGKILL after two seconds.
    fn stop(&mut self) {
        if let Some(mut child) = self.child.take() {
            stop_child(&mut child, Duration::from_secs(2));
        }
    }
}

impl Drop for Guarded {
    fn drop(&mut self) {
        self.stop();
    }
}

/// Starts `yarpserver` on the run's port and waits until it answers.
fn start_server(env: &BenchEnv) -> anyhow::Result<Guarded> {
    let mut cmd = env.yarp.server_command();
    cmd.current_dir(&env.scratch).stdin(Stdio::null());
    let mut server = Guarded::spawn("yarpserver", cmd, env.log("yarpserver"), false)?;
    let up = env
        .yarp
        .wait_for_server(Duration::from_secs(20), || server.exited().is_none());
    if let Err(e) = up {
        bail!("{e}{}", server.log_tail());
    }
    Ok(server)
}

// ------------------------------------------------------------------------------------------
// The two runs
// ------------------------------------------------------------------------------------------

/// One run's latencies, microseconds.
struct Latency {
    count: usize,
    p50: f64,
    p90: f64,
    p99: f64,
    max: f64,
    /// Images sent but not received.
    lost: usize,
}

impl Latency {
    /// Nearest-rank quantiles of `samples`.
    fn of(samples: &[f64]) -> Self {
        let v = sorted(samples);
        Self {
            count: v.len(),
            p50: nearest_rank(&v, 0.5),
            p90: nearest_rank(&v, 0.9),
            p99: nearest_rank(&v, 0.99),
            max: v.last().copied().unwrap_or(f64::NAN),
            lost: 0,
        }
    }
}

/// Starts the sender.
fn start_sender(plan: &Plan, env: &BenchEnv, bin: &Path, run: &str) -> anyhow::Result<Guarded> {
    let mut cmd = env.command(&bin.join("yarp_image_sender"));
    cmd.args(plan.sender_args());
    Guarded::spawn(
        "yarp_image_sender",
        cmd,
        env.log(&format!("sender-{run}")),
        false,
    )
}

/// YARP to YARP: the C++ receiver's own quantiles.
fn run_baseline(plan: &Plan, env: &BenchEnv, bin: &Path) -> anyhow::Result<Latency> {
    let mut cmd = env.command(&bin.join("yarp_image_receiver"));
    let timeout = plan.run_timeout();
    cmd.args(["--name", "/bench/img:i", "--from", PORT])
        .args(["--count", &plan.frames.to_string()])
        .args(["--warmup", &WARMUP.to_string()])
        .args(["--width", &plan.width.to_string()])
        .args(["--height", &plan.height.to_string()])
        .args(["--timeout", &format!("{}", timeout.as_secs())]);
    let mut receiver = Guarded::spawn("yarp_image_receiver", cmd, env.log("receiver"), true)?;
    let mut sender = start_sender(plan, env, bin, "baseline")?;
    let bar = plan.progress("YARP -> YARP");
    let period = Duration::from_secs_f64(1.0 / plan.rate);
    let start = Instant::now();
    while receiver.exited().is_none() && start.elapsed() < timeout {
        // The receiver reports only at the end: show the sender's schedule.
        let due = start.elapsed().as_secs_f64() / period.as_secs_f64();
        bar.set_position((due as u64).min(plan.frames as u64));
        std::thread::sleep(Duration::from_millis(100));
    }
    bar.finish_and_clear();
    let (status, stdout) = receiver.finish(Duration::from_secs(5))?;
    let sent = sender.finish(Duration::from_secs(10));
    let line = stdout
        .lines()
        .rev()
        .find(|l| l.trim_start().starts_with('{'));
    let Some(line) = line.filter(|_| status.success()) else {
        let why = match &sent {
            Ok((s, _)) if !s.success() => format!(" (the sender: {s}{})", sender.log_tail()),
            _ => String::new(),
        };
        bail!(
            "yarp_image_receiver failed ({status}){}{why}",
            receiver.log_tail()
        );
    };
    let v: serde_json::Value = serde_json::from_str(line)
        .with_context(|| format!("yarp_image_receiver printed {line:?}, not JSON"))?;
    let num = |k: &str| {
        v.get(k)
            .and_then(serde_json::Value::as_f64)
            .unwrap_or(f64::NAN)
    };
    ensure!(
        num("width") == f64::from(plan.width) && num("height") == f64::from(plan.height),
        "yarp_image_receiver got {}x{} images, expected {}x{}",
        num("width"),
        num("height"),
        plan.width,
        plan.height
    );
    Ok(Latency {
        count: num("count") as usize,
        p50: num("p50_us"),
        p90: num("p90_us"),
        p99: num("p99_us"),
        max: num("max_us"),
        lost: plan.frames.saturating_sub(num("count") as usize + WARMUP),
    })
}

/// Through the bridge, in a private iolite domain released at the end.
fn run_bridge(plan: &Plan, env: &BenchEnv, bin: &Path) -> anyhow::Result<Latency> {
    let domain = Domain::named(&format!("benchyarp{}", std::process::id()))?;
    let result = bridge_in(&domain, plan, env, bin);
    // SAFETY: the domain is private to this run (named after this process id); the bridge
    // has been stopped and every port and node of this process is dropped.
    let stale = unsafe { domain.release() };
    if stale > 0 {
        log::info!("removed the resources of {stale} stopped process(es)");
    }
    result
}

fn bridge_in(domain: &Domain, plan: &Plan, env: &BenchEnv, bin: &Path) -> anyhow::Result<Latency> {
    let ctx = Context::new(
        ModuleName::new(&format!("/iolite/benchyarp{}", std::process::id()))?,
        domain.clone(),
    )?;
    // This reader creates the port, with room for a queue that never has to drop a frame.
    let qos = Qos {
        max_depth: 16,
        ..Qos::for_kind(MessageKind::Image)
    };
    let images = ctx.subscriber::<Image>(PORT)?.qos(qos).depth(16).create()?;

    let settings = env.scratch.join("bridge.ron");
    fs::write(
        &settings,
        format!(
            "(yarp_server: Some(\"{}\"), yarp_version: {}, import: [\"{PORT}\"])\n",
            env.yarp.server_addr(),
            plan.version
        ),
    )?;
    let mut bridge = ModuleProcess::new(
        "yarp-bridge",
        vec![
            "--name".into(),
            BRIDGE.into(),
            "--from".into(),
            settings.to_string_lossy().into_owned(),
        ],
    )?;
    bridge.spawn(domain)?;
    let rpc = format!("{BRIDGE}/rpc");
    if !bridge.wait_for_ports(&ctx, domain, &[rpc], Duration::from_secs(20))? {
        bail!("yarp-bridge did not start: {}", bridge.state);
    }

    // The sender waits (--wait-for 1) until the bridge has connected its input to it.
    let mut sender = start_sender(plan, env, bin, "bridge")?;
    let bar = plan.progress("YARP -> yarp-bridge -> iolite");
    let frame_len =
        plan.width as usize * plan.height as usize * PixelFormat::Rgb8.bytes_per_pixel();
    let mut samples = Vec::with_capacity(plan.frames);
    let mut received = 0usize;
    let mut bad_size = 0usize;
    let last = plan.frames as u64 - 1;
    let start = Instant::now();
    let mut sender_done: Option<Instant> = None;
    loop {
        if let Some(m) = images.receive(Some(Duration::from_millis(100)))? {
            let latency_us = (now_stamp() - m.envelope().stamp) * 1e6;
            received += 1;
            bar.inc(1);
            let h = m.header();
            if h.width != plan.width || h.height != plan.height || m.payload().len() != frame_len {
                bad_size += 1;
            }
            // The sender numbers its images from 0: skip the same warm-up images as the
            // C++ receiver, by number, so a lost first image shifts nothing.
            let seq = m.envelope().seq;
            if seq >= WARMUP as u64 {
                samples.push(latency_us);
            }
            if seq >= last {
                break;
            }
            continue;
        }
        if let Some(status) = bridge.exited() {
            bail!("yarp-bridge ended during the run ({status})");
        }
        if sender_done.is_none()
            && let Some(status) = sender.exited()
        {
            ensure!(
                status.success(),
                "yarp_image_sender failed ({status}){}",
                sender.log_tail()
            );
            sender_done = Some(Instant::now());
        }
        if sender_done.is_some_and(|t| t.elapsed() > Duration::from_secs(3)) {
            break;
        }
        if start.elapsed() > plan.run_timeout() {
            bail!(
                "timed out: the bridge delivered {received} of {} images{}",
                plan.frames,
                sender.log_tail()
            );
        }
    }
    bar.finish_and_clear();
    let _ = sender.finish(Duration::from_secs(10));
    bridge.stop(Duration::from_secs(3));
    ensure!(
        received > 0 && !samples.is_empty(),
        "the bridge delivered {received} of {} images",
        plan.frames
    );
    ensure!(
        bad_size == 0,
        "{bad_size} image(s) through the bridge were not {}x{} RGB",
        plan.width,
        plan.height
    );
    let mut latency = Latency::of(&samples);
    latency.lost = plan.frames - received.min(plan.frames);
    Ok(latency)
}

// ------------------------------------------------------------------------------------------
// Report
// ------------------------------------------------------------------------------------------

/// The table, the notes and the JSON line.
fn report(plan: &Plan, yarp: &Latency, bridge: &Latency) {
    let overhead = (bridge.p50 - yarp.p50) / yarp.p50 * 100.0;
    let size = format!("{}x{}", plan.width, plan.height);
    if !plan.quiet {
        println!(
            "one-way latency of {size} RGB images at {} Hz, {} sent, first {WARMUP} not measured, YARP {}",
            plan.rate, plan.frames, plan.version
        );
        println!();
        println!("| path | measured | lost | p50 µs | p90 µs | p99 µs | max µs |");
        println!("|---|---|---|---|---|---|---|");
        let row = |name: &str, l: &Latency| {
            println!(
                "| {name} | {} | {} | {:.0} | {:.0} | {:.0} | {:.0} |",
                l.count, l.lost, l.p50, l.p90, l.p99, l.max
            );
        };
        row("YARP -> YARP (C++ BufferedPort, tcp)", yarp);
        row("YARP -> yarp-bridge -> iolite port", bridge);
        println!();
        println!("bridge overhead at p50: {overhead:+.1} %");
        println!();
        println!(
            "notes: latency = receive time - the envelope time the sender stamped right before \
             its write (same host clock). The envelope time travels as text (\"D seq time\") \
             and has about 10 µs resolution, so differences under ~10 µs are noise. Quantiles \
             by nearest rank."
        );
    }
    println!(
        "{}",
        json!({
            "size": size,
            "frames": plan.frames,
            "yarp_version": plan.version,
            "bridge_p50_us": bridge.p50,
            "bridge_p90_us": bridge.p90,
            "bridge_p99_us": bridge.p99,
            "yarp_p50_us": yarp.p50,
            "yarp_p90_us": yarp.p90,
            "yarp_p99_us": yarp.p99,
            "overhead_p50_pct": (overhead * 10.0).round() / 10.0,
        })
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("640x480").unwrap(), (640, 480));
        assert_eq!(parse_size("320X240").unwrap(), (320, 240));
        assert!(parse_size("640").is_err());
        assert!(parse_size("0x480").is_err());
    }
}

//! `iolite bench bridge`: stereo frames from one iolite domain to another through two
//! `zenoh-bridge` processes on loopback, against a plain TCP copy of the same bytes, in one
//! run.
//!
//! The frames are a shipped scene (`isolated`) rendered at 320x240 and 640x480, left and
//! right RGB, so PNG and JPEG see camera-like content. Host A's bridge exports one port per
//! size and compression (`none`, `png`, `jpeg:90`); host B's imports them all. This process
//! writes into domain A from a thread of its own and reads domain B:
//!
//! 1. **Latency**: `--frames` frames at `--rate` Hz (the first [`WARMUP`] not measured),
//!    receive time minus the stamp written into the envelope right before publishing; the
//!    bridges carry the envelope unchanged, which the run checks.
//! 2. **Throughput**: frames written back to back for `--flood` seconds; frames a second
//!    delivered to domain B. The bridge drops what it cannot carry (iolite ports keep the
//!    newest), so this is the rate a reader gets, not the rate written.
//!
//! The TCP copy is one loopback connection in this process, a 32-byte header then the
//! payload (`iolite bench ports`' TCP transport), on the same schedule. Where the bridge's
//! time goes: encoding and decoding each frame are timed alone (the `wire` format), and
//! "zenoh alone" sends the bridge's raw frames between two zenoh sessions of this process,
//! one frame at a time, no iolite port on either side; the rest is the two local hops and
//! their copies.

use std::fs;
use std::net::{Ipv4Addr, TcpListener, TcpStream};
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail, ensure};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use iolite_ports::{
    Context, Domain, ImageInfo, MessageKind, ModuleName, PixelFormat, PortName, PublisherBuilder,
    Qos, Stereo, StereoHeader,
};
use iolite_sim::{Scene, World, render_stereo};
use iolite_zenoh_bridge::wire::{self, Compression};
use serde_json::json;

use crate::cli::BenchBridgeArgs;
use crate::command::bench_ports::{FrameSink, FrameSource, TcpSink, TcpSource, mark, now_ns};
use crate::command::process::ModuleProcess;
use crate::command::quantile::{nearest_rank, sorted};

/// Frames at the start of the latency phase that are not measured.
pub const WARMUP: u64 = 10;

/// Sequence flag of the frames sent until the first one crosses (discovery, connection).
const PROBE: u64 = 1 << 62;
/// Sequence flag of the throughput phase.
const FLOOD: u64 = 1 << 61;

const SIZES: [(u32, u32); 2] = [(320, 240), (640, 480)];
const CODECS: [&str; 3] = ["none", "png", "jpeg:90"];

/// The target: the bridge's median latency within this factor of the TCP copy's
/// (uncompressed 640x480).
const TARGET_RATIO: f64 = 3.0;

/// One size and compression.
#[derive(Debug, Clone)]
struct Case {
    width: u32,
    height: u32,
    codec: &'static str,
}

impl Case {
    fn size(&self) -> String {
        format!("{}x{}", self.width, self.height)
    }

    /// Whether the case's frames must come back bit for bit.
    fn lossless(&self) -> bool {
        !matches!(Compression::parse(self.codec), Ok(Compression::Jpeg(_)))
    }

    fn port(&self) -> String {
        let codec = self.codec.split(':').next().unwrap_or(self.codec);
        format!("/bench/{}/{codec}:o", self.size())
    }
}

/// What one transport measured for one case.
#[derive(Debug, Clone, Default)]
struct Measured {
    latency_us: Vec<f64>,
    flood_fps: f64,
    lost: usize,
}

/// Runs the command.
pub fn run(args: &BenchBridgeArgs) -> anyhow::Result<ExitCode> {
    ensure!(
        args.frames as u64 > WARMUP,
        "--frames must be more than the {WARMUP} warm-up frames"
    );
    ensure!(
        args.rate > 0.0 && args.rate.is_finite(),
        "--rate must be positive"
    );
    ensure!(
        args.flood > 0.0 && args.flood.is_finite(),
        "--flood must be positive"
    );
    let cases: Vec<Case> = SIZES
        .iter()
        .flat_map(|&(width, height)| {
            CODECS.iter().map(move |&codec| Case {
                width,
                height,
                codec,
            })
        })
        .collect();
    let frames: Vec<(StereoHeader, Vec<u8>)> = SIZES
        .iter()
        .map(|&(w, h)| stereo_frame(w, h))
        .collect::<anyhow::Result<_>>()?;

    let scratch = tempfile::Builder::new()
        .prefix("iolite-bench-bridge-")
        .tempdir()
        .context("cannot create a temporary folder")?;
    let pid = std::process::id();
    let (domain_a, domain_b) = (
        Domain::named(&format!("bbra{pid}"))?,
        Domain::named(&format!("bbrb{pid}"))?,
    );
    let result = (|| {
        let mut bridges = Bridges::start(
            &domain_a,
            &domain_b,
            scratch.path(),
            &cases,
            &args.zenoh_config,
        )?;
        let bar = progress(args, (cases.len() + SIZES.len()) as u64);
        let mut bridged = Vec::new();
        for c in &cases {
            bar.set_message(format!("bridge {} {}", c.size(), c.codec));
            bridged.push(measure_bridge(
                &domain_a,
                &domain_b,
                c,
                frame_for(&frames, c),
                args,
            )?);
            bridges.check()?;
            bar.inc(1);
        }
        let (mut tcp, mut alone) = (Vec::new(), Vec::new());
        for &(w, h) in &SIZES {
            let c = Case {
                width: w,
                height: h,
                codec: "none",
            };
            bar.set_message(format!("zenoh alone {w}x{h}"));
            alone.push(measure_zenoh(frame_for(&frames, &c), args)?);
            bar.set_message(format!("tcp {w}x{h}"));
            tcp.push(measure_tcp(&frame_for(&frames, &c).1, args)?);
            bar.inc(1);
        }
        bar.finish_and_clear();
        Ok::<_, anyhow::Error>((bridged, tcp, alone))
    })();
    for d in [&domain_a, &domain_b] {
        // SAFETY: the domains are private to this run (named after this process id); the
        // bridges are stopped and every port and node of this process is dropped.
        unsafe { d.release() };
    }
    let (bridged, tcp, alone) = result?;
    report(&cases, &bridged, &tcp, &alone, &frames, args);
    Ok(ExitCode::SUCCESS)
}

/// The rendered frame of `case`'s size.
fn frame_for<'f>(
    frames: &'f [(StereoHeader, Vec<u8>)],
    case: &Case,
) -> &'f (StereoHeader, Vec<u8>) {
    let i = SIZES
        .iter()
        .position(|s| *s == (case.width, case.height))
        .unwrap_or(0);
    &frames[i]
}

fn progress(args: &BenchBridgeArgs, len: u64) -> ProgressBar {
    let bar = ProgressBar::new(len);
    if args.json {
        bar.set_draw_target(ProgressDrawTarget::hidden());
    }
    bar.set_style(
        ProgressStyle::with_template("{msg:24} [{bar:30}] {pos}/{len} {elapsed}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    bar
}

/// Frame 0 of the shipped `isolated` scene at `w` x `h`: its stereo header and both images.
fn stereo_frame(w: u32, h: u32) -> anyhow::Result<(StereoHeader, Vec<u8>)> {
    let path = crate::command::sim::scene_path(Path::new("isolated"));
    let mut scene = Scene::from_file(&path)?;
    scene.image.width = w;
    scene.image.height = h;
    let world = World::new(scene, path.parent().unwrap_or(Path::new(".")))?;
    let f = render_stereo(&world, 0)?;
    let info = ImageInfo::packed(w, h, PixelFormat::Rgb8, 0.0);
    let header = StereoHeader {
        left: info,
        right: info,
        head: f.head_deg,
        torso: f.torso_deg,
        ..Default::default()
    };
    let mut pixels = f.left.rgb;
    pixels.extend_from_slice(&f.right.rgb);
    ensure!(
        pixels.len() == 2 * info.byte_len(),
        "the renderer gave {} bytes for two {w}x{h} images",
        pixels.len()
    );
    Ok((header, pixels))
}

/// The two bridges, stopped when dropped.
struct Bridges {
    a: ModuleProcess,
    b: ModuleProcess,
}

impl Bridges {
    fn start(
        a: &Domain,
        b: &Domain,
        dir: &Path,
        cases: &[Case],
        zenoh_config: &[String],
    ) -> anyhow::Result<Self> {
        let extra: Vec<String> = zenoh_config_map(zenoh_config)?
            .iter()
            .map(|(k, v)| format!("{k:?}: {v:?}"))
            .collect();
        let extra = format!("zenoh_config: {{{}}}", extra.join(", "));
        let port = TcpListener::bind((Ipv4Addr::LOCALHOST, 0))?
            .local_addr()?
            .port();
        let exports: Vec<String> = cases
            .iter()
            .map(|c| format!("(port: \"{}\", compression: \"{}\")", c.port(), c.codec))
            .collect();
        let imports: Vec<String> = cases.iter().map(|c| format!("\"{}\"", c.port())).collect();
        let write = |name: &str, text: String| -> anyhow::Result<String> {
            let path = dir.join(name);
            fs::write(&path, text)?;
            Ok(path.to_string_lossy().into_owned())
        };
        let file_a = write(
            "a.ron",
            format!(
                "(listen: [\"tcp/127.0.0.1:{port}\"], key_prefix: \"bench{}\", export: [{}], {extra})",
                std::process::id(),
                exports.join(", ")
            ),
        )?;
        let file_b = write(
            "b.ron",
            format!(
                "(connect: [\"tcp/127.0.0.1:{port}\"], key_prefix: \"bench{}\", import: [{}], {extra})",
                std::process::id(),
                imports.join(", ")
            ),
        )?;
        let start = |domain: &Domain, name: &str, file: String| -> anyhow::Result<ModuleProcess> {
            let mut p = ModuleProcess::new(
                "zenoh-bridge",
                vec!["--name".into(), name.into(), "--from".into(), file],
            )?;
            p.spawn(domain)?;
            let ctx = Context::new(ModuleName::new(&format!("{name}/bench"))?, domain.clone())?;
            if !p.wait_for_ports(
                &ctx,
                domain,
                &[format!("{name}/rpc")],
                Duration::from_secs(20),
            )? {
                bail!("zenoh-bridge {name}: {}", p.state);
            }
            Ok(p)
        };
        Ok(Self {
            a: start(a, "/bench-bridge-a", file_a)?,
            b: start(b, "/bench-bridge-b", file_b)?,
        })
    }

    /// Fails when a bridge died.
    fn check(&mut self) -> anyhow::Result<()> {
        for (side, p) in [("A", &mut self.a), ("B", &mut self.b)] {
            if let Some(status) = p.exited() {
                bail!("host {side}'s zenoh-bridge exited ({status})");
            }
        }
        Ok(())
    }
}

fn stamp_now() -> f64 {
    now_ns() as f64 * 1e-9
}

/// One case through the bridges.
fn measure_bridge(
    a: &Domain,
    b: &Domain,
    case: &Case,
    (header, pixels): &(StereoHeader, Vec<u8>),
    args: &BenchBridgeArgs,
) -> anyhow::Result<Measured> {
    let node = b.node("bench-bridge-reader")?;
    let name = PortName::new(&case.port())?;
    let qos = Qos {
        max_depth: 16,
        ..Qos::for_kind(MessageKind::Stereo)
    };
    let reader = iolite_ports::SubscriberBuilder::<Stereo>::new(&node, name.clone())
        .qos(qos)
        .depth(16)
        .create()?;
    let connected = Arc::new(AtomicBool::new(false));
    let done = Arc::new(AtomicBool::new(false));
    let sender = {
        let (a, header, pixels) = (a.clone(), *header, pixels.clone());
        let (connected, done) = (connected.clone(), done.clone());
        let (frames, rate, flood) = (args.frames as u64, args.rate, args.flood);
        std::thread::spawn(move || -> anyhow::Result<()> {
            let node = a.node("bench-bridge-writer")?;
            let writer = PublisherBuilder::<Stereo>::new(&node, name)
                .initial_len(pixels.len())
                .create()?;
            let send = |seq: u64| -> anyhow::Result<()> {
                let mut h = header;
                h.envelope.seq = seq;
                h.envelope.stamp = stamp_now();
                writer.publish(h, &pixels)?;
                Ok(())
            };
            let start = Instant::now();
            let mut k = 0;
            while !connected.load(Ordering::Acquire) {
                ensure!(
                    start.elapsed() < Duration::from_secs(30),
                    "no frame crossed the bridges within 30 s"
                );
                send(PROBE | k)?;
                k += 1;
                std::thread::sleep(Duration::from_millis(50));
            }
            std::thread::sleep(Duration::from_millis(200));
            let period = Duration::from_secs_f64(1.0 / rate);
            let t0 = Instant::now();
            for seq in 0..frames {
                let due = t0 + period.mul_f64(seq as f64);
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
                send(seq)?;
            }
            std::thread::sleep(Duration::from_millis(300));
            let t1 = Instant::now();
            let mut k = 0;
            while t1.elapsed().as_secs_f64() < flood {
                send(FLOOD | k)?;
                k += 1;
            }
            done.store(true, Ordering::Release);
            Ok(())
        })
    };
    let mut out = Measured::default();
    let mut seen = 0;
    let mut flood_times = Vec::new();
    let mut quiet_since: Option<Instant> = None;
    loop {
        match reader.receive(Some(Duration::from_millis(50)))? {
            Some(m) => {
                let at = stamp_now();
                quiet_since = None;
                let env = m.envelope();
                let mut expected = *header;
                expected.envelope = env;
                ensure!(
                    *m.header() == expected && m.payload().len() == pixels.len(),
                    "{}: the header or size changed across the bridges",
                    case.port()
                );
                // Every frame's pixels are checked but the throughput phase's, where the
                // comparison would slow the reader it measures.
                if env.seq & FLOOD == 0 && case.lossless() {
                    ensure!(
                        m.payload() == &pixels[..],
                        "{}: lossless frames changed across the bridges",
                        case.port()
                    );
                }
                if env.seq & PROBE != 0 {
                    connected.store(true, Ordering::Release);
                } else if env.seq & FLOOD != 0 {
                    flood_times.push(at);
                } else {
                    seen += 1;
                    if env.seq >= WARMUP {
                        out.latency_us.push((at - env.stamp) * 1e6);
                    }
                }
            }
            None if done.load(Ordering::Acquire) || sender.is_finished() => {
                let since = *quiet_since.get_or_insert_with(Instant::now);
                if since.elapsed() > Duration::from_secs(1) {
                    break;
                }
            }
            None => {}
        }
    }
    sender
        .join()
        .map_err(|_| anyhow::anyhow!("the sender thread panicked"))??;
    out.lost = args.frames.saturating_sub(seen);
    out.flood_fps = rate_of(&flood_times);
    Ok(out)
}

/// Frames a second over a list of arrival times (seconds).
fn rate_of(times: &[f64]) -> f64 {
    match (times.first(), times.last()) {
        (Some(a), Some(b)) if b > a => (times.len() - 1) as f64 / (b - a),
        _ => 0.0,
    }
}

/// The bridge's frames between two zenoh sessions of this process on loopback, no iolite
/// port on either side: what zenoh alone costs.
fn measure_zenoh(
    (header, pixels): &(StereoHeader, Vec<u8>),
    args: &BenchBridgeArgs,
) -> anyhow::Result<Measured> {
    use zenoh::Wait;
    let port = TcpListener::bind((Ipv4Addr::LOCALHOST, 0))?
        .local_addr()?
        .port();
    let open = |listen: bool| -> anyhow::Result<zenoh::Session> {
        let endpoint = vec![format!("tcp/127.0.0.1:{port}")];
        let settings = iolite_zenoh_bridge::ZenohBridgeSettings {
            listen: if listen { endpoint.clone() } else { Vec::new() },
            connect: if listen { Vec::new() } else { endpoint },
            zenoh_config: zenoh_config_map(&args.zenoh_config)?,
            ..Default::default()
        };
        let config = settings.zenoh_config().map_err(anyhow::Error::msg)?;
        zenoh::open(config)
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh: {e}"))
    };
    let (a, b) = (open(true)?, open(false)?);
    let key = format!("benchzenoh{}/stereo", std::process::id());
    let samples = b
        .declare_subscriber(key.clone())
        .with(zenoh::handlers::FifoChannel::new(64))
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh subscriber: {e}"))?;
    let publisher = a
        .declare_publisher(key)
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(|e| anyhow::anyhow!("zenoh publisher: {e}"))?;
    let send = |seq: u64| -> anyhow::Result<()> {
        let mut h = *header;
        h.envelope.seq = seq;
        h.envelope.stamp = stamp_now();
        let mut frame = Vec::with_capacity(pixels.len() + 256);
        wire::encode::<Stereo>(&h, pixels, Compression::None, &mut frame)?;
        publisher
            .put(frame)
            .wait()
            .map_err(|e| anyhow::anyhow!("zenoh put: {e}"))
    };
    // The envelope of a received frame, and when it was held.
    let next = |timeout: Duration| -> anyhow::Result<Option<(u64, f64, f64)>> {
        let Some(s) = samples
            .recv_timeout(timeout)
            .map_err(|e| anyhow::anyhow!("zenoh: {e}"))?
        else {
            return Ok(None);
        };
        let bytes = s.payload().to_bytes();
        let frame = wire::decode(&bytes)?;
        let h: StereoHeader = bytemuck::pod_read_unaligned(frame.header);
        ensure!(
            frame.payload.len() == pixels.len(),
            "zenoh changed a frame's size"
        );
        Ok(Some((h.envelope.seq, h.envelope.stamp, stamp_now())))
    };
    let start = Instant::now();
    let mut k = 0;
    loop {
        ensure!(
            start.elapsed() < Duration::from_secs(30),
            "no frame crossed between the zenoh sessions within 30 s"
        );
        send(PROBE | k)?;
        k += 1;
        if next(Duration::from_millis(50))?.is_some() {
            break;
        }
    }
    while next(Duration::from_millis(200))?.is_some() {}
    let mut out = Measured::default();
    let period = Duration::from_secs_f64(1.0 / args.rate);
    for seq in 0..args.frames as u64 {
        let due = Instant::now() + period;
        send(seq)?;
        match next(Duration::from_secs(5))? {
            Some((s, stamp, at)) if s == seq => {
                if seq >= WARMUP {
                    out.latency_us.push((at - stamp) * 1e6);
                }
            }
            _ => out.lost += 1,
        }
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
    }
    let arrivals = std::thread::scope(|scope| -> anyhow::Result<Vec<f64>> {
        let reader = scope.spawn(|| {
            let mut times = Vec::new();
            while let Ok(Some(_)) = next(Duration::from_secs(1)) {
                times.push(stamp_now());
            }
            times
        });
        let t1 = Instant::now();
        let mut k = 0;
        while t1.elapsed().as_secs_f64() < args.flood {
            send(FLOOD | k)?;
            k += 1;
        }
        reader
            .join()
            .map_err(|_| anyhow::anyhow!("the zenoh reader thread panicked"))
    })?;
    out.flood_fps = rate_of(&arrivals);
    drop((publisher, samples));
    let _ = a.close().wait();
    let _ = b.close().wait();
    Ok(out)
}

/// `--zenoh-config PATH=JSON5` pairs as a map.
fn zenoh_config_map(
    pairs: &[String],
) -> anyhow::Result<std::collections::BTreeMap<String, String>> {
    pairs
        .iter()
        .map(|kv| match kv.split_once('=') {
            Some((k, v)) => Ok((k.to_owned(), v.to_owned())),
            None => bail!("--zenoh-config {kv:?}: expected PATH=JSON5"),
        })
        .collect()
}

/// The same bytes over one loopback TCP connection.
fn measure_tcp(pixels: &[u8], args: &BenchBridgeArgs) -> anyhow::Result<Measured> {
    let listener = TcpListener::bind((Ipv4Addr::LOCALHOST, 0))?;
    let addr = listener.local_addr()?;
    let len = pixels.len();
    let total = args.frames as u64;
    let reader = std::thread::spawn(
        move || -> anyhow::Result<Vec<crate::command::bench_ports::Got>> {
            let (stream, _) = listener.accept()?;
            stream.set_nodelay(true)?;
            let mut source = TcpSource {
                stream,
                buf: vec![0; len],
            };
            let mut got = Vec::new();
            loop {
                match source.next(Duration::from_secs(5)) {
                    Ok(Some(g)) => got.push(g),
                    Ok(None) => {}
                    Err(_) if !got.is_empty() => return Ok(got),
                    Err(e) => return Err(e),
                }
            }
        },
    );
    let stream = TcpStream::connect(addr)?;
    stream.set_nodelay(true)?;
    let mut sink = TcpSink { stream };
    let mut frame = pixels.to_vec();
    let period = Duration::from_secs_f64(1.0 / args.rate);
    let t0 = Instant::now();
    for seq in 0..total {
        let due = t0 + period.mul_f64(seq as f64);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        mark(&mut frame, seq);
        sink.send(seq, &frame)?;
    }
    let t1 = Instant::now();
    let mut k = 0;
    while t1.elapsed().as_secs_f64() < args.flood {
        mark(&mut frame, FLOOD | k);
        sink.send(FLOOD | k, &frame)?;
        k += 1;
    }
    drop(sink);
    let got = reader
        .join()
        .map_err(|_| anyhow::anyhow!("the TCP reader panicked"))??;
    let latency_us = got
        .iter()
        .filter(|g| g.seq & FLOOD == 0 && g.seq >= WARMUP)
        .map(|g| (g.recv_ns - g.stamp_ns) as f64 * 1e-3)
        .collect();
    let flood: Vec<f64> = got
        .iter()
        .filter(|g| g.seq & FLOOD != 0)
        .map(|g| g.recv_ns as f64 * 1e-9)
        .collect();
    Ok(Measured {
        latency_us,
        flood_fps: rate_of(&flood),
        lost: (total as usize).saturating_sub(got.iter().filter(|g| g.seq & FLOOD == 0).count()),
    })
}

/// Median microseconds to encode and to decode one frame of `case`, and the frame's bytes.
fn codec_cost(case: &Case, (header, pixels): &(StereoHeader, Vec<u8>)) -> (f64, f64, usize) {
    let compression = Compression::parse(case.codec).unwrap_or(Compression::None);
    let mut frame = Vec::new();
    let (mut enc, mut dec) = (Vec::new(), Vec::new());
    for _ in 0..9 {
        let t = Instant::now();
        let encoded = wire::encode::<Stereo>(header, pixels, compression, &mut frame);
        enc.push(t.elapsed().as_secs_f64() * 1e6);
        let t = Instant::now();
        let decoded = wire::decode(&frame).map(|d| d.payload.len());
        dec.push(t.elapsed().as_secs_f64() * 1e6);
        if encoded.is_err() || decoded.is_err() {
            return (f64::NAN, f64::NAN, 0);
        }
    }
    (
        nearest_rank(&sorted(&enc), 0.5),
        nearest_rank(&sorted(&dec), 0.5),
        frame.len(),
    )
}

/// The table rows (printed unless `--json`) and JSON objects of a baseline, one per size;
/// `overhead` is its bytes per frame beyond the pixels.
fn baseline_rows(
    label: &str,
    overhead: u32,
    results: &[Measured],
    args: &BenchBridgeArgs,
) -> Vec<serde_json::Value> {
    let q = |m: &Measured, p: f64| nearest_rank(&sorted(&m.latency_us), p);
    SIZES
        .iter()
        .zip(results)
        .map(|(&(w, h), m)| {
            let max = sorted(&m.latency_us).last().copied().unwrap_or(f64::NAN);
            if !args.json {
                println!(
                    "{:<9} {:<12} {:>11} {:>9.0} {:>9.0} {:>9.0} {:>8.1} {:>10} {:>10} {:>5}",
                    format!("{w}x{h}"),
                    label,
                    2 * w * h * 3 + overhead,
                    q(m, 0.5),
                    q(m, 0.99),
                    max,
                    m.flood_fps,
                    "-",
                    "-",
                    m.lost
                );
            }
            json!({
                "size": format!("{w}x{h}"), "p50_us": q(m, 0.5), "p99_us": q(m, 0.99),
                "max_us": max, "flood_fps": m.flood_fps, "lost": m.lost,
            })
        })
        .collect()
}

fn report(
    cases: &[Case],
    bridged: &[Measured],
    tcp: &[Measured],
    alone: &[Measured],
    frames: &[(StereoHeader, Vec<u8>)],
    args: &BenchBridgeArgs,
) {
    let q = |m: &Measured, p: f64| nearest_rank(&sorted(&m.latency_us), p);
    let mut rows = Vec::new();
    if !args.json {
        println!(
            "{} frames at {} Hz per case ({} measured), then {} s back to back; two zenoh-bridge processes on loopback",
            args.frames,
            args.rate,
            args.frames as u64 - WARMUP,
            args.flood
        );
        println!(
            "{:<9} {:<12} {:>11} {:>9} {:>9} {:>9} {:>8} {:>10} {:>10} {:>5}",
            "size",
            "transport",
            "wire bytes",
            "p50 us",
            "p99 us",
            "max us",
            "fps",
            "encode us",
            "decode us",
            "lost"
        );
    }
    for (c, m) in cases.iter().zip(bridged) {
        let (enc, dec, bytes) = codec_cost(c, frame_for(frames, c));
        let max = sorted(&m.latency_us).last().copied().unwrap_or(f64::NAN);
        if !args.json {
            println!(
                "{:<9} {:<12} {:>11} {:>9.0} {:>9.0} {:>9.0} {:>8.1} {:>10.0} {:>10.0} {:>5}",
                c.size(),
                format!("bridge {}", c.codec),
                bytes,
                q(m, 0.5),
                q(m, 0.99),
                max,
                m.flood_fps,
                enc,
                dec,
                m.lost
            );
        }
        rows.push(json!({
            "size": c.size(), "compression": c.codec, "wire_bytes": bytes,
            "p50_us": q(m, 0.5), "p99_us": q(m, 0.99), "max_us": max, "flood_fps": m.flood_fps,
            "encode_us": enc, "decode_us": dec, "lost": m.lost,
        }));
    }
    let alone_rows = baseline_rows("zenoh alone", 168, alone, args);
    let tcp_rows = baseline_rows("tcp copy", 32, tcp, args);
    let main = cases
        .iter()
        .position(|c| c.width == 640 && c.codec == "none")
        .unwrap_or(0);
    let (bridge_p50, bridge_p99) = (q(&bridged[main], 0.5), q(&bridged[main], 0.99));
    let tcp_p50 = q(&tcp[tcp.len() - 1], 0.5);
    let ratio = bridge_p50 / tcp_p50;
    if !args.json {
        println!(
            "640x480 uncompressed: bridge p50 {bridge_p50:.0} us = {ratio:.2} x the TCP copy's {tcp_p50:.0} us (target: within {TARGET_RATIO} x): {}",
            if ratio <= TARGET_RATIO {
                "met"
            } else {
                "NOT met"
            }
        );
    }
    println!(
        "{}",
        json!({
            "size": "640x480", "bridge_p50_us": bridge_p50, "bridge_p99_us": bridge_p99,
            "tcp_p50_us": tcp_p50, "ratio_p50": ratio, "target_ratio": TARGET_RATIO,
            "zenoh_alone_p50_us": q(&alone[alone.len() - 1], 0.5),
            "cases": rows, "tcp": tcp_rows, "zenoh_alone": alone_rows,
        })
    );
}

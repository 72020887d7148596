//! `iolite bench ports`: one-way latency and throughput of stereo frames between two
//! processes, through the iolite port layer, through raw iceoryx2 and through a TCP loopback
//! copy (what YARP's tcp carrier does), all in one run.
//!
//! The measuring process is the **receiver**. For every case (transport, frame size, reader
//! mode, latency or throughput) it opens its end, then starts the **sender** as a child
//! process (this same executable with the hidden `--role` flag) and reads what it sends.
//!
//! - Latency runs from the moment the frame is complete in the sender's memory (in the
//!   shared-memory loan for iceoryx2, in the user buffer for TCP) to the moment the reader
//!   holds it (for TCP: the last payload byte is in the reader's buffer). Both ends read
//!   `CLOCK_MONOTONIC`, which is the same clock in every process of the machine. The reader
//!   checks three bytes of each frame against the pattern the sender wrote for that frame.
//! - Event-driven readers sleep until the writer signals (iolite `Subscriber::receive`, a raw
//!   iceoryx2 `Listener::timed_wait`, a blocking TCP read). Polling readers spin.
//! - Nothing is dropped on purpose: iceoryx2 queues are never-drop (the writer waits for
//!   room), TCP is a stream. A frame that still goes missing is counted as lost.
//!
//! Handshake, over the child's standard input: the sender sends warm-up frames every 10 ms
//! until the reader, once it holds one (iceoryx2 connects lazily, so the first ones may be
//! lost), writes `g`. The sender then sends [`WARMUP`] more warm-up frames, the measured
//! frames and an end marker, and exits when its standard input closes. A sender whose
//! standard input closes early (the benchmark died) stops and exits by itself.
//!
//! Each run uses a private domain `bench<pid>`, whatever `--domain` says, so a benchmark
//! never meets the ports of a running system or of another benchmark; everything it put in
//! shared memory is removed at the end.

use std::fmt;
use std::io::{self, IoSlice, Read, Write};
use std::net::{Ipv4Addr, TcpListener, TcpStream};
use std::process::{Child, ChildStdin, Command, ExitCode, ExitStatus, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use anyhow::{Context as _, anyhow, bail, ensure};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher as IoxPublisher;
use iceoryx2::port::subscriber::Subscriber as IoxSubscriber;
use iceoryx2::prelude::{AllocationStrategy, ServiceName, ZeroCopySend, ipc};
use iceoryx2::service::port_factory::event::PortFactory as EventFactory;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iolite_ports::{
    Delivery, Domain, Envelope, ImageInfo, PixelFormat, PortName, Publisher, PublisherBuilder, Qos,
    Stereo, StereoHeader, Subscriber, SubscriberBuilder,
};
use serde_json::json;

use crate::cli::BenchPortsArgs;
use crate::command::quantile::{nearest_rank, sorted};

/// The frame sizes measured (width, height of each eye); the last one is the JSON line's.
const SIZES: [(u32, u32); 2] = [(320, 240), (640, 480)];
/// Frames of a throughput run, per size (the sender sends flat out).
const THROUGHPUT_FRAMES: [usize; 2] = [2000, 1000];
/// Warm-up frames sent after the handshake, before the measured ones.
const WARMUP: u64 = 20;
/// Queue depth of the reader (never-drop: the writer waits when it is full).
const DEPTH: usize = 4;
/// Sequence-number flag of a warm-up frame.
const WARM_FLAG: u64 = 1 << 62;
/// Sequence-number flag of the end marker.
const END_FLAG: u64 = 1 << 63;
/// Longest wait for the sender's first frame (process start included).
const START_TIMEOUT: Duration = Duration::from_secs(20);
/// Longest wait for any later frame.
const FRAME_TIMEOUT: Duration = Duration::from_secs(5);
/// Length of the TCP frame header.
const TCP_HEADER_LEN: usize = 32;
/// First word of a TCP frame header.
const TCP_MAGIC: u32 = 0x424c_4f49; // "IOLB"
/// Target: iolite port p50 at most this multiple of raw iceoryx2 (event-driven).
const PORT_VS_RAW_TARGET: f64 = 1.2;
/// Target: TCP p50 at least this multiple of the iolite port p50 (event-driven).
const TCP_VS_PORT_TARGET: f64 = 5.0;

/// Runs `iolite bench ports`: the whole benchmark, or with `--role` one sender (internal).
///
/// # Errors
/// When a port, socket or child process fails, a frame arrives corrupted, or the sender
/// stops sending.
pub fn run(domain: Option<&str>, args: &BenchPortsArgs) -> anyhow::Result<ExitCode> {
    if let Some(role) = &args.role {
        return run_sender(domain, role);
    }
    ensure!(
        args.frames >= 2,
        "--frames must be at least 2 (got {})",
        args.frames
    );
    ensure!(
        args.rate.is_finite() && args.rate > 0.0,
        "--rate must be a positive number of frames per second (got {})",
        args.rate
    );
    if domain.is_some() {
        log::info!("the benchmark uses a private domain; --domain is ignored");
    }
    let domain_name = format!("bench{}", std::process::id());
    let domain = Domain::named(&domain_name)?;
    let result = run_benchmark(&domain, &domain_name, args);
    release_domain(&domain);
    result
}

/// Removes what the run's domain left in shared memory: the resources of a sender that had
/// to be killed, and the domain's bookkeeping segment.
fn release_domain(domain: &Domain) {
    // SAFETY: the domain is private to this run (named after this process id), every sender
    // has been reaped and every port and node of this process is dropped.
    let stale = unsafe { domain.release() };
    if stale > 0 {
        log::info!("removed the resources of {stale} killed sender(s)");
    }
}

// ------------------------------------------------------------------------------------------
// Cases
// ------------------------------------------------------------------------------------------

/// The way frames travel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Transport {
    /// The iolite port layer (`Publisher<Stereo>` / `Subscriber<Stereo>`).
    Port,
    /// iceoryx2 used directly: a `[u8]` publish-subscribe service plus an event service.
    Raw,
    /// A TCP connection on the loopback interface, the frame copied through the kernel.
    Tcp,
}

impl Transport {
    /// The name used in role specs and tables.
    fn name(self) -> &'static str {
        match self {
            Self::Port => "iolite",
            Self::Raw => "raw",
            Self::Tcp => "tcp",
        }
    }

    /// The transport called `name`.
    fn parse(name: &str) -> anyhow::Result<Self> {
        [Self::Port, Self::Raw, Self::Tcp]
            .into_iter()
            .find(|t| t.name() == name)
            .ok_or_else(|| anyhow!("unknown transport {name:?}"))
    }
}

/// How the reader waits for frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// It sleeps until the writer signals.
    Event,
    /// It spins on a non-blocking receive.
    Poll,
}

impl Mode {
    /// The name used in role specs and tables.
    fn name(self) -> &'static str {
        match self {
            Self::Event => "event",
            Self::Poll => "poll",
        }
    }

    /// The mode called `name`.
    fn parse(name: &str) -> anyhow::Result<Self> {
        match name {
            "event" => Ok(Self::Event),
            "poll" => Ok(Self::Poll),
            _ => bail!("unknown reader mode {name:?}"),
        }
    }
}

/// What a run measures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// Frames paced at the requested rate; the latency of each is recorded.
    Latency,
    /// Frames sent flat out; frames and bytes per second are recorded.
    Throughput,
}

impl Kind {
    /// The name used in role specs.
    fn name(self) -> &'static str {
        match self {
            Self::Latency => "latency",
            Self::Throughput => "throughput",
        }
    }

    /// The kind called `name`.
    fn parse(name: &str) -> anyhow::Result<Self> {
        match name {
            "latency" => Ok(Self::Latency),
            "throughput" => Ok(Self::Throughput),
            _ => bail!("unknown run kind {name:?}"),
        }
    }
}

/// One measured run: what the sender child is told through `--role`.
#[derive(Debug, Clone, PartialEq)]
struct Case {
    /// The transport.
    transport: Transport,
    /// The reader's mode.
    mode: Mode,
    /// Latency or throughput.
    kind: Kind,
    /// Width of each eye in pixels.
    width: u32,
    /// Height of each eye in pixels.
    height: u32,
    /// Measured frames.
    count: usize,
    /// Frames per second of a latency run.
    rate: f64,
    /// The port or service name, or the TCP port number.
    endpoint: String,
}

impl Case {
    /// Payload bytes of one stereo frame: two RGB8 images.
    fn frame_len(&self) -> usize {
        2 * self.width as usize * self.height as usize * 3
    }

    /// `320x240` and the like.
    fn size_label(&self) -> String {
        format!("{}x{}", self.width, self.height)
    }

    /// The `--role` text of the case.
    fn to_spec(&self) -> String {
        format!(
            "{}:{}:{}:{}x{}:{}:{}:{}",
            self.transport.name(),
            self.mode.name(),
            self.kind.name(),
            self.width,
            self.height,
            self.count,
            self.rate,
            self.endpoint
        )
    }

    /// Reads a `--role` text written by [`Case::to_spec`].
    fn parse(spec: &str) -> anyhow::Result<Self> {
        let parts: Vec<&str> = spec.splitn(7, ':').collect();
        let [transport, mode, kind, size, count, rate, endpoint] = parts[..] else {
            bail!("malformed role {spec:?}");
        };
        let (width, height) = size
            .split_once('x')
            .ok_or_else(|| anyhow!("malformed frame size {size:?}"))?;
        let case = Self {
            transport: Transport::parse(transport)?,
            mode: Mode::parse(mode)?,
            kind: Kind::parse(kind)?,
            width: width.parse().context("frame width")?,
            height: height.parse().context("frame height")?,
            count: count.parse().context("frame count")?,
            rate: rate.parse().context("frame rate")?,
            endpoint: endpoint.to_owned(),
        };
        ensure!(
            case.width > 0 && case.height > 0 && case.rate > 0.0,
            "malformed role {spec:?}"
        );
        Ok(case)
    }
}

impl fmt::Display for Case {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} {} {} {}",
            self.transport.name(),
            self.mode.name(),
            self.kind.name(),
            self.size_label()
        )
    }
}

// ------------------------------------------------------------------------------------------
// Frames, clock, iceoryx2 types
// ------------------------------------------------------------------------------------------

/// `CLOCK_MONOTONIC` in nanoseconds; the same clock in every process of the machine.
pub(crate) fn now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec and CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// The byte frame `seq` carries at marker `k` (0: first byte, 1: middle, 2: last).
fn marker(seq: u64, k: u32) -> u8 {
    // splitmix64: every bit of `seq` (the flags included) changes every byte.
    let mut z = seq.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^= z >> 31;
    (z >> (8 * k)) as u8
}

/// Where marker `k` sits in a frame of `len` bytes.
fn marker_pos(len: usize, k: u32) -> usize {
    match k {
        0 => 0,
        1 => len / 2,
        _ => len - 1,
    }
}

/// A frame's image content before the markers: a fixed byte pattern.
fn pattern_frame(len: usize) -> Vec<u8> {
    (0..len).map(|i| (i % 251) as u8).collect()
}

/// Writes the markers of frame `seq` into `frame`.
pub(crate) fn mark(frame: &mut [u8], seq: u64) {
    for k in 0..3 {
        let pos = marker_pos(frame.len(), k);
        frame[pos] = marker(seq, k);
    }
}

/// Checks that `payload` is frame `seq`: its length and its three markers.
fn verify(payload: &[u8], seq: u64, len: usize) -> anyhow::Result<()> {
    ensure!(
        payload.len() == len,
        "frame {seq:#x} has {} bytes, expected {len}",
        payload.len()
    );
    for k in 0..3 {
        let pos = marker_pos(len, k);
        let (got, want) = (payload[pos], marker(seq, k));
        ensure!(
            got == want,
            "frame {seq:#x} is corrupted: byte {pos} is {got}, expected {want}"
        );
    }
    Ok(())
}

/// The user header of the raw iceoryx2 frames.
#[derive(Debug, Default, Clone, Copy, ZeroCopySend)]
#[repr(C)]
#[type_name("iolite::bench::RawFrameHeader")]
struct RawFrameHeader {
    /// Sequence number (with the warm-up and end flags).
    seq: u64,
    /// `CLOCK_MONOTONIC` nanoseconds when the frame was complete in the loan.
    stamp_ns: u64,
    /// Width of each eye.
    width: u32,
    /// Height of each eye.
    height: u32,
}

/// The iolite port quality of service of the benchmark: never drop, a short queue.
fn port_qos() -> Qos {
    Qos {
        delivery: Delivery::NeverDrop,
        max_depth: DEPTH,
        max_readers: 1,
        max_writers: 1,
    }
}

/// The iceoryx2 service name `name`.
fn service_name(name: &str) -> anyhow::Result<ServiceName> {
    name.try_into()
        .map_err(|e| anyhow!("bad service name {name:?}: {e:?}"))
}

/// Turns an iceoryx2 error (which is only `Debug` for some types) into an anyhow error.
fn iox<E: fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> anyhow::Error {
    move |e| anyhow!("raw iceoryx2: {what}: {e:?}")
}

/// Writes a header and a payload with as few system calls as possible.
fn write_all_vectored(stream: &mut TcpStream, header: &[u8], payload: &[u8]) -> io::Result<()> {
    let mut bufs = [IoSlice::new(header), IoSlice::new(payload)];
    let mut slices = &mut bufs[..];
    while !slices.is_empty() {
        match stream.write_vectored(slices) {
            Ok(0) => {
                return Err(io::Error::new(
                    io::ErrorKind::WriteZero,
                    "the reader closed the connection",
                ));
            }
            Ok(n) => IoSlice::advance_slices(&mut slices, n),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

// ------------------------------------------------------------------------------------------
// Sender (the child process)
// ------------------------------------------------------------------------------------------

/// The reader's commands, arriving on standard input: `g` (go) and end of file (quit).
struct Control {
    /// Set when the reader holds a frame.
    go: Arc<AtomicBool>,
    /// Set when standard input closed.
    quit: Arc<AtomicBool>,
}

impl Control {
    /// How long the sender lives after its standard input closed, if its main thread is
    /// stuck (e.g. blocked on a full queue of a reader that died).
    const GRACE: Duration = Duration::from_secs(10);

    /// Starts the thread reading standard input.
    fn start() -> Self {
        let go = Arc::new(AtomicBool::new(false));
        let quit = Arc::new(AtomicBool::new(false));
        let (g, q) = (Arc::clone(&go), Arc::clone(&quit));
        thread::spawn(move || {
            let mut stdin = io::stdin().lock();
            let mut byte = [0u8; 1];
            loop {
                match stdin.read(&mut byte) {
                    Ok(0) => break,
                    Ok(_) if byte[0] == b'g' => g.store(true, Ordering::Release),
                    Ok(_) => {}
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                    Err(_) => break,
                }
            }
            q.store(true, Ordering::Release);
            // A normal sender exits within milliseconds of this; a stuck one must not stay.
            thread::sleep(Self::GRACE);
            eprintln!(
                "sender: still running {:?} after the reader left",
                Self::GRACE
            );
            std::process::exit(3);
        });
        Self { go, quit }
    }

    /// Whether the reader said go.
    fn go(&self) -> bool {
        self.go.load(Ordering::Acquire)
    }

    /// Whether the reader went away.
    fn quit(&self) -> bool {
        self.quit.load(Ordering::Acquire)
    }
}

/// The writing end of one transport.
pub(crate) trait FrameSink {
    /// Sends `frame` (complete, markers included) as frame `seq`; the stamp is taken once
    /// the frame is complete in the transport's send memory.
    fn send(&mut self, seq: u64, frame: &[u8]) -> anyhow::Result<()>;
}

/// Sender through the iolite port layer.
struct PortSink {
    /// The writer.
    publisher: Publisher<Stereo>,
    /// Geometry of each eye.
    info: ImageInfo,
}

impl FrameSink for PortSink {
    fn send(&mut self, seq: u64, frame: &[u8]) -> anyhow::Result<()> {
        let mut loan = self
            .publisher
            .loan_uninit(frame.len())?
            .write_from_slice(frame);
        *loan.header_mut() = StereoHeader {
            left: self.info,
            right: self.info,
            ..StereoHeader::default()
        };
        let stamp = now_ns() as f64 * 1e-9;
        loan.set_envelope(Envelope { seq, stamp });
        loan.send()?;
        Ok(())
    }
}

/// Sender through raw iceoryx2.
struct RawSink {
    /// The writer.
    publisher: IoxPublisher<ipc::Service, [u8], RawFrameHeader>,
    /// Wakes the reader after each frame (event-driven readers only).
    notifier: Option<Notifier<ipc::Service>>,
    /// Geometry of each eye.
    width: u32,
    /// Geometry of each eye.
    height: u32,
}

impl FrameSink for RawSink {
    fn send(&mut self, seq: u64, frame: &[u8]) -> anyhow::Result<()> {
        let mut sample = self
            .publisher
            .loan_slice_uninit(frame.len())
            .map_err(iox("loan"))?
            .write_from_slice(frame);
        *sample.user_header_mut() = RawFrameHeader {
            seq,
            stamp_ns: now_ns(),
            width: self.width,
            height: self.height,
        };
        sample.send().map_err(iox("send"))?;
        if let Some(n) = &self.notifier {
            n.notify().map_err(iox("notify"))?;
        }
        Ok(())
    }
}

/// Sender through TCP: a fixed header, then the payload, as YARP's tcp carrier does.
pub(crate) struct TcpSink {
    /// The connection.
    pub(crate) stream: TcpStream,
}

impl FrameSink for TcpSink {
    fn send(&mut self, seq: u64, frame: &[u8]) -> anyhow::Result<()> {
        let mut header = [0u8; TCP_HEADER_LEN];
        header[0..4].copy_from_slice(&TCP_MAGIC.to_le_bytes());
        header[4..8].copy_from_slice(&(frame.len() as u32).to_le_bytes());
        header[8..16].copy_from_slice(&seq.to_le_bytes());
        header[16..24].copy_from_slice(&now_ns().to_le_bytes());
        write_all_vectored(&mut self.stream, &header, frame).context("TCP write")
    }
}

/// Runs one sender (the `--role` child).
fn run_sender(domain: Option<&str>, spec: &str) -> anyhow::Result<ExitCode> {
    let case = Case::parse(spec)?;
    // SAFETY: getppid has no preconditions and cannot fail.
    let parent = unsafe { libc::getppid() };
    let control = Control::start();
    let domain = Domain::from_option(domain)?;
    let len = case.frame_len();
    let node = match case.transport {
        Transport::Tcp => None,
        _ => Some(domain.node("bench-sender")?),
    };
    let mut sink: Box<dyn FrameSink> = match (case.transport, &node) {
        (Transport::Port, Some(node)) => {
            let name = PortName::new(&case.endpoint)?;
            let publisher = PublisherBuilder::<Stereo>::new(node, name)
                .qos(port_qos())
                .initial_len(len)
                .create()?;
            let info = ImageInfo::packed(case.width, case.height, PixelFormat::Rgb8, 0.0);
            Box::new(PortSink { publisher, info })
        }
        (Transport::Raw, Some(node)) => {
            let name = service_name(&case.endpoint)?;
            let service = node
                .service_builder(&name)
                .publish_subscribe::<[u8]>()
                .user_header::<RawFrameHeader>()
                .open()
                .map_err(iox("open the service"))?;
            let publisher = service
                .publisher_builder()
                .initial_max_slice_len(len)
                .allocation_strategy(AllocationStrategy::PowerOfTwo)
                .create()
                .map_err(iox("create the publisher"))?;
            let notifier = match case.mode {
                Mode::Event => Some(
                    node.service_builder(&name)
                        .event()
                        .open_or_create()
                        .map_err(iox("open the event service"))?
                        .notifier_builder()
                        .create()
                        .map_err(iox("create the notifier"))?,
                ),
                Mode::Poll => None,
            };
            Box::new(RawSink {
                publisher,
                notifier,
                width: case.width,
                height: case.height,
            })
        }
        (Transport::Tcp, _) => {
            let port: u16 = case.endpoint.parse().context("TCP port")?;
            let stream = TcpStream::connect((Ipv4Addr::LOCALHOST, port))
                .with_context(|| format!("cannot connect to 127.0.0.1:{port}"))?;
            stream.set_nodelay(true)?;
            Box::new(TcpSink { stream })
        }
        _ => unreachable!("iceoryx2 transports have a node"),
    };
    let sent = send_frames(&case, &control, sink.as_mut(), len);
    drop(sink);
    drop(node);
    // SAFETY: as above.
    if sent.is_err() && control.quit() && unsafe { libc::getppid() } != parent {
        // The benchmark died (killed): nobody else will release its private domain.
        release_domain(&domain);
    }
    sent.map(|()| ExitCode::SUCCESS)
}

/// The sender's protocol: warm-ups until go, warm-ups, measured frames, end, wait for quit.
fn send_frames(
    case: &Case,
    control: &Control,
    sink: &mut dyn FrameSink,
    len: usize,
) -> anyhow::Result<()> {
    let mut frame = pattern_frame(len);
    let mut send = |seq: u64| -> anyhow::Result<()> {
        ensure!(seq == END_FLAG || !control.quit(), "the reader went away");
        mark(&mut frame, seq);
        sink.send(seq, &frame)
            .with_context(|| format!("sending frame {seq:#x}"))
    };

    let started = Instant::now();
    let mut warm = 0u64;
    while !control.go() {
        ensure!(
            started.elapsed() < START_TIMEOUT,
            "the reader did not answer within {START_TIMEOUT:?}"
        );
        send(WARM_FLAG | warm)?;
        warm += 1;
        thread::sleep(Duration::from_millis(10));
    }

    let period = Duration::from_secs_f64(1.0 / case.rate);
    let paced = case.kind == Kind::Latency;
    let t0 = Instant::now();
    let mut slot = 0u32;
    let mut pace = || {
        if paced {
            let due = t0 + period * slot;
            let now = Instant::now();
            if due > now {
                thread::sleep(due - now);
            }
            slot += 1;
        }
    };
    for k in 0..WARMUP {
        pace();
        send(WARM_FLAG | (warm + k))?;
    }
    for seq in 0..case.count as u64 {
        pace();
        send(seq)?;
    }
    send(END_FLAG)?;

    // The reader may still be reading the last frames: stay until it closes our stdin.
    let done = Instant::now();
    while !control.quit() {
        ensure!(
            done.elapsed() < Duration::from_secs(30),
            "the reader did not close the run within 30 s"
        );
        thread::sleep(Duration::from_millis(2));
    }
    Ok(())
}

// ------------------------------------------------------------------------------------------
// Child process management
// ------------------------------------------------------------------------------------------

/// A running sender. Dropping it without [`SenderChild::finish`] stops it (asks, then kills)
/// and reaps it, so no process is left behind.
struct SenderChild {
    /// The process; `None` once reaped.
    child: Option<Child>,
    /// Its standard input: `g`, then closed to say quit.
    stdin: Option<ChildStdin>,
    /// The thread collecting its standard error.
    stderr: Option<JoinHandle<String>>,
}

impl SenderChild {
    /// Starts this executable as the sender of `case` in the domain `domain`.
    fn spawn(domain: &str, case: &Case) -> anyhow::Result<Self> {
        // /proc/self/exe still runs this very binary when a rebuild has replaced the file.
        let proc_exe = std::path::Path::new("/proc/self/exe");
        let exe = if proc_exe.exists() {
            proc_exe.to_path_buf()
        } else {
            std::env::current_exe().context("cannot find the iolite executable")?
        };
        let mut child = Command::new(&exe)
            .args(["--domain", domain, "bench", "ports", "--role"])
            .arg(case.to_spec())
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot start the sender {}", exe.display()))?;
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(|mut err| {
            thread::spawn(move || {
                let mut text = String::new();
                let _ = err.read_to_string(&mut text);
                text
            })
        });
        Ok(Self {
            child: Some(child),
            stdin,
            stderr,
        })
    }

    /// Tells the sender that the reader holds a frame.
    fn go(&mut self) -> anyhow::Result<()> {
        let stdin = self
            .stdin
            .as_mut()
            .context("the sender's stdin is closed")?;
        stdin
            .write_all(b"g")
            .and_then(|()| stdin.flush())
            .context("cannot signal the sender")
    }

    /// Fails, with the sender's error output, when the sender has exited.
    fn check_alive(&mut self) -> anyhow::Result<()> {
        let Some(child) = self.child.as_mut() else {
            bail!("the sender was already reaped");
        };
        if let Some(status) = child.try_wait().context("cannot query the sender")? {
            self.child = None;
            bail!("the sender exited early ({status}){}", self.stderr_suffix());
        }
        Ok(())
    }

    /// Closes the sender's stdin (quit), waits for it, and fails if it did not succeed.
    fn finish(mut self) -> anyhow::Result<()> {
        self.stdin = None;
        let status = self.reap(Duration::from_secs(10))?;
        ensure!(
            status.success(),
            "the sender failed ({status}){}",
            self.stderr_suffix()
        );
        Ok(())
    }

    /// Stops the sender after a failure on the reader's side and returns its error output.
    fn abort(mut self) -> String {
        self.stdin = None;
        let _ = self.reap(Duration::from_secs(2));
        self.stderr_suffix()
    }

    /// Waits up to `grace` for the sender to exit, then kills it; returns its exit status.
    fn reap(&mut self, grace: Duration) -> anyhow::Result<ExitStatus> {
        let mut child = self.child.take().context("the sender was already reaped")?;
        let deadline = Instant::now() + grace;
        loop {
            if let Some(status) = child.try_wait().context("cannot query the sender")? {
                return Ok(status);
            }
            if Instant::now() >= deadline {
                let _ = child.kill();
                let status = child.wait().context("cannot reap the sender")?;
                bail!(
                    "the sender did not exit within {grace:?} and was killed ({status}){}",
                    self.stderr_suffix()
                );
            }
            thread::sleep(Duration::from_millis(2));
        }
    }

    /// The sender's error output, as `: <text>` (empty when it wrote nothing). Only
    /// complete once the sender has exited.
    fn stderr_suffix(&mut self) -> String {
        let text = self
            .stderr
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        let text = text.trim();
        if text.is_empty() {
            String::new()
        } else {
            format!(": sender stderr: {text}")
        }
    }
}

impl Drop for SenderChild {
    fn drop(&mut self) {
        self.stdin = None;
        if let Some(mut child) = self.child.take() {
            let deadline = Instant::now() + Duration::from_secs(2);
            while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
                thread::sleep(Duration::from_millis(5));
            }
            if matches!(child.try_wait(), Ok(None)) {
                let _ = child.kill();
            }
            let _ = child.wait();
        }
        if let Some(t) = self.stderr.take() {
            let _ = t.join();
        }
    }
}

// ------------------------------------------------------------------------------------------
// Receiver
// ------------------------------------------------------------------------------------------

/// A frame as the reader saw it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Got {
    /// Sequence number, with flags.
    pub(crate) seq: u64,
    /// When the frame was complete at the sender (`CLOCK_MONOTONIC` ns).
    pub(crate) stamp_ns: u64,
    /// When the reader held it (`CLOCK_MONOTONIC` ns).
    pub(crate) recv_ns: u64,
}

/// The reading end of one transport.
pub(crate) trait FrameSource {
    /// Waits up to `timeout` for the next frame and verifies it; `None` on timeout.
    fn next(&mut self, timeout: Duration) -> anyhow::Result<Option<Got>>;
}

/// Reader through the iolite port layer.
struct PortSource {
    /// The reader.
    subscriber: Subscriber<Stereo>,
    /// Spin instead of blocking.
    poll: bool,
    /// Frame length in bytes.
    len: usize,
}

impl FrameSource for PortSource {
    fn next(&mut self, timeout: Duration) -> anyhow::Result<Option<Got>> {
        let frame = if self.poll {
            let deadline = Instant::now() + timeout;
            loop {
                if let Some(frame) = self.subscriber.try_receive()? {
                    break frame;
                }
                if Instant::now() >= deadline {
                    return Ok(None);
                }
                std::hint::spin_loop();
            }
        } else {
            match self.subscriber.receive(Some(timeout))? {
                Some(frame) => frame,
                None => return Ok(None),
            }
        };
        let recv_ns = now_ns();
        let envelope = frame.envelope();
        verify(frame.payload(), envelope.seq, self.len)?;
        Ok(Some(Got {
            seq: envelope.seq,
            stamp_ns: (envelope.stamp * 1e9).round() as u64,
            recv_ns,
        }))
    }
}

/// Reader through raw iceoryx2.
struct RawSource {
    /// Keeps the service open.
    _service: PubSubFactory<ipc::Service, [u8], RawFrameHeader>,
    /// Keeps the event service open.
    _events: EventFactory<ipc::Service>,
    /// The reader.
    subscriber: IoxSubscriber<ipc::Service, [u8], RawFrameHeader>,
    /// The wake-ups of the writer.
    listener: Listener<ipc::Service>,
    /// Spin instead of blocking.
    poll: bool,
    /// Frame length in bytes.
    len: usize,
}

impl FrameSource for RawSource {
    fn next(&mut self, timeout: Duration) -> anyhow::Result<Option<Got>> {
        let deadline = Instant::now() + timeout;
        let sample = loop {
            if let Some(sample) = self.subscriber.receive().map_err(iox("receive"))? {
                break sample;
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            if self.poll {
                std::hint::spin_loop();
            } else {
                // Wakes on the writer's notify; the time slice bounds how long a connection
                // that iceoryx2 has not made yet (lazily) can keep us asleep.
                let slice = (deadline - now).min(Duration::from_millis(50));
                self.listener
                    .timed_wait(|_| {}, slice)
                    .map_err(iox("wait for an event"))?;
            }
        };
        let recv_ns = now_ns();
        let header = *sample.user_header();
        verify(sample.payload(), header.seq, self.len)?;
        Ok(Some(Got {
            seq: header.seq,
            stamp_ns: header.stamp_ns,
            recv_ns,
        }))
    }
}

/// Reader through TCP.
pub(crate) struct TcpSource {
    /// The accepted connection (blocking, with a read timeout).
    pub(crate) stream: TcpStream,
    /// The frame buffer, preallocated.
    pub(crate) buf: Vec<u8>,
}

impl FrameSource for TcpSource {
    fn next(&mut self, _timeout: Duration) -> anyhow::Result<Option<Got>> {
        let mut header = [0u8; TCP_HEADER_LEN];
        self.stream
            .read_exact(&mut header)
            .context("TCP read (frame header)")?;
        let word = |r: std::ops::Range<usize>| -> u64 {
            let mut b = [0u8; 8];
            b[..r.len()].copy_from_slice(&header[r]);
            u64::from_le_bytes(b)
        };
        ensure!(word(0..4) == u64::from(TCP_MAGIC), "TCP stream out of sync");
        let len = word(4..8) as usize;
        ensure!(
            len == self.buf.len(),
            "TCP frame of {len} bytes, expected {}",
            self.buf.len()
        );
        self.stream
            .read_exact(&mut self.buf)
            .context("TCP read (frame payload)")?;
        let recv_ns = now_ns();
        let seq = word(8..16);
        verify(&self.buf, seq, len)?;
        Ok(Some(Got {
            seq,
            stamp_ns: word(16..24),
            recv_ns,
        }))
    }
}

/// What one run measured.
#[derive(Debug, Clone, Default)]
struct RunResult {
    /// One-way latencies of the measured frames, nanoseconds.
    latencies: Vec<u64>,
    /// Measured frames that were sent.
    expected: usize,
    /// Measured frames that arrived.
    received: usize,
    /// Reception time of the first and the last measured frame.
    span_ns: u64,
    /// Bytes of one frame.
    frame_len: usize,
}

impl RunResult {
    /// Frames that never arrived.
    fn lost(&self) -> usize {
        self.expected - self.received
    }

    /// Frames per second between the first and the last arrival.
    fn fps(&self) -> f64 {
        if self.received < 2 || self.span_ns == 0 {
            return 0.0;
        }
        (self.received - 1) as f64 / (self.span_ns as f64 * 1e-9)
    }

    /// Payload gigabytes (10^9 bytes) per second.
    fn gbps(&self) -> f64 {
        self.fps() * self.frame_len as f64 * 1e-9
    }

    /// Latency quantiles.
    fn stats(&self) -> Stats {
        Stats::of(&self.latencies)
    }
}

/// Latency quantiles in microseconds (nearest rank).
#[derive(Debug, Clone, Copy, Default)]
struct Stats {
    /// Median.
    p50: f64,
    /// 99th percentile.
    p99: f64,
    /// Worst.
    max: f64,
}

impl Stats {
    /// Nearest-rank quantiles of `samples` (ns); zeros for no samples.
    fn of(samples: &[u64]) -> Self {
        if samples.is_empty() {
            return Self::default();
        }
        let us: Vec<f64> = samples.iter().map(|&ns| ns as f64 * 1e-3).collect();
        let us = sorted(&us);
        let rank = |p: f64| nearest_rank(&us, p);
        Self {
            p50: rank(0.50),
            p99: rank(0.99),
            max: rank(1.0),
        }
    }
}

/// Notices Ctrl-C and SIGTERM, which iceoryx2's signal handler catches (a spinning or a TCP
/// reader would not see them otherwise).
struct Watch {
    /// A node of the receiving process; its `wait` reports termination requests.
    node: iceoryx2::prelude::Node<ipc::Service>,
}

impl Watch {
    /// Fails when a termination request arrived since the last check.
    fn check(&self) -> anyhow::Result<()> {
        match self.node.wait(Duration::ZERO) {
            Ok(()) => Ok(()),
            Err(_) => bail!("interrupted"),
        }
    }
}

/// Opens the reader of `case` (creating the port or service, or the TCP listener), starts
/// the sender and measures.
fn measure(
    domain: &Domain,
    domain_name: &str,
    watch: &Watch,
    mut case: Case,
    id: usize,
) -> anyhow::Result<RunResult> {
    let len = case.frame_len();
    let poll = case.mode == Mode::Poll;
    match case.transport {
        Transport::Port => {
            let node = domain.node("bench-receiver")?;
            case.endpoint = format!("/bench/{id}/stereo:o");
            let name = PortName::new(&case.endpoint)?;
            let subscriber = SubscriberBuilder::<Stereo>::new(&node, name)
                .qos(port_qos())
                .depth(DEPTH)
                .create()?;
            let mut source = PortSource {
                subscriber,
                poll,
                len,
            };
            let child = SenderChild::spawn(domain_name, &case)?;
            drive(&case, &mut source, child, watch)
        }
        Transport::Raw => {
            let node = domain.node("bench-receiver")?;
            case.endpoint = format!("/bench/{id}/raw");
            let name = service_name(&case.endpoint)?;
            let service = node
                .service_builder(&name)
                .publish_subscribe::<[u8]>()
                .user_header::<RawFrameHeader>()
                .enable_safe_overflow(false)
                .subscriber_max_buffer_size(DEPTH)
                .subscriber_max_borrowed_samples(2)
                .max_subscribers(1)
                .max_publishers(1)
                .history_size(0)
                .create()
                .map_err(iox("create the service"))?;
            let subscriber = service
                .subscriber_builder()
                .buffer_size(DEPTH)
                .create()
                .map_err(iox("create the subscriber"))?;
            let events = node
                .service_builder(&name)
                .event()
                .open_or_create()
                .map_err(iox("create the event service"))?;
            let listener = events
                .listener_builder()
                .create()
                .map_err(iox("create the listener"))?;
            let mut source = RawSource {
                _service: service,
                _events: events,
                subscriber,
                listener,
                poll,
                len,
            };
            let child = SenderChild::spawn(domain_name, &case)?;
            drive(&case, &mut source, child, watch)
        }
        Transport::Tcp => {
            let listener = TcpListener::bind((Ipv4Addr::LOCALHOST, 0))
                .context("cannot listen on 127.0.0.1")?;
            case.endpoint = listener.local_addr()?.port().to_string();
            listener.set_nonblocking(true)?;
            let mut child = SenderChild::spawn(domain_name, &case)?;
            let started = Instant::now();
            let stream = loop {
                match listener.accept() {
                    Ok((stream, _)) => break stream,
                    Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                        if let Err(e) = child.check_alive().and_then(|()| watch.check()) {
                            return Err(e.context(format!("{case}")));
                        }
                        if started.elapsed() > START_TIMEOUT {
                            let stderr = child.abort();
                            bail!("{case}: the sender did not connect{stderr}");
                        }
                        thread::sleep(Duration::from_millis(1));
                    }
                    Err(e) => return Err(e).context("TCP accept"),
                }
            };
            stream.set_nonblocking(false)?;
            stream.set_nodelay(true)?;
            stream.set_read_timeout(Some(FRAME_TIMEOUT))?;
            let mut source = TcpSource {
                stream,
                buf: vec![0; len],
            };
            drive(&case, &mut source, child, watch)
        }
    }
}

/// Runs the reader's side of the protocol with `source` against the started `child`.
fn drive(
    case: &Case,
    source: &mut dyn FrameSource,
    mut child: SenderChild,
    watch: &Watch,
) -> anyhow::Result<RunResult> {
    match receive_frames(case, source, &mut child, watch) {
        Ok(result) => {
            child.finish().with_context(|| format!("{case}"))?;
            Ok(result)
        }
        Err(e) => {
            let stderr = child.abort();
            Err(e.context(format!("{case}{stderr}")))
        }
    }
}

/// The next frame, waiting up to [`FRAME_TIMEOUT`] in short slices so that a sender that
/// died or a Ctrl-C is noticed within a fraction of a second; `None` on timeout.
fn next_frame(
    source: &mut dyn FrameSource,
    child: &mut SenderChild,
    watch: &Watch,
) -> anyhow::Result<Option<Got>> {
    let started = Instant::now();
    loop {
        if let Some(got) = source.next(Duration::from_millis(200))? {
            return Ok(Some(got));
        }
        child.check_alive()?;
        watch.check()?;
        if started.elapsed() >= FRAME_TIMEOUT {
            return Ok(None);
        }
    }
}

/// Handshake, then the measured frames until the end marker.
fn receive_frames(
    case: &Case,
    source: &mut dyn FrameSource,
    child: &mut SenderChild,
    watch: &Watch,
) -> anyhow::Result<RunResult> {
    let started = Instant::now();
    loop {
        if source.next(Duration::from_millis(100))?.is_some() {
            break;
        }
        child.check_alive()?;
        watch.check()?;
        ensure!(
            started.elapsed() < START_TIMEOUT,
            "no frame from the sender within {START_TIMEOUT:?}"
        );
    }
    child.go()?;

    let mut result = RunResult {
        latencies: Vec::with_capacity(case.count),
        expected: case.count,
        frame_len: case.frame_len(),
        ..RunResult::default()
    };
    let mut seen = vec![false; case.count];
    let mut first_ns = None;
    let mut last_ns = 0;
    loop {
        let Some(got) = next_frame(source, child, watch)? else {
            bail!(
                "no frame for {FRAME_TIMEOUT:?} after {} of {} measured frames",
                result.received,
                case.count
            );
        };
        if got.seq & END_FLAG != 0 {
            break;
        }
        if got.seq & WARM_FLAG != 0 {
            continue;
        }
        let index = usize::try_from(got.seq)
            .ok()
            .filter(|&i| i < case.count)
            .ok_or_else(|| anyhow!("unexpected frame number {}", got.seq))?;
        if std::mem::replace(&mut seen[index], true) {
            bail!("frame {index} arrived twice");
        }
        result.received += 1;
        if result.received.is_multiple_of(64) {
            watch.check()?;
        }
        result
            .latencies
            .push(got.recv_ns.saturating_sub(got.stamp_ns));
        first_ns.get_or_insert(got.recv_ns);
        last_ns = got.recv_ns;
    }
    result.span_ns = last_ns.saturating_sub(first_ns.unwrap_or(last_ns));
    Ok(result)
}

// ------------------------------------------------------------------------------------------
// The benchmark and its report
// ------------------------------------------------------------------------------------------

/// One row of the table: a transport with a reader mode.
#[derive(Debug, Clone)]
struct Row {
    /// Transport.
    transport: Transport,
    /// Reader mode.
    mode: Mode,
    /// The latency run.
    latency: RunResult,
    /// The throughput run (event-driven rows only).
    throughput: Option<RunResult>,
}

/// The rows of one frame size.
#[derive(Debug, Clone)]
struct SizeReport {
    /// `640x480` and the like.
    label: String,
    /// Bytes of one frame.
    frame_len: usize,
    /// The rows, in table order.
    rows: Vec<Row>,
}

impl SizeReport {
    /// The row of `transport` with `mode`.
    fn row(&self, transport: Transport, mode: Mode) -> Option<&Row> {
        self.rows
            .iter()
            .find(|r| r.transport == transport && r.mode == mode)
    }

    /// Latency p50 of a row (0 when missing).
    fn p50(&self, transport: Transport, mode: Mode) -> f64 {
        self.row(transport, mode)
            .map_or(0.0, |r| r.latency.stats().p50)
    }

    /// Latency p99 of a row (0 when missing).
    fn p99(&self, transport: Transport, mode: Mode) -> f64 {
        self.row(transport, mode)
            .map_or(0.0, |r| r.latency.stats().p99)
    }

    /// Throughput of a transport's event-driven row, frames per second.
    fn fps(&self, transport: Transport) -> f64 {
        self.row(transport, Mode::Event)
            .and_then(|r| r.throughput.as_ref())
            .map_or(0.0, RunResult::fps)
    }

    /// Throughput of a transport's event-driven row, GB/s.
    fn gbps(&self, transport: Transport) -> f64 {
        self.row(transport, Mode::Event)
            .and_then(|r| r.throughput.as_ref())
            .map_or(0.0, RunResult::gbps)
    }

    /// Frames lost in all runs of this size.
    fn lost(&self) -> usize {
        self.rows
            .iter()
            .map(|r| r.latency.lost() + r.throughput.as_ref().map_or(0, RunResult::lost))
            .sum()
    }

    /// iolite port p50 over raw iceoryx2 p50, event-driven.
    fn port_vs_raw(&self) -> f64 {
        ratio(
            self.p50(Transport::Port, Mode::Event),
            self.p50(Transport::Raw, Mode::Event),
        )
    }

    /// TCP p50 over iolite port p50, event-driven.
    fn tcp_vs_port(&self) -> f64 {
        ratio(
            self.p50(Transport::Tcp, Mode::Event),
            self.p50(Transport::Port, Mode::Event),
        )
    }
}

/// `a / b`, or 0 when `b` is 0.
fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 { a / b } else { 0.0 }
}

/// Rounds to two decimals for the JSON line.
fn round2(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// The rows of the table, in order.
const ROWS: [(Transport, Mode); 5] = [
    (Transport::Port, Mode::Event),
    (Transport::Port, Mode::Poll),
    (Transport::Raw, Mode::Event),
    (Transport::Raw, Mode::Poll),
    (Transport::Tcp, Mode::Event),
];

/// The order in which the latency runs of one size are made.
const RUN_ORDER: [(Transport, Mode); 5] = [
    (Transport::Port, Mode::Event),
    (Transport::Raw, Mode::Event),
    (Transport::Port, Mode::Poll),
    (Transport::Raw, Mode::Poll),
    (Transport::Tcp, Mode::Event),
];

/// Runs every case, prints the tables, the ratios and the JSON line.
fn run_benchmark(
    domain: &Domain,
    domain_name: &str,
    args: &BenchPortsArgs,
) -> anyhow::Result<ExitCode> {
    println!(
        "iolite bench ports: stereo RGB8 frames between two processes, {} frames at {} Hz \
         per latency run (after {WARMUP} warm-up frames), reader queue {DEPTH}, never-drop",
        args.frames, args.rate
    );
    let watch = Watch {
        node: domain.node("bench-watch")?,
    };
    let started = Instant::now();
    let mut id = 0;
    let mut reports = Vec::new();
    for (&(width, height), &tput_frames) in SIZES.iter().zip(&THROUGHPUT_FRAMES) {
        let base = Case {
            transport: Transport::Port,
            mode: Mode::Event,
            kind: Kind::Latency,
            width,
            height,
            count: args.frames,
            rate: args.rate,
            endpoint: String::new(),
        };
        let mut run_case = |transport: Transport, mode: Mode, kind: Kind, count: usize| {
            let case = Case {
                transport,
                mode,
                kind,
                count,
                ..base.clone()
            };
            eprintln!("bench ports: {case} ({count} frames)");
            id += 1;
            measure(domain, domain_name, &watch, case, id)
        };
        // Run the cases that are compared with each other back to back (latency of iolite
        // and raw iceoryx2 first), so a change in the machine's load biases them least.
        let mut latencies = Vec::new();
        for (transport, mode) in RUN_ORDER {
            latencies.push((
                (transport, mode),
                run_case(transport, mode, Kind::Latency, args.frames)?,
            ));
        }
        let mut throughputs = Vec::new();
        for (transport, mode) in RUN_ORDER.into_iter().filter(|&(_, m)| m == Mode::Event) {
            throughputs.push((
                transport,
                run_case(transport, mode, Kind::Throughput, tput_frames)?,
            ));
        }
        let rows = ROWS
            .into_iter()
            .filter_map(|(transport, mode)| {
                let latency = latencies
                    .iter()
                    .find(|(key, _)| *key == (transport, mode))?
                    .1
                    .clone();
                let throughput = match mode {
                    Mode::Event => throughputs
                        .iter()
                        .find(|(t, _)| *t == transport)
                        .map(|(_, r)| r.clone()),
                    Mode::Poll => None,
                };
                Some(Row {
                    transport,
                    mode,
                    latency,
                    throughput,
                })
            })
            .collect();
        let report = SizeReport {
            label: base.size_label(),
            frame_len: base.frame_len(),
            rows,
        };
        print_report(&report);
        reports.push(report);
    }
    println!("total time {:.1} s", started.elapsed().as_secs_f64());

    let last = reports.last().context("no frame size was measured")?;
    let all_lost: usize = reports.iter().map(SizeReport::lost).sum();
    let port_vs_raw = last.port_vs_raw();
    let tcp_vs_port = last.tcp_vs_port();
    let line = json!({
        "size": last.label,
        "frame_bytes": last.frame_len,
        "frames": args.frames,
        "rate_hz": args.rate,
        "port_p50_us": round2(last.p50(Transport::Port, Mode::Event)),
        "port_p99_us": round2(last.p99(Transport::Port, Mode::Event)),
        "raw_p50_us": round2(last.p50(Transport::Raw, Mode::Event)),
        "raw_p99_us": round2(last.p99(Transport::Raw, Mode::Event)),
        "tcp_p50_us": round2(last.p50(Transport::Tcp, Mode::Event)),
        "tcp_p99_us": round2(last.p99(Transport::Tcp, Mode::Event)),
        "port_poll_p50_us": round2(last.p50(Transport::Port, Mode::Poll)),
        "port_poll_p99_us": round2(last.p99(Transport::Port, Mode::Poll)),
        "raw_poll_p50_us": round2(last.p50(Transport::Raw, Mode::Poll)),
        "raw_poll_p99_us": round2(last.p99(Transport::Raw, Mode::Poll)),
        "port_fps": round2(last.fps(Transport::Port)),
        "raw_fps": round2(last.fps(Transport::Raw)),
        "tcp_fps": round2(last.fps(Transport::Tcp)),
        "port_gbps": round2(last.gbps(Transport::Port)),
        "raw_gbps": round2(last.gbps(Transport::Raw)),
        "tcp_gbps": round2(last.gbps(Transport::Tcp)),
        "port_vs_raw_p50": round2(port_vs_raw),
        "tcp_vs_port_p50": round2(tcp_vs_port),
        "port_vs_raw_pass": port_vs_raw > 0.0 && port_vs_raw <= PORT_VS_RAW_TARGET,
        "tcp_vs_port_pass": tcp_vs_port >= TCP_VS_PORT_TARGET,
        "lost": last.lost(),
        "lost_all_sizes": all_lost,
    });
    println!("{line}");
    Ok(ExitCode::SUCCESS)
}

/// Prints the table and the ratios of one frame size.
fn print_report(report: &SizeReport) {
    println!();
    println!(
        "{} stereo ({} bytes a frame): latency from frame complete at the sender to frame held \
         by the reader",
        report.label, report.frame_len
    );
    println!(
        "{:<14} {:>9} {:>9} {:>9} {:>6} {:>10} {:>7} {:>8}",
        "transport", "p50 us", "p99 us", "max us", "lost", "tput fps", "GB/s", "tp lost"
    );
    for row in &report.rows {
        let s = row.latency.stats();
        let (fps, gbps, tp_lost) = match &row.throughput {
            Some(t) => (
                format!("{:.0}", t.fps()),
                format!("{:.2}", t.gbps()),
                t.lost().to_string(),
            ),
            None => ("-".into(), "-".into(), "-".into()),
        };
        println!(
            "{:<14} {:>9.1} {:>9.1} {:>9.1} {:>6} {:>10} {:>7} {:>8}",
            format!("{} {}", row.transport.name(), row.mode.name()),
            s.p50,
            s.p99,
            s.max,
            row.latency.lost(),
            fps,
            gbps,
            tp_lost
        );
    }
    let verdict = |ok: bool| if ok { "PASS" } else { "MISS" };
    let port_vs_raw = report.port_vs_raw();
    let tcp_vs_port = report.tcp_vs_port();
    println!(
        "port/raw p50 (event) {port_vs_raw:.2}x  target <= {PORT_VS_RAW_TARGET}x  {}",
        verdict(port_vs_raw > 0.0 && port_vs_raw <= PORT_VS_RAW_TARGET)
    );
    println!(
        "tcp/port p50 (event) {tcp_vs_port:.2}x  target >= {TCP_VS_PORT_TARGET}x  {}",
        verdict(tcp_vs_port >= TCP_VS_PORT_TARGET)
    );
    println!(
        "port/raw p50 (poll)  {:.2}x  (for information)",
        ratio(
            report.p50(Transport::Port, Mode::Poll),
            report.p50(Transport::Raw, Mode::Poll)
        )
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn role_specs_round_trip() {
        let case = Case {
            transport: Transport::Raw,
            mode: Mode::Poll,
            kind: Kind::Throughput,
            width: 640,
            height: 480,
            count: 1000,
            rate: 200.0,
            endpoint: "/bench/3/stereo:o".into(),
        };
        assert_eq!(Case::parse(&case.to_spec()).unwrap(), case);
        assert!(Case::parse("raw:poll").is_err());
        assert!(Case::parse("udp:event:latency:1x1:1:1:x").is_err());
    }

    #[test]
    fn markers_tell_frames_apart() {
        let len = 2 * 320 * 240 * 3;
        let mut frame = pattern_frame(len);
        mark(&mut frame, 41);
        assert!(verify(&frame, 41, len).is_ok());
        assert!(verify(&frame, 42, len).is_err());
        assert!(verify(&frame[1..], 41, len).is_err());
        mark(&mut frame, WARM_FLAG | 3);
        assert!(verify(&frame, WARM_FLAG | 3, len).is_ok());
        assert!(verify(&frame, 3, len).is_err());
    }

    #[test]
    fn quantiles_are_nearest_rank() {
        let samples: Vec<u64> = (1..=100).map(|i| i * 1000).collect();
        let s = Stats::of(&samples);
        assert_eq!(s.p50, 50.0);
        assert_eq!(s.p99, 99.0);
        assert_eq!(s.max, 100.0);
        let one = Stats::of(&[7000]);
        assert_eq!((one.p50, one.p99, one.max), (7.0, 7.0, 7.0));
    }
}

//! `iolite port list|read|write|rpc|hz`: the `yarp` companion's port tools.

use std::io::{BufRead, Write};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use iolite_ports::{
    Blobs, Bottle, BottleHeader, BottleText, Cloud, Domain, Image, Joints, JointsHeader, Message,
    MessageKind, PortError, PortName, PortRole, PublisherBuilder, Received, RpcClient, Stereo,
    SubscriberBuilder, blobs_bottle,
};

use crate::cli::PortCommand;

/// Runs one `iolite port` command.
pub fn run(domain: Option<&str>, cmd: PortCommand) -> anyhow::Result<ExitCode> {
    let domain = Domain::from_option(domain)?;
    match cmd {
        PortCommand::List => list(&domain),
        PortCommand::Read {
            name,
            envelope,
            count,
        } => read(&domain, &name, envelope, count),
        PortCommand::Write { name } => write(&domain, &name),
        PortCommand::Rpc {
            name,
            command,
            timeout,
        } => rpc(&domain, &name, &command, Duration::from_secs_f64(timeout)),
        PortCommand::Hz { name, seconds } => hz(&domain, &name, Duration::from_secs_f64(seconds)),
    }
}

fn list(domain: &Domain) -> anyhow::Result<ExitCode> {
    let ports = domain.ports()?;
    if ports.is_empty() {
        eprintln!("no ports are open");
    }
    for p in ports {
        println!("{:<48} {}", p.name, p.role_name());
    }
    Ok(ExitCode::SUCCESS)
}

/// Waits until the port `name` exists and returns its role.
fn await_port(
    domain: &Domain,
    name: &str,
    node: &iolite_ports::Context,
) -> anyhow::Result<PortRole> {
    let mut told = false;
    loop {
        if let Some(info) = domain.find_port(name)? {
            return Ok(info.role);
        }
        if !told {
            eprintln!("waiting for {name} to appear (Ctrl-C to stop)");
            told = true;
        }
        if node.node().wait(Duration::from_millis(200)).is_err() {
            bail!("interrupted while waiting for {name}");
        }
    }
}

fn tool_context(domain: &Domain, tag: &str) -> anyhow::Result<iolite_ports::Context> {
    let name = iolite_ports::ModuleName::new(&format!("/iolite/{tag}{}", std::process::id()))?;
    Ok(iolite_ports::Context::new(name, domain.clone())?)
}

/// How a message is printed by `port read`.
trait Describe: Message + Sized {
    fn describe(m: &Received<Self>) -> String;
}

fn numbers(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| format!("{v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

impl Describe for BottleText {
    fn describe(m: &Received<Self>) -> String {
        String::from_utf8_lossy(m.payload()).into_owned()
    }
}

impl Describe for Joints {
    fn describe(m: &Received<Self>) -> String {
        numbers(m.payload())
    }
}

impl Describe for Image {
    fn describe(m: &Received<Self>) -> String {
        let h = m.header();
        let format = h.info().pixel_format().map_or("unknown", |f| f.yarp_code());
        format!(
            "[image] {}x{} {format} ({} bytes)",
            h.width,
            h.height,
            m.payload().len()
        )
    }
}

impl Describe for Stereo {
    fn describe(m: &Received<Self>) -> String {
        let h = m.header();
        format!(
            "[stereo] left {}x{} @{:.6} right {}x{} @{:.6} head ({}) torso ({})",
            h.left.width,
            h.left.height,
            h.left.stamp,
            h.right.width,
            h.right.height,
            h.right.stamp,
            numbers(&h.head),
            numbers(&h.torso)
        )
    }
}

impl Describe for Cloud {
    fn describe(m: &Received<Self>) -> String {
        format!("[cloud] {} points", m.payload().len())
    }
}

impl Describe for Blobs {
    fn describe(m: &Received<Self>) -> String {
        blobs_bottle(m.payload()).to_string()
    }
}

fn read(
    domain: &Domain,
    name: &str,
    envelope: bool,
    count: Option<u64>,
) -> anyhow::Result<ExitCode> {
    let port = PortName::new(name)?;
    let ctx = tool_context(domain, "read")?;
    let role = await_port(domain, name, &ctx)?;
    let kind = match role {
        PortRole::Stream(kind) => kind,
        PortRole::Rpc => bail!("{name} is an RPC port: use `iolite port rpc {name}`"),
        PortRole::ForeignStream(t) => bail!("{name} carries {t}, which iolite cannot print"),
    };
    let limit = count.unwrap_or(u64::MAX);
    let result = match kind {
        MessageKind::Bottle => read_loop::<BottleText>(&ctx, port, envelope, limit),
        MessageKind::Joints => read_loop::<Joints>(&ctx, port, envelope, limit),
        MessageKind::Image => read_loop::<Image>(&ctx, port, envelope, limit),
        MessageKind::Stereo => read_loop::<Stereo>(&ctx, port, envelope, limit),
        MessageKind::Cloud => read_loop::<Cloud>(&ctx, port, envelope, limit),
        MessageKind::Blobs => read_loop::<Blobs>(&ctx, port, envelope, limit),
    };
    match result {
        Err(e) if e.is_interrupted() => Ok(ExitCode::SUCCESS),
        Err(e) => Err(e.into()),
        Ok(()) => Ok(ExitCode::SUCCESS),
    }
}

fn read_loop<M: Describe>(
    ctx: &iolite_ports::Context,
    port: PortName,
    envelope: bool,
    limit: u64,
) -> Result<(), PortError> {
    let reader = SubscriberBuilder::<M>::new(ctx.node(), port)
        .depth(16)
        .create()?;
    let mut out = std::io::stdout().lock();
    let mut seen = 0;
    while seen < limit {
        let Some(m) = reader.receive(None)? else {
            continue;
        };
        let text = M::describe(&m);
        let e = m.envelope();
        let line = if envelope {
            format!("{} {:.6} {text}", e.seq, e.stamp)
        } else {
            text
        };
        if writeln!(out, "{line}").and_then(|_| out.flush()).is_err() {
            break; // stdout closed (e.g. piped into `head`)
        }
        seen += 1;
    }
    Ok(())
}

fn write(domain: &Domain, name: &str) -> anyhow::Result<ExitCode> {
    let port = PortName::new(name)?;
    let ctx = tool_context(domain, "write")?;
    let kind = match domain.find_port(name)?.map(|p| p.role) {
        None | Some(PortRole::Stream(MessageKind::Bottle)) => MessageKind::Bottle,
        Some(PortRole::Stream(MessageKind::Joints)) => MessageKind::Joints,
        Some(other) => {
            bail!("{name} is a {other:?} port; `port write` sends Bottles or joint values")
        }
    };
    let mut sent = 0u64;
    let mut unread = Unread(false);
    if kind == MessageKind::Bottle {
        let writer = PublisherBuilder::<BottleText>::new(ctx.node(), port).create()?;
        for line in stdin_lines(&ctx) {
            let line = line?;
            match Bottle::parse(line.trim()) {
                Ok(b) => {
                    let text = b.to_string();
                    let readers = writer.publish(BottleHeader::default(), text.as_bytes())?;
                    unread.note(readers, name);
                    sent += 1;
                }
                Err(e) => eprintln!("not sent: {e}"),
            }
        }
    } else {
        let writer = PublisherBuilder::<Joints>::new(ctx.node(), port).create()?;
        for line in stdin_lines(&ctx) {
            let line = line?;
            let values: Result<Vec<f64>, _> = line.split_whitespace().map(str::parse).collect();
            match values {
                Ok(v) if v.iter().all(|x| x.is_finite()) => {
                    unread.note(writer.publish(JointsHeader::default(), &v)?, name);
                    sent += 1;
                }
                _ => eprintln!("not sent: a joint state is a line of finite numbers"),
            }
        }
    }
    // Give readers a moment to take the last message before the port goes away.
    std::thread::sleep(Duration::from_millis(200));
    log::info!("sent {sent} messages on {name}");
    Ok(ExitCode::SUCCESS)
}

/// Lines of standard input until end of file or Ctrl-C / SIGTERM (which iceoryx2's signal
/// handler would otherwise hold back while a read blocks).
fn stdin_lines(ctx: &iolite_ports::Context) -> impl Iterator<Item = anyhow::Result<String>> + '_ {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::stdin().lock().lines() {
            let end = line.is_err();
            if tx.send(line).is_err() || end {
                break;
            }
        }
    });
    std::iter::from_fn(move || {
        loop {
            match rx.recv_timeout(Duration::from_millis(50)) {
                Ok(line) => return Some(line.context("reading standard input")),
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => return None,
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                    if ctx.node().wait(Duration::ZERO).is_err() {
                        return None;
                    }
                }
            }
        }
    })
}

/// Warns once each time the port goes from having readers to having none.
struct Unread(bool);

impl Unread {
    fn note(&mut self, readers: usize, name: &str) {
        if readers == 0 && !self.0 {
            eprintln!("warning: no reader is connected to {name}; messages are not delivered");
        }
        self.0 = readers == 0;
    }
}

fn rpc(
    domain: &Domain,
    name: &str,
    command: &[String],
    timeout: Duration,
) -> anyhow::Result<ExitCode> {
    let port = PortName::new(name)?;
    let ctx = tool_context(domain, "rpc")?;
    let client = open_client(&ctx, port, timeout)?;
    if !command.is_empty() {
        let reply = client.call_text(&command.join(" "), timeout)?;
        println!("{reply}");
        return Ok(ExitCode::SUCCESS);
    }
    let interactive = std::io::IsTerminal::is_terminal(&std::io::stdin());
    let prompt = || {
        if interactive {
            print!(">> ");
            let _ = std::io::stdout().flush();
        }
    };
    prompt();
    for line in stdin_lines(&ctx) {
        let line = line?;
        let line = line.trim();
        if !line.is_empty() {
            match client.call_text(line, timeout) {
                Ok(reply) => println!("Response: {reply}"),
                Err(e) if e.is_interrupted() => break,
                Err(e) => eprintln!("error: {e}"),
            }
        }
        prompt();
    }
    Ok(ExitCode::SUCCESS)
}

/// Connects to an RPC port. A port whose server is still starting (the service exists, its
/// server not yet) is retried until `timeout`; a port nobody has opened fails at once.
fn open_client(
    ctx: &iolite_ports::Context,
    port: PortName,
    timeout: Duration,
) -> anyhow::Result<RpcClient> {
    let start = Instant::now();
    loop {
        match RpcClient::open(ctx.node(), port.clone()) {
            Err(e)
                if matches!(e.kind, iolite_ports::PortErrorKind::NoServer)
                    && start.elapsed() < timeout =>
            {
                if ctx.node().wait(Duration::from_millis(20)).is_err() {
                    bail!("interrupted while waiting for the server of {port}");
                }
            }
            other => return Ok(other?),
        }
    }
}

fn hz(domain: &Domain, name: &str, span: Duration) -> anyhow::Result<ExitCode> {
    let port = PortName::new(name)?;
    let ctx = tool_context(domain, "hz")?;
    let kind = match await_port(domain, name, &ctx)? {
        PortRole::Stream(kind) => kind,
        other => bail!("{name} is not a stream port ({other:?})"),
    };
    let stamps = match kind {
        MessageKind::Bottle => arrivals::<BottleText>(&ctx, port, span),
        MessageKind::Joints => arrivals::<Joints>(&ctx, port, span),
        MessageKind::Image => arrivals::<Image>(&ctx, port, span),
        MessageKind::Stereo => arrivals::<Stereo>(&ctx, port, span),
        MessageKind::Cloud => arrivals::<Cloud>(&ctx, port, span),
        MessageKind::Blobs => arrivals::<Blobs>(&ctx, port, span),
    };
    let stamps = match stamps {
        Err(e) if e.is_interrupted() => return Ok(ExitCode::SUCCESS),
        other => other?,
    };
    println!("{}", rate_summary(&stamps));
    Ok(ExitCode::SUCCESS)
}

/// Arrival times (seconds since the start) of the messages received during `span`.
fn arrivals<M: Message>(
    ctx: &iolite_ports::Context,
    port: PortName,
    span: Duration,
) -> Result<Vec<f64>, PortError> {
    let reader = SubscriberBuilder::<M>::new(ctx.node(), port)
        .depth(16)
        .create()?;
    let start = Instant::now();
    let mut stamps = Vec::new();
    while let Some(left) = span.checked_sub(start.elapsed()) {
        if reader.receive(Some(left))?.is_some() {
            stamps.push(start.elapsed().as_secs_f64());
        }
    }
    Ok(stamps)
}

/// "average rate: 30.01 Hz, period mean 33.32 ms, std 0.25 ms, min .. max .. (N messages)".
fn rate_summary(stamps: &[f64]) -> String {
    if stamps.len() < 2 {
        return format!(
            "{} message(s) received: too few to measure a rate",
            stamps.len()
        );
    }
    let periods: Vec<f64> = stamps.windows(2).map(|w| w[1] - w[0]).collect();
    let n = periods.len() as f64;
    let mean = periods.iter().sum::<f64>() / n;
    let std = (periods.iter().map(|p| (p - mean).powi(2)).sum::<f64>() / n).sqrt();
    let min = periods.iter().copied().fold(f64::INFINITY, f64::min);
    let max = periods.iter().copied().fold(0.0, f64::max);
    format!(
        "average rate: {:.2} Hz, period mean {:.2} ms, std {:.2} ms, min {:.2} ms, max {:.2} ms ({} messages)",
        1.0 / mean,
        mean * 1e3,
        std * 1e3,
        min * 1e3,
        max * 1e3,
        stamps.len()
    )
}

#[cfg(test)]
mod tests {
    use super::rate_summary;

    #[test]
    fn rate_of_a_regular_stream() {
        let stamps: Vec<f64> = (0..31).map(|i| f64::from(i) / 30.0).collect();
        let s = rate_summary(&stamps);
        assert!(s.starts_with("average rate: 30.00 Hz"), "{s}");
        assert!(s.contains("std 0.00 ms"), "{s}");
        assert!(rate_summary(&[1.0]).contains("too few"));
    }
}

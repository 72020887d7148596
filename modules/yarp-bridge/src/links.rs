//! The bridge's links, one thread each: a YARP output imported as an iolite port, an iolite
//! port exported as a YARP output, and RPC both ways. Every link keeps trying to (re)connect
//! while the bridge runs, so a robot's port or the name server may go away and come back.

use std::sync::Arc;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use iolite_ports::{
    Blobs, Bottle, BottleHeader, BottleText, Cloud, Context, Domain, Image, Joints, JointsHeader,
    MessageKind, PortRole, Publisher, RpcClient, RpcServer, Subscriber, blobs_bottle, nack,
};
use iolite_yarp::{
    Content, Delivery, InputPort, NameServer, OutputPort, PixelSink, RpcServerPort, SinkFactory,
    YarpError, YarpVersion,
};

use iolite_ports::link::{LinkHandle, RETRY};

use crate::convert::{self, WireMessage};
use crate::image_sink::SharedMemorySink;

/// How long a link's loop waits for data before checking its connections.
pub const POLL: Duration = Duration::from_millis(100);

/// How long an RPC through the bridge may take.
const RPC_TIMEOUT: Duration = Duration::from_secs(10);

/// What every link needs.
#[derive(Debug, Clone)]
pub struct LinkEnv {
    /// The iolite domain.
    pub domain: Domain,
    /// The YARP name server.
    pub ns: NameServer,
    /// The YARP release's Bottle tags.
    pub version: YarpVersion,
    /// The bridge's name (prefix of its own YARP ports).
    pub module: String,
}

/// A context (iceoryx2 node) of the link's own.
pub fn context(env: &LinkEnv, label: &str) -> Result<Context, String> {
    iolite_ports::link::context(&env.domain, &env.module, label)
}

/// The iolite writer of the image port `name`, sized for images of `len` bytes.
///
/// # Errors
/// Why the port cannot be opened.
pub fn image_publisher(ctx: &Context, name: &str, len: usize) -> Result<Publisher<Image>, String> {
    let e = |e: iolite_ports::PortError| e.to_string();
    ctx.publisher::<Image>(name)
        .map_err(e)?
        .initial_len(len)
        .create()
        .map_err(e)
}

/// An iolite writer of whichever kind the first message had.
enum Republisher {
    Image(Publisher<Image>),
    Joints(Publisher<Joints>),
    Text(Publisher<BottleText>),
}

impl Republisher {
    fn open(ctx: &Context, name: &str, content: &Content) -> Result<Self, String> {
        let e = |e: iolite_ports::PortError| e.to_string();
        Ok(match convert::kind_of(content) {
            MessageKind::Image => {
                let len = match content {
                    Content::Image(i) => i.pixels.len(),
                    Content::Bottle(_) => 1,
                };
                Self::Image(image_publisher(ctx, name, len)?)
            }
            MessageKind::Joints => Self::Joints(ctx.open_publisher::<Joints>(name).map_err(e)?),
            _ => Self::Text(ctx.open_publisher::<BottleText>(name).map_err(e)?),
        })
    }

    fn publish(&self, d: Delivery) -> Result<(), String> {
        let envelope = d.envelope.unwrap_or_default();
        let sent = match (self, &d.content) {
            (Self::Image(p), Content::Image(image)) => p.publish(
                convert::image_header(image.width, image.height, image.format, envelope),
                &image.pixels,
            ),
            (Self::Joints(p), Content::Bottle(items)) => match convert::numbers(items) {
                Some(values) => p.publish(JointsHeader { envelope }, &values),
                None => {
                    return Err(format!(
                        "{} sent a Bottle that is not numbers only; dropped",
                        d.sender
                    ));
                }
            },
            (Self::Text(p), Content::Bottle(items)) => {
                let text = iolite_yarp::items_to_bottle(items).to_string();
                p.publish(BottleHeader { envelope }, text.as_bytes())
            }
            _ => {
                return Err(format!(
                    "{} sent a message of another kind than its first; dropped",
                    d.sender
                ));
            }
        };
        sent.map(drop).map_err(|e| e.to_string())
    }
}

/// Imports the YARP output port `source` as the iolite port of the same name.
pub fn import(env: LinkEnv, source: String, link: LinkHandle) {
    let yarp_name = format!("{}{source}", env.module);
    let Some(ctx) = link.retry(|| context(&env, "import")) else {
        return;
    };
    // Packed images go straight into shared memory on each connection's thread; the rest
    // (Bottles, images that need converting) comes through the inbox to this thread.
    let sinks: SinkFactory = {
        let (env, source, link) = (env.clone(), source.clone(), link.clone());
        Arc::new(move |_sender: &str| {
            Box::new(SharedMemorySink::new(
                env.clone(),
                source.clone(),
                link.clone(),
            )) as Box<dyn PixelSink>
        })
    };
    let Some(input) = link.retry(|| {
        InputPort::open_with_sinks(&env.ns, &yarp_name, env.version, 4, sinks.clone())
            .map_err(|e| e.to_string())
    }) else {
        return;
    };
    let mut out: Option<Republisher> = None;
    let mut checked = Instant::now() - RETRY;
    while !link.stopping() {
        if checked.elapsed() >= RETRY {
            checked = Instant::now();
            report(&link, keep_receiving(&input, &[&source]));
        }
        let Some(d) = input.receive(POLL) else {
            continue;
        };
        if out.is_none() {
            match Republisher::open(&ctx, &source, &d.content) {
                Ok(p) => out = Some(p),
                Err(e) => {
                    link.problem(format!("cannot open the iolite port {source}: {e}"));
                    continue;
                }
            }
        }
        match out.as_ref().map(|p| p.publish(d)) {
            Some(Ok(())) => link.passed(),
            Some(Err(e)) => log::warn!("{source}: {e}"),
            None => {}
        }
    }
}

/// Keeps `input` registered and receiving from every one of `sources`: asks a source that
/// is not sending to connect again. The first failure, as a reason.
pub fn keep_receiving(input: &InputPort, sources: &[&str]) -> Result<(), String> {
    input
        .ensure_registered()
        .map_err(|e| format!("name server: {e}"))?;
    let senders = input.senders();
    for &source in sources {
        if senders.iter().any(|s| s == source) {
            continue;
        }
        match input.connect_from(source) {
            Ok(()) => {}
            Err(YarpError::UnknownPort(_)) => {
                return Err(format!(
                    "waiting for {source} to appear on the YARP network"
                ));
            }
            Err(e) => return Err(format!("cannot connect from {source}: {e}")),
        }
    }
    Ok(())
}

/// Records the outcome of [`keep_receiving`] on the link.
pub fn report(link: &LinkHandle, outcome: Result<(), String>) {
    match outcome {
        Ok(()) => link.connected(),
        Err(why) => link.problem(why),
    }
}

/// An iolite reader of whichever kind the port has.
enum Reader {
    Image(Subscriber<Image>),
    Joints(Subscriber<Joints>),
    Text(Subscriber<BottleText>),
    Blobs(Subscriber<Blobs>),
    Cloud(Subscriber<Cloud>),
}

impl Reader {
    fn open(ctx: &Context, name: &str) -> Result<Self, String> {
        let found = ctx
            .domain()
            .find_port(name)
            .map_err(|e| e.to_string())?
            .ok_or_else(|| format!("waiting for the iolite port {name} to open"))?;
        let e = |e: iolite_ports::PortError| e.to_string();
        Ok(match found.role {
            PortRole::Stream(MessageKind::Image) => {
                Self::Image(ctx.open_subscriber(name).map_err(e)?)
            }
            PortRole::Stream(MessageKind::Joints) => {
                Self::Joints(ctx.open_subscriber(name).map_err(e)?)
            }
            PortRole::Stream(MessageKind::Bottle) => {
                Self::Text(ctx.open_subscriber(name).map_err(e)?)
            }
            PortRole::Stream(MessageKind::Blobs) => {
                Self::Blobs(ctx.open_subscriber(name).map_err(e)?)
            }
            PortRole::Stream(MessageKind::Cloud) => {
                Self::Cloud(ctx.open_subscriber(name).map_err(e)?)
            }
            other => {
                return Err(format!(
                    "{name} is a {other:?} port, which YARP has no form for (export its images instead)"
                ));
            }
        })
    }

    /// Waits for the next message and sends it to `output`'s readers; how many got it, or
    /// `None` on timeout.
    fn forward(
        &self,
        version: YarpVersion,
        output: &OutputPort,
        wire: &mut WireMessage,
    ) -> Result<Option<usize>, String> {
        fn take<M: iolite_ports::Message>(
            s: &Subscriber<M>,
            send: impl FnOnce(&iolite_ports::Received<M>) -> Result<usize, String>,
        ) -> Result<Option<usize>, String> {
            match s.receive(Some(POLL)).map_err(|e| e.to_string())? {
                Some(m) => send(&m).map(Some),
                None => Ok(None),
            }
        }
        let mut bottle =
            |bottle: &Bottle, envelope| output.write(&wire.bottle(bottle, version), Some(envelope));
        match self {
            Self::Image(s) => take(s, |m| {
                let blocks = wire.image(m, version)?;
                Ok(output.write(&blocks, Some(m.envelope())))
            }),
            Self::Joints(s) => take(s, |m| Ok(bottle(&convert::joints_bottle(m), m.envelope()))),
            Self::Text(s) => take(s, |m| Ok(bottle(&convert::text_bottle(m)?, m.envelope()))),
            Self::Blobs(s) => take(s, |m| Ok(bottle(&blobs_bottle(m.payload()), m.envelope()))),
            Self::Cloud(s) => take(s, |m| Ok(bottle(&convert::cloud_bottle(m), m.envelope()))),
        }
    }
}

/// Offers the iolite port `name` as a YARP output port of the same name.
pub fn export(env: LinkEnv, name: String, link: LinkHandle) {
    let Some(ctx) = link.retry(|| context(&env, "export")) else {
        return;
    };
    let Some(output) =
        link.retry(|| OutputPort::open(&env.ns, &name, env.version).map_err(|e| e.to_string()))
    else {
        return;
    };
    let Some(reader) = link.retry(|| Reader::open(&ctx, &name)) else {
        return;
    };
    link.connected();
    let mut wire = WireMessage::default();
    let mut checked = Instant::now();
    while !link.stopping() {
        if checked.elapsed() >= RETRY {
            checked = Instant::now();
            if let Err(e) = output.ensure_registered() {
                link.problem(format!("name server: {e}"));
            } else {
                link.connected();
            }
        }
        match reader.forward(env.version, &output, &mut wire) {
            Ok(Some(readers)) if readers > 0 => link.passed(),
            Ok(_) => {}
            Err(e) => log::warn!("{name}: message not exported: {e}"),
        }
    }
}

type Call = (Bottle, mpsc::Sender<Bottle>);

/// Serves the iolite RPC port `name` as a YARP RPC port of the same name.
pub fn rpc_export(env: LinkEnv, name: String, link: LinkHandle) {
    let Some(ctx) = link.retry(|| context(&env, "rpc-export")) else {
        return;
    };
    let (calls, queue) = mpsc::channel::<Call>();
    let handler: iolite_yarp::RpcHandler = Arc::new(move |request| {
        let (tx, rx) = mpsc::channel();
        let sent = calls.send((request, tx));
        match sent.ok().and_then(|()| rx.recv_timeout(RPC_TIMEOUT).ok()) {
            Some(reply) => reply,
            None => nack("the bridge did not answer in time"),
        }
    });
    let Some(server) = link.retry(|| {
        RpcServerPort::open(&env.ns, &name, env.version, handler.clone()).map_err(|e| e.to_string())
    }) else {
        return;
    };
    let mut client: Option<RpcClient> = None;
    let mut checked = Instant::now() - RETRY;
    while !link.stopping() {
        if checked.elapsed() >= RETRY {
            checked = Instant::now();
            if let Err(e) = server.ensure_registered() {
                link.problem(format!("name server: {e}"));
            }
            if client.is_none() {
                match iolite_ports::PortName::new(&name)
                    .map_err(|e| e.to_string())
                    .and_then(|n| RpcClient::open(ctx.node(), n).map_err(|e| e.to_string()))
                {
                    Ok(c) => {
                        client = Some(c);
                        link.connected();
                    }
                    Err(e) => link.problem(format!("waiting for the iolite RPC port {name}: {e}")),
                }
            }
        }
        let Ok((request, answer)) = queue.recv_timeout(POLL) else {
            continue;
        };
        let reply = match &client {
            Some(c) => c.call(&request, RPC_TIMEOUT).unwrap_or_else(|e| {
                client = None;
                nack(&format!("{name} is unavailable: {e}"))
            }),
            None => nack(&format!("{name} is unavailable")),
        };
        link.passed();
        let _ = answer.send(reply);
    }
}

/// Makes the YARP RPC server `name` callable as the iolite RPC port of the same name.
pub fn rpc_import(env: LinkEnv, name: String, link: LinkHandle) {
    let Some(ctx) = link.retry(|| context(&env, "rpc-import")) else {
        return;
    };
    let Some(server) = link.retry(|| {
        iolite_ports::PortName::new(&name)
            .map_err(|e| e.to_string())
            .and_then(|n| RpcServer::create(ctx.node(), n).map_err(|e| e.to_string()))
    }) else {
        return;
    };
    let from = format!("{}{name}", env.module);
    let mut client = iolite_yarp::RpcClient::new(&env.ns, &name, &from, env.version);
    link.connected();
    while !link.stopping() {
        let served = server.serve_for(POLL, |request| match client.call(request) {
            Ok(reply) => reply,
            Err(e) => nack(&format!("the YARP port {name}: {e}")),
        });
        match served {
            Ok(n) => {
                for _ in 0..n {
                    link.passed();
                }
            }
            Err(e) => link.problem(e),
        }
    }
}

//! The bridge's links, one thread each: a local port exported to zenoh, a remote one
//! imported from it, and RPC both ways. Every link keeps retrying while the bridge runs, so
//! a local module or the other host may go away and come back.
//!
//! Each exported port and each answered RPC port also holds a zenoh liveliness token under
//! its key, so the importing side knows whether a bridge offers it right now.

use std::borrow::Cow;
use std::time::{Duration, Instant};

use iolite_ports::link::{LinkHandle, RETRY, context};
use iolite_ports::{
    Blobs, Bottle, BottleText, Cloud, Context, Domain, Image, Joints, Message, MessageKind,
    PortName, PortRole, RpcClient, RpcServer, Stereo, nack,
};
use zenoh::Wait;
use zenoh::handlers::{FifoChannelHandler, RingChannel};
use zenoh::qos::CongestionControl;
use zenoh::sample::{Sample, SampleKind};

use crate::settings::{Export, ImportPort};
use crate::wire;

/// How long a link's loop waits for data before checking whether it must stop.
pub const POLL: Duration = Duration::from_millis(100);

/// What every link needs.
#[derive(Clone)]
pub struct BridgeEnv {
    /// The iolite domain.
    pub domain: Domain,
    /// The bridge's zenoh session.
    pub session: zenoh::Session,
    /// The bridge's module name (prefix of its links' node names).
    pub module: String,
    /// The first chunk of every key.
    pub key_prefix: String,
    /// How long an RPC through the bridge may take.
    pub rpc_timeout: Duration,
}

impl BridgeEnv {
    /// The zenoh key of an iolite port: `/icub/cam/left` is `iolite/icub/cam/left`.
    pub fn key(&self, port: &str) -> String {
        key_of(&self.key_prefix, port)
    }
}

/// The zenoh key of `port` under `prefix`.
pub fn key_of(prefix: &str, port: &str) -> String {
    format!("{prefix}{port}")
}

/// Runs `$f::<M>(args...)` for the message type `M` of `$kind`.
macro_rules! for_kind {
    ($kind:expr, $f:ident ( $($arg:expr),* )) => {
        match $kind {
            MessageKind::Image => $f::<Image>($($arg),*),
            MessageKind::Stereo => $f::<Stereo>($($arg),*),
            MessageKind::Cloud => $f::<Cloud>($($arg),*),
            MessageKind::Joints => $f::<Joints>($($arg),*),
            MessageKind::Blobs => $f::<Blobs>($($arg),*),
            MessageKind::Bottle => $f::<BottleText>($($arg),*),
        }
    };
}

fn text(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// The message kind of the local streaming port `port`, once it exists.
fn stream_kind(ctx: &Context, port: &str) -> Result<MessageKind, String> {
    match ctx.domain().find_port(port).map_err(text)? {
        Some(info) => match info.role {
            PortRole::Stream(kind) => Ok(kind),
            _ => Err(format!("{port} is not an iolite streaming port")),
        },
        None => Err(format!("waiting for {port} to appear")),
    }
}

/// Exports the local port `spec.port` to zenoh.
pub fn export(env: BridgeEnv, spec: Export, link: LinkHandle) {
    let Some(ctx) = link.retry(|| context(&env.domain, &env.module, "export")) else {
        return;
    };
    let Some(kind) = link.retry(|| stream_kind(&ctx, &spec.port)) else {
        return;
    };
    for_kind!(kind, export_kind(&env, &ctx, &spec, &link));
}

fn export_kind<M: Message>(env: &BridgeEnv, ctx: &Context, spec: &Export, link: &LinkHandle) {
    let depth = if spec.latest_only { 1 } else { 4 };
    let Some(reader) = link.retry(|| {
        ctx.subscriber::<M>(&spec.port)
            .and_then(|b| b.depth(depth).create())
            .map_err(text)
    }) else {
        return;
    };
    let key = env.key(&spec.port);
    let congestion = if spec.latest_only {
        CongestionControl::Drop
    } else {
        CongestionControl::Block
    };
    let Some(publisher) = link.retry(|| {
        env.session
            .declare_publisher(key.clone())
            .congestion_control(congestion)
            .express(true)
            .wait()
            .map_err(text)
    }) else {
        return;
    };
    let Some(_token) = link.retry(|| {
        env.session
            .liveliness()
            .declare_token(key.clone())
            .wait()
            .map_err(text)
    }) else {
        return;
    };
    let period = (spec.max_rate_hz > 0.0).then(|| Duration::from_secs_f64(1.0 / spec.max_rate_hz));
    let mut last_sent: Option<Instant> = None;
    let mut frame_len = 0;
    let mut fallback_logged = false;
    link.connected();
    while !link.stopping() {
        let message = match reader.receive(Some(POLL)) {
            Ok(Some(m)) => m,
            Ok(None) => continue,
            Err(e) => {
                link.problem(e);
                link.pause(RETRY);
                continue;
            }
        };
        // One that came while this one was read is newer still.
        let message = if spec.latest_only {
            reader
                .try_receive_latest()
                .ok()
                .flatten()
                .unwrap_or(message)
        } else {
            message
        };
        if let (Some(p), Some(t)) = (period, last_sent)
            && t.elapsed() < p
        {
            continue;
        }
        let mut frame = Vec::with_capacity(frame_len);
        match wire::encode::<M>(
            message.header(),
            message.payload(),
            spec.compression,
            &mut frame,
        ) {
            Ok(used) if used != spec.compression && !fallback_logged => {
                log::info!(
                    "{}: these messages cannot be compressed; sent raw",
                    spec.port
                );
                fallback_logged = true;
            }
            Ok(_) => {}
            Err(e) => {
                link.problem(e);
                continue;
            }
        }
        drop(message);
        frame_len = frame.len();
        match publisher.put(frame).wait() {
            Ok(()) => {
                last_sent = Some(Instant::now());
                link.connected();
                link.passed();
            }
            Err(e) => link.problem(format!("zenoh put: {e}")),
        }
    }
}

/// Watches the liveliness token of `key`: whether some bridge offers it now.
struct Offered {
    tokens: Option<zenoh::pubsub::Subscriber<FifoChannelHandler<Sample>>>,
    alive: usize,
}

impl Offered {
    fn watch(env: &BridgeEnv, key: &str) -> Self {
        let tokens = env
            .session
            .liveliness()
            .declare_subscriber(key)
            .history(true)
            .wait()
            .map_err(|e| log::warn!("{key}: cannot watch its liveliness: {e}"))
            .ok();
        Self { tokens, alive: 0 }
    }

    /// Reads the token changes that came in; true when some bridge offers the key.
    fn update(&mut self) -> bool {
        let Some(tokens) = &self.tokens else {
            return true;
        };
        while let Ok(Some(s)) = tokens.try_recv() {
            match s.kind() {
                SampleKind::Put => self.alive += 1,
                SampleKind::Delete => self.alive = self.alive.saturating_sub(1),
            }
        }
        self.alive > 0
    }
}

/// Imports the remote port `spec.port` as the local port of the same name.
pub fn import(env: BridgeEnv, spec: ImportPort, link: LinkHandle) {
    let Some(ctx) = link.retry(|| context(&env.domain, &env.module, "import")) else {
        return;
    };
    let key = env.key(&spec.port);
    let capacity = if spec.latest_only { 1 } else { 16 };
    let Some(samples) = link.retry(|| {
        env.session
            .declare_subscriber(key.clone())
            .with(RingChannel::new(capacity))
            .wait()
            .map_err(text)
    }) else {
        return;
    };
    let mut offered = Offered::watch(&env, &key);
    link.problem(format!("waiting for a bridge that exports {}", spec.port));
    // The port is created with the kind of the first message that arrives.
    while !link.stopping() {
        let sample = match samples.recv_timeout(POLL) {
            Ok(Some(s)) => s,
            Ok(None) => {
                if !offered.update() {
                    link.problem(format!("no bridge exports {} now", spec.port));
                }
                continue;
            }
            Err(e) => {
                link.problem(format!("zenoh subscriber: {e}"));
                return;
            }
        };
        let bytes = sample.payload().to_bytes();
        match wire::peek(&bytes) {
            Ok((kind, payload_len)) => {
                for_kind!(
                    kind,
                    import_kind(
                        &ctx,
                        &spec,
                        &link,
                        &samples,
                        &mut offered,
                        &bytes,
                        payload_len
                    )
                );
                return;
            }
            Err(e) => link.problem(format!("{}: {e}", spec.port)),
        }
    }
}

type Samples = zenoh::pubsub::Subscriber<zenoh::handlers::RingChannelHandler<Sample>>;

fn import_kind<M: Message>(
    ctx: &Context,
    spec: &ImportPort,
    link: &LinkHandle,
    samples: &Samples,
    offered: &mut Offered,
    first: &[u8],
    payload_len: usize,
) {
    let elements = payload_len / size_of::<M::Element>().max(1);
    let Some(publisher) = link.retry(|| {
        ctx.publisher::<M>(&spec.port)
            .map(|b| b.initial_len(elements))
            .and_then(|b| b.create())
            .map_err(text)
    }) else {
        return;
    };
    // Decoded from zenoh's own buffer, copied once: into shared memory.
    let republish =
        |bytes: &[u8]| match wire::decode(bytes).and_then(|f| wire::publish(&publisher, &f)) {
            Ok(()) => {
                link.connected();
                link.passed();
            }
            Err(e) => link.problem(format!("{}: {e}", spec.port)),
        };
    republish(first);
    while !link.stopping() {
        match samples.recv_timeout(POLL) {
            Ok(Some(s)) => republish(&s.payload().to_bytes()),
            Ok(None) => {
                if !offered.update() {
                    link.problem(format!("no bridge exports {} now", spec.port));
                }
            }
            Err(e) => {
                link.problem(format!("zenoh subscriber: {e}"));
                return;
            }
        }
    }
}

/// Answers zenoh queries for the local RPC port `port`.
pub fn rpc_export(env: BridgeEnv, port: String, link: LinkHandle) {
    let Some(ctx) = link.retry(|| context(&env.domain, &env.module, "rpc-export")) else {
        return;
    };
    let Some(name) = link.retry(|| PortName::new(&port).map_err(text)) else {
        return;
    };
    let key = env.key(&port);
    let Some(queries) = link.retry(|| {
        env.session
            .declare_queryable(key.clone())
            .wait()
            .map_err(text)
    }) else {
        return;
    };
    let mut client: Option<RpcClient> = None;
    let mut token = None;
    while !link.stopping() {
        if client.is_none() {
            match RpcClient::open(ctx.node(), name.clone()) {
                Ok(c) => {
                    client = Some(c);
                    token = env
                        .session
                        .liveliness()
                        .declare_token(key.clone())
                        .wait()
                        .ok();
                    link.connected();
                }
                Err(e) => {
                    // Not offered while the local server is away.
                    token = None;
                    link.problem(format!("waiting for {port}: {e}"));
                }
            }
        }
        let query = match queries.recv_timeout(if client.is_some() { POLL } else { RETRY }) {
            Ok(Some(q)) => q,
            Ok(None) => continue,
            Err(e) => {
                link.problem(format!("zenoh queryable: {e}"));
                return;
            }
        };
        let request = query
            .payload()
            .map(|p| p.try_to_string().map(Cow::into_owned))
            .transpose();
        let reply = match (request, &client) {
            (Ok(Some(r)), Some(c)) => match c.call_text(&r, env.rpc_timeout) {
                Ok(reply) => {
                    link.passed();
                    reply
                }
                Err(e) => {
                    client = None;
                    nack(&format!("{port} did not answer: {e}")).to_string()
                }
            },
            (Ok(Some(_)), None) => nack(&format!("{port} is not running")).to_string(),
            (Ok(None), _) => nack("an empty request").to_string(),
            (Err(e), _) => nack(&format!("the request is not UTF-8: {e}")).to_string(),
        };
        if let Err(e) = query.reply(key.clone(), reply).wait() {
            link.problem(format!("zenoh reply: {e}"));
        }
    }
    drop(token);
}

/// Serves the remote RPC port `port` here: each request is a zenoh query.
pub fn rpc_import(env: BridgeEnv, port: String, link: LinkHandle) {
    let Some(ctx) = link.retry(|| context(&env.domain, &env.module, "rpc-import")) else {
        return;
    };
    let Some(server) = link.retry(|| {
        PortName::new(&port)
            .map_err(text)
            .and_then(|n| RpcServer::create(ctx.node(), n).map_err(text))
    }) else {
        return;
    };
    let key = env.key(&port);
    let mut offered = Offered::watch(&env, &key);
    while !link.stopping() {
        if offered.update() {
            link.connected();
        } else {
            link.problem(format!("no bridge answers {port} now"));
        }
        let served = server.serve_for(POLL, |request| {
            let reply = forward(&env, &key, &port, request);
            link.passed();
            reply
        });
        if let Err(e) = served {
            link.problem(e);
            link.pause(RETRY);
        }
    }
}

/// One request sent as a zenoh query; the first reply, or a NACK saying why there is none.
fn forward(env: &BridgeEnv, key: &str, port: &str, request: &Bottle) -> Bottle {
    let replies = match env
        .session
        .get(key)
        .payload(request.to_string())
        .timeout(env.rpc_timeout)
        .wait()
    {
        Ok(r) => r,
        Err(e) => return nack(&format!("zenoh query {key}: {e}")),
    };
    match replies.recv() {
        Ok(reply) => match reply.result() {
            Ok(sample) => match sample.payload().try_to_string() {
                Ok(text) => Bottle::parse(text.trim())
                    .unwrap_or_else(|e| nack(&format!("{port} answered a malformed Bottle: {e}"))),
                Err(e) => nack(&format!("{port} answered bytes that are not UTF-8: {e}")),
            },
            Err(e) => nack(&format!(
                "{port}: {}",
                e.payload().try_to_string().unwrap_or_default()
            )),
        },
        Err(_) => nack(&format!(
            "no host answered {port} within {:?}: is its bridge running and exporting it?",
            env.rpc_timeout
        )),
    }
}

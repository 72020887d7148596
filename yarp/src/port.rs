//! YARP ports served by iolite: output ports YARP readers connect to, input ports YARP
//! writers send to, RPC servers `yarp rpc` talks to, and an RPC client for YARP's servers.
//!
//! Each port registers on the name server under its name and listens on a TCP port of its
//! own; every connection is served on a thread of its own, so a slow or hostile peer holds
//! up only itself. A connection that breaks the protocol is closed with a logged reason.

use std::collections::VecDeque;
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iolite_ports::{Bottle, Envelope, Value, Vocab};

use crate::connection::{Command, Connection, Payload, PixelSink};
use crate::wire_image::{IMAGE_HEADER_LEN, decode_image_parts};
use crate::{
    Contact, Item, NameServer, WireImage, YarpError, YarpVersion, decode_bottle, decode_image,
    encode_bottle, items_from_bottle, items_to_bottle, looks_like_image,
};

/// How long a new connection may take to introduce itself.
const GREETING_TIMEOUT: Duration = Duration::from_secs(5);

/// How long a write to a reader, or a request to a server, may block.
const IO_TIMEOUT: Duration = Duration::from_secs(5);

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// What a message carried, decoded.
#[derive(Debug, Clone, PartialEq)]
pub enum Content {
    /// A `yarp::sig::Image`.
    Image(WireImage),
    /// A Bottle (a `yarp::sig::Vector` is a Bottle of floats).
    Bottle(Vec<Item>),
}

impl Content {
    /// Decodes a message's payload: an image when it starts with an image header, else a
    /// Bottle (binary with `version`'s tags, or text).
    ///
    /// # Errors
    /// [`YarpError::Wire`] when the bytes are neither; [`YarpError::Protocol`] for text that
    /// is not a Bottle.
    pub fn decode(payload: Payload, version: YarpVersion) -> Result<Self, YarpError> {
        match payload {
            Payload::Binary(mut blocks)
                if blocks.len() == 2
                    && blocks[0].len() == IMAGE_HEADER_LEN
                    && looks_like_image(&blocks[0]) =>
            {
                let pixels = blocks.pop().unwrap_or_default();
                Ok(Self::Image(decode_image_parts(&blocks[0], pixels)?))
            }
            Payload::Binary(blocks) => {
                let bytes = if blocks.len() == 1 {
                    blocks.into_iter().next().unwrap_or_default()
                } else {
                    blocks.concat()
                };
                if looks_like_image(&bytes) {
                    Ok(Self::Image(decode_image(&bytes)?))
                } else {
                    Ok(Self::Bottle(decode_bottle(&bytes, version)?.0))
                }
            }
            Payload::Text(text) => Bottle::parse(&text)
                .map(|b| Self::Bottle(items_from_bottle(&b)))
                .map_err(|e| YarpError::Protocol(format!("text message {text:?}: {e}"))),
            Payload::Taken => Err(YarpError::Protocol(
                "the image's pixels were taken by a pixel sink".into(),
            )),
        }
    }
}

/// A name-server-registered TCP listener handing each connection to a handler thread.
#[derive(Debug)]
struct Listener {
    name: String,
    ns: NameServer,
    host: String,
    local: SocketAddr,
    stop: Arc<AtomicBool>,
    open: Arc<Mutex<Vec<TcpStream>>>,
    accept: Option<JoinHandle<()>>,
}

type Handler = Arc<dyn Fn(Connection) + Send + Sync>;

impl Listener {
    fn start(ns: &NameServer, name: &str, handler: Handler) -> Result<Self, YarpError> {
        if let Some(c) = ns.query(name)?
            && alive(&c)
        {
            return Err(YarpError::Refused(format!(
                "{name} is already registered by a live port at {}:{}",
                c.host, c.port
            )));
        }
        let host = ns.local_host()?;
        let socket = TcpListener::bind(("0.0.0.0", 0))
            .map_err(|e| YarpError::io(format!("{name}: cannot listen"), e))?;
        let local = socket
            .local_addr()
            .map_err(|e| YarpError::io(format!("{name}: cannot listen"), e))?;
        ns.register(name, &host, local.port())?;
        let stop = Arc::new(AtomicBool::new(false));
        let open: Arc<Mutex<Vec<TcpStream>>> = Arc::default();
        let accept = {
            let (stop, open, name) = (stop.clone(), open.clone(), name.to_owned());
            let thread_name = format!("yarp-accept{name}");
            std::thread::Builder::new()
                .name(thread_name)
                .spawn(move || {
                    for stream in socket.incoming() {
                        if stop.load(Ordering::Acquire) {
                            break;
                        }
                        let Ok(stream) = stream else { continue };
                        let (open, handler, label) = (open.clone(), handler.clone(), name.clone());
                        let spawned = std::thread::Builder::new()
                            .name(format!("yarp-conn{label}"))
                            .spawn(move || {
                                let conn = match Connection::accept(
                                    stream,
                                    local.port(),
                                    GREETING_TIMEOUT,
                                ) {
                                    Ok(c) => c,
                                    Err(e) => {
                                        log::warn!("{label}: refused a connection: {e}");
                                        return;
                                    }
                                };
                                // Kept to close the socket when the handler is done, or
                                // when the port closes: the peer then sees the end at once.
                                let Ok(closer) = conn.shutdown_handle() else {
                                    return;
                                };
                                let id = closer.peer_addr().ok();
                                if let Ok(s) = closer.try_clone() {
                                    lock(&open).push(s);
                                }
                                let _ = conn.set_read_timeout(None);
                                handler(conn);
                                let _ = closer.shutdown(Shutdown::Both);
                                lock(&open).retain(|s| s.peer_addr().ok() != id);
                            });
                        if let Err(e) = spawned {
                            log::warn!("{name}: cannot start a connection thread: {e}");
                        }
                    }
                })
                .map_err(|e| YarpError::io("cannot start a port thread", e))?
        };
        Ok(Self {
            name: name.to_owned(),
            ns: ns.clone(),
            host,
            local,
            stop,
            open,
            accept: Some(accept),
        })
    }

    /// Registers the port again when the name server lost it (it was restarted), or when
    /// its entry points at a port that is gone; never over another live port.
    fn ensure_registered(&self) -> Result<bool, YarpError> {
        let current = self.ns.query(&self.name)?;
        let ours = |c: &Contact| c.port == self.local.port() && c.host == self.host;
        if current.as_ref().is_some_and(|c| ours(c) || alive(c)) {
            return Ok(false);
        }
        self.ns
            .register(&self.name, &self.host, self.local.port())?;
        Ok(true)
    }
}

impl Drop for Listener {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        // Unregister only our own entry: another port may have taken the name since.
        let ours = self
            .ns
            .query(&self.name)
            .ok()
            .flatten()
            .is_some_and(|c| c.port == self.local.port() && c.host == self.host);
        if ours && let Err(e) = self.ns.unregister(&self.name) {
            log::debug!("{}: cannot unregister: {e}", self.name);
        }
        let wake = SocketAddr::new([127, 0, 0, 1].into(), self.local.port());
        let _ = TcpStream::connect_timeout(&wake, Duration::from_millis(500));
        for s in lock(&self.open).drain(..) {
            let _ = s.shutdown(Shutdown::Both);
        }
        if let Some(t) = self.accept.take() {
            let _ = t.join();
        }
    }
}

/// True when something accepts connections where `contact` says.
fn alive(contact: &Contact) -> bool {
    contact
        .socket_addr()
        .is_ok_and(|a| TcpStream::connect_timeout(&a, Duration::from_millis(300)).is_ok())
}

/// Parses an administration target (`"tcp://r"`, `"/r"`) into a port name.
fn admin_target(value: Option<&Value>) -> Option<String> {
    let text = value?.as_word()?.into_owned();
    let name = match text.split_once(":/") {
        Some((_carrier, rest)) => rest.to_owned(),
        None => text,
    };
    name.starts_with('/').then_some(name)
}

fn admin_result(ok: bool, message: String) -> Bottle {
    Bottle::new()
        .with(Value::Int(if ok { 0 } else { -1 }))
        .with(Value::String(format!("{message}\r\n")))
}

fn admin_command(payload: Payload, version: YarpVersion) -> Result<Bottle, YarpError> {
    match Content::decode(payload, version)? {
        Content::Bottle(items) => Ok(items_to_bottle(&items)),
        Content::Image(_) => Err(YarpError::Protocol("an image as an admin command".into())),
    }
}

/// Writes a reply Bottle in the connection's form.
fn reply_with(
    conn: &mut Connection,
    reply: &Bottle,
    version: YarpVersion,
) -> Result<(), YarpError> {
    let mut bytes = Vec::new();
    encode_bottle(&items_from_bottle(reply), version, &mut bytes);
    conn.reply(&bytes, &reply.to_string())
}

/// Serves one connection's messages until it closes: images to `sink` when it takes them,
/// other data to `data`, which returns the reply Bottle for requests; administration to
/// `admin`.
fn serve_connection(
    port: &str,
    mut conn: Connection,
    version: YarpVersion,
    mut sink: Option<Box<dyn PixelSink>>,
    mut data: impl FnMut(&str, Option<Envelope>, Content) -> Option<Bottle>,
    mut admin: impl FnMut(&Bottle) -> Bottle,
) {
    let peer = conn.peer_name().to_owned();
    loop {
        let offer_to = sink.as_mut().map(|s| s.as_mut() as &mut dyn PixelSink);
        let message = match conn.receive_with(offer_to) {
            Ok(m) => m,
            Err(e) if e.is_disconnect() => return,
            Err(e) => {
                log::warn!("{port}: closing the connection from {peer}: {e}");
                return;
            }
        };
        let result = match message.command {
            Command::Quit => {
                let _ = conn.acknowledge();
                return;
            }
            Command::Admin => match admin_command(message.payload, version) {
                Ok(cmd) => reply_with(&mut conn, &admin(&cmd), version),
                Err(e) => Err(e),
            },
            Command::Data { reply, envelope } => {
                let answer = match message.payload {
                    // The sink has the message already.
                    Payload::Taken => Ok(None),
                    payload => Content::decode(payload, version)
                        .map(|content| data(&peer, envelope, content)),
                };
                answer.and_then(|answer| {
                    if reply {
                        reply_with(&mut conn, &answer.unwrap_or_default(), version)
                    } else {
                        conn.acknowledge()
                    }
                })
            }
        };
        if let Err(e) = result {
            if !e.is_disconnect() {
                log::warn!("{port}: closing the connection from {peer}: {e}");
            }
            return;
        }
    }
}

/// One reader of an [`OutputPort`].
#[derive(Debug)]
struct Reader {
    name: String,
    conn: Connection,
}

#[derive(Debug)]
struct OutputShared {
    name: String,
    ns: NameServer,
    readers: Mutex<Vec<Reader>>,
}

impl OutputShared {
    fn add(&self, target: &str) -> Result<(), YarpError> {
        let contact = self.ns.resolve(target)?;
        let conn = Connection::open(contact.socket_addr()?, &self.name, IO_TIMEOUT)?;
        let mut readers = lock(&self.readers);
        readers.retain(|r| r.name != target);
        readers.push(Reader {
            name: target.to_owned(),
            conn,
        });
        log::info!("{}: sending to {target}", self.name);
        Ok(())
    }

    fn remove(&self, target: &str) -> bool {
        let mut readers = lock(&self.readers);
        let before = readers.len();
        let (gone, kept): (Vec<Reader>, Vec<Reader>) =
            readers.drain(..).partition(|r| r.name == target);
        *readers = kept;
        for r in gone {
            r.conn.close();
        }
        readers.len() != before
    }

    fn admin(&self, cmd: &Bottle) -> Bottle {
        let word = cmd
            .get(0)
            .and_then(Value::as_word)
            .unwrap_or_default()
            .into_owned();
        match word.as_str() {
            "add" => match admin_target(cmd.get(1)) {
                Some(target) => match self.add(&target) {
                    Ok(()) => admin_result(
                        true,
                        format!("Added connection from {} to {target}", self.name),
                    ),
                    Err(e) => admin_result(
                        false,
                        format!("Cannot connect {} to {target}: {e}", self.name),
                    ),
                },
                None => admin_result(false, format!("[add] needs a port name: {cmd}")),
            },
            "del" => match admin_target(cmd.get(1)) {
                Some(target) if self.remove(&target) => admin_result(
                    true,
                    format!("Removed connection from {} to {target}", self.name),
                ),
                Some(target) => admin_result(
                    false,
                    format!("No connection from {} to {target}", self.name),
                ),
                None => admin_result(false, format!("[del] needs a port name: {cmd}")),
            },
            "list" => list_reply(
                cmd,
                &self.name,
                &lock(&self.readers)
                    .iter()
                    .map(|r| r.name.clone())
                    .collect::<Vec<_>>(),
                &[],
            ),
            _ => admin_result(
                false,
                format!("{} does not know the admin command {cmd}", self.name),
            ),
        }
    }
}

/// The reply to `[list] [out|in] ["/x"]`.
fn list_reply(cmd: &Bottle, own: &str, outputs: &[String], inputs: &[String]) -> Bottle {
    let out = cmd.get(1).is_some_and(|v| v.is_word("out"));
    let names = if out { outputs } else { inputs };
    match admin_target(cmd.get(2)) {
        Some(other) if names.contains(&other) => {
            let (from, to) = if out {
                (own.to_owned(), other)
            } else {
                (other, own.to_owned())
            };
            Bottle::new()
                .with(Value::List(
                    Bottle::new()
                        .with(Value::String("from".into()))
                        .with(Value::String(from)),
                ))
                .with(Value::List(
                    Bottle::new()
                        .with(Value::String("to".into()))
                        .with(Value::String(to)),
                ))
                .with(Value::List(
                    Bottle::new()
                        .with(Value::String("carrier".into()))
                        .with(Value::String("tcp".into())),
                ))
        }
        Some(_) => Bottle::new(),
        None => names
            .iter()
            .map(|n| Value::String(n.clone()))
            .fold(Bottle::new(), Bottle::with),
    }
}

/// A YARP output port: YARP readers connect to it (`yarp read /r /this`, `yarp connect
/// /this /r`), and every [`OutputPort::write`] goes to each of them.
#[derive(Debug)]
pub struct OutputPort {
    shared: Arc<OutputShared>,
    listener: Listener,
}

impl OutputPort {
    /// Registers `name` on the name server and starts serving it.
    ///
    /// # Errors
    /// [`YarpError`] when the name server cannot be reached or refuses.
    pub fn open(ns: &NameServer, name: &str, version: YarpVersion) -> Result<Self, YarpError> {
        let shared = Arc::new(OutputShared {
            name: name.to_owned(),
            ns: ns.clone(),
            readers: Mutex::default(),
        });
        let handler: Handler = {
            let shared = shared.clone();
            Arc::new(move |conn| {
                let s = shared.clone();
                serve_connection(
                    &shared.name,
                    conn,
                    version,
                    None,
                    |_, _, _| None,
                    |cmd| s.admin(cmd),
                );
            })
        };
        let listener = Listener::start(ns, name, handler)?;
        Ok(Self { shared, listener })
    }

    /// The port's name.
    pub fn name(&self) -> &str {
        &self.shared.name
    }

    /// The readers connected now.
    pub fn readers(&self) -> Vec<String> {
        lock(&self.shared.readers)
            .iter()
            .map(|r| r.name.clone())
            .collect()
    }

    /// Connects this port to the YARP input port `target` (as `yarp connect this target`).
    ///
    /// # Errors
    /// [`YarpError::UnknownPort`] or a connection error.
    pub fn connect_to(&self, target: &str) -> Result<(), YarpError> {
        self.shared.add(target)
    }

    /// Sends one message (its payload `blocks`, stamped with `envelope`) to every reader and
    /// returns how many got it; a reader that fails is dropped, with a logged reason.
    pub fn write(&self, blocks: &[&[u8]], envelope: Option<Envelope>) -> usize {
        let mut readers = lock(&self.shared.readers);
        let command = Command::Data {
            reply: false,
            envelope,
        };
        let mut failed = Vec::new();
        for (i, r) in readers.iter_mut().enumerate() {
            if let Err(e) = r.conn.send(command, blocks) {
                log::info!(
                    "{}: dropping the connection to {}: {e}",
                    self.shared.name,
                    r.name
                );
                failed.push(i);
            }
        }
        for i in failed.into_iter().rev() {
            readers.remove(i);
        }
        readers.len()
    }

    /// Registers the port again if the name server lost it; true when it did.
    ///
    /// # Errors
    /// [`YarpError`] when the name server cannot be reached.
    pub fn ensure_registered(&self) -> Result<bool, YarpError> {
        self.listener.ensure_registered()
    }
}

/// A message received on an [`InputPort`].
#[derive(Debug, Clone, PartialEq)]
pub struct Delivery {
    /// The sending port's name.
    pub sender: String,
    /// The sender's envelope, when it set one.
    pub envelope: Option<Envelope>,
    /// The decoded content.
    pub content: Content,
}

#[derive(Debug)]
struct Inbox {
    queue: Mutex<VecDeque<Delivery>>,
    ready: Condvar,
    capacity: usize,
    dropped: AtomicU64,
    senders: Mutex<Vec<String>>,
}

impl Inbox {
    fn push(&self, d: Delivery) {
        let mut q = lock(&self.queue);
        if q.len() >= self.capacity {
            let _ = q.pop_front();
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
        q.push_back(d);
        self.ready.notify_one();
    }
}

/// Makes the [`PixelSink`] of one connection to an [`InputPort`], given the sender's name.
pub type SinkFactory = Arc<dyn Fn(&str) -> Box<dyn PixelSink> + Send + Sync>;

/// A YARP input port: YARP writers send to it (`yarp write /w /this`, or a robot's output
/// port after [`InputPort::connect_from`]). Messages wait in a bounded queue: when the
/// reader falls behind, the oldest are dropped (counted by [`InputPort::dropped`]) rather
/// than slowing the robot's sender.
#[derive(Debug)]
pub struct InputPort {
    name: String,
    ns: NameServer,
    inbox: Arc<Inbox>,
    listener: Listener,
}

impl InputPort {
    /// Registers `name` and starts receiving; at most `capacity` messages wait.
    ///
    /// # Errors
    /// [`YarpError`] when the name server cannot be reached or refuses.
    pub fn open(
        ns: &NameServer,
        name: &str,
        version: YarpVersion,
        capacity: usize,
    ) -> Result<Self, YarpError> {
        Self::start(ns, name, version, capacity, None)
    }

    /// As [`InputPort::open`], with each connection's images offered to a [`PixelSink`] of
    /// its own, made by `sinks` (given the sender's name) on the connection's thread. Images
    /// a sink takes never reach [`InputPort::receive`].
    ///
    /// # Errors
    /// As [`InputPort::open`].
    pub fn open_with_sinks(
        ns: &NameServer,
        name: &str,
        version: YarpVersion,
        capacity: usize,
        sinks: SinkFactory,
    ) -> Result<Self, YarpError> {
        Self::start(ns, name, version, capacity, Some(sinks))
    }

    fn start(
        ns: &NameServer,
        name: &str,
        version: YarpVersion,
        capacity: usize,
        sinks: Option<SinkFactory>,
    ) -> Result<Self, YarpError> {
        let inbox = Arc::new(Inbox {
            queue: Mutex::default(),
            ready: Condvar::new(),
            capacity: capacity.max(1),
            dropped: AtomicU64::new(0),
            senders: Mutex::default(),
        });
        let handler: Handler = {
            let (inbox, own) = (inbox.clone(), name.to_owned());
            Arc::new(move |conn| {
                let peer = conn.peer_name().to_owned();
                lock(&inbox.senders).push(peer.clone());
                let deliver = |sender: &str, envelope, content| {
                    inbox.push(Delivery {
                        sender: sender.to_owned(),
                        envelope,
                        content,
                    });
                    None
                };
                let admin = |cmd: &Bottle| {
                    let senders = lock(&inbox.senders).clone();
                    if cmd.get(0).is_some_and(|v| v.is_word("list")) {
                        list_reply(cmd, &own, &[], &senders)
                    } else {
                        admin_result(
                            false,
                            format!("{own} is an input port: {cmd} is not served"),
                        )
                    }
                };
                let sink = sinks.as_ref().map(|make| make(&peer));
                serve_connection(&own, conn, version, sink, deliver, admin);
                let mut senders = lock(&inbox.senders);
                if let Some(i) = senders.iter().position(|s| *s == peer) {
                    senders.remove(i);
                }
            })
        };
        let listener = Listener::start(ns, name, handler)?;
        Ok(Self {
            name: name.to_owned(),
            ns: ns.clone(),
            inbox,
            listener,
        })
    }

    /// The port's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The next message, waiting up to `timeout`.
    pub fn receive(&self, timeout: Duration) -> Option<Delivery> {
        let deadline = Instant::now() + timeout;
        let mut q = lock(&self.inbox.queue);
        loop {
            if let Some(d) = q.pop_front() {
                return Some(d);
            }
            let left = deadline.checked_duration_since(Instant::now())?;
            q = self
                .inbox
                .ready
                .wait_timeout(q, left)
                .unwrap_or_else(PoisonError::into_inner)
                .0;
        }
    }

    /// The ports sending to this one now.
    pub fn senders(&self) -> Vec<String> {
        lock(&self.inbox.senders).clone()
    }

    /// Messages dropped because the reader fell behind.
    pub fn dropped(&self) -> u64 {
        self.inbox.dropped.load(Ordering::Relaxed)
    }

    /// Asks the YARP output port `source` to send to this port (as `yarp connect source
    /// this`).
    ///
    /// # Errors
    /// [`YarpError::UnknownPort`] when `source` is not registered; [`YarpError::Refused`]
    /// with the source's reason.
    pub fn connect_from(&self, source: &str) -> Result<(), YarpError> {
        let contact = self.ns.resolve(source)?;
        let mut admin = Connection::open_admin(contact.socket_addr()?, IO_TIMEOUT)?;
        let reply = admin.admin_text(&format!("[add] \"{}\"", self.name))?;
        admin.close();
        let ok = Bottle::parse(&reply)
            .ok()
            .and_then(|b| b.get(0).and_then(Value::as_int))
            == Some(0);
        if ok {
            Ok(())
        } else {
            Err(YarpError::Refused(format!("{source}: {reply}")))
        }
    }

    /// Registers the port again if the name server lost it; true when it did.
    ///
    /// # Errors
    /// [`YarpError`] when the name server cannot be reached.
    pub fn ensure_registered(&self) -> Result<bool, YarpError> {
        self.listener.ensure_registered()
    }
}

/// Answers a request Bottle.
pub type RpcHandler = Arc<dyn Fn(Bottle) -> Bottle + Send + Sync>;

/// A YARP RPC port served by iolite: `yarp rpc /this` and YARP `RpcClient`s call it.
#[derive(Debug)]
pub struct RpcServerPort {
    name: String,
    listener: Listener,
}

impl RpcServerPort {
    /// Registers `name` and answers every request with `handler`.
    ///
    /// # Errors
    /// [`YarpError`] when the name server cannot be reached or refuses.
    pub fn open(
        ns: &NameServer,
        name: &str,
        version: YarpVersion,
        handler: RpcHandler,
    ) -> Result<Self, YarpError> {
        let own = name.to_owned();
        let serve: Handler = Arc::new(move |conn| {
            let h = handler.clone();
            let data = move |_: &str, _, content| match content {
                Content::Bottle(items) => Some(h(items_to_bottle(&items))),
                Content::Image(_) => Some(
                    Bottle::new()
                        .with(Value::Vocab(Vocab::NACK))
                        .with(Value::String("an image is not a request".into())),
                ),
            };
            let admin = |cmd: &Bottle| {
                admin_result(false, format!("{own} is an RPC port: {cmd} is not served"))
            };
            serve_connection(&own, conn, version, None, data, admin);
        });
        let listener = Listener::start(ns, name, serve)?;
        Ok(Self {
            name: name.to_owned(),
            listener,
        })
    }

    /// The port's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Registers the port again if the name server lost it; true when it did.
    ///
    /// # Errors
    /// [`YarpError`] when the name server cannot be reached.
    pub fn ensure_registered(&self) -> Result<bool, YarpError> {
        self.listener.ensure_registered()
    }
}

/// A client of a YARP RPC server (an `RpcServer` or a control board's `rpc:i`). It
/// connects on the first call and again after a failure.
#[derive(Debug)]
pub struct RpcClient {
    ns: NameServer,
    server: String,
    from: String,
    version: YarpVersion,
    conn: Option<Connection>,
    timeout: Duration,
}

impl RpcClient {
    /// A client of `server`, introducing itself as `from`.
    pub fn new(ns: &NameServer, server: &str, from: &str, version: YarpVersion) -> Self {
        Self {
            ns: ns.clone(),
            server: server.to_owned(),
            from: from.to_owned(),
            version,
            conn: None,
            timeout: IO_TIMEOUT,
        }
    }

    /// The server's port name.
    pub fn server(&self) -> &str {
        &self.server
    }

    /// Sends `request` and returns the reply.
    ///
    /// # Errors
    /// [`YarpError::UnknownPort`] when the server is not registered; a connection error
    /// when it does not answer (the next call reconnects).
    pub fn call(&mut self, request: &Bottle) -> Result<Bottle, YarpError> {
        let mut bytes = Vec::new();
        encode_bottle(&items_from_bottle(request), self.version, &mut bytes);
        let conn = match &mut self.conn {
            Some(c) => c,
            None => {
                let contact = self.ns.resolve(&self.server)?;
                self.conn.insert(Connection::open(
                    contact.socket_addr()?,
                    &self.from,
                    self.timeout,
                )?)
            }
        };
        match conn.request(&bytes, self.version) {
            Ok(reply) => Ok(items_to_bottle(&reply)),
            Err(e) => {
                self.conn = None;
                Err(e)
            }
        }
    }
}

impl Drop for RpcClient {
    fn drop(&mut self) {
        if let Some(c) = self.conn.take() {
            c.close();
        }
    }
}

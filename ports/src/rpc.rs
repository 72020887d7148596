//! RPC ports: Bottles in YARP text form over iceoryx2 request-response, as `yarp rpc` speaks.
//!
//! A port `/SFM/rpc` is a request-response service of that name plus two event services
//! (`/SFM/rpc#req` wakes the server, `/SFM/rpc#rep` wakes the clients), so neither side spins.
//! Requests and replies are UTF-8 Bottle text (`Point 160 120` → `ACK 0.31 -0.02 0.05`).

use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::server::Server;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::request_response::PortFactory as RrFactory;

use crate::bottle::{Bottle, Value, Vocab};
use crate::error::{PortError, PortErrorKind, transport};
use crate::name::PortName;
use crate::stream::{drain, wake_listener, wake_notifier};

/// The largest request or reply accepted, in bytes.
pub const MAX_MESSAGE_BYTES: usize = 4 << 20;

/// A reply that says yes: `[ack]` followed by `values`.
pub fn ack(values: impl IntoIterator<Item = Value>) -> Bottle {
    let mut b = Bottle::new().with(Value::Vocab(Vocab::ACK));
    b.extend(values);
    b
}

/// The reply a server sends for a request it cannot read: `[nack] "reason"`.
pub fn nack(reason: &str) -> Bottle {
    let mut b = Bottle::new();
    b.push(Value::Vocab(
        Vocab::new("nack").expect("'nack' is a valid vocab"),
    ));
    b.push(reason);
    b
}

/// What a reply says after its first word, as text (strings unquoted): the reason of a
/// `[nack] "reason"`, the values of an `[ack] ...`.
pub fn reply_reason(reply: &Bottle) -> String {
    reply
        .values()
        .iter()
        .skip(1)
        .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_owned))
        .collect::<Vec<_>>()
        .join(" ")
}

type RpcFactory = RrFactory<ipc::Service, [u8], (), [u8], ()>;

fn service_name(name: &PortName) -> Result<ServiceName, PortError> {
    name.as_str()
        .try_into()
        .map_err(|e| PortError::new(name.as_str(), PortErrorKind::Service(transport(e))))
}

fn wait_error(port: &PortName, e: ListenerWaitError) -> PortError {
    match e {
        ListenerWaitError::InterruptSignal => {
            PortError::new(port.as_str(), PortErrorKind::Interrupted)
        }
        e => PortError::new(port.as_str(), PortErrorKind::Event(transport(e))),
    }
}

/// The serving end of an RPC port.
#[derive(Debug)]
pub struct RpcServer {
    name: PortName,
    _service: RpcFactory,
    server: Server<ipc::Service, [u8], (), [u8], ()>,
    requests: Listener<ipc::Service>,
    replies: Notifier<ipc::Service>,
}

impl RpcServer {
    /// Opens the RPC port `name` for serving.
    ///
    /// # Errors
    /// [`PortError`] when another process already serves the port, or iceoryx2 fails.
    pub fn create(node: &Node<ipc::Service>, name: PortName) -> Result<Self, PortError> {
        let err = |kind| PortError::new(name.as_str(), kind);
        let service = node
            .service_builder(&service_name(&name)?)
            .request_response::<[u8], [u8]>()
            .max_clients(16)
            .max_servers(2)
            .open_or_create()
            .map_err(|e| err(PortErrorKind::Service(transport(e))))?;
        if service.dynamic_config().number_of_servers() > 0 {
            return Err(err(PortErrorKind::Malformed(
                "another process already serves this port".into(),
            )));
        }
        let server = service
            .server_builder()
            .initial_max_slice_len(4096)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| err(PortErrorKind::Endpoint("server", transport(e))))?;
        let requests = wake_listener(node, &name.companion("req"))?;
        let replies = wake_notifier(node, &name.companion("rep"))?;
        Ok(Self {
            name,
            _service: service,
            server,
            requests,
            replies,
        })
    }

    /// The port name.
    pub fn name(&self) -> &PortName {
        &self.name
    }

    /// The listener that fires when a request arrives (to attach to a wait set).
    pub(crate) fn listener(&self) -> &Listener<ipc::Service> {
        &self.requests
    }

    /// Answers every pending request with `handler` and returns how many were answered.
    ///
    /// A request that is not UTF-8 or not a valid Bottle is answered with [`nack`] and a
    /// reason; the handler never sees it.
    ///
    /// # Errors
    /// [`PortError`] when iceoryx2 fails to receive or send (not for bad requests).
    pub fn serve(&self, mut handler: impl FnMut(&Bottle) -> Bottle) -> Result<usize, PortError> {
        drain(&self.requests, self.name.as_str())?;
        let mut answered = 0;
        loop {
            let active = self.server.receive().map_err(|e| {
                PortError::new(self.name.as_str(), PortErrorKind::Receive(transport(e)))
            })?;
            let Some(active) = active else { break };
            let reply = match decode(active.payload()) {
                Ok(request) => {
                    log::debug!("{} <- {request}", self.name);
                    handler(&request)
                }
                Err(reason) => {
                    log::info!("{}: refused a request: {reason}", self.name);
                    nack(&reason)
                }
            };
            let text = reply.to_string();
            let sent = active
                .loan_slice_uninit(text.len())
                .map_err(|e| transport(e))
                .and_then(|r| {
                    r.write_from_slice(text.as_bytes())
                        .send()
                        .map_err(transport)
                });
            match sent {
                Ok(()) => answered += 1,
                // The client may have given up and gone; that is not the server's failure.
                Err(e) => log::debug!("{}: reply not delivered: {e}", self.name),
            }
        }
        if answered > 0 {
            self.replies.notify().map_err(|e| {
                PortError::new(self.name.as_str(), PortErrorKind::Event(transport(e)))
            })?;
        }
        Ok(answered)
    }

    /// Waits up to `timeout` for requests, then answers them as [`RpcServer::serve`] does.
    ///
    /// # Errors
    /// As [`RpcServer::serve`], and [`PortErrorKind::Interrupted`] on a signal.
    pub fn serve_for(
        &self,
        timeout: Duration,
        handler: impl FnMut(&Bottle) -> Bottle,
    ) -> Result<usize, PortError> {
        if !self.server.has_requests().unwrap_or(false) {
            self.requests
                .timed_wait(|_| {}, timeout)
                .map_err(|e| wait_error(&self.name, e))?;
        }
        self.serve(handler)
    }
}

fn decode(bytes: &[u8]) -> Result<Bottle, String> {
    if bytes.len() > MAX_MESSAGE_BYTES {
        return Err(format!("request longer than {MAX_MESSAGE_BYTES} bytes"));
    }
    let text = std::str::from_utf8(bytes).map_err(|e| format!("request is not UTF-8: {e}"))?;
    Bottle::parse(text.trim()).map_err(|e| format!("malformed bottle: {e}"))
}

/// The calling end of an RPC port.
#[derive(Debug)]
pub struct RpcClient {
    name: PortName,
    service: RpcFactory,
    client: Client<ipc::Service, [u8], (), [u8], ()>,
    requests: Notifier<ipc::Service>,
    replies: Listener<ipc::Service>,
}

impl RpcClient {
    /// Connects to the RPC port `name`.
    ///
    /// # Errors
    /// [`PortErrorKind::NotFound`] when no process serves the port; other [`PortError`]s
    /// when iceoryx2 fails.
    pub fn open(node: &Node<ipc::Service>, name: PortName) -> Result<Self, PortError> {
        let err = |kind| PortError::new(name.as_str(), kind);
        let service = node
            .service_builder(&service_name(&name)?)
            .request_response::<[u8], [u8]>()
            .open()
            .map_err(|e| match e {
                RequestResponseOpenError::DoesNotExist => err(PortErrorKind::NotFound),
                e => err(PortErrorKind::Service(transport(e))),
            })?;
        if service.dynamic_config().number_of_servers() == 0 {
            return Err(err(PortErrorKind::NoServer));
        }
        let client = service
            .client_builder()
            .initial_max_slice_len(256)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(|e| err(PortErrorKind::Endpoint("client", transport(e))))?;
        let requests = wake_notifier(node, &name.companion("req"))?;
        let replies = wake_listener(node, &name.companion("rep"))?;
        Ok(Self {
            name,
            service,
            client,
            requests,
            replies,
        })
    }

    /// The port name.
    pub fn name(&self) -> &PortName {
        &self.name
    }

    /// Sends `request` and waits up to `timeout` for the reply.
    ///
    /// # Errors
    /// [`PortErrorKind::Timeout`], [`PortErrorKind::NoServer`] when the server is gone,
    /// [`PortErrorKind::Malformed`] for a reply that is not a Bottle,
    /// [`PortErrorKind::Interrupted`] on a signal.
    pub fn call(&self, request: &Bottle, timeout: Duration) -> Result<Bottle, PortError> {
        let reply = self.call_text(&request.to_string(), timeout)?;
        Bottle::parse(reply.trim()).map_err(|e| {
            PortError::new(
                self.name.as_str(),
                PortErrorKind::Malformed(format!("reply is not a bottle: {e}")),
            )
        })
    }

    /// Sends `text` as is (the server parses it) and returns the reply text.
    ///
    /// # Errors
    /// As [`RpcClient::call`], except that the reply is not parsed.
    pub fn call_text(&self, text: &str, timeout: Duration) -> Result<String, PortError> {
        let err = |kind| PortError::new(self.name.as_str(), kind);
        if text.len() > MAX_MESSAGE_BYTES {
            return Err(err(PortErrorKind::Malformed(format!(
                "request longer than {MAX_MESSAGE_BYTES} bytes"
            ))));
        }
        if self.service.dynamic_config().number_of_servers() == 0 {
            return Err(err(PortErrorKind::NoServer));
        }
        let _ = self.client.update_connections();
        let pending = self
            .client
            .loan_slice_uninit(text.len())
            .map_err(|e| err(PortErrorKind::Loan(text.len(), transport(e))))?
            .write_from_slice(text.as_bytes())
            .send()
            .map_err(|e| err(PortErrorKind::Send(transport(e))))?;
        self.requests
            .notify()
            .map_err(|e| err(PortErrorKind::Event(transport(e))))?;
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(reply) = pending
                .receive()
                .map_err(|e| err(PortErrorKind::Receive(transport(e))))?
            {
                return String::from_utf8(reply.payload().to_vec()).map_err(|e| {
                    err(PortErrorKind::Malformed(format!("reply is not UTF-8: {e}")))
                });
            }
            if !pending.is_connected() || self.service.dynamic_config().number_of_servers() == 0 {
                // The server may have replied and released the request just now.
                if let Some(reply) = pending
                    .receive()
                    .map_err(|e| err(PortErrorKind::Receive(transport(e))))?
                {
                    return String::from_utf8(reply.payload().to_vec()).map_err(|e| {
                        err(PortErrorKind::Malformed(format!("reply is not UTF-8: {e}")))
                    });
                }
                return Err(err(PortErrorKind::NoServer));
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(err(PortErrorKind::Timeout(timeout)));
            }
            self.replies
                .timed_wait(|_| {}, (deadline - now).min(Duration::from_millis(20)))
                .map_err(|e| wait_error(&self.name, e))?;
        }
    }
}

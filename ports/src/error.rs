//! Errors of the port layer.

use std::error::Error as StdError;
use std::time::Duration;

use thiserror::Error;

use crate::name::PortNameError;

/// An iceoryx2 error kept as the source of a [`PortError`].
pub type TransportError = Box<dyn StdError + Send + Sync + 'static>;

/// What went wrong on a port.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum PortErrorKind {
    /// The name is not a valid port name.
    #[error(transparent)]
    Name(#[from] PortNameError),
    /// The shared-memory node of this process could not be created.
    #[error("cannot create the iceoryx2 node")]
    Node(#[source] TransportError),
    /// The iceoryx2 service behind the port could not be opened or created.
    #[error("cannot open or create the port's service")]
    Service(#[source] TransportError),
    /// The port exists but carries another message kind.
    #[error("the port carries {found} messages, not {expected}")]
    WrongKind {
        /// The kind the caller asked for.
        expected: &'static str,
        /// The kind the port carries (its header type name).
        found: String,
    },
    /// The port does not exist (no process has it open).
    #[error("no such port (is the module that owns it running?)")]
    NotFound,
    /// A publisher, subscriber, server, client, notifier or listener could not be created.
    #[error("cannot create the {0}")]
    Endpoint(&'static str, #[source] TransportError),
    /// Shared memory for a message could not be loaned.
    #[error("cannot loan a sample of {0} elements")]
    Loan(usize, #[source] TransportError),
    /// A message could not be sent.
    #[error("cannot send")]
    Send(#[source] TransportError),
    /// A message could not be received.
    #[error("cannot receive")]
    Receive(#[source] TransportError),
    /// Waking up or waiting for the other side failed.
    #[error("cannot signal or wait for an event")]
    Event(#[source] TransportError),
    /// SIGINT or SIGTERM arrived while waiting.
    #[error("interrupted by a signal")]
    Interrupted,
    /// An RPC port has no server.
    #[error("no server answers on this port")]
    NoServer,
    /// No reply arrived in time.
    #[error("no reply within {0:?}")]
    Timeout(Duration),
    /// A message was malformed (not UTF-8, inconsistent header, unparsable reply).
    #[error("malformed message: {0}")]
    Malformed(String),
}

/// An error on a named port.
#[derive(Debug, Error)]
#[error("port {port}: {kind}")]
pub struct PortError {
    /// The port the error happened on.
    pub port: String,
    /// What went wrong.
    #[source]
    pub kind: PortErrorKind,
}

impl PortError {
    /// An error on `port`.
    pub fn new(port: impl Into<String>, kind: PortErrorKind) -> Self {
        let err = Self {
            port: port.into(),
            kind,
        };
        log::debug!("{err}");
        err
    }

    /// Whether a signal (Ctrl-C, SIGTERM) caused the error: the caller should shut down.
    pub fn is_interrupted(&self) -> bool {
        matches!(self.kind, PortErrorKind::Interrupted)
    }
}

/// Boxes an iceoryx2 error as the source of a [`PortError`].
pub(crate) fn transport<E: StdError + Send + Sync + 'static>(e: E) -> TransportError {
    Box::new(e)
}

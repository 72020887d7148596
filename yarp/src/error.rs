//! Why a YARP operation failed.

use std::io;

use thiserror::Error;

use crate::WireError;

/// Why talking to a YARP network failed.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum YarpError {
    /// A socket operation failed.
    #[error("{context}: {source}")]
    Io {
        /// What was being done.
        context: String,
        /// The operating system's error.
        #[source]
        source: io::Error,
    },
    /// No `yarp.conf` names the name server, or it cannot be read.
    #[error("cannot find the YARP name server: {0}")]
    NoNameServer(String),
    /// The name server answered something unexpected or refused.
    #[error("name server: {0}")]
    NameServer(String),
    /// A port is not registered with the name server.
    #[error("no YARP port {0} is registered")]
    UnknownPort(String),
    /// The peer broke YARP's protocol (bad header, oversized message, unknown command).
    #[error("protocol: {0}")]
    Protocol(String),
    /// A Bottle or image could not be decoded or encoded.
    #[error(transparent)]
    Wire(#[from] WireError),
    /// The other side refused a request (an admin command or a connection).
    #[error("refused: {0}")]
    Refused(String),
    /// The connection was closed by the peer.
    #[error("connection closed by the peer")]
    Closed,
}

impl YarpError {
    /// An I/O error with what was being done.
    pub(crate) fn io(context: impl Into<String>, source: io::Error) -> Self {
        Self::Io {
            context: context.into(),
            source,
        }
    }

    /// True when the peer went away (closed or reset the connection).
    pub fn is_disconnect(&self) -> bool {
        match self {
            Self::Closed => true,
            Self::Io { source, .. } => matches!(
                source.kind(),
                io::ErrorKind::UnexpectedEof
                    | io::ErrorKind::ConnectionReset
                    | io::ErrorKind::ConnectionAborted
                    | io::ErrorKind::BrokenPipe
                    | io::ErrorKind::NotConnected
            ),
            _ => false,
        }
    }
}

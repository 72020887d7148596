//! # iolite-ports
//!
//! The port layer every iolite module stands on: YARP-style named ports over iceoryx2
//! shared memory, with no copy between processes.
//!
//! - **Streaming ports** ([`Publisher`], [`Subscriber`]): a `#[repr(C)]` header plus a payload
//!   slice written in place in shared memory (loan, write, send). Readers block until data
//!   arrives (event-driven, no spin) or poll. The message kinds and their byte layouts are in
//!   [`message`].
//! - **RPC ports** ([`RpcServer`], [`RpcClient`]): YARP Bottles in text form ([`Bottle`]).
//! - **The module runtime** ([`Module`], [`run`]): configure / update / respond / interrupt /
//!   close, as YARP's `RFModule`, with clean shutdown on SIGINT and SIGTERM.
//! - **Configuration** ([`ModuleArgs`], [`ResourceFinder`], [`load_settings`]): RON files found
//!   as YARP's ResourceFinder finds them, overridden by `--key value` flags.
//!
//! ```
//! use iolite_ports::{Domain, Image, ImageHeader, ImageInfo, PixelFormat, PortName,
//!                    PublisherBuilder, SubscriberBuilder, Envelope};
//! use std::time::Duration;
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! let domain = Domain::named("doctest_lib")?;
//! let node = domain.node("example")?;
//! let name = PortName::new("/example/img:o")?;
//! let reader = SubscriberBuilder::<Image>::new(&node, name.clone()).create()?;
//! let writer = PublisherBuilder::<Image>::new(&node, name).initial_len(4 * 2 * 3).create()?;
//!
//! let info = ImageInfo::packed(4, 2, PixelFormat::Rgb8, 12.5);
//! let mut loan = writer.loan(info.byte_len())?;          // shared memory, written in place
//! *loan.header_mut() = ImageHeader::new(Envelope { seq: 7, stamp: 12.5 }, info);
//! loan.set_envelope(Envelope { seq: 7, stamp: 12.5 });
//! loan.payload_mut()[0] = 255;
//! loan.send()?;
//!
//! let frame = reader.receive(Some(Duration::from_secs(1)))?.expect("a frame");
//! assert_eq!(frame.envelope().seq, 7);
//! assert_eq!(frame.payload()[0], 255);
//! assert_eq!(frame.header().width, 4);
//! # drop((frame, reader, writer, node));
//! # unsafe { domain.release() }; // the example's private domain is done
//! # Ok(())
//! # }
//! ```
//!
//! The crate has no features; iceoryx2 logs through the `log` facade, so a binary's logger
//! shows both.

pub mod bottle;
mod config;
mod domain;
mod error;
pub mod link;
pub mod message;
mod name;
mod rpc;
mod runtime;
mod stream;

pub use bottle::{Bottle, ParseBottleError, Value, Vocab};
pub use config::{
    ConfigError, ModuleArgs, ResourceFinder, load_settings, setting_text, with_setting,
};
pub use domain::{Domain, MAX_DOMAIN_LEN, PortInfo, PortRole};
pub use error::{PortError, PortErrorKind, TransportError};
pub use message::{
    Blob, Blobs, BlobsHeader, BottleHeader, BottleText, CameraView, Cloud, CloudHeader, Envelope,
    Image, ImageHeader, ImageInfo, Joints, JointsHeader, Message, MessageKind, PixelFormat,
    PointXyzRgb, Stereo, StereoHeader, blobs_bottle,
};
pub use name::{MAX_PORT_NAME_LEN, ModuleName, PortName, PortNameError, PortNameErrorKind};
pub use rpc::{MAX_MESSAGE_BYTES, RpcClient, RpcServer, ack, nack, reply_reason};
pub use runtime::{
    Context, Ending, Flow, Module, ModuleError, Reply, RuntimeError, module_main, reply_to,
    resolve_settings, run, run_configured,
};
pub use stream::{
    Delivery, Loan, LoanUninit, Publisher, PublisherBuilder, Qos, Received, Subscriber,
    SubscriberBuilder, now_stamp,
};

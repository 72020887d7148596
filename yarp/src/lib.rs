//! # iolite-yarp
//!
//! YARP's wire protocol, written against the protocol (no YARP library is linked), so iolite
//! talks to a robot's YARP network and YARP's own tools talk to iolite.
//!
//! - [`wire_bottle`]: Bottle binary encoding with every type tag of YARP 3 and of YARP 4
//!   ([`YarpVersion`] chooses; the two differ on tag 10).
//! - [`wire_image`]: `yarp::sig::Image` encoding (rgb, mono, float; row padding; the YARP 3 and
//!   YARP 4 header forms).
//! - [`NameServer`]: register, query and unregister ports, with the server found as YARP finds
//!   it (`YARP_CONFIG_HOME`/`yarp.conf`) or given.
//! - [`connection`]: the tcp carrier (acknowledgements, envelopes) and the text carriers; a
//!   [`PixelSink`] takes an image's pixels from the socket straight into memory of its own.
//! - Ports: [`OutputPort`], [`InputPort`], [`RpcServerPort`], [`RpcClient`].
//! - [`ControlBoard`]: a robot part's remote control board (position moves, encoders).
//! - [`programs`]: a YARP install's own programs run with the environment YARP needs.

pub mod connection;
mod control_board;
mod error;
mod name_server;
mod port;
pub mod programs;
pub mod wire_bottle;
pub mod wire_image;

pub use connection::{PixelBlock, PixelSink};
pub use control_board::{CheckedMove, ControlBoard, MoveLimits};
pub use error::YarpError;
pub use name_server::{Contact, NameServer};
pub use port::{
    Content, Delivery, InputPort, OutputPort, RpcClient, RpcHandler, RpcServerPort, SinkFactory,
};
pub use wire_bottle::{
    Item, WireError, YarpVersion, decode_bottle, encode_bottle, items_from_bottle, items_to_bottle,
};
pub use wire_image::{
    PackedImage, WireImage, decode_image, encode_image, encode_image_header, looks_like_image,
    packed_image,
};

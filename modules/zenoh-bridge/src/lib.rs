//! # iolite-zenoh-bridge
//!
//! The `zenoh-bridge` module: iolite ports of one host offered to the others over
//! [zenoh](https://zenoh.io), and theirs republished here under the same names, so a module
//! reads a camera of the robot's head PC as if it ran there. Streaming ports cross with their
//! envelope (sequence, capture time) unchanged, images raw, PNG or JPEG per port, with
//! latest-only throttling where the network is slower than the camera; RPC ports cross as
//! zenoh queries. Peers are the endpoints the settings list: no multicast unless asked.
//! Each port runs as one [`iolite_ports::link`] thread that keeps retrying while the bridge
//! runs. The bytes on the wire are [`wire`]'s.

pub mod links;
pub mod module;
pub mod settings;
pub mod wire;

pub use module::ZenohBridgeModule;
pub use settings::ZenohBridgeSettings;

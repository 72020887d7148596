//! The bridge's settings, as the application file or `--from FILE` gives them.

use serde::{Deserialize, Serialize};

use crate::wire::Compression;

/// A local port offered to other hosts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExportPort {
    /// The iolite port (any streaming kind).
    pub port: String,
    /// `none`, `png` (lossless), `jpeg` or `jpeg:QUALITY`: how images cross (8-bit images
    /// only; the rest always crosses raw).
    #[serde(default = "none")]
    pub compression: String,
    /// Send only the newest message when the network is slower than the port: older ones
    /// are dropped here and by zenoh, never queued.
    #[serde(default)]
    pub latest_only: bool,
    /// At most this many messages a second (0: as fast as they come); the newest is sent.
    #[serde(default)]
    pub max_rate_hz: f64,
}

fn none() -> String {
    "none".into()
}

/// A remote port republished here under the same name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImportPort {
    /// The port's name, on the other host and here.
    pub port: String,
    /// Keep only the newest message that arrived, for readers that want the freshest frame.
    #[serde(default)]
    pub latest_only: bool,
}

/// A port given by name alone (defaults for the rest) or in full.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Entry<T> {
    /// `"/icub/cam/left"`.
    Name(String),
    /// `(port: "/icub/cam/left", ...)`.
    Full(T),
}

/// The bridge's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ZenohBridgeSettings {
    /// zenoh's mode: `peer` (default), `client` (through a router) or `router`.
    pub mode: String,
    /// Endpoints to listen on, e.g. `["tcp/0.0.0.0:7447"]`.
    pub listen: Vec<String>,
    /// Endpoints of the other hosts' bridges (or a router), e.g. `["tcp/10.0.0.2:7447"]`;
    /// retried while they are down.
    pub connect: Vec<String>,
    /// Find peers by UDP multicast as well (off: only the endpoints above).
    pub multicast: bool,
    /// The first chunk of every zenoh key: `/icub/cam/left` is `iolite/icub/cam/left`. Two
    /// robots on one network use two prefixes.
    pub key_prefix: String,
    /// Local streaming ports offered to other hosts.
    pub export: Vec<Entry<ExportPort>>,
    /// Remote streaming ports republished here.
    pub import: Vec<Entry<ImportPort>>,
    /// Local RPC ports answered for other hosts (as zenoh queryables).
    pub rpc_export: Vec<String>,
    /// Remote RPC ports served here (each request a zenoh query).
    pub rpc_import: Vec<String>,
    /// Seconds an RPC through the bridge may take.
    pub rpc_timeout: f64,
    /// Any other zenoh setting, by its path in zenoh's configuration and a JSON5 value:
    /// `{"transport/unicast/lowlatency": "true"}`. Applied after the settings above.
    pub zenoh_config: std::collections::BTreeMap<String, String>,
}

impl Default for ZenohBridgeSettings {
    fn default() -> Self {
        Self {
            mode: "peer".into(),
            listen: Vec::new(),
            connect: Vec::new(),
            multicast: false,
            key_prefix: "iolite".into(),
            export: Vec::new(),
            import: Vec::new(),
            rpc_export: Vec::new(),
            rpc_import: Vec::new(),
            rpc_timeout: 10.0,
            zenoh_config: Default::default(),
        }
    }
}

/// An export with its compression parsed.
#[derive(Debug, Clone, PartialEq)]
pub struct Export {
    /// The port.
    pub port: String,
    /// How its images cross.
    pub compression: Compression,
    /// Newest only.
    pub latest_only: bool,
    /// The rate limit, 0 for none.
    pub max_rate_hz: f64,
}

impl ZenohBridgeSettings {
    /// The exports, checked.
    ///
    /// # Errors
    /// A bad compression or rate, with its port.
    pub fn exports(&self) -> Result<Vec<Export>, String> {
        self.export
            .iter()
            .map(|e| {
                let full = match e {
                    Entry::Name(port) => ExportPort {
                        port: port.clone(),
                        compression: none(),
                        latest_only: false,
                        max_rate_hz: 0.0,
                    },
                    Entry::Full(f) => f.clone(),
                };
                if !(full.max_rate_hz >= 0.0 && full.max_rate_hz.is_finite()) {
                    return Err(format!(
                        "export {}: max_rate_hz {} must be 0 or more",
                        full.port, full.max_rate_hz
                    ));
                }
                Ok(Export {
                    compression: Compression::parse(&full.compression)
                        .map_err(|e| format!("export {}: {e}", full.port))?,
                    port: full.port,
                    latest_only: full.latest_only,
                    max_rate_hz: full.max_rate_hz,
                })
            })
            .collect()
    }

    /// The imports, each given in full.
    pub fn imports(&self) -> Vec<ImportPort> {
        self.import
            .iter()
            .map(|e| match e {
                Entry::Name(port) => ImportPort {
                    port: port.clone(),
                    latest_only: false,
                },
                Entry::Full(f) => f.clone(),
            })
            .collect()
    }

    /// zenoh's configuration: the mode, the endpoints, multicast scouting on or off.
    ///
    /// # Errors
    /// A mode or endpoint zenoh refuses.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, String> {
        if !matches!(self.mode.as_str(), "peer" | "client" | "router") {
            return Err(format!("mode {:?}: use peer, client or router", self.mode));
        }
        let mut config = zenoh::Config::default();
        let set = |config: &mut zenoh::Config, key: &str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|e| format!("zenoh setting {key} = {value}: {e}"))
        };
        set(
            &mut config,
            "mode",
            serde_json::json!(self.mode).to_string(),
        )?;
        set(
            &mut config,
            "listen/endpoints",
            serde_json::json!(self.listen).to_string(),
        )?;
        set(
            &mut config,
            "connect/endpoints",
            serde_json::json!(self.connect).to_string(),
        )?;
        set(
            &mut config,
            "scouting/multicast/enabled",
            self.multicast.to_string(),
        )?;
        for (key, value) in &self.zenoh_config {
            set(&mut config, key, value.clone())?;
        }
        Ok(config)
    }
}

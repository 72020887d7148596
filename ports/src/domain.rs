//! Domains (isolated sets of ports), the per-process node, stale-resource cleanup and discovery.

use iceoryx2::config::Config;
use iceoryx2::prelude::*;
use iceoryx2::service::static_config::StaticConfig;

use crate::error::{PortError, PortErrorKind, transport};
use crate::message::MessageKind;

/// A set of ports that see each other. Processes in different domains never connect.
///
/// The default domain is iceoryx2's own (file prefix `iox2_`), so a client using the iceoryx2
/// Python bindings with default settings sees iolite's ports. A named domain uses the prefix
/// `iol<name>_`; tests use one per test so they can run in parallel.
#[derive(Debug, Clone, Default)]
pub struct Domain {
    name: Option<String>,
    config: Config,
}

/// The longest domain name.
pub const MAX_DOMAIN_LEN: usize = 32;

impl Domain {
    /// A named domain: ASCII letters, digits, `-` and `_`, at most [`MAX_DOMAIN_LEN`] bytes.
    ///
    /// # Errors
    /// [`PortErrorKind::Malformed`] for a name outside those rules.
    pub fn named(name: &str) -> Result<Self, PortError> {
        let ok = !name.is_empty()
            && name.len() <= MAX_DOMAIN_LEN
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_');
        if !ok {
            return Err(PortError::new(
                name,
                PortErrorKind::Malformed(format!(
                    "domain names are 1 to {MAX_DOMAIN_LEN} letters, digits, '-' or '_'"
                )),
            ));
        }
        let mut config = Config::default();
        let prefix = format!("iol{name}_");
        config.global.prefix = FileName::new(prefix.as_bytes()).map_err(|e| {
            PortError::new(name, PortErrorKind::Malformed(format!("bad prefix: {e:?}")))
        })?;
        Ok(Self {
            name: Some(name.to_owned()),
            config,
        })
    }

    /// The domain named by `value` (for example `$IOLITE_DOMAIN`), or the default one when
    /// `value` is `None` or empty.
    ///
    /// # Errors
    /// As [`Domain::named`].
    pub fn from_option(value: Option<&str>) -> Result<Self, PortError> {
        match value {
            Some(v) if !v.is_empty() => Self::named(v),
            _ => Ok(Self::default()),
        }
    }

    /// The domain's name; `None` for the default domain.
    pub fn name(&self) -> Option<&str> {
        self.name.as_deref()
    }

    /// The iceoryx2 configuration of the domain.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Creates this process's node, after removing what dead processes left behind.
    ///
    /// `label` names the node in `iox2 node list` (usually the module name).
    ///
    /// # Errors
    /// [`PortErrorKind::Node`] when iceoryx2 cannot create the node.
    pub fn node(&self, label: &str) -> Result<Node<ipc::Service>, PortError> {
        let removed = self.remove_stale_resources();
        if removed > 0 {
            log::info!("removed the resources of {removed} dead process(es)");
        }
        let node_name = NodeName::new(label)
            .map_err(|e| PortError::new(label, PortErrorKind::Node(transport(e))))?;
        NodeBuilder::new()
            .name(&node_name)
            .config(&self.config)
            .create::<ipc::Service>()
            .map_err(|e| PortError::new(label, PortErrorKind::Node(transport(e))))
    }

    /// Removes the shared memory of nodes whose process died (`kill -9`, a crash) and returns
    /// how many were removed.
    pub fn remove_stale_resources(&self) -> usize {
        let mut removed = 0;
        let listed = Node::<ipc::Service>::list(&self.config, |state| {
            if let NodeState::Dead(view) = state {
                match view.try_remove_stale_resources() {
                    Ok(_) => removed += 1,
                    Err(e) => log::debug!("cannot remove a dead node's resources: {e:?}"),
                }
            }
            CallbackProgression::Continue
        });
        if let Err(e) = listed {
            log::debug!("cannot list nodes: {e:?}");
        }
        removed
    }

    /// Releases everything the domain left in shared memory once its work is over: the
    /// resources of dead processes, and the one bookkeeping segment iceoryx2 keeps per domain
    /// for good. Returns the number of dead processes cleaned up.
    ///
    /// # Safety
    /// No process may use the domain any more (the caller owns a private domain, such as a
    /// test's or a benchmark run's, and has stopped every process in it).
    pub unsafe fn release(&self) -> usize {
        let stale = self.remove_stale_resources();
        // SAFETY: the caller guarantees that no process uses the domain.
        let removed =
            unsafe { iceoryx2::testing::remove_global_mgmt_segment::<ipc::Service>(&self.config) };
        if let Err(e) = removed {
            log::debug!("cannot remove the bookkeeping segment of the domain: {e:?}");
        }
        stale
    }

    /// Every port that is open in this domain, sorted by name.
    ///
    /// # Errors
    /// [`PortErrorKind::Service`] when the service directory cannot be read.
    pub fn ports(&self) -> Result<Vec<PortInfo>, PortError> {
        let mut ports = Vec::new();
        ipc::Service::list(&self.config, |details| {
            if let Some(info) = PortInfo::from_static(&details.static_details) {
                ports.push(info);
            }
            CallbackProgression::Continue
        })
        .map_err(|e| PortError::new("*", PortErrorKind::Service(transport(e))))?;
        ports.sort_by(|a, b| a.name.cmp(&b.name));
        ports.dedup_by(|a, b| a.name == b.name && a.role == b.role);
        Ok(ports)
    }

    /// The port called `name`, if it is open.
    ///
    /// # Errors
    /// As [`Domain::ports`].
    pub fn find_port(&self, name: &str) -> Result<Option<PortInfo>, PortError> {
        Ok(self.ports()?.into_iter().find(|p| p.name == name))
    }
}

/// What a port is.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PortRole {
    /// A streaming port carrying messages of a known kind.
    Stream(MessageKind),
    /// A streaming port of a type iolite does not know (another program's service).
    ForeignStream(String),
    /// An RPC port answering Bottles.
    Rpc,
}

/// A port found by discovery.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PortInfo {
    /// The port name.
    pub name: String,
    /// Stream (and of which kind) or RPC.
    pub role: PortRole,
}

impl PortInfo {
    fn from_static(config: &StaticConfig) -> Option<Self> {
        let name = config.name().as_str().to_owned();
        if name.contains('#') {
            return None; // iolite's internal companion services
        }
        use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as Pattern;
        let role = match config.messaging_pattern() {
            Pattern::PublishSubscribe(_) => {
                let details = config.publish_subscribe().message_type_details();
                let type_name = details.user_header.type_name().to_string();
                match MessageKind::from_header_type_name(&type_name) {
                    Some(kind) => PortRole::Stream(kind),
                    None => PortRole::ForeignStream(type_name),
                }
            }
            Pattern::RequestResponse(_) => PortRole::Rpc,
            _ => return None,
        };
        Some(Self { name, role })
    }

    /// A short description of the role (`image`, `rpc`, `foreign(u64)`).
    pub fn role_name(&self) -> String {
        match &self.role {
            PortRole::Stream(k) => k.name().to_owned(),
            PortRole::ForeignStream(t) => format!("foreign({t})"),
            PortRole::Rpc => "rpc".to_owned(),
        }
    }
}

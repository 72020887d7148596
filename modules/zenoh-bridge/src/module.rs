//! The `zenoh-bridge` module.
//!
//! | setting | what |
//! |---|---|
//! | `mode` | zenoh's mode: `peer` (default), `client` or `router` |
//! | `listen` | endpoints to listen on: `["tcp/0.0.0.0:7447"]` |
//! | `connect` | the other hosts' endpoints, retried while they are down: `["tcp/10.0.0.2:7447"]` |
//! | `multicast` | also find peers by UDP multicast scouting (default off) |
//! | `key_prefix` | first chunk of every zenoh key (`iolite`): `/icub/cam/left` is `iolite/icub/cam/left` |
//! | `export` | local streaming ports offered to other hosts: `"/port"` or `(port: "/port", compression: "jpeg:80", latest_only: true, max_rate_hz: 10)` |
//! | `import` | remote streaming ports republished here under the same name: `"/port"` or `(port: "/port", latest_only: true)` |
//! | `rpc_export` | local RPC ports answered for other hosts |
//! | `rpc_import` | remote RPC ports served here under the same name |
//! | `rpc_timeout` | seconds an RPC through the bridge may take (10) |
//! | `zenoh_config` | any other zenoh setting, path to JSON5 value: `{"transport/unicast/lowlatency": "true"}` |
//!
//! RPC on `<name>/rpc`: `status` answers `[ack] ((link state messages [problem]) ...)`.

use std::time::Duration;

use iolite_ports::link::{Link, LinkHandle, status_reply, stopped};
use iolite_ports::{Bottle, Context, Flow, Module, ModuleError, Reply};
use zenoh::Wait;

use crate::links::{self, BridgeEnv};
use crate::settings::ZenohBridgeSettings;

/// The module.
pub struct ZenohBridgeModule {
    links: Vec<Link>,
    session: zenoh::Session,
}

fn setting(e: impl std::fmt::Display) -> ModuleError {
    ModuleError::from(e.to_string())
}

impl Module for ZenohBridgeModule {
    type Settings = ZenohBridgeSettings;
    const DEFAULT_NAME: &'static str = "/zenoh-bridge";

    fn configure(ctx: &Context, s: ZenohBridgeSettings) -> Result<Self, ModuleError> {
        let exports = s.exports().map_err(setting)?;
        let imports = s.imports();
        if !(s.rpc_timeout > 0.0 && s.rpc_timeout.is_finite()) {
            return Err(setting(format!(
                "rpc_timeout {} must be positive",
                s.rpc_timeout
            )));
        }
        let ports = exports
            .iter()
            .map(|e| &e.port)
            .chain(imports.iter().map(|i| &i.port))
            .chain(&s.rpc_export)
            .chain(&s.rpc_import);
        for port in ports {
            iolite_ports::PortName::new(port).map_err(setting)?;
            let key = links::key_of(&s.key_prefix, port);
            if key.contains(['*', '$', '?', '#']) {
                return Err(setting(format!(
                    "{port}: zenoh key {key:?} holds a wildcard: a bridged port is one key"
                )));
            }
            zenoh::key_expr::KeyExpr::try_from(key.clone())
                .map_err(|e| setting(format!("{port}: zenoh key {key:?}: {e}")))?;
        }
        let config = s.zenoh_config().map_err(setting)?;
        let session = zenoh::open(config)
            .wait()
            .map_err(|e| setting(format!("cannot open the zenoh session: {e}")))?;
        let env = BridgeEnv {
            domain: ctx.domain().clone(),
            session: session.clone(),
            module: ctx.name().as_str().to_owned(),
            key_prefix: s.key_prefix.clone(),
            rpc_timeout: Duration::from_secs_f64(s.rpc_timeout),
        };
        let mut started = Vec::new();
        let mut start = |label: String, run: Box<dyn FnOnce(LinkHandle) + Send>| {
            Link::spawn(label, run)
                .map(|l| started.push(l))
                .map_err(|e| setting(format!("cannot start a link: {e}")))
        };
        for e in exports {
            let env = env.clone();
            start(
                format!("export {}", e.port),
                Box::new(move |h| links::export(env, e, h)),
            )?;
        }
        for i in imports {
            let env = env.clone();
            start(
                format!("import {}", i.port),
                Box::new(move |h| links::import(env, i, h)),
            )?;
        }
        for p in s.rpc_export.iter().cloned() {
            let env = env.clone();
            start(
                format!("rpc_export {p}"),
                Box::new(move |h| links::rpc_export(env, p, h)),
            )?;
        }
        for p in s.rpc_import.iter().cloned() {
            let env = env.clone();
            start(
                format!("rpc_import {p}"),
                Box::new(move |h| links::rpc_import(env, p, h)),
            )?;
        }
        log::info!(
            "zenoh {} session {}: {} links, listening on {:?}, connecting to {:?}{}",
            s.mode,
            session.zid(),
            started.len(),
            s.listen,
            s.connect,
            if s.multicast {
                ", multicast scouting on"
            } else {
                ""
            }
        );
        Ok(Self {
            links: started,
            session,
        })
    }

    fn update(&mut self, _ctx: &Context) -> Result<Flow, ModuleError> {
        match stopped(&self.links) {
            Some(why) => Err(ModuleError::from(why)),
            None => Ok(Flow::Continue),
        }
    }

    fn respond(&mut self, _ctx: &Context, cmd: &Bottle) -> Reply {
        match cmd.command().as_deref() {
            Some("status") => Reply::Send(status_reply(&self.links)),
            _ => Reply::Unknown,
        }
    }

    fn help(&self) -> Vec<String> {
        vec!["status: every link, connected or waiting, and its message count".into()]
    }

    fn close(&mut self, _ctx: &Context) -> Result<(), ModuleError> {
        self.links.clear();
        self.session
            .close()
            .wait()
            .map_err(|e| ModuleError::from(format!("closing the zenoh session: {e}")))
    }
}

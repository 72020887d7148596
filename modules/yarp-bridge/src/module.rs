//! The `yarp-bridge` module: iolite ports to and from a live YARP network.
//!
//! | setting | what |
//! |---|---|
//! | `yarp_server` | `Some("host:port")`, or `None` for the server `yarp.conf` names (`YARP_CONFIG_HOME`, as YARP finds it) |
//! | `yarp_version` | 3 or 4: the Bottle type tags of the robot's YARP (they differ on tag 10) |
//! | `import` | YARP output ports republished as iolite ports of the same name: images as images, number lists as joints, other Bottles as Bottle text; YARP's envelope becomes the capture stamp |
//! | `export` | iolite ports offered as YARP output ports of the same name (`yarp read /r /SFM/disp:o`, yarpview) |
//! | `rpc_import` | YARP RPC servers callable from iolite under their name |
//! | `rpc_export` | iolite RPC ports served as YARP RPC ports of the same name (`yarp rpc /cartesian-solver/rpc`) |
//! | `stereo` | cameras and encoders paired into `sfm`'s stereo frames (see [`StereoImport`]) |
//! | `motion` | how `move_arm` and `move` drive the robot's control boards |
//!
//! RPC on `<name>/rpc` (an iolite port, and a YARP one when listed in `rpc_export`):
//!
//! | request | reply |
//! |---|---|
//! | `status` | `[ack] ((link state messages [problem]) ...)` |
//! | `move_arm right\|left (q0 ... q9) [speed]` | `[ack]` once both boards took the move: torso and arm joints of iKin's arm chain, degrees, checked against the model's and the boards' limits and the speed limit first |
//! | `move PART (q0 ...) [speed]` | `[ack]`: the first joints of `<robot>/PART` (or an absolute part name) |

use iolite_ports::{Bottle, Context, Flow, Module, ModuleError, Reply, Value, ack, nack};
use iolite_yarp::{NameServer, YarpVersion};
use serde::{Deserialize, Serialize};

use iolite_ports::link::{Link, LinkHandle, status_reply, stopped};

use crate::links::{self, LinkEnv};
use crate::motion::{MotionSettings, Mover};
use crate::stereo::{self, StereoImport};

/// What a link of one kind runs: its environment, its port, its handle.
type LinkMain = fn(LinkEnv, String, LinkHandle);

/// The module's settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BridgeSettings {
    /// The YARP name server as `host:port`; `None` reads `yarp.conf` as YARP does.
    pub yarp_server: Option<String>,
    /// The YARP release of the robot's network (3 or 4).
    pub yarp_version: YarpVersion,
    /// YARP output ports to republish as iolite ports.
    pub import: Vec<String>,
    /// iolite ports to offer as YARP output ports.
    pub export: Vec<String>,
    /// YARP RPC servers to make callable from iolite.
    pub rpc_import: Vec<String>,
    /// iolite RPC ports to serve as YARP RPC ports.
    pub rpc_export: Vec<String>,
    /// Stereo frames from the robot's cameras and encoders, for `sfm`.
    pub stereo: Option<StereoImport>,
    /// Moving the robot's arms.
    pub motion: MotionSettings,
}

/// The module.
pub struct BridgeModule {
    mover: Mover,
    links: Vec<Link>,
}

fn numbers(v: Option<&Value>) -> Option<Vec<f64>> {
    v?.as_list()?
        .iter()
        .map(|x| x.as_float().filter(|f| f.is_finite()))
        .collect()
}

impl BridgeModule {
    fn move_command(&self, cmd: &Bottle) -> Result<Bottle, String> {
        let word = cmd.command().unwrap_or_default();
        let target = cmd
            .get(1)
            .and_then(Value::as_word)
            .ok_or_else(|| format!("{word} needs a part: {word} right (q0 ...) [speed]"))?;
        let q = numbers(cmd.get(2))
            .ok_or_else(|| format!("{word} needs the joints as a list of numbers (degrees)"))?;
        let speed = cmd
            .get(3)
            .map(|v| {
                v.as_float()
                    .ok_or_else(|| format!("speed {v} is not a number"))
            })
            .transpose()?;
        if word == "move_arm" {
            self.mover.move_arm(&target, &q, speed)?;
        } else {
            self.mover.move_part(&target, &q, speed)?;
        }
        Ok(ack([]))
    }
}

impl Module for BridgeModule {
    type Settings = BridgeSettings;
    const DEFAULT_NAME: &'static str = "/yarp-bridge";

    fn configure(ctx: &Context, s: BridgeSettings) -> Result<Self, ModuleError> {
        let ns = NameServer::locate(s.yarp_server.as_deref())
            .map_err(|e| ModuleError::from(e.to_string()))?;
        let env = LinkEnv {
            domain: ctx.domain().clone(),
            ns: ns.clone(),
            version: s.yarp_version,
            module: ctx.name().as_str().to_owned(),
        };
        let mut links = Vec::new();
        let mut start =
            |label: String, run: Box<dyn FnOnce(LinkHandle) + Send>| -> Result<(), ModuleError> {
                links.push(
                    Link::spawn(label, run)
                        .map_err(|e| ModuleError::from(format!("cannot start a link: {e}")))?,
                );
                Ok(())
            };
        let kinds: [(&str, &[String], LinkMain); 4] = [
            ("import", &s.import, links::import),
            ("export", &s.export, links::export),
            ("rpc_import", &s.rpc_import, links::rpc_import),
            ("rpc_export", &s.rpc_export, links::rpc_export),
        ];
        for (kind, ports, run) in kinds {
            for p in ports {
                let (env, p) = (env.clone(), p.clone());
                start(format!("{kind} {p}"), Box::new(move |h| run(env, p, h)))?;
            }
        }
        if let Some(st) = s.stereo.clone() {
            let env = env.clone();
            start(
                format!("stereo {}", st.port),
                Box::new(move |h| stereo::run(env, st, h)),
            )?;
        }
        log::info!(
            "bridging {} links with the YARP {} name server at {}",
            links.len(),
            s.yarp_version.number(),
            ns.addr()
        );
        Ok(Self {
            mover: Mover {
                ns,
                yarp: s.yarp_version,
                from: format!("{}/motion", ctx.name()),
                settings: s.motion,
            },
            links,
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
            Some("move_arm" | "move") => {
                Reply::Send(self.move_command(cmd).unwrap_or_else(|e| nack(&e)))
            }
            _ => Reply::Unknown,
        }
    }

    fn help(&self) -> Vec<String> {
        vec![
            "status: every link, connected or waiting, and its message count".into(),
            "move_arm right|left (q0 ... q9) [speed]: torso and arm to iKin's arm-chain posture (degrees)".into(),
            "move PART (q0 ...) [speed]: the first joints of <robot>/PART".into(),
        ]
    }

    fn close(&mut self, _ctx: &Context) -> Result<(), ModuleError> {
        self.links.clear();
        Ok(())
    }
}

//! The `iol-manager` module: RPC on `<name>/human:rpc`, as iolStateMachineHandler.
//!
//! | request | reply |
//! |---|---|
//! | `this <name> u v`, `this <name> <blob id>` | `ack <name> <blob id>`: the blob at (u, v) (or with that id) of the current frame is taught as `<name>` |
//! | `what u v` | `ack <name> <distance>`, or `nack "..."` when nothing known is there |
//! | `where <name>` | `ack <name> (u v) (x y z)`: the blob's centre in the image and its points' centroid (root frame, m) |
//! | `grasp <name> [left\|right]` | `ack <hand> (x y z ax ay az theta) (cost c) (ik_pos_err m) (ik_ori_err rad) (frame seq stamp) (ms (cloud c) (superquadric s) (grasp g) (ik i) (total t)) (superquadric ...)` |
//! | `forget <name>`, `forget all` | `ack` |
//! | `names` | `ack (<name> ...)` |
//! | `home` | `ack home`: there is no motor layer to move |
//!
//! Malformed and unknown words get `nack "reason"`; so do unknown objects and every failed
//! stage (the reason names the stage).

use std::path::PathBuf;
use std::time::{Duration, Instant};

use iolite_grasp::{Approach, GraspPlan, Hand, RankedGrasp, RejectedGrasp};
use iolite_overlay::{GraspPicture, tinted_labels};
use iolite_ports::{
    Bottle, Cloud, Context, Flow, Image, Module, ModuleError, PortName, Reply, RpcClient,
    Subscriber, Value, Vocab,
};
use iolite_robots::math::pose_from_wire;
use iolite_segmentation::{GeometricSegmenter, GeometricSettings, Plane, packed_rgb};
use iolite_superquadric::Superquadric;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::classifier::{Classifier, Features};
use crate::frames::{CloudIn, Frame, Frames, ImageIn, LabelsIn};

/// The module's settings: where its inputs come from, whom it asks, and how it names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ManagerSettings {
    /// The left camera image.
    pub image: String,
    /// The segmentation's label image (`lbp-extract` or `mask-segmentation`).
    pub labels: String,
    /// `sfm`'s root-frame cloud.
    pub cloud: String,
    /// find-superquadric's RPC port.
    pub superquadric_rpc: String,
    /// cardinal-points-grasp's RPC port.
    pub grasp_rpc: String,
    /// The cartesian solvers' RPC ports, `{hand}` standing for `left` or `right`.
    pub solver_rpc: String,
    /// The object database's RPC port (`memory`); `None` keeps no database.
    pub memory_rpc: Option<String>,
    /// How long a module may take to answer, seconds.
    pub rpc_timeout: f64,
    /// A blob is named only when its distance to the name's nearest example is at most this
    /// (0 to 1).
    pub max_distance: f64,
    /// Frames of each input kept for pairing.
    pub frames_kept: usize,
    /// A folder where every grasp leaves `grasp-<name>.png` (labels, superquadric,
    /// candidates and the chosen hand frame over the left image) and `object-<name>.ply`
    /// (its cloud); `None` for none.
    pub snapshots: Option<String>,
}

impl Default for ManagerSettings {
    fn default() -> Self {
        Self {
            image: "/icub/camcalib/left/out".into(),
            labels: "/segmentation/labels:o".into(),
            cloud: "/SFM/cloud:o".into(),
            superquadric_rpc: "/find-superquadric/points:rpc".into(),
            grasp_rpc: "/graspProcessor/cmd:rpc".into(),
            solver_rpc: "/cartesianSolver/{hand}_arm/rpc".into(),
            memory_rpc: Some("/memory/rpc".into()),
            rpc_timeout: 5.0,
            max_distance: 0.35,
            frames_kept: 6,
            snapshots: None,
        }
    }
}

/// The module.
pub struct ManagerModule {
    settings: ManagerSettings,
    image_in: Subscriber<Image>,
    labels_in: Subscriber<Image>,
    cloud_in: Subscriber<Cloud>,
    wake: Vec<PortName>,
    frames: Frames,
    classifier: Classifier,
    /// Memory ids of the names taught.
    memory_ids: Vec<(String, i64)>,
    /// RPC clients of the modules asked, by port.
    clients: std::cell::RefCell<std::collections::HashMap<String, RpcClient>>,
    /// The table plane of the last frame grasped in, by its sequence number.
    table: std::cell::RefCell<Option<(u64, Option<Plane>)>>,
}

fn ack(values: impl IntoIterator<Item = Value>) -> Reply {
    Reply::Send(iolite_ports::ack(values))
}

/// The numbers of a reply, after its `[ack]` if any.
fn reply_numbers(b: &Bottle) -> Option<Vec<f64>> {
    let values = b.values();
    let values = match values.first() {
        Some(Value::Vocab(v)) if *v == Vocab::ACK => &values[1..],
        _ => values,
    };
    values.iter().map(Value::as_float).collect()
}

fn is_nack(b: &Bottle) -> Option<String> {
    matches!(b.values().first(), Some(Value::Vocab(v)) if *v == Vocab::NACK)
        .then(|| iolite_ports::reply_reason(b))
}

/// One candidate of `get_ranked_grasps`: `(hand approach step cost c_ori c_width pos_err
/// ori_err (pose))`.
fn ranked_from(v: &Value) -> Option<RankedGrasp> {
    let l = v.as_list()?.values();
    let [
        hand,
        approach,
        step,
        cost,
        c_ori,
        c_width,
        pos_err,
        ori_err,
        pose,
    ] = l
    else {
        return None;
    };
    let pose: [f64; 7] = reply_numbers(pose.as_list()?)?.try_into().ok()?;
    let approach = match approach.as_word()?.as_ref() {
        "top" => Approach::Top,
        "bottom" => Approach::Bottom,
        side => Approach::Side(side.strip_prefix("side")?.parse().ok()?),
    };
    Some(RankedGrasp {
        hand: hand.as_word()?.parse().ok()?,
        approach,
        step_deg: step.as_float()?,
        pose: pose_from_wire(&pose)?,
        lift: 0.0,
        extent: [0.0; 3],
        q: Vec::new(),
        pos_err: pos_err.as_float()?,
        ori_err: ori_err.as_float()?,
        cost_orientation: c_ori.as_float()?,
        cost_width: c_width.as_float()?,
        cost: cost.as_float()?,
        limit_margin: 0.0,
    })
}

/// What `grasp` measured.
struct GraspOutcome {
    hand: Hand,
    pose: [f64; 7],
    cost: f64,
    ik_pos_err: f64,
    ik_ori_err: f64,
    superquadric: Superquadric,
    seq: u64,
    stamp: f64,
    ms: [(&'static str, f64); 5],
}

impl ManagerModule {
    fn timeout(&self) -> Duration {
        Duration::from_secs_f64(self.settings.rpc_timeout.clamp(0.1, 600.0))
    }

    /// Asks the module at `port` and returns its reply, or why there is none: `"<port>
    /// unavailable: ..."` when the module does not answer (not running, restarting, too
    /// slow), `"<port>: <reason>"` when it refuses. Clients are kept from call to call; one
    /// that fails is dropped and the call tried once more on a fresh one (the module may
    /// have been restarted).
    fn ask(&self, ctx: &Context, port: &str, request: &str) -> Result<Bottle, String> {
        let mut clients = self.clients.borrow_mut();
        let mut last_error = String::new();
        let mut text = None;
        for _ in 0..2 {
            let client = match clients.entry(port.to_owned()) {
                std::collections::hash_map::Entry::Occupied(e) => e.into_mut(),
                std::collections::hash_map::Entry::Vacant(e) => {
                    let name = PortName::new(port).map_err(|e| format!("{port}: {e}"))?;
                    match RpcClient::open(ctx.node(), name) {
                        Ok(c) => e.insert(c),
                        Err(err) => return Err(format!("{port} unavailable: {err}")),
                    }
                }
            };
            match client.call_text(request, self.timeout()) {
                Ok(t) => {
                    text = Some(t);
                    break;
                }
                Err(e) => {
                    last_error = format!("{port} unavailable: {e}");
                    clients.remove(port);
                }
            }
        }
        let text = text.ok_or(last_error)?;
        let reply = Bottle::parse(text.trim()).map_err(|e| format!("{port}: {e}"))?;
        match is_nack(&reply) {
            Some(reason) => Err(format!("{port}: {reason}")),
            None => Ok(reply),
        }
    }

    fn drain(&mut self) -> Result<(), ModuleError> {
        while let Some(m) = self.image_in.try_receive()? {
            let info = m.header().info();
            let mut rgb = Vec::new();
            if packed_rgb(&info, m.payload(), &mut rgb).is_ok() {
                self.frames.add_image(ImageIn {
                    envelope: m.envelope(),
                    width: info.width,
                    height: info.height,
                    rgb,
                });
            }
        }
        while let Some(m) = self.labels_in.try_receive()? {
            let info = m.header().info();
            if info.is_consistent(m.payload().len())
                && info.row_bytes == info.width
                && info.pixel_format() == Some(iolite_ports::PixelFormat::Mono8)
            {
                self.frames.add_labels(LabelsIn {
                    envelope: m.envelope(),
                    width: info.width,
                    height: info.height,
                    ids: m.payload().to_vec(),
                });
            }
        }
        while let Some(m) = self.cloud_in.try_receive()? {
            self.frames.add_cloud(CloudIn {
                envelope: m.envelope(),
                view: m.header().view,
                points: m.payload().to_vec(),
            });
        }
        Ok(())
    }

    fn frame(&self) -> Result<Frame<'_>, String> {
        self.frames.newest().ok_or_else(|| {
            let (i, l, c) = self.frames.counts();
            format!(
                "no complete frame yet ({i} images, {l} label images, {c} clouds received from {}, {}, {})",
                self.settings.image, self.settings.labels, self.settings.cloud
            )
        })
    }

    /// The table's height under (x, y) in `frame`: its plane fitted to the whole cloud
    /// (RANSAC, as mask-segmentation does), once per frame; `None` when the cloud shows no
    /// table.
    fn table_under(&self, frame: &Frame<'_>, x: f64, y: f64) -> Option<f64> {
        let seq = frame.envelope().seq;
        let mut cache = self.table.borrow_mut();
        if cache.as_ref().is_none_or(|(s, _)| *s != seq) {
            let points: Vec<[f32; 3]> =
                frame.cloud.points.iter().map(|p| [p.x, p.y, p.z]).collect();
            let camera = Vector3::from(frame.cloud.view.translation);
            let plane = GeometricSegmenter::new(GeometricSettings::default())
                .ok()
                .and_then(|mut g| g.fit_table(&points, camera));
            *cache = Some((seq, plane));
        }
        cache.as_ref().and_then(|(_, p)| *p)?.z_at(x, y)
    }

    /// The blob of the current frame named `name`: the one nearest its examples.
    fn find_blob(&self, frame: &Frame<'_>, name: &str) -> Result<u8, String> {
        if !self.classifier.knows(name) {
            return Err(format!(
                "I do not know {name:?}: teach it with this {name} u v"
            ));
        }
        let width = frame.image.width as usize;
        frame
            .blob_ids()
            .into_iter()
            .filter_map(|id| {
                let f = Features::of_blob(&frame.image.rgb, &frame.labels.ids, width, id)?;
                // The blob goes to the name it is nearest to, and must be near enough.
                let (nearest, _) = self.classifier.classify(&f)?;
                let d = self.classifier.distance_to(name, &f)?;
                (nearest == name && d <= self.settings.max_distance).then_some((id, d))
            })
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(id, _)| id)
            .ok_or_else(|| format!("no {name} in view"))
    }

    /// Records `name` at root-frame position `c` in the object database.
    fn remember(&mut self, ctx: &Context, name: &str, c: [f64; 3]) {
        let Some(port) = self.settings.memory_rpc.clone() else {
            return;
        };
        let props = format!(
            "(name {name}) (entity object) (position_3d ({} {} {}))",
            c[0], c[1], c[2]
        );
        let known = self
            .memory_ids
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, i)| *i);
        let result = match known {
            Some(i) => self
                .ask(ctx, &port, &format!("set ((id {i}) {props})"))
                .map(|_| i),
            None => self
                .ask(ctx, &port, &format!("add ({props})"))
                .and_then(|b| {
                    b.values()
                        .iter()
                        .filter_map(Value::as_list)
                        .find_map(|l| match l.values() {
                            [k, v] if k.as_word().as_deref() == Some("id") => v.as_int(),
                            _ => None,
                        })
                        .ok_or_else(|| format!("{port}: no id in ({b})"))
                }),
        };
        match result {
            Ok(i) if known.is_none() => self.memory_ids.push((name.to_owned(), i)),
            Ok(_) => {}
            Err(why) => log::warn!("memory: {why}"),
        }
    }

    fn grasp(&self, ctx: &Context, name: &str, hand: Option<Hand>) -> Result<GraspOutcome, String> {
        let start = Instant::now();
        if !self.classifier.knows(name) {
            return Err(format!(
                "I do not know {name:?}: teach it with this {name} u v"
            ));
        }
        let frame = self.frame()?;
        let id = self.find_blob(&frame, name)?;
        let points = frame.points_of(id);
        let c = centroid(&points);
        let table = self.table_under(&frame, c[0], c[1]);
        let t_cloud = start.elapsed();
        if points.len() < 15 {
            return Err(format!(
                "{name}: only {} cloud points in its blob (sfm found little texture there)",
                points.len()
            ));
        }
        let mut request = String::with_capacity(points.len() * 32 + 32);
        request.push_str("fit");
        if let Some(z) = table {
            request.push_str(&format!(" (table {z})"));
        }
        for p in &points {
            request.push_str(&format!(" ({:.5} {:.5} {:.5})", p.x, p.y, p.z));
        }
        let reply = self
            .ask(ctx, &self.settings.superquadric_rpc, &request)
            .map_err(|e| format!("superquadric: {e}"))?;
        let numbers = reply_numbers(&reply).unwrap_or_default();
        let sq = Superquadric::from_reply(&numbers)
            .ok_or_else(|| format!("superquadric: unexpected reply ({reply})"))?;
        let t_sq = start.elapsed();
        let hand_word = hand.map_or("any", Hand::word);
        let reply = self
            .ask(
                ctx,
                &self.settings.grasp_rpc,
                &format!("get_ranked_grasps ({}) {hand_word}", numbers_text(&numbers)),
            )
            .map_err(|e| format!("grasp: {e}"))?;
        let ranked: Vec<RankedGrasp> = reply
            .values()
            .iter()
            .filter_map(Value::as_list)
            .flat_map(|l| l.values().iter().filter_map(ranked_from))
            .collect();
        let best = ranked
            .first()
            .cloned()
            .ok_or_else(|| format!("grasp: no candidate in the reply ({reply})"))?;
        let t_grasp = start.elapsed();
        let pose = iolite_robots::math::pose_to_wire(&best.pose);
        let solver = self.settings.solver_rpc.replace("{hand}", best.hand.word());
        let reply = self
            .ask(
                ctx,
                &solver,
                &format!("[ask] ([xd] ({})) ([pose] [full])", numbers_text(&pose)),
            )
            .map_err(|e| format!("ik: {e}"))?;
        let reached = reply
            .values()
            .iter()
            .filter_map(Value::as_list)
            .find_map(|l| match l.values() {
                [k, Value::List(x)] if k.as_word().as_deref() == Some("x") => {
                    let x: [f64; 7] = reply_numbers(x)?.try_into().ok()?;
                    pose_from_wire(&x)
                }
                _ => None,
            })
            .ok_or_else(|| format!("ik: no reached pose in ({reply})"))?;
        let ik_pos_err = (reached.translation.vector - best.pose.translation.vector).norm();
        let ik_ori_err = reached.rotation.angle_to(&best.pose.rotation);
        let t_ik = start.elapsed();
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let outcome = GraspOutcome {
            hand: best.hand,
            pose,
            cost: best.cost,
            ik_pos_err,
            ik_ori_err,
            superquadric: sq,
            seq: frame.envelope().seq,
            stamp: frame.envelope().stamp,
            ms: [
                ("cloud", ms(t_cloud)),
                ("superquadric", ms(t_sq - t_cloud)),
                ("grasp", ms(t_grasp - t_sq)),
                ("ik", ms(t_ik - t_grasp)),
                ("total", ms(t_ik)),
            ],
        };
        log::info!(
            "grasp {name}: frame {} (stamp {:.6}), blob {id}, {} points; {} {:?}; ik error {:.1} mm {:.2} deg; ms {:?}",
            outcome.seq,
            outcome.stamp,
            points.len(),
            best.hand,
            best.approach,
            ik_pos_err * 1e3,
            ik_ori_err.to_degrees(),
            outcome.ms
        );
        if let Some(dir) = &self.settings.snapshots {
            let plan = GraspPlan {
                ranked,
                rejected: Vec::<RejectedGrasp>::new(),
                time_ms: 0.0,
            };
            if let Err(why) = snapshot(&PathBuf::from(dir), name, &frame, &points, &sq, &plan) {
                log::warn!("snapshot of {name}: {why}");
            }
        }
        Ok(outcome)
    }

    fn answer(&mut self, ctx: &Context, words: &[Value]) -> Result<Reply, String> {
        let word = |i: usize| {
            words
                .get(i)
                .and_then(Value::as_word)
                .map(|w| w.into_owned())
        };
        let number = |i: usize| words.get(i).and_then(Value::as_float);
        let pixel = |i: usize| -> Result<(u32, u32), String> {
            match (number(i), number(i + 1)) {
                (Some(u), Some(v)) if u >= 0.0 && v >= 0.0 && u.is_finite() && v.is_finite() => {
                    Ok((u.round() as u32, v.round() as u32))
                }
                _ => Err("expected a pixel: u v".into()),
            }
        };
        let verb = word(0).ok_or("expected a word: grasp, where, what, this, forget, home")?;
        match verb.as_str() {
            "this" => {
                let name = word(1)
                    .filter(|n| n.parse::<f64>().is_err())
                    .ok_or("this <name> u v")?;
                /// What `this` points at.
                enum Pointed {
                    Blob(u8),
                    Pixel(u32, u32),
                }
                let pointed = match words.len() {
                    3 => Pointed::Blob(
                        number(2)
                            .filter(|i| (1.0..=255.0).contains(i) && i.fract() == 0.0)
                            .map(|i| i as u8)
                            .ok_or("this <name> <blob id 1-255>")?,
                    ),
                    4 => {
                        let (u, v) = pixel(2)?;
                        Pointed::Pixel(u, v)
                    }
                    _ => return Err("this <name> u v, or this <name> <blob id>".into()),
                };
                let frame = self.frame()?;
                let id = match pointed {
                    Pointed::Blob(id) => id,
                    Pointed::Pixel(u, v) => blob_at(&frame, u, v)?,
                };
                let features = Features::of_blob(
                    &frame.image.rgb,
                    &frame.labels.ids,
                    frame.image.width as usize,
                    id,
                )
                .ok_or_else(|| format!("no blob {id} in the current frame"))?;
                let position = centroid(&frame.points_of(id));
                self.classifier.teach(&name, features);
                self.remember(ctx, &name, position);
                log::info!("learnt {name} from blob {id}");
                Ok(ack([Value::from(name), Value::Int(i64::from(id))]))
            }
            "what" => {
                let (u, v) = pixel(1)?;
                let frame = self.frame()?;
                let id = blob_at(&frame, u, v)?;
                let f = Features::of_blob(
                    &frame.image.rgb,
                    &frame.labels.ids,
                    frame.image.width as usize,
                    id,
                )
                .ok_or("empty blob")?;
                match self.classifier.classify(&f) {
                    Some((n, d)) if d <= self.settings.max_distance => {
                        Ok(ack([Value::from(n), Value::Float(d)]))
                    }
                    _ => Err(format!("I do not know the object at ({u}, {v})")),
                }
            }
            "where" => {
                let name = word(1).ok_or("where <name>")?;
                let frame = self.frame()?;
                let id = self.find_blob(&frame, &name)?;
                let (mut su, mut sv, mut n) = (0.0f64, 0.0f64, 0.0f64);
                for (i, &l) in frame.labels.ids.iter().enumerate() {
                    if l == id {
                        su += (i % frame.labels.width as usize) as f64;
                        sv += (i / frame.labels.width as usize) as f64;
                        n += 1.0;
                    }
                }
                let c = centroid(&frame.points_of(id));
                Ok(ack([
                    Value::from(name),
                    Value::floats(&[su / n.max(1.0), sv / n.max(1.0)]),
                    Value::floats(&c),
                ]))
            }
            "grasp" => {
                let name = word(1).ok_or("grasp <name> [left|right]")?;
                let hand = match word(2).as_deref() {
                    None => None,
                    Some(h) => Some(h.parse::<Hand>()?),
                };
                if words.len() > 3 {
                    return Err("grasp <name> [left|right]".into());
                }
                let o = self.grasp(ctx, &name, hand)?;
                let sq = &o.superquadric;
                let mut ms = Bottle::new().with("ms");
                for (k, v) in o.ms {
                    ms.push(Value::keyed(k, v));
                }
                Ok(ack([
                    Value::from(o.hand.word()),
                    Value::floats(&o.pose),
                    Value::keyed("cost", o.cost),
                    Value::keyed("ik_pos_err", o.ik_pos_err),
                    Value::keyed("ik_ori_err", o.ik_ori_err),
                    Value::List(Bottle::new().with("frame").with(o.seq as i64).with(o.stamp)),
                    Value::List(ms),
                    Value::List(
                        Bottle::new()
                            .with("superquadric")
                            .with(Value::List(Bottle::parse(&sq.reply()).unwrap_or_default())),
                    ),
                ]))
            }
            "forget" => {
                let name = word(1).ok_or("forget <name>|all")?;
                if name == "all" {
                    self.classifier.clear();
                    self.memory_ids.clear();
                    return Ok(ack([Value::from("all")]));
                }
                if !self.classifier.forget(&name) {
                    return Err(format!("I do not know {name:?}"));
                }
                if let (Some(port), Some(pos)) = (
                    self.settings.memory_rpc.clone(),
                    self.memory_ids.iter().position(|(n, _)| *n == name),
                ) {
                    let (_, i) = self.memory_ids.remove(pos);
                    if let Err(why) = self.ask(ctx, &port, &format!("del ((id {i}))")) {
                        log::warn!("memory: {why}");
                    }
                }
                Ok(ack([Value::from(name)]))
            }
            "names" => Ok(ack([Value::List(
                self.classifier
                    .names()
                    .into_iter()
                    .map(Value::from)
                    .collect(),
            )])),
            "home" => Ok(ack([Value::from("home")])),
            other => Err(format!(
                "unknown command {other:?}: grasp, where, what, this, forget, names, home"
            )),
        }
    }
}

/// The blob at pixel (u, v) of `frame`, or why there is none.
fn blob_at(frame: &Frame<'_>, u: u32, v: u32) -> Result<u8, String> {
    match frame.id_at(u, v) {
        Some(0) => Err(format!("no object at ({u}, {v})")),
        Some(id) => Ok(id),
        None => Err(format!("({u}, {v}) is outside the image")),
    }
}

/// The mean of `points` (root frame, m); the origin for none.
fn centroid(points: &[iolite_ports::PointXyzRgb]) -> [f64; 3] {
    let n = points.len().max(1) as f64;
    points.iter().fold([0.0; 3], |a, p| {
        [
            a[0] + f64::from(p.x) / n,
            a[1] + f64::from(p.y) / n,
            a[2] + f64::from(p.z) / n,
        ]
    })
}

/// The numbers as Bottle text.
fn numbers_text(n: &[f64]) -> String {
    n.iter()
        .map(|v| format!("{v}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// Writes `grasp-<name>.png` and `object-<name>.ply` into `dir`.
fn snapshot(
    dir: &std::path::Path,
    name: &str,
    frame: &Frame<'_>,
    points: &[iolite_ports::PointXyzRgb],
    sq: &Superquadric,
    plan: &GraspPlan,
) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let (w, h) = (frame.image.width, frame.image.height);
    let base = image::RgbImage::from_raw(w, h, frame.image.rgb.clone()).ok_or("image size")?;
    let gray = image::GrayImage::from_raw(w, h, frame.labels.ids.clone()).ok_or("label size")?;
    let view = frame.cloud.view;
    let project = |p: &Vector3<f64>| view.project([p.x as f32, p.y as f32, p.z as f32]);
    let mut picture = GraspPicture::new(&tinted_labels(&base, &gray), &project);
    picture.superquadric(sq);
    picture.plan(plan);
    let png = dir.join(format!("grasp-{name}.png"));
    picture
        .into_image()
        .save(&png)
        .map_err(|e| format!("{}: {e}", png.display()))?;
    let ply = dir.join(format!("object-{name}.ply"));
    let file = std::fs::File::create(&ply).map_err(|e| format!("{}: {e}", ply.display()))?;
    iolite_recording::write_ply(
        std::io::BufWriter::new(file),
        points.iter().map(|p| ([p.x, p.y, p.z], [p.r, p.g, p.b])),
    )
    .map_err(|e| format!("{}: {e}", ply.display()))
}

impl Module for ManagerModule {
    type Settings = ManagerSettings;
    const DEFAULT_NAME: &'static str = "/iolStateMachineHandler";
    const RPC_SUFFIX: &'static str = "/human:rpc";

    fn configure(ctx: &Context, s: ManagerSettings) -> Result<Self, ModuleError> {
        if !(0.0..=1.0).contains(&s.max_distance) || s.rpc_timeout.is_nan() || s.rpc_timeout <= 0.0
        {
            return Err("max_distance must be within 0 to 1 and rpc_timeout positive".into());
        }
        let wake = vec![
            PortName::new(&s.image)?,
            PortName::new(&s.labels)?,
            PortName::new(&s.cloud)?,
        ];
        let depth = s.frames_kept.max(1);
        Ok(Self {
            image_in: ctx.subscriber::<Image>(&s.image)?.depth(depth).create()?,
            labels_in: ctx.subscriber::<Image>(&s.labels)?.depth(depth).create()?,
            cloud_in: ctx.subscriber::<Cloud>(&s.cloud)?.depth(depth).create()?,
            wake,
            frames: Frames::new(s.frames_kept),
            classifier: Classifier::default(),
            memory_ids: Vec::new(),
            clients: Default::default(),
            table: Default::default(),
            settings: s,
        })
    }

    fn period(&self) -> Option<Duration> {
        Some(Duration::from_millis(100))
    }

    fn wake_on(&self) -> Vec<PortName> {
        self.wake.clone()
    }

    fn update(&mut self, _ctx: &Context) -> Result<Flow, ModuleError> {
        self.drain()?;
        Ok(Flow::Continue)
    }

    fn respond(&mut self, ctx: &Context, command: &Bottle) -> Reply {
        if let Err(e) = self.drain() {
            log::warn!("reading inputs: {e}");
        }
        match command.values().first().and_then(Value::as_word).as_deref() {
            Some("quit" | "exit" | "bye" | "help") => Reply::Unknown,
            _ => self.answer(ctx, command.values()).unwrap_or_else(|reason| {
                Reply::Send(
                    Bottle::new()
                        .with(Value::Vocab(Vocab::NACK))
                        .with(Value::String(reason)),
                )
            }),
        }
    }

    fn help(&self) -> Vec<String> {
        [
            "grasp <name> [left|right]",
            "where <name>",
            "what u v",
            "this <name> u v | this <name> <blob id>",
            "forget <name>|all",
            "names",
            "home",
        ]
        .map(String::from)
        .to_vec()
    }
}

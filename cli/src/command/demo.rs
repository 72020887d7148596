//! `iolite demo`: the IOL grasping demo on a recording, with no robot.
//!
//! With no `--recording`, the demo first renders its default recording, the shipped
//! `isolated` scene (`scripts/scenes/isolated.ron`, five objects on a wooden table, 10 stereo
//! frames), into `OUT/recording`: the renderer is deterministic, so every run replays the same
//! images and encoders. Then, in a private domain (or the one given with `--domain`):
//!
//! 1. it starts the application `scripts/apps/iol-grasping.ron` (embedded in the binary):
//!    memory, both cartesian solvers, gaze-ctrl, find-superquadric, cardinal-points-grasp,
//!    sfm, the segmentation (`--segmentation`), iol-manager and data-player looping over the
//!    recording, each its own process, restarted if it dies;
//! 2. it teaches iol-manager the objects' names from the file beside the recording
//!    (`objects.txt`: `name u v` lines, which `iolite sim` writes) with `this <name> u v`;
//!    a recording without one has the blobs of its first frame named `object1`, `object2`,
//!    ...;
//! 3. it asks `grasp <name>` for every object and prints a table (hand, pose, IK error, time
//!    per stage); iol-manager leaves `grasp-<name>.png` (labels, superquadric, candidates and
//!    the chosen hand frame over the left image) and `object-<name>.ply` in `OUT`, memory its
//!    database in `OUT/memory.ron`; the demo writes `OUT/results.json` (the recording and
//!    every object's result);
//! 4. it stops every module.
//!
//! `--json` ends the output with one JSON line: `objects`, a list of `{name, ok, hand, pose,
//! ik_pos_err, total_ms, ...}`.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail, ensure};
use iolite_ports::{Bottle, Context, Domain, ModuleName, PortName, RpcClient, Value};
use iolite_recording::{Recording, Source};
use serde::{Deserialize, Serialize};

use crate::cli::{DemoArgs, SegmentationMethod};
use crate::command::run_app::{App, Application};
use crate::command::sim::{NAMES_FILE, simulate_shipped};

/// The scene rendered when no recording is given.
pub const DEFAULT_SCENE: &str = "isolated";

/// The application the demo runs.
const APP: &str = include_str!("../../../scripts/apps/iol-grasping.ron");
/// The manager's RPC port.
const MANAGER: &str = "/iolStateMachineHandler/human:rpc";

/// sfm's RPC port in the application.
const SFM_RPC: &str = "/SFM/rpc";

/// data-player's RPC port in the application.
const PLAYER_RPC: &str = "/yarpdataplayer/rpc:i";
/// How long each module may take to start.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// How long the pipeline may take to deliver its first complete frame.
const FIRST_FRAME_TIMEOUT: Duration = Duration::from_secs(30);
/// How long one grasp may take, retries included (a module restarting).
const GRASP_TIMEOUT: Duration = Duration::from_secs(30);

/// One object's result.
#[derive(Debug, Serialize, Deserialize)]
pub struct ObjectResult {
    /// Its name.
    pub name: String,
    /// Whether a grasp was found.
    pub ok: bool,
    /// The hand.
    pub hand: Option<String>,
    /// The hand pose, `x y z ax ay az theta` (root frame).
    pub pose: Option<Vec<f64>>,
    /// The grasp's cost (cardinal-points-grasp's ranking; lower is better).
    pub cost: Option<f64>,
    /// The position error of the pose the arm's solver reached (m).
    pub ik_pos_err: Option<f64>,
    /// Its orientation error (rad).
    pub ik_ori_err: Option<f64>,
    /// The superquadric, find-superquadric's 9 numbers.
    pub superquadric: Option<Vec<f64>>,
    /// Milliseconds per stage of the manager (`cloud`, `superquadric`, `grasp`, `ik`).
    pub stage_ms: Vec<(String, f64)>,
    /// Milliseconds of the whole grasp request, as the manager measured it.
    pub total_ms: Option<f64>,
    /// The frame used: sequence number and capture stamp.
    pub frame: Option<(i64, f64)>,
    /// Why there is no grasp.
    pub reason: Option<String>,
}

/// What the demo leaves in `OUT/results.json`: the recording it ran on and each object's
/// result (`iolite export-mcap OUT` reads it).
#[derive(Debug, Serialize, Deserialize)]
pub struct DemoResults {
    /// The recording (absolute path).
    pub recording: PathBuf,
    /// One result per object.
    pub objects: Vec<ObjectResult>,
}

/// The demo's results file in its output folder.
pub const RESULTS_FILE: &str = "results.json";

/// Runs `iolite demo`.
pub fn run(domain: Option<&str>, args: &DemoArgs) -> anyhow::Result<ExitCode> {
    let out = match &args.out {
        Some(dir) => dir.clone(),
        None => first_free_folder(Path::new("iolite-demo")),
    };
    std::fs::create_dir_all(out.parent().unwrap_or(Path::new(".")))?;
    std::fs::create_dir(&out).with_context(|| {
        format!(
            "cannot create {} (the demo never writes into an existing folder)",
            out.display()
        )
    })?;
    let recording = match &args.recording {
        Some(dir) => dir.clone(),
        None => {
            let dir = out.join("recording");
            simulate_shipped(&args.scene, &dir)?;
            dir
        }
    };
    // The names to teach: the file given, else the one beside the recording, else none (the
    // blobs of the first frame are then named object1, object2, ...).
    let names = match &args.names {
        Some(file) => Some(read_names(file)?),
        None => {
            let beside = recording.join(NAMES_FILE);
            beside.exists().then(|| read_names(&beside)).transpose()?
        }
    };
    let (private, domain) = match domain {
        Some(name) => (false, Domain::named(name)?),
        None => (true, Domain::named(&format!("demo{}", std::process::id()))?),
    };
    let replay = replay_settings(&recording, args)?;
    let result = run_demo(&domain, args, &recording, &replay, &out, names.as_deref());
    if private {
        // SAFETY: the domain is this run's own (named after its process id); every module
        // has been stopped and every port of this process dropped when run_demo returned.
        unsafe { domain.release() };
    }
    let (results, frames) = result?;
    let saved = DemoResults {
        recording: std::path::absolute(&recording).unwrap_or(recording),
        objects: results,
    };
    let path = out.join(RESULTS_FILE);
    std::fs::write(&path, serde_json::to_string_pretty(&saved)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    let results = saved.objects;
    print_results(&results, frames, args.json)?;
    eprintln!("demo: wrote {}", out.display());
    Ok(if results.iter().all(|r| r.ok) {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// `base`, or else `base-2`, `base-3`, ...: the first name that does not exist.
fn first_free_folder(base: &Path) -> PathBuf {
    let mut n = 1;
    let mut candidate = base.to_owned();
    while candidate.exists() {
        n += 1;
        candidate = PathBuf::from(format!("{}-{n}", base.display()));
    }
    candidate
}

/// The `name u v` lines of a names file (`#` starts a comment).
pub(super) fn read_names(path: &Path) -> anyhow::Result<Vec<(String, f64, f64)>> {
    let text = std::fs::read_to_string(path).with_context(|| {
        format!(
            "cannot read {} (the objects to teach: one `name u v` line each, a pixel of the \
             object in the first left image; iolite sim writes it)",
            path.display()
        )
    })?;
    let mut names = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let words: Vec<&str> = line.split_whitespace().collect();
        let parsed = match words[..] {
            [name, u, v] => u
                .parse::<f64>()
                .ok()
                .zip(v.parse::<f64>().ok())
                .map(|(u, v)| (name.to_owned(), u, v)),
            _ => None,
        };
        names.push(parsed.with_context(|| {
            format!(
                "{}:{}: expected `name u v`, got {line:?}",
                path.display(),
                i + 1
            )
        })?);
    }
    if names.is_empty() {
        bail!("{} names no object", path.display());
    }
    Ok(names)
}

/// data-player's settings for the recording: its cameras and encoders, found by their
/// parts' names, ports and content or given, said on standard error; an error naming what is
/// missing and the parts there are.
fn replay_settings(recording: &Path, args: &DemoArgs) -> anyhow::Result<Replay> {
    let rec = Recording::open(recording)
        .with_context(|| format!("cannot open the recording {}", recording.display()))?;
    let given = [&args.left, &args.right, &args.head, &args.torso].map(|a| a.as_deref());
    let sources = rec.sources(given);
    eprint!("demo: recording {}:\n{sources}", recording.display());
    let missing = sources.missing();
    if !missing.is_empty() {
        let parts: Vec<String> = rec
            .parts
            .iter()
            .map(|p| format!("{} ({}, {:?})", p.name, p.port().unwrap_or("-"), p.kind()))
            .collect();
        bail!(
            "the recording lacks {}: give --{} PORT|PART (its parts: {})",
            missing
                .iter()
                .map(|(s, _)| s.word())
                .collect::<Vec<_>>()
                .join(", "),
            missing[0].0.word(),
            parts.join("; ")
        );
    }
    let mut settings = Vec::new();
    for source in Source::ALL {
        let found = sources.get(source).expect("nothing is missing");
        settings.extend([format!("--{}", source.word()), found.port.clone()]);
    }
    settings.extend(["--time_column".to_owned(), args.time_column.to_string()]);
    // The demo sends the first frame itself (hold_first_frame).
    settings.extend(["--autoplay".to_owned(), "false".to_owned()]);
    Ok(Replay {
        player: settings,
        left_port: sources
            .get(Source::Left)
            .expect("nothing is missing")
            .port
            .clone(),
    })
}

/// How a recording is replayed: data-player's settings, and the port its left camera comes
/// out on (which the segmentation and the manager read).
pub(super) struct Replay {
    /// data-player's arguments.
    pub(super) player: Vec<String>,
    /// The left camera's port.
    pub(super) left_port: String,
}

impl Replay {
    /// The shipped application's ports (a recording made by `iolite sim` or on an iCub).
    pub(super) fn icub() -> Self {
        Self {
            player: Vec::new(),
            left_port: "/icub/camcalib/left/out".to_owned(),
        }
    }
}

/// The application, adapted to this run: the recording and how it is replayed, the
/// segmentation, the output folder.
pub(super) fn application(
    segmentation: SegmentationMethod,
    recording: &Path,
    replay: &Replay,
    out: &Path,
) -> anyhow::Result<App> {
    let mut app: App = ron::from_str(APP).context("the embedded application file")?;
    let seg = match segmentation {
        SegmentationMethod::Mask => "mask-segmentation",
        SegmentationMethod::Lbp => "lbp-extract",
    };
    for m in &mut app.modules {
        if matches!(
            m.binary.as_str(),
            "mask-segmentation" | "lbp-extract" | "iol-manager"
        ) {
            m.args
                .extend(["--image".to_owned(), replay.left_port.clone()]);
        }
        match m.binary.as_str() {
            "mask-segmentation" | "lbp-extract" => m.binary = seg.to_owned(),
            "data-player" => {
                for a in &mut m.args {
                    if a == "session" {
                        *a = recording.to_string_lossy().into_owned();
                    }
                }
                m.args.extend_from_slice(&replay.player);
            }
            "memory" => {
                for a in &mut m.args {
                    if a == "memory_iol.ron" {
                        *a = out.join("memory.ron").to_string_lossy().into_owned();
                    }
                }
            }
            "iol-manager" => m
                .args
                .extend(["--snapshots".to_owned(), out.to_string_lossy().into_owned()]),
            _ => {}
        }
    }
    Ok(app)
}

/// The manager's RPC port, connected on first use and again after a failure (a restart).
pub(super) struct Manager<'c> {
    ctx: &'c Context,
    client: Option<RpcClient>,
}

impl<'c> Manager<'c> {
    /// Not connected yet.
    pub(super) fn new(ctx: &'c Context) -> Self {
        Self { ctx, client: None }
    }

    /// Sends `words`; the reply, or why there is none.
    pub(super) fn ask(&mut self, words: &str, timeout: Duration) -> anyhow::Result<Bottle> {
        let request = Bottle::parse(words)?;
        let client = match self.client.take() {
            Some(c) => c,
            None => RpcClient::open(self.ctx.node(), PortName::new(MANAGER)?)?,
        };
        let reply = client.call(&request, timeout)?;
        self.client = Some(client);
        Ok(reply)
    }
}

pub(super) fn is_ack(b: &Bottle) -> bool {
    b.get(0).and_then(Value::as_word).as_deref() == Some("ack")
}

pub(super) fn reason(b: &Bottle) -> String {
    iolite_ports::reply_reason(b)
}

/// Starts the application, teaches the names, grasps every object, stops everything.
fn run_demo(
    domain: &Domain,
    args: &DemoArgs,
    recording: &Path,
    replay: &Replay,
    out: &Path,
    names: Option<&[(String, f64, f64)]>,
) -> anyhow::Result<(Vec<ObjectResult>, Option<u64>)> {
    let ctx = Context::new(
        ModuleName::new(&format!("/iolite/demo{}", std::process::id()))?,
        domain.clone(),
    )?;
    let app = application(args.segmentation, recording, replay, out)?;
    eprintln!("demo: starting {} modules", app.modules.len());
    let started = Instant::now();
    let application = Application::start(app, &ctx, domain, START_TIMEOUT)?;
    eprintln!(
        "demo: modules up in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    // A watcher restarts modules that die while the demo talks to them.
    let stop = Arc::new(AtomicBool::new(false));
    let watcher = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || -> (Application, Option<String>) {
            let mut application = application;
            let mut error = None;
            while !stop.load(Ordering::Relaxed) {
                if let Err(e) = application.watch() {
                    error = Some(format!("{e:#}"));
                    break;
                }
                std::thread::sleep(Duration::from_millis(50));
            }
            application.stop();
            (application, error)
        })
    };
    let results = hold_first_frame(&ctx).and_then(|()| teach_and_grasp(&ctx, names));
    let frames = sfm_frames(&ctx);
    stop.store(true, Ordering::Relaxed);
    let (application, watch_error) = watcher
        .join()
        .map_err(|_| anyhow::anyhow!("the module watcher panicked"))?;
    for (binary, n) in application.restarts() {
        if n > 0 {
            eprintln!("demo: {binary} was restarted {n} time(s)");
        }
    }
    if let Some(e) = watch_error {
        bail!("watching the modules: {e}");
    }
    Ok((results?, frames))
}

/// Sends the recording's first frame, and only it (the player starts paused), so that the
/// names are taught on the image their pixels were picked in and every object is grasped on
/// the same frame: the same results every run, whatever the machine's speed.
fn hold_first_frame(ctx: &Context) -> anyhow::Result<()> {
    let client = RpcClient::open(ctx.node(), PortName::new(PLAYER_RPC)?)?;
    let reply = client.call(&Bottle::parse("step")?, Duration::from_secs(10))?;
    ensure!(
        reply.to_string().contains("ok"),
        "data-player answered {reply} to step"
    );
    Ok(())
}

/// The stereo frames sfm has matched (its `stats`), `None` when it does not answer.
fn sfm_frames(ctx: &Context) -> Option<u64> {
    let client = RpcClient::open(ctx.node(), PortName::new(SFM_RPC).ok()?).ok()?;
    let reply = client
        .call(&Bottle::parse("stats").ok()?, Duration::from_secs(5))
        .ok()?;
    reply
        .iter()
        .filter_map(Value::as_list)
        .find_map(|g| {
            let is_frames = g.get(0)?.as_word()? == "frames";
            is_frames.then(|| g.get(1)?.as_int()).flatten()
        })
        .map(|n| n.max(0) as u64)
}

/// Teaches every name (or names the first frame's blobs), then grasps every object.
fn teach_and_grasp(
    ctx: &Context,
    names: Option<&[(String, f64, f64)]>,
) -> anyhow::Result<Vec<ObjectResult>> {
    let mut manager = Manager::new(ctx);
    let taught: Vec<String> = match names {
        Some(names) => {
            teach(&mut manager, names)?;
            names.iter().map(|(n, ..)| n.clone()).collect()
        }
        None => teach_blobs(&mut manager)?,
    };
    Ok(taught
        .iter()
        .map(|name| grasp(&mut manager, name))
        .collect())
}

/// With no names file: names the blobs of the first complete frame `object1`, `object2`,
/// ... (`this object<k> <k>`); returns the names.
fn teach_blobs(manager: &mut Manager<'_>) -> anyhow::Result<Vec<String>> {
    let until = Instant::now() + FIRST_FRAME_TIMEOUT;
    let mut names = Vec::new();
    let mut k = 1;
    while k <= 255 {
        let name = format!("object{k}");
        match manager.ask(&format!("this {name} {k}"), Duration::from_secs(10)) {
            Ok(b) if is_ack(&b) => {
                names.push(name);
                k += 1;
            }
            Ok(b) if reason(&b).contains("no complete frame") && Instant::now() < until => {
                std::thread::sleep(Duration::from_millis(200));
            }
            Ok(b) if reason(&b).contains("no blob") => break,
            Ok(b) => bail!("naming blob {k}: {}", reason(&b)),
            Err(e) if Instant::now() < until => {
                log::debug!("naming blob {k}: {e:#}; retrying");
                std::thread::sleep(Duration::from_millis(200));
            }
            Err(e) => return Err(e.context(format!("naming blob {k}"))),
        }
    }
    if names.is_empty() {
        bail!("the segmentation found no object in the first frame");
    }
    eprintln!(
        "demo: no {NAMES_FILE} beside the recording: named the first frame's {} blobs object1 to object{}",
        names.len(),
        names.len()
    );
    Ok(names)
}

/// Teaches the manager every name (`this <name> u v`), waiting for its first frame.
pub(super) fn teach(manager: &mut Manager<'_>, names: &[(String, f64, f64)]) -> anyhow::Result<()> {
    // The first complete frame (image, labels and cloud) takes a moment to come through.
    let until = Instant::now() + FIRST_FRAME_TIMEOUT;
    for (name, u, v) in names {
        loop {
            let reply = manager.ask(&format!("this {name} {u} {v}"), Duration::from_secs(10));
            match reply {
                Ok(b) if is_ack(&b) => {
                    eprintln!("demo: taught {name} at ({u}, {v})");
                    break;
                }
                Ok(b) if Instant::now() < until && reason(&b).contains("no complete frame") => {
                    std::thread::sleep(Duration::from_millis(200));
                }
                Ok(b) => bail!("teaching {name}: {}", reason(&b)),
                Err(e) if Instant::now() < until => {
                    log::debug!("teaching {name}: {e:#}; retrying");
                    std::thread::sleep(Duration::from_millis(200));
                }
                Err(e) => return Err(e.context(format!("teaching {name}"))),
            }
        }
    }
    Ok(())
}

impl ObjectResult {
    /// An empty result for `name`.
    pub fn named(name: &str) -> Self {
        Self {
            name: name.to_owned(),
            ok: false,
            hand: None,
            pose: None,
            cost: None,
            ik_pos_err: None,
            ik_ori_err: None,
            superquadric: None,
            stage_ms: Vec::new(),
            total_ms: None,
            frame: None,
            reason: None,
        }
    }
}

/// Asks for one grasp, retrying while a module restarts.
fn grasp(manager: &mut Manager<'_>, name: &str) -> ObjectResult {
    let mut result = ObjectResult::named(name);
    let until = Instant::now() + GRASP_TIMEOUT;
    loop {
        match manager.ask(&format!("grasp {name}"), Duration::from_secs(20)) {
            Ok(b) if is_ack(&b) => {
                read_grasp_reply(&b, &mut result);
                result.ok = result.pose.is_some();
                if !result.ok {
                    result.reason = Some(format!("unexpected reply ({b})"));
                }
                return result;
            }
            Ok(b) => {
                let why = reason(&b);
                // A stage whose module is (re)starting: the manager says it is unavailable.
                let transient = why.contains(" unavailable: ") || why.contains("no complete frame");
                if !(transient && Instant::now() < until) {
                    result.reason = Some(why);
                    return result;
                }
            }
            Err(e) if Instant::now() < until => log::debug!("grasp {name}: {e:#}; retrying"),
            Err(e) => {
                result.reason = Some(format!("{e:#}"));
                return result;
            }
        }
        std::thread::sleep(Duration::from_millis(300));
    }
}

/// Fills `r` from the manager's `[ack] hand (pose) (ik_pos_err e) ...` reply.
pub(super) fn read_grasp_reply(b: &Bottle, r: &mut ObjectResult) {
    let v = b.values();
    r.hand = v.get(1).and_then(Value::as_word).map(|w| w.into_owned());
    r.pose = v
        .get(2)
        .and_then(Value::as_list)
        .and_then(|l| l.iter().map(Value::as_float).collect());
    for item in v.iter().skip(3).filter_map(Value::as_list) {
        let vals = item.values();
        let key = vals.first().and_then(Value::as_word);
        match (key.as_deref(), &vals[1..]) {
            (Some("cost"), [x]) => r.cost = x.as_float(),
            (Some("ik_pos_err"), [x]) => r.ik_pos_err = x.as_float(),
            (Some("ik_ori_err"), [x]) => r.ik_ori_err = x.as_float(),
            (Some("frame"), [seq, stamp]) => r.frame = seq.as_int().zip(stamp.as_float()),
            (Some("ms"), stages) => {
                for s in stages.iter().filter_map(Value::as_list) {
                    if let [k, t] = s.values() {
                        let (Some(k), Some(t)) = (k.as_word(), t.as_float()) else {
                            continue;
                        };
                        if k == "total" {
                            r.total_ms = Some(t);
                        } else {
                            r.stage_ms.push((k.into_owned(), t));
                        }
                    }
                }
            }
            (Some("superquadric"), [Value::List(l)]) => {
                r.superquadric = l.iter().map(Value::as_float).collect();
            }
            _ => {}
        }
    }
}

fn print_results(results: &[ObjectResult], frames: Option<u64>, json: bool) -> anyhow::Result<()> {
    println!(
        "| object | hand | pose (x y z ax ay az theta) | cost | IK error mm | cloud ms | superquadric ms | grasp ms | IK ms | total ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|");
    for r in results {
        if !r.ok {
            println!(
                "| {} | - | no grasp: {} | | | | | | | |",
                r.name,
                r.reason.as_deref().unwrap_or("-")
            );
            continue;
        }
        let pose = r
            .pose
            .as_deref()
            .unwrap_or_default()
            .iter()
            .map(|v| format!("{v:.3}"))
            .collect::<Vec<_>>()
            .join(" ");
        let stage = |k: &str| {
            r.stage_ms
                .iter()
                .find(|(s, _)| s == k)
                .map_or("-".to_owned(), |(_, t)| format!("{t:.1}"))
        };
        println!(
            "| {} | {} | {pose} | {:.3} | {:.1} | {} | {} | {} | {} | {:.1} |",
            r.name,
            r.hand.as_deref().unwrap_or("-"),
            r.cost.unwrap_or(f64::NAN),
            r.ik_pos_err.unwrap_or(f64::NAN) * 1e3,
            stage("cloud"),
            stage("superquadric"),
            stage("grasp"),
            stage("ik"),
            r.total_ms.unwrap_or(f64::NAN)
        );
    }
    if json {
        println!(
            "{}",
            serde_json::json!({ "objects": results, "frames": frames })
        );
    }
    Ok(())
}

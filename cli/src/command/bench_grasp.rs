//! `iolite bench grasp`: the latency from a stereo frame's capture to the ranked grasp of
//! one object, per stage, through the demo's modules (each its own process).
//!
//! The demo's application runs on a recording (by default the `isolated` scene rendered
//! afresh) with the player paused. Each run moves the player to a frame, then, timed from
//! the `step` that publishes it (its capture, as far as the pipeline can tell): `sfm`'s
//! cloud of it arrives, then the segmentation's labels, then `grasp <name>` is asked of
//! iol-manager, which answers with its own stages (cutting the object's cloud, the
//! superquadric, the grasp plan, the arm's IK). The objects are grasped in turn. The player
//! being paused between runs, the stages do not compete with the next frames; with the
//! player streaming at 30 frames per second they would share the two cores with them.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail, ensure};
use iolite_ports::{Cloud, Context, Domain, Image, ModuleName, PortName, RpcClient, Subscriber};
use serde_json::json;

use crate::cli::BenchGraspArgs;
use crate::command::demo::{
    Manager, ObjectResult, Replay, application, is_ack, read_grasp_reply, read_names, reason, teach,
};
use crate::command::quantile::median_p90;
use crate::command::run_app::Application;
use crate::command::sim::{NAMES_FILE, simulate_shipped};

/// The latency target, milliseconds.
const GOAL_MS: f64 = 100.0;

/// Waits for the next message of `sub`; when it came.
fn arrival<M: iolite_ports::Message>(sub: &Subscriber<M>, what: &str) -> anyhow::Result<Instant> {
    match sub.receive(Some(Duration::from_secs(10)))? {
        Some(_) => Ok(Instant::now()),
        None => bail!("no {what} within 10 s"),
    }
}

/// Runs the command.
pub fn run(args: &BenchGraspArgs) -> anyhow::Result<ExitCode> {
    ensure!(args.runs > 0, "--runs must be positive");
    let scratch = std::env::temp_dir().join(format!("iolite-bench-grasp-{}", std::process::id()));
    std::fs::create_dir(&scratch)
        .with_context(|| format!("cannot create {}", scratch.display()))?;
    let result = bench(args, &scratch);
    let _ = std::fs::remove_dir_all(&scratch);
    result
}

fn bench(args: &BenchGraspArgs, scratch: &std::path::Path) -> anyhow::Result<ExitCode> {
    let recording = match &args.recording {
        Some(dir) => dir.clone(),
        None => {
            let dir = scratch.join("recording");
            simulate_shipped(crate::command::demo::DEFAULT_SCENE, &dir)?;
            dir
        }
    };
    let names = read_names(&recording.join(NAMES_FILE))?;
    let frames = iolite_recording::Recording::open(&recording)?
        .part("left")
        .map_or(1, |p| p.len())
        .max(1);
    let domain = Domain::named(&format!("benchgrasp{}", std::process::id()))?;
    let outcome = (|| -> anyhow::Result<Vec<ObjectResult>> {
        let ctx = Context::new(
            ModuleName::new(&format!("/iolite/bench{}", std::process::id()))?,
            domain.clone(),
        )?;
        let mut app = application(args.segmentation, &recording, &Replay::icub(), scratch)?;
        for m in app.modules.iter_mut().filter(|m| m.binary == "data-player") {
            m.args.extend(["--autoplay".to_owned(), "false".to_owned()]);
        }
        let mut application = Application::start(app, &ctx, &domain, Duration::from_secs(30))?;
        let run = (|| {
            let clouds = ctx.subscriber::<Cloud>("/SFM/cloud:o")?.depth(4).create()?;
            let labels = ctx
                .subscriber::<Image>("/segmentation/labels:o")?
                .depth(4)
                .create()?;
            let player = RpcClient::open(ctx.node(), PortName::new("/yarpdataplayer/rpc:i")?)?;
            let call = |w: &str| player.call_text(w, Duration::from_secs(5));
            call("setFrame 0")?;
            call("step")?;
            let mut manager = Manager::new(&ctx);
            teach(&mut manager, &names)?;
            let mut results = Vec::new();
            for run in 0..args.runs {
                let (name, ..) = &names[run % names.len()];
                call(&format!("setFrame {}", (run + 1) % frames))?;
                while clouds.try_receive()?.is_some() || labels.try_receive()?.is_some() {}
                let t0 = Instant::now();
                call("step")?;
                let t_cloud = arrival(&clouds, "cloud from sfm")?;
                let t_labels = arrival(&labels, "labels from the segmentation")?;
                let reply = manager.ask(&format!("grasp {name}"), Duration::from_secs(20))?;
                let t_reply = Instant::now();
                if !is_ack(&reply) {
                    bail!("grasp {name}: {}", reason(&reply));
                }
                let mut r = ObjectResult::named(name);
                read_grasp_reply(&reply, &mut r);
                let ms = |a: Instant, b: Instant| (b - a).as_secs_f64() * 1e3;
                r.stage_ms
                    .insert(0, ("segmentation".into(), ms(t_cloud, t_labels)));
                r.stage_ms.insert(0, ("sfm".into(), ms(t0, t_cloud)));
                r.total_ms = Some(ms(t0, t_reply));
                results.push(r);
            }
            Ok(results)
        })();
        application.stop();
        run
    })();
    // SAFETY: the domain is this run's own; its modules are stopped and its ports dropped.
    unsafe { domain.release() };
    let results = outcome?;
    let stages = [
        "sfm",
        "segmentation",
        "cloud",
        "superquadric",
        "grasp",
        "ik",
    ];
    println!(
        "capture to ranked grasp, {} runs over {} objects ({} segmentation), median of each stage",
        results.len(),
        names.len(),
        match args.segmentation {
            crate::cli::SegmentationMethod::Mask => "mask",
            crate::cli::SegmentationMethod::Lbp => "lbp",
        }
    );
    println!("| stage | median ms | p90 ms |");
    println!("|---|---|---|");
    let mut summary = serde_json::Map::new();
    for stage in stages {
        let v: Vec<f64> = results
            .iter()
            .filter_map(|r| r.stage_ms.iter().find(|(s, _)| s == stage).map(|(_, t)| *t))
            .collect();
        if v.is_empty() {
            continue;
        }
        let (m, p) = median_p90(&v);
        println!("| {stage} | {m:.1} | {p:.1} |");
        summary.insert(stage.to_owned(), json!({ "median_ms": m, "p90_ms": p }));
    }
    let total: Vec<f64> = results.iter().filter_map(|r| r.total_ms).collect();
    let (m, p) = median_p90(&total);
    println!("| **capture to grasp** | **{m:.1}** | {p:.1} |");
    println!(
        "median latency {m:.1} ms (target <= {GOAL_MS} ms: {})",
        if m <= GOAL_MS { "met" } else { "NOT met" }
    );
    summary.insert("total".into(), json!({ "median_ms": m, "p90_ms": p }));
    println!("{}", json!({ "runs": results.len(), "stages": summary }));
    Ok(ExitCode::SUCCESS)
}

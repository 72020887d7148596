//! `iolite demo`: the IOL pipeline on a recording, with no robot.
//!
//! With no `--recording`, the demo first renders its default recording, the shipped
//! `isolated` scene (`scripts/scenes/isolated.ron`, five objects on a wooden table, 10 stereo
//! frames), into `OUT/recording`: the renderer is deterministic, so every run replays the same
//! images and encoders. The demo then starts `sfm` and `data-player` on the recording in a
//! private domain (or the one given with `--domain`), reads the stereo frames and what `sfm`
//! makes of them, and writes what each stage produced into `OUT`:
//!
//! - `left.png`: the left image of the last stereo frame received;
//! - `objects.png`: that image with the outlines of the recording's ground-truth instance
//!   labels, one colour per object (recordings made by `iolite sim`);
//! - `disparity.png`: `sfm`'s disparity of that frame (rectified left geometry, near red,
//!   far blue, invalid black);
//! - `cloud.ply`: `sfm`'s point cloud of that frame in the root frame, coloured.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{Context as _, bail};
use iolite_ports::{
    Cloud, Context, Domain, Image, ModuleName, PixelFormat, PortName, Received, RpcClient, Stereo,
    StereoHeader, Subscriber,
};
use iolite_recording::{Recording, write_ply};

use crate::cli::DemoArgs;
use crate::command::process::ModuleProcess;
use crate::command::sim::simulate_shipped;
use crate::command::stereo::disparity_picture;

/// The scene rendered when no recording is given.
pub const DEFAULT_SCENE: &str = "isolated";

/// How long the player may take to start and the stream to deliver its first frame.
const START_TIMEOUT: Duration = Duration::from_secs(20);
/// How long the stream may be silent once playing before the demo stops waiting.
const FRAME_TIMEOUT: Duration = Duration::from_secs(3);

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
    let rec = Recording::open(&recording)?;
    let (private, domain) = match domain {
        Some(name) => (false, Domain::named(name)?),
        None => (true, Domain::named(&format!("demo{}", std::process::id()))?),
    };
    let result = run_pipeline(&domain, &rec, &recording, &out);
    if private {
        // SAFETY: the domain is this run's own (named after its process id); the player has
        // been stopped and every port of this process dropped when run_pipeline returned.
        unsafe { domain.release() };
    }
    result?;
    eprintln!("demo: wrote {}", out.display());
    Ok(ExitCode::SUCCESS)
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

/// Starts a module in `domain` and waits for its ports.
fn start_module(
    ctx: &Context,
    domain: &Domain,
    binary: &str,
    args: &[&str],
    ports: &[&str],
) -> anyhow::Result<ModuleProcess> {
    let mut module = ModuleProcess::new(binary, args.iter().map(|a| a.to_string()).collect())?;
    module.spawn(domain)?;
    let ports: Vec<String> = ports.iter().map(|p| p.to_string()).collect();
    if !module.wait_for_ports(ctx, domain, &ports, START_TIMEOUT)? {
        bail!("{binary} did not start: {}", module.state);
    }
    Ok(module)
}

/// The message of `reader` for frame `seq` (the reader's queue holds the newest ones).
fn message_for<M: iolite_ports::Message>(
    reader: &Subscriber<M>,
    seq: u64,
    what: &str,
) -> anyhow::Result<Received<M>> {
    let until = Instant::now() + FRAME_TIMEOUT;
    while let Some(left) = until.checked_duration_since(Instant::now()) {
        if let Some(m) = reader.receive(Some(left))?
            && m.envelope().seq == seq
        {
            return Ok(m);
        }
    }
    bail!("no {what} for stereo frame {seq} within {FRAME_TIMEOUT:?}")
}

/// Plays the recording through the modules and writes the stages' pictures.
fn run_pipeline(
    domain: &Domain,
    rec: &Recording,
    recording: &Path,
    out: &Path,
) -> anyhow::Result<()> {
    let ctx = Context::new(
        ModuleName::new(&format!("/iolite/demo{}", std::process::id()))?,
        domain.clone(),
    )?;
    let mut sfm = start_module(
        &ctx,
        domain,
        "sfm",
        &["--stereo", "/yarpdataplayer/stereo:o"],
        &["/SFM/rpc", "/SFM/disp:o", "/SFM/cloud:o"],
    )?;
    let dir = recording.to_string_lossy().into_owned();
    let mut player = start_module(
        &ctx,
        domain,
        "data-player",
        &["--dir", &dir, "--autoplay", "false"],
        &["/yarpdataplayer/rpc:i", "/yarpdataplayer/stereo:o"],
    )?;
    let stereo = ctx
        .subscriber::<Stereo>("/yarpdataplayer/stereo:o")?
        .depth(4)
        .create()?;
    let disparities = ctx.subscriber::<Image>("/SFM/disp:o")?.depth(4).create()?;
    let clouds = ctx.subscriber::<Cloud>("/SFM/cloud:o")?.depth(4).create()?;
    let player_rpc = RpcClient::open(ctx.node(), PortName::new("/yarpdataplayer/rpc:i")?)?;
    let reply = player_rpc.call_text("play", Duration::from_secs(2))?;
    if !reply.contains("ok") {
        bail!("data-player refused to play: {reply}");
    }
    let expected = rec.part("left").map_or(0, |p| p.len());
    let mut received = 0usize;
    let mut last = None;
    let started = Instant::now();
    loop {
        let wait = if received == 0 {
            START_TIMEOUT.saturating_sub(started.elapsed())
        } else {
            FRAME_TIMEOUT
        };
        match stereo.receive(Some(wait))? {
            Some(m) => {
                received += 1;
                let header = *m.header();
                last = Some((header, m.payload().to_vec()));
                if received >= expected {
                    break;
                }
            }
            None if received == 0 => bail!("no stereo frame from data-player in {START_TIMEOUT:?}"),
            None => break,
        }
    }
    player.stop(Duration::from_secs(3));
    let Some((header, payload)) = last else {
        bail!("no stereo frame received");
    };
    let seq = header.envelope.seq;
    eprintln!(
        "demo: data-player: {received} of {expected} stereo frames received; last one seq {seq} at {:.3}, head {:?} deg, torso {:?} deg",
        header.envelope.stamp, header.head, header.torso
    );
    write_left_and_objects(&header, &payload, recording, out)?;
    // sfm: the disparity and the cloud of the last frame.
    let disparity = message_for(&disparities, seq, "disparity from sfm")?;
    let cloud = message_for(&clouds, seq, "cloud from sfm")?;
    let sfm_rpc = RpcClient::open(ctx.node(), PortName::new("/SFM/rpc")?)?;
    let stats = sfm_rpc.call_text("stats", Duration::from_secs(2))?;
    sfm.stop(Duration::from_secs(3));
    let valid = write_disparity_png(&disparity, &out.join("disparity.png"))?;
    let file = std::fs::File::create_new(out.join("cloud.ply"))?;
    write_ply(
        std::io::BufWriter::new(file),
        cloud
            .payload()
            .iter()
            .map(|p| ([p.x, p.y, p.z], [p.r, p.g, p.b])),
    )?;
    eprintln!(
        "demo: sfm: {:.1}% of the rectified left image has a disparity, {} points in the root frame; {stats}",
        100.0 * valid,
        cloud.payload().len()
    );
    Ok(())
}

/// Writes `left.png` (the left image of the frame) and, for recordings with ground truth,
/// `objects.png` (the outlines of its instance labels over it).
fn write_left_and_objects(
    header: &StereoHeader,
    payload: &[u8],
    recording: &Path,
    out: &Path,
) -> anyhow::Result<()> {
    let left = header.left;
    let (width, height) = (left.width, left.height);
    if left.pixel_format() != Some(PixelFormat::Rgb8) {
        bail!(
            "the demo draws on rgb images; the left image is {:?}",
            left.pixel_format()
        );
    }
    let rgb = payload
        .get(..left.byte_len())
        .context("stereo frame shorter than its left image")?
        .to_vec();
    let mut image = image::RgbImage::from_raw(width, height, rgb)
        .context("left image size disagrees with its header")?;
    image.save(out.join("left.png"))?;
    let labels_file = recording
        .join("ground_truth")
        .join(format!("{:05}_labels.png", header.envelope.seq));
    if labels_file.is_file() {
        let labels = image::open(&labels_file)
            .with_context(|| format!("cannot read {}", labels_file.display()))?
            .into_luma8();
        if labels.dimensions() != (width, height) {
            bail!(
                "{} is {:?}, the image {width}x{height}",
                labels_file.display(),
                labels.dimensions()
            );
        }
        super::picture::draw_outlines(&mut image, &labels);
        image.save(out.join("objects.png"))?;
    }
    Ok(())
}

/// Writes a float disparity image as a false-colour PNG (the largest disparity red, invalid
/// black); returns the valid fraction.
fn write_disparity_png(m: &Received<Image>, path: &Path) -> anyhow::Result<f64> {
    let info = m.header().info();
    if info.pixel_format() != Some(PixelFormat::Float32) || !info.is_consistent(m.payload().len()) {
        bail!("the disparity from sfm is not a float image");
    }
    let values: Vec<f32> = m.payload()[..info.byte_len()]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    let finite = || values.iter().copied().filter(|d| d.is_finite());
    let max = finite().fold(0.0f32, f32::max);
    let valid = finite().count() as f64 / values.len().max(1) as f64;
    disparity_picture(&values, info.width, info.height, max).save(path)?;
    Ok(valid)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn free_folder_names_count_up() {
        let dir = tempfile::tempdir().unwrap();
        let base = dir.path().join("iolite-demo");
        assert_eq!(first_free_folder(&base), base);
        std::fs::create_dir(&base).unwrap();
        let second = first_free_folder(&base);
        assert_eq!(second, dir.path().join("iolite-demo-2"));
    }
}

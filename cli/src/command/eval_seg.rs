//! `iolite eval-seg`: a segmentation method scored on `iolite sim` recordings against their
//! ground-truth instance labels.
//!
//! Each recording's stereo frames are read in this process (paired as `data-player` pairs
//! them). `lbp` segments the left image; `mask` (the geometric source of
//! `mask-segmentation`) first runs `sfm`'s pipeline on the frame for the root-frame cloud,
//! then segments it. Each frame's label image is scored with
//! [`iolite_segmentation::score_frame`]: IoU per ground-truth object (matched by best
//! overlap), missed objects (best IoU under 0.5) and merging blobs (holding most of two or
//! more objects). Only the segmentation is timed (`ms_per_frame`); `sfm`'s time is printed
//! beside it.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context as _, bail};
use iolite_ports::PointXyzRgb;
use iolite_recording::Recording;
use iolite_segmentation::lbp::{LbpSegmenter, LbpSettings};
use iolite_segmentation::{
    CloudInput, GeometricSegmenter, GeometricSettings, LabelImage, RgbImage, Score,
    SegmentationInput, Segmenter, score_frame,
};
use iolite_sfm::{Outcome, SfmSettings, StereoPipeline};
use serde::Serialize;

use super::recorded_stereo::RecordedStereo;
use super::ron_file::read_ron;
use crate::cli::{EvalSegArgs, SegmentationMethod};
use iolite_overlay::tinted_labels;

/// Ground-truth objects with fewer visible pixels are not scored (slivers behind others).
pub const MIN_OBJECT_AREA: u32 = 50;

/// The scores of one recording.
#[derive(Debug, Serialize)]
struct SceneResult {
    scene: String,
    miou: f64,
    missed: usize,
    merged: usize,
    objects: usize,
    frames: usize,
    ms_per_frame: f64,
    sfm_ms_per_frame: Option<f64>,
}

/// The segmenter `iolite eval-seg` runs, with its settings.
fn segmenter(args: &EvalSegArgs) -> anyhow::Result<Box<dyn Segmenter>> {
    Ok(match args.segmentation {
        SegmentationMethod::Lbp => {
            let settings: LbpSettings = match &args.config {
                Some(path) => read_ron(path)?,
                None => LbpSettings::default(),
            };
            Box::new(LbpSegmenter::new(settings)?)
        }
        SegmentationMethod::Mask => {
            let settings: GeometricSettings = match &args.config {
                Some(path) => read_ron(path)?,
                None => GeometricSettings::default(),
            };
            Box::new(GeometricSegmenter::new(settings)?)
        }
    })
}

/// The recordings under `dataset`: itself if it has ground truth, else its sub-folders that
/// do, by name.
fn recordings(dataset: &Path) -> anyhow::Result<Vec<PathBuf>> {
    if dataset.join("ground_truth").is_dir() {
        return Ok(vec![dataset.to_owned()]);
    }
    let mut found: Vec<PathBuf> = std::fs::read_dir(dataset)
        .with_context(|| format!("cannot read {}", dataset.display()))?
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.join("ground_truth").is_dir())
        .collect();
    found.sort();
    if found.is_empty() {
        bail!(
            "{} holds no recording with ground truth (a folder with ground_truth/, as `iolite sim` writes)",
            dataset.display()
        );
    }
    Ok(found)
}

/// Reads a ground-truth label image.
pub(super) fn read_truth(path: &Path) -> anyhow::Result<LabelImage> {
    let img = image::open(path)
        .with_context(|| format!("cannot read the ground truth {}", path.display()))?
        .into_luma8();
    let (w, h) = img.dimensions();
    Ok(LabelImage::from_raw(w, h, img.into_raw())?)
}

/// Scores one recording.
fn eval_recording(
    dir: &Path,
    args: &EvalSegArgs,
    seg: &mut dyn Segmenter,
) -> anyhow::Result<SceneResult> {
    let rec = Recording::open(dir)?;
    let stereo = RecordedStereo::new(&rec)?;
    let mut sfm = match args.segmentation {
        SegmentationMethod::Mask => {
            Some(StereoPipeline::new(SfmSettings::default()).map_err(|e| anyhow::anyhow!(e))?)
        }
        SegmentationMethod::Lbp => None,
    };
    let scene = dir.file_name().map_or_else(
        || dir.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let mut score = Score::default();
    let (mut seg_s, mut sfm_s) = (0.0, 0.0);
    let mut points: Vec<PointXyzRgb> = Vec::new();
    let frames = args.frames.unwrap_or(usize::MAX).min(stereo.len());
    for i in 0..frames {
        let Some((header, payload)) = stereo.frame(i)? else {
            log::warn!("{scene}: left image {i} has no stereo partner; skipped");
            continue;
        };
        let left = header.left;
        if left.pixel_format() != Some(iolite_ports::PixelFormat::Rgb8) {
            bail!("{scene}: eval-seg needs rgb images");
        }
        let image = RgbImage::new(left.width, left.height, &payload[..left.byte_len()])?;
        let mut view = None;
        if let Some(sfm) = sfm.as_mut() {
            let start = Instant::now();
            match sfm
                .process(&header, &payload)
                .map_err(|e| anyhow::anyhow!(e))?
            {
                Outcome::Matched => {}
                other => bail!("{scene}: frame {i} was not matched by sfm: {other:?}"),
            }
            sfm.fill_cloud(&header, &payload, &mut points);
            view = Some(sfm.left_view());
            sfm_s += start.elapsed().as_secs_f64();
        }
        let input = SegmentationInput {
            image,
            cloud: view.map(|view| CloudInput {
                points: &points,
                view,
            }),
        };
        let start = Instant::now();
        let labels = seg.segment(&input)?;
        seg_s += start.elapsed().as_secs_f64();
        let truth = read_truth(
            &dir.join("ground_truth")
                .join(format!("{:05}_labels.png", header.envelope.seq)),
        )?;
        let frame_score = score_frame(&labels, &truth, MIN_OBJECT_AREA)?;
        if log::log_enabled!(log::Level::Info) {
            log::info!(
                "{scene} frame {i}: {} blobs, IoU {:?}, missed {}, merged {}",
                labels.blobs().len(),
                frame_score
                    .objects
                    .iter()
                    .map(|o| (o.label, (o.iou * 100.0).round() / 100.0))
                    .collect::<Vec<_>>(),
                frame_score.missed,
                frame_score.merged
            );
        }
        score.add(&frame_score);
        if let Some(save) = &args.save_dir
            && i == 0
        {
            save_picture(save, &scene, args, image, &labels)?;
        }
    }
    if score.frames == 0 {
        bail!("{scene}: no stereo frame could be scored");
    }
    let n = score.frames as f64;
    Ok(SceneResult {
        scene,
        miou: score.miou(),
        missed: score.missed,
        merged: score.merged,
        objects: score.objects,
        frames: score.frames,
        ms_per_frame: seg_s * 1e3 / n,
        sfm_ms_per_frame: sfm.is_some().then_some(sfm_s * 1e3 / n),
    })
}

/// Writes `<scene>-<method>.png`: the labels tinted over the left image of the first frame.
fn save_picture(
    dir: &Path,
    scene: &str,
    args: &EvalSegArgs,
    image: RgbImage<'_>,
    labels: &LabelImage,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)?;
    let rgb = image::RgbImage::from_raw(image.width(), image.height(), image.data().to_vec())
        .context("image size")?;
    let gray = image::GrayImage::from_raw(labels.width(), labels.height(), labels.data().to_vec())
        .context("label size")?;
    let path = dir.join(format!("{scene}-{}.png", args.segmentation.name()));
    tinted_labels(&rgb, &gray)
        .save(&path)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Runs `iolite eval-seg`.
pub fn run(args: &EvalSegArgs) -> anyhow::Result<ExitCode> {
    let dirs = recordings(&args.dataset)?;
    let mut seg = segmenter(args)?;
    let mut results = Vec::new();
    let mut table = String::from(
        "| scene | method | frames | objects | mIoU | missed | merged | ms/frame | sfm ms/frame |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for dir in &dirs {
        let r = eval_recording(dir, args, seg.as_mut())?;
        let _ = writeln!(
            table,
            "| {} | {} | {} | {} | {:.3} | {} | {} | {:.2} | {} |",
            r.scene,
            args.segmentation.name(),
            r.frames,
            r.objects,
            r.miou,
            r.missed,
            r.merged,
            r.ms_per_frame,
            r.sfm_ms_per_frame
                .map_or_else(|| "-".into(), |ms| format!("{ms:.2}"))
        );
        results.push(r);
    }
    print!("{table}");
    let frames: usize = results.iter().map(|r| r.frames).sum();
    let objects: usize = results.iter().map(|r| r.objects).sum();
    let iou_sum: f64 = results.iter().map(|r| r.miou * r.objects as f64).sum();
    let ms: f64 = results
        .iter()
        .map(|r| r.ms_per_frame * r.frames as f64)
        .sum::<f64>()
        / frames.max(1) as f64;
    let summary = serde_json::json!({
        "segmentation": args.segmentation.name(),
        "miou": if objects == 0 { 1.0 } else { iou_sum / objects as f64 },
        "missed": results.iter().map(|r| r.missed).sum::<usize>(),
        "merged": results.iter().map(|r| r.merged).sum::<usize>(),
        "frames": frames,
        "ms_per_frame": ms,
        "scenes": results,
    });
    println!("{summary}");
    Ok(ExitCode::SUCCESS)
}

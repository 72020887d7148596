//! `iolite disparity` (one rectified pair to a PFM) and `iolite eval-stereo` (bad-pixel rates
//! and throughput on a Middlebury-style dataset).

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{Context as _, bail, ensure};
use iolite_recording::FloatImage;
use iolite_stereo::{Disparity, GrayImage, GroundTruth, Matcher, Params, evaluate};

use crate::cli::{DisparityArgs, EvalStereoArgs, MatcherArgs};

impl MatcherArgs {
    /// The matcher settings these options give.
    fn params(&self) -> Params {
        Params {
            max_disp: self.max_disp,
            fill_holes: self.fill,
            ..Params::default()
        }
    }
}

/// A grey image read from a file (colour is converted to luma).
fn read_gray(path: &Path) -> anyhow::Result<image::GrayImage> {
    Ok(image::open(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .into_luma8())
}

fn gray(img: &image::GrayImage) -> anyhow::Result<GrayImage<'_>> {
    Ok(GrayImage::new(
        img.width() as usize,
        img.height() as usize,
        img.as_raw(),
    )?)
}

/// Writes `disp` as PFM (float32, invalid `+inf`), refusing an existing file.
fn write_pfm(disp: &Disparity, path: &Path) -> anyhow::Result<()> {
    let image = FloatImage {
        width: u32::try_from(disp.width)?,
        height: u32::try_from(disp.height)?,
        data: disp.data.clone(),
    };
    image
        .save_pfm(path)
        .with_context(|| format!("cannot create {} (it must not exist)", path.display()))
}

/// A disparity image as a false-colour picture: 0 blue through cyan, green and yellow to
/// `max` red, invalid (non-finite) pixels black.
pub(super) fn disparity_picture(
    data: &[f32],
    width: u32,
    height: u32,
    max: f32,
) -> image::RgbImage {
    let mut img = image::RgbImage::new(width, height);
    for (px, d) in img.pixels_mut().zip(data) {
        if d.is_finite() {
            *px = image::Rgb(false_colour(d / max.max(1e-6)));
        }
    }
    img
}

/// Blue (0) through cyan, green and yellow to red (1).
fn false_colour(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0) * 4.0;
    let (r, g, b) = match t {
        t if t < 1.0 => (0.0, t, 1.0),
        t if t < 2.0 => (0.0, 1.0, 2.0 - t),
        t if t < 3.0 => (t - 2.0, 1.0, 0.0),
        t => (1.0, 4.0 - t, 0.0),
    };
    [r, g, b].map(|c| (c * 255.0).round() as u8)
}

/// Writes `disp` as a false-colour PNG (red at `max_disp`, invalid black), refusing an
/// existing file.
fn write_png(disp: &Disparity, max_disp: usize, path: &Path) -> anyhow::Result<()> {
    ensure!(!path.exists(), "{} exists", path.display());
    disparity_picture(
        &disp.data,
        u32::try_from(disp.width)?,
        u32::try_from(disp.height)?,
        max_disp as f32,
    )
    .save(path)
    .with_context(|| format!("cannot write {}", path.display()))
}

/// Runs `iolite disparity`.
pub fn disparity(args: &DisparityArgs) -> anyhow::Result<ExitCode> {
    let left = read_gray(&args.left)?;
    let right = read_gray(&args.right)?;
    let mut matcher = Matcher::new(args.matcher.params())?;
    let start = Instant::now();
    let disp = matcher.compute(&gray(&left)?, &gray(&right)?)?;
    let ms = start.elapsed().as_secs_f64() * 1e3;
    write_pfm(disp, &args.out)?;
    if let Some(png) = &args.png {
        write_png(disp, args.matcher.max_disp, png)?;
    }
    eprintln!(
        "{}x{}, {} disparities: {:.1} ms, {:.1}% valid; wrote {}",
        disp.width,
        disp.height,
        args.matcher.max_disp,
        ms,
        100.0 * disp.valid_fraction(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// One pair of a dataset: its name and its three files.
struct Pair {
    name: String,
    left: PathBuf,
    right: PathBuf,
    truth: PathBuf,
}

/// The pairs of a Middlebury 2003 style folder: each sub-folder with `im2.png` (left),
/// `im6.png` (right) and `disp2.png` (left ground truth, disparity x 4, 0 unknown).
fn pairs(dataset: &Path) -> anyhow::Result<Vec<Pair>> {
    let entries = std::fs::read_dir(dataset)
        .with_context(|| format!("cannot read the dataset folder {}", dataset.display()))?;
    let mut out = Vec::new();
    for entry in entries {
        let dir = entry?.path();
        if !dir.is_dir() {
            continue;
        }
        let pair = Pair {
            name: dir
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default(),
            left: dir.join("im2.png"),
            right: dir.join("im6.png"),
            truth: dir.join("disp2.png"),
        };
        for f in [&pair.left, &pair.right, &pair.truth] {
            ensure!(f.is_file(), "{} is missing", f.display());
        }
        out.push(pair);
    }
    out.sort_by(|a, b| b.name.cmp(&a.name));
    if out.is_empty() {
        bail!(
            "{} holds no pair folders (each with im2.png, im6.png, disp2.png)",
            dataset.display()
        );
    }
    Ok(out)
}

/// Runs `iolite eval-stereo`.
pub fn eval(args: &EvalStereoArgs) -> anyhow::Result<ExitCode> {
    ensure!(args.repeat > 0, "--repeat must be at least 1");
    let pairs = pairs(&args.dataset)?;
    println!(
        "# iolite sfm matcher: census 9x7, SGM 8 paths, max_disp {}, {} threads, median of {} runs after one warm-up",
        args.matcher.max_disp,
        rayon::current_num_threads(),
        args.repeat
    );
    println!(
        "# bad-k = share of ground-truth pixels (gt > 0) missing or off by more than k px; Mde/s = width*height*max_disp/time/1e6"
    );
    println!(
        "{:<8} {:<14} {:>7} {:>7} {:>9} {:>8} {:>8}",
        "pair", "matcher", "bad1%", "bad2%", "invalid%", "ms", "Mde/s"
    );
    let variants: Vec<(&str, bool)> = if args.matcher.fill {
        vec![("sfm+fill", true)]
    } else {
        vec![("sfm", false), ("sfm+fill", true)]
    };
    for pair in &pairs {
        let left = read_gray(&pair.left)?;
        let right = read_gray(&pair.right)?;
        let truth = read_gray(&pair.truth)?;
        ensure!(
            left.dimensions() == right.dimensions() && left.dimensions() == truth.dimensions(),
            "{}: the images and the ground truth differ in size",
            pair.name
        );
        let gt = GroundTruth::from_scaled(
            truth.width() as usize,
            truth.height() as usize,
            truth.as_raw(),
            4.0,
        );
        let (l, r) = (gray(&left)?, gray(&right)?);
        for &(label, fill) in &variants {
            let mut matcher = Matcher::new(Params {
                fill_holes: fill,
                ..args.matcher.params()
            })?;
            matcher.compute(&l, &r)?;
            let mut times = Vec::with_capacity(args.repeat);
            for _ in 0..args.repeat {
                let start = Instant::now();
                matcher.compute(&l, &r)?;
                times.push(start.elapsed().as_secs_f64());
            }
            times.sort_by(f64::total_cmp);
            let t = times[times.len() / 2];
            let disp = matcher.compute(&l, &r)?;
            let rates = evaluate(disp, &gt);
            let evals = (disp.width * disp.height * args.matcher.max_disp) as f64;
            println!(
                "{:<8} {:<14} {:>7.2} {:>7.2} {:>9.2} {:>8.1} {:>8.1}",
                pair.name,
                label,
                100.0 * rates.bad1,
                100.0 * rates.bad2,
                100.0 * rates.invalid,
                t * 1e3,
                evals / t / 1e6
            );
            if let Some(dir) = &args.save_dir {
                std::fs::create_dir_all(dir)?;
                write_pfm(disp, &dir.join(format!("{}_{label}.pfm", pair.name)))?;
                write_png(
                    disp,
                    args.matcher.max_disp,
                    &dir.join(format!("{}_{label}.png", pair.name)),
                )?;
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

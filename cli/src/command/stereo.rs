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

/// How a pair stores its ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Truth {
    /// An 8-bit PNG of disparity x scale, 0 unknown.
    Scaled(f32),
    /// A float PFM, inf (or 0) unknown.
    Float,
}

/// One pair of a dataset: its name, its three files, how its truth is stored and the
/// disparities it needs.
struct Pair {
    name: String,
    left: PathBuf,
    right: PathBuf,
    truth_file: PathBuf,
    truth: Truth,
    max_disp: usize,
}

/// The pair in folder `dir`, by the Middlebury layout its files follow.
fn pair_in(dir: &Path) -> anyhow::Result<Option<Pair>> {
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let has = |f: &str| dir.join(f).is_file();
    let (left, right, truth_file, truth, max_disp) = if has("im2.png") {
        ("im2.png", "im6.png", "disp2.png", Truth::Scaled(4.0), 64)
    } else if has("view1.png") {
        // Middlebury 2005 (third size, about 463 wide: x 3) and 2006 (half size, about 650: x 2).
        let (w, _) = image::image_dimensions(dir.join("view1.png"))
            .with_context(|| format!("cannot read {}", dir.join("view1.png").display()))?;
        let (scale, max_disp) = if w < 560 { (3.0, 96) } else { (2.0, 128) };
        (
            "view1.png",
            "view5.png",
            "disp1.png",
            Truth::Scaled(scale),
            max_disp,
        )
    } else if has("im0.png") {
        ("im0.png", "im1.png", "disp0.pfm", Truth::Float, 64)
    } else {
        return Ok(None);
    };
    let pair = Pair {
        name,
        left: dir.join(left),
        right: dir.join(right),
        truth_file: dir.join(truth_file),
        truth,
        max_disp,
    };
    for f in [&pair.left, &pair.right, &pair.truth_file] {
        ensure!(f.is_file(), "{} is missing", f.display());
    }
    Ok(Some(pair))
}

/// The pairs of a Middlebury folder (see [`EvalStereoArgs::dataset`]), by name.
fn pairs(dataset: &Path) -> anyhow::Result<Vec<Pair>> {
    let entries = std::fs::read_dir(dataset)
        .with_context(|| format!("cannot read the dataset folder {}", dataset.display()))?;
    let mut out = Vec::new();
    for entry in entries {
        let dir = entry?.path();
        if dir.is_dir()
            && let Some(pair) = pair_in(&dir)?
        {
            out.push(pair);
        }
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    if out.is_empty() {
        bail!(
            "{} holds no pair folders (im2.png/im6.png/disp2.png, view1.png/view5.png/disp1.png \
             or im0.png/im1.png/disp0.pfm)",
            dataset.display()
        );
    }
    Ok(out)
}

/// The ground truth of `pair`.
fn ground_truth(pair: &Pair) -> anyhow::Result<GroundTruth> {
    Ok(match pair.truth {
        Truth::Scaled(scale) => {
            let t = read_gray(&pair.truth_file)?;
            GroundTruth::from_scaled(t.width() as usize, t.height() as usize, t.as_raw(), scale)
        }
        Truth::Float => {
            let t = FloatImage::read_pfm(&pair.truth_file)
                .with_context(|| format!("cannot read {}", pair.truth_file.display()))?;
            GroundTruth {
                width: t.width as usize,
                height: t.height as usize,
                data: t
                    .data
                    .iter()
                    .map(|&d| (d.is_finite() && d > 0.0).then_some(d))
                    .collect(),
            }
        }
    })
}

/// Runs `iolite eval-stereo`.
pub fn eval(args: &EvalStereoArgs) -> anyhow::Result<ExitCode> {
    ensure!(args.repeat > 0, "--repeat must be at least 1");
    let pairs = pairs(&args.dataset)?;
    println!(
        "# iolite sfm matcher: census 9x7, SGM 8 paths, {} threads, median of {} runs after one warm-up",
        rayon::current_num_threads(),
        args.repeat
    );
    println!(
        "# bad-k = share of ground-truth pixels missing or off by more than k px (missing = bad); \
         invalid = missing; wrong = valid but off by more than 2 px; Mde/s = width*height*disparities/time/1e6"
    );
    println!(
        "{:<10} {:<10} {:>5} {:>7} {:>7} {:>9} {:>7} {:>8} {:>8}",
        "pair", "matcher", "disp", "bad1%", "bad2%", "invalid%", "wrong%", "ms", "Mde/s"
    );
    let variants: Vec<(&str, bool)> = if args.fill {
        vec![("sfm+fill", true)]
    } else {
        vec![("sfm", false), ("sfm+fill", true)]
    };
    for pair in &pairs {
        let left = read_gray(&pair.left)?;
        let right = read_gray(&pair.right)?;
        let gt = ground_truth(pair)?;
        ensure!(
            left.dimensions() == right.dimensions()
                && (left.width() as usize, left.height() as usize) == (gt.width, gt.height),
            "{}: the images and the ground truth differ in size",
            pair.name
        );
        let max_disp = args.max_disp.unwrap_or(pair.max_disp);
        let (l, r) = (gray(&left)?, gray(&right)?);
        for &(label, fill) in &variants {
            let mut matcher = Matcher::new(Params {
                max_disp,
                fill_holes: fill,
                ..Params::default()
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
            let evals = (disp.width * disp.height * max_disp) as f64;
            println!(
                "{:<10} {:<10} {:>5} {:>7.2} {:>7.2} {:>9.2} {:>7.2} {:>8.1} {:>8.1}",
                pair.name,
                label,
                max_disp,
                100.0 * rates.bad1,
                100.0 * rates.bad2,
                100.0 * rates.invalid,
                100.0 * (rates.bad2 - rates.invalid),
                t * 1e3,
                evals / t / 1e6
            );
            if let Some(dir) = &args.save_dir {
                std::fs::create_dir_all(dir)?;
                write_pfm(disp, &dir.join(format!("{}_{label}.pfm", pair.name)))?;
                write_png(
                    disp,
                    max_disp,
                    &dir.join(format!("{}_{label}.png", pair.name)),
                )?;
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}

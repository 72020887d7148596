//! Times the matcher on a Middlebury 2003 pair (quarter size, 64 disparities), from
//! `../shared/data/stereo/middlebury` beside the checkout:
//!
//! ```text
//! cargo run --release -p iolite-stereo --example timing -- [teddy|cones] [frames]
//! RAYON_NUM_THREADS=1 cargo run --release -p iolite-stereo --example timing
//! ```
//!
//! One frame warms the matcher up (its buffers are sized on the first frame), then the
//! frames are timed one by one; the fastest and the median are printed.

use std::path::PathBuf;
use std::time::Instant;

use iolite_stereo::{GrayImage, Matcher, Params};

fn main() {
    let mut args = std::env::args().skip(1);
    let pair = args.next().unwrap_or_else(|| "teddy".into());
    let frames: usize = args
        .next()
        .map_or(20, |n| n.parse().expect("frames: a number"));
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/data/stereo/middlebury")
        .join(&pair);
    let gray = |name: &str| {
        let path = dir.join(name);
        image::open(&path)
            .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
            .into_luma8()
    };
    let (left, right) = (gray("im2.png"), gray("im6.png"));
    let (w, h) = (left.width() as usize, left.height() as usize);
    let left = GrayImage::new(w, h, left.as_raw()).unwrap();
    let right = GrayImage::new(w, h, right.as_raw()).unwrap();
    let mut matcher = Matcher::new(Params::default()).unwrap();
    let valid = matcher.compute(&left, &right).unwrap().valid_fraction();
    let mut ms: Vec<f64> = (0..frames.max(1))
        .map(|_| {
            let start = Instant::now();
            matcher.compute(&left, &right).unwrap();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    ms.sort_by(f64::total_cmp);
    println!(
        "{pair} {w}x{h}, {} threads: {:.2} ms fastest, {:.2} ms median of {} frames ({:.1}% valid)",
        rayon::current_num_threads(),
        ms[0],
        ms[ms.len() / 2],
        ms.len(),
        100.0 * valid
    );
}

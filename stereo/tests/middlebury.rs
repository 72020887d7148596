//! The matcher on the Middlebury 2003 pairs (../shared/data/stereo/middlebury), against their
//! ground truth: a missing disparity counts as bad.

use std::path::PathBuf;

use iolite_stereo::{GrayImage, GroundTruth, Matcher, Params, evaluate};

fn dataset() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/stereo/middlebury");
    assert!(
        dir.is_dir(),
        "{} is missing: the tests need ../shared/data beside the checkout",
        dir.display()
    );
    dir
}

fn gray(path: PathBuf) -> image::GrayImage {
    image::open(&path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .into_luma8()
}

/// (bad-1, bad-2, invalid) of the matcher on a pair.
fn score(pair: &str, params: Params) -> (f64, f64, f64) {
    let dir = dataset().join(pair);
    let (l, r, t) = (
        gray(dir.join("im2.png")),
        gray(dir.join("im6.png")),
        gray(dir.join("disp2.png")),
    );
    let (w, h) = (l.width() as usize, l.height() as usize);
    let gt = GroundTruth::from_scaled(w, h, t.as_raw(), 4.0);
    let mut m = Matcher::new(params).unwrap();
    let start = std::time::Instant::now();
    let disp = m
        .compute(
            &GrayImage::new(w, h, l.as_raw()).unwrap(),
            &GrayImage::new(w, h, r.as_raw()).unwrap(),
        )
        .unwrap();
    let ms = start.elapsed().as_secs_f64() * 1e3;
    let rates = evaluate(disp, &gt);
    eprintln!(
        "{pair} fill={}: bad1 {:.2}% bad2 {:.2}% invalid {:.2}% ({ms:.1} ms, first run)",
        params.fill_holes,
        100.0 * rates.bad1,
        100.0 * rates.bad2,
        100.0 * rates.invalid
    );
    (rates.bad1, rates.bad2, rates.invalid)
}

#[test]
fn teddy_and_cones_beat_the_thresholds() {
    for pair in ["teddy", "cones"] {
        let (_, bad2, invalid) = score(pair, Params::default());
        let (_, bad2_filled, _) = score(
            pair,
            Params {
                fill_holes: true,
                ..Params::default()
            },
        );
        assert!(bad2 < 0.30, "{pair}: bad-2 {bad2}");
        assert!(invalid < 0.25, "{pair}: invalid {invalid}");
        assert!(bad2_filled < bad2, "{pair}: filling helps");
    }
}

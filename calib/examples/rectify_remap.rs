//! Rectifies a synthetic 320x240 frame of a verged iCub eye pair and prints how long building
//! the maps and remapping take (a quick measurement, not a benchmark).
//!
//! `cargo run --release -p iolite-calib --example rectify_remap [iterations]`

use std::time::Instant;

use iolite_calib::{Rectification, RectifyCache, Resolution, StereoIntrinsics};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let iterations: u32 = std::env::args().nth(1).map_or(Ok(2000), |a| a.parse())?;
    let cams = StereoIntrinsics::icub(Resolution::Qvga);
    let eye = |x: f64, yaw_deg: f64| {
        Isometry3::from_parts(
            Translation3::new(x, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), yaw_deg.to_radians()),
        )
    };
    let rect = Rectification::new(
        &eye(-0.034, 5.0),
        &eye(0.034, -5.0),
        &cams.left,
        &cams.right,
    )?;

    let mut cache = RectifyCache::new(true);
    let t = Instant::now();
    let (left, _) = cache.update(&rect)?;
    println!(
        "built both maps (with distortion) in {:.2} ms; left valid {} of {}",
        t.elapsed().as_secs_f64() * 1e3,
        left.valid_count(),
        320 * 240
    );

    // The eyes verge a little more: the maps are rebuilt (now with rayon's threads started).
    let verged = Rectification::new(
        &eye(-0.034, 5.5),
        &eye(0.034, -5.5),
        &cams.left,
        &cams.right,
    )?;
    let t = Instant::now();
    cache.update(&verged)?;
    println!(
        "rebuilt both maps in {:.2} ms ({} builds)",
        t.elapsed().as_secs_f64() * 1e3,
        cache.rebuilds()
    );
    let (left, _) = cache.update(&verged)?;

    let (w, h) = (320u32, 240u32);
    let gray: Vec<u8> = (0..w * h).map(|i| (i * 7 % 251) as u8).collect();
    let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i * 13 % 253) as u8).collect();
    let mut dst = vec![0u8; (left.width() * left.height()) as usize];
    for (name, src, rgb_input) in [("gray", &gray, false), ("rgb -> gray", &rgb, true)] {
        let t = Instant::now();
        for _ in 0..iterations {
            if rgb_input {
                left.remap_rgb_to_gray(src, w, h, &mut dst)?;
            } else {
                left.remap_gray(src, w, h, &mut dst)?;
            }
        }
        let per = t.elapsed().as_secs_f64() / f64::from(iterations);
        println!("remap {name} 320x240: {:.3} ms per frame", per * 1e3);
    }
    Ok(())
}

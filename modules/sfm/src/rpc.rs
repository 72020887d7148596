//! SFM's RPC words, parsed into a typed command.
//!
//! | request | reply |
//! |---|---|
//! | `Point u v`, `Left u v` | `X Y Z`: the point seen at left pixel (u, v), left camera frame |
//! | `Right u v` | `X Y Z` in the right camera frame |
//! | `Root u v` | `X Y Z` in the root frame |
//! | `u v` (two numbers) | `X Y Z uR vR`: root point and the matching right pixel |
//! | `Rect tlx tly w h [step]` | root triplets, scanned column by column (u outer, v inner) |
//! | `Points u1 v1 u2 v2 ...` | one root triplet per pixel |
//! | `Flood3D u v [dist]` | `u v X Y Z ...` of the region grown from the seed (default 0.004 m), or `NACK` for an invalid seed |
//! | `uL vL uR vR ...` (a multiple of 4 numbers) | root triplets of the triangulated matches |
//! | `cart2stereo X Y Z` | `uL vL uR vR`: the root point's pixels in both images |
//! | `setNumDisp n` | `ACK` (n a multiple of 32, 32 to 256) |
//! | `stats` | frames processed, pairs dropped, map rebuilds, last matching time (iolite's) |
//!
//! As in SFM, pixels are pixels of the (unrectified) left image, an invalid point is `0 0 0`,
//! and words SFM does not know get `NACK` (here with the reason after it).

use iolite_ports::{Bottle, Value};
use iolite_robots::math::Point3;

use crate::CameraFrame;

/// The largest number of points one request may ask for.
pub const MAX_POINTS: usize = 1 << 20;

/// A parsed request.
#[derive(Debug, Clone, PartialEq)]
pub enum SfmCommand {
    /// `Point`/`Left`/`Right`/`Root u v`.
    Point(CameraFrame, f64, f64),
    /// `u v`: root point and right pixel.
    PointAndRight(f64, f64),
    /// `Rect tlx tly w h step`.
    Rect {
        /// Top-left u.
        tlx: i64,
        /// Top-left v.
        tly: i64,
        /// Width in pixels.
        w: i64,
        /// Height in pixels.
        h: i64,
        /// Sampling step.
        step: i64,
    },
    /// `Points u1 v1 ...`.
    Points(Vec<(f64, f64)>),
    /// `Flood3D u v dist`.
    Flood {
        /// Seed u.
        u: i64,
        /// Seed v.
        v: i64,
        /// Largest distance between neighbouring points, m.
        dist: f64,
    },
    /// `uL vL uR vR ...`.
    Matches(Vec<[f64; 4]>),
    /// `cart2stereo X Y Z`.
    Cart2Stereo(Point3),
    /// `setNumDisp n`.
    SetNumDisp(i64),
    /// `stats`.
    Stats,
    /// `calibrate`: the extrinsics estimated again from the current pair.
    Calibrate,
    /// `getH`: the extrinsics in use, 16 numbers.
    GetH,
    /// `save`: the extrinsics in use written to the SFM file.
    Save,
}

fn number(v: Option<&Value>, what: &str) -> Result<f64, String> {
    let v = v.ok_or_else(|| format!("missing {what}"))?;
    match v.as_float() {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(format!("{what} must be a finite number, got {v}")),
    }
}

fn integer(v: Option<&Value>, what: &str) -> Result<i64, String> {
    let x = number(v, what)?;
    if x.abs() > 1e9 {
        return Err(format!("{what} out of range: {x}"));
    }
    Ok(x.round() as i64)
}

fn numbers(values: &[Value]) -> Result<Vec<f64>, String> {
    values
        .iter()
        .enumerate()
        .map(|(i, v)| number(Some(v), &format!("value {}", i + 1)))
        .collect()
}

/// Parses a request.
///
/// # Errors
/// The reason, for words SFM does not know or malformed arguments.
pub fn parse(b: &Bottle) -> Result<SfmCommand, String> {
    let all = b.values();
    let Some(first) = all.first() else {
        return Err("empty request".into());
    };
    let word = first.as_word();
    let Some(word) = word else {
        // Bare numbers: `u v` or quadruples of matches.
        let xs = numbers(all)?;
        return match xs.len() {
            2 => Ok(SfmCommand::PointAndRight(xs[0], xs[1])),
            n if n % 4 == 0 => {
                if n / 4 > MAX_POINTS {
                    return Err(format!("at most {MAX_POINTS} matches a request"));
                }
                Ok(SfmCommand::Matches(
                    xs.chunks_exact(4)
                        .map(|c| [c[0], c[1], c[2], c[3]])
                        .collect(),
                ))
            }
            n => Err(format!(
                "{n} numbers: give `u v` or quadruples `uL vL uR vR`"
            )),
        };
    };
    let arg = |i: usize| all.get(i);
    let pixel = |frame| -> Result<SfmCommand, String> {
        Ok(SfmCommand::Point(
            frame,
            number(arg(1), "u")?,
            number(arg(2), "v")?,
        ))
    };
    match word.as_ref() {
        "Point" | "Left" => pixel(CameraFrame::Left),
        "Right" => pixel(CameraFrame::Right),
        "Root" => pixel(CameraFrame::Root),
        "Rect" => {
            let step = match arg(5) {
                Some(v) => integer(Some(v), "step")?,
                None => 1,
            };
            let (w, h) = (integer(arg(3), "w")?, integer(arg(4), "h")?);
            if step < 1 || w < 0 || h < 0 {
                return Err("Rect needs w >= 0, h >= 0 and step >= 1".into());
            }
            let n = ((w as u64).div_ceil(step as u64) as u128)
                * ((h as u64).div_ceil(step as u64) as u128);
            if n > MAX_POINTS as u128 {
                return Err(format!("Rect asks for {n} points, at most {MAX_POINTS}"));
            }
            Ok(SfmCommand::Rect {
                tlx: integer(arg(1), "tlx")?,
                tly: integer(arg(2), "tly")?,
                w,
                h,
                step,
            })
        }
        "Points" => {
            let xs = numbers(&all[1..])?;
            if xs.len() % 2 != 0 {
                return Err("Points takes pairs `u v`".into());
            }
            if xs.len() / 2 > MAX_POINTS {
                return Err(format!("at most {MAX_POINTS} points a request"));
            }
            Ok(SfmCommand::Points(
                xs.chunks_exact(2).map(|c| (c[0], c[1])).collect(),
            ))
        }
        "Flood3D" => {
            let dist = match arg(3) {
                Some(v) => number(Some(v), "dist")?,
                None => 0.004,
            };
            if dist < 0.0 {
                return Err("dist must be >= 0".into());
            }
            Ok(SfmCommand::Flood {
                u: integer(arg(1), "u")?,
                v: integer(arg(2), "v")?,
                dist,
            })
        }
        "cart2stereo" => Ok(SfmCommand::Cart2Stereo(Point3::new(
            number(arg(1), "X")?,
            number(arg(2), "Y")?,
            number(arg(3), "Z")?,
        ))),
        "setNumDisp" => Ok(SfmCommand::SetNumDisp(integer(arg(1), "n")?)),
        "stats" => Ok(SfmCommand::Stats),
        "calibrate" => Ok(SfmCommand::Calibrate),
        "getH" => Ok(SfmCommand::GetH),
        "save" => Ok(SfmCommand::Save),
        other => Err(format!("unknown command {other:?} (try help)")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(text: &str) -> Result<SfmCommand, String> {
        parse(&text.parse::<Bottle>().unwrap())
    }

    #[test]
    fn sfm_words() {
        assert_eq!(
            p("Point 160 120"),
            Ok(SfmCommand::Point(CameraFrame::Left, 160.0, 120.0))
        );
        assert_eq!(
            p("Root 1.5 2"),
            Ok(SfmCommand::Point(CameraFrame::Root, 1.5, 2.0))
        );
        assert_eq!(p("10 20"), Ok(SfmCommand::PointAndRight(10.0, 20.0)));
        assert_eq!(
            p("Rect 1 2 3 4"),
            Ok(SfmCommand::Rect {
                tlx: 1,
                tly: 2,
                w: 3,
                h: 4,
                step: 1
            })
        );
        assert_eq!(
            p("Points 1 2 3 4"),
            Ok(SfmCommand::Points(vec![(1.0, 2.0), (3.0, 4.0)]))
        );
        assert_eq!(
            p("Flood3D 5 6"),
            Ok(SfmCommand::Flood {
                u: 5,
                v: 6,
                dist: 0.004
            })
        );
        assert_eq!(
            p("1 2 3 4 5 6 7 8"),
            Ok(SfmCommand::Matches(vec![
                [1.0, 2.0, 3.0, 4.0],
                [5.0, 6.0, 7.0, 8.0]
            ]))
        );
        assert_eq!(p("setNumDisp 64"), Ok(SfmCommand::SetNumDisp(64)));
    }

    #[test]
    fn malformed_requests_are_refused() {
        for bad in [
            "Point 1",
            "Point a b",
            "Point 1 nan",
            "Rect 0 0 10 10 0",
            "Rect 0 0 100000 100000",
            "Points 1 2 3",
            "Flood3D 1 2 -1",
            "1 2 3",
            "cart2stereo 1 2",
        ] {
            assert!(p(bad).is_err(), "{bad} was accepted");
        }
    }
}

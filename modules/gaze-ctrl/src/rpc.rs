//! The RPC words of iKinGazeCtrl that this module answers, parsed into a typed command.
//!
//! | request | reply |
//! |---|---|
//! | `get pose left\|right\|head` | `[ack] (x y z ax ay az theta) (seq stamp)` |
//! | `get 2D (left\|right x y z)` | `[ack] (u v)` |
//! | `get 3D mono (left\|right u v z)` | `[ack] (x y z)` (z: depth along the optical axis) |
//! | `get 3D stereo (uL vL uR vR)` | `[ack] (x y z)` (triangulated) |
//! | `get 3D proj (left\|right u v a b c d)` | `[ack] (x y z)` (ray through the pixel met with the plane a x + b y + c z + d = 0) |
//! | `get fixation` | `[ack] (x y z)` (the current fixation point) |
//! | `look 3D (x y z)` | `[ack]`; the angles that fixate the point go out on `<name>/qd:o` |
//! | `solve 3D (x y z)` | `[ack] (neck_pitch neck_roll neck_yaw tilt version vergence) error_m` (deg) or `[nack] ...` out of range |
//! | `look mono (left\|right u v z)`, `look stereo (uL vL uR vR)` | as `look 3D`, at the back-projected or triangulated point |
//! | `bind pitch\|roll\|yaw min max` (deg), `bind eyes ver` | `[ack]`: later `look`/`solve` keep that joint in range (eyes: version 0, vergence `ver`) |
//! | `clear pitch\|roll\|yaw\|eyes` | `[ack]`: the range is the robot's again |
//! | `stop` | `[ack]` |
//!
//! Words may be vocabs or strings (`[get]` or `get`). Anything else gets `[nack] "reason"`.

use iolite_ports::{Bottle, Value};
use iolite_robots::math::Point3;

/// Which camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Eye {
    /// The left camera.
    Left,
    /// The right camera.
    Right,
}

/// Whose pose `get pose` asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frame {
    /// A camera.
    Eye(Eye),
    /// The head centre.
    Head,
}

/// What `bind` and `clear` restrict.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    /// Neck pitch range.
    Pitch,
    /// Neck roll range.
    Roll,
    /// Neck yaw range.
    Yaw,
    /// Eyes: version held at 0 and vergence at a value (iKinGazeCtrl's `blockEyes`).
    Eyes,
}

fn bound(v: Option<&Value>) -> Result<Bound, String> {
    match word(v).as_deref() {
        Some("pitch") => Ok(Bound::Pitch),
        Some("roll") => Ok(Bound::Roll),
        Some("yaw") => Ok(Bound::Yaw),
        Some("eyes") => Ok(Bound::Eyes),
        other => Err(format!("expected pitch, roll, yaw or eyes, got {other:?}")),
    }
}

/// A parsed request.
#[derive(Debug, Clone, PartialEq)]
pub enum GazeCommand {
    /// `get pose ...`.
    Pose(Frame),
    /// `get 2D (eye x y z)`.
    To2d(Eye, Point3),
    /// `get 3D mono (eye u v z)`.
    Mono(Eye, f64, f64, f64),
    /// `get 3D stereo (uL vL uR vR)`.
    Stereo([f64; 4]),
    /// `get 3D proj (eye u v a b c d)`.
    Proj(Eye, f64, f64, [f64; 4]),
    /// `get fixation`.
    Fixation,
    /// `look 3D (x y z)`.
    Look(Point3),
    /// `look mono (eye u v z)`: look at the point seen at a pixel, at a depth.
    LookMono(Eye, f64, f64, f64),
    /// `look stereo (uL vL uR vR)`: look at the triangulated point.
    LookStereo([f64; 4]),
    /// `bind pitch|roll|yaw min max` (degrees) or `bind eyes ver`: restrict a gaze joint.
    Bind(Bound, f64, f64),
    /// `clear pitch|roll|yaw|eyes`: restore the joint's range.
    Clear(Bound),
    /// `solve 3D (x y z)`.
    Solve(Point3),
    /// `stop`.
    Stop,
}

fn word(v: Option<&Value>) -> Option<String> {
    v.and_then(Value::as_word).map(|w| w.into_owned())
}

fn eye(v: Option<&Value>) -> Result<Eye, String> {
    match word(v).as_deref() {
        Some("left") => Ok(Eye::Left),
        Some("right") => Ok(Eye::Right),
        other => Err(format!("expected left or right, got {other:?}")),
    }
}

/// The finite numbers of `list` from index `from`, exactly `n` of them.
fn numbers(list: &Bottle, from: usize, n: usize) -> Result<Vec<f64>, String> {
    let values: Option<Vec<f64>> = list
        .iter()
        .skip(from)
        .map(|v| v.as_float().filter(|x| x.is_finite()))
        .collect();
    match values {
        Some(v) if v.len() == n => Ok(v),
        _ => Err(format!("expected {n} finite numbers in ({list})")),
    }
}

fn list(v: Option<&Value>, what: &str) -> Result<Bottle, String> {
    v.and_then(Value::as_list)
        .cloned()
        .ok_or_else(|| format!("expected a list {what}"))
}

fn point(v: Option<&Value>) -> Result<Point3, String> {
    let l = list(v, "(x y z)")?;
    let n = numbers(&l, 0, 3)?;
    Ok(Point3::new(n[0], n[1], n[2]))
}

/// Parses a request; the error is the reason for the `[nack]`.
pub fn parse(cmd: &Bottle) -> Result<Option<GazeCommand>, String> {
    let w = |i| word(cmd.get(i));
    Ok(Some(match (w(0).as_deref(), w(1).as_deref()) {
        (Some("get"), Some("pose")) => match w(2).as_deref() {
            Some("head") => GazeCommand::Pose(Frame::Head),
            _ => GazeCommand::Pose(Frame::Eye(eye(cmd.get(2))?)),
        },
        (Some("get"), Some("2D")) => {
            let l = list(cmd.get(2), "(left|right x y z)")?;
            let n = numbers(&l, 1, 3)?;
            GazeCommand::To2d(eye(l.get(0))?, Point3::new(n[0], n[1], n[2]))
        }
        (Some("get"), Some("3D")) => match w(2).as_deref() {
            Some("mono") => {
                let l = list(cmd.get(3), "(left|right u v z)")?;
                let n = numbers(&l, 1, 3)?;
                GazeCommand::Mono(eye(l.get(0))?, n[0], n[1], n[2])
            }
            Some("stereo") => {
                let n = numbers(&list(cmd.get(3), "(uL vL uR vR)")?, 0, 4)?;
                GazeCommand::Stereo([n[0], n[1], n[2], n[3]])
            }
            Some("proj") => {
                let l = list(cmd.get(3), "(left|right u v a b c d)")?;
                let n = numbers(&l, 1, 6)?;
                GazeCommand::Proj(eye(l.get(0))?, n[0], n[1], [n[2], n[3], n[4], n[5]])
            }
            other => {
                return Err(format!(
                    "get 3D: expected mono, stereo or proj, got {other:?}"
                ));
            }
        },
        (Some("get"), Some("fixation")) => GazeCommand::Fixation,
        (Some("look"), Some("3D")) => GazeCommand::Look(point(cmd.get(2))?),
        (Some("look"), Some("mono")) => {
            let l = list(cmd.get(2), "(left|right u v z)")?;
            let n = numbers(&l, 1, 3)?;
            GazeCommand::LookMono(eye(l.get(0))?, n[0], n[1], n[2])
        }
        (Some("look"), Some("stereo")) => {
            let n = numbers(&list(cmd.get(2), "(uL vL uR vR)")?, 0, 4)?;
            GazeCommand::LookStereo([n[0], n[1], n[2], n[3]])
        }
        (Some("bind"), _) => {
            let which = bound(cmd.get(1))?;
            let n = numbers(cmd, 2, if which == Bound::Eyes { 1 } else { 2 })?;
            let (lo, hi) = if which == Bound::Eyes {
                (n[0], n[0])
            } else {
                (n[0], n[1])
            };
            if lo > hi {
                return Err("bind: min must not exceed max".into());
            }
            GazeCommand::Bind(which, lo, hi)
        }
        (Some("clear"), _) => GazeCommand::Clear(bound(cmd.get(1))?),
        (Some("solve"), Some("3D")) => GazeCommand::Solve(point(cmd.get(2))?),
        (Some("stop"), _) => GazeCommand::Stop,
        _ => return Ok(None),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(text: &str) -> Result<Option<GazeCommand>, String> {
        parse(&Bottle::parse(text).unwrap())
    }

    #[test]
    fn parses_the_wire_forms() {
        assert_eq!(
            p("[get] [pose] left"),
            Ok(Some(GazeCommand::Pose(Frame::Eye(Eye::Left))))
        );
        assert_eq!(p("get pose head"), Ok(Some(GazeCommand::Pose(Frame::Head))));
        assert_eq!(
            p("get 2D (right -0.3 0.1 0.0)"),
            Ok(Some(GazeCommand::To2d(
                Eye::Right,
                Point3::new(-0.3, 0.1, 0.0)
            )))
        );
        assert_eq!(
            p("get 3D mono (left 160 120 0.4)"),
            Ok(Some(GazeCommand::Mono(Eye::Left, 160.0, 120.0, 0.4)))
        );
        assert_eq!(
            p("get 3D stereo (160 120 150 120)"),
            Ok(Some(GazeCommand::Stereo([160.0, 120.0, 150.0, 120.0])))
        );
        assert_eq!(
            p("look 3D (-0.3 0 0.1)"),
            Ok(Some(GazeCommand::Look(Point3::new(-0.3, 0.0, 0.1))))
        );
        assert_eq!(p("help"), Ok(None));
        assert_eq!(
            p("look mono (right 10 20 0.5)"),
            Ok(Some(GazeCommand::LookMono(Eye::Right, 10.0, 20.0, 0.5)))
        );
        assert_eq!(
            p("bind pitch -10 5"),
            Ok(Some(GazeCommand::Bind(Bound::Pitch, -10.0, 5.0)))
        );
        assert_eq!(
            p("bind eyes 8"),
            Ok(Some(GazeCommand::Bind(Bound::Eyes, 8.0, 8.0)))
        );
        assert_eq!(p("clear yaw"), Ok(Some(GazeCommand::Clear(Bound::Yaw))));
        assert!(p("bind pitch 5 -10").is_err());
        assert!(p("bind nose 1 2").is_err());
    }

    #[test]
    fn malformed_requests_say_why() {
        assert!(p("get pose middle").unwrap_err().contains("left or right"));
        assert!(
            p("get 2D (left 1 2)")
                .unwrap_err()
                .contains("3 finite numbers")
        );
        assert!(p("look 3D (nan 0 0)").unwrap_err().contains("finite"));
        assert!(
            p("get 3D wrong")
                .unwrap_err()
                .contains("mono, stereo or proj")
        );
        assert!(p("look 3D 1 2 3").unwrap_err().contains("list"));
    }
}

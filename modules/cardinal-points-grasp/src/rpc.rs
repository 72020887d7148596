//! The module's RPC words, in cardinal-points-grasp's wire form.
//!
//! A superquadric `SQ` is find-superquadric's reply, `cx cy cz yaw_deg sx sy sz e1 e2`
//! (metres, degrees, semi-axes), or the original's 12-vector `cx cy cz ax ay az theta sx sy
//! sz e1 e2` (axis-angle orientation), flat or in one list. `HAND` is `left`, `right` or
//! `any` (both arms, the best picks; the default).
//!
//! | request | reply |
//! |---|---|
//! | `get_grasp_pose SQ [HAND]` | `[ack] hand (x y z ax ay az theta) (cost c) (pos_err m) (ori_err rad) (q (deg ...))`, or `[nack] "no feasible grasp: <reasons>"` |
//! | `grasp_pose SQ [HAND]` | `[ack] hand`: the choice alone |
//! | `get_ranked_grasps SQ [HAND]` | `[ack] ((hand approach step_deg cost cost_orientation cost_width pos_err ori_err (x y z ax ay az theta)) ...)`, best first |
//! | `get_raw_grasp_poses SQ [left\|right]` | `[ack] ((x y z ax ay az theta) ...)`: the 24 cardinal poses after the hand's transform, unchecked |
//! | `set table z` / `get table` | `[ack] z`: the table height (root z, metres) |
//! | `set w v` / `get w` | `[ack] v`: the orientation term's weight in the cost |
//! | `set obstacles (SQ SQ ...)` / `get obstacles` / `clear_obstacles` | `[ack] n`: the other objects the hand must miss |
//! | `halt` / `restart` | `[ack]`: after `halt`, grasp requests get `[nack]` until `restart` |
//!
//! The words that move the robot (`grasp`, `grasp_from_position`, `home`, `drop`) are
//! actionsRenderingEngine's job and get a `[nack]` saying so; an object named instead of a
//! superquadric gets a `[nack]` pointing to the iol-manager.

use iolite_grasp::Hand;
use iolite_ports::{Bottle, Value};
use iolite_superquadric::Superquadric;

/// Which hands a request plans for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandChoice {
    /// One hand.
    One(Hand),
    /// Both, the best picks.
    Any,
}

/// A parsed request.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspCommand {
    /// `get_grasp_pose`, `grasp_pose` (`full == false`) or `get_ranked_grasps`.
    Plan {
        /// The object.
        sq: Superquadric,
        /// Which hands.
        hands: HandChoice,
        /// What to answer with.
        answer: PlanAnswer,
    },
    /// `get_raw_grasp_poses`.
    Raw {
        /// The object.
        sq: Superquadric,
        /// The hand whose transform is applied.
        hand: Hand,
    },
    /// `set <key> <values...>`.
    Set(String, Vec<Value>),
    /// `get <key>`.
    Get(String),
    /// `clear_obstacles`.
    ClearObstacles,
    /// `halt`.
    Halt,
    /// `restart`.
    Restart,
}

/// How much of a plan a request wants back.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanAnswer {
    /// The chosen hand only.
    Hand,
    /// The chosen grasp with its pose, costs and joints.
    Best,
    /// Every reachable candidate.
    Ranked,
}

fn finite_numbers(values: &[Value]) -> Option<Vec<f64>> {
    let values = match values {
        [Value::List(l)] => l.values(),
        v => v,
    };
    values
        .iter()
        .map(|v| v.as_float().filter(|x| x.is_finite()))
        .collect()
}

/// Reads a superquadric from its 9- or 12-number wire forms.
///
/// # Errors
/// A reason naming what is wrong.
pub fn superquadric_from_wire(values: &[Value]) -> Result<Superquadric, String> {
    let n = finite_numbers(values).ok_or(
        "a superquadric is 9 finite numbers (cx cy cz yaw_deg sx sy sz e1 e2) or 12 \
         (cx cy cz ax ay az theta sx sy sz e1 e2)",
    )?;
    let sq = Superquadric::from_reply(&n).ok_or_else(|| match n.len() {
        9 | 12 => "the superquadric's rotation axis is zero".to_owned(),
        k => format!("a superquadric is 9 or 12 numbers, got {k}"),
    })?;
    if sq.axes.iter().any(|a| *a <= 0.0) || sq.e1 <= 0.0 || sq.e2 <= 0.0 {
        return Err("the superquadric's sizes and exponents must be positive".into());
    }
    Ok(sq)
}

/// Splits a trailing hand word off `values`.
fn hand_suffix(values: &[Value]) -> Result<(&[Value], Option<HandChoice>), String> {
    match values.split_last() {
        Some((last, rest)) => match last.as_word().as_deref() {
            Some("any" | "both") => Ok((rest, Some(HandChoice::Any))),
            Some(w @ ("left" | "right")) => Ok((rest, Some(HandChoice::One(w.parse()?)))),
            Some("gaze") => {
                Err("gaze needs actionsRenderingEngine, which iolite leaves out".into())
            }
            _ => Ok((values, None)),
        },
        None => Ok((values, None)),
    }
}

/// Parses a request; `Ok(None)` for a word that is not the module's.
///
/// # Errors
/// A reason for a malformed request of the module's, or a word iolite does not serve.
pub fn parse(b: &Bottle) -> Result<Option<GraspCommand>, String> {
    let Some(word) = b.get(0).and_then(Value::as_word) else {
        return Ok(None);
    };
    let args = &b.values()[1..];
    let plan = |answer| -> Result<Option<GraspCommand>, String> {
        let (rest, hands) = hand_suffix(args)?;
        if rest.first().and_then(Value::as_str).is_some() {
            return Err(format!(
                "{word} takes the object's superquadric (cx cy cz yaw_deg sx sy sz e1 e2); \
                 grasping an object by name is the iol-manager's word"
            ));
        }
        Ok(Some(GraspCommand::Plan {
            sq: superquadric_from_wire(rest)?,
            hands: hands.unwrap_or(HandChoice::Any),
            answer,
        }))
    };
    match word.as_ref() {
        "get_grasp_pose" => plan(PlanAnswer::Best),
        "grasp_pose" => plan(PlanAnswer::Hand),
        "get_ranked_grasps" => plan(PlanAnswer::Ranked),
        "get_raw_grasp_poses" => {
            let (rest, hands) = hand_suffix(args)?;
            let hand = match hands {
                Some(HandChoice::One(h)) => h,
                Some(HandChoice::Any) => {
                    return Err("get_raw_grasp_poses takes left or right".into());
                }
                None => Hand::Right,
            };
            Ok(Some(GraspCommand::Raw {
                sq: superquadric_from_wire(rest)?,
                hand,
            }))
        }
        "set" | "get" => {
            let key = args
                .first()
                .and_then(Value::as_word)
                .ok_or_else(|| format!("{word} <key> ..."))?
                .into_owned();
            Ok(Some(if word == "set" {
                GraspCommand::Set(key, args[1..].to_vec())
            } else {
                GraspCommand::Get(key)
            }))
        }
        "clear_obstacles" => Ok(Some(GraspCommand::ClearObstacles)),
        "halt" => Ok(Some(GraspCommand::Halt)),
        "restart" => Ok(Some(GraspCommand::Restart)),
        "grasp"
        | "grasp_from_position"
        | "home"
        | "drop"
        | "from_off_file"
        | "refine_grasp_pose"
        | "select_best_grasp_pose" => Err(format!(
            "{word} moves the robot through actionsRenderingEngine, which iolite leaves out; \
             get_grasp_pose plans without moving"
        )),
        _ => Ok(None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parsed(text: &str) -> Result<Option<GraspCommand>, String> {
        parse(&Bottle::parse(text).unwrap())
    }

    #[test]
    fn both_superquadric_forms_are_read() {
        let Some(GraspCommand::Plan { sq, hands, answer }) =
            parsed("get_grasp_pose -0.3 0.1 -0.1 90.0 0.03 0.02 0.05 0.2 1.0 left").unwrap()
        else {
            panic!()
        };
        assert_eq!(hands, HandChoice::One(Hand::Left));
        assert_eq!(answer, PlanAnswer::Best);
        assert!((sq.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let Some(GraspCommand::Plan {
            sq: sq12, hands, ..
        }) = parsed(
            "get_grasp_pose (-0.3 0.1 -0.1 0.0 0.0 1.0 1.5707963267948966 0.03 0.02 0.05 0.2 1.0)",
        )
        .unwrap()
        else {
            panic!()
        };
        assert_eq!(hands, HandChoice::Any);
        assert!(sq12.orientation.is_none());
        assert!((sq12.yaw - sq.yaw).abs() < 1e-9);
    }

    #[test]
    fn malformed_requests_name_the_problem() {
        for (text, needle) in [
            ("get_grasp_pose 1 2 3", "9 or 12"),
            ("get_grasp_pose mustard right", "iol-manager"),
            (
                "get_grasp_pose -0.3 0.1 -0.1 0 0.03 0.0 0.05 0.2 1.0",
                "positive",
            ),
            (
                "get_grasp_pose -0.3 0.1 -0.1 0 0.03 nan 0.05 0.2 1.0",
                "finite",
            ),
            ("grasp mustard right", "actionsRenderingEngine"),
            (
                "get_raw_grasp_poses -0.3 0.1 -0.1 0 0.03 0.02 0.05 0.2 1.0 any",
                "left or right",
            ),
            ("set", "set <key>"),
        ] {
            let e = parsed(text).unwrap_err();
            assert!(e.contains(needle), "{text}: {e}");
        }
        assert_eq!(parsed("frobnicate").unwrap(), None);
    }
}
